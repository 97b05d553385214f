# Online identification in the loop: 20 s of PRBS excitation while holding (the identifier
# learns model (7) per cylinder and publishes it once valid), then the loaded bench lift
# 50 -> 190 mm at 7 mm/s with the controllers following the identified models.
name: adaptive_loaded
description: identify under PRBS for 20 s, then lift 3.3 t 50 -> 190 mm at 7 mm/s with adaptive SMC
duration: 46.0
identifier: true
params:
  plant:
    initial_position: [0.05, 0.05]
    hydraulics:
      segment_mass: 3300.0
      com_offset: 0.15
  lift_manager:
    default_speed: 0.007
    enable_on_start: true
  synchroniser:
    excitation_amplitude: 0.001
    excitation_bit_period: 0.05
    excitation_start: 1.0
    excitation_stop: 20.0
  smc_left:
    adaptive: true
  smc_right:
    adaptive: true
script:
  - {at: 21.0, action: move, positions: [0.19, 0.19]}
  - {at: 46.0, action: end}
