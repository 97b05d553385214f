"""A loaded hold does not chatter the valves and holds its position (batch, no ROS).

Bounds of the issue: over a 30 s hold after in-position, at most 1 sign change of the valve
current per second per valve, and a drift (max − min of the true position) of at most
0.05 mm. "In position" is taken as both cylinders' true |r − y| ≤ 0.025 mm (half the drift
bound) for 1 s after the reference has come to rest; it must come within 8 s. The hold mode
of the dead-zone compensation (``core/deadzone.py``, h = 0.2 mA) is the shipped default: these
runs use the shipped parameters; the smooth hold (h = 0) is the comparison.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from segment_lift_ros.core.deadzone import DeadZoneCompensator
from segment_lift_ros.core.methods import build_mixer
from segment_lift_ros.tools.batch import batch_run, resolve_scenario

HOLD = 30.0           # s
TOLERANCE = 2.5e-5    # m, in position: |r − y| within this ...
DWELL = 1.0           # s ... for this long
W = 0.0032            # A, the valve's dead zone (8 % of 40 mA) = the compensated width
SMOOTH_HOLD = {'all_controllers': {'dead_zone_hold_hysteresis': 0.0}}


def sign_changes(u: np.ndarray) -> int:
    """Reversals of the coil current (zero samples skipped)."""
    s = np.sign(u)
    s = s[s != 0]
    return int(np.count_nonzero(s[1:] != s[:-1]))


def in_position(run, t_rest: float) -> float:
    e = np.max(np.abs(run.r - run.y_true), axis=1)
    idx = np.flatnonzero(run.t >= t_rest)
    n = int(round(DWELL / 0.01))
    inside = np.convolve((e[idx] <= TOLERANCE).astype(float), np.ones(n), 'valid') >= n
    first = np.flatnonzero(inside)
    return float(run.t[idx[first[0]]]) if first.size else np.inf


def hold_figures(run, t_rest: float) -> tuple[float, float, float]:
    """(settling s after rest, worst sign changes per s, worst drift m) of a 30 s hold."""
    t0 = in_position(run, t_rest)
    window = (run.t >= t0) & (run.t < t0 + HOLD)
    assert run.t[-1] >= t0 + HOLD - 0.02, 'run too short for the hold window'
    changes = max(sign_changes(run.u[window, i]) for i in range(2)) / HOLD
    drift = float(np.max(np.ptp(run.y_true[window], axis=0)))
    return t0 - t_rest, changes, drift


@pytest.mark.parametrize('seed', [1, 2])
def test_hold_after_the_loaded_lift_neither_chatters_the_valves_nor_drifts(seed):
    # bench_loaded: 3.3 t, centre of mass 0.15 m right, 0 -> 140 mm at 7 mm/s, then 30 s held
    sc = resolve_scenario('bench_loaded')
    end = 21.3 + 8.0 + HOLD
    sc = dataclasses.replace(sc, duration=end, script=[
        s for s in sc.script if s['action'] != 'end'] + [{'at': end, 'action': 'end'}])
    run, _ = batch_run(sc, method='proposed_dz', seed=seed)
    moving = np.any(run.r_dot != 0, axis=1) & np.all(np.isfinite(run.r_dot), axis=1)
    settle, changes, drift = hold_figures(run, run.t[np.flatnonzero(moving)[-1] + 1])
    assert settle <= 8.0
    assert changes <= 1.0
    smooth, _ = batch_run(sc, method='proposed_dz', overrides=SMOOTH_HOLD, seed=seed)
    assert hold_figures(smooth, run.t[np.flatnonzero(moving)[-1] + 1])[1] > 5.0   # 10–11/s
    assert drift <= 5e-5                  # measured 0.041 / 0.038 mm (before 0.041 / 0.044)


def test_loaded_hold_from_enable_neither_chatters_nor_drifts():
    # scenario 'hold': the same segment held at 50 mm from enable
    sc = resolve_scenario('hold')
    sc = dataclasses.replace(sc, duration=40.0, script=[{'at': 40.0, 'action': 'end'}])
    run, _ = batch_run(sc, method='proposed_dz', seed=1)
    settle, changes, drift = hold_figures(run, run.t[np.flatnonzero(run.enabled)[0]])
    assert settle <= 8.0
    assert changes <= 1.0
    assert drift <= 5e-5                  # measured 0.042 mm (before 0.058)


def test_a_hold_starts_on_the_lifting_edge_and_noise_around_the_lift_current_keeps_it_there():
    comp = DeadZoneCompensator(np.array([W, W]), hold_hysteresis=2e-4, hold_side=1.0)
    comp.compensate(np.array([-5e-4, -5e-4]))          # a lowering motion ended ...
    rng = np.random.default_rng(0)
    demand = 15e-6 + 19e-6 * rng.standard_normal((1000, 2))   # the SMC's demand at rest
    current = np.array([comp.compensate(d, holding=True) for d in demand])
    assert np.all(current > 0)                          # ... the hold lifts: no reversal
    # a negative demand closes the valve (inside the overlap), a positive one opens it
    assert np.all(current[demand[:, 0] < 0, 0] < W)
    assert np.all(current[demand[:, 0] > 0, 0] > W)
    # with the smooth inverse the same demand reverses the coil every few periods
    smooth = DeadZoneCompensator(np.array([W, W]))
    reversals = sign_changes(np.array([smooth.compensate(d, holding=True) for d in demand])[:, 0])
    assert reversals > 200


def test_the_hold_mode_waits_for_a_settled_cylinder_and_leaves_for_a_real_reversal():
    comp = DeadZoneCompensator(np.array([W, W]), hold_hysteresis=2e-4, hold_side=1.0,
                               hold_band=1e-4, hold_dwell=0.5)
    small = np.array([-2e-5, -2e-5])                     # a slightly lowering demand
    for k in range(60):
        out = comp.compensate(small, holding=True, error=np.zeros(2))
        if k < 49:
            assert np.all(out < -W)                      # smooth inverse until 0.5 s settled
    assert np.all((0 < out) & (out < W))                 # then the lifting edge, valve closed
    # a demand beyond −h reverses (the ESO winds a demand the valve does not deliver) ...
    out = comp.compensate(np.array([-3e-4, 1e-5]), holding=True, error=np.zeros(2))
    assert out[0] < -W and out[1] > W
    # ... and the side returns to lifting as soon as the demand stops lowering
    out = comp.compensate(np.array([1e-6, 1e-6]), holding=True, error=np.zeros(2))
    assert np.all(out > W)
    # a cylinder more than twice the band off (an overshoot) goes back to the smooth inverse
    for _ in range(100):
        out = comp.compensate(small, holding=True, error=np.array([-3e-4, 0.0]))
    assert out[0] < -W and 0 < out[1] < W


def test_motion_keeps_the_smooth_inverse_bit_for_bit():
    mixer = build_mixer({'method': 'proposed_dz'})
    rng = np.random.default_rng(1)
    for demand in 1e-3 * rng.standard_normal((200, 2)):
        current, _ = mixer.mix(demand, np.zeros(2), holding=False)
        smooth = demand * (1.0 - W / 0.04) + W * np.tanh(demand / 2e-6)
        assert np.array_equal(current, np.clip(smooth, -0.04, 0.04))
