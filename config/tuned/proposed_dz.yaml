# Tuned gains of method 'proposed_dz', written by `segment-lift tune`.
# Procedure (same for every method): see procedure below and the docstring of
# segment_lift_ros/tools/tune.py. Read by scenario.method_overlay().
method: proposed_dz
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
  date: '2026-12-14T00:46:39+00:00'
  best_cost: 0.401261
  best_evaluation: 223
  start_cost: 1.515992
  evaluations: 240
  simulated_s: 15360.0
  wall_s: 224.1
metrics:
  cost_parts:
    1:
      e_ss_mm: 0.17010611498882852
      sync_max_mm: 0.19291887181792464
      final_mm: 0.018518306836046272
      settling_s: 0.0
      diverged: false
    2:
      e_ss_mm: 0.21453644962262428
      sync_max_mm: 0.17661043338048754
      final_mm: 0.005656592900316931
      settling_s: 0.0
      diverged: false
  per_seed:
    1:
      e_ss_left_mm: 0.148
      e_ss_right_mm: 0.1701
      sync_max_mm: 0.1929
      sync_rms_mm: 0.0558
      final_left_mm: 0.0185
      final_right_mm: 0.0025
      settling_left_s: 0.0
      settling_right_s: 0.0
      peak_left_mm: 0.148
      peak_right_mm: 0.1701
    2:
      e_ss_left_mm: 0.1892
      e_ss_right_mm: 0.2145
      sync_max_mm: 0.1766
      sync_rms_mm: 0.0603
      final_left_mm: 0.0037
      final_right_mm: 0.0057
      settling_left_s: 0.0
      settling_right_s: 0.0
      peak_left_mm: 0.1892
      peak_right_mm: 0.2145
params:
  smc_left:
    pid_kd: 0.0
    pid_ki: 0.1
    pid_kp: 0.5
    smc_epsilon: 2.4
    smc_rate: 5.0
    afc_step: 0.0
    c1: 26.33418885702562
    c2: 174.58845832874866
    k0: 28.625603263816373
    k1: 20.100366666574597
    phi: 2.06710176842978
    observer_bandwidth: 21.724960888909695
    sync_gain: 3.9253907159500044e-05
  smc_right:
    pid_kd: 0.0
    pid_ki: 0.1
    pid_kp: 0.5
    smc_epsilon: 2.4
    smc_rate: 5.0
    afc_step: 0.0
    c1: 26.33418885702562
    c2: 174.58845832874866
    k0: 28.625603263816373
    k1: 20.100366666574597
    phi: 2.06710176842978
    observer_bandwidth: 21.724960888909695
    sync_gain: 3.9253907159500044e-05
  synchroniser:
    pid_kd: 0.0
    pid_ki: 0.1
    pid_kp: 0.5
    smc_epsilon: 2.4
    smc_rate: 5.0
    afc_step: 0.0
    c1: 26.33418885702562
    c2: 174.58845832874866
    k0: 28.625603263816373
    k1: 20.100366666574597
    phi: 2.06710176842978
    observer_bandwidth: 21.724960888909695
    sync_gain: 3.9253907159500044e-05
