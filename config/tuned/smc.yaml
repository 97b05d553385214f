# Tuned gains of method 'smc', written by `segment-lift tune`.
# Procedure (same for every method): see procedure below and the docstring of
# segment_lift_ros/tools/tune.py. Read by scenario.method_overlay().
method: smc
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
    smc_epsilon:
      low: 0.1
      high: 1000000.0
      scale: log
      unit: mm/s^3
    smc_rate:
      low: 0.1
      high: 1000.0
      scale: log
      unit: 1/s
    observer_bandwidth:
      low: 5.0
      high: 200.0
      scale: log
      unit: rad/s
  held_at_defaults:
    afc_step: 0.0
    k0: 2.4
    k1: 2.4
    phi: 1.0
    pid_kd: 0.0
    pid_ki: 0.1
    pid_kp: 0.5
    sync_gain: 0.0002
  design: evaluation 1 = core.methods.DEFAULTS clipped into the box; then scrambled
    Sobol (seed 1) up to budget//2; then Nelder-Mead (scipy, adaptive, bounded, maxfev
    = the rest) from the best; best of all kept
  date: '2026-12-13T22:33:57+00:00'
  best_cost: 1.230598
  best_evaluation: 235
  start_cost: 1853.934443
  evaluations: 240
  simulated_s: 15360.0
  wall_s: 166.8
metrics:
  cost_parts:
    1:
      e_ss_mm: 0.8724755442825866
      sync_max_mm: 0.2554495994042924
      final_mm: 0.025026680705592545
      settling_s: 0.0
      diverged: false
    2:
      e_ss_mm: 0.9013857259682914
      sync_max_mm: 0.34453981779905185
      final_mm: 0.01864617485594034
      settling_s: 0.0
      diverged: false
  per_seed:
    1:
      e_ss_left_mm: 0.7671
      e_ss_right_mm: 0.8725
      sync_max_mm: 0.2554
      sync_rms_mm: 0.0571
      final_left_mm: 0.0015
      final_right_mm: 0.025
      settling_left_s: 0.0
      settling_right_s: 0.0
      peak_left_mm: 0.7671
      peak_right_mm: 0.8725
    2:
      e_ss_left_mm: 0.8315
      e_ss_right_mm: 0.9014
      sync_max_mm: 0.3445
      sync_rms_mm: 0.0628
      final_left_mm: 0.0093
      final_right_mm: 0.0186
      settling_left_s: 0.0
      settling_right_s: 0.0
      peak_left_mm: 0.8315
      peak_right_mm: 0.9014
params:
  smc_left:
    afc_step: 0.0
    k0: 2.4
    k1: 2.4
    phi: 1.0
    pid_kd: 0.0
    pid_ki: 0.1
    pid_kp: 0.5
    sync_gain: 0.0002
    c1: 2146.3082861950584
    c2: 27.924999017581452
    smc_epsilon: 132755.9531385726
    smc_rate: 201.21155060799742
    observer_bandwidth: 121.04637980581772
  smc_right:
    afc_step: 0.0
    k0: 2.4
    k1: 2.4
    phi: 1.0
    pid_kd: 0.0
    pid_ki: 0.1
    pid_kp: 0.5
    sync_gain: 0.0002
    c1: 2146.3082861950584
    c2: 27.924999017581452
    smc_epsilon: 132755.9531385726
    smc_rate: 201.21155060799742
    observer_bandwidth: 121.04637980581772
  synchroniser:
    afc_step: 0.0
    k0: 2.4
    k1: 2.4
    phi: 1.0
    pid_kd: 0.0
    pid_ki: 0.1
    pid_kp: 0.5
    sync_gain: 0.0002
    c1: 2146.3082861950584
    c2: 27.924999017581452
    smc_epsilon: 132755.9531385726
    smc_rate: 201.21155060799742
    observer_bandwidth: 121.04637980581772
