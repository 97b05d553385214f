# Tuned gains of method 'pid', written by `segment-lift tune`.
# Procedure (same for every method): see procedure below and the docstring of
# segment_lift_ros/tools/tune.py. Read by scenario.method_overlay().
method: pid
procedure:
  tool: segment-lift tune (segment_lift_ros/tools/tune.py, module docstring)
  scenario: bench_loaded
  seed: 1
  evaluation_seeds:
  - 1
  - 2
  budget: 80
  cost: 'J = max(e_ss_L, e_ss_R) + sync_max + 2*max(final_L, final_R) + 0.2*max(0,
    settling - 3 s) + 1000*[diverged] (mm, s; worst case over motions; mean over the
    evaluation seeds). Unsettled cylinder: e_ss := peak error, settling := motion
    length; no hold: final := peak error. Diverged: peak |e| > 30 mm or sync_max >
    10 mm or non-finite displacement.'
  search_space:
    pid_kp:
      low: 0.1
      high: 100.0
      scale: log
      unit: A/m
    pid_ki:
      low: 0.01
      high: 100.0
      scale: log
      unit: A/(m*s)
    pid_kd:
      low: 1.0e-05
      high: 1.0
      scale: log
      unit: A*s/m
  design: evaluation 1 = core.methods.DEFAULTS clipped into the box; then scrambled
    Sobol (seed 1) up to budget//2; then Nelder-Mead (scipy, adaptive, bounded, maxfev
    = the rest) from the best; best of all kept
  date: '2026-12-13T21:43:56+00:00'
  best_cost: 2.300019
  best_evaluation: 69
  start_cost: 4.733884
  evaluations: 80
  simulated_s: 5120.0
  wall_s: 72.9
metrics:
  cost_parts:
    1:
      e_ss_mm: 1.9964695873838914
      sync_max_mm: 0.2367747475647275
      final_mm: 0.024972693799612002
      settling_s: 1.4200000000000002
      diverged: false
    2:
      e_ss_mm: 1.9457353783110263
      sync_max_mm: 0.27457289380056227
      final_mm: 0.048270204743679566
      settling_s: 1.4400000000000002
      diverged: false
  per_seed:
    1:
      e_ss_left_mm: 1.9965
      e_ss_right_mm: 1.9463
      sync_max_mm: 0.2368
      sync_rms_mm: 0.0693
      final_left_mm: 0.025
      final_right_mm: 0.0008
      settling_left_s: 1.39
      settling_right_s: 1.42
      peak_left_mm: 2.3795
      peak_right_mm: 2.4246
    2:
      e_ss_left_mm: 1.8987
      e_ss_right_mm: 1.9457
      sync_max_mm: 0.2746
      sync_rms_mm: 0.0728
      final_left_mm: 0.0212
      final_right_mm: 0.0483
      settling_left_s: 1.41
      settling_right_s: 1.44
      peak_left_mm: 2.3867
      peak_right_mm: 2.4163
params:
  smc_left:
    pid_kp: 2.131835916202388
    pid_ki: 0.19648049183003638
    pid_kd: 0.0011524994864077645
  smc_right:
    pid_kp: 2.131835916202388
    pid_ki: 0.19648049183003638
    pid_kd: 0.0011524994864077645
  synchroniser:
    pid_kp: 2.131835916202388
    pid_ki: 0.19648049183003638
    pid_kd: 0.0011524994864077645
