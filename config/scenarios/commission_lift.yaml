# A new machine: commission from a hold at mid-stroke, then the loaded lift (the wide sweep's
# lift; each draw of `segment-lift sweep --family wide` runs it on another plant).
name: commission_lift
description: hold at 0.25 m, commission (bounded stimulus, gains adopted), then 3.3 t uneven lift 0.25 -> 0.39 m at 7 mm/s, 5 s hold
duration: 83.0
params:
  plant:
    initial_position: [0.25, 0.25]
    hydraulics:
      segment_mass: 3300.0
      com_offset: 0.15
  lift_manager:
    default_speed: 0.007
    enable_on_start: true
script:
  - {at: 1.0, action: commission}
  - {at: 58.0, action: move, positions: [0.39, 0.39]}
  - {at: 83.0, action: end}
