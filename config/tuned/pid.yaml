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
      at_low: exactly 0 (off)
  held_at_defaults:
    afc_step: 0.0
    c1: 30.0
    c2: 30.0
    k0: 2.4
    k1: 2.4
    observer_bandwidth: 40.0
    phi: 1.0
    smc_epsilon: 2.4
    smc_rate: 5.0
    sync_gain: 0.0002
  design: evaluation 1 = core.methods.DEFAULTS clipped into the box; evaluation 2
    = the previously tuned gains of this method (warm start); then scrambled Sobol
    (seed 1) up to budget//2; then Nelder-Mead (scipy, adaptive, bounded, maxfev =
    the rest) from the best; best of all kept
  date: '2026-12-14T00:33:16+00:00'
  best_cost: 1.88507
  best_evaluation: 198
  start_cost: 4.521121
  evaluations: 240
  simulated_s: 15360.0
  wall_s: 152.9
metrics:
  cost_parts:
    1:
      e_ss_mm: 1.4915230371763646
      sync_max_mm: 0.34692251038594135
      final_mm: 0.008180388735631709
      settling_s: 0.0
      diverged: false
    2:
      e_ss_mm: 1.5131044418355393
      sync_max_mm: 0.38468585908549985
      final_mm: 0.008771445706289424
      settling_s: 0.0
      diverged: false
  per_seed:
    1:
      e_ss_left_mm: 1.4915
      e_ss_right_mm: 1.4708
      sync_max_mm: 0.3469
      sync_rms_mm: 0.1075
      final_left_mm: 0.0082
      final_right_mm: 0.0056
      settling_left_s: 0.0
      settling_right_s: 0.0
      peak_left_mm: 1.4915
      peak_right_mm: 1.4708
    2:
      e_ss_left_mm: 1.4816
      e_ss_right_mm: 1.5131
      sync_max_mm: 0.3847
      sync_rms_mm: 0.0862
      final_left_mm: 0.0029
      final_right_mm: 0.0088
      settling_left_s: 0.0
      settling_right_s: 0.0
      peak_left_mm: 1.4816
      peak_right_mm: 1.5131
params:
  smc_left:
    afc_step: 0.0
    c1: 30.0
    c2: 30.0
    k0: 2.4
    k1: 2.4
    observer_bandwidth: 40.0
    phi: 1.0
    smc_epsilon: 2.4
    smc_rate: 5.0
    sync_gain: 0.0002
    pid_kp: 3.6194492619736054
    pid_ki: 0.456435752708737
    pid_kd: 0.0002681684256962547
  smc_right:
    afc_step: 0.0
    c1: 30.0
    c2: 30.0
    k0: 2.4
    k1: 2.4
    observer_bandwidth: 40.0
    phi: 1.0
    smc_epsilon: 2.4
    smc_rate: 5.0
    sync_gain: 0.0002
    pid_kp: 3.6194492619736054
    pid_ki: 0.456435752708737
    pid_kd: 0.0002681684256962547
  synchroniser:
    afc_step: 0.0
    c1: 30.0
    c2: 30.0
    k0: 2.4
    k1: 2.4
    observer_bandwidth: 40.0
    phi: 1.0
    smc_epsilon: 2.4
    smc_rate: 5.0
    sync_gain: 0.0002
    pid_kp: 3.6194492619736054
    pid_ki: 0.456435752708737
    pid_kd: 0.0002681684256962547
