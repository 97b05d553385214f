"""The lift supervisor: the lift manager's whole step, without ROS (docs/design.md §2, §3).

One object holds what the ``lift_manager`` node decides, so the node and the batch loop
(``core.closed_loop``) fault, refuse and hold identically:

* :meth:`LiftSupervisor.step` takes each filtered measurement (stamp, position, velocity) and
  returns the reference sampled at that stamp — ``None`` (no motion authority) in IDLE, FAULT
  and ESTOP, the hold position in HOLDING, the trajectory in MOVING — after the interlocks
  (position outside the stroke, synchronisation error, tracking error);
* :meth:`command` validates and plans a goal (``core.command_validation``); a refusal changes
  nothing and is counted;
* :meth:`enable`, :meth:`stop`, :meth:`estop`, :meth:`reset` drive the state machine
  (``core.lift_state``); :meth:`check_measurement_age` is the stale-measurement interlock;
* :meth:`status` is the content of the ``status`` diagnostic, and :attr:`in_position` the
  latched ``in_position`` flag.

Time base of the planner: seconds since the first measurement stamp. What happened in a call
(log lines, a changed status) is collected in :attr:`events` and ``status_changed`` for the
adapter to publish; the batch loop keeps them as the run's log.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field, fields, replace
from typing import Any, NamedTuple, Sequence

import numpy as np

from ..command_validation import (CommandRequest, ValidationConfig, require_finite,
                                  validate_command)
from ..lift_state import LATCHED_STATES, LiftState, LiftStateMachine, Transition
from ..trajectory import PlanningError, ReferenceTrajectory, TrajectoryPlanner
from .stamps import GATE_PARAMETERS, StampGate, StampWindow, Verdict
from ...names import SIDES as SIDE_NAMES
from ...parameters import Param



class Reference(NamedTuple):
    """The reference of both cylinders at one stamp (m, m/s, m/s²); ``effort`` (A) is an
    open-loop valve current during commissioning, else None."""

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    effort: np.ndarray | None = None

# The loop outputs the supervisor watches: both controllers' demands and the valve command.
LOOP_OUTPUTS: tuple[str, ...] = ('left', 'right', 'valve')
# Bounds checked before any work on a command (a 10⁵-point message is refused at once).
MAX_COMMAND_POINTS = 1000
MAX_JOINTS = 8

# Status levels (diagnostic_msgs/DiagnosticStatus OK, WARN, ERROR).
OK, WARN, ERROR = 0, 1, 2


@dataclass(frozen=True)
class SupervisorConfig:
    """Interlock and in-position settings (SI units); ``validation`` bounds commands."""

    validation: ValidationConfig = field(default_factory=ValidationConfig)
    in_position_tolerance: float = 0.0005   # m, both |y - goal| within this
    in_position_time: float = 0.2           # s, held for at least this long
    sync_fault_limit: float = 0.01          # m, FAULT when |y_L - y_R| exceeds it, enabled
    tracking_fault_limit: float = 0.03      # m, FAULT when |r - y| exceeds it, enabled
    measurement_timeout: float = 0.5        # s, FAULT when no measurement for this long
    position_slack: float = 0.005           # m, a position this far outside [0, stroke]
    output_timeout_periods: int = 3         # FAULT when this many measurements in a row got
                                            # no loop output while enabled; 0 = off
    enable_on_start: bool = False           # enable (HOLDING) at the first measurement
    stamps: StampWindow = field(default_factory=StampWindow)

    def __post_init__(self) -> None:
        require_finite(self, ('in_position_tolerance', 'sync_fault_limit',
                              'tracking_fault_limit', 'measurement_timeout'),
                       ('in_position_time', 'position_slack'))
        if self.output_timeout_periods < 0:
            raise ValueError('output_timeout_periods must be >= 0')

    @classmethod
    def from_flat(cls, values: dict[str, Any]) -> 'SupervisorConfig':
        """From a flat parameter dict (the lift_manager's params section); unknown keys are
        ignored, missing ones take the defaults."""
        from .stamps import window_from
        validation = {f.name: float(values[f.name]) for f in fields(ValidationConfig)
                      if f.name in values}
        kinds = {'enable_on_start': bool, 'output_timeout_periods': int}
        own = {f.name: kinds.get(f.name, float)(values[f.name]) for f in fields(cls)
               if f.name not in ('validation', 'stamps') and f.name in values}
        config = ValidationConfig(**validation)
        return cls(validation=config, stamps=window_from(values, config.control_period),
                   **own)


@dataclass(frozen=True)
class Event:
    """Something the adapter logs: level 'info' | 'warn' | 'error', the text, the stamp of
    the latest measurement, and the kind ('refusal', 'fault' or '' for the rest)."""

    level: str
    text: str
    stamp_ns: int | None = None
    kind: str = ''
    reason: str = ''


def _oversized(joint_names: Sequence[str], positions: Sequence) -> str:
    """A refusal reason for a command too large to look at, before any other work."""
    if len(joint_names) > MAX_JOINTS:
        return f'command has {len(joint_names)} joint names (at most {MAX_JOINTS} looked at)'
    if len(positions) > MAX_COMMAND_POINTS:
        return f'command has {len(positions)} points (at most {MAX_COMMAND_POINTS})'
    return ''


def _fmt(value: float) -> str:
    return 'nan' if not math.isfinite(value) else f'{value:.6f}'


class LiftSupervisor:
    """State machine, command validation, reference generation, interlocks, in-position."""

    def __init__(self, config: SupervisorConfig | None = None) -> None:
        self.machine = LiftStateMachine()
        self.events: list[Event] = []
        self.status_changed = True
        self.fault_stamp_ns: int | None = None
        self._trajectory: ReferenceTrajectory | None = None
        self._motion_end = -math.inf       # s, planner time base
        self._epoch_ns: int | None = None  # first measurement stamp
        self._latest_stamp_ns: int | None = None
        self._latest_t = 0.0
        self._position: np.ndarray | None = None
        self._goal_count = 0
        self._goal_id = ''
        self._tracking_error = np.full(2, np.nan)
        self._sync_error = math.nan
        self._refusals = 0
        self._last_refusal = ''
        self._pending_refusal = ''
        self.in_position = False
        self._in_tolerance_since_ns: int | None = None
        self._enable_pending = False
        self._last_reference: Reference | None = None
        self.last_verdict = Verdict.NEW
        self._outputs: dict[str, int] = {}    # loop output -> newest stamp it answered
        self._recent: deque[int] = deque()    # the latest measurement stamps (liveness)
        self._commissioning = None         # CommissioningRun while COMMISSIONING
        self.commissioned = None           # CommissioningOutcome of the last finished run
        self._raw: np.ndarray | None = None
        self._watch_from_ns: int | None = None
        self.configure(config or SupervisorConfig())
        self.gate = StampGate(self.config.stamps)
        self._enable_pending = self.config.enable_on_start

    # --- configuration --------------------------------------------------------------------

    def configure(self, config: SupervisorConfig) -> None:
        """New limits, used from the next call on (a live parameter change)."""
        self.config = config
        self._planner = TrajectoryPlanner(config.validation.limits())
        if self._recent.maxlen != config.output_timeout_periods + 2:
            self._recent = deque(self._recent, maxlen=config.output_timeout_periods + 2)

    def with_values(self, values: dict[str, Any]) -> SupervisorConfig:
        """The current configuration with ``values`` (flat names) changed; raises ValueError
        for a value the configuration refuses."""
        validation = {f.name: float(values[f.name]) for f in fields(ValidationConfig)
                      if f.name in values}
        own = {k: float(v) for k, v in values.items()
               if k in {f.name for f in fields(SupervisorConfig)} - {
                   'validation', 'stamps', 'enable_on_start', 'output_timeout_periods'}}
        return replace(self.config, validation=replace(self.config.validation, **validation),
                       **own)

    # --- read-outs -----------------------------------------------------------------------

    @property
    def state(self) -> LiftState:
        return self.machine.state

    @property
    def latest_stamp_ns(self) -> int | None:
        return self._latest_stamp_ns

    @property
    def goal(self) -> np.ndarray:
        if self._trajectory is None or not self.machine.enabled:
            return np.full(2, np.nan)
        return self._trajectory.final_position

    def time_of(self, stamp_ns: int) -> float:
        """Planner time (s) of a stamp: seconds since the first measurement stamp."""
        return (stamp_ns - (self._epoch_ns or 0)) * 1e-9

    def drain_events(self) -> list[Event]:
        events, self.events = self.events, []
        return events

    # --- internals -----------------------------------------------------------------------

    def _log(self, level: str, text: str, kind: str = '', reason: str = '') -> None:
        self.events.append(Event(level, text, self._latest_stamp_ns, kind, reason))

    def _after(self, transition: Transition) -> Transition:
        if transition.changed and transition.previous not in (LiftState.HOLDING,
                                                              LiftState.MOVING):
            self._watch_from_ns = self._latest_stamp_ns   # outputs are watched from here
        if transition.changed:
            self._log('info', f'{transition.previous} -> {transition.state}: '
                      f'{transition.message}')
            self._in_tolerance_since_ns = None
            if transition.state is not LiftState.HOLDING:
                self.in_position = False
            self.status_changed = True
        return transition

    def _refuse(self, reason: str) -> None:
        self._refusals += 1
        self._last_refusal = reason
        self._pending_refusal = reason
        self._log('warn', f'refused: {reason}', 'refusal', reason)
        self.status_changed = True

    def fault(self, reason: str) -> bool:
        """Trip the FAULT interlock with ``reason`` (latched); True if it changed the state."""
        transition = self.machine.fault(reason)
        if transition.changed:
            self._commissioning = None
            self.fault_stamp_ns = self._latest_stamp_ns
            self._log('error', f'FAULT: {reason}', 'fault', reason)
            self._after(transition)
        return transition.changed

    def _hold_here(self) -> None:
        self._hold_at(self._position)

    def _hold_at(self, position: np.ndarray) -> None:
        self._trajectory = ReferenceTrajectory.hold(position)
        self._motion_end = -math.inf

    # --- the loop --------------------------------------------------------------------------

    def step(self, stamp_ns: int, position: np.ndarray, now_ns: int | None = None,
             raw: np.ndarray | None = None) -> Reference | None:
        """One filtered measurement (stamp ns, position m; ``now_ns`` the node clock): the
        reference at that stamp, or None for no motion authority. A stamp the gate refuses
        (``last_verdict.refused``) changes nothing and returns None; a repeated stamp
        returns the reference already given for it."""
        self.last_verdict = verdict = self.gate.check(stamp_ns, now_ns)
        if verdict.refused:
            self._log('warn', f'refused a measurement stamped {stamp_ns} ns ({verdict.value}; '
                      f'last step {self.gate.last_ns} ns)', 'stamp', verdict.value)
            return None
        if verdict is Verdict.REPEAT:
            return self._last_reference
        if verdict is Verdict.RELOCKED and self._latest_stamp_ns is not None:
            text = f'measurement time base restarted ({self._latest_stamp_ns} -> {stamp_ns} ns)'
            self._outputs.clear()
            self._recent.clear()
            if self.machine.enabled:
                self.fault(text)                    # the plan's time base is gone: latch
            else:
                self._log('warn', text, 'stamp', 'relocked')
                self._epoch_ns = None
        self._raw = position if raw is None else np.asarray(raw, dtype=float)
        reference = self._step(stamp_ns, position)
        self._last_reference = reference
        return reference

    def output(self, name: str, stamp_ns: int) -> None:
        """A loop output ('left', 'right' demand or 'valve' command) answered ``stamp_ns``.
        Only a stamp of a measurement already seen counts (an output cannot answer the
        future: a forged far-future stamp cannot mask a dead node)."""
        latest = self._latest_stamp_ns
        if latest is not None and stamp_ns <= latest and stamp_ns > self._outputs.get(name, -1):
            self._outputs[name] = stamp_ns

    def _liveness_fault(self, stamp_ns: int) -> str:
        """The loop output that left the most measurements in a row unanswered, if at least
        ``output_timeout_periods``: n = the measurements before ``stamp_ns`` stamped after
        the newest one it answered (or after the start of watching). Counting measurements,
        not stamp distance, so a measurement the plant missed (a late real-time tick) is no
        unanswered one; at the uniform stamps of lockstep both are the same rule."""
        periods = self.config.output_timeout_periods
        if periods <= 0:
            return ''
        for name in LOOP_OUTPUTS:
            seen = max(self._outputs.get(name, -1), self._watch_from_ns or 0)
            unanswered = 0
            for stamp in reversed(self._recent):
                if stamp <= seen:
                    break
                unanswered += stamp < stamp_ns
            if unanswered >= periods:
                what = 'valve_command' if name == 'valve' else f'{name}/control_effort'
                return (f'no {what} for {unanswered} measurements in a row (at least '
                        f'output_timeout_periods {periods}): a loop node is not answering')
        return ''

    def _step(self, stamp_ns: int, position: np.ndarray) -> Reference | None:
        if self._epoch_ns is None:
            self._epoch_ns = stamp_ns
        t = self.time_of(stamp_ns)
        y = np.asarray(position, dtype=float)
        self._latest_stamp_ns, self._latest_t, self._position = stamp_ns, t, y
        self._recent.append(stamp_ns)
        self._sync_error = float(y[0] - y[1])
        if self._enable_pending:
            self._enable_pending = False
            if self.machine.state is LiftState.IDLE:
                self._after(self.machine.enable(True))
                self._hold_here()
        fault = self._position_fault(y)
        reference = None
        if self.machine.enabled:
            if self.machine.state is LiftState.MOVING and t >= self._motion_end:
                self._trajectory = ReferenceTrajectory.hold(self._trajectory.final_position)
                self._after(self.machine.motion_done())
            reference = Reference(*self._trajectory.sample(t))
            self._tracking_error = reference[0] - y
            if self.machine.state is LiftState.COMMISSIONING:
                reference = self._commissioning_step(stamp_ns, y, reference)
                fault = fault or self._sync_fault() or self._liveness_fault(stamp_ns)
            else:
                fault = (fault or self._sync_fault() or self._tracking_fault()
                         or self._liveness_fault(stamp_ns))
        else:
            self._tracking_error = np.full(2, np.nan)
        if fault and self.machine.state not in LATCHED_STATES:
            self.fault(fault)
        self._update_in_position(stamp_ns, y)
        return reference if self.machine.enabled else None

    def bad_measurement(self, reason: str) -> None:
        """A filtered measurement that cannot be used: FAULT while enabled, else logged."""
        text = f'bad filtered measurement: {reason}'
        if self.machine.enabled:
            self.fault(text)
        else:
            self._log('warn', text)

    def check_measurement_age(self, age: float) -> None:
        """Stale-measurement interlock: ``age`` (s, node clock) since the last measurement."""
        if self.machine.enabled and age > self.config.measurement_timeout:
            self.fault(f'no filtered measurement for {age:.2f} s (measurement_timeout '
                       f'{self.config.measurement_timeout:.2f} s)')

    # --- commissioning ---------------------------------------------------------------------

    def commission(self, config=None) -> Transition:
        """``commission``: from a hold, identify the plant with a bounded open-loop stimulus
        (``core.commissioning``); the result is in :attr:`commissioned` when it ends."""
        if self.machine.state is LiftState.HOLDING:
            try:
                from .. import commissioning
                from .commissioning_run import CommissioningRun
                config = config or commissioning.CommissioningConfig(
                    period=self.config.validation.control_period)
                run = CommissioningRun(config, self._latest_stamp_ns, self._position,
                                       finish_position=self._trajectory.final_position)
            except Exception as err:  # noqa: BLE001 - a request never takes the lift down
                return self._answer(Transition(False, f'commissioning unavailable: {err!r}',
                                               self.machine.state, self.machine.state))
        transition = self.machine.start_commissioning()
        if transition.accepted:
            self._commissioning = run
            self._log('info', f'commissioning: at most {self._commissioning.plan.duration_bound:.0f}'
                      f' s, ±{config.max_travel * 1e3:.0f} mm, |i| <= '
                      f'{config.max_current * 1e3:.0f} mA')
        return self._answer(transition)

    def _commissioning_step(self, stamp_ns: int, y: np.ndarray, hold: Reference) -> Reference:
        try:
            stimulus, abort = self._commissioning.step(stamp_ns, self._raw, y)
        except Exception as err:  # noqa: BLE001 - a failing plan ends in a hold, not a crash
            stimulus, abort = None, f'stimulus failed: {err!r}'
        if stimulus is not None:
            return hold._replace(effort=stimulus)
        self._end_commissioning(abort)
        return Reference(*self._trajectory.sample(self._latest_t))

    def _end_commissioning(self, abort: str) -> None:
        run, self._commissioning = self._commissioning, None
        if abort:
            self._hold_here()
        else:           # the finish brought the segment back to the pose it was to be held at
            self._hold_at(run.plan.finish_position)
        if abort:
            self._log('warn', f'commissioning aborted: {abort}', 'commissioning', abort)
            self._after(self.machine.commissioning_done(f'commissioning aborted: {abort}'))
            return
        try:
            self.commissioned = run.finish()
        except Exception as err:  # noqa: BLE001 - an analysis failure is reported, not raised
            self._log('error', f'commissioning analysis failed: {err!r}', 'commissioning',
                      repr(err))
            self._after(self.machine.commissioning_done('commissioning failed'))
            return
        self._log('info', f'commissioning done in {self.commissioned.duration:.1f} s:\n'
                  f'{self.commissioned.result.describe()}', 'commissioned')
        self._after(self.machine.commissioning_done('commissioning done: holding'))

    def _position_fault(self, y: np.ndarray) -> str:
        slack, stroke = self.config.position_slack, self.config.validation.stroke
        low, high = -slack, stroke + slack
        for side, value in zip(SIDE_NAMES, y):
            if value < low or value > high:
                return (f'{side} position {value:.4f} m outside [{low:.3f}, {high:.3f}] m '
                        '(sensor or plant fault)')
        return ''

    def _sync_fault(self) -> str:
        limit = self.config.sync_fault_limit
        if abs(self._sync_error) > limit:
            return (f'cylinders {abs(self._sync_error) * 1e3:.1f} mm apart, more than '
                    f'sync_fault_limit {limit * 1e3:.1f} mm')
        return ''

    def _tracking_fault(self) -> str:
        limit = self.config.tracking_fault_limit
        for side, error in zip(SIDE_NAMES, self._tracking_error):
            if abs(error) > limit:
                return (f'{side} tracking error {error * 1e3:.1f} mm beyond '
                        f'tracking_fault_limit {limit * 1e3:.1f} mm')
        return ''

    def _update_in_position(self, stamp_ns: int, y: np.ndarray) -> None:
        inside = False
        if self.machine.state is LiftState.HOLDING:
            error = float(np.max(np.abs(y - self._trajectory.final_position)))
            if error <= self.config.in_position_tolerance:
                since = self._in_tolerance_since_ns
                if since is None or stamp_ns < since:
                    since = self._in_tolerance_since_ns = stamp_ns
                inside = stamp_ns - since >= int(round(self.config.in_position_time * 1e9))
            else:
                self._in_tolerance_since_ns = None
        else:
            self._in_tolerance_since_ns = None
        if inside != self.in_position:
            self.in_position = inside
            self.status_changed = True

    # --- requests --------------------------------------------------------------------------

    def command(self, joint_names: Sequence[str], positions: Sequence[Sequence[float]],
                velocities: Sequence[Sequence[float]], accelerations: Sequence[Sequence[float]],
                time_from_start: Sequence[float], start_stamp_ns: int = 0) -> bool:
        """A ``command`` goal (message fields as arrays; stamp 0 = start at once). Returns
        True if accepted; a refusal is counted, logged and changes nothing."""
        reason = self.machine.check_command() or _oversized(joint_names, positions)
        if reason:
            self._refuse(reason)
            return False
        try:
            request = CommandRequest(
                joint_names=list(joint_names), positions=[list(p) for p in positions],
                velocities=[list(v) for v in velocities],
                accelerations=[list(a) for a in accelerations],
                time_from_start=list(time_from_start),
                start_time=None if start_stamp_ns == 0 else self.time_of(start_stamp_ns))
            result = validate_command(request, self._trajectory, self._latest_t,
                                      self.config.validation, self._planner)
        except Exception as err:  # noqa: BLE001 - a command never takes the supervisor down
            self._refuse(f'invalid command: {err!r}')
            return False
        if not result.accepted:
            self._refuse(result.reason)
            return False
        self._goal_count += 1
        self._goal_id = f'goal-{self._goal_count}'
        # Pieces that ended a control period before now are never sampled again.
        period = self.config.validation.control_period
        self._trajectory = result.trajectory.trimmed(self._latest_t - period)
        self._motion_end = result.end_time
        self._log('info', f'{self._goal_id} accepted: {result.describe()}')
        self._after(self.machine.start_motion())
        self.status_changed = True
        return True

    def _answer(self, transition: Transition) -> Transition:
        self._after(transition)
        if not transition.accepted:
            self._refuse(transition.message)
        return transition

    def enable(self, on: bool) -> Transition:
        """``enable`` (SetBool): IDLE -> HOLDING at the latest position, or HOLDING -> IDLE."""
        if on:
            transition = self.machine.enable(self._position is not None)
            if transition.changed:
                self._hold_here()
        else:
            transition = self.machine.disable()
        return self._answer(transition)

    def stop(self) -> Transition:
        """``stop``: a jerk-limited stop from the current reference state, then HOLDING;
        aborts a commissioning run (hold where the lift is)."""
        if self.machine.state is LiftState.COMMISSIONING:
            self._end_commissioning('stop requested')
            return self._answer(Transition(True, 'commissioning stopped: holding',
                                           LiftState.COMMISSIONING, self.machine.state))
        transition = self.machine.stop()
        if self.machine.state is LiftState.MOVING:
            now = self._latest_t
            limits = self.config.validation.limits()
            try:
                stop = self._planner.plan_stop(self._trajectory.state_at(now), now, limits)
            except PlanningError as err:
                self._log('error', f'stop profile failed ({err}): holding here')
                stop = ReferenceTrajectory.hold(self._trajectory.state_at(now).position)
            period = self.config.validation.control_period
            self._trajectory = self._trajectory.spliced(now, stop).trimmed(now - period)
            self._motion_end = max(self._trajectory.end_time, now)
            self._log('info', f'stopping: at rest in {self._motion_end - now:.2f} s')
            self.status_changed = True
        return self._answer(transition)

    def estop(self) -> Transition:
        """``estop``: valves to zero at once, latched until reset."""
        transition = self.machine.estop()
        if transition.changed:
            self._commissioning = None
            self._log('error', 'ESTOP: valves to zero, latched until reset')
        return self._answer(transition)

    def reset(self) -> Transition:
        """``reset``: FAULT/ESTOP -> IDLE."""
        return self._answer(self.machine.reset())

    # --- status ----------------------------------------------------------------------------

    def status(self, extra: dict[str, str] | None = None) -> tuple[int, str, dict[str, str]]:
        """(level, message, key/values) of the ``status`` diagnostic. A refusal since the
        last call makes it WARN once; FAULT and ESTOP are ERROR."""
        state = self.machine.state
        if state is LiftState.FAULT:
            fault = self.machine.fault_reason
        elif state is LiftState.ESTOP:
            fault = 'emergency stop (latched until reset)'
        else:
            fault = ''
        if state in LATCHED_STATES:
            level, message = ERROR, f'{state}: {fault}'
        elif self._pending_refusal:
            level, message = WARN, f'{state}: {self._pending_refusal}'
        else:
            level, message = OK, str(state)
        self._pending_refusal = ''
        self.status_changed = False
        goal = self.goal
        values = {
            'state': str(state),
            'goal_id': self._goal_id,
            'tracking_error_left': _fmt(self._tracking_error[0]),
            'tracking_error_right': _fmt(self._tracking_error[1]),
            'sync_error': _fmt(self._sync_error),
            'fault': fault,
            'fault_stamp_ns': '' if self.fault_stamp_ns is None or not fault
            else str(self.fault_stamp_ns),
            'last_refusal': self._last_refusal,
            'refusals': str(self._refusals),
            'goal_left': _fmt(goal[0]),
            'goal_right': _fmt(goal[1]),
            'in_position': str(self.in_position).lower(),
            'refused_stamps': str(self.gate.refused_total),
        }
        extra = dict(extra or {})
        refused_messages = int(extra.get('refused_messages', 0) or 0)
        values['refusals'] = str(self._refusals + refused_messages)
        values.update(extra)
        return level, message, values


# The lift_manager node's parameters (names as SupervisorConfig and ValidationConfig fields).
PARAMETERS = (
    Param('stroke', 1.2, 'cylinder stroke; positions are in [0, stroke]', 'm', 0.01, 10.0),
    Param('soft_margin', 0.002, 'commanded positions keep this far from both end stops', 'm',
          0.0, 0.1),
    Param('speed_limit', 0.1, 'fastest allowed reference speed of either cylinder; faster '
          'commands are refused', 'm/s', 1e-4, 1.0),
    Param('default_speed', 0.007, 'speed of a single-point command with time_from_start 0, '
          '<= speed_limit', 'm/s', 1e-4, 1.0),
    Param('max_acceleration', 0.05, 'reference acceleration limit per cylinder', 'm/s^2',
          1e-4, 10.0),
    Param('max_jerk', 0.5, 'reference jerk limit per cylinder', 'm/s^3', 1e-3, 100.0),
    Param('control_period', 0.01, 'control period; a command stamped more than one period in '
          'the past starts at once', 's', 1e-4, 1.0),
    Param('max_goal_skew', 0.01, 'largest |left - right| allowed in a commanded point', 'm',
          0.0, 0.1),
    Param('max_start_delay', 3600.0, 'a command starting further in the future is refused as '
          'a stamp from the wrong clock', 's', 1.0, 1e6),
    Param('in_position_tolerance', 0.0005, 'in_position: both |y - goal| within this', 'm',
          1e-6, 0.1),
    Param('in_position_time', 0.2, 'in_position: tolerance held for at least this long', 's',
          0.0, 60.0),
    Param('sync_fault_limit', 0.01, 'FAULT when |y_left - y_right| exceeds this while '
          'enabled', 'm', 1e-4, 0.2),
    Param('tracking_fault_limit', 0.03, 'FAULT when |r - y| of either cylinder exceeds this '
          'while enabled', 'm', 1e-4, 0.5),
    Param('measurement_timeout', 0.5, 'FAULT when no filtered measurement arrived for this '
          'long while enabled (node clock); a wall-clock watchdog only flags it', 's',
          0.01, 60.0, read_only=True),
    Param('status_period', 1.0, 'period of the periodic status on the node clock, at most '
          '1 s', 's', 0.01, 1.0, read_only=True),
    Param('commission_output', '', 'where commissioning writes its params overlay (YAML); '
          "'' = $ROS_HOME/segment_lift_commissioned.yaml"),
    Param('output_timeout_periods', 3, 'FAULT when this many filtered measurements in a row '
          'got no control_effort of a controller or no valve_command while enabled (a dead or '
          'stalled loop node; a measurement the plant missed does not count); 0 = off', '-',
          0, 1000, read_only=True),
    Param('enable_on_start', False, 'simulation convenience: enable (HOLDING) at the first '
          'measurement, so a lockstep run does not depend on when a service call lands; a '
          'machine keeps false and is enabled by its orchestrator', read_only=True),
) + GATE_PARAMETERS
