"""Causal online filtering of the two cylinder displacements: spike gating and Kalman filter.

The online counterpart of the paper's pre-processing (§3.1, docs/design.md §5.1). The paper's chain
(TVF-EMD, kurtosis IMF selection, Kalman + Savitzky–Golay, MVMD, Butterworth) needs the
whole record, so it is offline only (``core/preprocessing.py``); the loop needs a causal
estimate of position **and velocity** at every control step. This module gives one Kalman
filter per cylinder, vectorised over the two cylinders (joint order left, right), with:

* Kinematic model (discretised white-noise model, exact for a piecewise-constant dt):

  - ``'cv'`` constant velocity, state ``[y, ẏ]`` (m, m/s), driven by white acceleration of
    spectral density ``q`` (m²/s³)::

        F = [[1, dt], [0, 1]]      Q = q [[dt³/3, dt²/2], [dt²/2, dt]]

  - ``'ca'`` constant acceleration, state ``[y, ẏ, ÿ]`` (m, m/s, m/s²), driven by white jerk
    of spectral density ``q`` (m²/s⁵)::

        F = [[1, dt, dt²/2], [0, 1, dt], [0, 0, 1]]
        Q = q [[dt⁵/20, dt⁴/8, dt³/6], [dt⁴/8, dt³/3, dt²/2], [dt³/6, dt²/2, dt]]

  Measurement ``z = H x + v``, ``H = [1, 0(, 0)]``, ``v ~ N(0, r)``, ``r = σ_m²`` (m²).
  Predict ``x⁻ = F x``, ``P⁻ = F P Fᵀ + Q``; innovation ``ν = z − H x⁻``,
  ``S = H P⁻ Hᵀ + r``, gain ``K = P⁻ Hᵀ / S``; update ``x = x⁻ + K ν`` and the Joseph form
  ``P = (I − K H) P⁻ (I − K H)ᵀ + K r Kᵀ`` (stays symmetric positive definite).

* Spike (outlier) rejection by innovation gating: a sample is rejected when
  ``|ν| > gate_sigma·√S`` **and** ``|ν| > gate_min_abs`` (the absolute floor keeps a small,
  overconfident S from rejecting ordinary motion). A rejected sample is treated as missing
  (predict only). After ``max_rejections`` consecutive rejections the next would-be
  rejection re-initialises that cylinder to the measurement (position = z, velocity and
  acceleration kept, covariance reset), so a real jump — a slipped sensor, a re-homed
  encoder — cannot lock the filter out for good.

* Missing or invalid samples (NaN/inf, ``valid_mask`` False): predict only.

* Variable dt from the stamps; ``dt <= 0`` is a repeated (or out-of-order) sample and is
  ignored: the state does not change and the current estimate is returned.

* ``sensor_period`` > 0: the sensor produces a new value only every ``sensor_period``
  seconds (bench: 0.1 s) while the loop runs faster (0.01 s) and the plant repeats the last
  value in between. Only a step carrying a new sample is a measurement update, at that
  step's stamp; the others are predictions. Re-using a held value as a fresh measurement
  would pull the estimate toward a stair-case; predicting across the hold does not.
  ``sample_detection='clock'`` (default): a new sample is a stamp that crosses a multiple
  of ``sensor_period`` (``floor(t/T)`` increases) — right when the sensor samples at k·T,
  as the lockstep plant does from t = 0. If the sensor's phase is unknown (real time, wall
  stamps) a held value would be taken up to one period late, a lag bias of up to v·T
  (0.7 mm at 7 mm/s, 0.1 s): use ``'change'``, where a new sample is a reading that
  differs from the previous one, or one that comes ``sensor_period`` after the last new
  sample (a cylinder at rest reads the same value again).

Tuning (σ_m = 0.05 mm, measured with this module). "ramp": worst max |velocity error| over
t ∈ [1, 3] s of a steady 7 mm/s ramp, 100 noise seeds. "lag": peak position error while
starting a 20 mm/s lift with |a| ≤ 0.05 m/s², |jerk| ≤ 0.5 m/s³ (the lift manager's
limits). "10 Hz": sensor_period = 0.1 s, held samples, loop at 100 Hz::

    model q (m²/s⁵)   ramp 100 Hz   ramp 10 Hz   lag 100 Hz   lag 10 Hz
    ca    1e-7        0.20 mm/s     0.68 mm/s    1.1 mm       10 mm (gated, re-initialised)
    ca    3e-7        0.25 mm/s     0.68 mm/s    0.84 mm      7.2 mm (gated, re-initialised)
    ca    1e-6        0.32 mm/s     0.69 mm/s    0.58 mm      1.7 mm
    ca    1e-5        0.53 mm/s     1.1 mm/s     0.31 mm      1.0 mm
    ca    3e-5 (def)  0.73 mm/s     1.5 mm/s     0.20 mm      0.82 mm
    ca    1e-4        1.0 mm/s      2.2 mm/s     0.17 mm      0.76 mm

**Choice of the default (q = 3e-5).** The controllers close their position loop on this
filter's estimate, so its lag while accelerating is tracking error the controllers cannot
see: the filter's peak position error over the lift manager's fastest start (the "lag"
column) is the floor of the closed loop's error. The default is the smallest q in the table
whose lag is at most half the tightest error target of the comparison (0.5 mm), i.e.
≤ 0.25 mm, giving up the least velocity smoothness for it. The earlier default 3e-7 lagged
0.84 mm, and a lockstep paper_sim lift (20 mm/s) showed exactly that: the filtered position
lagged the true one by 0.85 mm at the end of the acceleration and overshot by 0.78 mm
after it, and the cylinders' worst tracking error (0.58 mm) came from the filter, not the
controller (0.21 mm with q = 3e-5, the same controller gains). A 10 Hz sensor needs q ≥ 1e-5
too: a slow filter lags so far behind a real acceleration that the innovation exceeds the
gate (2 mm), the samples are rejected as spikes and the filter coasts until
``max_rejections`` re-initialises it. The same happens for any motion change faster than the
gate allows: the estimate then coasts for max_rejections samples (0.05 s at 100 Hz, 0.5 s at
10 Hz — consider max_rejections = 2 there).

Before the first valid sample of a cylinder its estimate is ``initial_position`` with zero
velocity; the first valid sample initialises the position directly (no gating).

All quantities SI: m, m/s, m/s², s.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from .fused import fma, gemm

MODELS = ('cv', 'ca')
SAMPLE_DETECTIONS = ('clock', 'change')
# Variance (m²) of the position before the first sample: "anywhere on a 1.2 m stroke".
_UNKNOWN_POSITION_VARIANCE = 1.0
# A sample due "sensor_period after the last one" may come this much early (s).
_PERIOD_TOLERANCE = 1e-6
# Distinct step lengths whose transition matrices are kept.
_TRANSITION_CACHE_SIZE = 16


class Outcome(enum.IntEnum):
    """What one step did with one cylinder's sample."""

    ACCEPTED = 0       # measurement update
    INITIALISED = 1    # first valid sample: position set to it
    REINITIALISED = 2  # accepted after max_rejections consecutive rejections
    REJECTED = 3       # failed the innovation gate: predict only
    INVALID = 4        # NaN/inf or masked out: predict only
    HELD = 5           # sensor_period > 0 and no new sensor sample at this stamp
    IGNORED = 6        # dt <= 0: repeated stamp, state unchanged


USED_OUTCOMES = (Outcome.ACCEPTED, Outcome.INITIALISED, Outcome.REINITIALISED)
# Plain ints for the per-step arrays (enum attribute access is slow in a 100 Hz loop).
_ACCEPTED, _INITIALISED, _REINITIALISED, _REJECTED, _INVALID, _HELD, _IGNORED = (
    int(o) for o in Outcome)


def was_used(outcome) -> np.ndarray:
    """True where an ``Outcome`` array says the sample entered the estimate."""
    return np.asarray(outcome) <= _REINITIALISED


@dataclass(frozen=True)
class KalmanConfig:
    """Tuning of the displacement filter (SI units).

    measurement_noise: standard deviation σ_m of the displacement sensor (m).
    process_noise: white-noise spectral density q of the model's driving input: acceleration
        (m²/s³) for ``model='cv'``, jerk (m²/s⁵) for ``model='ca'``. Larger = faster and
        noisier. Bandwidth ≈ (q/(σ_m² dt))^(1/6): with σ_m = 0.05 mm at 100 Hz the default
        (ca, 3e-5 m²/s⁵) is ≈ 10 rad/s, peak lag ≈ 0.2 mm when starting a 20 mm/s lift at
        0.05 m/s², worst velocity error ≈ 0.7 mm/s on a steady ramp. See the module's tuning
        table and the choice of the default there.
    model: ``'cv'`` (constant velocity) or ``'ca'`` (constant acceleration).
    gate_sigma: innovation gate in standard deviations of S (-).
    gate_min_abs: innovations below this never count as spikes (m).
    max_rejections: consecutive rejections after which the filter re-initialises (-).
    sensor_period: sensor sample period (s); 0 = every step is a new sample.
    sample_detection: with sensor_period > 0, how a new sample is recognised: ``'clock'``
        (the stamp crosses a multiple of sensor_period: exact in lockstep, where the sensor
        samples at k·T) or ``'change'`` (the reading differs from the previous one, or
        sensor_period has passed since the last new sample: for a sensor of unknown phase).
    initial_position: estimate before the first valid sample (m).
    initial_velocity_variance: variance of the velocity at (re)initialisation ((m/s)²).
    initial_acceleration_variance: same for the acceleration, ``'ca'`` only ((m/s²)²).
    """

    measurement_noise: float = 5e-5
    process_noise: float = 3e-5
    model: str = 'ca'
    gate_sigma: float = 6.0
    gate_min_abs: float = 0.002
    max_rejections: int = 5
    sensor_period: float = 0.0
    sample_detection: str = 'clock'
    initial_position: float = 0.0
    initial_velocity_variance: float = 4e-4
    initial_acceleration_variance: float = 1e-2

    def __post_init__(self) -> None:
        problems = []
        if self.model not in MODELS:
            problems.append(f'model must be one of {MODELS}, got {self.model!r}')
        if self.sample_detection not in SAMPLE_DETECTIONS:
            problems.append(f'sample_detection must be one of {SAMPLE_DETECTIONS}, got '
                            f'{self.sample_detection!r}')
        positive = ('measurement_noise', 'gate_sigma', 'initial_velocity_variance',
                    'initial_acceleration_variance')
        non_negative = ('process_noise', 'gate_min_abs', 'sensor_period')
        for name in positive + non_negative + ('initial_position',):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not np.isfinite(value):
                problems.append(f'{name} must be a finite number, got {value!r}')
            elif name in positive and value <= 0:
                problems.append(f'{name} must be > 0, got {value!r}')
            elif name in non_negative and value < 0:
                problems.append(f'{name} must be >= 0, got {value!r}')
        if (not isinstance(self.max_rejections, (int, np.integer))
                or isinstance(self.max_rejections, bool) or self.max_rejections < 0):
            problems.append(f'max_rejections must be an integer >= 0, got '
                            f'{self.max_rejections!r}')
        if problems:
            raise ValueError('; '.join(problems))

    @property
    def order(self) -> int:
        """State dimension: 2 for cv, 3 for ca."""
        return 2 if self.model == 'cv' else 3


def transition(model: str, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(F, Q/q)`` of the discretised white-noise kinematic model for step dt (s)."""
    if model == 'cv':
        F = np.array([[1.0, dt], [0.0, 1.0]])
        Qn = np.array([[dt ** 3 / 3, dt ** 2 / 2], [dt ** 2 / 2, dt]])
    elif model == 'ca':
        F = np.array([[1.0, dt, dt * dt / 2], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
        Qn = np.array([[dt ** 5 / 20, dt ** 4 / 8, dt ** 3 / 6],
                       [dt ** 4 / 8, dt ** 3 / 3, dt ** 2 / 2],
                       [dt ** 3 / 6, dt ** 2 / 2, dt]])
    else:
        raise ValueError(f'model must be one of {MODELS}, got {model!r}')
    return F, Qn


# --- the matrix steps, compiled -------------------------------------------------------------
#
# The covariance algebra is small (2 cylinders, 3 x 3) and ran as numpy matmuls; these kernels
# compute every product in the order numpy's BLAS does (``core.fused``) and the elementwise
# steps as numpy did, so the filter's numbers are the matmul form's bit for bit (tested) at a
# fraction of its per-call cost.

@njit(cache=True, error_model='numpy')
def _predict_kernel(x, P, F, Q):
    """x⁻ = x Fᵀ (row per cylinder) and P⁻ = F P Fᵀ + Q for each cylinder (new arrays)."""
    n, m = x.shape
    x_new = np.empty_like(x)
    P_new = np.empty_like(P)
    FP = np.empty((m, m))
    for c in range(n):
        for j in range(m):
            acc = 0.0
            for k in range(m):
                acc = fma(x[c, k], F[j, k], acc)
            x_new[c, j] = acc
        gemm(F, P[c], FP, False)
        gemm(FP, F, P_new[c], True)
        for i in range(m):
            for j in range(m):
                P_new[c, i, j] += Q[i, j]
    return x_new, P_new


@njit(cache=True, error_model='numpy')
def _update_kernel(x, P, S, nu, r, mask):
    """Measurement update of the cylinders in ``mask``: K = P Hᵀ / S, x += K ν (x in place)
    and the Joseph form P = (I − K H) P (I − K H)ᵀ + r K Kᵀ, symmetrised as ½(P + Pᵀ)
    (a new P; H = [1, 0(, 0)])."""
    n, m = x.shape
    P_new = P.copy()
    K = np.empty(m)
    A = np.empty((m, m))
    AP = np.empty((m, m))
    J = np.empty((m, m))
    for c in range(n):
        if not mask[c]:
            continue
        for i in range(m):
            K[i] = P[c, i, 0] / S[c]
        for i in range(m):
            x[c, i] = x[c, i] + K[i] * nu[c]
            for j in range(m):
                A[i, j] = 1.0 if i == j else 0.0
            A[i, 0] = A[i, 0] - K[i]
        gemm(A, P[c], AP, False)
        gemm(AP, A, J, True)
        for i in range(m):
            for j in range(m):
                J[i, j] = J[i, j] + r * K[i] * K[j]
        for i in range(m):
            for j in range(m):
                P_new[c, i, j] = 0.5 * (J[i, j] + J[j, i])
    return P_new


@njit(cache=True, error_model='numpy')
def _steady_step_kernel(x, P, F, Q, y, r, gate_sigma, gate_min_abs, initialised, rejections):
    """The common step in one call: predict (:func:`_predict_kernel`), then, when every
    cylinder is initialised, has no rejection running and its innovation ν = y − x⁻ passes
    the gate (|ν| ≤ gate_sigma·√S or |ν| ≤ gate_min_abs, S = P⁻₀₀ + r), the update of all
    (:func:`_update_kernel`): ``(x, P, True)``. Otherwise ``(x⁻, P⁻, False)``: the caller
    goes on from the prediction on the general path. The same operations in the same order
    as that path, so the numbers are its own bit for bit (tested)."""
    x_new, P_new = _predict_kernel(x, P, F, Q)
    n = x.shape[0]
    S = np.empty(n)
    nu = np.empty(n)
    for c in range(n):
        if not initialised[c] or rejections[c] != 0:
            return x_new, P_new, False
        S[c] = P_new[c, 0, 0] + r
        nu[c] = y[c] - x_new[c, 0]
        size = abs(nu[c])
        if size > gate_sigma * math.sqrt(S[c]) and size > gate_min_abs:
            return x_new, P_new, False
    return x_new, _update_kernel(x_new, P_new, S, nu, r, np.ones(n, dtype=np.bool_)), True


# The steady path of DisplacementKalman.step (False: every step on the general path; the
# identity test compares both).
STEADY_FAST_PATH = True

_warm = False


def _warm_up() -> None:
    """Load (or compile) the kernels once per process, when a filter is built: a node's first
    step must not wait for it (0.2 s from the cache, seconds to compile, against a
    liveness watchdog of a few periods)."""
    global _warm
    if not _warm:
        x, P = np.zeros((1, 2)), np.broadcast_to(np.eye(2), (1, 2, 2)).copy()
        _predict_kernel(x, P, np.eye(2), np.eye(2))
        _update_kernel(x, P, np.ones(1), np.zeros(1), 1.0, np.ones(1, dtype=bool))
        _steady_step_kernel(x, P, np.eye(2), np.eye(2), np.zeros(1), 1.0, 3.0, 0.0,
                            np.ones(1, dtype=bool), np.zeros(1, dtype=np.int64))
        _warm = True


@dataclass
class FilterCounts:
    """Per-cylinder tallies since the last reset (arrays of shape (n,))."""

    accepted: np.ndarray
    rejected: np.ndarray
    invalid: np.ndarray
    held: np.ndarray
    reinitialised: np.ndarray
    ignored_steps: int = 0

    @classmethod
    def zeros(cls, n: int) -> 'FilterCounts':
        z = lambda: np.zeros(n, dtype=np.int64)  # noqa: E731
        return cls(z(), z(), z(), z(), z())


@dataclass
class KalmanState:
    """Filter state for n cylinders: ``x`` (n, order), ``P`` (n, order, order)."""

    x: np.ndarray
    P: np.ndarray
    initialised: np.ndarray             # (n,) bool: a valid sample has been seen
    consecutive_rejections: np.ndarray  # (n,) int
    counts: FilterCounts
    t: float | None = None              # stamp of the last step (s)
    sample_index: int | None = None     # floor(t / sensor_period) at the last step (clock)
    last_reading: np.ndarray | None = None  # (n,) previous raw reading (change)
    last_fresh: np.ndarray | None = None    # (n,) stamp of the last fresh sample (change)
    # Per cylinder, the (t, y) of the current run of consecutive rejected samples.
    rejected_run: list[list[tuple[float, float]]] | None = None


class DisplacementKalman:
    """Kalman filter with spike gating for ``n`` cylinders (default 2: left, right).

    ``step(t, y, valid_mask)`` once per sample, in time order; see the module docstring.
    """

    def __init__(self, config: KalmanConfig | None = None, n: int = 2) -> None:
        self.config = config if config is not None else KalmanConfig()
        self.n = int(n)
        self.last_outcome = np.full(self.n, _IGNORED, dtype=np.int64)
        self._transitions: dict = {}
        _warm_up()
        self.reset()

    # --- state -------------------------------------------------------------------------

    def reset(self) -> None:
        """Forget everything: back to ``initial_position``, no samples seen, counts zero."""
        m = self.config.order
        x = np.zeros((self.n, m))
        x[:, 0] = self.config.initial_position
        P = np.broadcast_to(self._initial_covariance(_UNKNOWN_POSITION_VARIANCE),
                            (self.n, m, m)).copy()
        self.state = KalmanState(x=x, P=P, initialised=np.zeros(self.n, dtype=bool),
                                 consecutive_rejections=np.zeros(self.n, dtype=np.int64),
                                 counts=FilterCounts.zeros(self.n),
                                 rejected_run=[[] for _ in range(self.n)],
                                 last_reading=np.full(self.n, np.nan),
                                 last_fresh=np.full(self.n, np.nan))
        self.last_outcome[:] = _IGNORED

    def configure(self, config: KalmanConfig) -> None:
        """Change the tuning live; the state is kept when the model order is unchanged."""
        order_changed = config.order != self.config.order
        self.config = config
        if order_changed:
            self.reset()

    def _initial_covariance(self, position_variance: float) -> np.ndarray:
        c = self.config
        diag = [position_variance, c.initial_velocity_variance]
        if c.order == 3:
            diag.append(c.initial_acceleration_variance)
        return np.diag(diag)

    @property
    def position(self) -> np.ndarray:
        """Current position estimate (m), shape (n,)."""
        return self.state.x[:, 0].copy()

    @property
    def velocity(self) -> np.ndarray:
        """Current velocity estimate (m/s), shape (n,)."""
        return self.state.x[:, 1].copy()

    @property
    def acceleration(self) -> np.ndarray:
        """Current acceleration estimate (m/s²), zeros for the cv model."""
        if self.config.order == 3:
            return self.state.x[:, 2].copy()
        return np.zeros(self.n)

    @property
    def position_std(self) -> np.ndarray:
        """Standard deviation of the position estimate (m)."""
        return np.sqrt(self.state.P[:, 0, 0])

    @property
    def counts(self) -> FilterCounts:
        return self.state.counts

    # --- one step ------------------------------------------------------------------------

    def _fresh_samples(self, t: float, y: list[float]) -> list[bool]:
        """sensor_period logic: which cylinders carry a new sensor sample at stamp t?"""
        c, s = self.config, self.state
        period = c.sensor_period
        if period <= 0:
            return [True] * self.n
        if c.sample_detection == 'clock':
            # Integer nanoseconds, so that t = 0.3 with T = 0.1 is sample 3, not 2.999...
            index = int(round(t * 1e9)) // max(int(round(period * 1e9)), 1)
            fresh = s.sample_index is None or index > s.sample_index
            s.sample_index = index
            return [fresh] * self.n
        # 'change': a held repeat is bit-identical to the previous reading (NaN never is);
        # a cylinder never fresh before (last_fresh NaN) is due.
        last_reading, last_fresh = s.last_reading.tolist(), s.last_fresh.tolist()
        fresh = [not (v == last) or not (t - when < period - _PERIOD_TOLERANCE)
                 for v, last, when in zip(y, last_reading, last_fresh)]
        s.last_reading = np.array(y)
        s.last_fresh = np.array([t if f else when for f, when in zip(fresh, last_fresh)])
        return fresh

    def _transition(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """``(F, q·Q/q)`` for step dt, from a small cache: the stamps' float differences take
        a handful of values around the loop period."""
        key = (self.config.model, self.config.process_noise, dt)
        cached = self._transitions.get(key)
        if cached is None:
            if len(self._transitions) >= _TRANSITION_CACHE_SIZE:
                self._transitions.clear()
            F, Qn = transition(key[0], dt)
            cached = self._transitions[key] = (F, key[1] * Qn)
        return cached

    def _predict(self, dt: float) -> None:
        F, Q = self._transition(dt)
        s = self.state
        s.x, s.P = _predict_kernel(s.x, s.P, F, Q)

    def step(self, t: float, y, valid_mask=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Advance to stamp ``t`` (s) with measured displacements ``y`` (m), shape (n,).

        ``valid_mask`` (n,) bool marks usable samples (default: all); NaN/inf entries are
        invalid regardless. Returns ``(position (m), velocity (m/s), accepted_mask)`` where
        ``accepted_mask`` is True where the sample was used for a measurement update.
        ``self.last_outcome`` holds the per-cylinder ``Outcome`` of this step.
        """
        s, n = self.state, self.n
        y = np.asarray(y, dtype=float).reshape(-1)
        if y.shape != (n,):
            raise ValueError(f'y must have {n} values, got shape {y.shape}')
        ys = y.tolist()
        valid = [math.isfinite(v) for v in ys]
        if valid_mask is not None:
            if type(valid_mask) is list and len(valid_mask) == n:     # the filter stage's
                mask = [bool(m) for m in valid_mask]
            else:
                mask = np.asarray(valid_mask, dtype=bool).reshape(-1)
                if mask.shape != (n,):
                    raise ValueError(f'valid_mask must have {n} values, got {mask.shape}')
                mask = mask.tolist()
            valid = [v and m for v, m in zip(valid, mask)]
        t = float(t)
        if not math.isfinite(t):
            raise ValueError(f'stamp must be finite, got {t!r}')

        if s.t is not None and t - s.t <= 0.0:
            s.counts.ignored_steps += 1
            self.last_outcome[:] = _IGNORED
            return self.position, self.velocity, np.zeros(n, dtype=bool)

        fresh = self._fresh_samples(t, ys)
        if s.t is not None:
            if STEADY_FAST_PATH and all(valid) and all(fresh):
                c = self.config
                F, Q = self._transition(t - s.t)
                s.x, s.P, updated = _steady_step_kernel(
                    s.x, s.P, F, Q, y, c.measurement_noise ** 2, c.gate_sigma, c.gate_min_abs,
                    s.initialised, s.consecutive_rejections)
                if updated:                     # every cylinder accepted, nothing else moves
                    s.t = t
                    s.counts.accepted += 1
                    self.last_outcome[:] = _ACCEPTED
                    return self.position, self.velocity, np.ones(n, dtype=bool)
            else:
                self._predict(t - s.t)
        s.t = t

        outcome = [_INVALID if f else _HELD for f in fresh]
        if any(fresh):
            self._fresh_update(t, ys, [v and f for v, f in zip(valid, fresh)], outcome)
        counts = s.counts
        for i, (f, o) in enumerate(zip(fresh, outcome)):
            if o <= _REINITIALISED:
                counts.accepted[i] += 1
            elif o == _INVALID:
                counts.invalid[i] += 1
            elif not f:
                counts.held[i] += 1
        self.last_outcome[:] = outcome
        return self.position, self.velocity, np.array([o <= _REINITIALISED for o in outcome])

    def _fresh_update(self, t: float, y: list[float], valid: list[bool],
                      outcome: list[int]) -> None:
        """Measurement update of the cylinders with a valid fresh sample: the first one
        initialises, a spike is gated (and after ``max_rejections`` re-initialises), the rest
        update; ``outcome`` is filled in place."""
        c, s, n = self.config, self.state, self.n
        initialised = s.initialised.tolist()
        first = [v and not seen for v, seen in zip(valid, initialised)]
        if any(first):
            self._reinitialise(np.array(first), np.array(y))
            s.initialised |= first
            outcome[:] = [_INITIALISED if f else o for f, o in zip(first, outcome)]
        candidate = [v and not f for v, f in zip(valid, first)]
        if not any(candidate):
            return
        r = c.measurement_noise ** 2
        S = [p + r for p in s.P[:, 0, 0].tolist()]
        nu = [(v - x if ok else 0.0) for v, x, ok in zip(y, s.x[:, 0].tolist(), candidate)]
        rejections = s.consecutive_rejections.tolist()
        update, reject, reinit = [False] * n, [False] * n, [False] * n
        for i in range(n):
            if not candidate[i]:
                continue
            size = abs(nu[i])
            if size > c.gate_sigma * math.sqrt(S[i]) and size > c.gate_min_abs:
                if rejections[i] >= c.max_rejections:
                    reinit[i] = True
                else:
                    reject[i] = True
            else:
                update[i] = True
        if any(update):
            self._update(update, nu, S, r)
        if any(reinit):
            self._reinitialise(np.array(reinit), np.array(y), t)
        for i in range(n):
            if reject[i]:
                s.consecutive_rejections[i] += 1
                s.rejected_run[i].append((t, y[i]))
                outcome[i] = _REJECTED
                s.counts.rejected[i] += 1
            elif update[i] or reinit[i]:
                if rejections[i]:
                    s.consecutive_rejections[i] = 0
                s.rejected_run[i].clear()
                if update[i]:
                    outcome[i] = _ACCEPTED
                else:
                    outcome[i] = _REINITIALISED
                    s.counts.reinitialised[i] += 1

    def _update(self, mask: list[bool], nu: list[float], S: list[float], r: float) -> None:
        """Measurement update (Joseph form) for the cylinders in ``mask``."""
        s = self.state
        s.P = _update_kernel(s.x, s.P, np.array(S), np.array(nu), r, np.array(mask))

    def _reinitialise(self, mask: np.ndarray, y: np.ndarray, t: float | None = None) -> None:
        """Position := measurement, covariance reset.

        At a re-initialisation after a run of rejections (``t`` given) the velocity is the
        least-squares slope through the rejected run and this sample when they lie on a
        line within ``gate_min_abs`` (a real jump of a moving cylinder); otherwise the
        velocity is kept. The acceleration (ca) restarts at 0.
        """
        s, c = self.state, self.config
        s.x[mask, 0] = y[mask]
        s.P[mask] = self._initial_covariance(c.measurement_noise ** 2)
        if t is None:
            return
        for i in np.flatnonzero(mask):
            run = s.rejected_run[i] + [(t, float(y[i]))]
            ts = np.array([p[0] for p in run])
            ys = np.array([p[1] for p in run])
            if ts.size >= 2 and np.ptp(ts) > 0:
                slope, offset = np.polyfit(ts - ts[-1], ys, 1)
                residual = ys - (offset + slope * (ts - ts[-1]))
                if np.sqrt(np.mean(residual ** 2)) <= c.gate_min_abs:
                    s.x[i, 1] = slope
            if c.order == 3:
                s.x[i, 2] = 0.0

    def predict(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Estimate at ``t`` (s) without changing the state: ``(position, velocity)``."""
        s = self.state
        if s.t is None or t <= s.t:
            return self.position, self.velocity
        F, _ = transition(self.config.model, float(t) - s.t)
        x = s.x @ F.T
        return x[:, 0].copy(), x[:, 1].copy()


def filter_series(t, y, config: KalmanConfig | None = None,
                  valid_mask=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Run the filter over a whole record (offline convenience, still causal).

    ``t`` (N,) s, ``y`` (N, n) m, optional ``valid_mask`` (N, n). Returns position (N, n),
    velocity (N, n) and accepted (N, n).
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if y.ndim == 1:
        y = y[:, None]
    if y.shape[0] != t.shape[0]:
        raise ValueError(f't has {t.shape[0]} samples, y has {y.shape[0]}')
    kf = DisplacementKalman(config, n=y.shape[1])
    pos, vel = np.empty_like(y), np.empty_like(y)
    acc = np.zeros(y.shape, dtype=bool)
    for k in range(t.shape[0]):
        mask = None if valid_mask is None else valid_mask[k]
        pos[k], vel[k], acc[k] = kf.step(t[k], y[k], mask)
    return pos, vel, acc


__all__ = ['DisplacementKalman', 'FilterCounts', 'KalmanConfig', 'KalmanState', 'MODELS',
           'SAMPLE_DETECTIONS', 'Outcome', 'USED_OUTCOMES', 'filter_series', 'transition',
           'was_used']
