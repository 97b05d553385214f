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
  budget: 240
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
  date: '2026-12-13T22:31:08+00:00'
  best_cost: 2.278532
  best_evaluation: 223
  start_cost: 4.733884
  evaluations: 240
  simulated_s: 15360.0
  wall_s: 216.3
metrics:
  cost_parts:
    1:
      e_ss_mm: 1.95354705999221
      sync_max_mm: 0.23544229589251253
      final_mm: 0.027684239156500746
      settling_s: 1.4200000000000002
      diverged: false
    2:
      e_ss_mm: 1.9449836267658562
      sync_max_mm: 0.2742350722435308
      final_mm: 0.04674419652981691
      settling_s: 1.4400000000000002
      diverged: false
  per_seed:
    1:
      e_ss_left_mm: 1.9535
      e_ss_right_mm: 1.9475
      sync_max_mm: 0.2354
      sync_rms_mm: 0.069
      final_left_mm: 0.0277
      final_right_mm: 0.0011
      settling_left_s: 1.41
      settling_right_s: 1.42
      peak_left_mm: 2.3815
      peak_right_mm: 2.426
    2:
      e_ss_left_mm: 1.9028
      e_ss_right_mm: 1.945
      sync_max_mm: 0.2742
      sync_rms_mm: 0.0738
      final_left_mm: 0.0346
      final_right_mm: 0.0467
      settling_left_s: 1.41
      settling_right_s: 1.44
      peak_left_mm: 2.381
      peak_right_mm: 2.4171
params:
  smc_left:
    pid_kp: 2.1324007027777974
    pid_ki: 0.19533015906828086
    pid_kd: 0.0011345671104592823
  smc_right:
    pid_kp: 2.1324007027777974
    pid_ki: 0.19533015906828086
    pid_kd: 0.0011345671104592823
  synchroniser:
    pid_kp: 2.1324007027777974
    pid_ki: 0.19533015906828086
    pid_kd: 0.0011345671104592823
