"""Metrics of core/metrics.py against hand-computed answers (pure numpy, no ROS)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from segment_lift_ros.core import metrics as M

DT = 0.1
V = 0.01   # m/s, ramp speed
TOL = 1e-12


def ramp_case():
    """One motion: hold (pre-roll) k<5, ramp k=5..24 at V, hold k=25..44 (N = 45).

    Left error: 10 mm (k 5-9), 1.5 mm (10-24), 1.8 mm at the stop sample 25, 0.5 mm (26-38),
    0.8 mm (39), 0.2 mm (40-44). Right: -4 mm (5-14), -1 mm (15-44) except +1.9 mm at 20.
    Pre-roll errors are 50 mm, which no metric may see.
    """
    n = 45
    t = np.arange(n) * DT
    k = np.arange(n)
    r1 = np.where(k < 5, 0.0, np.where(k < 25, V * (k - 5) * DT, V * 20 * DT))
    r = np.column_stack([r1, r1])
    r_dot = np.zeros((n, 2))
    r_dot[5:25] = V
    e = np.full((n, 2), 0.05)
    e[5:10, 0], e[10:25, 0], e[25, 0] = 0.010, 0.0015, 0.0018
    e[26:39, 0], e[39, 0], e[40:45, 0] = 0.0005, 0.0008, 0.0002
    e[5:15, 1], e[15:45, 1], e[20, 1] = -0.004, -0.001, 0.0019
    return t, r, r_dot, r - e, e


def test_ramp_with_known_error_profile_gives_exact_metrics():
    t, r, r_dot, y, e = ramp_case()
    motions = M.segment_motions(r_dot)
    assert motions == [M.Motion(start=5, stop=25, end=45)]
    mm = M.motion_metrics(t, r, y, motions[0])
    assert mm.t_start == pytest.approx(0.5, abs=TOL)
    assert mm.t_stop == pytest.approx(2.5, abs=TOL)
    assert mm.samples == 40
    # settling: left inside the band from k=10, right from k=15
    np.testing.assert_allclose(mm.settling_time, [0.5, 1.0], atol=TOL)
    # e_ss: k_s .. stop inclusive -> left includes the 1.8 mm stop sample, right the 1.9 mm
    np.testing.assert_allclose(mm.steady_state_error, [0.0018, 0.0019], atol=TOL)
    np.testing.assert_allclose(mm.peak_error, [0.010, 0.004], atol=TOL)
    # final: hold samples with t >= 4.4 - 0.5 -> k 39..44 (6 samples, boundary included)
    np.testing.assert_allclose(mm.final_error, [(0.0008 + 5 * 0.0002) / 6, 0.001], atol=TOL)
    np.testing.assert_allclose(mm.r_end, [0.02, 0.02], atol=TOL)
    # sync: delta = y_L - y_R = e_R - e_L per segment (value, count)
    segments = [(-0.014, 5), (-0.0055, 5), (-0.0025, 9), (0.0004, 1), (-0.0028, 1),
                (-0.0015, 13), (-0.0018, 1), (-0.0012, 5)]
    assert sum(c for _, c in segments) == 40
    rms = math.sqrt(sum(v * v * c for v, c in segments) / 40)
    assert mm.sync_max == pytest.approx(0.014, abs=TOL)
    assert mm.sync_rms == pytest.approx(rms, abs=TOL)
    # the reference is level: relative sync equals raw sync
    assert mm.sync_rel_max == pytest.approx(mm.sync_max, abs=TOL)
    assert mm.sync_rel_rms == pytest.approx(mm.sync_rms, abs=TOL)
    left_rms = math.sqrt((5 * 0.010**2 + 15 * 0.0015**2 + 0.0018**2 + 13 * 0.0005**2
                          + 0.0008**2 + 5 * 0.0002**2) / 40)
    assert mm.rms_error[0] == pytest.approx(left_rms, abs=TOL)


def test_relative_sync_removes_a_commanded_height_difference():
    t, r, r_dot, y, e = ramp_case()
    offset = 0.030                       # right cylinder commanded 30 mm higher
    r[:, 1] += offset
    y[:, 1] += offset
    mm = M.motion_metrics(t, r, y, M.segment_motions(r_dot)[0])
    assert mm.sync_rel_max == pytest.approx(0.014, abs=TOL)
    # raw difference now carries the commanded 30 mm: max |e_R - e_L - 0.03|
    assert mm.sync_max == pytest.approx(0.030 + 0.014, abs=TOL)


def test_final_window_longer_than_hold_uses_the_whole_hold():
    t, r, r_dot, y, e = ramp_case()
    mm = M.motion_metrics(t, r, y, M.Motion(5, 25, 45), final_window=100.0)
    hold_left = np.abs(e[25:45, 0])
    assert mm.final_error[0] == pytest.approx(hold_left.mean(), abs=TOL)


def test_never_settling_cylinder_gives_nan_settling_and_steady_state():
    t, r, r_dot, y, e = ramp_case()
    y[44, 1] = r[44, 1] - 0.0021         # last sample outside the 2 mm band
    mm = M.motion_metrics(t, r, y, M.Motion(5, 25, 45))
    assert math.isnan(mm.settling_time[1]) and math.isnan(mm.steady_state_error[1])
    assert mm.settling_time[0] == pytest.approx(0.5, abs=TOL)     # left unaffected
    assert mm.peak_error[1] == pytest.approx(0.004, abs=TOL)


def test_settling_only_in_the_hold_has_no_steady_state_error():
    t, r, r_dot, y, e = ramp_case()
    y[5:30, 1] = r[5:30, 1] - 0.003      # right outside the band until k=29 (hold from 25)
    mm = M.motion_metrics(t, r, y, M.Motion(5, 25, 45))
    assert mm.settling_time[1] == pytest.approx(2.5, abs=TOL)
    assert math.isnan(mm.steady_state_error[1])


def test_band_is_configurable():
    t, r, r_dot, y, e = ramp_case()
    mm = M.motion_metrics(t, r, y, M.Motion(5, 25, 45), band=0.0012)
    # left: 1.5 mm until 24, 1.8 mm at 25 -> inside from k=26; right: 1.9 mm at 20 -> k=21
    np.testing.assert_allclose(mm.settling_time, [2.1, 1.6], atol=TOL)
    assert math.isnan(mm.steady_state_error[0])          # settled after the stop sample
    assert mm.steady_state_error[1] == pytest.approx(0.001, abs=TOL)


def test_segmentation_splits_moves_and_ends_at_disabled_reference():
    r_dot = np.zeros((20, 2))
    r_dot[2:5, 0] = 0.01          # motion 0: right cylinder idle, left moving
    r_dot[8:10, 1] = -0.01        # motion 1 (either cylinder counts)
    r_dot[14:20] = 0.01           # motion 2: moves until the data end, no hold
    enabled = np.ones(20, bool)
    enabled[12] = False           # disabled reference ends motion 1
    motions = M.segment_motions(r_dot, enabled)
    assert motions == [M.Motion(2, 5, 8), M.Motion(8, 10, 12), M.Motion(14, 20, 20)]
    assert not motions[2].has_hold
    t = np.arange(20) * DT
    mm = M.motion_metrics(t, np.zeros((20, 2)), np.zeros((20, 2)), motions[2])
    assert np.all(np.isnan(mm.final_error)) and math.isnan(mm.t_stop)
    np.testing.assert_allclose(mm.settling_time, [0.0, 0.0])
    np.testing.assert_allclose(mm.steady_state_error, [0.0, 0.0])


def test_velocity_below_eps_is_not_a_motion():
    r_dot = np.full((10, 2), 5e-7)
    assert M.segment_motions(r_dot) == []
    assert len(M.segment_motions(r_dot, eps=1e-7)) == 1
    assert M.segment_motions(np.zeros((0, 2))) == []


def test_empty_motion_gives_nan_metrics():
    t, r, r_dot, y, e = ramp_case()
    mm = M.motion_metrics(t, r, y, M.Motion(7, 7, 7))
    assert mm.samples == 0
    assert math.isnan(mm.sync_max) and np.all(np.isnan(mm.settling_time))
    assert np.all(np.isnan(mm.steady_state_error)) and np.all(np.isnan(mm.final_error))


def test_single_sample_motion():
    t = np.array([0.0])
    r = np.array([[0.01, 0.01]])
    y = np.array([[0.0095, 0.005]])      # left 0.5 mm (inside), right 5 mm (outside)
    mm = M.motion_metrics(t, r, y, M.Motion(0, 1, 1))
    assert mm.settling_time[0] == 0.0 and math.isnan(mm.settling_time[1])
    assert mm.steady_state_error[0] == pytest.approx(0.0005, abs=TOL)
    assert math.isnan(mm.steady_state_error[1])
    assert mm.sync_max == pytest.approx(0.0045, abs=TOL)
    assert mm.sync_rms == pytest.approx(0.0045, abs=TOL)
    assert np.all(np.isnan(mm.final_error))


def test_motion_out_of_range_is_refused():
    with pytest.raises(ValueError):
        M.motion_metrics(np.zeros(3), np.zeros((3, 2)), np.zeros((3, 2)), M.Motion(1, 2, 5))


def test_valve_saturation_time_zero_order_hold():
    t = np.arange(20) * DT
    u = np.zeros((20, 2))
    u[2:7, 0] = 0.04              # 5 samples -> 0.5 s
    u[10, 0] = -0.04              # negative saturation counts: 0.1 s
    u[12, 0] = 0.0399             # below 0.999 * rated: not saturated
    u[19, 1] = 0.04               # last sample holds for no time
    u[15, 1] = np.nan             # missing current: not saturated
    sat = M.valve_saturation_time(t, u)
    np.testing.assert_allclose(sat, [0.6, 0.0], atol=TOL)
    np.testing.assert_allclose(M.valve_saturation_time(t[:1], u[:1]), [0.0, 0.0])


def test_latency_stats():
    stamp = np.arange(100, dtype=np.int64) * 10_000_000
    log = stamp + 1_000_000
    log[-1] = stamp[-1] + 50_000_000
    lat = M.latency_stats(log, stamp)
    assert lat['median'] == pytest.approx(0.001, abs=1e-12)
    assert lat['max'] == pytest.approx(0.050, abs=1e-12)
    assert 0.001 < lat['p99'] < 0.050 and lat['count'] == 100
    assert math.isnan(M.latency_stats(np.zeros(0), np.zeros(0))['median'])


def test_run_metrics_and_summary_take_the_worst_motion():
    t, r, r_dot, y, e = ramp_case()
    # a second lift appended, continuing from 0.02 m; its pre-roll (k 45-49) is the first
    # motion's hold (errors 0.2 mm) and its left steady error is larger (1.9 mm at k 57)
    e_b = e.copy()
    e_b[:5] = 0.0002
    e_b[12, 0] = 0.0019
    t2 = np.concatenate([t, t[-1] + DT + t])
    r2, rd2 = np.vstack([r, r + 0.02]), np.vstack([r_dot, r_dot])
    y2 = np.vstack([y, r + 0.02 - e_b])
    motions = M.run_metrics(t2, r2, rd2, y2)
    assert [(mo.samples, round(mo.t_start, 9)) for mo in motions] == [(45, 0.5), (40, 5.0)]
    s = M.summarize(motions)
    assert s['motions'] == 2 and s['unsettled'] == 0
    np.testing.assert_allclose(s['steady_state_error'], [0.0019, 0.0019], atol=TOL)
    assert s['sync_max'] == pytest.approx(0.014, abs=TOL)
    assert math.isnan(M.summarize([])['sync_max'])
    empty = M.summarize([])['final_error']                 # still a pair without a motion
    assert len(empty) == 2 and all(math.isnan(v) for v in empty)
