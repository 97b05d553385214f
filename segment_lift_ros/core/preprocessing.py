"""Offline pre-processing of a recorded displacement for identification (paper §3.1, Fig. 3;
docs/design.md §5.1), and the cheap alternatives it is compared with.

The paper's pipeline, per record (both cylinders together where the method is
multichannel):

1. Normalise each channel (zero mean, unit standard deviation): the VMD/MVMD tolerances
   and the TVF-EMD amplitude thresholds are absolute. Undone at the end.
2. TVF-EMD with K = 5 (``core.tvfemd``): four IMFs and the residue (the fifth).
3. Select the IMF of maximum kurtosis (paper: "IMF5 containing the useful signal"), per
   channel. **Interpretation:** the useful signal is that IMF *plus every lower-frequency
   component below it* (the partial reconstruction c_j + … + c_K). In the paper the choice
   is the residue IMF5 itself (j = K), so this is the same there; where the kurtosis picks a
   noise IMF (a smooth ramp has kurtosis ≈ 1.8, below Gaussian noise's 3) dropping the
   trend would destroy the displacement.
4. Kalman smoothing (constant-velocity model, Rauch–Tung–Striebel: offline, zero lag, with
   an innovation gate against spikes) and Savitzky–Golay smoothing
   (``scipy.signal.savgol_filter``).
5. MVMD with K = 3 (``core.mvmd``) over the channels (one common set of centre frequencies).
6. Select the useful mode: the lowest centre frequency (the paper's "IMF1").
7. Butterworth low-pass (``scipy.signal``, zero-phase ``sosfiltfilt``) of that mode, plus
   the other modes whose centre frequency lies below the cut-off ("MVMD reconstruction").
8. Un-normalise.

Cheap alternatives: :func:`median_lowpass` (median filter + zero-phase Butterworth) and
:func:`causal_median_lowpass` (running median of past samples + causal Butterworth).
All functions take and return numpy arrays in the caller's units (m) and sample rate (Hz).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.signal import butter, medfilt, savgol_filter, sosfilt, sosfilt_zi, sosfiltfilt

from .signals import as_channels, as_signal


def default_cutoff(fs: float) -> float:
    """Default low-pass cut-off (Hz): fs/8 (1.25 Hz at the bench's 10 Hz)."""
    return fs / 8.0


def _butter_sos(fs: float, cutoff: float, order: int) -> np.ndarray:
    if not (0 < cutoff < fs / 2):
        raise ValueError(f'cut-off must be in (0, fs/2 = {fs / 2}) Hz, got {cutoff}')
    return butter(order, cutoff, btype='low', fs=fs, output='sos')


def median_lowpass(x: np.ndarray, fs: float, cutoff: float, kernel: int = 5,
                   order: int = 4) -> np.ndarray:
    """Median filter (``kernel`` samples, removes spikes) then zero-phase Butterworth
    (``order``, ``cutoff`` Hz; forward-backward, so the magnitude order doubles, no lag)."""
    x = as_signal(x)
    if kernel % 2 != 1 or kernel < 1:
        raise ValueError(f'kernel must be an odd number of samples, got {kernel}')
    padded = np.concatenate([np.full(kernel // 2, x[0]), x, np.full(kernel // 2, x[-1])])
    cleaned = medfilt(padded, kernel)[kernel // 2:kernel // 2 + x.size]
    return sosfiltfilt(_butter_sos(fs, cutoff, order), cleaned)


def causal_median_lowpass(x: np.ndarray, fs: float, cutoff: float, kernel: int = 5,
                          order: int = 2) -> np.ndarray:
    """Running median over the last ``kernel`` samples, then a causal Butterworth: what an
    online filter could do (it lags the signal; the identification sees that lag)."""
    x = as_signal(x)
    if kernel < 1:
        raise ValueError(f'kernel must be >= 1, got {kernel}')
    padded = np.concatenate([np.full(kernel - 1, x[0]), x])
    windows = np.lib.stride_tricks.sliding_window_view(padded, kernel)
    cleaned = np.median(windows, axis=1)
    sos = _butter_sos(fs, cutoff, order)
    # Start at rest on the first sample (no start-up transient from 0).
    return sosfilt(sos, cleaned, zi=sosfilt_zi(sos) * cleaned[0])[0]


# --- building blocks of the paper's pipeline --------------------------------------------

def kurtosis(x: np.ndarray) -> float:
    """Pearson kurtosis E[(x−μ)⁴]/σ⁴ (3 for Gaussian noise, 1.8 for a uniform ramp)."""
    x = np.asarray(x, dtype=float)
    d = x - x.mean()
    var = np.mean(d * d)
    return float(np.mean(d ** 4) / var ** 2) if var > 0 else 0.0


def kalman_smooth(x: np.ndarray, fs: float, bandwidth: float | None = None,
                  measurement_std: float | None = None, gate: float | None = 5.0) -> np.ndarray:
    """Constant-velocity Kalman filter + Rauch–Tung–Striebel smoother (offline, zero lag).

    State [position, velocity]; white acceleration of spectral density q = r·(2π·bandwidth)⁴
    so the steady-state filter passes about ``bandwidth`` Hz (default fs/5); measurement
    noise ``measurement_std`` (default: robust estimate from the second difference,
    MAD/0.6745/√6). ``gate``: a sample whose innovation exceeds gate·√S is not used
    (spike), None = use all.
    """
    x = as_signal(x, minimum=4)
    dt = 1.0 / fs
    if measurement_std is None:
        d2 = np.diff(x, 2)
        measurement_std = float(np.median(np.abs(d2 - np.median(d2))) / 0.6745 / np.sqrt(6.0))
        measurement_std = max(measurement_std, 1e-12 * (np.std(x) + 1e-300))
    r = measurement_std ** 2
    omega = 2 * np.pi * (bandwidth if bandwidth is not None else fs / 5.0)
    q = r * omega ** 4                          # bandwidth ≈ (q/r)^(1/4) for this model
    p0 = (np.std(np.diff(x)) * fs) ** 2 + 1e-300
    g = np.inf if gate is None else float(gate)
    return _kalman_rts(x, dt, q, r, p0, g)


def _kalman_rts_py(x, dt, q, r, p_velocity, gate):
    """Scalar-unrolled 2-state CV Kalman filter (gated) + RTS smoother; position out."""
    n = x.size
    q11, q12, q22 = q * dt ** 3 / 3.0, q * dt ** 2 / 2.0, q * dt
    xf = np.zeros((n, 2))
    pf = np.zeros((n, 3))                     # filtered P: p11, p12, p22
    xp = np.zeros((n, 2))
    pp = np.zeros((n, 3))                     # predicted P
    s0, s1 = x[0], 0.0
    p11, p12, p22 = r, 0.0, p_velocity
    for k in range(n):
        if k > 0:
            s0, s1 = s0 + dt * s1, s1
            p11, p12, p22 = (p11 + 2 * dt * p12 + dt * dt * p22 + q11,
                             p12 + dt * p22 + q12, p22 + q22)
        xp[k, 0], xp[k, 1] = s0, s1
        pp[k, 0], pp[k, 1], pp[k, 2] = p11, p12, p22
        S = p11 + r
        innovation = x[k] - s0
        if innovation * innovation <= gate * gate * S:
            k0, k1 = p11 / S, p12 / S
            s0, s1 = s0 + k0 * innovation, s1 + k1 * innovation
            p11, p12, p22 = p11 - k0 * p11, p12 - k0 * p12, p22 - k1 * p12
        xf[k, 0], xf[k, 1] = s0, s1
        pf[k, 0], pf[k, 1], pf[k, 2] = p11, p12, p22
    out = np.empty(n)
    m0, m1 = xf[n - 1, 0], xf[n - 1, 1]
    out[n - 1] = m0
    for k in range(n - 2, -1, -1):
        a11, a12, a22 = pf[k, 0], pf[k, 1], pf[k, 2]
        b11, b12, b22 = pp[k + 1, 0], pp[k + 1, 1], pp[k + 1, 2]
        # C = Pf Fᵀ Pp⁻¹ with F = [[1, dt], [0, 1]]
        c11, c12 = a11 + dt * a12, a12
        c21, c22 = a12 + dt * a22, a22
        det = b11 * b22 - b12 * b12
        i11, i12, i22 = b22 / det, -b12 / det, b11 / det
        g11, g12 = c11 * i11 + c12 * i12, c11 * i12 + c12 * i22
        g21, g22 = c21 * i11 + c22 * i12, c21 * i12 + c22 * i22
        d0, d1 = m0 - xp[k + 1, 0], m1 - xp[k + 1, 1]
        m0 = xf[k, 0] + g11 * d0 + g12 * d1
        m1 = xf[k, 1] + g21 * d0 + g22 * d1
        out[k] = m0
    return out


try:
    import numba as _numba
    _kalman_rts = _numba.njit(cache=True, nogil=True)(_kalman_rts_py)
except ImportError:  # pragma: no cover - numba is a dependency
    _kalman_rts = _kalman_rts_py


@dataclass(frozen=True)
class PipelineConfig:
    """Settings of :func:`paper_pipeline` (paper values as defaults).

    tvf_imfs: K of TVF-EMD (paper 5). tvf_threshold, tvf_order: bandwidth-ratio threshold
    ξ and B-spline order of TVF-EMD (Li et al. 2017 defaults 0.1, 26).
    savgol_window (samples, odd), savgol_order: Savitzky–Golay (7, 3: passes ≈ 0.2·fs).
    kalman_gate: spike gate of the Kalman smoother (innovation standard deviations).
    mvmd_modes: K of MVMD (paper 3); mvmd_alpha: bandwidth penalty (100: wide modes for a
    broadband displacement); mvmd_tau: dual step (> 0 so the modes sum to the signal, which
    the reconstruction needs); mvmd_tol: convergence (absolute, on normalised data).
    cutoff: Butterworth cut-off (Hz), None = fs/8; butter_order.
    selection: 'kurtosis' (paper) or 'residue' (always the last TVF-EMD component).
    """

    tvf_imfs: int = 5
    tvf_threshold: float = 0.1
    tvf_order: int = 26
    savgol_window: int = 7
    savgol_order: int = 3
    kalman_gate: float | None = 5.0
    mvmd_modes: int = 3
    mvmd_alpha: float = 100.0
    mvmd_tau: float = 0.1
    mvmd_tol: float = 1e-7
    mvmd_max_iter: int = 500
    cutoff: float | None = None
    butter_order: int = 4
    selection: str = 'kurtosis'


@dataclass
class PipelineResult:
    """Everything the pipeline produced, per channel where it applies (arrays (N, C))."""

    y: np.ndarray                        # final signal, caller's units
    imfs: list[np.ndarray]               # per channel: TVF-EMD components (K, N), normalised
    selected_imf: list[int]              # per channel: index of the max-kurtosis IMF
    kurtosis: list[np.ndarray]           # per channel: kurtosis of each IMF
    useful: np.ndarray                   # (N, C) selected partial reconstruction, normalised
    smoothed: np.ndarray                 # (N, C) after Kalman + Savitzky–Golay, normalised
    modes: np.ndarray                    # (K, N, C) MVMD modes
    centre_frequencies: np.ndarray       # (K,) Hz, ascending
    useful_mode: int
    timings: dict[str, float] = field(default_factory=dict)   # s per stage


def paper_pipeline(y: np.ndarray, fs: float, config: PipelineConfig = PipelineConfig()
                   ) -> PipelineResult:
    """The paper's pre-processing (module docstring) of ``y`` (N,) or (N, C), units kept."""
    import time
    from segment_lift_ros.core.mvmd import mvmd
    from segment_lift_ros.core.tvfemd import tvf_emd

    Y, single = as_channels(y, minimum=64)
    if config.selection not in ('kurtosis', 'residue'):
        raise ValueError(f"selection must be 'kurtosis' or 'residue', got {config.selection!r}")
    cutoff = config.cutoff if config.cutoff is not None else default_cutoff(fs)
    sos = _butter_sos(fs, cutoff, config.butter_order)
    timings: dict[str, float] = {}
    mean = Y.mean(axis=0)
    std = Y.std(axis=0)
    std[std == 0] = 1.0
    Z = (Y - mean) / std

    t0 = time.perf_counter()
    imfs, selected, kurt, useful = [], [], [], np.zeros_like(Z)
    for c in range(Z.shape[1]):
        comps = tvf_emd(Z[:, c], max_imf=config.tvf_imfs, thresh_bwr=config.tvf_threshold,
                        bsp_order=config.tvf_order)
        k = np.array([kurtosis(comp) for comp in comps])
        j = int(np.argmax(k)) if config.selection == 'kurtosis' else len(comps) - 1
        imfs.append(comps)
        kurt.append(k)
        selected.append(j)
        useful[:, c] = comps[j:].sum(axis=0)
    timings['tvf_emd'] = time.perf_counter() - t0

    t0 = time.perf_counter()
    window = min(config.savgol_window, (Z.shape[0] // 2) * 2 - 1)
    smoothed = np.column_stack([
        savgol_filter(kalman_smooth(useful[:, c], fs, bandwidth=2 * cutoff,
                                    gate=config.kalman_gate), window, config.savgol_order)
        for c in range(Z.shape[1])])
    timings['kalman_savgol'] = time.perf_counter() - t0

    t0 = time.perf_counter()
    modes, omega = mvmd(smoothed, config.mvmd_modes, alpha=config.mvmd_alpha,
                        tau=config.mvmd_tau, tol=config.mvmd_tol, max_iter=config.mvmd_max_iter)
    timings['mvmd'] = time.perf_counter() - t0
    freqs = omega * fs                          # omega in cycles/sample
    order = np.argsort(freqs)
    modes, freqs = modes[order], freqs[order]
    useful_mode = 0

    t0 = time.perf_counter()
    keep = [i for i in range(len(freqs)) if i == useful_mode or freqs[i] < cutoff]
    reconstructed = sosfiltfilt(sos, modes[keep].sum(axis=0), axis=0)
    timings['butterworth'] = time.perf_counter() - t0
    out = reconstructed * std + mean
    return PipelineResult(y=out[:, 0] if single else out, imfs=imfs, selected_imf=selected,
                          kurtosis=kurt, useful=useful, smoothed=smoothed, modes=modes,
                          centre_frequencies=freqs, useful_mode=useful_mode, timings=timings)


DENOISERS = ('none', 'lowpass', 'causal', 'paper')


def denoise(y: np.ndarray, fs: float, mode: str, cutoff: float | None = None) -> np.ndarray:
    """``y`` (N, C) denoised per channel by ``mode`` (units kept): 'none'; 'lowpass' =
    :func:`median_lowpass` (zero-phase); 'causal' = :func:`causal_median_lowpass`; 'paper' =
    :func:`paper_pipeline`. ``cutoff`` (Hz) defaults to :func:`default_cutoff`."""
    if mode not in DENOISERS:
        raise ValueError(f'denoising mode must be one of {DENOISERS}, got {mode!r}')
    if mode == 'none':
        return y
    fc = cutoff if cutoff is not None else default_cutoff(fs)
    if mode == 'paper':
        return paper_pipeline(y, fs, PipelineConfig(cutoff=fc)).y
    one = median_lowpass if mode == 'lowpass' else causal_median_lowpass
    return np.column_stack([one(y[:, j], fs, fc) for j in range(y.shape[1])])


__all__ = ['DENOISERS', 'PipelineConfig', 'PipelineResult', 'causal_median_lowpass',
           'default_cutoff', 'denoise', 'kalman_smooth', 'kurtosis', 'median_lowpass',
           'paper_pipeline']
