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
    afc_step:
      low: 0.001
      high: 10.0
      scale: log
      unit: A/m per sample
  design: evaluation 1 = core.methods.DEFAULTS clipped into the box; then scrambled
    Sobol (seed 1) up to budget//2; then Nelder-Mead (scipy, adaptive, bounded, maxfev
    = the rest) from the best; best of all kept
  date: '2026-12-13T22:23:14+00:00'
  best_cost: 0.627983
  best_evaluation: 240
  start_cost: 3.860498
  evaluations: 240
  simulated_s: 15360.0
  wall_s: 265.3
metrics:
  cost_parts:
    1:
      e_ss_mm: 0.3428797995600032
      sync_max_mm: 0.28468116144555544
      final_mm: 0.026341893206194726
      settling_s: 0.0
      diverged: false
    2:
      e_ss_mm: 0.3379738422295553
      sync_max_mm: 0.21366706380877798
      final_mm: 0.012039863827001939
      settling_s: 0.0
      diverged: false
  per_seed:
    1:
      e_ss_left_mm: 0.3366
      e_ss_right_mm: 0.3429
      sync_max_mm: 0.2847
      sync_rms_mm: 0.0569
      final_left_mm: 0.0263
      final_right_mm: 0.0018
      settling_left_s: 0.0
      settling_right_s: 0.0
      peak_left_mm: 0.519
      peak_right_mm: 0.5258
    2:
      e_ss_left_mm: 0.338
      e_ss_right_mm: 0.3309
      sync_max_mm: 0.2137
      sync_rms_mm: 0.06
      final_left_mm: 0.0042
      final_right_mm: 0.012
      settling_left_s: 0.0
      settling_right_s: 0.0
      peak_left_mm: 0.512
      peak_right_mm: 0.5267
params:
  smc_left:
    c1: 93.26794623059682
    c2: 199.6235051774666
    k0: 0.14318390107845602
    k1: 18.8727726912511
    phi: 1.668311608096101
    observer_bandwidth: 21.787776024874056
    sync_gain: 5.599938133664694e-05
    afc_step: 0.0010000000000000002
  smc_right:
    c1: 93.26794623059682
    c2: 199.6235051774666
    k0: 0.14318390107845602
    k1: 18.8727726912511
    phi: 1.668311608096101
    observer_bandwidth: 21.787776024874056
    sync_gain: 5.599938133664694e-05
    afc_step: 0.0010000000000000002
  synchroniser:
    c1: 93.26794623059682
    c2: 199.6235051774666
    k0: 0.14318390107845602
    k1: 18.8727726912511
    phi: 1.668311608096101
    observer_bandwidth: 21.787776024874056
    sync_gain: 5.599938133664694e-05
    afc_step: 0.0010000000000000002
