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
    afc_step:
      low: 0.001
      high: 10.0
      scale: log
      unit: A/m per sample
  design: evaluation 1 = core.methods.DEFAULTS clipped into the box; then scrambled
    Sobol (seed 1) up to budget//2; then Nelder-Mead (scipy, adaptive, bounded, maxfev
    = the rest) from the best; best of all kept
  date: '2026-12-13T22:27:30+00:00'
  best_cost: 2.255889
  best_evaluation: 156
  start_cost: 13.213454
  evaluations: 240
  simulated_s: 15360.0
  wall_s: 254.6
metrics:
  cost_parts:
    1:
      e_ss_mm: 1.9658775369585484
      sync_max_mm: 0.25431849148249003
      final_mm: 0.015059356296032167
      settling_s: 1.7300000000000002
      diverged: false
    2:
      e_ss_mm: 1.9797273213619533
      sync_max_mm: 0.25613556612116145
      final_mm: 0.012799799217545788
      settling_s: 1.74
      diverged: false
  per_seed:
    1:
      e_ss_left_mm: 1.9354
      e_ss_right_mm: 1.9659
      sync_max_mm: 0.2543
      sync_rms_mm: 0.0912
      final_left_mm: 0.0091
      final_right_mm: 0.0151
      settling_left_s: 1.72
      settling_right_s: 1.73
      peak_left_mm: 2.6591
      peak_right_mm: 2.7131
    2:
      e_ss_left_mm: 1.9504
      e_ss_right_mm: 1.9797
      sync_max_mm: 0.2561
      sync_rms_mm: 0.0787
      final_left_mm: 0.0128
      final_right_mm: 0.0109
      settling_left_s: 1.73
      settling_right_s: 1.74
      peak_left_mm: 2.6818
      peak_right_mm: 2.6867
params:
  smc_left:
    c1: 29.737842842544495
    c2: 86.53882281439617
    k0: 542.4848301778616
    k1: 64.43196919203079
    phi: 5.757635111049637
    observer_bandwidth: 37.43971085932583
    sync_gain: 9.999999999999997e-06
    afc_step: 0.004649903419678416
  smc_right:
    c1: 29.737842842544495
    c2: 86.53882281439617
    k0: 542.4848301778616
    k1: 64.43196919203079
    phi: 5.757635111049637
    observer_bandwidth: 37.43971085932583
    sync_gain: 9.999999999999997e-06
    afc_step: 0.004649903419678416
  synchroniser:
    c1: 29.737842842544495
    c2: 86.53882281439617
    k0: 542.4848301778616
    k1: 64.43196919203079
    phi: 5.757635111049637
    observer_bandwidth: 37.43971085932583
    sync_gain: 9.999999999999997e-06
    afc_step: 0.004649903419678416
