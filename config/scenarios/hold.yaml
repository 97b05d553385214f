# Enable and hold at the start position: for interlock and refused-command tests.
name: hold
description: 3.3 t segment held at 50 mm; no motion commanded
duration: 600.0
params:
  plant:
    initial_position: [0.05, 0.05]
    hydraulics:
      segment_mass: 3300.0
      com_offset: 0.15
  lift_manager:
    enable_on_start: true
script:
  - {at: 600.0, action: end}
