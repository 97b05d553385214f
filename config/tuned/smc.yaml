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
  budget: 80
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
  design: evaluation 1 = core.methods.DEFAULTS clipped into the box; then scrambled
    Sobol (seed 1) up to budget//2; then Nelder-Mead (scipy, adaptive, bounded, maxfev
    = the rest) from the best; best of all kept
  date: '2026-12-13T21:45:06+00:00'
  best_cost: 2.746115
  best_evaluation: 80
  start_cost: 1853.934443
  evaluations: 80
  simulated_s: 5120.0
  wall_s: 68.3
metrics:
  cost_parts:
    1:
      e_ss_mm: 1.2661548676237837
      sync_max_mm: 0.45626578716097266
      final_mm: 0.49820625574937044
      settling_s: 0.0
      diverged: false
    2:
      e_ss_mm: 1.2740478654734775
      sync_max_mm: 0.48194649735021355
      final_mm: 0.5087007405093927
      settling_s: 0.0
      diverged: false
  per_seed:
    1:
      e_ss_left_mm: 1.2496
      e_ss_right_mm: 1.2662
      sync_max_mm: 0.4563
      sync_rms_mm: 0.1334
      final_left_mm: 0.4982
      final_right_mm: 0.4981
      settling_left_s: 0.0
      settling_right_s: 0.0
      peak_left_mm: 1.2496
      peak_right_mm: 1.2662
    2:
      e_ss_left_mm: 1.274
      e_ss_right_mm: 1.2465
      sync_max_mm: 0.4819
      sync_rms_mm: 0.1566
      final_left_mm: 0.5087
      final_right_mm: 0.4597
      settling_left_s: 0.0
      settling_right_s: 0.0
      peak_left_mm: 1.274
      peak_right_mm: 1.2465
params:
  smc_left:
    c1: 2640.4560170139857
    c2: 24.77697847900613
    smc_epsilon: 71.0019487739727
    smc_rate: 130.47802284460343
    observer_bandwidth: 67.45056207042866
  smc_right:
    c1: 2640.4560170139857
    c2: 24.77697847900613
    smc_epsilon: 71.0019487739727
    smc_rate: 130.47802284460343
    observer_bandwidth: 67.45056207042866
  synchroniser:
    c1: 2640.4560170139857
    c2: 24.77697847900613
    smc_epsilon: 71.0019487739727
    smc_rate: 130.47802284460343
    observer_bandwidth: 67.45056207042866
