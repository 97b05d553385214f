# Identification data with the suite itself: hold the loaded segment at 50 mm while a PRBS
# (±1 mA effective current, 50 ms bits) is added to both valve demands; record and run
# `segment-lift identify BAG`.
name: identify_hold
description: 3.3 t segment held at 50 mm under PRBS valve excitation, 60 s
duration: 60.0
params:
  plant:
    initial_position: [0.05, 0.05]
    hydraulics:
      segment_mass: 3300.0
      com_offset: 0.15
  lift_manager:
    enable_on_start: true
  synchroniser:
    excitation_amplitude: 0.001
    excitation_bit_period: 0.05
    excitation_start: 1.0
    excitation_stop: 60.0
script:
  - {at: 60.0, action: end}
