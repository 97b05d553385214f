"""Offline pre-processing (paper §3.1, docs/design.md §5.1): TVF-EMD and MVMD against the reference
implementations on shared cases, the building blocks, and the whole pipeline on bench-like
data. No ROS."""
from __future__ import annotations

import tracemalloc
import warnings

import numpy as np
import pytest
from scipy.interpolate import make_lsq_spline

from segment_lift_ros.core import preprocessing as pp
from segment_lift_ros.core.mvmd import mvmd
from segment_lift_ros.core.tvfemd import bspline_local_mean, find_extrema, tvf_emd

N = 2000          # shorter records leave too few periods of the slow tones for either
T = np.arange(N)
SHARED_TVF_CASES = {
    # two tones (0.1 and 0.013 cycles/sample) on a ramp
    'tones_and_ramp': np.sin(2 * np.pi * 0.1 * T) + 0.5 * np.sin(2 * np.pi * 0.013 * T)
    + 0.002 * T,
    # a linear chirp 0.05 -> 0.1 cycles/sample over a slow tone
    'chirp_and_slow_tone': np.cos(2 * np.pi * (0.05 + 0.00005 * T) * T)
    + 0.3 * np.sin(2 * np.pi * 0.004 * T),
}


def reference_tvf_emd(x: np.ndarray, max_imf: int) -> np.ndarray:
    """pysdkit's TVF_EMD (follows Li et al. 2017); it silences warnings process-wide at
    import, so import and run it inside catch_warnings, which restores the filters."""
    with warnings.catch_warnings():
        from pysdkit import TVF_EMD
        return TVF_EMD(max_imf=max_imf)(x)


@pytest.mark.slow
@pytest.mark.parametrize('case', sorted(SHARED_TVF_CASES))
def test_tvf_emd_reproduces_the_reference_decomposition(case):
    x = SHARED_TVF_CASES[case]
    ours = tvf_emd(x, max_imf=5)
    ref = reference_tvf_emd(x, max_imf=5)
    scale = np.linalg.norm(x)
    # The same components, highest frequency first; ours may end with a residue the
    # reference folded into its last row: compare the rows both have and the remainders.
    rows = min(len(ours), len(ref))
    for i in range(rows - 1):
        error = np.linalg.norm(ours[i] - ref[i]) / np.linalg.norm(ref[i])
        print(f'{case} IMF{i + 1}: relative difference {error:.2e}')
        assert error < 0.05, (case, i, error)
    tail = np.linalg.norm(ours[rows - 1:].sum(axis=0) - ref[rows - 1:].sum(axis=0)) / scale
    assert tail < 0.01
    assert abs(len(ours) - len(ref)) <= 1


def test_tvf_emd_is_complete_and_separates_tones():
    x = SHARED_TVF_CASES['tones_and_ramp']
    imfs = tvf_emd(x, max_imf=5)
    assert np.allclose(imfs.sum(axis=0), x, atol=1e-10)      # exact reconstruction
    fast = np.sin(2 * np.pi * 0.1 * T)
    slow = 0.5 * np.sin(2 * np.pi * 0.013 * T)
    inner = slice(100, N - 100)                                # away from the ends
    assert np.corrcoef(imfs[0][inner], fast[inner])[0, 1] > 0.99
    assert np.corrcoef(imfs[1][inner], slow[inner])[0, 1] > 0.95
    assert len(imfs) <= 5


def test_tvf_emd_k5_gives_at_most_five_components_with_the_residue_last():
    rng = np.random.default_rng(0)
    x = np.linspace(0, 1, 2000) + 0.1 * rng.standard_normal(2000)
    imfs = tvf_emd(x, max_imf=5)
    assert len(imfs) == 5
    assert np.allclose(imfs.sum(axis=0), x, atol=1e-10)
    # The residue is the trend plus the slowest noise left after four IMFs.
    assert np.corrcoef(imfs[-1], np.linspace(0, 1, 2000))[0, 1] > 0.95


def test_bspline_least_squares_equals_scipy_make_lsq_spline():
    rng = np.random.default_rng(1)
    n = 3000
    y = np.sin(np.arange(n) / 30) + 0.1 * rng.standard_normal(n)
    breaks = np.sort(rng.choice(np.arange(1, n - 1), size=200, replace=False))
    ours = bspline_local_mean(y, breaks, order=26)
    k = 25
    knots = np.r_[[0.0] * (k + 1), breaks.astype(float), [n - 1.0] * (k + 1)]
    ref = make_lsq_spline(np.arange(n, dtype=float), y, knots, k)(np.arange(n))
    assert np.max(np.abs(ours - ref)) < 1e-7


def test_find_extrema_handles_plateaus():
    x = np.array([0, 1, 2, 2, 2, 1, 0, -1, -1, 0, 3, 1.0])
    imin, imax = find_extrema(x)
    # The plateau 2, 2, 2 (indices 2-4) peaks at its middle 3; -1, -1 (7-8) at 7.5 -> 8.
    assert list(imax) == [3, 10] and list(imin) == [8]


# --- MVMD -------------------------------------------------------------------------------

def vmd_signal(n: int = 1000) -> np.ndarray:
    t = np.arange(n)
    rng = np.random.default_rng(0)
    return (np.cos(2 * np.pi * 0.01 * t) + 0.5 * np.cos(2 * np.pi * 0.08 * t)
            + 0.2 * np.cos(2 * np.pi * 0.25 * t) + 0.05 * rng.standard_normal(n))


@pytest.mark.parametrize('tau', [0.0, 0.1])
def test_single_channel_mvmd_equals_vmdpy(tau):
    from vmdpy import VMD
    x = vmd_signal()
    ref_modes, _, ref_omega = VMD(x, 2000, tau, 3, False, 1, 1e-7)
    # vmdpy returns the iterate *before* its last update (it keeps Niter - 1 of n);
    # run ours for the same number of updates.
    ours, omega = mvmd(x, 3, alpha=2000, tau=tau, tol=0.0, max_iter=len(ref_omega))
    assert np.max(np.abs(ours - ref_modes)) < 1e-10
    assert np.allclose(omega, ref_omega[-1], rtol=1e-10)


def test_mvmd_finds_the_common_tones_of_two_channels_and_reconstructs_them():
    n = 2000
    t = np.arange(n)
    left = np.cos(2 * np.pi * 0.01 * t) + 0.4 * np.cos(2 * np.pi * 0.12 * t)
    right = 0.6 * np.cos(2 * np.pi * 0.01 * t + 1.0) + np.cos(2 * np.pi * 0.3 * t)
    X = np.column_stack([left, right])
    modes, omega = mvmd(X, 3, alpha=2000, tau=0.1, tol=1e-9, max_iter=2000)
    assert np.allclose(np.sort(omega), [0.01, 0.12, 0.3], rtol=0.01)
    # tau > 0 enforces Σ modes = signal (to the convergence reached); tau = 0 does not.
    assert np.max(np.abs(modes.sum(axis=0) - X)) < 1e-2 * np.max(np.abs(X))
    slack, _ = mvmd(X, 3, alpha=2000, tau=0.0, tol=1e-9, max_iter=2000)
    assert np.max(np.abs(slack.sum(axis=0) - X)) > 0.1 * np.max(np.abs(X))
    lowest = modes[np.argmin(omega)]
    inner = slice(100, n - 100)
    assert np.corrcoef(lowest[inner, 1], 0.6 * np.cos(2 * np.pi * 0.01 * t + 1.0)[inner])[0, 1] \
        > 0.999


def test_mvmd_memory_grows_linearly_with_the_record():
    """Only the current iterate is kept: K·(N)·C complex, not one per iteration or N²."""
    x = np.random.default_rng(0).standard_normal((40_000, 2))
    tracemalloc.start()
    mvmd(x, 3, max_iter=50)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    one_iterate = 3 * 40_000 * 2 * 16                 # bytes: K · bins(=N) · C · complex
    assert peak < 12 * one_iterate                    # FFTs of the 2N mirror included


# --- building blocks ----------------------------------------------------------------------

def _kalman_rts_matrix(x, dt, q, r, p_velocity):
    """Textbook matrix form of the same CV Kalman + RTS smoother (no gate), for reference."""
    F = np.array([[1.0, dt], [0.0, 1.0]])
    Q = q * np.array([[dt ** 3 / 3, dt ** 2 / 2], [dt ** 2 / 2, dt]])
    H = np.array([[1.0, 0.0]])
    s, P = np.array([x[0], 0.0]), np.diag([r, p_velocity])
    xs, Ps, xp, Pp = [], [], [], []
    for k, z in enumerate(x):
        if k:
            s, P = F @ s, F @ P @ F.T + Q
        xp.append(s), Pp.append(P)
        K = P @ H.T / (H @ P @ H.T + r)
        s = s + (K * (z - s[0])).ravel()
        P = (np.eye(2) - K @ H) @ P
        xs.append(s), Ps.append(P)
    out = [xs[-1]]
    for k in range(len(x) - 2, -1, -1):
        C = Ps[k] @ F.T @ np.linalg.inv(Pp[k + 1])
        out.append(xs[k] + C @ (out[-1] - xp[k + 1]))
    return np.array(out[::-1])[:, 0]


def test_kalman_smoother_matches_the_matrix_form_and_has_no_lag():
    rng = np.random.default_rng(2)
    fs = 10.0
    t = np.arange(600) / fs
    truth = 0.3 + 0.01 * t
    x = truth + 1e-3 * rng.standard_normal(t.size)
    smoothed = pp.kalman_smooth(x, fs, measurement_std=1e-3, gate=None)
    q = 1e-6 * (2 * np.pi * fs / 5) ** 4
    reference = _kalman_rts_matrix(x, 1 / fs, q, 1e-6, (np.std(np.diff(x)) * fs) ** 2)
    assert np.allclose(smoothed, reference, rtol=0, atol=1e-12)
    error = smoothed - truth
    assert abs(np.mean(error[50:-50])) < 1e-4                 # zero lag on a ramp
    assert np.std(error[50:-50]) < 0.8e-3                     # less than the 1 mm noise


def test_kalman_gate_and_median_lowpass_reject_spikes_but_the_causal_filter_lags():
    fs = 10.0
    t = np.arange(600) / fs
    truth = 0.3 + 0.01 * t
    x = truth.copy()
    x[[100, 300, 301]] += 0.02                                 # 20 mm spikes
    gated = pp.kalman_smooth(x, fs, measurement_std=1e-4)
    assert np.max(np.abs(gated - truth)[20:-20]) < 1e-3
    zero_phase = pp.median_lowpass(x, fs, 1.0)
    # The 5-sample median of a 1 mm/sample ramp with a 2-sample spike is off by <= 2 mm.
    assert np.max(np.abs(zero_phase - truth)[20:-20]) < 2e-3
    assert np.max(np.abs(zero_phase - truth)[130:270]) < 1e-4         # away from spikes
    causal = pp.causal_median_lowpass(x, fs, 1.0)
    lag = np.mean((truth - causal)[100:-20]) / 0.01            # s behind the ramp
    assert 0.1 < lag < 1.0


def test_kurtosis_of_known_distributions():
    rng = np.random.default_rng(3)
    assert pp.kurtosis(rng.standard_normal(200_000)) == pytest.approx(3.0, abs=0.05)
    assert pp.kurtosis(np.linspace(0, 1, 10_000)) == pytest.approx(1.8, abs=0.01)


def test_bad_input_is_refused():
    with pytest.raises(ValueError):
        pp.median_lowpass(np.array([1.0, np.nan] * 20), 10.0, 1.0)
    with pytest.raises(ValueError):
        pp.median_lowpass(np.ones(100), 10.0, 6.0)             # above Nyquist
    with pytest.raises(ValueError):
        tvf_emd(np.ones((10, 2)))
    with pytest.raises(ValueError):
        mvmd(np.ones(100), 0)
    with pytest.raises(ValueError):
        pp.paper_pipeline(np.ones(20), 10.0)


# --- the whole pipeline on bench-like data ---------------------------------------------------

def test_paper_pipeline_denoises_bench_like_data():
    from segment_lift_ros.tools.bench_identification import bench_like_record
    record = bench_like_record(seed=1, n=3000)
    result = pp.paper_pipeline(record['y'], record['fs'])
    assert result.y.shape == record['y'].shape
    assert len(result.imfs) == 2 and all(len(c) <= 5 for c in result.imfs)
    assert result.modes.shape == (3, 3000, 2)
    assert np.all(np.diff(result.centre_frequencies) >= 0)
    raw = np.sqrt(np.mean((record['y'] - record['y_true']) ** 2))
    cleaned = np.sqrt(np.mean((result.y - record['y_true']) ** 2))
    print(f'\nRMS error vs the true displacement: raw {raw * 1e3:.3f} mm, '
          f'pipeline {cleaned * 1e3:.3f} mm')
    # 0.5 mm white + 0.4 mm vibration + spikes; a 1.25 Hz low-pass keeps ≈ 1/4 of the
    # white-noise power and removes the 3.1 Hz vibration: at least a factor 1.5 better.
    assert cleaned < raw / 1.5


@pytest.mark.slow
def test_paper_pipeline_improves_identification_rmse_on_bench_like_data():
    from segment_lift_ros.tools.bench_identification import (OFFLINE, bench_like_record,
                                                             held_back_errors,
                                                             preprocess_alternatives)
    errors: dict[str, list[tuple[float, float]]] = {}
    for seed in range(6):
        record = bench_like_record(seed, n=3000)
        for name, y_used in preprocess_alternatives(record['y'], record['fs']).items():
            for j in range(2):
                errors.setdefault(name, []).append(held_back_errors(
                    record['u'][:, j], y_used[:, j], record['y_true'][:, j], 'improved',
                    OFFLINE))
    summary = {name: np.mean(np.array(v), axis=0) * 1e3 for name, v in errors.items()}
    print('\nimproved BCRLS, held-back RMSE vs truth (mm), mean of 6 seeds x 2 cylinders: '
          + ', '.join(f'{k}: free-run {v[0]:.2f} / one-step {v[1]:.3f}'
                      for k, v in summary.items()))
    assert summary['paper'][0] < summary['none'][0]             # free-run simulation
    assert summary['paper'][1] < summary['none'][1] / 2         # one-step prediction
    # Reported, not asserted: against median + zero-phase low-pass (see the benchmark).
