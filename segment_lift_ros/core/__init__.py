"""ROS-free algorithms: plant model, filters, identification, controllers, metrics.

Nothing in this package imports rclpy; every function takes and returns numpy arrays
(or floats) in SI units, joint order always (left, right).
"""
