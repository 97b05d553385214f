# Past the paper's limits: 4 t, strongly uneven (70 % on the right), the full 1.2 m stroke at
# the bench's maximum 13.3 mm/s, leakage raised threefold.
name: heavy_full_stroke
description: 4 t, centre of mass 0.24 m right (70/30), lift 5 -> 1190 mm at 13.3 mm/s, leakage x3
duration: 96.0
params:
  plant:
    initial_position: [0.005, 0.005]
    hydraulics:
      segment_mass: 4000.0
      com_offset: 0.24
    disturbance:
      leakage_factor: [3.0, 3.0]
  lift_manager:
    default_speed: 0.0133
    enable_on_start: true
script:
  - {at: 1.0, action: move, positions: [1.19, 1.19]}
  - {at: 96.0, action: end}
