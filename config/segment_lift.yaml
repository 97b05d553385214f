# segment_lift_ros node parameters (ROS 2 params file). Start any node with
#   ros2 run segment_lift_ros <exe> --ros-args -r __ns:=/lift --params-file <share>/config/segment_lift.yaml
# (simulation: add -p use_sim_time:=true to every node but the plant). The controllers:
#   smc_controller --ros-args -r __node:=smc_left -p side:=left ...   (and smc_right / right)
# Keys not listed keep the defaults documented by `ros2 param describe`.
/**/plant:
  ros__parameters:
    mode: lockstep            # lockstep (publishes /clock, waits for each valve command) | realtime
    period: 0.01              # s
    seed: 1
    end_time: 0.0             # s of sim time after which lockstep stops (0 = never)
    initial_position: [0.0, 0.0]
    hydraulics:               # paper Table 1 defaults; see core/hydraulics.py
      segment_mass: 3300.0    # kg, both cylinders
      com_offset: 0.0         # m toward the right cylinder
      dead_zone: [0.08, 0.08] # fraction of rated current, both directions
      # A machine that differs from the nominal one (these values: the nominal plant)
      valve_delay: [0.0, 0.0]               # s from valve command to spool
      valve_gain_extend: [1.0, 1.0]         # factor on rated flow, lifting
      valve_gain_retract: [1.0, 1.0]        # factor on rated flow, lowering
      dead_zone_extend_factor: [1.0, 1.0]   # factor on dead_zone, lifting
      dead_zone_retract_factor: [1.0, 1.0]  # factor on dead_zone, lowering
    sensor:
      noise_std: 5.0e-5       # m
      quantum: 1.0e-5         # m
/**/displacement_filter:
  ros__parameters:
    measurement_noise: 5.0e-5
    sensor_period: 0.0
/**/lift_manager:
  ros__parameters:
    stroke: 1.2
    speed_limit: 0.1          # m/s
    default_speed: 0.007      # m/s for a positions-only command
    max_acceleration: 0.05    # m/s²
    max_jerk: 0.5             # m/s³
    control_period: 0.01
# Controllers: the proposed method with dead-zone compensation, gains from
# `segment-lift tune --method proposed_dz --budget 240` on bench_loaded (config/tuned/
# proposed_dz.yaml says how). The paper's own gains (c1 = c2 = 30, k0 = k1 = 2.4 left and 2.9
# right, kp = ki = 0.01) are the core defaults: config/paper_gains.yaml restores them.
/**/smc_left:
  ros__parameters:
    side: left
    method: proposed_dz
    c1: 26.33
    c2: 174.6
    k0: 28.63
    k1: 20.1
    phi: 2.067
    observer_bandwidth: 21.72
    sync_gain: 3.925e-05
    afc_step: 0.0
    dead_zone_left: 0.0032    # A, identified (8 % of 40 mA)
    dead_zone_right: 0.0032
/**/smc_right:
  ros__parameters:
    side: right
    method: proposed_dz
    c1: 26.33
    c2: 174.6
    k0: 28.63
    k1: 20.1
    phi: 2.067
    observer_bandwidth: 21.72
    sync_gain: 3.925e-05
    afc_step: 0.0
    dead_zone_left: 0.0032
    dead_zone_right: 0.0032
/**/synchroniser:
  ros__parameters:
    method: proposed_dz
    c1: 26.33
    c2: 174.6
    k0: 28.63
    k1: 20.1
    phi: 2.067
    observer_bandwidth: 21.72
    sync_gain: 3.925e-05
    afc_step: 0.0
    dead_zone_left: 0.0032
    dead_zone_right: 0.0032
/**/identifier:
  ros__parameters:
    method: motion            # velocity gain per direction, the reference as instrument
    dead_zone_left: 0.0032    # A: samples within the dead zone are left out (commissioning
    dead_zone_right: 0.0032   # writes the identified widths)
    min_damping: 0.3          # (ARX methods) keep lightly damped pole pairs out
/**/recorder:
  ros__parameters:
    compression: zstd
    flush_period: 1.0
