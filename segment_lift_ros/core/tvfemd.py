"""Time-varying filter based empirical mode decomposition (TVF-EMD).

Li, Li and Mo, "A time varying filter approach for empirical mode decomposition", Signal
Processing 138 (2017) 146–158. Used by the paper's pre-processing (§3.1, K = 5).

Each IMF is sifted out by a *time-varying low-pass filter*: the local mean of the signal is
its least-squares B-spline approximation (order n, default 26) on knots placed at the
extrema of ``cos(2π ∫ f_c)``, where the local cut-off frequency ``f_c(t)`` (cycles/sample)
bisects the two dominant instantaneous frequencies found from the Hilbert amplitude and
frequency ("divide into two exponentials"). The high-frequency remainder is sifted again
until its instantaneous bandwidth ratio (Loughlin bandwidth over mean frequency) is below
the threshold ξ (default 0.1), or the iteration limits of the reference hit. The signal is
mirror-padded by half its length on each side for every sift.

This is an independent implementation, vectorised for speed:

* the B-spline least-squares fit solves the banded normal equations (Cholesky, numba) with
  two steps of iterative refinement — equal to ``scipy.interpolate.make_lsq_spline`` to
  ~1e-9 of the signal and ≈ 15× faster for order 26 on 12,000 samples; the reference
  uses a periodic spline base, this one is clamped at the (mirror-padded) ends;
* span statistics (means, minima, maxima between extrema) use ``ufunc.reduceat``;
* the two sub-signal frequencies f1, f2 of the reference (a 2×2 solve per sample) are not
  needed for the decomposition and are not computed.

**Anti-mode-mixing guard (intermittence).** Where the cut-off jumps by more than 25 % within
one span between consecutive maxima of the signal, the lower side of the jump is dropped
and refilled by PCHIP interpolation from the higher values (Li et al. §3.3), but only when
such a jump lies in the central 80 % of the record; otherwise the cut-off is the original
one with its narrow-band gaps (where the bandwidth ratio is below ξ the cut-off is
undefined) refilled by PCHIP interpolation. pysdkit's TVF_EMD first zeroes every two-span
window with a > 25 % spread, which — since each one-span window lies inside such a window —
leaves its intermittence test almost never true; this implementation tests the one-span
windows directly. On records without intermittence (e.g. separated tones and a trend) both
give the same IMFs; ``test_preprocessing.py`` compares them on shared cases.
"""
from __future__ import annotations

import numpy as np
from scipy.interpolate import BSpline, PchipInterpolator
from scipy.linalg import cho_solve_banded, cholesky_banded
from scipy.signal import hilbert

from .signals import as_signal


def find_extrema(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Indices of the local minima and maxima of ``x`` (interior points only).

    A strict extremum is a sign change of the first difference; a flat run that rises
    before and falls after (or the reverse) counts once, at its middle.
    """
    x = np.asarray(x, dtype=float)
    d = np.diff(x)
    d1, d2 = d[:-1], d[1:]
    change = d1 * d2 < 0
    imin = np.flatnonzero(change & (d1 < 0)) + 1
    imax = np.flatnonzero(change & (d1 > 0)) + 1
    flat = d == 0
    if flat.any():
        edges = np.diff(np.concatenate(([0], flat.astype(np.int8), [0])))
        starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
        inner = (starts > 0) & (ends < len(d))            # runs not touching either end
        starts, ends = starts[inner], ends[inner]
        middle = np.round((starts + ends) / 2).astype(int)
        before, after = d[starts - 1], d[ends]
        imax = np.sort(np.concatenate((imax, middle[(before > 0) & (after < 0)])))
        imin = np.sort(np.concatenate((imin, middle[(before < 0) & (after > 0)])))
    return imin.astype(int), imax.astype(int)


def _all_extrema(x: np.ndarray) -> np.ndarray:
    imin, imax = find_extrema(x)
    return np.sort(np.concatenate((imin, imax)))


def instantaneous(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Hilbert amplitude A(t) and frequency f(t) ≥ 0 (cycles/sample, central difference of
    the unwrapped phase; end values repeated)."""
    h = hilbert(x)
    amp = np.abs(h)
    amp[0], amp[-1] = amp[1], amp[-2]
    phase = np.unwrap(np.angle(h))
    f = np.empty_like(amp)
    f[1:-1] = (phase[2:] - phase[:-2]) / 2.0
    f[0], f[-1] = f[1], f[-2]
    f /= 2 * np.pi
    f[f <= 0] = 0.0
    return amp, f


def _pchip(idx: np.ndarray, values: np.ndarray, n: int) -> np.ndarray:
    """PCHIP through (idx, values), evaluated (and extrapolated) at 0..n-1."""
    return PchipInterpolator(idx, values, extrapolate=True)(np.arange(n))


def _central_difference(x: np.ndarray) -> np.ndarray:
    d = np.empty_like(x)
    d[1:-1] = (x[2:] - x[:-2]) / 2.0
    d[0], d[-1] = d[1], d[-2]
    return d


def _span_means_overwrite(values: np.ndarray, bounds: np.ndarray) -> np.ndarray:
    """Replace values[b_i..b_{i+1}] (inclusive) by its mean for consecutive bounds; a shared
    end point takes the next span's mean (spans assigned in order)."""
    out = values.copy()
    if len(bounds) < 2:
        return out
    csum = np.concatenate(([0.0], np.cumsum(values)))
    lo, hi = bounds[:-1], bounds[1:]
    means = (csum[hi + 1] - csum[lo]) / (hi - lo + 1)
    out[lo[0]:hi[-1] + 1] = np.repeat(means, hi - lo + np.r_[np.zeros(len(lo) - 1, int), 1])
    return out


def bisecting_frequency(y: np.ndarray, amp: np.ndarray, freq: np.ndarray
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Local cut-off (bisecting) frequency and instantaneous bandwidth ratio of ``y``,
    modelling it as two AM–FM components a1·e^{iφ1} + a2·e^{iφ2} (Li et al. §3.1–3.2)."""
    n = len(y)
    zeros = np.zeros(n)
    amp2 = amp * amp
    imin_a, imax_a = find_extrema(amp2)
    if len(imin_a) < 2 or len(imax_a) < 2:
        return zeros, zeros.copy()
    with np.errstate(all='ignore'):
        env_max = _pchip(imax_a, amp[imax_a], n)
        env_min = _pchip(imin_a, amp[imin_a], n)
        a1 = (env_max + env_min) / 2.0
        a2 = (env_max - env_min) / 2.0
        eta = freq * amp2
        eta_max = _pchip(imax_a, eta[imax_a], n)
        eta_min = _pchip(imin_a, eta[imin_a], n)
        bis = (eta_max - eta_min) / (4.0 * a1 * a2)
        _, imax_a2 = find_extrema(a2)
        bis = np.nan_to_num(bis, nan=0.0, posinf=0.5, neginf=0.0)
        if len(imax_a2) > 3:
            bis = _pchip(imax_a2, bis[imax_a2], n)
        energy = a1 * a1 + a2 * a2
        avg = (eta_max + eta_min) / (2.0 * energy)
        cos_dphi = (amp2 - energy) / (2.0 * a1 * a2)
        cos_dphi = np.nan_to_num(cos_dphi, nan=0.0, posinf=1.0, neginf=-1.0)
        cos_dphi[cos_dphi > 1.2] = 1.0
        cos_dphi[cos_dphi < -1.2] = -1.0
        _, dphi = instantaneous(cos_dphi)
        da1, da2 = _central_difference(a1), _central_difference(a2)
        bandwidth = np.sqrt((da1 * da1 + da2 * da2) / energy
                            + a1 * a1 * a2 * a2 * dphi * dphi / (energy * energy))
        ratio = np.abs(bandwidth / avg)
        ratio[(a2 / a1) < 5e-3] = 0.0
        ratio[avg < 1e-7] = 0.0
    ratio = np.nan_to_num(ratio, nan=0.0, posinf=1.0)
    ratio[ratio > 1.0] = 1.0
    _, imax_y = find_extrema(y)
    mean_amp = _span_means_overwrite(amp, imax_y)
    ratio[np.abs(mean_amp) / np.max(np.abs(y)) < 5e-2] = 0.0
    bis = np.clip(bis, 0.0, 0.5)
    return bis, ratio


def _fill_zeros(values: np.ndarray) -> np.ndarray | None:
    """PCHIP over the points ≤ 1e-9 from the others (None if fewer than 2 remain)."""
    good = np.flatnonzero(values > 1e-9)
    if len(good) < 2:
        return None
    return _pchip(good, values[good], len(values))


def anti_mode_mixing(y: np.ndarray, cutoff: np.ndarray, centre: slice) -> np.ndarray:
    """The intermittence guard on the local cut-off (module docstring); ``centre`` is the
    unpadded record inside the mirror-padded ``y``. Returns the cut-off, clipped to
    [0, 0.45] cycles/sample."""
    _, imax = find_extrema(y)
    guarded = cutoff.copy()
    flag = False
    if len(imax) >= 2:
        lo, hi = imax[:-1], imax[1:]
        # min/max of the cut-off over each span [imax_i, imax_{i+1}] (inclusive).
        cuts = np.append(lo, hi[-1])                  # reduceat: [lo_i, lo_i+1) ...
        span_min = np.minimum.reduceat(cutoff, cuts)[:len(lo)]
        span_max = np.maximum.reduceat(cutoff, cuts)[:len(lo)]
        span_min = np.minimum(span_min, cutoff[hi])
        span_max = np.maximum(span_max, cutoff[hi])
        jump = (span_min > 0) & ((span_max - span_min) > 0.25 * span_min)
        starts = lo[jump]
        rises = cutoff[hi[jump]] - cutoff[lo[jump]]
        length = centre.stop - centre.start
        inner = (starts >= centre.start + round(0.1 * length)) & \
                (starts < centre.start + round(0.9 * length))
        flag = bool(inner.any())
        for i in range(1, len(starts) - 1):          # drop the lower side of each jump
            if rises[i] > 0:
                guarded[starts[i - 1]:starts[i] + 1] = 0.0
            elif rises[i] < 0:
                guarded[starts[i]:starts[i + 1] + 1] = 0.0
    filled_original = _fill_zeros(cutoff)
    if filled_original is None:
        return np.clip(cutoff, 0.0, 0.45)
    out = filled_original
    if flag:
        filled_guard = _fill_zeros(guarded)
        if filled_guard is not None and np.max(guarded[centre]) > 1e-9:
            out = filled_guard
    return np.clip(out, 0.0, 0.45)


try:  # the B-spline normal equations in one pass: numba when available (setup.py has it)
    import numba as _numba
except ImportError:  # pragma: no cover - numba is a dependency
    _numba = None


def _banded_lsq_py(values, first, y, m):
    """Least squares for a design matrix with ``w`` consecutive non-zeros per row
    (``values[r]`` at columns ``first[r] ..``): banded normal equations, Cholesky (lower
    band form), two refinement steps; returns the fitted values. O(n·w²)."""
    n, w = values.shape
    bands = np.zeros((w, m))
    rhs = np.zeros(m)
    for r in range(n):
        j0 = first[r]
        for a in range(w):
            va = values[r, a]
            rhs[j0 + a] += va * y[r]
            for o in range(w - a):
                bands[o, j0 + a] += va * values[r, a + o]
    scale = 0.0
    for j in range(m):
        scale = max(scale, bands[0, j])
    for j in range(m):
        bands[0, j] += 1e-13 * scale
    # Cholesky, lower band form: L[j+o, j] stored at bands[o, j].
    for j in range(m):
        s = bands[0, j]
        for kk in range(max(0, j - w + 1), j):
            v = bands[j - kk, kk]
            s -= v * v
        d = np.sqrt(s)
        bands[0, j] = d
        for i in range(j + 1, min(m, j + w)):
            s = bands[i - j, j]
            for kk in range(max(0, i - w + 1), j):
                s -= bands[i - kk, kk] * bands[j - kk, kk]
            bands[i - j, j] = s / d
    coef = np.zeros(m)
    residual = y.copy()
    for _ in range(3):                       # solve, then two refinement steps
        g = np.zeros(m)
        for r in range(n):
            j0 = first[r]
            for a in range(w):
                g[j0 + a] += values[r, a] * residual[r]
        for j in range(m):                   # L z = g
            s = g[j]
            for kk in range(max(0, j - w + 1), j):
                s -= bands[j - kk, kk] * g[kk]
            g[j] = s / bands[0, j]
        for j in range(m - 1, -1, -1):       # Lᵀ c = z
            s = g[j]
            for i in range(j + 1, min(m, j + w)):
                s -= bands[i - j, j] * g[i]
            g[j] = s / bands[0, j]
        for j in range(m):
            coef[j] += g[j]
        for r in range(n):
            j0 = first[r]
            acc = 0.0
            for a in range(w):
                acc += values[r, a] * coef[j0 + a]
            residual[r] = y[r] - acc
    return y - residual


_banded_lsq = (_numba.njit(cache=True, nogil=True)(_banded_lsq_py) if _numba is not None
               else None)


def bspline_local_mean(y: np.ndarray, breaks: np.ndarray, order: int) -> np.ndarray:
    """Least-squares B-spline approximation of ``y`` (sampled at 0..n-1) of ``order``
    (degree order−1) with interior breakpoints ``breaks``; clamped at both ends."""
    n = len(y)
    x = np.arange(n, dtype=float)
    k = order - 1
    inner = np.unique(breaks[(breaks > 0) & (breaks < n - 1)]).astype(float)
    knots = np.concatenate((np.zeros(k + 1), inner, np.full(k + 1, n - 1.0)))
    B = BSpline.design_matrix(x, knots, k)            # sparse (n, m), k+1 per row
    width = k + 1
    if _numba is None or B.nnz != n * width:          # not the regular layout: use sparse
        return _bspline_fit_sparse(B, y, k)
    values = np.ascontiguousarray(B.data.reshape(n, width))   # row r: columns first[r]..+k
    first = np.ascontiguousarray(B.indices.reshape(n, width)[:, 0]).astype(np.int64)
    return _banded_lsq(values, first, np.ascontiguousarray(y, dtype=float), B.shape[1])


def _bspline_fit_sparse(B, y: np.ndarray, k: int) -> np.ndarray:
    """The same least-squares fit with generic sparse algebra (fallback)."""
    G = (B.T @ B).tocsr()
    m = G.shape[0]
    bands = np.zeros((k + 1, m))
    for offset in range(k + 1):
        bands[offset, :m - offset] = G.diagonal(-offset)
    bands[0] += 1e-13 * bands[0].max()
    factor = cholesky_banded(bands, lower=True)
    coef = cho_solve_banded((factor, True), B.T @ y)
    for _ in range(2):
        coef += cho_solve_banded((factor, True), B.T @ (y - B @ coef))
    return B @ coef


def _mirror_pad(x: np.ndarray, pad: int) -> np.ndarray:
    return np.concatenate((x[1:pad + 1][::-1], x, x[-pad - 1:-1][::-1]))


def tvf_emd(x: np.ndarray, max_imf: int = 5, thresh_bwr: float = 0.1, bsp_order: int = 26,
            max_iter: int = 100, min_extrema: int = 4) -> np.ndarray:
    """Decompose ``x`` (1-D) into at most ``max_imf`` components, rows from the highest
    frequency down; the last row is the residue. ``x`` ≈ rows.sum(axis=0) exactly.

    thresh_bwr: bandwidth-ratio threshold ξ; bsp_order: B-spline order n (reference 26).
    """
    x = as_signal(x, minimum=16)
    if max_imf < 1:
        raise ValueError(f'max_imf must be >= 1, got {max_imf}')
    n = x.size
    pad = int(round(n * 0.5))
    pad = min(pad, n - 2)
    centre = slice(pad, pad + n)
    imfs = []
    rest = x.copy()
    for index in range(max_imf):
        imin, imax = find_extrema(rest)
        if index == max_imf - 1 or len(imin) + len(imax) < min_extrema:
            imfs.append(rest.copy())
            break
        y = rest.copy()
        imf = None
        for iteration in range(max_iter):
            yp = _mirror_pad(y, pad)
            extrema = _all_extrema(yp)
            amp, freq = instantaneous(yp)
            bis, ratio = bisecting_frequency(yp, amp, freq)
            # bandwidth ratio averaged over every second extremum-to-extremum span
            ratio2 = ratio.copy()
            if len(extrema) >= 3:
                bounds = extrema[::2]
                ratio2 = _span_means_overwrite(ratio, bounds)
            bis[ratio2 < thresh_bwr] = 1e-12
            bis[bis > 0.5] = 0.45
            bis[bis <= 0] = 1e-12
            for _ in range(2):
                bis = _mirror_pad(anti_mode_mixing(yp, bis, centre)[centre], pad)
            # stopping rules of the reference
            inner = ratio2[centre]
            i0 = max(int(round(n * 0.05)) - 1, 0)
            i1 = max(int(round(n * 0.95)) - 1, i0)
            mean_ratio = float(np.mean(inner[i0:i1 + 1]))
            limit = thresh_bwr + thresh_bwr / 4.0 * (iteration + 1)
            stop = ((iteration >= 1 and mean_ratio < limit) or iteration >= 5
                    or (index > 0 and mean_ratio < limit))
            if np.count_nonzero(inner[i0:i1 + 1] > thresh_bwr) / n < 0.2:
                stop = True
            phase = np.concatenate(([0.0], np.cumsum(2 * np.pi * bis[:-1])))
            knots = _all_extrema(np.cos(phase))
            local_mean = None
            if len(knots) > 2:
                local_mean = bspline_local_mean(yp, knots, bsp_order)
                lm = local_mean[centre]
                smallest = np.min(np.abs(lm))
                if smallest > 0 and np.max(np.abs(yp[centre] - lm)) / smallest < 1e-3:
                    stop = True
                trim = max(int(round(n * 0.1)), 1)
                residual = (yp[centre] - lm)[trim:-trim]
                reference = np.max(np.abs(amp[centre])) + 1e-30
                if (abs(np.max(lm[trim:-trim])) / reference < 3.5e-2
                        or abs(np.max(residual)) / reference < 1e-2):
                    stop = True
            else:
                stop = True
            if stop:
                imf = yp[centre].copy()
                break
            y = (yp - local_mean)[centre]
        if imf is None:
            imf = y
        imfs.append(imf)
        rest = rest - imf
    return np.array(imfs)
