"""Discrete model (7) <-> continuous model (16), and the validity check of an identified model.

Discrete (paper eq. 7, sample period dt, zero-order-hold input)::

    y(k) + a1 y(k-1) + a2 y(k-2) + a3 y(k-3) = b1 u(k-1) + d

Continuous (paper eq. 16, the form the sliding-mode law of §4.1 uses)::

    y''' + aa2 y'' + aa1 y' + aa0 y = bb0 u + dc

with y in m, u the valve current in A, t in s (aa0 in 1/s³, aa1 in 1/s², aa2 in 1/s,
bb0 in m/(A·s³), dc in m/s³).

Conversion (:func:`discrete_to_continuous`): the discrete poles z_i (roots of
z³ + a1 z² + a2 z + a3) map to s_i = ln(z_i)/dt — the exact pole map of ZOH sampling. A pole
within ``integrator_tol`` (rad/s) of z = 1 is an integrator (s = 0); a complex pair maps to
a complex pair; a negative-real pole (or z = 0) has no continuous equivalent and is refused.
The continuous polynomial is Π(s − s_i). Eq. 7 has a single numerator tap, while the ZOH
discretisation of eq. 16 has three, so only the *gain* can be matched: bb0 (and dc, which
enters like a constant input) make the continuous model's ZOH discretisation have the
discrete model's DC gain — or, with m integrators, the same m-th derivative per unit input
in steady state (ramp rate for m = 1):

    bb0 = c_m · b1 / (dt^m · Π_{non-integrator poles} (1 − z_i)),   dc = bb0 · d / b1

where c_m is the coefficient of s^m of the continuous polynomial (aa0 for m = 0, aa1 for
m = 1). The transients then agree up to the numerator's extra spread of about one sample.

:func:`continuous_to_discrete` is the inverse: exact ZOH discretisation
(``scipy.signal.cont2discrete``) for the poles, and the single tap b1 = B(1), d likewise,
with the same gain.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

# Poles with |ln z|/dt below this (rad/s) count as the integrator of the cylinder.
INTEGRATOR_TOL = 0.05


@dataclass(frozen=True)
class ContinuousModel:
    """y''' + aa2 y'' + aa1 y' + aa0 y = bb0 u + dc (paper eq. 16), SI units."""

    aa0: float
    aa1: float
    aa2: float
    bb0: float
    dc: float = 0.0

    @property
    def denominator(self) -> np.ndarray:
        return np.array([1.0, self.aa2, self.aa1, self.aa0])

    @property
    def poles(self) -> np.ndarray:
        return np.roots(self.denominator)

    def as_tuple(self) -> tuple[float, float, float, float, float]:
        return (self.aa0, self.aa1, self.aa2, self.bb0, self.dc)


def discrete_poles(theta: Sequence[float]) -> np.ndarray:
    """Roots of z³ + a1 z² + a2 z + a3 for θ = [a1, a2, a3, b1, d]."""
    theta = _check_theta(theta)
    return np.roots(np.r_[1.0, theta[:3]])


def _check_theta(theta: Sequence[float]) -> np.ndarray:
    theta = np.asarray(theta, dtype=float)
    if theta.shape != (5,):
        raise ValueError(f'theta must be [a1, a2, a3, b1, d], got shape {theta.shape}')
    if not np.all(np.isfinite(theta)):
        raise ValueError(f'theta must be finite, got {theta.tolist()}')
    return theta


def _check_dt(dt: float) -> float:
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f'dt must be a positive sample period in s, got {dt}')
    return float(dt)


def continuous_poles(theta: Sequence[float], dt: float,
                     integrator_tol: float = INTEGRATOR_TOL) -> tuple[np.ndarray, np.ndarray]:
    """s_i = ln(z_i)/dt (rad/s) for the discrete poles; returns (s, is_integrator).

    Raises ValueError for a pole on the negative real axis or at z = 0.
    """
    dt = _check_dt(dt)
    z = discrete_poles(theta)
    s = np.zeros(z.size, dtype=complex)
    integrator = np.zeros(z.size, dtype=bool)
    for i, zi in enumerate(z):
        if abs(zi.imag) <= 1e-9 * max(abs(zi), 1e-12):
            zi = complex(zi.real, 0.0)
            if zi.real <= 0.0:
                raise ValueError(
                    f'discrete pole z = {zi.real:.6g} lies on the negative real axis (or at 0): '
                    'it has no continuous-time equivalent under zero-order hold '
                    '(ln z is not real); the model is not a sampled continuous system')
        si = np.log(zi) / dt
        if abs(si) < integrator_tol:
            si, integrator[i] = 0.0, True
        s[i] = si
    return s, integrator


def discrete_to_continuous(theta: Sequence[float], dt: float,
                           integrator_tol: float = INTEGRATOR_TOL) -> ContinuousModel:
    """Continuous model (16) with the poles and the gain of discrete model (7); see module doc.

    theta: [a1, a2, a3, b1, d] of eq. 7; dt: sample period (s).
    """
    theta = _check_theta(theta)
    dt = _check_dt(dt)
    s, integrator = continuous_poles(theta, dt, integrator_tol)
    den = np.real_if_close(np.poly(s), tol=1e6).real      # [1, aa2, aa1, aa0]
    z = discrete_poles(theta)
    m = int(integrator.sum())
    rest = np.prod(1.0 - z[~integrator]).real if np.any(~integrator) else 1.0
    c_m = den[3 - m]                                       # coefficient of s^m
    gain = c_m / (dt ** m * rest)
    b1, d = theta[3], theta[4]
    return ContinuousModel(aa0=float(den[3]), aa1=float(den[2]), aa2=float(den[1]),
                           bb0=float(gain * b1), dc=float(gain * d))


def zoh_transfer(model: ContinuousModel, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH discretisation of bb0/(s³ + aa2 s² + aa1 s + aa0): (num, den) in z⁻¹."""
    from scipy.signal import cont2discrete    # here: scipy.signal takes ~1 s to import
    dt = _check_dt(dt)
    num, den, _ = cont2discrete(([model.bb0], model.denominator), dt, method='zoh')
    return np.asarray(num, dtype=float).ravel(), np.asarray(den, dtype=float).ravel()


def continuous_to_discrete(model: ContinuousModel, dt: float) -> np.ndarray:
    """θ = [a1, a2, a3, b1, d] of eq. 7 from model (16) sampled with ZOH at dt (s).

    The poles are exact; the three-tap ZOH numerator B(z) is collapsed to the single tap
    b1 = B(1) (same DC gain / ramp rate), and dc to d the same way.
    """
    values = model.as_tuple()
    if not all(math.isfinite(v) for v in values):
        raise ValueError(f'continuous model must be finite, got {values}')
    unit = ContinuousModel(model.aa0, model.aa1, model.aa2, 1.0, 0.0)
    num, den = zoh_transfer(unit, dt)
    gain = float(num.sum())                                # B(1) per unit bb0
    return np.array([den[1], den[2], den[3], model.bb0 * gain, model.dc * gain])


def step_response(theta: Sequence[float], n: int) -> np.ndarray:
    """Unit-step (u = 1 A from k = 0) response of eq. 7 for k = 0..n-1 (m), d ignored."""
    from scipy.signal import lfilter
    theta = _check_theta(theta)
    return lfilter([0.0, theta[3]], np.r_[1.0, theta[:3]], np.ones(n))


# --- validity of an identified model -----------------------------------------------------

@dataclass(frozen=True)
class ValidityLimits:
    """Thresholds of :func:`model_is_valid`.

    max_pole_radius: largest |z| allowed for the non-integrating poles (< 1 = stable margin).
    integrator_tol: |ln z|/dt (rad/s) within which a pole counts as the integrator.
    max_integrators: integrating poles allowed (the cylinder has one).
    min_b1: smallest b1 (m/A per sample); b1 must be positive (positive current lifts).
    min_fit: smallest free-run simulation fit (1 = perfect) when a fit is given.
    min_damping: smallest damping ratio ζ = −Re(s)/|s| of a complex continuous pole pair
        (0 = no limit); lightly damped identified pairs make a poor nominal model.
    """

    max_pole_radius: float = 0.999
    integrator_tol: float = INTEGRATOR_TOL
    max_integrators: int = 1
    min_b1: float = 0.0
    min_fit: float = 0.5
    min_damping: float = 0.0


def model_is_valid(theta: Sequence[float], dt: float, fit: float | None = None,
                   limits: ValidityLimits = ValidityLimits()) -> tuple[bool, str]:
    """Is model (7) safe to hand to the controllers? Returns (valid, reason).

    Checks: five finite values; poles inside the unit circle (radius ≤ max_pole_radius)
    except at most ``max_integrators`` integrators; convertible to model (16) (no
    negative-real pole); complex pairs damped at least ``min_damping``; b1 > min_b1; and,
    when ``fit`` is given, fit ≥ min_fit.
    """
    try:
        theta = _check_theta(theta)
        dt = _check_dt(dt)
    except ValueError as exc:
        return False, str(exc)
    try:
        s, integrator = continuous_poles(theta, dt, limits.integrator_tol)
    except ValueError as exc:
        return False, str(exc)
    if integrator.sum() > limits.max_integrators:
        return False, (f'{int(integrator.sum())} integrating poles (at most '
                       f'{limits.max_integrators} allowed)')
    z = discrete_poles(theta)
    radius = np.abs(z[~integrator])
    if radius.size and radius.max() > limits.max_pole_radius:
        worst = z[~integrator][np.argmax(radius)]
        return False, (f'pole z = {worst:.4g} (|z| = {radius.max():.4f}) outside the stable '
                       f'radius {limits.max_pole_radius}')
    complex_poles = s[np.abs(s.imag) > 1e-9 * np.maximum(np.abs(s), 1e-12)]
    if complex_poles.size and limits.min_damping > 0:
        zeta = float(np.min(-complex_poles.real / np.abs(complex_poles)))
        if zeta < limits.min_damping:
            return False, f'pole pair damping ζ = {zeta:.3f} below {limits.min_damping}'
    if not theta[3] > limits.min_b1:
        return False, f'b1 = {theta[3]:.4g} must be > {limits.min_b1} (positive current lifts)'
    if fit is not None:
        if not math.isfinite(fit) or fit < limits.min_fit:
            return False, f'fit {fit:.3f} below {limits.min_fit}'
    return True, 'ok'
