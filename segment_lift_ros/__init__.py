"""segment_lift_ros: synchronised dual-cylinder hydraulic segment lift (ROS 2 Jazzy).

``core`` holds the science (numpy only, no rclpy); ``nodes`` are thin ROS adapters;
``tools`` are the console commands (launcher, orchestrator, replay, analysis).
"""
__version__ = '0.1.0'
