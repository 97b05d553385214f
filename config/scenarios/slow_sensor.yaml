# The loaded bench lift with the bench's 0.1 s displacement sampling (loop still 10 ms).
name: slow_sensor
description: bench_loaded with a sensor that samples every 0.1 s (held in between)
duration: 32.0
params:
  plant:
    hydraulics:
      segment_mass: 3300.0
      com_offset: 0.15
    sensor:
      sample_period: 0.1
  displacement_filter:
    sensor_period: 0.1
    process_noise: 1.0e-5          # m²/s⁵: the 10 Hz tuning of filtering.py's table (at least 1e-5;
                                   # smoother velocity than the 3e-5 default: 1.1 vs 1.5 mm/s)
  lift_manager:
    default_speed: 0.007
    enable_on_start: true
script:
  - {at: 1.0, action: move, positions: [0.14, 0.14]}
  - {at: 32.0, action: end}
