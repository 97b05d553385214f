"""The commissioning stimulus: a bounded open-loop excitation of both valves from a hold.

Both cylinders are excited together with same-sign currents (the segment couples them; a
twisted segment loads the erector frame), each valve with its own magnitude. The programme:

1. **quiet hold** (``quiet_time``): zero current. The plan measures the sensor's period (how
   often the reading changes) and, after its first quarter, its noise σ (``noise_deviation``)
   and the creep of the held segment (a line's slope); motion counts from
   θ = max(``threshold``, 6σ).
2. **extend** (lifting), up to ``travel_fraction`` · ``max_travel`` above the start:

   a. *ramp*: each valve's current rises from 0 at ``ramp_rate`` until its cylinder has moved
      θ beyond its creep line at more than v_low/4 (motion onset, current i_on); that valve
      then closes and waits for the other, so the segment twists by little more than θ;
   b. *probe*: both valves at their i_on for ``probe_time`` (at least five fresh samples after
      ``settle_time``), the speed v_on measured online (a line through the fresh readings);
   c. *levels*: alternately the currents expected to give ``v_high`` and ``v_low`` (for a slow
      sensor v_high ≤ v_low + ``max_step_travel``/T_s: the displacement filter, whose
      interlocks stay armed, must keep following the speed steps), each for
      ``dwell_time`` (at least three fresh samples after ``settle_time``) plus a stagger of
      (7k mod 10) control periods at dwell k, so the steps fall at different phases of a slow
      sensor's sampling. Each valve's next level steps from its measured level nearest in
      speed along a slope m: that of a line through the levels measured so far once they
      span ``MIN_SPAN``, before that a prior from the onset (speed v_on after moving θ on a
      ramp of acceleration m·ramp_rate: m ≈ v_on²/(2 θ ramp_rate), taken in [30, 60]
      m/(s·A), an overestimate, so the first steps come out small). The target of a
      cylinder that is ahead of the other is lowered (of the other raised) to take the twist
      out within the next dwell, and a cylinder ahead by more than ``max_twist``/3 is held at
      zero until it is back within ``max_twist``/6 (its speed of that dwell is measured
      before the hold). A dwell's target speed is lowered so that its travel fits in what is
      left of the budget; below v_low/2 the direction ends;
   d. *stop*: zero current for ``stop_time``.
3. **retract** (lowering): the same, down to ``travel_fraction`` · ``max_travel`` below the
   start (never nearer than ``end_margin`` to the bottom of the stroke).
4. **return**: extend levels again on the extend lines (no ramp, no probe) until the
   cylinders are back at the finish position (below);
5. **finish**: each cylinder slowly to within ``finish_tolerance`` of its *finish position*:
   the pose the lift was told to hold when commissioning began (the hold reference), so the
   segment is left level where it was to be held, not with the twist an untuned loop had let
   in before the stimulus (up to 2.5 mm on wide-family plants; every mm of it is sync error
   of the next lift). A finish position farther than ``finish_reach`` from where a cylinder
   started, outside the travel budget or the stroke's ``end_margin``, or none, means its
   start; one that would twist the segment by more than ``max_twist``/2 from how it started
   means the start of both.

Any phase ends early when a cylinder would pass its bound before the valves could close (half
``stop_time`` plus one sensor period of stale reading, at its present speed). A cylinder that
does not move by ``max_current`` ends that direction (its figures then have no quality). The
plan ends itself (``stimulus`` returns None, ``reason`` says why) after the programme, beyond
``abort_fraction`` · ``max_travel`` from the start, when the cylinders twist by more than
``max_twist``, when no valid reading comes for ``sensor_timeout``, at ``duration_bound`` or on
:meth:`abort` (an interlock, stop or estop of the caller). Typical runs take 20–28 s of
machine time and travel 22 mm each way.

Units SI: A, m, s; arrays are [left, right].
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from ...names import SIDES

MIN_SLOPE, MAX_SLOPE = 1.0, 60.0   # m/(s·A): plausible speed per ampere of a valve-cylinder
FIRST_SLOPE = 30.0                # m/(s·A): least slope assumed before a level is measured
MAX_STEP = 0.002                  # A: a level lies at most this far from one measured
MIN_SPAN = 3e-4                   # A: levels spanning less give no slope of their own


@dataclass(frozen=True)
class CommissioningConfig:
    """Bounds and shape of the stimulus (SI units)."""

    period: float = 0.01            # s, control period (stimulus piecewise constant per period)
    max_current: float = 0.016      # A, |stimulus| bound (rated 0.04 A)
    max_travel: float = 0.03        # m, each cylinder stays within ±max_travel of its start
    rated_current: float = 0.040    # A, the valves' rated current (dead-zone convention)
    stroke: float = 1.2             # m, cylinder stroke
    end_margin: float = 0.005       # m, closest approach to either end of the stroke
    travel_fraction: float = 0.8    # - of max_travel each direction may use
    abort_fraction: float = 0.95    # - of max_travel beyond which the plan aborts itself
    max_twist: float = 0.006        # m, largest change of y_L − y_R before the plan aborts
    sensor_timeout: float = 0.5     # s without a valid reading before the plan aborts
    quiet_time: float = 2.0         # s of zero current at the start (sensor period, noise)
    ramp_rate: float = 0.0015       # A/s, the slow ramp that finds motion onset
    threshold: float = 2.5e-4       # m, least motion that counts as onset (raised to 6 σ)
    probe_time: float = 0.5         # s at the onset current (at least settle + 5 samples)
    settle_time: float = 0.15       # s after a level change before its speed is measured
    v_low: float = 0.004            # m/s, target speed of the low level
    v_high: float = 0.014           # m/s, target speed of the high level
    max_step_travel: float = 6.5e-4  # m, largest speed step × sensor period (slow sensors)
    dwell_time: float = 0.35        # s per level (at least settle + 3 samples), plus stagger
    max_dwells: int = 14            # level dwells per direction
    stop_time: float = 0.6          # s of zero current after each direction
    finish_tolerance: float = 5e-4  # m, the finish brings each cylinder this near its target
    finish_time: float = 3.0        # s, longest finish
    finish_reach: float = 0.004     # m, farthest finish position from the start it goes to

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not (isinstance(value, (int, float)) and math.isfinite(value)) or value < 0:
                raise ValueError(f'commissioning {f.name} must be a finite number >= 0, got '
                                 f'{value!r}')
        if not 0 < self.period <= 0.1:
            raise ValueError(f'commissioning period must lie in (0, 0.1] s, got {self.period}')
        if not 0 < self.max_current <= self.rated_current:
            raise ValueError('commissioning max_current must lie in (0, rated_current]')
        if not (self.max_travel > 0 and 0 < self.travel_fraction < self.abort_fraction <= 1):
            raise ValueError('commissioning needs max_travel > 0 and 0 < travel_fraction < '
                             'abort_fraction <= 1')
        if not (self.ramp_rate > 0 and self.threshold > 0 and 0 < self.v_low < self.v_high):
            raise ValueError('commissioning needs ramp_rate, threshold > 0, 0 < v_low < v_high')
        if self.duration_bound >= 60.0:
            raise ValueError(f'commissioning would take up to {self.duration_bound:.0f} s '
                             '(limit 60 s): shorten the phases or raise ramp_rate')

    def probe_duration(self, sensor_period: float) -> float:
        """Probe dwell (s): at least five fresh samples after ``settle_time``."""
        return max(self.probe_time, self.settle_time + 5.0 * sensor_period)

    def dwell_duration(self, sensor_period: float, k: int) -> float:
        """Level dwell k (s): at least three fresh samples after ``settle_time``, plus the
        stagger of (7k mod 10) control periods."""
        base = max(self.dwell_time, self.settle_time + 3.0 * sensor_period)
        return base + ((7 * k) % 10) * self.period

    @property
    def duration_bound(self) -> float:
        """Longest possible programme (s): every phase at its limit (a 10 Hz sensor)."""
        ramp = self.max_current / self.ramp_rate + 2 * self.period
        dwells = self.max_dwells * (self.dwell_duration(0.1, 0) + 9 * self.period)
        direction = ramp + self.probe_duration(0.1) + dwells + self.stop_time
        finish = self.finish_time + self.stop_time
        return self.quiet_time + 2 * direction + dwells + self.stop_time + finish + 1.0


def noise_deviation(readings: np.ndarray) -> float:
    """Standard deviation (m) of the white noise on a sequence of fresh readings of a cylinder
    that holds or creeps: from their second differences (a line and a slow curve drop out;
    var Δ²y = 6σ²), those beyond four robust deviations (1.4826 MAD) left out so a spike
    does not count. NaN with fewer than five readings."""
    y = np.asarray(readings, dtype=float)
    y = y[np.isfinite(y)]
    if y.size < 5:
        return math.nan
    second = np.diff(y, 2)
    centre = np.median(second)
    spread = 1.4826 * np.median(np.abs(second - centre))
    kept = second[np.abs(second - centre) <= 4.0 * spread] if spread > 0 else second
    return float(np.sqrt(np.mean(np.square(kept - np.mean(kept)))) / math.sqrt(6.0))


@dataclass
class _Line:
    """What the plan knows of one valve in one direction: the (current A, speed m/s) of each
    measured level, and a prior speed per ampere (m/(s·A)) from its onset."""

    points: list
    prior: float

    def current(self, target: float, moving: float) -> float:
        """Current (A) expected to give ``target`` speed (m/s), from the measured level
        nearest in speed, along the slope of a line through the levels that moved (above
        ``moving`` m/s) — the prior slope while they span less than ``MIN_SPAN`` — kept within
        [``MIN_SLOPE``, ``MAX_SLOPE``], and at most ``MAX_STEP`` from that level. Nothing moved
        yet: a tenth of ``MAX_STEP`` above the highest current tried."""
        used = [(a, v) for a, v in self.points if v > moving]
        if not used:
            return max(a for a, _ in self.points) + 0.1 * MAX_STEP
        a = np.array([p[0] for p in used])
        v = np.array([p[1] for p in used])
        slope = self.prior
        if np.ptp(a) >= MIN_SPAN:
            slope = float(np.clip(np.polyfit(a, v, 1)[0], MIN_SLOPE, MAX_SLOPE))
        k = int(np.argmin(np.abs(v - target)))
        step = float(np.clip((target - v[k]) / slope, -MAX_STEP, MAX_STEP))
        return max(float(a[k]) + step, 0.0)


class _Abort(Exception):
    """The programme ends at once (the reason is the message)."""


class CommissioningPlan:
    """The stimulus of one commissioning run; ``stimulus(t, y)`` once per control period."""

    def __init__(self, config: CommissioningConfig, start_position: np.ndarray,
                 finish_position: np.ndarray | None = None) -> None:
        self.config = config
        self.start = np.asarray(start_position, dtype=float).reshape(2).copy()
        if not np.all(np.isfinite(self.start)):
            raise ValueError(f'start position must be finite, got {self.start}')
        self.finish_position = self._finish_target(finish_position)
        self.reason = ''
        self.events: list[tuple[float, str]] = []   # (t, what happened): the run's log
        self.sensor_period = config.period          # s, measured in the quiet hold
        self.noise = 0.0                            # m, measured in the quiet hold
        self.creep = np.zeros(2)                    # m/s, measured in the quiet hold
        self._t: list[float] = []
        self._y: list[np.ndarray] = []
        self._fresh: list[np.ndarray] = []          # per reading: which sides are new samples
        self._last = self.start.copy()
        self._last_valid_t: float | None = None
        self._now = 0.0
        self._finished = False
        self._program = self._run()

    def _finish_target(self, finish_position: np.ndarray | None) -> np.ndarray:
        """Where the finish brings each cylinder (m): ``finish_position`` where it is finite,
        within ``finish_reach`` and the travel budget (``travel_fraction`` · ``max_travel``)
        of the start, and no nearer a stroke end than ``end_margin`` (or than the start, if
        that is nearer), for both cylinders; else (either one unusable: one cylinder alone
        back at its start would add a twist) the start of both. A target that would change the
        twist y_L − y_R from the start's by more than ``max_twist``/2 (the plan aborts itself
        beyond ``max_twist``) is the start of both."""
        c = self.config
        if finish_position is None:
            return self.start.copy()
        target = np.asarray(finish_position, dtype=float).reshape(2)
        reach = min(c.finish_reach, c.travel_fraction * c.max_travel)
        low = np.minimum(self.start, c.end_margin)
        high = np.maximum(self.start, c.stroke - c.end_margin)
        with np.errstate(invalid='ignore'):
            usable = (np.isfinite(target) & (np.abs(target - self.start) <= reach)
                      & (target >= low) & (target <= high))
        if not usable.all():    # one cylinder alone back at its start would add a twist
            return self.start.copy()
        twist = (target[0] - target[1]) - (self.start[0] - self.start[1])
        return self.start.copy() if abs(twist) > 0.5 * c.max_twist else target

    # --- the caller's interface --------------------------------------------------------

    @property
    def duration_bound(self) -> float:
        """s: the plan never runs longer than this (< 60 s)."""
        return self.config.duration_bound

    @property
    def finished(self) -> bool:
        return self._finished

    def abort(self, reason: str) -> None:
        """End the plan now (an interlock, stop or estop); ``stimulus`` answers None."""
        if not self._finished:
            self._end(f'aborted: {reason}')

    def stimulus(self, t: float, position: np.ndarray) -> np.ndarray | None:
        """Valve currents (A, [left, right]) to apply from ``t`` (s since the start) for one
        period, given the latest raw reading ``position`` (m, NaN where invalid); None once
        the plan is finished (``reason`` says why)."""
        if self._finished:
            return None
        try:
            self._record(float(t), np.asarray(position, dtype=float).reshape(2))
            self._check()
            current = next(self._program)
        except StopIteration:
            self._end('done')
            return None
        except _Abort as err:
            self._end(f'aborted: {err}')
            return None
        bound = self.config.max_current
        return np.clip(np.asarray(current, dtype=float), -bound, bound)

    # --- record and interlocks --------------------------------------------------------

    def _end(self, reason: str) -> None:
        self._finished = True
        self.reason = reason
        self.events.append((self._now, reason))

    def _record(self, t: float, y: np.ndarray) -> None:
        valid = np.isfinite(y)
        if valid.any() or self._last_valid_t is None:
            self._last_valid_t = t       # (the first call starts the sensor timeout)
        previous = self._y[-1] if self._y else np.full(2, np.nan)
        self._now = t
        self._t.append(t)
        self._y.append(np.where(valid, y, np.nan))
        self._fresh.append(valid & (y != previous))
        self._last = np.where(valid, y, self._last)

    def _check(self) -> None:
        c = self.config
        since = self._now - self._last_valid_t
        if since > c.sensor_timeout:
            raise _Abort(f'no valid reading for {since:.2f} s')
        travel = np.abs(self._last - self.start)
        if np.any(travel > c.abort_fraction * c.max_travel):
            raise _Abort(f'travel {travel.max() * 1e3:.1f} mm beyond '
                         f'{c.abort_fraction * c.max_travel * 1e3:.1f} mm')
        twist = (self._last[0] - self._last[1]) - (self.start[0] - self.start[1])
        if abs(twist) > c.max_twist:
            raise _Abort(f'cylinders twisted by {twist * 1e3:.1f} mm (limit '
                         f'{c.max_twist * 1e3:.1f} mm)')
        if self._now > self.duration_bound:
            raise _Abort(f'duration bound {self.duration_bound:.1f} s reached')

    def _samples(self, side: int, t_from: float, t_to: float = math.inf
                 ) -> tuple[np.ndarray, np.ndarray]:
        """Fresh readings of ``side`` stamped in [t_from, t_to]: (t, y)."""
        k = len(self._t)
        while k > 0 and self._t[k - 1] >= t_from:
            k -= 1
        t = np.asarray(self._t[k:])
        y = np.asarray([row[side] for row in self._y[k:]])
        keep = np.asarray([row[side] for row in self._fresh[k:]], dtype=bool) & (t <= t_to)
        return t[keep], y[keep]

    def _speed(self, side: int, t_from: float, t_to: float = math.inf) -> float:
        """Speed (m/s) of ``side``: slope of a line through its fresh readings stamped in
        [t_from, t_to]; NaN with fewer than three."""
        t, y = self._samples(side, t_from, t_to)
        if t.size < 3 or np.ptp(t) <= 0:
            return math.nan
        return float(np.polyfit(t - t[0], y, 1)[0])

    # --- the programme ---------------------------------------------------------------

    def _hold(self, duration: float, current, until=None):
        """Yield ``current`` (an array, or a callable of nothing) for ``duration`` s or until
        ``until()`` is true (checked before each period)."""
        t_end = self._now + duration
        while self._now < t_end - 1e-9:
            if until is not None and until():
                return
            yield current() if callable(current) else current

    def _run(self):
        c = self.config
        budget = c.travel_fraction * c.max_travel
        yield from self._quiet()
        top = self.start + min(budget, max(c.stroke - c.end_margin - float(self.start.max()), 0))
        up = yield from self._direction('extend', 1.0, top)
        bottom = self.start - min(budget, max(float(self.start.min()) - c.end_margin, 0.0))
        down = yield from self._direction('retract', -1.0, bottom)
        back = self.finish_position
        if up is not None and np.any(self._last < back - 2 * self._threshold()):
            yield from self._levels('return', 1.0, back, up)
            yield from self._hold(c.stop_time, np.zeros(2))
        yield from self._finish({1.0: up, -1.0: down})

    def _finish(self, lines: dict):
        """Each cylinder to within ``finish_tolerance`` of its finish position, slowly (v_low/2
        to v_low, on the line of the direction it has to go), one direction at a time (the
        cylinder that has to go the other way, or is there, holds at zero); at most
        ``finish_time``. Leaves the segment level at the pose it was to be held at."""
        c = self.config
        lead = 0.5 * c.stop_time + self.sensor_period
        t_end = self._now + c.finish_time
        while self._now < t_end - 1e-9:
            error = self.finish_position - self._last
            moving = [self._speed(i, self._now - max(0.2, 3 * self.sensor_period))
                      for i in range(2)]
            sign = 1.0 if error[np.argmax(np.abs(error))] > 0 else -1.0
            current = np.zeros(2)
            coasting = False
            for i in range(2):
                v = sign * moving[i] if math.isfinite(moving[i]) else 0.0
                togo = sign * error[i] - 0.5 * c.finish_tolerance
                if lines.get(sign) is None or sign * error[i] <= c.finish_tolerance:
                    continue
                if togo <= max(v, 0.0) * lead:     # closed, still moving: wait, then look again
                    coasting = True
                    continue
                target = min(c.v_low, max(togo / (2.0 * lead), 0.5 * c.v_low))
                current[i] = sign * min(lines[sign][i].current(target, 0.25 * c.v_low),
                                        c.max_current)
            if not current.any() and not coasting:
                break
            yield current
        yield from self._hold(c.stop_time, np.zeros(2))
        self.events.append((self._now, 'finish: at '
                            f'{np.round((self._last - self.finish_position) * 1e3, 2).tolist()} '
                            'mm from the finish position'))

    def _v_high(self) -> float:
        """m/s: ``v_high``, lowered for a slow sensor so that a speed step times the sensor
        period stays within ``max_step_travel`` (the displacement filter, which sees the
        change only one sample later, then keeps following within its gate)."""
        c = self.config
        return min(c.v_high, c.v_low + c.max_step_travel / max(self.sensor_period, c.period))

    def _threshold(self) -> float:
        return max(self.config.threshold, 6.0 * self.noise)

    def _quiet(self):
        c = self.config
        yield from self._hold(c.quiet_time, np.zeros(2))
        y = np.asarray(self._y)
        changes = [np.flatnonzero(np.diff(y[:, i]) != 0) for i in range(2)]
        steps = np.concatenate([np.diff(ch) for ch in changes if ch.size > 1] or [np.ones(1)])
        self.sensor_period = c.period * float(max(np.median(steps), 1.0))
        sigmas = []
        for i in range(2):
            ts, ys = self._samples(i, 0.25 * c.quiet_time)    # settled after a quarter
            if ts.size >= 5:
                self.creep[i] = np.polyfit(ts - ts[0], ys, 1)[0]
                sigmas.append(noise_deviation(ys))
        self.noise = float(np.sqrt(np.nanmean(np.square(sigmas)))) if sigmas else 0.0
        self.events.append((self._now, f'quiet hold: sensor period {self.sensor_period:.3f} s, '
                            f'noise {self.noise * 1e6:.0f} um, creep '
                            f'{np.round(self.creep * 1e3, 3).tolist()} mm/s'))

    def _base(self) -> np.ndarray:
        """Position (m) of each cylinder now: mean of its fresh readings over the last 0.5 s
        (or the last reading)."""
        base = self._last.copy()
        for i in range(2):
            t, y = self._samples(i, self._now - max(0.5, 3 * self.sensor_period))
            if t.size:
                base[i] = float(np.mean(y - self.creep[i] * (t - self._now)))
        return base

    def _direction(self, name: str, sign: float, bound: np.ndarray):
        """Ramp, probe, levels and stop in direction ``sign``; returns the (current, speed)
        points of both valves (None when a cylinder did not move)."""
        c = self.config
        threshold = self._threshold()
        t0 = self._now
        base = self._base()
        onset = np.full(2, math.nan)

        def ramp():
            current = sign * c.ramp_rate * (self._now - t0 + c.period)
            moved = sign * (self._last - base - self.creep * (self._now - t0)) > threshold
            for i in range(2):
                if np.isnan(onset[i]) and moved[i] and self._moving(i, sign):
                    onset[i] = abs(current) - c.ramp_rate * c.period
                    self.events.append((self._now, f'{name} {SIDES[i]}: motion at '
                                        f'{onset[i] * 1e3:.2f} mA'))
            return np.where(np.isnan(onset), current, 0.0)

        yield from self._hold(c.max_current / c.ramp_rate, ramp,
                              until=lambda: not np.isnan(onset).any())
        if np.isnan(onset).any():
            silent = [SIDES[i] for i in range(2) if np.isnan(onset[i])]
            self.events.append((self._now, f'{name}: no motion of {silent} by '
                                f'{c.max_current * 1e3:.0f} mA: direction skipped'))
            yield from self._hold(c.stop_time, np.zeros(2))
            return None
        started = self._now
        stimulus = self._balanced(sign, sign * onset)
        yield from self._hold(c.probe_duration(self.sensor_period), stimulus,
                              until=lambda: self._beyond(sign, bound))
        lines = []
        for i in range(2):
            v = sign * self._speed(i, started + c.settle_time, stimulus.held_at[i] - 1e-9)
            v = v if math.isfinite(v) else 0.0
            prior = float(np.clip(v * v / (2.0 * threshold * c.ramp_rate), FIRST_SLOPE,
                                  MAX_SLOPE))
            lines.append(_Line([(float(onset[i]), v)], prior))
        self.events.append((self._now, f'{name} probe: ' + ', '.join(
            f'{SIDES[i]} {lines[i].points[0][1] * 1e3:.1f} mm/s at {onset[i] * 1e3:.2f} mA'
            for i in range(2))))
        yield from self._levels(name, sign, bound, lines)
        yield from self._hold(c.stop_time, np.zeros(2))
        return lines

    def _levels(self, name: str, sign: float, bound: np.ndarray, lines: list):
        """Alternate high and low speed levels in direction ``sign`` while the travel to
        ``bound`` allows; ``lines`` (per valve, a ``_Line``) learn as it goes."""
        c = self.config
        threshold = self._threshold()
        done = 0
        for k in range(c.max_dwells):
            dwell = c.dwell_duration(self.sensor_period, k)
            fits = (self._room(sign, bound) - 2 * threshold) / (dwell + c.stop_time)
            target = min(self._v_high() if k % 2 == 0 else c.v_low, fits)
            if target < 0.5 * c.v_low:
                break
            travelled = sign * (self._last - self.start)
            ahead = travelled - travelled.mean()
            targets = target * np.clip(1.0 - ahead / (target * dwell), 0.4, 1.6)
            current = np.array([min(lines[i].current(targets[i], 0.25 * c.v_low),
                                    c.max_current) for i in range(2)])
            started = self._now
            stimulus = self._balanced(sign, sign * current)
            yield from self._hold(dwell, stimulus, until=lambda: self._beyond(sign, bound))
            done += 1
            speeds = [sign * self._speed(i, started + c.settle_time, stimulus.held_at[i] - 1e-9)
                      for i in range(2)]
            self.events.append((self._now, f'{name} level {k}: ' + ', '.join(
                f'{SIDES[i]} {current[i] * 1e3:.2f} mA {speeds[i] * 1e3:.1f} mm/s (target '
                f'{targets[i] * 1e3:.1f})' for i in range(2))))
            for i in range(2):
                v = speeds[i]
                if math.isfinite(v) and self._now - started >= dwell - 1e-9:
                    lines[i].points.append((float(current[i]), v))
            if self._now - started < dwell - 1e-9:
                break
        self.events.append((self._now, f'{name}: {done} level dwells, at '
                            f'{np.round((self._last - self.start) * 1e3, 1).tolist()} mm '
                            'from the start'))

    def _balanced(self, sign: float, current: np.ndarray):
        """``current`` as a callable for :meth:`_hold`, except that a cylinder ahead of the
        other by more than a third of ``max_twist`` (in direction ``sign``, from the start)
        is held at zero until it is back within a sixth: the segment's twist stays bounded
        however different the valves are."""
        c = self.config
        waiting = np.zeros(2, dtype=bool)

        def value():
            travelled = sign * (self._last - self.start)
            ahead = travelled - travelled[::-1]
            waiting[:] = np.where(ahead > c.max_twist / 3, True,
                                  np.where(ahead < c.max_twist / 6, False, waiting))
            value.held_at = np.where(waiting, np.minimum(value.held_at, self._now),
                                     value.held_at)
            return np.where(waiting, 0.0, current)
        value.held_at = np.full(2, math.inf)     # s: when each valve was first held
        return value

    def _moving(self, side: int, sign: float) -> bool:
        """Is ``side`` moving in direction ``sign`` at more than a quarter of ``v_low``
        (over the last 0.2 s or three sensor periods)? Creep after a motion is slower."""
        v = self._speed(side, self._now - max(0.2, 3.0 * self.sensor_period) - 1e-9)
        return math.isfinite(v) and sign * v > 0.25 * self.config.v_low

    def _room(self, sign: float, bound: np.ndarray) -> float:
        """m left before the nearer cylinder reaches ``bound`` in direction ``sign``."""
        return float(np.min(sign * (bound - self._last)))

    def _beyond(self, sign: float, bound: np.ndarray) -> bool:
        """Would a cylinder pass ``bound`` before the valves could close: at its present
        speed within half ``stop_time`` plus one sensor period of stale reading?"""
        c = self.config
        lead = 0.5 * c.stop_time + self.sensor_period
        for i in range(2):
            v = self._speed(i, self._now - max(0.2, 3 * self.sensor_period))
            v = sign * v if math.isfinite(v) else 0.0
            if sign * (bound[i] - self._last[i]) < max(v, 0.0) * lead:
                return True
        return False
