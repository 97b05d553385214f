# Paper bench, rough assembly: 3.3 t segment, uneven load, lift 0 -> 140 mm at 7 mm/s, hold.
name: bench_loaded
description: 3.3 t segment with uneven load (centre of mass 0.15 m toward the right), 7 mm/s
duration: 32.0
params:
  plant:
    hydraulics:
      segment_mass: 3300.0
      com_offset: 0.15
  lift_manager:
    default_speed: 0.007
    enable_on_start: true
script:
  - {at: 0.3, action: enable}
  - {at: 1.0, action: move, positions: [0.14, 0.14]}
  - {at: 32.0, action: end}
