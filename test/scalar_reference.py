"""The vectorised (numpy on the pair) forms of the batch hot path's steps, as they were before
their scalar rewrites: the references the bit-identity tests compare the shipped code with."""
from __future__ import annotations

import math
from fractions import Fraction

import numpy as np

from segment_lift_ros.core.deadzone import ERROR_TIME, DeadZoneCompensator
from segment_lift_ros.core.filtering import DisplacementKalman
from segment_lift_ros.core.observers import ExtendedStateObserver
from segment_lift_ros.core.synchronisation import SingleNeuronPID


def exact_fma(a: float, b: float, c: float) -> float:
    """a·b + c rounded once (IEEE fused multiply-add), by exact rational arithmetic: the
    sign of an exact zero as IEEE gives it (−0 only when a·b and c are both −0); NaN and inf
    as the unfused form gives them."""
    if not (math.isfinite(a) and math.isfinite(b) and math.isfinite(c)):
        return a * b + c
    exact = Fraction(a) * Fraction(b) + Fraction(c)
    if exact == 0:
        product_is_negative_zero = (a == 0.0 or b == 0.0) and (
            math.copysign(1.0, a) * math.copysign(1.0, b) < 0.0)
        return -0.0 if product_is_negative_zero and c == 0.0 and math.copysign(1.0, c) < 0.0 \
            else 0.0
    return float(exact)


def fma_chain_dot3(a, x) -> float:
    """a · x (three terms) as ``core.fused.dot3`` defines it, fma(a2, x2, fma(a1, x1,
    fma(a0, x0, 0))), independent of numpy: its OpenBLAS summed three terms that way when
    the batch path was compiled (an Intel machine, Haswell kernels), and on an AMD EPYC with
    numpy 2.4.6 (OpenBLAS 0.3.31) sums them unfused,
    (a0·x0 + a1·x1) + a2·x2, so numpy's own ``@`` is no fixed reference."""
    a0, a1, a2 = (float(v) for v in a)
    x0, x1, x2 = (float(v) for v in x)
    return exact_fma(a2, x2, exact_fma(a1, x1, exact_fma(a0, x0, 0.0)))


class VectorDeadZone(DeadZoneCompensator):
    """``DeadZoneCompensator.compensate`` with numpy arrays for the pair (state as arrays)."""

    def reset(self) -> None:
        super().reset()
        self._side = np.zeros_like(self.width)
        self._holding = np.zeros(self.width.shape, dtype=bool)
        self._settled = np.zeros_like(self.width)
        self._error = np.zeros_like(self.width)

    def compensate(self, effective, holding=False, error=None):
        u = np.asarray(effective, dtype=float)
        if error is not None:
            self._error += min(1.0, self.period / ERROR_TIME) * (np.asarray(error) - self._error)
        hold = np.full(self.width.shape, bool(holding and self.hold_hysteresis > 0))
        if self.hold_band > 0 and error is not None:
            near = np.abs(self._error) <= self.hold_band
            far = np.abs(self._error) > 2.0 * self.hold_band
            self._settled = np.where(hold & near, self._settled + self.period, 0.0)
            settled = self._settled >= self.hold_dwell - 0.5 * self.period
            hold &= np.where(self._holding, ~far, settled)
        if self.hold_side != 0:
            self._side = np.where(hold & ~self._holding, float(np.sign(self.hold_side)),
                                  self._side)
        self._holding = hold
        smooth = np.tanh(u / self.smoothing)
        h = np.where(hold, self.hold_hysteresis, self.hysteresis)
        remembered = np.where(u > h, 1.0, np.where(u < -h, -1.0, self._side))
        if self.hold_side != 0:
            s = float(np.sign(self.hold_side))
            remembered = np.where(hold & (s * u > 0), s, remembered)
        following = np.where(u > 0, 1.0, np.where(u < 0, -1.0, self._side))
        self._side = np.where(h > 0, remembered, following)
        selector = np.where(h > 0, self._side, smooth)
        width = self._w_mean + selector * self._w_half
        gain = self._g_max
        if self._gains_differ:
            side = np.tanh(u / self.gain_smoothing)
            gain = (self._g_max - (self._g_max - self.gain_extend) * np.maximum(side, 0.0) ** 2
                    - (self._g_max - self.gain_retract) * np.minimum(side, 0.0) ** 2)
        return u * (1.0 - width / self.rated) / gain + (self._w_half + selector * self._w_mean)


class VectorNeuron(SingleNeuronPID):
    """``SingleNeuronPID.update`` with numpy arrays for the three inputs and weights."""

    def reset(self) -> None:
        super().reset()
        self.weights = np.asarray(self.initial_weights, dtype=float).copy()

    def update(self, coupling_error):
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
            rest = normalised[0] + normalised[2]
            normalised = np.array([normalised[0], 0.0, normalised[2]]) * (
                (1.0 - self.max_integral_share) / rest if rest > 0 else 0.0)
            normalised[1] = self.max_integral_share
            if rest <= 0:
                normalised[0] = 1.0 - self.max_integral_share
        gain = self.gain + self.gain_rate * abs(e)
        u = gain * fma_chain_dot3(normalised, x)
        if abs(u) < self.output_limit or np.sign(u) != np.sign(e):
            self.integral = candidate
        return float(np.clip(u, -self.output_limit, self.output_limit))


class MatmulKalman(DisplacementKalman):
    """``DisplacementKalman`` with its predict and update as numpy matmuls on the stack."""

    def _predict(self, dt):
        F, Q = self._transition(dt)
        s = self.state
        s.x = s.x @ F.T
        s.P = F @ s.P @ F.T + Q

    def _update(self, mask, nu, S, r):
        s = self.state
        if all(mask):
            P = s.P
            K = P[:, :, 0] / np.array(S)[:, None]
            s.x += K * np.array(nu)[:, None]
        else:
            rows = np.flatnonzero(mask)
            P = s.P[rows]
            K = P[:, :, 0] / np.array(S)[rows, None]
            s.x[rows] = s.x[rows] + K * np.array(nu)[rows, None]
        m = self.config.order
        A = np.broadcast_to(np.eye(m), (P.shape[0], m, m)).copy()
        A[:, :, 0] -= K
        P = A @ P @ np.swapaxes(A, 1, 2) + r * K[:, :, None] * K[:, None, :]
        P = 0.5 * (P + np.swapaxes(P, 1, 2))
        if all(mask):
            s.P = P
        else:
            s.P[rows] = P


class MatmulObserver(ExtendedStateObserver):
    """``ExtendedStateObserver.update`` as the two numpy matrix-vector products."""

    def update(self, y_meas, u):
        self.z = self._phi @ self.z + self._inputs @ np.array(
            [u, self._last_y, (y_meas - self._last_y)])
        self._last_y = float(y_meas)
        return self.z
