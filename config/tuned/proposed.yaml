# Tuned gains of method 'proposed', written by `segment-lift tune`.
# Procedure (same for every method): see procedure below and the docstring of
# segment_lift_ros/tools/tune.py. Read by scenario.method_overlay().
method: proposed
procedure:
  tool: segment-lift tune (segment_lift_ros/tools/tune.py, module docstring)
  scenario: bench_loaded
  seed: 1
  evaluation_seeds:
  - 1
  - 2
  budget: 240
  cost: 'J = max(e_ss_L, e_ss_R) + sync_max + 2*max(final_L, final_R) + 0.2*max(0,
    settling - 3 s) + 1000*[diverged] (mm, s; worst case over motions; mean over the
    evaluation seeds). Unsettled cylinder: e_ss := peak error, settling := motion
    length; no hold: final := peak error. Diverged: peak |e| > 30 mm or sync_max >
    10 mm or non-finite displacement.'
  search_space:
    c1:
      low: 1.0
      high: 3000.0
      scale: log
      unit: 1/s^2
    c2:
      low: 1.0
      high: 300.0
      scale: log
      unit: 1/s
    k0:
      low: 0.1
      high: 100000.0
      scale: log
      unit: mm/s^3
    k1:
      low: 0.1
      high: 100000.0
      scale: log
      unit: mm/s^3
    phi:
      low: 0.01
      high: 100.0
      scale: log
      unit: mm/s^2
    observer_bandwidth:
      low: 5.0
      high: 200.0
      scale: log
      unit: rad/s
    sync_gain:
      low: 1.0e-05
      high: 0.004
      scale: log
      unit: A/mm
  held_at_defaults:
    pid_kd: 0.0
    pid_ki: 0.1
    pid_kp: 0.5
    smc_epsilon: 2.4
    smc_rate: 5.0
    afc_step: 0.0
  design: evaluation 1 = core.methods.DEFAULTS clipped into the box; evaluation 2
    = the previously tuned gains of this method (warm start); then scrambled Sobol
    (seed 1) up to budget//2; then Nelder-Mead (scipy, adaptive, bounded, maxfev =
    the rest) from the best; best of all kept
  date: '2026-12-14T00:50:36+00:00'
  best_cost: 0.876967
  best_evaluation: 217
  start_cost: 3.229521
  evaluations: 240
  simulated_s: 15360.0
  wall_s: 235.0
metrics:
  cost_parts:
    1:
      e_ss_mm: 0.49657262627172744
      sync_max_mm: 0.27265226812859045
      final_mm: 0.030321682304000157
      settling_s: 0.0
      diverged: false
    2:
      e_ss_mm: 0.54576447496361
      sync_max_mm: 0.350378592756403
      final_mm: 0.013961511543441836
      settling_s: 0.0
      diverged: false
  per_seed:
    1:
      e_ss_left_mm: 0.4957
      e_ss_right_mm: 0.4966
      sync_max_mm: 0.2727
      sync_rms_mm: 0.0783
      final_left_mm: 0.0303
      final_right_mm: 0.0037
      settling_left_s: 0.0
      settling_right_s: 0.0
      peak_left_mm: 0.4957
      peak_right_mm: 0.4966
    2:
      e_ss_left_mm: 0.5458
      e_ss_right_mm: 0.5066
      sync_max_mm: 0.3504
      sync_rms_mm: 0.0819
      final_left_mm: 0.014
      final_right_mm: 0.0125
      settling_left_s: 0.0
      settling_right_s: 0.0
      peak_left_mm: 0.5458
      peak_right_mm: 0.5066
params:
  smc_left:
    pid_kd: 0.0
    pid_ki: 0.1
    pid_kp: 0.5
    smc_epsilon: 2.4
    smc_rate: 5.0
    afc_step: 0.0
    c1: 22.474820030481006
    c2: 135.5392940207035
    k0: 470.1508089627001
    k1: 86.94306509282664
    phi: 1.856226071944962
    observer_bandwidth: 190.29693422280894
    sync_gain: 1.3945604900347601e-05
  smc_right:
    pid_kd: 0.0
    pid_ki: 0.1
    pid_kp: 0.5
    smc_epsilon: 2.4
    smc_rate: 5.0
    afc_step: 0.0
    c1: 22.474820030481006
    c2: 135.5392940207035
    k0: 470.1508089627001
    k1: 86.94306509282664
    phi: 1.856226071944962
    observer_bandwidth: 190.29693422280894
    sync_gain: 1.3945604900347601e-05
  synchroniser:
    pid_kd: 0.0
    pid_ki: 0.1
    pid_kp: 0.5
    smc_epsilon: 2.4
    smc_rate: 5.0
    afc_step: 0.0
    c1: 22.474820030481006
    c2: 135.5392940207035
    k0: 470.1508089627001
    k1: 86.94306509282664
    phi: 1.856226071944962
    observer_bandwidth: 190.29693422280894
    sync_gain: 1.3945604900347601e-05
