"""Valve dead zone: its model, its compensation and its identification (docs/design.md §5.6).

The proportional valve's spool overlap means no flow for |i| < w (w = dead-zone width, A);
above it the flow grows with the remaining opening. In current terms the valve delivers the
*effective* current

    u_eff = D(i) = sgn(i) · max(|i| − w, 0) / (1 − w / I_r),   |i| ≤ I_r

(I_r rated current), scaled so that D(±I_r) = ±I_r. The compensator is the smooth inverse

    i = C(u) = u · (1 − w / I_r) + w · tanh(u / δ),

which equals D⁻¹ for |u| ≫ δ and passes smoothly through zero (δ, A).

With ``hysteresis`` h > 0 the side of the overlap is remembered instead:

    i = u · (1 − w / I_r) + w · σ,   σ ← +1 when u > h,  σ ← −1 when u < −h,  else unchanged

A holding cylinder's demand dithers around zero; the smooth inverse then throws the command
from +w to −w every period (a ±3 mA square wave on the coil at 8 % dead zone). With the
remembered side the command stays at the edge the load needs and only crosses the overlap for
a real reversal; the price is that a reversal smaller than h is not delivered (h = 20 µA is
0.05 % of the rated current). ``hold_hysteresis`` applies the remembered side only while the
reference is at rest (a hold), where a demand that dithers around zero would otherwise
chatter the coil, and keeps the smooth inverse (no undelivered reversals) during motion.
The paper could not handle the dead zone; here it is compensated (and can be identified
from a current sweep, ``identify_dead_zone``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def dead_zone_output(current: np.ndarray | float, width: np.ndarray | float,
                     rated: float) -> np.ndarray:
    """D(i): effective current (A) a valve with dead-zone ``width`` (A) delivers for ``current``."""
    i = np.clip(np.asarray(current, dtype=float), -rated, rated)
    w = np.asarray(width, dtype=float)
    return np.sign(i) * np.maximum(np.abs(i) - w, 0.0) / (1.0 - w / rated)


@dataclass
class DeadZoneCompensator:
    """Smooth inverse of the dead zone, per cylinder ([left, right] widths in A)."""

    width: np.ndarray          # A
    rated: float = 0.040       # A
    smoothing: float = 2.0e-6  # δ, A
    hysteresis: float = 0.0    # h, A (> 0: remembered overlap side instead of tanh)
    hold_hysteresis: float = 0.0  # h while the reference is at rest (a hold), A

    def __post_init__(self) -> None:
        self.width = np.asarray(self.width, dtype=float).reshape(-1)
        if np.any(self.width < 0) or np.any(self.width >= self.rated):
            raise ValueError(f'dead-zone width must lie in [0, rated), got {self.width}')
        if self.hysteresis < 0 or self.hold_hysteresis < 0 or self.smoothing <= 0:
            raise ValueError('hysteresis must be >= 0 and smoothing > 0')
        self.reset()

    def reset(self) -> None:
        self._side = np.zeros_like(self.width)

    def compensate(self, effective: np.ndarray, holding: bool = False) -> np.ndarray:
        """C(u): valve current (A) to command so the valve delivers ``effective`` (A);
        ``holding`` (the reference at rest) selects ``hold_hysteresis``."""
        u = np.asarray(effective, dtype=float)
        h = self.hold_hysteresis if holding and self.hold_hysteresis > 0 else self.hysteresis
        smooth = np.tanh(u / self.smoothing)
        if h > 0:
            self._side = np.where(u > h, 1.0, np.where(u < -h, -1.0, self._side))
            return u * (1.0 - self.width / self.rated) + self.width * self._side
        # In motion the side follows the demand, so a hold starts on the side it ended on.
        self._side = np.where(u > 0, 1.0, np.where(u < 0, -1.0, self._side))
        return u * (1.0 - self.width / self.rated) + self.width * smooth


def identify_dead_zone(current: np.ndarray, velocity: np.ndarray, threshold: float = 5e-4,
                       rated: float = 0.040) -> tuple[float, float]:
    """Dead-zone edges (A) from a slow current sweep: the smallest |i| that moves the cylinder.

    ``current`` (A) and ``velocity`` (m/s) are samples of one cylinder while the valve current
    is ramped slowly through zero (both directions). Returns (positive edge, negative edge
    magnitude); an edge never reached is reported as ``rated``. A robust estimate uses the
    lowest current at which |v| stays above ``threshold`` (m/s) for 5 consecutive samples.
    """
    current = np.asarray(current, dtype=float)
    velocity = np.asarray(velocity, dtype=float)
    if current.shape != velocity.shape or current.ndim != 1:
        raise ValueError('current and velocity must be 1-D arrays of equal length')
    edges = []
    for sign in (1.0, -1.0):
        moving = (sign * velocity > threshold) & (sign * current > 0)
        run = np.convolve(moving.astype(float), np.ones(5), mode='same') >= 5
        idx = np.flatnonzero(run)
        edges.append(float(np.min(sign * current[idx])) if idx.size else rated)
    return edges[0], edges[1]
