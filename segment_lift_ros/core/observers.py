"""Disturbance compensation: extended state observer and adaptive feed-forward cancellation.

ESO (docs/design.md §5.4). For the third-order model of paper eq. 16/18,

    y''' = −aa0 y − aa1 y' − aa2 y'' + bb0 u + d,

the observer estimates z = [y, y', y'', d] with d the lumped ("total") disturbance, modelled as
constant (ḋ = 0). The continuous observer of the paper is

    ż = A z + B bb0 u + L (y_meas − z1),   L = [4ω_o, 6ω_o², 4ω_o³, ω_o⁴]

with all four poles at −ω_o (bandwidth parametrisation). The model terms −aa0 y − aa1 y' −
aa2 y'' are kept in A, so d only has to carry what the model misses (load, friction, leakage,
dead-zone remainder, model error).

**Discretisation.** The measurement is a *sample*: between two samples the plant's position
moves, it is not held. The observer is therefore discretised exactly with the input u held
over the period (zero-order hold, what the valve sees) and the measurement interpolated
linearly between y(k−1) and y(k) (first-order hold):

    z(k) = Φ z(k−1) + Γ_u u(k−1) + Γ_0 y(k−1) + Γ_1 (y(k) − y(k−1))/T

with Φ = e^{(A−LC)T}, Γ_u = ∫₀ᵀ e^{(A−LC)τ} dτ B bb0, Γ_0 = ∫₀ᵀ e^{(A−LC)τ} dτ L and
Γ_1 = ∫₀ᵀ e^{(A−LC)(T−τ)} L τ dτ, all from one matrix exponential. It keeps the poles at
e^{−ω_o T} (stable for any ω_o·T), and (for an integrating model, aa0 = 0, as the nominal one)
a constant-velocity lift with constant u and d — a ramp, which the first-order hold reproduces
exactly — is a fixed point with zero estimation error. Holding y(k) over the whole period
instead (a zero-order hold of both inputs) biases ÿ̂ on a ramp by −0.53 mm/s² per mm/s of lift
speed (−10.6 mm/s² at 20 mm/s, ω_o = 21.8 rad/s), which the sliding surface turns into a
steady tracking error growing with the speed (0.75 mm at 20 mm/s with the tuned gains). The
first-order hold also passes less sensor noise into ÿ̂
(22.8 against 26.0 mm/s² rms for 0.05 mm white noise at ω_o = 21.8 rad/s).

AFC (paper eq. 29): a periodic disturbance at ω_d is cancelled by

    u_afc(k) = p(k−1) sin(ω_d T k) + q(k−1) cos(ω_d T k)
    p(k) = p(k−1) + λ e(k) sin(ω_d T k + θ),   q(k) = q(k−1) + λ e(k) cos(ω_d T k + θ)

with e the tracking error (m), λ the step size (A/m per sample), θ the phase advance that
makes the plant's phase lag at ω_d harmless. Correction: the paper does not bound p, q; here
|p|, |q| are limited to ``limit`` (A) so a drifting error cannot wind the canceller up.

Stability (averaging over a period of ω_d, small λ): with φ_G the phase at ω_d of the closed
loop from the canceller's output to the position (y = |G| sin(ω_d t + φ_G) for u_afc = sin ω_d t),
p, q converge iff cos(φ_G − θ) > 0. θ = 0 suits a static plant (the unit test); in this loop
φ_G measured −111° to −126° (tuned proposed_dz, holding and lifting), so θ = 0 lies outside
the window and a small λ winds p, q up to ``limit`` over tens of seconds. ``tools/tune.py``
therefore keeps the AFC off (λ = 0); a commissioning step that measures φ_G is what using it
would need.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit
from scipy.linalg import expm

from .fused import gemv3, gemv4


def observer_gain(a: np.ndarray, bandwidth: float) -> np.ndarray:
    """Gain L placing every pole of A − L C (C = [1, 0, …]) at −bandwidth (Ackermann).

    With the model terms in A this is not the textbook [4ω, 6ω², 4ω³, ω⁴] (which holds only
    for aa = 0), but it keeps the same observer polynomial (s + ω_o)^n.
    """
    n = a.shape[0]
    c = np.zeros(n)
    c[0] = 1.0
    observability = np.vstack([c @ np.linalg.matrix_power(a, i) for i in range(n)])
    coeffs = np.poly(np.full(n, -bandwidth))  # (s + ω)^n, highest power first
    phi = sum(coef * np.linalg.matrix_power(a, n - i) for i, coef in enumerate(coeffs))
    unit = np.zeros(n)
    unit[-1] = 1.0
    return phi @ np.linalg.solve(observability, unit)


@njit(cache=True, error_model='numpy')
def _eso_step(phi, inputs, z, u, last_y, y):
    """Φ z + Γ [u, y(k−1), y(k) − y(k−1)] (a new array), each product in the order of numpy's
    matmul on its BLAS (``core.fused``): bit-identical to ``phi @ z + inputs @ [...]``."""
    out = np.empty(4)
    z0, z1, z2, z3 = z[0], z[1], z[2], z[3]
    slope = y - last_y
    for i in range(4):
        out[i] = gemv4(phi, i, z0, z1, z2, z3) + gemv3(inputs, i, u, last_y, slope)
    return out


@dataclass
class ExtendedStateObserver:
    """Discrete-time ESO for y''' = −aa0 y − aa1 y' − aa2 y'' + bb0 u + d (SI: m, A, s)."""

    aa: tuple[float, float, float]     # (aa0 1/s³, aa1 1/s², aa2 1/s)
    bb0: float                         # m/(s³·A)
    bandwidth: float                   # ω_o, rad/s
    period: float                      # s
    estimate_disturbance: bool = True  # False: a plain 3-state Luenberger observer (d ≡ 0)
    z: np.ndarray = field(default_factory=lambda: np.zeros(4))

    def __post_init__(self) -> None:
        self._last_y = float(self.z[0])
        self._discretise()
        # the kernel loaded (or compiled) now, not at the node's first step after enable
        _eso_step(self._phi, self._inputs, np.zeros(4), 0.0, 0.0, 0.0)

    def _discretise(self) -> None:
        aa0, aa1, aa2 = self.aa
        a = np.array([[0.0, 1.0, 0.0, 0.0],
                      [0.0, 0.0, 1.0, 0.0],
                      [-aa0, -aa1, -aa2, 1.0],
                      [0.0, 0.0, 0.0, 0.0]])
        n = 4 if self.estimate_disturbance else 3
        a = a[:n, :n]
        gain = observer_gain(a, self.bandwidth)
        c = np.zeros(n)
        c[0] = 1.0
        # augmented state [z, u, y, ẏ]: u and the slope ẏ held, y ramps (first-order hold)
        block = np.zeros((n + 3, n + 3))
        block[:n, :n] = a - np.outer(gain, c)
        block[2, n] = self.bb0
        block[:n, n + 1] = gain
        block[n + 1, n + 2] = 1.0
        transition = expm(block * self.period)
        self._phi = np.zeros((4, 4))
        self._phi[:n, :n] = transition[:n, :n]
        self._inputs = np.zeros((4, 3))           # columns: u(k−1), y(k−1), (y(k) − y(k−1))/T
        self._inputs[:n, :] = transition[:n, n:]
        self._inputs[:, 2] /= self.period
        self._error_dynamics = transition[:n, :n]

    @property
    def error_dynamics(self) -> np.ndarray:
        """e^{(A−LC)T}: the estimation error's transition matrix (eigenvalues e^{−ω_o T})."""
        return self._error_dynamics

    def set_model(self, aa: tuple[float, float, float], bb0: float) -> None:
        """Switch to a new nominal model (e.g. from the identifier); the estimate is kept."""
        self.aa = tuple(float(v) for v in aa)
        self.bb0 = float(bb0)
        self._discretise()

    def reset(self, y: float = 0.0, dy: float = 0.0) -> None:
        self.z = np.array([y, dy, 0.0, 0.0])
        self._last_y = float(y)

    def take_state(self, other: 'ExtendedStateObserver') -> None:
        """Continue from ``other``'s estimate (a retuned observer replacing a running one)."""
        self.z = other.z.copy()
        self._last_y = other._last_y

    def update(self, y_meas: float, u: float) -> np.ndarray:
        """Advance one period with the input ``u`` (A) applied over it and the new sample
        ``y_meas`` (m) taken at its end (the previous sample is remembered)."""
        self.z = _eso_step(self._phi, self._inputs, self.z, float(u), self._last_y,
                           float(y_meas))
        self._last_y = float(y_meas)
        return self.z

    @property
    def disturbance(self) -> float:
        return float(self.z[3])


@dataclass
class AdaptiveFeedforward:
    """Adaptive feed-forward cancellation of a periodic disturbance (paper eq. 29)."""

    omega: float = 10.0        # ω_d, rad/s
    period: float = 0.01       # T, s (the control period)
    step: float = 0.0          # λ, A/m per sample (0 disables)
    phase: float = 0.0         # θ, rad
    limit: float = 0.004       # A, bound on |p|, |q|
    p: float = 0.0
    q: float = 0.0
    k: int = 0

    def reset(self) -> None:
        self.p = self.q = 0.0
        self.k = 0

    def update(self, error: float) -> float:
        """Return u_afc(k) from p(k−1), q(k−1), then adapt p, q with e(k) (m)."""
        angle = self.omega * self.period * self.k
        u = self.p * math.sin(angle) + self.q * math.cos(angle)
        limit = self.limit
        if (self.step == 0.0 and math.isfinite(error)
                and -limit <= self.p <= limit and -limit <= self.q <= limit):
            self.k += 1                               # λ = 0: p + 0·e·sin(…) = p, nothing to do
            return u
        # clipped as np.clip does it: max, then min
        self.p = float(min(max(self.p + self.step * error * math.sin(angle + self.phase),
                               -limit), limit))
        self.q = float(min(max(self.q + self.step * error * math.cos(angle + self.phase),
                               -limit), limit))
        self.k += 1
        return u
