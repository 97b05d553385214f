"""Multivariate variational mode decomposition (MVMD).

Rehman and Aftab, "Multivariate variational mode decomposition", IEEE Trans. Signal
Processing 67(23) (2019) 6039–6052; the single-channel case is VMD (Dragomiretskiy and
Zosso, IEEE TSP 62(3) (2014) 531–544). Used by the paper's pre-processing (§3.1, K = 3).

K modes shared by all C channels: each mode k has one centre frequency ω_k (cycles/sample)
common to every channel, and per channel the spectrum û_kc. ADMM in the frequency domain on
the mirror-extended signal (length 2N), one-sided (analytic) spectra:

    û_kc ← (f̂_c − Σ_{j≠k} û_jc − λ̂_c/2) / (1 + α(ν − ω_k)²)      (Gauss–Seidel over k)
    ω_k  ← Σ_c ∫_{ν≥0} ν |û_kc|² / Σ_c ∫_{ν≥0} |û_kc|²
    λ̂_c ← λ̂_c + τ (Σ_k û_kc − f̂_c)                                 (dual ascent, all terms)

until Σ_k Σ_c ‖û_kc^{n+1} − û_kc^n‖²/T < tol (an *absolute* tolerance, as the references:
normalise the signal first). Memory O(K·N·C): only the current iterate is kept (the
convergence test needs the previous one only). Initial ω: 'uniform' (0.5·k/K, the
reference default), 'zero', or 'random' (log-uniform in [1/T, 0.5), seeded).

Independent implementation; with C = 1 it reproduces ``vmdpy.VMD`` (test_preprocessing).
"""
from __future__ import annotations

import numpy as np

from .signals import as_channels

INITS = ('uniform', 'zero', 'random')


def _admm_py(spectrum, nu, omega, alpha, tau, tol, max_iter, dc, T):
    """The ADMM iterations on the one-sided spectra (bins × channels); ω updated in place.
    One fused pass over the bins per mode: no temporaries of the spectrum's size."""
    bins, channels = spectrum.shape
    K = omega.shape[0]
    u = np.zeros((K, bins, channels), dtype=np.complex128)
    dual = np.zeros((bins, channels), dtype=np.complex128)
    total = np.zeros((bins, channels), dtype=np.complex128)   # Σ_k û_k, kept up to date
    eps = np.finfo(np.float64).eps
    for _ in range(max_iter - 1):
        diff = 0.0
        for k in range(K):
            weighted = 0.0
            power_sum = 0.0
            wk = omega[k]
            for i in range(bins):
                d = nu[i] - wk
                gain = 1.0 / (1.0 + alpha * d * d)
                power = 0.0
                for c in range(channels):
                    old = u[k, i, c]
                    others = total[i, c] - old
                    new = (spectrum[i, c] - others - 0.5 * dual[i, c]) * gain
                    change = new - old
                    diff += change.real * change.real + change.imag * change.imag
                    total[i, c] = others + new
                    u[k, i, c] = new
                    power += new.real * new.real + new.imag * new.imag
                weighted += nu[i] * power
                power_sum += power
            if not (dc and k == 0) and power_sum > 0.0:
                omega[k] = weighted / power_sum
        if tau != 0.0:
            for i in range(bins):
                for c in range(channels):
                    dual[i, c] += tau * (total[i, c] - spectrum[i, c])
        if diff / T + eps <= tol:
            break
    return u


try:  # numba when available (a dependency); the same code runs as Python otherwise
    import numba as _numba
    _admm = _numba.njit(cache=True, nogil=True)(_admm_py)
except ImportError:  # pragma: no cover
    _admm = _admm_py


def mvmd(signal: np.ndarray, K: int, alpha: float = 2000.0, tau: float = 0.0,
         tol: float = 1e-7, max_iter: int = 500, init: str = 'uniform', dc: bool = False,
         seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Decompose ``signal`` (N,) or (N, C) into K modes.

    Returns (modes, omega): modes (K, N) or (K, N, C) in the signal's units, ω (K,) final
    centre frequencies in cycles/sample (multiply by fs for Hz). An odd N loses its last
    sample inside the algorithm (as the references) and the modes repeat their last value
    there. ``alpha``: bandwidth penalty; ``tau``: dual step (0 = noise slack, exact
    reconstruction not enforced); ``dc``: keep mode 0 at ω = 0.
    """
    X, single = as_channels(signal, minimum=8)
    if K < 1:
        raise ValueError(f'K must be >= 1, got {K}')
    if init not in INITS:
        raise ValueError(f'init must be one of {INITS}, got {init!r}')
    n_in = X.shape[0]
    if n_in % 2:
        X = X[:-1]
    n = X.shape[0]
    half = n // 2
    mirrored = np.concatenate((X[:half][::-1], X, X[-half:][::-1]), axis=0)
    T = mirrored.shape[0]
    freqs = np.arange(1, T + 1) / T - 0.5 - 1.0 / T
    positive = slice(T // 2, T)                    # ν = 0 .. 0.5 − 1/T
    nu = freqs[positive]
    spectrum = np.fft.fftshift(np.fft.fft(mirrored, axis=0), axes=0)[positive]   # (T/2, C)

    if init == 'uniform':
        omega = 0.5 / K * np.arange(K)
    elif init == 'random':
        rng = np.random.default_rng(seed)
        omega = np.sort(np.exp(np.log(1.0 / T) + (np.log(0.5) - np.log(1.0 / T))
                               * rng.random(K)))
    else:
        omega = np.zeros(K)
    if dc:
        omega[0] = 0.0

    u = _admm(np.ascontiguousarray(spectrum), nu, omega, float(alpha), float(tau),
              float(tol), int(max_iter), bool(dc), float(T))

    # Back to time: Hermitian spectrum (as the references assemble it), drop the mirror.
    full = np.zeros((K, T, X.shape[1]), dtype=complex)
    full[:, T // 2:] = u
    full[:, np.arange(T // 2, 0, -1)] = np.conj(u)
    full[:, 0] = np.conj(full[:, -1])
    modes = np.real(np.fft.ifft(np.fft.ifftshift(full, axes=1), axis=1))[:, T // 4:3 * T // 4]
    if n_in % 2:
        modes = np.concatenate((modes, modes[:, -1:]), axis=1)
    return (modes[:, :, 0] if single else modes), omega
