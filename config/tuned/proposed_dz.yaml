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
  date: '2026-12-13T21:49:29+00:00'
  best_cost: 1.757863
  best_evaluation: 57
  start_cost: 3.860498
  evaluations: 80
  simulated_s: 5120.0
  wall_s: 160.8
metrics:
  cost_parts:
    1:
      e_ss_mm: 1.193759046959916
      sync_max_mm: 0.743880041086803
      final_mm: 0.022041261500745226
      settling_s: 0.0
      diverged: false
    2:
      e_ss_mm: 1.163336277710734
      sync_max_mm: 0.3145460366409766
      final_mm: 0.028060574001771182
      settling_s: 0.0
      diverged: false
  per_seed:
    1:
      e_ss_left_mm: 1.081
      e_ss_right_mm: 1.1938
      sync_max_mm: 0.7439
      sync_rms_mm: 0.178
      final_left_mm: 0.0162
      final_right_mm: 0.022
      settling_left_s: 0.0
      settling_right_s: 0.0
      peak_left_mm: 1.081
      peak_right_mm: 1.1938
    2:
      e_ss_left_mm: 1.0518
      e_ss_right_mm: 1.1633
      sync_max_mm: 0.3145
      sync_rms_mm: 0.0923
      final_left_mm: 0.009
      final_right_mm: 0.0281
      settling_left_s: 0.0
      settling_right_s: 0.0
      peak_left_mm: 1.0518
      peak_right_mm: 1.1633
params:
  smc_left:
    c1: 43.25499970197515
    c2: 38.93437969559385
    k0: 4.512628298976822
    k1: 4.512628298976827
    phi: 1.523393905774717
    observer_bandwidth: 32.25139637977819
    sync_gain: 0.00014537030143661132
    afc_step: 0.0010000000000000002
  smc_right:
    c1: 43.25499970197515
    c2: 38.93437969559385
    k0: 4.512628298976822
    k1: 4.512628298976827
    phi: 1.523393905774717
    observer_bandwidth: 32.25139637977819
    sync_gain: 0.00014537030143661132
    afc_step: 0.0010000000000000002
  synchroniser:
    c1: 43.25499970197515
    c2: 38.93437969559385
    k0: 4.512628298976822
    k1: 4.512628298976827
    phi: 1.523393905774717
    observer_bandwidth: 32.25139637977819
    sync_gain: 0.00014537030143661132
    afc_step: 0.0010000000000000002
