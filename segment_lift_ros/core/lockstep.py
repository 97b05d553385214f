"""The plant node without ROS: how it keeps time (lockstep protocol, real-time slots) and the
simulated machine it steps.

:class:`LockstepPacer` is the plant's side of docs/contract.md §6.1: step 0 waits for its
start conditions; step k (stamp t_k = k·T, integer ns) is integrated to k+1 only on the
valve command stamped t_k and once its motion authority is known; each pace observer (the
recorder, the identifier) may lag ``pace_lag`` steps; a script runner (the orchestrator)
grants a lease L and step k goes out only while t_(k-1) < L, so the plant holds after the
step its next action is due after; a measurement whose command is ``resend_timeout`` late is
resent; with ``end_time`` > 0 stepping stops there.

:class:`RealtimePacer` is the plant's clock in real time (§6.2): slot k lies at
t_0 + k·T on the steady clock of the plant's timer (t_0 the timer's start). A tick at time t
stands for the newest slot k = ⌊(t − t_0)/T⌋; the plant integrates one period per slot
elapsed since the last tick and stamps the measurement with the slot time, not with the
time the tick ran. So a late tick does not shift the stamp grid (a measurement stamped late
would make the next on-time one look early to the stamp gate, and its command would be
lost), and a slot without a measurement of its own is counted as a missed period. A tick
more than ``late_fraction`` of a period after its slot is a late step.

:class:`SimulatedLift` is the machine (``core.hydraulics``, ``core.sensor``) with its actuator
guard (``core.stages.actuator``), built from the node's flat parameter values
(:data:`PLANT_PARAMETERS`).

No rclpy import; numbers in, numbers out.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..names import (IDENTIFIER_PROGRESS, ORCHESTRATOR_PROGRESS, PLANT_DISPLACEMENT,
                     RECORDER_PROGRESS, REFERENCE, SRV_PLANT_START)
from ..parameters import Param
from .hydraulics import Disturbances, DualCylinderPlant, PlantParams, PlantState, parameter_rows
from .sensor import DisplacementSensor, SensorParams
from .stages.actuator import ActuatorGuard

# The plant node's timing parameters (the pacers' settings; 'mode' picks the pacer).
PACING_PARAMETERS = (
    Param('mode', 'lockstep', "timing: 'lockstep' (owns /clock) or 'realtime'", read_only=True),
    Param('period', 0.01, 'control and measurement period', 's', 1e-4, 1.0, True),
    Param('start_paused', False, f'lockstep: step 0 waits for {SRV_PLANT_START}, so '
          'an orchestrator that joins late still sees the run from t = 0', read_only=True),
    Param('start_subscribers', 1, f'lockstep: {PLANT_DISPLACEMENT} subscribers '
          'needed before step 0 (2 when a recorder must see t = 0)', '-', 1, 100, True),
    Param('pace_topic', '', 'lockstep: std_msgs/Header stamps of an observer (e.g. '
          f'{RECORDER_PROGRESS}); step k waits for its acknowledgement of step '
          "k - pace_lag, step 0 for its first message ('' = off)", read_only=True),
    Param('extra_pace_topics', [''], 'lockstep: more pace observers (e.g. '
          f'{IDENTIFIER_PROGRESS}), each waited for as pace_topic is; step k waits for the '
          "slowest ('' entries are ignored)", read_only=True),
    Param('pace_lag', 20, 'lockstep: steps a pace observer may lag', '-', 1, 10000),
    Param('script_pace_topic', '', 'lockstep: std_msgs/Header lease of a script runner (e.g. '
          f'{ORCHESTRATOR_PROGRESS}): stamp = the sim time of its next action; step k goes out '
          'only while t_(k-1) < stamp (the plant holds after the step the action is due '
          "after, with /clock already at t_k), step 0 waits for its first message ('' = off)",
          read_only=True),
    Param('resend_timeout', 0.3, 'lockstep: resend the measurement when its valve command is '
          'this late (wall time)', 's', 0.05, 60.0),
    Param('end_time', 0.0, 'lockstep: stop stepping at this sim time (0 = never)', 's', 0.0, 1e9),
    Param('command_timeout', 0.1, 'realtime: close the valves when the last command, or the '
          'last reference granting motion authority, is older than this', 's', 0.001, 10.0),
    Param('status_period', 1.0, 'realtime: period of plant/status (latched; steady clock, '
          'phased after a step)', 's', 0.1, 60.0, True),
)
# The machine is fixed at start; faults and disturbances are injected live during a run.
SECTIONS = (('hydraulics', PlantParams, True), ('disturbance', Disturbances, False),
            ('sensor', SensorParams, True))
PLANT_PARAMETERS = PACING_PARAMETERS + (
    Param('seed', 0, 'random seed of the sensor model', '-', 0, 2**31 - 1, True),
    Param('initial_position', [0.0, 0.0], 'positions at start, [left, right]', 'm',
          read_only=True),
    Param('require_authority', True, 'follow the lift manager\'s motion authority on '
          f'{REFERENCE} (no valve current without it); false only for a plant driven '
          'without a lift manager (tests)', read_only=True),
) + tuple(Param(*row, read_only=fixed) for prefix, cls, fixed in SECTIONS
          for row in parameter_rows(prefix, cls))
LIVE = ('resend_timeout', 'end_time', 'pace_lag', 'command_timeout')
LATE_FRACTION = 0.25


MODES = ('lockstep', 'realtime')


def pace_topics(values: dict) -> list[str]:
    """The pace observers' topics of the plant's parameter ``values``: ``pace_topic`` and
    then ``extra_pace_topics`` (empty names dropped, each topic once)."""
    topics = [values.get('pace_topic', '')] + list(values.get('extra_pace_topics', None) or [])
    return list(dict.fromkeys(t for t in topics if t))


def plant_mode(values: dict) -> str:
    """The plant's ``mode`` parameter, ValueError unless one of MODES."""
    if values['mode'] not in MODES:
        raise ValueError(f"mode must be lockstep or realtime, got {values['mode']!r}")
    return values['mode']


def _section(values: dict, prefix: str) -> dict:
    return {k[len(prefix) + 1:]: v for k, v in values.items() if k.startswith(prefix + '.')}


class SimulatedLift:
    """Physics, sensor and actuator guard of the plant node, from its parameter values."""

    def __init__(self, values: dict) -> None:
        self.plant = DualCylinderPlant(PlantParams.from_dict(_section(values, 'hydraulics')),
                                       Disturbances.from_dict(_section(values, 'disturbance')))
        self.plant.reset(np.asarray(values['initial_position'], dtype=float))
        self.sensor = DisplacementSensor(SensorParams.from_dict(_section(values, 'sensor')),
                                         seed=values['seed'])
        self.guard = ActuatorGuard(rated=self.plant.params.rated_current,
                                   command_timeout=values['command_timeout'],
                                   require_authority=values['require_authority'])
        self.kernel_load_s = self.plant.load_kernel()     # before the first step, not in it

    def disturbances_with(self, values: dict) -> Disturbances:
        """The disturbances with the flat ``disturbance.*`` ``values`` changed (ValueError for
        a value the model refuses)."""
        return Disturbances.from_dict({name: values.get(f'disturbance.{name}', value) for
                                       name, value in vars(self.plant.disturbances).items()})

    def apply_live(self, values: dict, pacer: 'LockstepPacer | None') -> None:
        """Parameter ``values`` set live, from the next step: ``disturbance.*``, the command
        timeout (s) and, for a lockstep ``pacer``, its LIVE timing (an end_time moved ahead
        resumes a finished run)."""
        if any(name.startswith('disturbance.') for name in values):
            self.plant.set_disturbances(self.disturbances_with(values))
        for name, value in values.items():
            if name == 'command_timeout':
                self.guard.command_timeout = value
            elif name in LIVE and pacer is not None:
                setattr(pacer, name, value)
                pacer.finished &= name != 'end_time'

    def command(self, names: list, efforts: list, stamp_ns: int, now: float | None,
                ) -> tuple[np.ndarray | None, str]:
        """The valve current (A) of a command through the actuator guard, (None, reason)
        when it refuses; ``now`` (s, monotonic) in real time: an accepted command is held
        from then on, None in lockstep."""
        current, reason = self.guard.check_command(names, efforts, stamp_ns, now)
        if current is not None and now is not None:
            self.guard.accept(stamp_ns, current, now)
        return current, reason

    def integrate(self, current: np.ndarray, period: float, steps: int = 1) -> None:
        """``steps`` periods (s) with the valve ``current`` (A) held."""
        for _ in range(steps):
            self.plant.advance(current, period)      # no snapshot: the step reads its own

    def read(self, stamp_ns: int, state: PlantState | None = None) -> np.ndarray:
        """The sensor reading (m) at ``stamp_ns`` of ``state`` (default: the plant's now)."""
        state = self.plant.state if state is None else state
        return self.sensor.read(stamp_ns * 1e-9, state.position)

    def pressures(self, state: PlantState | None = None) -> list[float]:
        """Cap and rod pressure of each cylinder (Pa), ``names.PRESSURE_JOINTS`` order, of
        ``state`` (default: the plant's now)."""
        state = self.plant.state if state is None else state
        return [state.p_cap[0], state.p_rod[0], state.p_cap[1], state.p_rod[1]]


class LockstepPacer:
    """The lockstep plant's step protocol (module docstring); the node does the messaging.

    ``stamp_ns`` is the stamp t_k of the step the plant stands at. The node asks
    :meth:`may_start` on its watchdog, hands each valve command to :meth:`command`, asks
    :meth:`advance` for the current of step k → k+1, calls :meth:`stepped` after integrating,
    :meth:`acknowledge` with each pace observer stamp and :meth:`grant` with each lease of
    the script runner.
    """

    def __init__(self, period: float, *, start_paused: bool = False, paced: bool = False,
                 pace_lag: int = 20, script_paced: bool = False, resend_timeout: float = 0.3,
                 end_time: float = 0.0, observers: int | None = None) -> None:
        self.period, self.period_ns = period, int(round(period * 1e9))    # s, ns
        # pace observers: ``observers`` of them, else one when ``paced``
        count = int(paced) if observers is None else int(observers)
        self.paced, self.pace_lag = count > 0, pace_lag
        self._acks = [-1] * count         # newest stamp (ns) of each observer; -1 = none yet
        self.script_paced = script_paced
        self.lease = -1                   # newest script runner lease (ns); -1 = none yet
        self.resend_timeout, self.end_time = resend_timeout, end_time
        self.step_index = 0
        self.started = self.finished = self.held = False
        self.released = not start_paused
        self.last_send = 0.0              # wall time (s) the step's measurement went out
        self._pending: tuple[int, np.ndarray] | None = None

    def release(self) -> str:
        """The start service: release a paused start; what it did."""
        answer = 'already running' if self.released else 'simulation released'
        self.released = True
        return answer

    @classmethod
    def from_values(cls, values: dict) -> 'LockstepPacer':
        """From the plant's parameter values (:data:`PACING_PARAMETERS`)."""
        return cls(values['period'], start_paused=values['start_paused'],
                   observers=len(pace_topics(values)), pace_lag=values['pace_lag'],
                   script_paced=bool(values['script_pace_topic']),
                   resend_timeout=values['resend_timeout'], end_time=values['end_time'])

    @property
    def stamp_ns(self) -> int:
        return self.step_index * self.period_ns

    @property
    def acknowledged(self) -> int:
        """The slowest pace observer's newest stamp (ns); -1 while one has sent none."""
        return min(self._acks) if self._acks else -1

    @staticmethod
    def matched(measurement_subscribers: int, truth_subscribers: int, command_publishers: int,
                start_subscribers: int) -> bool:
        """The plant's start condition: ``start_subscribers`` on the measurement, one fewer
        on the ground truth (a recorder's, when one is awaited) and a valve command publisher."""
        return (measurement_subscribers >= start_subscribers
                and truth_subscribers >= start_subscribers - 1 and command_publishers > 0)

    def may_start(self, conditions_met: bool) -> bool:
        """True once when step 0 may go out: released, the observer heard (when paced) and
        the node's ``conditions_met`` (subscribers and publishers matched)."""
        if self.started or not (self.released and conditions_met):
            return False
        if (self.paced and self.acknowledged < 0) or (self.script_paced and self.lease < 0):
            return False
        self.started = True
        return True

    def resend_due(self, now: float) -> bool:
        """The step's measurement is due again: its command is ``resend_timeout`` late."""
        return (self.started and not self.finished and not self.held
                and now - self.last_send > self.resend_timeout)

    def command(self, stamp_ns: int, current: np.ndarray) -> bool:
        """A checked valve command; True if it answers the current step (kept until its
        authority is known), False for a stale or early one (ignored)."""
        if not self.started or stamp_ns != self.stamp_ns:
            return False
        self._pending = (stamp_ns, current)
        return True

    def advance(self, authorised: Callable[[int], bool | None]) -> np.ndarray | None:
        """The current (A) of step k → k+1 once its command is in and ``authorised(t_k)`` is
        known (0 A without authority); None while waiting or at ``end_time`` (then
        :attr:`finished`)."""
        if self._pending is None:
            return None
        stamp_ns, current = self._pending
        granted = authorised(stamp_ns)
        if granted is None:
            return None                               # the reference of step k is not in yet
        self._pending = None
        if self.end_time > 0 and (self.step_index + 1) * self.period > self.end_time + 1e-9:
            self.finished = True
            return None
        return current if granted else np.zeros(2)

    def step_lift(self, lift: SimulatedLift) -> tuple[bool, bool]:
        """Integrate step k of ``lift`` once its command and motion authority are in:
        (publish the new step now, the run ended at this call)."""
        was_finished = self.finished
        current = self.advance(lift.guard.authorised)
        if current is None:
            return False, self.finished and not was_finished
        lift.integrate(current, self.period)
        return self.stepped(), False

    def stepped(self) -> bool:
        """Integrated to k+1; True if its measurement may go out now (else it is held until
        the pace observer catches up)."""
        self.step_index += 1
        self.held = self._paced_out()
        return not self.held

    def acknowledge(self, stamp_ns: int, observer: int = 0, ready: bool = False) -> bool:
        """A stamp of pace observer ``observer`` (0, 1, ...: the order of
        :func:`pace_topics`); ``ready``: its first message (``names.PROGRESS_READY``), which
        once the run has started acknowledges the step the plant stands at, so a restarted
        observer joins at the present instead of holding the plant at its stamp 0. True if
        it releases a held step (publish it now)."""
        if ready and self.started:
            stamp_ns = max(stamp_ns, self.stamp_ns)
        self._acks[observer] = max(self._acks[observer], stamp_ns)
        return self._release()

    def grant(self, lease_ns: int) -> bool:
        """A script runner's lease (ns); True if it releases a held step (publish it now)."""
        self.lease = max(self.lease, lease_ns)
        return self._release()

    @property
    def script_held(self) -> bool:
        """The step is held for the script runner: it has not yet acted after step k − 1."""
        return (self.script_paced and self.step_index > 0
                and (self.step_index - 1) * self.period_ns >= self.lease)

    def _release(self) -> bool:
        if self.held and not self._paced_out():
            self.held = False
            return True
        return False

    def _paced_out(self) -> bool:
        return ((self.paced and self.acknowledged
                 < (self.step_index - self.pace_lag) * self.period_ns) or self.script_held)


@dataclass(frozen=True)
class Tick:
    """What one timer tick stands for: ``steps`` periods to integrate (0: no new slot),
    the ``slot`` index k, its time t_0 + k·T (ns, the pacer's clock) and the tick's lateness
    after it (ns)."""

    steps: int
    slot: int
    slot_ns: int
    lateness_ns: int


class RealtimePacer:
    """Slot clock and late-step counts of a real-time plant (module docstring).

    ``clock`` (ns) must be the clock of the timer that calls :meth:`tick` (steady);
    :meth:`start` anchors t_0 just before that timer is created, so each tick lands in the
    slot it was due for unless it is a period or more late.
    """

    def __init__(self, period_ns: int, clock: Callable[[], int] = time.monotonic_ns,
                 late_fraction: float = LATE_FRACTION) -> None:
        self.period_ns = int(period_ns)
        self.clock = clock
        self.late_ns = int(late_fraction * self.period_ns)
        self.t0_ns: int | None = None
        self.slot = 0                      # newest slot integrated to
        self.ticks = 0
        self.late_steps = 0                # ticks more than late_fraction after their slot
        self.missed_periods = 0            # slots integrated without their own measurement
        self.idle_ticks = 0                # ticks that found no new slot
        self.max_lateness_ns = 0

    def start(self) -> None:
        self.t0_ns = self.clock()

    def _anchor(self, now: int) -> int:
        """t_0 (ns); without :meth:`start`, ``now`` is taken as the first slot."""
        if self.t0_ns is None:
            self.t0_ns = now - self.period_ns
        return self.t0_ns

    def next_slot_ns(self) -> int:
        """The time (ns, ``clock``) of the first slot not integrated yet: when the next
        :meth:`tick` has a step to do."""
        return self._anchor(self.clock()) + (self.slot + 1) * self.period_ns

    def upcoming_slot_ns(self) -> int:
        """The time (ns, ``clock``) of the first slot after now, integrated or not: where a
        timer that ran none of the slots since the last tick must be re-armed to tick on
        the grid (:meth:`next_slot_ns` is in the past when slots were missed)."""
        now = self.clock()
        t0 = self._anchor(now)
        return t0 + ((now - t0) // self.period_ns + 1) * self.period_ns

    def tick(self) -> Tick:
        now = self.clock()
        self._anchor(now)
        slot = (now - self.t0_ns) // self.period_ns
        slot_ns = self.t0_ns + slot * self.period_ns
        lateness = now - slot_ns
        steps = slot - self.slot
        self.ticks += 1
        if steps <= 0:
            self.idle_ticks += 1
            return Tick(0, self.slot, self.t0_ns + self.slot * self.period_ns, lateness)
        self.slot = slot
        self.missed_periods += steps - 1
        if lateness > self.late_ns:
            self.late_steps += 1
        self.max_lateness_ns = max(self.max_lateness_ns, lateness)
        return Tick(steps, slot, slot_ns, lateness)

    def status(self) -> tuple[int, str, dict[str, str]]:
        """``plant/status``: level 1 (WARN) after a late step or missed period, else 0;
        the message counting both; :meth:`summary`."""
        level = 1 if self.late_steps or self.missed_periods else 0
        return (level, f'{self.late_steps} late steps, {self.missed_periods} missed periods',
                self.summary())

    def summary(self) -> dict[str, str]:
        """``plant/status`` key/values: slot, ticks, late_steps, missed_periods, idle_ticks,
        max_lateness_ms, period_ms."""
        return {'period_ms': f'{self.period_ns * 1e-6:.3f}', 'slot': str(self.slot),
                'ticks': str(self.ticks), 'late_steps': str(self.late_steps),
                'missed_periods': str(self.missed_periods), 'idle_ticks': str(self.idle_ticks),
                'max_lateness_ms': f'{self.max_lateness_ns * 1e-6:.3f}'}
