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

**The hold mode** (``hold_hysteresis`` > 0; the controllers' default 0.2 mA,
``methods.DEFAULTS``, chosen on the wide plant family's choose set, see the cost below). On the
loaded bench the tuned SMC's demand at rest is the lift current that replaces the leakage
(≈ 10–20 µA; with the valve closed the load sags ≈ 0.07 mm/s) plus ≈ 19 µA rms of noise,
53 % of it at 2–5 Hz (the closed loop's own band: the ESO at ω_o ≈ 22 rad/s and the
reaching law at ≈ 14 s⁻¹ amplify the 0.05 mm sensor noise there, so no filter outside the
loop can take it out), and the smooth inverse reverses the coil ≈ 10 times a second. In the
hold mode the valve sits on the lifting edge (``hold_side`` +1, what a carried load needs
against leakage) and a demand reverses it only beyond h = 0.2 mA, ten times the noise; it
returns to the lifting edge as soon as the demand stops lowering. A positive demand opens the
valve, a negative one closes it and the leakage lowers the load: the noise becomes a
one-sided dither and the coil does not reverse. The mode starts only when a cylinder has
stayed within ``hold_band`` b of its reference for ``hold_dwell`` s at rest (low-passed
|r − y|, τ = 0.2 s), and a cylinder more than 2b off goes back to the smooth inverse.

Why each piece (measured, batch, proposed_dz): with ``hold_hysteresis`` alone a hold starts
on no side after enable (σ = 0) or on the lowering side after a lowering move, so the valve
stays closed until the ESO has wound the demand past h, after ≈ 0.3 mm of sag (the 0.09–0.4
mm drift seen before), and in the short hold before a lift the two sides reach the breakaway
from different states (bench_loaded sync 0.087 → 0.148 mm, seed 12). Starting at once on
the lifting edge fixes the drift but still changes the start: paper_sim e_ss +11 % (mean
over seeds 1–8), slow_sensor sync max 0.28 → 0.31 mm. The dwell (1.5 s, longer than the
scripts' pre-lift holds) leaves every motion bit for bit as it was and lets the smooth
inverse finish the end-of-motion overshoot (≈ 0.08 mm, 0.14 mm with the 10 Hz sensor), which
the lifting edge could only correct by winding the demand past −h and overshooting back (a
±0.5 mm limit cycle with the paper's gains: that is what 2b hands back too).

The cost: one-sided delivery of a noisy demand is biased (E[max(u, 0)] ≈ 0.4 σ_u ≈ 8 µA of
lift even at zero mean demand), which a light load's small leakage does not cancel, and the
leakage is the only way down. The final error after a short hold grows (seeds 1–8, mean):
bench_unloaded 0.033 → 0.060 mm, paper_sim 0.015 → 0.021, slow_sensor 0.031 → 0.036;
bench_loaded 0.013 → 0.008 improves. Drift over a 30 s loaded hold after in-position is the
tuned SMC's own either way (≈ 0.04 mm; its surface corrects position with c1/c2 ≈ 0.15 s⁻¹,
and a lift leaves ≈ 0.05 mm of friction-release creep over the first seconds).

**Per direction.** A real valve's overlap and flow gain differ between extending (i > 0,
lifting) and retracting (i < 0): spool lands ground apart, a differential cylinder's annulus
side. With an extending width w₊, a retracting width w₋ and per-direction flow gains g₊, g₋
(relative to the velocity gain the controller assumes) the inverse becomes, with the side
selector s ∈ [−1, 1] (tanh(u/δ) or the remembered side σ),

    w(s) = (w₊ + w₋)/2 + s·(w₊ − w₋)/2,
    g(u) = g_max − (g_max − g₊)·max(a, 0)² − (g_max − g₋)·min(a, 0)²,  a = tanh(u/δ_g),
    i = u·(1 − w(s)/I_r)/g(u) + (w₊ − w₋)/2 + s·(w₊ + w₋)/2,

which is C(u) per direction for |u| ≫ δ_g (s = ±1: i = u(1 − w±/I_r)/g± ± w±) and reduces to
the symmetric form bit for bit when w₊ = w₋ and g₊ = g₋ = 1. Near zero demand the gain is
g_max (the loop gain never above the designed one) and flat (g′(0) = 0), over δ_g = 0.2 mA:
ten times the noise on a holding demand (≈ 19 µA rms, below) and a quarter of a 7 mm/s
demand (≈ 0.9 mA). A sharp change of side amplifies a dithering hold demand more one way than
the other (a biased dither). Commissioning identifies w±
and the gains per direction (``core/commissioning``); with one width per valve the lowering
direction of a valve whose retracting overlap is larger stays partly uncompensated (a 6.8 mm
error on such a plant before this form).

The paper could not handle the dead zone; here it is compensated (and can be identified
from a current sweep, ``identify_dead_zone``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

ERROR_TIME = 0.2   # s, low-pass of the tracking error for ``hold_band``


def dead_zone_output(current: np.ndarray | float, width: np.ndarray | float,
                     rated: float) -> np.ndarray:
    """D(i): effective current (A) a valve with dead-zone ``width`` (A) delivers for ``current``."""
    i = np.clip(np.asarray(current, dtype=float), -rated, rated)
    w = np.asarray(width, dtype=float)
    return np.sign(i) * np.maximum(np.abs(i) - w, 0.0) / (1.0 - w / rated)


@dataclass
class DeadZoneCompensator:
    """Smooth inverse of the dead zone, per cylinder ([left, right] widths in A)."""

    width: np.ndarray          # A, extending (i > 0) side; both sides if width_retract is None
    rated: float = 0.040       # A
    smoothing: float = 2.0e-6  # δ, A
    hysteresis: float = 0.0    # h, A (> 0: remembered overlap side instead of tanh)
    hold_hysteresis: float = 0.0  # h while the reference is at rest (a hold), A
    hold_side: float = 0.0        # side a hold starts on: +1 lifting, −1 lowering, 0 as it ended
    hold_band: float = 0.0        # b, m: hold mode after |r − y| ≤ b for hold_dwell, left > 2b
    hold_dwell: float = 1.5       # s
    period: float = 0.01          # s, the control period (low-pass of the tracking error)
    width_retract: np.ndarray | None = None   # A, retracting (i < 0) side; None = width
    gain_extend: np.ndarray | None = None     # flow gain extending / assumed gain; None = 1
    gain_retract: np.ndarray | None = None    # flow gain retracting / assumed gain; None = 1
    gain_smoothing: float = 2.0e-4            # δ_g, A: width of the gain's change of side

    def __post_init__(self) -> None:
        self.width = np.asarray(self.width, dtype=float).reshape(-1)
        retract = self.width if self.width_retract is None else self.width_retract
        self.width_retract = np.asarray(retract, dtype=float).reshape(self.width.shape)
        for name in ('gain_extend', 'gain_retract'):
            value = getattr(self, name)
            value = np.ones_like(self.width) if value is None else value
            value = np.asarray(value, dtype=float).reshape(self.width.shape)
            if not np.all(np.isfinite(value)) or np.any(value <= 0):
                raise ValueError(f'{name} must be finite and > 0, got {value}')
            setattr(self, name, value)
        for width in (self.width, self.width_retract):
            if np.any(width < 0) or np.any(width >= self.rated):
                raise ValueError(f'dead-zone width must lie in [0, rated), got {width}')
        self._w_mean = 0.5 * (self.width + self.width_retract)
        self._w_half = 0.5 * (self.width - self.width_retract)
        self._g_max = np.maximum(self.gain_extend, self.gain_retract)
        self._gains_differ = not np.array_equal(self.gain_extend, self.gain_retract)
        if (self.hysteresis < 0 or self.hold_hysteresis < 0 or self.hold_band < 0
                or self.smoothing <= 0 or self.gain_smoothing <= 0):
            raise ValueError('hysteresis and band must be >= 0 and smoothing > 0')
        self.reset()

    def reset(self) -> None:
        n = self.width.size
        # Per-cylinder state as Python lists: the step works on floats (see ``compensate``).
        self._side = [0.0] * n             # remembered overlap side σ
        self._holding = [False] * n        # in the hold mode
        self._settled = [0.0] * n          # s within the band at rest
        self._error = [0.0] * n            # low-passed r − y, m
        self._rows = list(zip(self._w_mean.tolist(), self._w_half.tolist(),
                              self._g_max.tolist(), self.gain_extend.tolist(),
                              self.gain_retract.tolist()))

    def compensate(self, effective: np.ndarray, holding: bool = False,
                   error: np.ndarray | None = None) -> np.ndarray:
        """C(u): valve current (A) to command so the valve delivers ``effective`` (A).

        ``holding`` (the reference at rest) selects ``hold_hysteresis``, starting on
        ``hold_side``; with ``hold_band`` b > 0 a cylinder whose low-passed tracking error
        ``error`` = r − y (m) exceeds 2b leaves the hold mode (smooth inverse) and resumes it,
        on ``hold_side``, within b.

        Per cylinder in Python floats: the same IEEE operations as numpy's elementwise ones on
        the pair, and numpy's tanh (``math.tanh`` differs in the last bit), so the result is
        bit-identical to the vectorised form at a fraction of its cost."""
        n = self.width.size
        u = np.asarray(effective, dtype=float)
        us = u.reshape(-1).tolist() * (n if u.size == 1 else 1)
        if len(us) != n:
            raise ValueError(f'{n} demands expected, got shape {u.shape}')
        if error is not None:
            self._low_pass(error)
        hold = self._hold_mode(bool(holding and self.hold_hysteresis > 0), error is not None)
        side = float(np.sign(self.hold_side))
        out = []
        for i in range(n):
            out.append(self._inverse(i, us[i], hold[i], side))
        return np.array(out)

    def _low_pass(self, error) -> None:
        """E ← E + min(1, T/τ)·(e − E), τ = ``ERROR_TIME``: the low-passed tracking error."""
        a = min(1.0, self.period / ERROR_TIME)
        e = np.asarray(error, dtype=float)
        es = e.reshape(-1).tolist() * (len(self._error) if e.size == 1 else 1)
        self._error = [old + a * (new - old) for old, new in zip(self._error, es)]

    def _hold_mode(self, hold: bool, with_error: bool) -> list[bool]:
        """Which cylinders are in the hold mode this step (``hold``: the reference at rest
        and a hold hysteresis set): with ``hold_band`` b > 0 a cylinder enters after
        |E| ≤ b for ``hold_dwell`` s and leaves beyond 2b. A cylinder entering it starts on
        ``hold_side`` (when set)."""
        n = self.width.size
        modes = [hold] * n
        if self.hold_band > 0 and with_error:
            band, far_band = self.hold_band, 2.0 * self.hold_band
            due = self.hold_dwell - 0.5 * self.period
            for i in range(n):
                size = abs(self._error[i])
                self._settled[i] = self._settled[i] + self.period if hold and size <= band else 0.0
                modes[i] = hold and ((not size > far_band) if self._holding[i]
                                     else self._settled[i] >= due)
        if self.hold_side != 0:
            side = float(np.sign(self.hold_side))
            self._side = [side if mode and not was else old
                          for mode, was, old in zip(modes, self._holding, self._side)]
        self._holding = modes
        return modes

    def _inverse(self, i: int, u: float, hold: bool, hold_side: float) -> float:
        """Cylinder ``i``'s current for demand ``u`` (A): the side selector (remembered side
        σ with a hysteresis h > 0, else tanh(u/δ)), then i = u(1 − w(s)/I_r)/g(u) + w_half +
        s·w_mean."""
        h = self.hold_hysteresis if hold else self.hysteresis
        old = self._side[i]
        if h > 0:
            side = 1.0 if u > h else (-1.0 if u < -h else old)
            if hold_side != 0 and hold and hold_side * u > 0:
                side = hold_side       # back to the hold side once the demand stops pulling away
            selector = side
        else:
            # In motion the side follows the demand, so a hold starts on the side it ended on.
            side = 1.0 if u > 0 else (-1.0 if u < 0 else old)
            selector = float(np.tanh(u / self.smoothing))
        self._side[i] = side
        w_mean, w_half, g_max, g_extend, g_retract = self._rows[i]
        width = w_mean + selector * w_half
        gain = g_max
        if self._gains_differ:          # equal gains: g(u) = g_max for every u, no tanh needed
            a = float(np.tanh(u / self.gain_smoothing))
            up, down = max(a, 0.0), min(a, 0.0)
            gain = g_max - (g_max - g_extend) * (up * up) - (g_max - g_retract) * (down * down)
        return u * (1.0 - width / self.rated) / gain + (w_half + selector * w_mean)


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
