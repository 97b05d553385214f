"""What the ``lift_manager`` node decides around its :class:`~.supervisor.LiftSupervisor`,
without ROS: loop timing, raw readings, the wall-clock watchdog, event routing, status content.

:class:`ManagerLogic` holds the supervisor and the node-side bookkeeping; the node converts
messages (``contract``), calls these methods and publishes what they return:

* :meth:`ManagerLogic.measurement` is one filtered measurement: the supervisor's step with the
  raw reading of the same stamp (commissioning), an internal error turned into a FAULT, and
  the measurement → valve-command timing (:class:`~.timing.LoopTiming`);
* :meth:`ManagerLogic.flush` routes the supervisor's events (refusals and refused stamps to
  the node's problem log, the rest to its log) and returns an :class:`Outbox`: a finished
  commissioning to adopt, a changed ``in_position``;
* :meth:`ManagerLogic.check_wall` flags a stalled loop: no measurement for
  ``measurement_timeout`` s of wall time while enabled (a flag only: a lockstep loop may
  pause; the node-clock interlock ``check_measurement_age`` decides);
* :meth:`ManagerLogic.status` is the ``status`` content with the node's own keys.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Callable, Mapping

import numpy as np

from .supervisor import LiftSupervisor, Reference
from .timing import LoopTiming

RAW_KEEP = 32      # raw readings kept by stamp: the filter answers within a few periods


@dataclass(frozen=True)
class Outbox:
    """What the node publishes after a call: ``commissioned``, a finished commissioning
    outcome to adopt; ``in_position``, the new flag when it changed."""

    commissioned: Any = None
    in_position: bool | None = None


def commissioning_report(outcome: Any, path: str) -> str:
    """The ``commissioning`` status value of a finished run (duration s, overlay path, the
    identified figures)."""
    return f'done in {outcome.duration:.1f} s; overlay {path}\n{outcome.result.describe()}'


class ManagerLogic:
    """The lift manager node's decisions around ``supervisor``. ``report(kind, text)`` is the
    node's problem log (counted, rate-limited), ``log(level, text)`` its logger; ``clock`` the
    wall clock of the watchdog (s, monotonic)."""

    def __init__(self, supervisor: LiftSupervisor, report: Callable[[str, str], None],
                 log: Callable[[str, str], None],
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.supervisor = supervisor
        self._report, self._log = report, log
        self.timing = LoopTiming()
        self.commissioning = ''            # the 'commissioning' status value
        self.in_position = False           # the flag as last published
        self.rx_node_ns: int | None = None  # node clock at the latest measurement
        self.wall_stalled = False
        self._rx_wall: float | None = None  # wall clock of the same
        self._clock = clock
        self._raw: dict[int, np.ndarray] = {}

    def configure(self, values: dict) -> None:
        """Supervisor parameters set live (flat names): refused as a whole with a ValueError,
        or applied from the next step."""
        self.supervisor.configure(self.supervisor.with_values(values))

    @property
    def check_period(self) -> float:
        """Period of both age checks (s): five per ``measurement_timeout``, at least 10 Hz."""
        return min(0.1, self.supervisor.config.measurement_timeout / 5.0)

    # --- the loop --------------------------------------------------------------------------

    def measurement(self, stamp_ns: int, position: np.ndarray,
                    now_ns: int) -> tuple[bool, Reference | None]:
        """One filtered measurement (stamp ns, position m, node clock ns): ``(answered,
        reference)``; not answered when the stamp gate refused it (nothing to publish),
        ``reference`` None = no motion authority. An internal error faults, never raises."""
        try:
            reference = self.supervisor.step(stamp_ns, position, now_ns,
                                             self._raw.get(stamp_ns))
        except Exception as err:  # noqa: BLE001 - never die in the loop; fail safe
            reference = None
            self.supervisor.fault(f'internal error: {err!r}')
        if self.supervisor.last_verdict.refused:
            return False, None
        self.timing.measured(stamp_ns)
        return True, reference

    def received(self, now_ns: int) -> None:
        """A measurement was answered at node clock ``now_ns``: the age checks start again."""
        self.rx_node_ns = now_ns
        self._rx_wall = self._clock()
        if self.wall_stalled:
            self.wall_stalled = False
            self._log('info', 'filtered measurements flow again (wall clock)')
            self.supervisor.status_changed = True

    def malformed(self, stamp_ns: int, now_ns: int, reason: str) -> bool:
        """A measurement that does not read: True when its stamp is in the window (answer it
        with no authority; FAULT while enabled), False when it is counted and left
        unanswered (an off-window stamp must not revoke or grant anything)."""
        if self.supervisor.gate.judge(stamp_ns, now_ns).refused:
            self._report('stamp', f'refused a malformed measurement with a stamp outside '
                         f'the window ({stamp_ns} ns): {reason}')
            return False
        self.supervisor.bad_measurement(reason)
        return True

    def raw(self, stamp_ns: int, position: np.ndarray) -> None:
        """A raw sensor reading (commissioning: the sensor's own period and noise)."""
        self._raw[stamp_ns] = position
        if len(self._raw) > RAW_KEEP:
            del self._raw[min(self._raw)]

    def output(self, name: str, stamp_ns: int) -> None:
        """A well-formed loop output ('left', 'right' or 'valve') answered ``stamp_ns``."""
        self.supervisor.output(name, stamp_ns)
        if name == 'valve':
            self.timing.answered(stamp_ns)

    def counted(self, kind: str) -> None:
        """The node's problem log counted a ``kind``: a message refused before the supervisor
        saw it changes the status (the supervisor counts its own refusals)."""
        if kind != 'refusal':
            self.supervisor.status_changed = True

    def revoke_stamp(self) -> int | None:
        """The stamp of a no-authority reference to publish at once (a latched state found
        outside the loop), or None."""
        stamp = self.supervisor.latest_stamp_ns
        return stamp if not self.supervisor.machine.enabled else None

    # --- timers ----------------------------------------------------------------------------

    def check_age(self, now_ns: int) -> bool:
        """The stale-measurement interlock at node clock ``now_ns``; True when the lift was
        enabled (a FAULT now must be answered with no authority at once)."""
        was_enabled = self.supervisor.machine.enabled
        self.supervisor.check_measurement_age((now_ns - self.rx_node_ns) * 1e-9)
        return was_enabled

    def check_wall(self) -> bool:
        """The wall-clock watchdog: True (and a warning logged) when a stall starts now."""
        if not self.supervisor.machine.enabled or self._rx_wall is None or self.wall_stalled:
            return False
        age = self._clock() - self._rx_wall
        if age <= self.supervisor.config.measurement_timeout:
            return False
        self.wall_stalled = True
        self._log('warn', f'no filtered measurement for {age:.2f} s of wall time '
                  '(flag only; the node-clock interlock decides)')
        return True

    # --- output ----------------------------------------------------------------------------

    def flush(self) -> Outbox:
        """Route the supervisor's events: refusals and refused stamps to the problem log,
        the rest to the log; an aborted commissioning sets the report, a finished one is
        handed over once."""
        for event in self.supervisor.drain_events():
            if event.kind == 'commissioning':
                self.commissioning = f'aborted: {event.reason}'
            if event.kind in ('refusal', 'stamp'):
                self._report(event.kind, event.text)
            else:
                self._log(event.level, event.text)
        commissioned, self.supervisor.commissioned = self.supervisor.commissioned, None
        changed = self.supervisor.in_position != self.in_position
        self.in_position = self.supervisor.in_position
        return Outbox(commissioned, self.in_position if changed else None)

    def status(self, problem_counts: Mapping[str, int]) -> tuple[int, str, dict[str, str]]:
        """(level 0/1/2, message, key/values) of ``status``: the supervisor's with the wall
        flag, the messages refused before the supervisor saw them (``problem_counts`` of the
        node's problem log; the supervisor counts its own refusals), the commissioning
        report and the loop timing."""
        refused = sum(n for kind, n in problem_counts.items() if kind != 'refusal')
        return self.supervisor.status(
            {'measurement_stalled_wall': str(self.wall_stalled).lower(),
             'refused_messages': str(refused),
             'commissioning': self.commissioning, **self.timing.summary()})
