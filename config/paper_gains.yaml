# The paper's gains (Chen et al. 2025 §5.4) as a params overlay: load it after
# segment_lift.yaml (a second --params-file) to run the proposed method as published.
# In this project's SI plant they are far from optimal (see the comparison report).
/**/smc_left:
  ros__parameters: {c1: 30.0, c2: 30.0, k0: 2.4, k1: 2.4, phi: 1.0, observer_bandwidth: 40.0,
                    sync_gain: 2.0e-4, afc_step: 0.0}
/**/smc_right:
  ros__parameters: {c1: 30.0, c2: 30.0, k0: 2.9, k1: 2.9, phi: 1.0, observer_bandwidth: 40.0,
                    sync_gain: 2.0e-4, afc_step: 0.0}
/**/synchroniser:
  ros__parameters: {sync_gain: 2.0e-4, sync_eta_p: 0.01, sync_eta_i: 0.01, sync_eta_d: 0.0}
