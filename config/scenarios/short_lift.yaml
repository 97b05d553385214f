# A short loaded lift for tests and smoke runs: 0 -> 20 mm at 7 mm/s, hold.
name: short_lift
description: 3.3 t segment, lift 0 -> 20 mm at 7 mm/s, 6 s
duration: 6.0
params:
  plant:
    hydraulics:
      segment_mass: 3300.0
      com_offset: 0.15
  lift_manager:
    default_speed: 0.007
    enable_on_start: true
script:
  - {at: 1.0, action: move, positions: [0.02, 0.02]}
  - {at: 6.0, action: end}
