"""Trusting time only within bounds: the stamp gate of every loop stage.

A loop node advances one step per control period of the **measurement clock** (the stamps
the plant or sensor driver puts on ``plant/displacement``), never per message. Each stage
passes every incoming stamp through a :class:`StampGate`, which answers:

* ``NEW``      — the next step: later than the last accepted stamp by at least
  ``min_spacing`` periods and at most ``max_ahead`` seconds, and (when the node's clock is
  given) within ``clock_window`` seconds of it;
* ``REPEAT``   — the last accepted stamp again (a lockstep resend): answer it again;
* ``EARLY``    — too soon after the last step (an extra or duplicated message): refused;
* ``BACKWARD`` — older than the last step: refused;
* ``AHEAD``    — a jump forward beyond ``max_ahead`` or away from the node clock: refused.

A refused stamp is counted and never adopted as the new "now". So that a node recovers by
itself when its time base really restarts (a restarted plant or a replayed bag starts again
at 0), ``relock_after`` consecutive BACKWARD/AHEAD stamps that are consistent with each other
(non-decreasing, not further apart than ``max_ahead``, and near the node clock if one is
given) re-anchor the gate on the newest of them: that stamp is accepted as ``RELOCKED``
and the event is counted. A backward stamp counts only when the node clock went back too
(more than ``relock_after`` periods behind the last step): with the clock past the last step
an old stamp is out of order (a duplicate, a hostile burst) and is only refused (five old
stamps used to reset the filter onto a forged reading). A single hostile stamp (+10⁶ s, −5 s)
can therefore neither stall the loop nor move it; a lasting new time base is followed after
``relock_after`` messages.
"""
from __future__ import annotations

import enum
from dataclasses import dataclass, field

from ...parameters import Param


class Verdict(enum.Enum):
    NEW = 'new'
    RELOCKED = 'relocked'
    REPEAT = 'repeat'
    EARLY = 'early'
    BACKWARD = 'backward'
    AHEAD = 'ahead'

    @property
    def accepted(self) -> bool:
        """A step to compute (NEW or RELOCKED)."""
        return self in (Verdict.NEW, Verdict.RELOCKED)

    @property
    def refused(self) -> bool:
        return self in (Verdict.EARLY, Verdict.BACKWARD, Verdict.AHEAD)


# The members as module constants: an Enum member lookup on the class costs 0.15 µs, and
# the gate judges every stamp of every stage.
_NEW, _RELOCKED, _REPEAT, _EARLY, _BACKWARD, _AHEAD = (
    Verdict.NEW, Verdict.RELOCKED, Verdict.REPEAT, Verdict.EARLY, Verdict.BACKWARD, Verdict.AHEAD)


@dataclass(frozen=True)
class StampWindow:
    """Bounds on the measurement clock (SI units)."""

    period: float = 0.01           # s, the control period
    min_spacing: float = 0.5       # periods: a new stamp comes at least this late
    max_ahead: float = 1.0         # s, the largest forward step between two stamps
    clock_window: float = 1.0      # s, |stamp − node clock| bound; 0 = no clock check
    relock_after: int = 5          # consistent refused stamps that re-anchor the gate

    def __post_init__(self) -> None:
        if not self.period > 0.0:
            raise ValueError(f'period must be > 0, got {self.period}')
        if not 0.0 < self.min_spacing <= 1.0:
            raise ValueError(f'min_spacing must be in (0, 1] periods, got {self.min_spacing}')
        if not self.max_ahead >= self.period:
            raise ValueError(f'max_ahead {self.max_ahead} s is shorter than one period')
        if self.clock_window < 0.0 or self.relock_after < 1:
            raise ValueError('clock_window must be >= 0 and relock_after >= 1')


@dataclass
class StampGate:
    """Decides for each stamp (ns) whether it is the loop's next step; see the module doc."""

    window: StampWindow = field(default_factory=StampWindow)
    last_ns: int | None = None
    counts: dict = field(default_factory=lambda: {v.value: 0 for v in Verdict})
    _refused_run: list = field(default_factory=list)

    @property
    def refused_total(self) -> int:
        return sum(self.counts[v.value] for v in Verdict if v.refused)

    def check(self, stamp_ns: int, now_ns: int | None = None) -> Verdict:
        """The verdict on ``stamp_ns`` given the node clock ``now_ns`` (None = no clock).
        An accepted stamp becomes the last step."""
        verdict = self._judge(stamp_ns, now_ns)
        if verdict is _NEW:                         # the common case first
            if self._refused_run:
                self._refused_run.clear()
            self.last_ns = stamp_ns
        else:
            if verdict is _BACKWARD or verdict is _AHEAD:
                verdict = self._maybe_relock(stamp_ns, now_ns, verdict)
            elif verdict is not _EARLY:
                self._refused_run.clear()
            if verdict is _RELOCKED:
                self.last_ns = stamp_ns
        self.counts[verdict._value_] += 1
        return verdict

    def judge(self, stamp_ns: int, now_ns: int | None = None) -> Verdict:
        """The verdict ``check`` would give, without counting or adopting anything."""
        return self._judge(stamp_ns, now_ns)

    def _near_clock(self, stamp_ns: int, now_ns: int | None) -> bool:
        w = self.window.clock_window
        return w <= 0.0 or now_ns is None or abs(stamp_ns - now_ns) <= w * 1e9

    def _judge(self, stamp_ns: int, now_ns: int | None) -> Verdict:
        window = self.window
        if not (window.clock_window <= 0.0 or now_ns is None
                or abs(stamp_ns - now_ns) <= window.clock_window * 1e9):   # _near_clock
            return _AHEAD if now_ns is None or stamp_ns > now_ns else _BACKWARD
        if self.last_ns is None:
            return _NEW
        step = stamp_ns - self.last_ns
        if step == 0:
            return _REPEAT
        if step < 0:
            return _BACKWARD
        if step > window.max_ahead * 1e9:
            return _AHEAD
        if step < window.min_spacing * window.period * 1e9:
            return _EARLY
        return _NEW

    def _clock_went_back(self, now_ns: int | None) -> bool:
        """Whether the node clock is more than ``relock_after`` periods behind the last step
        (the time base restarted with it: lockstep /clock from 0, a bag replayed from its
        start); assumed without a clock check."""
        if self.window.clock_window <= 0.0 or now_ns is None or self.last_ns is None:
            return True
        return self.last_ns - now_ns > self.window.relock_after * self.window.period * 1e9

    def _maybe_relock(self, stamp_ns: int, now_ns: int | None, verdict: Verdict) -> Verdict:
        if verdict is Verdict.BACKWARD and not self._clock_went_back(now_ns):
            return verdict          # out of order, the clock past the last step: only refused
        run = self._refused_run
        consistent = (self._near_clock(stamp_ns, now_ns) and (
            not run or 0 <= stamp_ns - run[-1] <= self.window.max_ahead * 1e9))
        if not consistent:
            run.clear()
        run.append(stamp_ns)
        if len(run) >= self.window.relock_after:
            run.clear()
            return Verdict.RELOCKED
        return verdict

    def reset(self) -> None:
        self.last_ns = None
        self._refused_run.clear()


# The stamp gate's node parameters (every loop node; the period is the node's own).
GATE_PARAMETERS = (
    Param('stamp_max_ahead', 1.0, 'stamp gate: the largest forward step between two '
          'measurement stamps; a larger jump is refused and counted', 's', 0.01, 3600.0,
          read_only=True),
    Param('stamp_clock_window', 1.0, 'stamp gate: a stamp further than this from the node '
          'clock is refused and counted; 0 = no clock check (clocks of different hosts)', 's',
          0.0, 3600.0, read_only=True),
    Param('stamp_relock_after', 5, 'stamp gate: consecutive consistent refused stamps after '
          'which a restarted time base is followed', '-', 1, 1000, read_only=True),
)


def window_from(values: dict, period: float) -> StampWindow:
    """The stamp window of a node's parameters (``GATE_PARAMETERS`` names; defaults kept
    for absent ones) and its control ``period`` (s)."""
    defaults = StampWindow()
    return StampWindow(period=float(period),
                       max_ahead=float(values.get('stamp_max_ahead', defaults.max_ahead)),
                       clock_window=float(values.get('stamp_clock_window',
                                                     defaults.clock_window)),
                       relock_after=int(values.get('stamp_relock_after',
                                                   defaults.relock_after)))
