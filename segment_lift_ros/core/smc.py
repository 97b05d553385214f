"""Sliding-mode controller with the improved reaching law (paper §4.1, docs/design.md §5.3).

Model (paper eq. 16/18), per cylinder, SI (y in m, u valve current in A):

    y''' + aa2 y'' + aa1 y' + aa0 y = bb0 u + d

Error states (eq. 22): e1 = r − y, e2 = ė1, e3 = ë1; surface (eq. 24) s = c1 e1 + c2 e2 + e3.

**Correction of eq. 25.** As printed, ṡ = −k0 tanh|s| − k1 |s|^{tanh|s|} has no sign and
cannot satisfy s·ṡ < 0 (eq. 28) for s < 0. The intended law is

    ṡ = −k0 tanh(s/φ) − k1 |s|^{tanh|s|} sgn(s)        (φ: boundary layer)

so s·ṡ = −k0 s tanh(s/φ) − k1 |s|^{1+tanh|s|} < 0 for s ≠ 0.

**Control (eq. 23 → eq. 26, including the reference's own derivatives).** With
ė3 = r''' − y''' and y''' from the model, setting ṡ = c1 e2 + c2 e3 + ė3 to the reaching law gives

    u = [ r''' + aa0 y + aa1 ẏ + aa2 ÿ − d̂ + c1 e2 + c2 e3
          + k0 tanh(s/φ) + k1 |s|^{tanh|s|} sgn(s) ] / bb0

where ẏ, ÿ and d̂ come from the extended state observer (``observers.py``), r, ṙ, r̈ from the
reference and r''' from the difference of successive r̈. The paper's eq. 26 drops r''' and
writes the model terms with mixed signs; this is the derivation written out.

Units: the reaching-law gains are the paper's (its bench worked in mm): s enters the law in
mm/s² (``law_scale`` = 1000 per m) and the law's output is converted back to m/s³, so
k0 = k1 = 2.4 mean 2.4 mm/s³.

``ClassicSMC`` is the baseline: same surface and model, exponential reaching law
ṡ = −ε sgn(s)·(smoothed) − k s, no disturbance estimate (a 3-state observer), no AFC.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from .observers import AdaptiveFeedforward, ExtendedStateObserver


@dataclass(frozen=True)
class NominalModel:
    """Continuous model of eq. 16: y''' + aa2 y'' + aa1 y' + aa0 y = bb0 u + d (SI)."""

    aa0: float
    aa1: float
    aa2: float
    bb0: float

    @classmethod
    def valve_cylinder(cls, velocity_gain: float, bandwidth: float, damping: float) -> 'NominalModel':
        """Velocity source behind a second-order lag (paper eq. 6): Y/U = K_v ω²/(s(s²+2ζωs+ω²)).

        ``velocity_gain`` K_v in m/(s·A) per ampere of the model's input (the controller's
        demand: ``methods.controller_model``), ``bandwidth`` ω in rad/s.
        """
        return cls(0.0, bandwidth ** 2, 2.0 * damping * bandwidth, velocity_gain * bandwidth ** 2)


def plausible_model(model: NominalModel, nominal: NominalModel,
                    tolerance: float = 3.0) -> tuple[bool, str]:
    """Is an identified model safe to switch to? (the controller's own guard)

    The valve-controlled cylinder integrates flow into position, so its low-frequency
    behaviour is ẏ ≈ K_v u with K_v = bb0/aa1 when aa0 ≈ 0. An identified model is accepted
    only if it is integrating (aa0 ≤ 0.05·aa1 per second, i.e. no spurious position
    stiffness), stable (aa1, aa2 > 0) and its velocity gain lies within ``tolerance`` × of the
    nominal one; otherwise the controller keeps its current model.
    """
    values = (model.aa0, model.aa1, model.aa2, model.bb0)
    if not all(math.isfinite(v) for v in values):
        return False, 'non-finite coefficients'
    if model.aa1 <= 0 or model.aa2 <= 0 or model.bb0 <= 0:
        return False, (f'not a stable positive-gain model (aa1={model.aa1:.3g}, '
                       f'aa2={model.aa2:.3g}, bb0={model.bb0:.3g})')
    if abs(model.aa0) > 0.05 * model.aa1:
        return False, f'not integrating: aa0 = {model.aa0:.3g} vs aa1 = {model.aa1:.3g}'
    gain, reference = model.bb0 / model.aa1, nominal.bb0 / nominal.aa1
    if not reference / tolerance <= gain <= reference * tolerance:
        return False, (f'velocity gain {gain:.3g} m/(s·A) more than {tolerance:g}× away from '
                       f'the nominal {reference:.3g}')
    return True, 'ok'


def adapt_velocity_gain(nominal: NominalModel, identified: NominalModel) -> NominalModel:
    """The nominal model with the identified low-frequency velocity gain bb0/aa1.

    At a 10 ms sample period the valve/hydraulic pole pair (≈ 60 rad/s, ≈ 30 Hz) is poorly
    determined by a third-order ARX fit (ω came out 12–80 rad/s, ζ 0.03–0.2 on the same
    plant), while the integrating gain — how fast the cylinder moves per ampere — is well
    determined and is what changes with the valve, oil and load. This keeps ω, ζ.
    """
    gain = identified.bb0 / identified.aa1
    return NominalModel(nominal.aa0, nominal.aa1, nominal.aa2, gain * nominal.aa1)


def improved_reaching_law(s: float, k0: float, k1: float, phi: float) -> float:
    """−ṡ of the corrected law: k0 tanh(s/φ) + k1 |s|^{tanh|s|} sgn(s) (same units as s)."""
    a = abs(s)
    return k0 * math.tanh(s / phi) + k1 * (a ** math.tanh(a)) * math.copysign(1.0, s) * (a > 0)


@dataclass
class SMCGains:
    c1: float = 30.0          # 1/s²
    c2: float = 30.0          # 1/s
    k0: float = 2.4           # mm/s³ (paper units, see module doc)
    k1: float = 2.4           # mm/s³
    phi: float = 1.0          # boundary layer, mm/s²
    law_scale: float = 1000.0  # per m: s is evaluated in mm/s² inside the reaching law


@dataclass
class ReferenceDerivative:
    """r''' by differencing successive reference accelerations (the reference is jerk-limited)."""

    period: float
    _last: float | None = None

    def reset(self) -> None:
        self._last = None

    def update(self, acceleration: float) -> float:
        jerk = 0.0 if self._last is None else (acceleration - self._last) / self.period
        self._last = acceleration
        return jerk


@dataclass
class SlidingModeController:
    """Proposed per-cylinder law: improved-reaching-law SMC + ESO (+ AFC)."""

    model: NominalModel
    gains: SMCGains
    period: float = 0.01               # s
    observer_bandwidth: float = 40.0   # rad/s
    output_limit: float = 0.040        # A
    afc: AdaptiveFeedforward | None = None
    use_disturbance: bool = True
    observer: ExtendedStateObserver = field(init=False)
    jerk: ReferenceDerivative = field(init=False)
    surface: float = 0.0
    started: bool = False

    def __post_init__(self) -> None:
        self.observer = ExtendedStateObserver((self.model.aa0, self.model.aa1, self.model.aa2),
                                              self.model.bb0, self.observer_bandwidth, self.period,
                                              estimate_disturbance=self.use_disturbance)
        self.jerk = ReferenceDerivative(self.period)

    def set_model(self, model: NominalModel) -> None:
        self.model = model
        self.observer.set_model((model.aa0, model.aa1, model.aa2), model.bb0)

    def reset(self) -> None:
        self.started = False
        self.surface = 0.0
        self.jerk.reset()
        if self.afc is not None:
            self.afc.reset()

    def update(self, y: float, dy: float, r: float, dr: float, ddr: float,
               u_applied: float) -> float:
        """One control period: measured (filtered) y (m), ẏ (m/s), reference r, ṙ, r̈, and the
        valve-current demand applied over the last period (A). Returns the demand (A)."""
        if not self.started:
            self.observer.reset(y, dy)
            self.started = True
        else:
            self.observer.update(y, u_applied)
        z0, z1, z2, z3 = self.observer.z.tolist()     # Python floats: scalar arithmetic
        m, g = self.model, self.gains
        e1 = r - y
        e2 = dr - z1
        e3 = ddr - z2
        s = g.c1 * e1 + g.c2 * e2 + e3
        self.surface = s
        jerk = self.jerk.update(ddr)
        d_hat = z3 if self.use_disturbance else 0.0
        u = (jerk + m.aa0 * z0 + m.aa1 * z1 + m.aa2 * z2 - d_hat
             + g.c1 * e2 + g.c2 * e3 + self.reaching(s)) / m.bb0
        if self.afc is not None:
            u += self.afc.update(e1)
        limit = self.output_limit
        return float(min(max(u, -limit), limit))      # np.clip's order: max, then min

    def reaching(self, s: float) -> float:
        """−ṡ demanded by the corrected improved reaching law, in m/s³."""
        g = self.gains
        return improved_reaching_law(s * g.law_scale, g.k0, g.k1, g.phi) / g.law_scale


@dataclass
class ClassicSMC(SlidingModeController):
    """Baseline: exponential reaching law ṡ = −ε tanh(s/φ) − k s; no ESO disturbance, no AFC."""

    epsilon: float = 2.4    # mm/s³
    rate: float = 5.0       # k, 1/s

    def __post_init__(self) -> None:
        self.use_disturbance = False
        self.afc = None
        super().__post_init__()

    def reaching(self, s: float) -> float:
        """−ṡ of the exponential law ε tanh(s/φ) + k s, in m/s³."""
        g = self.gains
        return self.epsilon * math.tanh(s * g.law_scale / g.phi) / g.law_scale + self.rate * s
