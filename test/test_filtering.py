"""Unit tests of core/filtering.py: spike gating and the per-cylinder Kalman filter (no ROS)."""
from __future__ import annotations

import numpy as np
import pytest

from segment_lift_ros.core.filtering import (DisplacementKalman, KalmanConfig, Outcome,
                                             filter_series, transition)

DT = 0.01          # loop period (s), 100 Hz
SIGMA = 5e-5       # sensor noise std (m): the default measurement_noise
SPEED = 0.007      # ramp speed (m/s): the paper's loaded bench test, 7 mm/s


def ramp(duration: float = 3.0, seed: int = 0, speed: float = SPEED, y0: float = 0.1):
    """Time (s), true and measured displacement (m) of a constant-speed lift."""
    t = np.arange(0.0, duration, DT)
    truth = y0 + speed * t
    measured = truth + np.random.default_rng(seed).normal(0.0, SIGMA, t.size)
    return t, truth, measured


def held(t: np.ndarray, values: np.ndarray, period: float) -> np.ndarray:
    """What a plant that repeats the last sensor sample sends at each loop stamp."""
    steps = int(round(period / DT))
    index = (np.round(t / DT).astype(int) // steps) * steps
    return values[index]


def test_transition_matrices_propagate_constant_velocity_and_acceleration_exactly():
    F, Qn = transition('cv', 0.1)
    np.testing.assert_allclose(F @ [1.0, 2.0], [1.2, 2.0])
    np.testing.assert_allclose(Qn, [[0.1 ** 3 / 3, 0.1 ** 2 / 2], [0.1 ** 2 / 2, 0.1]])
    F, Qn = transition('ca', 0.1)
    np.testing.assert_allclose(F @ [1.0, 2.0, 4.0], [1.0 + 0.2 + 0.02, 2.4, 4.0])
    assert np.all(np.linalg.eigvalsh(Qn) > 0)


def test_spike_of_20mm_on_ramp_is_rejected_and_estimate_stays_on_truth():
    t, truth, z = ramp()
    k_spike = 150
    z[k_spike] += 0.020
    kf = DisplacementKalman(KalmanConfig(initial_position=0.1))
    pos = np.empty(t.size)
    outcomes = []
    for k in range(t.size):
        pos[k] = kf.step(t[k], [z[k], z[k]])[0][0]
        outcomes.append(Outcome(kf.last_outcome[0]))
    assert outcomes[k_spike] == Outcome.REJECTED
    assert outcomes.count(Outcome.REJECTED) == 1
    assert kf.counts.rejected.tolist() == [1, 1]
    settled = t >= 0.5
    # Steady-state position std is ~0.015 mm; 0.2 mm leaves no room for a spike leak.
    assert np.max(np.abs(pos[settled] - truth[settled])) < 0.2e-3

    # Without the gate the same spike drags the estimate by K_p*20 mm >> 0.2 mm.
    ungated, _, _ = filter_series(t, z, KalmanConfig(initial_position=0.1, gate_sigma=1e12))
    assert np.max(np.abs(ungated[settled, 0] - truth[settled])) > 0.2e-3


@pytest.mark.parametrize('model, process_noise, bound', [
    ('ca', None, 1.0e-3),     # default 3e-5: worst 0.73 mm/s over 100 seeds
    ('ca', 3e-7, 0.3e-3),     # smooth tuning: ≈ 0.09 mm/s std
    ('cv', 3e-8, 0.3e-3)])    # ≈ 0.08 mm/s std
@pytest.mark.parametrize('seed', range(4))
def test_velocity_estimate_on_7mm_per_s_ramp_within_bound_after_1s(model, process_noise, bound,
                                                                   seed):
    t, truth, z = ramp(seed=seed)
    right_truth = 0.5 - 0.004 * t        # right cylinder lowering at 4 mm/s at the same time
    z_right = right_truth + np.random.default_rng(100 + seed).normal(0.0, SIGMA, t.size)
    config = KalmanConfig(model=model) if process_noise is None else KalmanConfig(
        model=model, process_noise=process_noise)
    pos, vel, accepted = filter_series(t, np.c_[z, z_right], config)
    after = t >= 1.0
    assert accepted.all()
    assert np.max(np.abs(vel[after, 0] - SPEED)) < bound
    assert np.max(np.abs(vel[after, 1] + 0.004)) < bound
    assert np.max(np.abs(pos[after, 1] - right_truth[after])) < 0.1e-3


def test_real_30mm_step_is_followed_after_max_rejections_samples():
    t, truth, z = ramp()
    k_step = 120
    truth = truth + np.where(np.arange(t.size) >= k_step, 0.030, 0.0)
    z = z + np.where(np.arange(t.size) >= k_step, 0.030, 0.0)
    config = KalmanConfig(initial_position=0.1, max_rejections=5)
    kf = DisplacementKalman(config)
    pos, vel, outcomes = np.empty(t.size), np.empty(t.size), []
    for k in range(t.size):
        p, v, _ = kf.step(t[k], [z[k], z[k]])
        pos[k], vel[k] = p[0], v[0]
        outcomes.append(Outcome(kf.last_outcome[0]))
    n = config.max_rejections
    assert outcomes[k_step:k_step + n] == [Outcome.REJECTED] * n
    assert outcomes[k_step + n] == Outcome.REINITIALISED
    assert all(o == Outcome.ACCEPTED for o in outcomes[k_step + n + 1:])
    # While rejecting, the estimate carries on along the old ramp.
    old_line = 0.1 + SPEED * t[k_step:k_step + n]
    assert np.max(np.abs(pos[k_step:k_step + n] - old_line)) < 0.2e-3
    # From the re-initialisation on it is back on the (shifted) truth ...
    after = slice(k_step + n, None)
    assert np.max(np.abs(pos[after] - truth[after])) < 0.2e-3
    # ... and the velocity was not lost: the slope of 6 samples at 0.05 mm has std ≈ 1.2 mm/s.
    assert abs(vel[k_step + n] - SPEED) < 4e-3
    assert np.max(np.abs(vel[k_step + n + 100:] - SPEED)) < 1.0e-3      # default q: 0.73 mm/s
    assert kf.counts.reinitialised.tolist() == [1, 1]


def test_nan_or_masked_sample_returns_the_prediction_and_keeps_the_other_cylinder():
    t, truth, z = ramp(duration=1.5)
    kf = DisplacementKalman(KalmanConfig(initial_position=0.1))
    for k in range(100):
        kf.step(t[k], [z[k], z[k]])
    expected_pos, expected_vel = kf.predict(t[100])
    pos, vel, accepted = kf.step(t[100], [np.nan, z[100]])
    assert accepted.tolist() == [False, True]
    assert kf.last_outcome.tolist() == [Outcome.INVALID, Outcome.ACCEPTED]
    assert pos[0] == pytest.approx(expected_pos[0], abs=1e-12)
    assert vel[0] == pytest.approx(expected_vel[0], abs=1e-12)
    assert abs(pos[0] - truth[100]) < 0.1e-3

    expected_pos, _ = kf.predict(t[101])
    pos, _, accepted = kf.step(t[101], [z[101], z[101]], valid_mask=[True, False])
    assert accepted.tolist() == [True, False]
    assert pos[1] == pytest.approx(expected_pos[1], abs=1e-12)
    pos, _, accepted = kf.step(t[102], [np.inf, -np.inf])
    assert not accepted.any()
    assert kf.counts.invalid.tolist() == [2, 2]
    assert np.all(np.isfinite(pos))


def test_held_samples_with_sensor_period_0p1s_give_velocity_within_1mm_per_s():
    t, truth, z = ramp(duration=4.0)
    z_held = held(t, z, 0.1)
    pos, vel, accepted = filter_series(t, np.c_[z_held, z_held],
                                       KalmanConfig(sensor_period=0.1, initial_position=0.1))
    after = t >= 1.0
    # One measurement update per 0.1 s, predictions in between.
    assert accepted[:, 0].sum() == 40
    assert np.max(np.abs(vel[after, 0] - SPEED)) < 1e-3
    # Position is predicted between samples, not held: no 0.7 mm staircase.
    assert np.max(np.abs(pos[after, 0] - truth[after])) < 0.2e-3

    # Taking every held repeat as a new sample drags the estimate toward the staircase.
    naive_pos, _, _ = filter_series(t, z_held, KalmanConfig(initial_position=0.1))
    assert np.max(np.abs(naive_pos[after, 0] - truth[after])) > 0.2e-3


def test_sensor_period_uses_integer_ns_so_float_stamps_cross_on_time():
    kf = DisplacementKalman(KalmanConfig(sensor_period=0.1), n=1)
    stamps = [k * 0.1 for k in range(8)]     # 0.30000000000000004, 0.7000000000000001, ...
    for stamp in stamps:
        kf.step(stamp, [0.0])
        assert kf.last_outcome[0] != Outcome.HELD
    kf.step(stamps[-1] + 0.05, [0.0])
    assert kf.last_outcome[0] == Outcome.HELD


def test_repeated_or_backward_stamp_is_ignored_and_changes_nothing():
    kf = DisplacementKalman(KalmanConfig())
    kf.step(0.0, [0.1, 0.2])
    kf.step(0.01, [0.1001, 0.2001])
    x, P = kf.state.x.copy(), kf.state.P.copy()
    for stamp in (0.01, 0.005):
        pos, vel, accepted = kf.step(stamp, [0.5, 0.5])
        assert not accepted.any()
        assert kf.last_outcome.tolist() == [Outcome.IGNORED] * 2
        np.testing.assert_array_equal(kf.state.x, x)
        np.testing.assert_array_equal(kf.state.P, P)
        np.testing.assert_array_equal(pos, x[:, 0])
    assert kf.counts.ignored_steps == 2


def test_first_sample_initialises_and_reset_forgets():
    kf = DisplacementKalman(KalmanConfig(initial_position=0.05))
    pos, _, _ = kf.step(3.0, [np.nan, 0.3])
    assert pos.tolist() == [0.05, 0.3]
    assert kf.last_outcome.tolist() == [Outcome.INVALID, Outcome.INITIALISED]
    # A first sample far from initial_position is taken, not gated as a spike.
    kf.step(3.01, [0.9, 0.3])
    assert kf.last_outcome[0] == Outcome.INITIALISED
    assert kf.position[0] == 0.9
    kf.reset()
    assert kf.position.tolist() == [0.05, 0.05]
    assert kf.state.t is None and not kf.state.initialised.any()
    assert kf.counts.accepted.tolist() == [0, 0]


def test_live_reconfigure_keeps_state_unless_model_order_changes():
    kf = DisplacementKalman(KalmanConfig())
    kf.step(0.0, [0.1, 0.2])
    kf.configure(KalmanConfig(process_noise=1e-5))
    assert kf.position.tolist() == [0.1, 0.2]
    kf.configure(KalmanConfig(model='cv', process_noise=1e-7))
    assert kf.state.x.shape == (2, 2) and kf.state.t is None


@pytest.mark.parametrize('bad', [dict(model='kalman'), dict(measurement_noise=0.0),
                                 dict(process_noise=-1.0), dict(gate_sigma=float('nan')),
                                 dict(max_rejections=-1), dict(max_rejections=2.5),
                                 dict(sensor_period=-0.1), dict(initial_velocity_variance=0.0)])
def test_invalid_config_is_refused(bad):
    with pytest.raises(ValueError):
        KalmanConfig(**bad)


def test_wrong_shapes_and_stamps_are_refused_without_changing_state():
    kf = DisplacementKalman(KalmanConfig())
    kf.step(0.0, [0.1, 0.2])
    x = kf.state.x.copy()
    with pytest.raises(ValueError):
        kf.step(0.01, [0.1, 0.2, 0.3])
    with pytest.raises(ValueError):
        kf.step(0.01, [0.1, 0.2], valid_mask=[True])
    with pytest.raises(ValueError):
        kf.step(float('nan'), [0.1, 0.2])
    np.testing.assert_array_equal(kf.state.x, x)
    assert kf.state.t == 0.0


def test_change_detection_follows_a_sensor_of_unknown_phase_where_clock_lags():
    t, truth, z = ramp(duration=4.0)
    # The sensor samples at 0.04 + 0.1 k s (real time: its phase is not the stamps').
    sample_times = 0.04 + 0.1 * np.floor((t - 0.04) / 0.1 + 1e-9)
    index = np.clip(np.round(sample_times / DT).astype(int), 0, None)
    z_held = z[index]
    after = t >= 1.0
    errors = {}
    for detection in ('clock', 'change'):
        pos, vel, accepted = filter_series(t, z_held, KalmanConfig(   # the 10 Hz tuning
            sensor_period=0.1, sample_detection=detection, initial_position=0.1,
            process_noise=1e-5))
        errors[detection] = np.mean(pos[after, 0] - truth[after])
        if detection == 'change':
            assert accepted[:, 0].sum() == pytest.approx(40, abs=1)
            assert np.max(np.abs(pos[after, 0] - truth[after])) < 0.2e-3
            assert np.max(np.abs(vel[after, 0] - SPEED)) < 1e-3
    # clock takes each value 0.06 s late: a lag of v * 0.06 s = 0.42 mm.
    assert errors['clock'] == pytest.approx(-SPEED * 0.06, abs=0.1e-3)
    assert abs(errors['change']) < 0.05e-3       # noise std of the mean ~ 0.01 mm


def test_change_detection_still_updates_a_cylinder_at_rest_every_sensor_period():
    t = np.arange(0.0, 2.0, DT)
    z = np.full(t.size, 0.3)          # quantised sensor at rest: every sample reads the same
    _, _, accepted = filter_series(t, z, KalmanConfig(sensor_period=0.1,
                                                      sample_detection='change'))
    assert np.flatnonzero(accepted[:, 0]).tolist() == list(range(0, t.size, 10))


def jerk_limited_start(speed: float, duration: float = 4.0, accel: float = 0.05,
                       jerk: float = 0.5, start: float = 1.0):
    """Time (s), position (m), velocity (m/s): rest, then a jerk-limited start to ``speed``."""
    t = np.arange(0.0, duration, DT)
    a = v = 0.0
    velocity = np.empty(t.size)
    for k, tk in enumerate(t):
        dv = (speed if tk >= start else 0.0) - v
        target = np.clip(np.sign(dv) * np.sqrt(2 * jerk * abs(dv)), -accel, accel)
        a += np.clip(target - a, -jerk * DT, jerk * DT)
        v += a * DT
        velocity[k] = v
    return t, 0.1 + np.cumsum(velocity) * DT, velocity


@pytest.mark.parametrize('sensor_period, process_noise, max_lag', [
    (0.0, None, 0.25e-3),     # default tuning at 100 Hz: ≈ 0.20 mm peak lag
    (0.0, 3e-7, 1.0e-3),      # the earlier, smoother default: ≈ 0.84 mm
    (0.1, 1e-5, 1.5e-3),      # recommended 10 Hz tuning: ≈ 1.0 mm, no false rejections
])
def test_jerk_limited_20mm_per_s_start_is_followed_without_rejections(sensor_period,
                                                                      process_noise, max_lag):
    t, truth, _ = jerk_limited_start(0.020)
    z = truth + np.random.default_rng(3).normal(0.0, SIGMA, t.size)
    if sensor_period:
        z = held(t, z, sensor_period)
    config = KalmanConfig(initial_position=0.1, sensor_period=sensor_period,
                          **({} if process_noise is None else {'process_noise': process_noise}))
    kf = DisplacementKalman(config)
    pos = np.array([kf.step(t[k], [z[k], z[k]])[0][0] for k in range(t.size)])
    assert kf.counts.rejected[0] == 0
    assert np.max(np.abs(pos - truth)) < max_lag


def test_slow_tuning_at_10hz_gates_a_20mm_per_s_start_and_recovers():
    """The documented failure of a too-slow filter at 10 Hz: rejections, then re-init."""
    t, truth, _ = jerk_limited_start(0.020)
    z = held(t, truth + np.random.default_rng(3).normal(0.0, SIGMA, t.size), 0.1)
    kf = DisplacementKalman(KalmanConfig(initial_position=0.1, sensor_period=0.1,
                                         process_noise=3e-7))
    pos = np.array([kf.step(t[k], [z[k], z[k]])[0][0] for k in range(t.size)])
    assert kf.counts.rejected[0] >= kf.config.max_rejections
    assert kf.counts.reinitialised[0] >= 1
    assert np.max(np.abs(pos[-50:] - truth[-50:])) < 0.5e-3      # back on track at the end


@pytest.mark.parametrize('model, sensor_period, detection', [
    ('cv', 0.0, 'clock'), ('ca', 0.0, 'clock'), ('cv', 0.03, 'change'), ('ca', 0.03, 'clock')])
def test_the_steady_fast_path_gives_the_general_paths_numbers_bit_for_bit(
        model, sensor_period, detection, monkeypatch):
    """``_steady_step_kernel`` (predict, gate and update in one compiled call) against the
    general path on the same samples: a ramp with noise, 20 mm spikes on one cylinder (gated,
    then a re-initialisation after max_rejections), NaN samples, a masked one and, with a
    sensor period, held repeats. Every step's outputs and outcome and the whole state after
    it must be equal exactly, and the fast path must have been taken both ways (updated, and
    left for the general path), else this compares the general path with itself."""
    import segment_lift_ros.core.filtering as filtering
    rng = np.random.default_rng(11)
    t = np.arange(600) * 0.01
    y = np.stack([0.007 * t, 0.007 * t + 1e-3], axis=1) + rng.normal(0.0, 5e-5, (600, 2))
    if sensor_period:
        y = y[(np.arange(600) // 3) * 3]                 # a 30 ms sensor read every 10 ms
    y[100, 0] += 0.02                                   # one spike, gated
    y[300:, 1] += 0.03                                  # a real step: re-initialised
    y[399, 0] = np.nan                                  # a fresh sample at 30 ms too
    masks = [None] * 600
    masks[450] = [True, False]
    runs, taken = {}, []
    kernel = filtering._steady_step_kernel

    def counted(*args):
        out = kernel(*args)
        taken.append(out[2])
        return out
    monkeypatch.setattr(filtering, '_steady_step_kernel', counted)

    def snapshot(kf, out):
        s = kf.state
        return (np.concatenate(out), kf.last_outcome.copy(), s.x.copy(), s.P.copy(),
                s.initialised.copy(), s.consecutive_rejections.copy(), s.t, s.sample_index,
                s.last_reading.copy(), s.last_fresh.copy(), [list(r) for r in s.rejected_run],
                [getattr(s.counts, k).copy() for k in
                 ('accepted', 'rejected', 'invalid', 'held', 'reinitialised')],
                s.counts.ignored_steps)

    for fast in (False, True):
        monkeypatch.setattr(filtering, 'STEADY_FAST_PATH', fast)
        kf = DisplacementKalman(KalmanConfig(model=model, max_rejections=3,
                                             sensor_period=sensor_period,
                                             sample_detection=detection))
        runs[fast] = [snapshot(kf, kf.step(tk, yk, mk)) for tk, yk, mk in zip(t, y, masks)]
    def same(a, b) -> bool:
        if isinstance(a, list):
            return len(a) == len(b) and all(same(x, z) for x, z in zip(a, b))
        if isinstance(a, np.ndarray) and a.dtype.kind == 'f':
            return np.array_equal(a, b, equal_nan=True)
        return np.array_equal(a, b)
    for k, (a, b) in enumerate(zip(runs[False], runs[True])):
        assert all(same(field_a, field_b) for field_a, field_b in zip(a, b)), k
    counts = dict(zip(('accepted', 'rejected', 'invalid', 'held', 'reinitialised'),
                      runs[True][-1][11]))
    assert counts['rejected'].sum() >= 2 and counts['reinitialised'][1] >= 1
    assert counts['invalid'][0] >= 1
    assert sum(taken) >= (550 if not sensor_period else 150)
    assert len(taken) - sum(taken) >= 4


def test_the_steady_fast_path_is_the_common_step():
    """The fast path returns True (updated) for a quiet ramp and False for a spike, leaving
    the prediction for the general path."""
    from segment_lift_ros.core.filtering import _steady_step_kernel
    F, Q = np.array([[1.0, 0.01], [0.0, 1.0]]), np.eye(2) * 1e-9
    x, P = np.array([[0.1, 0.0], [0.1, 0.0]]), np.broadcast_to(np.eye(2) * 1e-8, (2, 2, 2)).copy()
    ok, rej = np.ones(2, dtype=bool), np.zeros(2, dtype=np.int64)
    _, _, updated = _steady_step_kernel(x, P, F, Q, np.array([0.1, 0.1]), 1e-8, 3.0, 2e-3, ok,
                                        rej)
    assert updated
    x_pred, P_pred, updated = _steady_step_kernel(x, P, F, Q, np.array([0.13, 0.1]), 1e-8, 3.0,
                                                  2e-3, ok, rej)
    assert not updated and np.array_equal(x_pred, x) and np.all(P_pred[:, 0, 0] > P[:, 0, 0])
