# Paper bench, compound motion (§6.3): lift 0 -> 140 mm while the erector translates
# 0 -> 360 mm; the translation draws pump flow (240 L/min shared) and shakes the structure.
name: compound_unloaded
description: grab only, lift 0 -> 140 mm at 7 mm/s during a 360 mm translation (pump shared)
duration: 26.0
params:
  plant:
    hydraulics:
      segment_mass: 600.0
    disturbance:
      translate_flow: 3.75e-3      # m³/s = 225 L/min of the 240 L/min pump
      translate_start: 0.5
      translate_duration: 12.0     # 360 mm at 30 mm/s
      translate_vibration: 1500.0  # N at vibration_frequency while translating
      vibration_frequency: 12.0
    sensor:
      vibration_amplitude: 5.0e-5  # m seen by the sensor
  lift_manager:
    default_speed: 0.007
    enable_on_start: true
script:
  - {at: 1.0, action: move, positions: [0.14, 0.14]}
  - {at: 26.0, action: end}
