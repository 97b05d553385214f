"""Input checks shared by the offline signal-processing modules (numpy in, numpy out)."""
from __future__ import annotations

import numpy as np


def as_signal(x: np.ndarray, minimum: int = 16) -> np.ndarray:
    """``x`` as a finite 1-D float array of at least ``minimum`` samples; ValueError otherwise."""
    x = np.asarray(x, dtype=float)
    if x.ndim != 1:
        raise ValueError(f'expected a 1-D signal, got shape {x.shape}')
    if x.size < minimum:
        raise ValueError(f'signal has {x.size} samples, needs at least {minimum}')
    if not np.all(np.isfinite(x)):
        raise ValueError('signal contains NaN or inf')
    return x


def as_channels(x: np.ndarray, minimum: int) -> tuple[np.ndarray, bool]:
    """``x`` (N,) or (N, C) as a finite (N, C) float array with N ≥ ``minimum``, and whether it
    was 1-D (so the caller can return the same shape); ValueError otherwise."""
    x = np.asarray(x, dtype=float)
    single = x.ndim == 1
    channels = x[:, None] if single else x
    if channels.ndim != 2 or channels.shape[0] < minimum:
        raise ValueError(f'expected (N,) or (N, C) with N >= {minimum}, got {x.shape}')
    if not np.all(np.isfinite(channels)):
        raise ValueError('signal contains NaN or inf')
    return channels, single
