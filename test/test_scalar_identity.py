"""The batch hot path's scalar steps give bit for bit what their vectorised forms gave.

Each step was rewritten from numpy on the two cylinders to Python floats for speed (issue
12); the vectorised forms are kept in ``scalar_reference.py``. Both run side by side on
randomised inputs (demands spanning the dead zone's smoothing width to the rated current,
dithering holds, motions, NaN) and every output and state must be equal, not close.
"""
from __future__ import annotations

import numpy as np
import pytest

from segment_lift_ros.core.deadzone import DeadZoneCompensator
from segment_lift_ros.core.filtering import DisplacementKalman, KalmanConfig, Outcome
from segment_lift_ros.core.fused import dot3, gemm
from segment_lift_ros.core.observers import ExtendedStateObserver, _eso_step
from segment_lift_ros.core.synchronisation import SingleNeuronPID

from scalar_reference import (MatmulKalman, MatmulObserver, VectorDeadZone, VectorNeuron,
                              exact_fma, fma_chain_dot3)

W = 0.0032


def _demands(rng, n):
    """Demands (A) from well inside the smoothing width δ to the rated current, both signs,
    a few exact zeros."""
    u = rng.choice([-1.0, 1.0], size=(n, 2)) * 10.0 ** rng.uniform(-8, np.log10(0.04), (n, 2))
    u[rng.random((n, 2)) < 0.02] = 0.0
    return u


DEAD_ZONES = {
    'smooth': dict(width=[W, W]),
    'hysteresis': dict(width=[W, 0.8 * W], hysteresis=2e-5),
    'hold mode (shipped)': dict(width=[W, 0.7 * W], hold_hysteresis=2e-4, hold_side=1.0,
                                hold_band=1e-4, hold_dwell=0.05),
    'hold lowering, no band': dict(width=[W, W], hold_hysteresis=1e-4, hold_side=-1.0),
    'per direction': dict(width=[W, 0.5 * W], width_retract=[1.5 * W, 0.9 * W],
                          gain_extend=[1.0, 0.8], gain_retract=[0.7, 1.1], hold_hysteresis=2e-4,
                          hold_side=1.0, hold_band=2e-4, hold_dwell=0.03),
}


@pytest.mark.parametrize('name', sorted(DEAD_ZONES))
def test_scalar_dead_zone_inverse_is_bit_identical_to_the_vectorised_one(name):
    rng = np.random.default_rng(sorted(DEAD_ZONES).index(name))
    kwargs = {k: np.asarray(v) if isinstance(v, list) else v for k, v in DEAD_ZONES[name].items()}
    scalar, vector = DeadZoneCompensator(**kwargs), VectorDeadZone(**kwargs)
    demand = _demands(rng, 4000)
    # dithering holds around zero with small errors, motions with large ones, a few NaN
    holding = (np.arange(4000) // 300) % 2 == 1
    demand[holding] *= 1e-3
    error = np.where(holding[:, None], 1e-4 * rng.standard_normal((4000, 2)),
                     1e-3 * rng.standard_normal((4000, 2)))
    error[rng.random((4000, 2)) < 0.002] = np.nan
    demand[rng.random((4000, 2)) < 0.002] = np.nan
    entered = 0
    for k in range(4000):
        with_error = error[k] if k % 7 else None
        a = scalar.compensate(demand[k], bool(holding[k]), with_error)
        b = vector.compensate(demand[k], bool(holding[k]), with_error)
        assert a.shape == b.shape and np.array_equal(a, b, equal_nan=True), (k, a, b)
        assert np.array_equal(scalar._side, vector._side)
        assert list(scalar._holding) == vector._holding.tolist()
        entered += int(np.any(vector._holding))
    assert np.array_equal(scalar._error, vector._error, equal_nan=True)
    if kwargs.get('hold_hysteresis'):
        assert entered > 100          # the hold mode was exercised, not only the inverse


def test_scalar_dead_zone_takes_one_demand_for_both_cylinders_as_numpy_broadcasts():
    scalar, vector = DeadZoneCompensator(np.array([W, 0.5 * W])), VectorDeadZone(np.array([W, 0.5 * W]))
    for u in (1e-3, np.array([-2e-6]), np.array(3e-7)):
        assert np.array_equal(scalar.compensate(u), vector.compensate(u))
    with pytest.raises(ValueError):
        scalar.compensate(np.zeros(3))


NEURONS = {
    'valve coupling (paper rates)': dict(gain=2e-4, learning=(0.01, 0.01, 0.0)),
    'reference coupling, no integral': dict(gain=5e-5, learning=(0.01, 0.0, 0.0),
                                            initial_weights=(1.0, 0.0, 0.0), output_limit=0.002),
    'integral-heavy, capped': dict(gain=3e-4, gain_rate=1e-4, learning=(0.0, 0.5, 0.02),
                                   initial_weights=(0.1, 0.9, 0.0), integral_limit=0.5),
    'pure integral start': dict(initial_weights=(0.0, 1.0, 0.0), learning=(0, 0, 0)),
    'all weights zero': dict(initial_weights=(0.0, 0.0, 0.0), learning=(0, 0, 0)),
}


@pytest.mark.parametrize('name', sorted(NEURONS))
def test_scalar_single_neuron_is_bit_identical_to_the_vectorised_one(name):
    rng = np.random.default_rng(10 + sorted(NEURONS).index(name))
    scalar, vector = SingleNeuronPID(**NEURONS[name]), VectorNeuron(**NEURONS[name])
    # coupling errors (m): a slow drift, noise, bursts of centimetres, exact zeros, NaN, restarts
    error = (np.cumsum(rng.standard_normal(6000)) * 2e-6 + 1e-5 * rng.standard_normal(6000)
             + np.where(rng.random(6000) < 0.01, 0.05 * rng.standard_normal(6000), 0.0))
    error[rng.random(6000) < 0.01] = 0.0
    error[rng.random(6000) < 0.001] = np.nan
    saturated = 0
    for k, eps in enumerate(error.tolist()):
        if k % 1500 == 1499:
            scalar.reset()
            vector.reset()
        a, b = scalar.update(eps), vector.update(eps)
        assert type(a) is float and (a == b or (np.isnan(a) and np.isnan(b))), (k, a, b)
        assert np.array_equal(scalar.weights, vector.weights, equal_nan=True)
        assert scalar.integral == vector.integral or np.isnan(vector.integral)
        saturated += abs(b) == vector.output_limit
    assert saturated > 0 or name == "all weights zero"    # the anti-windup branch was taken


FILTERS = {
    'ca (shipped)': dict(),
    'cv': dict(model='cv', process_noise=1e-4),
    'ca, 10 Hz sensor': dict(sensor_period=0.1, process_noise=1e-5),
    'ca, slow, tight gate': dict(process_noise=1e-7, gate_sigma=3.0, gate_min_abs=2e-4,
                                 max_rejections=2),
}


@pytest.mark.parametrize('name', sorted(FILTERS))
def test_compiled_kalman_steps_are_bit_identical_to_the_matmul_form(name):
    """Lifts, holds, spikes (gated, re-initialised), dropouts of one cylinder (its update
    alone), NaN, stamps jittered off the grid (transitions for many dt)."""
    rng = np.random.default_rng(20 + sorted(FILTERS).index(name))
    config = KalmanConfig(**FILTERS[name])
    compiled, matmul = DisplacementKalman(config), MatmulKalman(config)
    n = 3000
    t = np.arange(n) * 0.01 + rng.uniform(-2e-4, 2e-4, n) * (rng.random(n) < 0.2)
    speed = np.where((np.arange(n) // 400) % 2 == 0, 0.007, -0.012)[:, None] * [1.0, 0.97]
    y = np.cumsum(speed * 0.01, axis=0) + 5e-5 * rng.standard_normal((n, 2))
    y[rng.random((n, 2)) < 0.01] += 0.02
    y[1200:1212, 0] += 0.05                       # a lasting jump: re-initialisation
    y[rng.random((n, 2)) < 0.02] = np.nan
    valid = rng.random((n, 2)) > 0.03
    seen = set()
    for k in range(n):
        a = compiled.step(t[k], y[k], valid[k])
        b = matmul.step(t[k], y[k], valid[k])
        for u, v in zip(a, b):
            assert np.array_equal(u, v, equal_nan=True), (k, a, b)
        assert np.array_equal(compiled.state.P, matmul.state.P)
        assert np.array_equal(compiled.state.x, matmul.state.x)
        seen.update(compiled.last_outcome.tolist())
    assert {int(Outcome.ACCEPTED), int(Outcome.REJECTED), int(Outcome.INVALID)} <= seen


OBSERVERS = {
    'tuned ESO': dict(aa=(0.0, 3600.0, 84.0), bb0=3.6e2, bandwidth=22.0),
    'paper ESO': dict(aa=(0.0, 3600.0, 84.0), bb0=3.6e2, bandwidth=40.0),
    'identified model, aa0 > 0': dict(aa=(2.5, 1900.0, 41.0), bb0=95.0, bandwidth=12.0),
    'Luenberger (no d)': dict(aa=(0.0, 3600.0, 84.0), bb0=3.6e2, bandwidth=30.0,
                              estimate_disturbance=False),
}


@pytest.mark.parametrize('name', sorted(OBSERVERS))
def test_compiled_observer_step_is_bit_identical_to_the_matmul_form(name):
    rng = np.random.default_rng(40 + sorted(OBSERVERS).index(name))
    compiled = ExtendedStateObserver(period=0.01, **OBSERVERS[name])
    matmul = MatmulObserver(period=0.01, **OBSERVERS[name])
    y = np.cumsum(rng.standard_normal(5000)) * 1e-4 + 5e-5 * rng.standard_normal(5000)
    u = 1e-3 * rng.standard_normal(5000) * 10.0 ** rng.uniform(-3, 1.5, 5000)
    y[::997] = 0.0
    u[::13] = 0.0
    for k in range(5000):
        if k % 1250 == 0:
            compiled.reset(y[k], 0.0)
            matmul.reset(y[k], 0.0)
        a, b = compiled.update(y[k], u[k]), matmul.update(y[k], u[k])
        assert np.array_equal(a, b), (k, a, b)


def test_compiled_products_follow_numpy_on_random_matrices():
    """The BLAS orders of ``core.fused`` on matrices of every scale, not only the observer's
    and the filter's."""
    rng = np.random.default_rng(50)
    for _ in range(3000):
        scale = lambda shape: rng.standard_normal(shape) * 10.0 ** rng.integers(-6, 6, shape)  # noqa: E731
        phi, inputs, z, v = scale((4, 4)), scale((4, 3)), scale(4), scale(3)
        out = _eso_step(phi, inputs, z, v[0], v[1], v[1] + v[2])
        assert np.array_equal(out, phi @ z + inputs @ np.array([v[0], v[1], (v[1] + v[2]) - v[1]]))
        a, b, c = scale((3, 3)), scale((3, 3)), np.empty((3, 3))
        gemm(a, b, c, False)
        assert np.array_equal(c, a @ b)
        gemm(a, b, c, True)
        assert np.array_equal(c, a @ b.T)


def test_compiled_three_term_dot_is_the_fma_chain_including_signed_zeros():
    """``dot3`` against the FMA chain in exact arithmetic (``scalar_reference``), not
    against numpy: on an AMD EPYC, numpy 2.4.6's OpenBLAS sums three terms unfused (the
    machine or the library: both changed between two runs), which the first version
    of this test (comparing with ``@``) took for a change of ours."""
    rng = np.random.default_rng(60)
    for _ in range(20000):
        v = rng.standard_normal(6) * 10.0 ** rng.integers(-6, 6, 6)
        v[rng.random(6) < 0.1] = 0.0
        v[rng.random(6) < 0.05] = -0.0
        expected = fma_chain_dot3(v[:3], v[3:])
        got = dot3(*v.tolist())
        assert got == expected and np.signbit(got) == np.signbit(expected), v
    assert np.signbit(dot3(-0.0, 0.0, 0.0, 1.0, 1.0, 1.0)) is np.False_   # -0 + 0 = +0
    assert dot3(1.0, 1e-16, 0.0, 1.0, 1.0, 0.0) == fma_chain_dot3([1.0, 1e-16, 0.0],
                                                                   [1.0, 1.0, 0.0])


def test_the_exact_fma_reference_rounds_once():
    """The reference itself: a·b + c with one rounding, where two roundings differ."""
    a = 1.0 + 2.0 ** -30
    assert exact_fma(a, a, -1.0) == 2.0 ** -29 + 2.0 ** -60      # unfused: 2^-29 only
    assert a * a - 1.0 == 2.0 ** -29
    assert np.signbit(exact_fma(-0.0, 1.0, -0.0)) and not np.signbit(exact_fma(-0.0, 1.0, 0.0))
    assert np.isnan(exact_fma(np.nan, 1.0, 0.0))
