"""Core estimators (paper §3.2, docs/design.md §5.2): bias, bias compensation, outliers, tracking,
numerical robustness. No ROS."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.signal import lfilter

from segment_lift_ros.core.identification import (
    METHODS, ArxStructure, EstimatorConfig, RegressorBuffer, make_estimator, predict_one_step,
    run_estimator, simulate, simulation_fit)

# A known third-order ARX system: poles 0.9 and 0.6 ± 0.3j, b1 = 0.5.
A_TRUE = np.array([-2.1, 1.58, -0.45])
B_TRUE = 0.5
THETA_TRUE = np.r_[A_TRUE, B_TRUE]


def prbs(n: int, hold: int, rng: np.random.Generator) -> np.ndarray:
    """±1 pseudo-random binary input held for ``hold`` samples."""
    return np.repeat(rng.choice([-1.0, 1.0], size=n // hold + 1), hold)[:n]


def arx_output(u: np.ndarray, a=A_TRUE, b=B_TRUE, d=0.0) -> np.ndarray:
    """Noise-free output of y(k) + a1 y(k-1) + a2 y(k-2) + a3 y(k-3) = b u(k-1) + d."""
    return lfilter([0.0, b], np.r_[1.0, a], u + d / b)


def relative_errors(theta: np.ndarray, truth: np.ndarray = THETA_TRUE) -> np.ndarray:
    return np.abs(theta[:truth.size] - truth) / np.abs(truth)


@pytest.fixture(scope='module')
def noisy_record():
    """20,000 samples; white measurement noise on the output (σ = 0.3, output std ≈ 8),
    so the equation error A(q)v is coloured; and a copy with 1 % spikes of ±20σ."""
    rng = np.random.default_rng(7)
    n = 20_000
    u = prbs(n, 5, rng)
    y = arx_output(u) + 0.3 * rng.standard_normal(n)
    spikes = y.copy()
    idx = rng.choice(n, size=n // 100, replace=False)
    spikes[idx] += rng.choice([-1.0, 1.0], size=idx.size) * 20 * 0.3
    return u, y, spikes


CONFIG = EstimatorConfig(forgetting_factor=0.9999, window=20)


@pytest.fixture(scope='module')
def estimates(noisy_record):
    u, y, spikes = noisy_record
    return {method: (run_estimator(method, u, y, CONFIG, keep_history=False).theta,
                     run_estimator(method, u, spikes, CONFIG, keep_history=False).theta)
            for method in METHODS}


def test_rls_is_biased_and_bias_compensation_recovers_true_parameters(estimates):
    table = ['method     a1       a2       a3       b1     max rel. err']
    for method, (theta, _) in estimates.items():
        table.append(f'{method:<9}' + ''.join(f'{v:9.4f}' for v in theta)
                     + f'   {relative_errors(theta).max():6.1%}')
    print('\n' + '\n'.join(table))
    # Errors-in-variables bias of plain least squares: far outside 5 %.
    assert relative_errors(estimates['rls'][0]).max() > 0.25
    for method in ('bcrls', 'improved'):
        errors = relative_errors(estimates[method][0])
        assert errors.max() < 0.05, (method, errors)


def test_improved_bcrls_degrades_least_with_outliers(estimates):
    worst = {m: relative_errors(with_spikes).max() for m, (_, with_spikes) in estimates.items()}
    print('\nmax relative error with 1 % outliers:', {m: f'{e:.1%}' for m, e in worst.items()})
    assert worst['improved'] < worst['bcrls'] < worst['rls']
    assert worst['improved'] < 0.05


def test_outlier_guard_limits_the_influence_of_spikes(noisy_record):
    u, y, spikes = noisy_record
    guarded = EstimatorConfig(forgetting_factor=0.9999, outlier_threshold=4.0)
    plain = run_estimator('bcrls', u, spikes, CONFIG, keep_history=False)
    result = run_estimator('bcrls', u, spikes, guarded, keep_history=False)
    # The innovation std is ≈ σ·sqrt(1 + Σa²) ≈ 0.85, so ±6 spikes are ≈ 7 of it: most
    # of the 200 are caught, almost none of the Gaussian samples (4σ: 6e-5 two-sided).
    spike_count = len(u) // 100
    assert 0.8 * spike_count < result.estimator.state.outliers < 1.2 * spike_count
    assert relative_errors(result.theta).max() < 0.5 * relative_errors(plain.theta).max()
    assert relative_errors(result.theta).max() < 0.05


@pytest.mark.parametrize('method', METHODS)
def test_forgetting_factor_tracks_a_parameter_step(method):
    rng = np.random.default_rng(3)
    n = 8_000
    u = prbs(n, 4, rng)
    a_after = np.array([-1.9, 1.25, -0.30])      # poles 0.75 and 0.575 ± 0.2j
    first = arx_output(u[:n // 2])
    # Continue the second system from the first one's state (same output history).
    zi_y = first[-1:-4:-1]
    from scipy.signal import lfiltic
    zi = lfiltic([0.0, B_TRUE], np.r_[1.0, a_after], zi_y, u[n // 2 - 1::-1][:1])
    second, _ = lfilter([0.0, B_TRUE], np.r_[1.0, a_after], u[n // 2:], zi=zi)
    y = np.concatenate([first, second]) + 0.01 * rng.standard_normal(n)
    truth_after = np.r_[a_after, B_TRUE]
    tracking = run_estimator(method, u, y, EstimatorConfig(forgetting_factor=0.995, window=5))
    frozen = run_estimator(method, u, y, EstimatorConfig(forgetting_factor=1.0, window=5))
    half = n // 2 - 3                               # history row of sample n/2
    assert relative_errors(tracking.history[half - 1]).max() < 0.05
    assert relative_errors(tracking.theta, truth_after).max() < 0.05
    # Without forgetting the estimate settles between the two systems.
    assert relative_errors(frozen.theta, truth_after).max() > 0.10


@pytest.mark.parametrize('method', METHODS)
def test_anti_windup_bounds_covariance_when_excitation_vanishes(method):
    rng = np.random.default_rng(5)
    n = 3_000
    u = prbs(n, 5, rng)
    u[1000:2500] = 0.0                          # no excitation: the output settles to zero
    y = arx_output(u) + 1e-3 * rng.standard_normal(n)
    config = EstimatorConfig(forgetting_factor=0.98, window=5, p0=100.0)
    est = make_estimator(method, config)
    phi_all, target = config.structure.regressors(u, y)
    traces = []
    for phi, yk in zip(phi_all, target):
        est.update(phi, yk)
        traces.append(est.trace_p)
    # 1,500 idle samples at λ = 0.98 would grow P by 0.98^-1500 ≈ 1e13 without the guard.
    # Forgetting pauses above the cap, so one step can overshoot it by 1/λ at most.
    assert max(traces) <= config.trace_cap / config.forgetting_factor * (1 + 1e-9)
    assert est.state.frozen > 0
    assert np.all(np.linalg.eigvalsh(est.state.P) > 0)
    assert relative_errors(est.theta).max() < 0.05   # re-converged after excitation returned


@pytest.mark.slow
def test_covariance_stays_symmetric_positive_definite_over_an_hour_of_data():
    """One hour at 100 Hz: excitation bursts and long holds with sensor noise only."""
    rng = np.random.default_rng(11)
    n = 360_000
    u = prbs(n, 5, rng)
    for start in range(0, n, 60_000):             # 10 min cycles: 2 min excited, 8 min hold
        u[start + 12_000:start + 60_000] = 0.0
    y = arx_output(u) + 0.05 * rng.standard_normal(n)
    config = EstimatorConfig(forgetting_factor=0.999, window=20, min_input_std=0.1)
    result = run_estimator('improved', u, y, config, keep_history=False)
    state = result.estimator.state
    P = state.P
    assert np.allclose(P, P.T, rtol=0, atol=1e-12 * np.abs(P).max())
    assert np.linalg.eigvalsh(P)[0] > 0
    assert state.p_resets == 0
    assert state.gated > 0.7 * n                   # the holds were not learnt from
    assert relative_errors(result.theta).max() < 0.05


def test_excitation_gate_keeps_the_model_through_a_noise_only_hold():
    rng = np.random.default_rng(12)
    n = 12_000
    u = prbs(n, 5, rng)
    u[4_000:] = 0.0                                 # long hold: only sensor noise remains
    y = arx_output(u) + 0.05 * rng.standard_normal(n)
    base = EstimatorConfig(forgetting_factor=0.998, window=20)
    gated = run_estimator('improved', u, y, replace(base, min_input_std=0.1), keep_history=False)
    ungated = run_estimator('improved', u, y, base, keep_history=False)
    assert relative_errors(gated.theta).max() < 0.05
    assert relative_errors(ungated.theta).max() > 0.2     # forgot the model in the hold


def test_regressor_buffer_streams_the_batch_regressors():
    structure = ArxStructure(na=3, nb=2, delay=2, estimate_d=True)
    rng = np.random.default_rng(0)
    u, y = rng.standard_normal(50), rng.standard_normal(50)
    batch, target = structure.regressors(u, y)
    buffer = RegressorBuffer(structure)
    streamed = [buffer.push(y[k], u[k - 1] if k > 0 else None) for k in range(50)]
    assert all(phi is None for phi in streamed[:3])
    assert np.array_equal(np.array(streamed[3:]), batch)
    assert np.array_equal(target, y[3:])


def test_configurable_order_delay_and_disturbance():
    """Second order, two input taps, delay 2, constant disturbance d."""
    rng = np.random.default_rng(2)
    structure = ArxStructure(na=2, nb=2, delay=2, estimate_d=True)
    a, b, d = np.array([-1.5, 0.7]), np.array([0.3, 0.2]), 0.05
    u = prbs(5_000, 3, rng)
    y = lfilter(np.r_[0.0, 0.0, b], np.r_[1.0, a], u) + lfilter([1.0], np.r_[1.0, a],
                                                                  np.full(u.size, d))
    truth = np.r_[a, b, d]
    for method in METHODS:
        theta = run_estimator(method, u, y, EstimatorConfig(structure=structure, window=5,
                                                            forgetting_factor=1.0)).theta
        assert np.allclose(theta, truth, rtol=1e-3, atol=1e-4), (method, theta)


def test_simulation_with_true_parameters_reproduces_noise_free_output():
    rng = np.random.default_rng(4)
    u = prbs(2_000, 5, rng)
    y = arx_output(u)
    assert np.allclose(simulate(THETA_TRUE, u, y), y, atol=1e-9)
    assert np.allclose(predict_one_step(THETA_TRUE, u, y), y, atol=1e-9)
    assert simulation_fit(THETA_TRUE, u, y) > 0.999999
    assert simulation_fit(THETA_TRUE * np.r_[1, 1, 1, 1.2], u, y) < 0.9


@pytest.mark.parametrize('method', METHODS)
def test_bad_sample_is_refused_and_changes_nothing(method):
    est = make_estimator(method, EstimatorConfig(window=3))
    est.update(np.array([0.1, 0.2, 0.3, 1.0]), 0.4)
    before = (est.theta, est.state.P.copy(), est.state.samples)
    with pytest.raises(ValueError):
        est.update(np.array([0.1, np.nan, 0.3, 1.0]), 0.4)
    with pytest.raises(ValueError):
        est.update(np.array([0.1, 0.2, 0.3]), 0.4)
    assert np.array_equal(est.theta, before[0]) and np.array_equal(est.state.P, before[1])
    assert est.state.samples == before[2]
    est.reset()
    assert est.state.samples == 0 and np.all(est.theta == 0)


@pytest.mark.parametrize('method', METHODS)
def test_input_scaling_changes_numerics_not_the_estimate(method):
    """u in A (±10 mA) with u_scale = 0.04 A identifies b1 in m/A like unit-scale data."""
    rng = np.random.default_rng(6)
    u = 0.01 * prbs(4_000, 5, rng)
    y = arx_output(u, b=20.0) + 1e-3 * rng.standard_normal(u.size)
    config = EstimatorConfig(forgetting_factor=1.0, window=5, u_scale=0.04, p0=1e8)
    theta = run_estimator(method, u, y, config, keep_history=False).theta
    if method != 'rls':
        assert relative_errors(theta, np.r_[A_TRUE, 20.0]).max() < 0.05
    # The same record with u in units of 10 mA and u_scale = 4: the same internal numbers.
    unit = run_estimator(method, u / 0.01, y, replace(config, u_scale=4.0),
                         keep_history=False).theta
    assert np.allclose(theta[:3], unit[:3], rtol=1e-9)
    assert np.isclose(theta[3] * 0.01, unit[3], rtol=1e-9)


# --- the offline tool: segment-lift identify ---------------------------------------------

def cylinder_theta(omega_h: float, velocity_gain: float, dt: float = 0.01) -> np.ndarray:
    """Model (7) of an integrating cylinder K_v ω²/(s(s² + 1.6ωs + ω²)) sampled at dt."""
    from segment_lift_ros.core.model_conversion import ContinuousModel, continuous_to_discrete
    den = np.polymul([1.0, 0.0], [1.0, 1.6 * omega_h, omega_h ** 2])
    return continuous_to_discrete(ContinuousModel(den[3], den[2], den[1],
                                                  velocity_gain * omega_h ** 2), dt)


TOOL_TRUTH = {'left': dict(omega=2 * np.pi * 5, velocity_gain=5.0),
              'right': dict(omega=2 * np.pi * 8, velocity_gain=4.0)}


@pytest.fixture(scope='module')
def cylinder_record():
    """60 s at 100 Hz: ±5 mA PRBS (held 0.1 s) into both cylinders, 0.05 mm sensor noise."""
    rng = np.random.default_rng(0)
    n, dt = 6_000, 0.01
    t = np.arange(n) * dt
    columns = [t]
    for side in ('left', 'right'):
        theta = cylinder_theta(TOOL_TRUTH[side]['omega'], TOOL_TRUTH[side]['velocity_gain'])
        u = np.repeat(rng.choice([-0.005, 0.005], size=n // 10 + 1), 10)[:n]
        y = 0.3 + lfilter([0.0, theta[3]], np.r_[1.0, theta[:3]], u)
        columns += [u, y + 5e-5 * rng.standard_normal(n)]
    return np.column_stack(columns)


def write_csv(path, record):
    np.savetxt(path, record, delimiter=',', header='t,u_left,y_left,u_right,y_right',
               comments='')
    return path


def write_bag(path, record, namespace='/lift'):
    """filtered/displacement (position) and valve_command (effort, stamp of the measurement
    it answers, logged 1 ms later), as the suite records them."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore
    ts = get_typestore(Stores.ROS2_JAZZY)
    T = ts.types
    t0 = 1_000_000_000

    def joint_state(ns, **fields):
        header = T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](
            sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000), frame_id='')
        values = {k: np.ascontiguousarray(fields.get(k, ()), dtype=np.float64)
                  for k in ('position', 'velocity', 'effort')}
        return T['sensor_msgs/msg/JointState'](
            header=header, name=['right_cylinder', 'left_cylinder'], **values)

    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        cy = w.add_connection(f'{namespace}/filtered/displacement', 'sensor_msgs/msg/JointState',
                              typestore=ts)
        cu = w.add_connection(f'{namespace}/valve_command', 'sensor_msgs/msg/JointState',
                              typestore=ts)
        for t, u_l, y_l, u_r, y_r in record:
            ns = t0 + int(round(t * 1e9))
            # Joint order reversed in the messages: matched by name.
            w.write(cy, ns, ts.serialize_cdr(joint_state(ns, position=[y_r, y_l]),
                                             'sensor_msgs/msg/JointState'))
            w.write(cu, ns + 1_000_000, ts.serialize_cdr(joint_state(ns, effort=[u_r, u_l]),
                                                         'sensor_msgs/msg/JointState'))
    return path


def test_identify_tool_on_csv_recovers_the_cylinders_and_writes_outputs(cylinder_record,
                                                                        tmp_path, capsys):
    import json

    import yaml

    from segment_lift_ros.tools import identify
    csv = write_csv(tmp_path / 'run.csv', cylinder_record)
    code = identify.main([str(csv), '--json', str(tmp_path / 'est.json'),
                          '--params', str(tmp_path / 'params.yaml'),
                          '--plot-dir', str(tmp_path / 'plots')])
    out = capsys.readouterr().out
    print(out)
    assert code == 0
    assert 'free-run mm' in out and 'improved' in out
    estimates = json.loads((tmp_path / 'est.json').read_text())
    assert set(estimates) == {'left', 'right'}
    for side in estimates:
        assert set(estimates[side]) == set(METHODS)
        for values in estimates[side].values():
            assert list(values) == ['a1', 'a2', 'a3', 'b1', 'd']
    params = yaml.safe_load((tmp_path / 'params.yaml').read_text())
    for side, truth in TOOL_TRUTH.items():
        nominal = params[f'/**/smc_{side}']['ros__parameters']
        # The controller's model: speed per ampere within 5 %, bandwidth within 10 %.
        assert nominal['velocity_gain'] == pytest.approx(truth['velocity_gain'], rel=0.05)
        assert nominal['model_bandwidth'] == pytest.approx(truth['omega'], rel=0.10)
    assert (tmp_path / 'plots' / 'identification_left.png').stat().st_size > 10_000


def test_identify_tool_reads_a_bag_like_the_csv(cylinder_record, tmp_path):
    from segment_lift_ros.tools import identify
    from_csv = identify.load(write_csv(tmp_path / 'run.csv', cylinder_record))
    from_bag = identify.load(write_bag(tmp_path / 'bag', cylinder_record), dt=0.01)
    assert from_bag.dt == from_csv.dt == pytest.approx(0.01)
    n = min(len(from_csv.t), len(from_bag.t))
    assert n >= len(cylinder_record) - 1
    assert np.allclose(from_bag.y[:n], from_csv.y[:n], atol=1e-12)
    assert np.allclose(from_bag.u[:n], from_csv.u[:n], atol=1e-12)
    results = identify.identify(from_bag, methods=('improved',))
    assert results['left']['improved'].valid and results['right']['improved'].valid


def test_identify_tool_improved_beats_rls_on_held_back_data(cylinder_record, tmp_path):
    from segment_lift_ros.tools import identify
    data = identify.load(write_csv(tmp_path / 'run.csv', cylinder_record))
    results = identify.identify(data)
    for side in ('left', 'right'):
        assert results[side]['improved'].rmse_free_run < results[side]['rls'].rmse_free_run


def test_identify_tool_refuses_bad_input_and_writes_nothing(tmp_path, capsys):
    from segment_lift_ros.tools import identify
    bad = tmp_path / 'bad.csv'
    bad.write_text('t,u_left,y_left\n0,0,0\n0.01,0,0\n')
    assert identify.main([str(bad), '--json', str(tmp_path / 'e.json')]) == 1
    assert 'lacks columns' in capsys.readouterr().err
    assert not (tmp_path / 'e.json').exists()
    assert identify.main([str(tmp_path / 'missing_bag')]) == 1
    assert identify.main([str(bad), '--methods', 'lms']) == 2


def test_effective_current_removes_the_dead_zone():
    from segment_lift_ros.core.identification import effective_current
    u = np.array([[-0.01, 0.002], [0.003, -0.0035], [0.0, 0.04]])
    out = effective_current(u, np.array([0.0032, 0.0032]))
    assert np.allclose(out, [[-0.0068, 0.0], [0.0, -0.0003], [0.0, 0.0368]])
    with pytest.raises(ValueError):
        effective_current(u, -0.001)
