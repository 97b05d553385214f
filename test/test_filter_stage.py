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


def _defaults() -> dict:
    from segment_lift_ros.core.stages.filter import FILTER_PARAMETERS, RANGE_PARAMETERS
    return {p.name: p.default for p in FILTER_PARAMETERS + RANGE_PARAMETERS}


def test_filter_settings_validate_the_live_set_and_name_what_is_wrong():
    import pytest

    from segment_lift_ros.core.stages.filter import filter_settings
    settings = filter_settings(dict(_defaults(), measurement_noise=1e-4, max_invalid=3))
    assert settings.config.measurement_noise == 1e-4
    assert settings.position_range == (-0.005, 1.205)
    assert settings.max_invalid == 3
    with pytest.raises(ValueError, match='position_min 0.5 must be below position_max 0.4'):
        filter_settings(dict(_defaults(), position_min=0.5, position_max=0.4))
    with pytest.raises(ValueError, match='missing filter parameters'):
        filter_settings({'model': 'ca'})
    with pytest.raises((ValueError, TypeError)):
        filter_settings(dict(_defaults(), model='xx'))


def test_apply_changes_the_stroke_from_the_next_step_and_reports_a_new_tuning():
    from segment_lift_ros.core.stages.filter import filter_settings
    stage = FilterStage()
    assert not stage.apply(filter_settings(dict(_defaults(), position_max=0.5)))
    stage.step(0, np.full(2, 0.1), np.ones(2, bool))
    stage.step(P, np.full(2, 0.6), np.ones(2, bool))      # beyond the new stroke: missing
    assert stage.per_cylinder['invalid'].tolist() == [1, 1]
    assert stage.apply(filter_settings(dict(_defaults(), gate_sigma=4.0)))
    assert stage.config.gate_sigma == 4.0


def test_status_content_warns_on_counts_grown_since_the_last_status():
    from segment_lift_ros.core.stages.filter import status_content
    stage = FilterStage()
    joints = ('left', 'right')
    level, message, values = status_content(stage, stage.counts({'messages': 0}), {}, '', joints)
    assert (level, message) == (0, 'waiting for measurements')
    for k in range(3):
        stage.step(k * P, np.full(2, 0.1), np.ones(2, bool))
    stage.step(3 * P, np.full(2, 0.5), np.ones(2, bool))  # a 400 mm spike: rejected
    first = stage.counts({'messages': 4})
    level, message, values = status_content(stage, first, {}, 'spike: x', joints)
    assert (level, message) == (1, 'since last status: 2 rejected spikes')
    assert values['rejected_left'] == '1' and values['rejected'] == '2'
    assert values['last_problem'] == 'spike: x'
    assert abs(float(values['position_left']) - 0.1) < 1e-3
    stage.step(4 * P, np.full(2, 0.1), np.ones(2, bool))
    level, message, _ = status_content(stage, stage.counts({'messages': 5}), first, '', joints)
    assert (level, message) == (0, 'ok')
