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
  held_at_defaults:
    pid_kd: 0.0
    pid_ki: 0.1
    pid_kp: 0.5
    smc_epsilon: 2.4
    smc_rate: 5.0
  design: evaluation 1 = core.methods.DEFAULTS clipped into the box; evaluation 2
    = the previously tuned gains of this method (warm start); then scrambled Sobol
    (seed 1) up to budget//2; then Nelder-Mead (scipy, adaptive, bounded, maxfev =
    the rest) from the best; best of all kept
  date: '2026-12-14T00:10:51+00:00'
  best_cost: 0.514536
  best_evaluation: 240
  start_cost: 3.432287
  evaluations: 240
  simulated_s: 15360.0
  wall_s: 242.7
metrics:
  cost_parts:
    1:
      e_ss_mm: 0.3018254389591888
      sync_max_mm: 0.22411107070219952
      final_mm: 0.010243170931741177
      settling_s: 0.0
      diverged: false
    2:
      e_ss_mm: 0.2854416989585976
      sync_max_mm: 0.17692024313573215
      final_mm: 0.010143528448277551
      settling_s: 0.0
      diverged: false
  per_seed:
    1:
      e_ss_left_mm: 0.2425
      e_ss_right_mm: 0.3018
      sync_max_mm: 0.2241
      sync_rms_mm: 0.0568
      final_left_mm: 0.0102
      final_right_mm: 0.0054
      settling_left_s: 0.0
      settling_right_s: 0.0
      peak_left_mm: 0.2425
      peak_right_mm: 0.3018
    2:
      e_ss_left_mm: 0.2826
      e_ss_right_mm: 0.2854
      sync_max_mm: 0.1769
      sync_rms_mm: 0.0595
      final_left_mm: 0.0101
      final_right_mm: 0.0072
      settling_left_s: 0.0
      settling_right_s: 0.0
      peak_left_mm: 0.2826
      peak_right_mm: 0.2854
params:
  smc_left:
    pid_kd: 0.0
    pid_ki: 0.1
    pid_kp: 0.5
    smc_epsilon: 2.4
    smc_rate: 5.0
    c1: 64.2682582470221
    c2: 230.64460778230435
    k0: 0.5499881533401174
    k1: 11.790108296682172
    phi: 2.930373149953816
    observer_bandwidth: 22.5402235423492
    sync_gain: 6.085657214621697e-05
    afc_step: 0.0010818827078891437
  smc_right:
    pid_kd: 0.0
    pid_ki: 0.1
    pid_kp: 0.5
    smc_epsilon: 2.4
    smc_rate: 5.0
    c1: 64.2682582470221
    c2: 230.64460778230435
    k0: 0.5499881533401174
    k1: 11.790108296682172
    phi: 2.930373149953816
    observer_bandwidth: 22.5402235423492
    sync_gain: 6.085657214621697e-05
    afc_step: 0.0010818827078891437
  synchroniser:
    pid_kd: 0.0
    pid_ki: 0.1
    pid_kp: 0.5
    smc_epsilon: 2.4
    smc_rate: 5.0
    c1: 64.2682582470221
    c2: 230.64460778230435
    k0: 0.5499881533401174
    k1: 11.790108296682172
    phi: 2.930373149953816
    observer_bandwidth: 22.5402235423492
    sync_gain: 6.085657214621697e-05
    afc_step: 0.0010818827078891437
