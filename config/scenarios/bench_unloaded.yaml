# Paper bench, segment grasping (§6.2): grab only, no segment, 17 mm/s.
name: bench_unloaded
description: grab only (600 kg), 17 mm/s lift 0 -> 200 mm, hold
duration: 20.0
params:
  plant:
    hydraulics:
      segment_mass: 600.0
      com_offset: 0.0
  lift_manager:
    default_speed: 0.017
    enable_on_start: true
script:
  - {at: 1.0, action: move, positions: [0.20, 0.20]}
  - {at: 20.0, action: end}
