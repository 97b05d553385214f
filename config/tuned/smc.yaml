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
  design: evaluation 1 = core.methods.DEFAULTS clipped into the box; evaluation 2
    = the previously tuned gains of this method (warm start); then scrambled Sobol
    (seed 1) up to budget//2; then Nelder-Mead (scipy, adaptive, bounded, maxfev =
    the rest) from the best; best of all kept
  date: '2026-12-14T00:26:50+00:00'
  best_cost: 0.892977
  best_evaluation: 238
  start_cost: 1192.250852
  evaluations: 240
  simulated_s: 15360.0
  wall_s: 195.0
metrics:
  cost_parts:
    1:
      e_ss_mm: 0.5462459046059215
      sync_max_mm: 0.2142843756312102
      final_mm: 0.022907593580716288
      settling_s: 0.0
      diverged: false
    2:
      e_ss_mm: 0.5878122963719279
      sync_max_mm: 0.35525956753828086
      final_mm: 0.018268009776256533
      settling_s: 0.0
      diverged: false
  per_seed:
    1:
      e_ss_left_mm: 0.5045
      e_ss_right_mm: 0.5462
      sync_max_mm: 0.2143
      sync_rms_mm: 0.0527
      final_left_mm: 0.001
      final_right_mm: 0.0229
      settling_left_s: 0.0
      settling_right_s: 0.0
      peak_left_mm: 0.5045
      peak_right_mm: 0.5462
    2:
      e_ss_left_mm: 0.5256
      e_ss_right_mm: 0.5878
      sync_max_mm: 0.3553
      sync_rms_mm: 0.0561
      final_left_mm: 0.008
      final_right_mm: 0.0183
      settling_left_s: 0.0
      settling_right_s: 0.0
      peak_left_mm: 0.5256
      peak_right_mm: 0.5878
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
    c1: 2999.9999999999977
    c2: 43.317391741216
    smc_epsilon: 96421.27118830022
    smc_rate: 202.46761628520701
    observer_bandwidth: 109.5527048228571
  smc_right:
    afc_step: 0.0
    k0: 2.4
    k1: 2.4
    phi: 1.0
    pid_kd: 0.0
    pid_ki: 0.1
    pid_kp: 0.5
    sync_gain: 0.0002
    c1: 2999.9999999999977
    c2: 43.317391741216
    smc_epsilon: 96421.27118830022
    smc_rate: 202.46761628520701
    observer_bandwidth: 109.5527048228571
  synchroniser:
    afc_step: 0.0
    k0: 2.4
    k1: 2.4
    phi: 1.0
    pid_kd: 0.0
    pid_ki: 0.1
    pid_kp: 0.5
    sync_gain: 0.0002
    c1: 2999.9999999999977
    c2: 43.317391741216
    smc_epsilon: 96421.27118830022
    smc_rate: 202.46761628520701
    observer_bandwidth: 109.5527048228571
