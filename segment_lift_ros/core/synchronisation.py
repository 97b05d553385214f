"""Deviation coupling fused with a single-neuron PID (paper §4.3.1, docs/design.md §5.5).

Deviation coupling: cylinder i's synchronising correction is driven by the difference between
its tracking error and the other's, ε_i = e_i − e_j (e = r − y, m). ε_L > 0 means the left
cylinder lags the right one relative to its reference, so it needs more flow; ε_R = −ε_L.

Single neuron (eq. 30, 31), per cylinder, inputs in mm (the paper's units, ``error_scale``):

    x1 = ε(k),  x2 = T Σ ε(j) (anti-windup: frozen while the output saturates),  x3 = (ε(k) − ε(k−1))/T
    w_i(k) = w_i(k−1) + η_i ε(k) x_i(k)             (supervised delta rule, target ε = 0)
    w̄ = w / Σ|w_j|                                   (normalised weights)
    u(k) = K(k) Σ w̄_i x_i,   K(k) = K0 + η_u |ε(k)|   (A per mm)

**Corrections.** Eq. 31 as printed sets K_u = η_u |n_d − n|, which makes the output vanish
quadratically at small error and leaves the loop without stiffness near synchronism; the gain
here is K0 + η_u|ε|. The paper's kp = ki = 0.01, kd = 0 are the learning rates η_P, η_I, η_D.
Weights are kept non-negative (a negative proportional weight would turn coupling into
de-coupling), the normalised integral weight is capped at ``max_integral_share`` (the delta
rule otherwise drives the neuron to pure integral action, which with the cylinder's own
integration is a double integrator and oscillates — seen in the batch loop), and the output
is limited to ``output_limit`` (A).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .deadzone import DeadZoneCompensator
from .fused import dot3


@dataclass
class SingleNeuronPID:
    gain: float = 2.0e-4                 # K0, A per mm of coupling error
    gain_rate: float = 0.0               # η_u, A per mm²
    learning: tuple[float, float, float] = (0.01, 0.01, 0.0)   # η_P, η_I, η_D (paper kp, ki, kd)
    initial_weights: tuple[float, float, float] = (0.6, 0.4, 0.0)
    period: float = 0.01                 # s
    output_limit: float = 0.008          # A
    integral_limit: float = 50.0         # mm·s
    error_scale: float = 1000.0          # mm per m
    max_integral_share: float = 0.2      # cap on the normalised I weight
    integral: float = 0.0
    _previous: float | None = None

    def __post_init__(self) -> None:
        dot3(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)     # compiled kernel loaded now, not at a first step
        self.reset()

    @property
    def weights(self) -> np.ndarray:
        """The raw (unnormalised) weights [w_P, w_I, w_D]."""
        return np.array(self._weights)

    @weights.setter
    def weights(self, value) -> None:
        self._weights = [float(v) for v in value]

    def reset(self) -> None:
        self._weights = [float(v) for v in self.initial_weights]
        self.integral = 0.0
        self._previous = None

    def update(self, coupling_error: float) -> float:
        """One period with ε(k) in m; returns the synchronising current (A).

        Python floats for the three inputs and weights, in numpy's order of operations (the
        sum of |w| left to right, clipping max then min); the output's Σ w̄_i x_i in the order
        of numpy's dot on its BLAS (``core.fused.dot3``: OpenBLAS fuses the multiply-adds),
        so the result is bit-identical to the vectorised form."""
        e = float(coupling_error) * float(self.error_scale)    # floats into the compiled dot
        previous = e if self._previous is None else self._previous
        self._previous = e
        limit = self.integral_limit
        candidate = min(max(self.integral + e * self.period, -limit), limit)
        x = [e, candidate, (e - previous) / self.period]
        self._weights = [max(w + (rate * e) * xi, 0.0)
                         for w, rate, xi in zip(self._weights, self.learning, x)]
        w0, w1, w2 = self._weights
        total = abs(w0) + abs(w1) + abs(w2)
        normalised = [w0 / total, w1 / total, w2 / total] if total > 0 else self._weights
        share = self.max_integral_share
        if normalised[1] > share:
            # With an integrating plant (position from flow) a neuron that learns itself into
            # pure integral action is a double integrator in the loop, i.e. unstable: cap it.
            n0, _, n2 = normalised
            rest = n0 + n2
            scale = (1.0 - share) / rest if rest > 0 else 0.0
            normalised = [1.0 - share if rest <= 0 else n0 * scale, share, n2 * scale]
        gain = self.gain + self.gain_rate * abs(e)
        u = gain * dot3(*normalised, *x)
        if abs(u) < self.output_limit or _sign(u) != _sign(e):
            self.integral = candidate   # conditional integration: anti-windup
        return min(max(u, -self.output_limit), self.output_limit)


def _sign(v: float) -> float:
    """``np.sign`` of one float: −1, 0 or +1, NaN for NaN."""
    return 1.0 if v > 0 else (-1.0 if v < 0 else (0.0 if v == 0 else math.nan))


@dataclass
class DeviationCoupling:
    """Both cylinders' corrections from their tracking errors e = [e_L, e_R] (m)."""

    left: SingleNeuronPID
    right: SingleNeuronPID

    def reset(self) -> None:
        self.left.reset()
        self.right.reset()

    def update(self, tracking_error: np.ndarray) -> np.ndarray:
        e_left, e_right = float(tracking_error[0]), float(tracking_error[1])
        return np.array([self.left.update(e_left - e_right), self.right.update(e_right - e_left)])


@dataclass
class ReferenceCoupling:
    """Deviation coupling in one cylinder's reference: the side tracks (r + Δr, ṙ + Δṙ, r̈).

    **Why here.** Added to the valve current (``ValveMixer``, the paper's arrangement) the
    coupling is undone by the controller it bypasses: that side's ESO is told only its own
    demand, sees the coupling current's effect as a disturbance and, within its bandwidth
    (ω_o ≈ 22 rad/s tuned), cancels it through −d̂/bb0. Measured (``tools/ablation.py``,
    bench_loaded ×0.5): the shipped coupling moves the sync error by a few per cent either
    way, −10 % with one valve 30 % weaker (the valves then carry ≈ 21 µA rms of coupling
    current that the two ESOs oppose). Telling the ESO the coupling current ends the
    observer's cancellation but not the law's: the coupling's effect on y is then a
    tracking error of the SMC, ṡ = −reach(s) − bb0·u_sync, and two laws with different
    goals (e_i → 0 against y_L = y_R) drive one valve; measured (seeds 1, 2) the breakaway
    transient grows: sync 0.24 against 0.19 mm at the shipped gain, 0.40–0.49 mm at the
    core default 2e-4 A/mm. In the reference both goals agree: each SMC tracks the
    synchronised reference, and its ESO sees no input it was not told of.

    **The law.** ε = e_own − e_other with e = r̄ − y against the common reference r̄ (the
    mean of the two: the lift manager latches each side's measured position when a hold
    starts, and two single readings differ by the sensor noise, up to ≈ 0.1 mm, which a
    coupling on e_i = r_i − y_i would turn into a tilt). The neuron (``SingleNeuronPID``, gain
    K in m/s per mm) gives a reference *velocity* correction Δṙ = K ε, integrated into Δr
    (|Δr| ≤ ``offset_limit``). The velocity form matters: the tuned surface
    s = c1 e1 + c2 ė1 + ë1 (c1 ≈ 26, c2 ≈ 175) corrects a position offset only with its slow
    pole c1/c2 ≈ 0.15 s⁻¹ but a velocity error at the reaching-law rate (k0/φ ≈ 14 s⁻¹), so
    the lagging side speeds up, the leading one slows down and the difference closes as
    ε̇ ≈ −2K ε. Because Δr already integrates, the neuron's integral weight is held at 0 (an
    integral on top would make the loop a double integrator); with η_D = 0 (paper) the neuron
    is then the P law K ε within its output limit. Both sides run the same law on opposite
    errors, so Δr_L = −Δr_R: the mean of the references is untouched.

    **At rest** (a hold) the coupling stands aside: the neuron restarts and Δr returns to 0
    over ``release`` s. In a hold the tuned SMC has almost no position stiffness and the
    cylinder creeps through the friction's low-velocity knee; acting there the coupling made
    Δr and y_L − y_R oscillate by ±0.02–0.04 mm (final error 0.02–0.05 mm against ≤ 0.024 mm
    without coupling).
    """

    neuron: SingleNeuronPID          # output Δṙ in m/s
    period: float = 0.01             # s
    offset_limit: float = 0.002      # m, bound on |Δr|
    release: float = 1.0             # τ_r, s: at rest Δr returns to 0 with this time constant
    offset: float = 0.0              # Δr, m
    rate: float = 0.0                # Δṙ, m/s

    def reset(self) -> None:
        self.neuron.reset()
        self.offset = self.rate = 0.0

    def update(self, own_error: float, other_error: float,
               moving: bool = True) -> tuple[float, float]:
        """(Δr m, Δṙ m/s) for this period from both errors e = r̄ − y (m).
        ``moving``: the reference moves; at rest (a hold) the neuron restarts and Δr returns
        to 0 over ``release`` s."""
        if moving:
            rate = self.neuron.update(own_error - other_error)
        else:
            self.neuron.reset()
            rate = -self.offset / max(self.release, self.period)
        offset = float(np.clip(self.offset + self.period * rate,
                               -self.offset_limit, self.offset_limit))
        self.rate = (offset - self.offset) / self.period
        self.offset = offset
        return self.offset, self.rate


def synchronisation_error(position: np.ndarray) -> float:
    """y_L − y_R (m)."""
    return float(position[0] - position[1])


@dataclass
class ValveMixer:
    """Synchroniser output stage: controller demands + coupling -> valve currents (A).

    u_eff = u_ctrl + u_sync (deviation coupling, optional); i = C(u_eff) if dead-zone
    compensation is on (``deadzone.DeadZoneCompensator``); i saturated to ±rated.
    Each controller's observer is told its own demand only (``stages.ControllerStage``): told
    the total, the SMC cancelled the coupling and the two loops oscillated against each other.
    So without compensation the dead zone is part of the disturbance the ESO absorbs (as in the
    paper). The same ESO absorbs most of the coupling current, too: ``ReferenceCoupling``
    (``sync_mode: reference``) puts the coupling where it acts, and the mixer has none then.
    """

    coupling: DeviationCoupling | None
    compensator: DeadZoneCompensator | None
    rated: float = 0.040
    excitation: tuple = ()        # per valve: core.excitation.PRBS (identification runs)

    def reset(self) -> None:
        if self.coupling is not None:
            self.coupling.reset()
        if self.compensator is not None:
            self.compensator.reset()

    def mix(self, demand: np.ndarray, tracking_error: np.ndarray,
            t: float | None = None, holding: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Return (valve currents, synchronising part) for demands (A) and errors e = r − y (m);
        ``t`` (s, the stamp time) drives the identification excitation when configured;
        ``holding`` (the reference at rest) selects the dead-zone hold hysteresis."""
        sync = (self.coupling.update(tracking_error) if self.coupling is not None
                else np.zeros(2))
        effective = np.asarray(demand, dtype=float) + sync
        if self.excitation and t is not None:
            effective = effective + np.array([prbs.value(t) for prbs in self.excitation])
        current = (self.compensator.compensate(effective, holding, tracking_error)
                   if self.compensator is not None else effective)
        rated = self.rated
        # np.clip's order (max, then min) on floats: a small array's clip costs more than this
        return np.array([min(max(c, -rated), rated) for c in current.tolist()]), sync
