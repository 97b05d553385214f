"""The filter stage in front of the lift manager: impossible readings, a lost sensor."""
from __future__ import annotations

import numpy as np

from segment_lift_ros.core.filtering import KalmanConfig
from segment_lift_ros.core.stages.filter import FilterStage
from segment_lift_ros.core.stages.supervisor import LiftSupervisor, SupervisorConfig

P = 10_000_000   # ns, 10 ms loop


def _slow_sensor_stage() -> FilterStage:
    # the slow_sensor scenario's filter: 10 Hz sensor held between samples, q = 1e-5
    return FilterStage(KalmanConfig(sensor_period=0.1, process_noise=1e-5))


def test_a_10hz_spike_below_the_stroke_neither_moves_the_estimate_nor_faults_the_hold():
    stage = _slow_sensor_stage()
    supervisor = LiftSupervisor(SupervisorConfig(enable_on_start=True, output_timeout_periods=0))
    lowest = []
    for k in range(300):
        reading = 0.0 + 2e-5 * np.sin(k)              # holding at the bottom, noise
        if 100 <= k < 110:                             # one sensor sample, held 10 loop steps
            reading = -0.0057
        position, _ = stage.step(k * P, np.full(2, reading), np.ones(2, bool), k * P)
        supervisor.step(k * P, position, k * P)
        lowest.append(position.min())
    assert min(lowest) > -2e-4                         # the estimate stayed within 0.2 mm
    assert supervisor.state.value == 'HOLDING'         # no false position FAULT
    assert stage.per_cylinder['invalid'].tolist() == [1, 1]


def test_a_lost_sensor_turns_the_output_nan_and_the_lift_manager_faults():
    stage = FilterStage(KalmanConfig(), max_invalid=10)
    supervisor = LiftSupervisor(SupervisorConfig(enable_on_start=True, output_timeout_periods=0))
    outputs = []
    for k in range(40):
        reading = np.full(2, 0.1) if k < 20 else np.array([np.nan, 0.1])  # left lost at 20
        position, _ = stage.step(k * P, reading, np.isfinite(reading), k * P)
        outputs.append(position[0])
        if np.all(np.isfinite(position)):
            supervisor.step(k * P, position, k * P)
        else:
            supervisor.bad_measurement('position contains NaN (sensor lost)')
    assert np.all(np.isfinite(outputs[:29]))           # 9 predictions bridge a short dropout
    assert np.all(np.isnan(outputs[29:]))              # the 10th unusable sample: lost
    assert supervisor.state.value == 'FAULT'
    assert 'sensor lost' in supervisor.machine.fault_reason
