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

from dataclasses import dataclass, field

import numpy as np

from .deadzone import DeadZoneCompensator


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
    weights: np.ndarray = field(init=False)
    integral: float = 0.0
    _previous: float | None = None

    def __post_init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self.weights = np.asarray(self.initial_weights, dtype=float).copy()
        self.integral = 0.0
        self._previous = None

    def update(self, coupling_error: float) -> float:
        """One period with ε(k) in m; returns the synchronising current (A)."""
        e = coupling_error * self.error_scale
        previous = e if self._previous is None else self._previous
        self._previous = e
        candidate = float(np.clip(self.integral + e * self.period,
                                  -self.integral_limit, self.integral_limit))
        x = np.array([e, candidate, (e - previous) / self.period])
        self.weights = np.maximum(self.weights + np.asarray(self.learning) * e * x, 0.0)
        total = float(np.sum(np.abs(self.weights)))
        normalised = self.weights / total if total > 0 else self.weights
        if normalised[1] > self.max_integral_share:
            # With an integrating plant (position from flow) a neuron that learns itself into
            # pure integral action is a double integrator in the loop, i.e. unstable: cap it.
            rest = normalised[0] + normalised[2]
            normalised = np.array([normalised[0], 0.0, normalised[2]]) * (
                (1.0 - self.max_integral_share) / rest if rest > 0 else 0.0)
            normalised[1] = self.max_integral_share
            if rest <= 0:
                normalised[0] = 1.0 - self.max_integral_share
        gain = self.gain + self.gain_rate * abs(e)
        u = gain * float(normalised @ x)
        if abs(u) < self.output_limit or np.sign(u) != np.sign(e):
            self.integral = candidate   # conditional integration: anti-windup
        return float(np.clip(u, -self.output_limit, self.output_limit))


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
    paper).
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
        current = (self.compensator.compensate(effective, holding)
                   if self.compensator is not None else effective)
        return np.clip(current, -self.rated, self.rated), sync
