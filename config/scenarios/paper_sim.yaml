# The paper's Simulink case (§5.4): 20 mm/s operating speed, maximum speed left 100 mm/s,
# right 80 mm/s (valve capacity), 10 ms control period; half segment 1650 kg per cylinder.
name: paper_sim
description: 20 mm/s lift 0 -> 300 mm, valves sized for 100 / 80 mm/s, 3.3 t, 10 ms period
duration: 30.0
params:
  plant:
    period: 0.01
    hydraulics:
      segment_mass: 3300.0
      com_offset: 0.0
      # full current gives 100 mm/s (left) and 80 mm/s (right): Q = v·A_rod
      rated_flow: [8.25e-4, 6.60e-4]
  lift_manager:
    default_speed: 0.020
    enable_on_start: true
  smc_left:
    velocity_gain: 2.72           # m/(s·A): 0.1 m/s / (0.04 A · (1 − 0.08))
  smc_right:
    velocity_gain: 2.17           # 0.08 m/s / (0.04 A · 0.92)
script:
  - {at: 1.0, action: move, positions: [0.30, 0.30]}
  - {at: 30.0, action: end}
