"""``lift_manager``: the orchestrator-facing side of the lift (DESIGN §2, §3).

Thin adapter around :mod:`core.command_validation`, :mod:`core.trajectory` and
:mod:`core.lift_state`:

* every ``filtered/displacement`` message produces exactly one ``reference`` with the same
  header stamp, sampled at that stamp (disabled reference — no points — in IDLE, FAULT and
  ESTOP; the hold position in HOLDING; the trajectory in MOVING), plus one ``state``;
* ``command`` is validated and planned (jerk-limited, both cylinders together); a refusal is
  logged once, reported on ``status`` (WARN) and changes nothing;
* services ``enable`` (SetBool), ``stop``, ``estop``, ``reset`` (Trigger) drive the state
  machine; ``estop`` publishes a disabled reference at once (latest measurement stamp);
* interlocks (FAULT, latched): synchronisation error, tracking error, stale measurement
  (node clock: sim or wall), position outside the stroke; a wall-clock watchdog only flags a
  stalled loop (in lockstep the loop may legitimately pause);
* ``status`` (DiagnosticArray, latched) on every change, every refusal and every
  ``status_period``; ``in_position`` (Bool, latched) on change.

Time base of the planner: seconds since the first measurement stamp.
"""
from __future__ import annotations

import math
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from std_srvs.srv import SetBool, Trigger
from trajectory_msgs.msg import JointTrajectory

from .. import contract
from ..core.command_validation import CommandRequest, ValidationConfig, validate_command
from ..core.lift_state import LATCHED_STATES, LiftState, LiftStateMachine, Transition
from ..core.trajectory import PlanningError, ReferenceTrajectory, TrajectoryPlanner
from . import _runtime

NODE_NAME = 'lift_manager'
HARDWARE_ID = 'segment_lift'
# A measured position this far outside [0, stroke] (m) is a sensor or plant fault.
POSITION_SLACK = 0.005
SIDES = contract.SIDES

# (name, default, description with unit, low, high)
PARAMETERS = (
    ('stroke', 1.2, 'cylinder stroke (m); positions are in [0, stroke]', 0.01, 10.0),
    ('soft_margin', 0.002, 'commanded positions keep this far from both end stops (m)',
     0.0, 0.1),
    ('speed_limit', 0.1, 'fastest allowed reference speed of either cylinder (m/s); '
     'faster commands are refused', 1e-4, 1.0),
    ('default_speed', 0.007, 'speed of a single-point command with time_from_start 0 (m/s), '
     '<= speed_limit', 1e-4, 1.0),
    ('max_acceleration', 0.05, 'reference acceleration limit per cylinder (m/s^2)',
     1e-4, 10.0),
    ('max_jerk', 0.5, 'reference jerk limit per cylinder (m/s^3)', 1e-3, 100.0),
    ('control_period', 0.01, 'control period (s); a command stamped more than one period '
     'in the past starts at once', 1e-4, 1.0),
    ('max_goal_skew', 0.01, 'largest |left - right| allowed in a commanded point (m)',
     0.0, 0.1),
    ('max_start_delay', 3600.0, 'a command starting further in the future is refused as a '
     'stamp from the wrong clock (s)', 1.0, 1e6),
    ('in_position_tolerance', 0.0005, 'in_position: both |y - goal| within this (m)',
     1e-6, 0.1),
    ('in_position_time', 0.2, 'in_position: tolerance held for at least this long (s)',
     0.0, 60.0),
    ('sync_fault_limit', 0.01, 'FAULT when |y_left - y_right| exceeds this while enabled (m)',
     1e-4, 0.2),
    ('tracking_fault_limit', 0.03, 'FAULT when |r - y| of either cylinder exceeds this while '
     'enabled (m)', 1e-4, 0.5),
    ('measurement_timeout', 0.5, 'FAULT when no filtered measurement arrived for this long '
     'while enabled, node clock (s); a wall-clock watchdog only flags it', 0.01, 60.0),
)
STATUS_PERIOD = ('status_period', 1.0, 'period of the periodic status on the node clock (s), '
                 'at most 1 s; read-only', 0.01, 1.0)
CONFIG_KEYS = ('stroke', 'soft_margin', 'speed_limit', 'default_speed', 'max_acceleration',
               'max_jerk', 'control_period', 'max_goal_skew', 'max_start_delay')


def _fmt(value: float) -> str:
    return 'nan' if not math.isfinite(value) else f'{value:.6f}'


class LiftManagerNode(Node):
    """State machine, command validation, reference generation, interlocks and status."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        self._p = _runtime.declare_many(self, PARAMETERS)
        self._p['status_period'] = _runtime.declare(self, *STATUS_PERIOD, read_only=True)
        self._enable_on_start = _runtime.declare(
            self, 'enable_on_start', False, 'simulation convenience: enable (HOLDING) at the '
            'first measurement, so a lockstep run does not depend on when a service call '
            'lands; a machine keeps false and is enabled by its orchestrator', read_only=True)
        self._config = ValidationConfig(**{k: self._p[k] for k in CONFIG_KEYS})
        self._planner = TrajectoryPlanner(self._config.limits())
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self._machine = LiftStateMachine()
        self._trajectory: ReferenceTrajectory | None = None
        self._motion_end = -math.inf       # s, planner time base
        self._epoch_ns: int | None = None  # first measurement stamp
        self._latest_stamp_ns: int | None = None
        self._latest_t = 0.0
        self._position: np.ndarray | None = None
        self._rx_node_ns: int | None = None   # node clock when the latest measurement came
        self._rx_wall: float | None = None    # monotonic wall time of the same
        self._wall_stalled = False
        self._goal_count = 0
        self._goal_id = ''
        self._tracking_error = np.full(2, np.nan)
        self._sync_error = math.nan
        self._refusals = 0
        self._last_refusal = ''
        self._in_position = False
        self._in_tolerance_since_ns: int | None = None
        self._logged: dict[str, str] = {}
        self._defer_status = False
        self._status_dirty = False

        self._reference_pub = self.create_publisher(JointTrajectory, contract.REFERENCE,
                                                    contract.LOOP_QOS)
        self._state_pub = self.create_publisher(JointState, contract.STATE, contract.LOOP_QOS)
        self._status_pub = self.create_publisher(DiagnosticArray, contract.STATUS,
                                                 contract.LATCHED_QOS)
        self._in_position_pub = self.create_publisher(Bool, contract.IN_POSITION,
                                                      contract.LATCHED_QOS)
        self.create_subscription(JointState, contract.FILTERED_DISPLACEMENT,
                                 self._on_measurement, contract.LOOP_QOS)
        self.create_subscription(JointTrajectory, contract.COMMAND, self._on_command,
                                 contract.LOOP_QOS)
        self.create_service(SetBool, contract.SRV_ENABLE, self._on_enable)
        self.create_service(Trigger, contract.SRV_STOP, self._on_stop)
        self.create_service(Trigger, contract.SRV_ESTOP, self._on_estop)
        self.create_service(Trigger, contract.SRV_RESET, self._on_reset)

        check_period = min(0.1, self._p['measurement_timeout'] / 5.0)
        self.create_timer(self._p['status_period'], self._publish_status)
        self.create_timer(check_period, self._check_measurement_age)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(check_period, self._check_wall_watchdog, clock=self._steady)

        self._in_position_pub.publish(Bool(data=False))
        self._publish_status()
        self.get_logger().info('lift_manager ready: IDLE')

    # --- properties for tests and tools -------------------------------------------------

    @property
    def state(self) -> LiftState:
        return self._machine.state

    @property
    def config(self) -> ValidationConfig:
        return self._config

    # --- helpers ------------------------------------------------------------------------

    def _time(self, stamp_ns: int) -> float:
        """Planner time (s) of a stamp: seconds since the first measurement stamp."""
        return (stamp_ns - (self._epoch_ns or 0)) * 1e-9

    def _log_once(self, key: str, text: str, level: str = 'warn') -> None:
        """Log ``text`` unless it is what was last logged under ``key``."""
        if self._logged.get(key) == text:
            return
        self._logged[key] = text
        getattr(self.get_logger(), level)(text)

    def _publish_disabled(self, stamp_ns: int) -> None:
        self._reference_pub.publish(contract.make_disabled_reference(stamp_ns))

    def _set_in_position(self, value: bool) -> None:
        if value != self._in_position:
            self._in_position = value
            self._in_position_pub.publish(Bool(data=value))

    def _after_transition(self, transition: Transition, force_status: bool = False) -> None:
        if transition.changed:
            self.get_logger().info(f'{transition.previous} -> {transition.state}: '
                                   f'{transition.message}')
            self._in_tolerance_since_ns = None
            if transition.state is not LiftState.HOLDING:
                self._set_in_position(False)
        if transition.changed or force_status:
            self._publish_status()

    def _refuse(self, reason: str) -> None:
        """A refused command or request: log, count, WARN status. Changes nothing else."""
        self._refusals += 1
        self._last_refusal = reason
        self.get_logger().warn(f'refused: {reason}')
        self._publish_status(refusal=reason)

    def _enter_fault(self, reason: str, publish_now: bool) -> None:
        transition = self._machine.fault(reason)
        if not transition.changed:
            return
        self.get_logger().error(f'FAULT: {reason}')
        if publish_now and self._latest_stamp_ns is not None:
            self._publish_disabled(self._latest_stamp_ns)
        self._after_transition(transition)

    def _hold_here(self) -> None:
        self._trajectory = ReferenceTrajectory.hold(self._position)
        self._motion_end = -math.inf

    # --- measurement: the loop ------------------------------------------------------------

    def _on_measurement(self, msg: JointState) -> None:
        stamp_ns = contract.stamp_to_ns(msg.header.stamp)
        try:
            sample = contract.read_joint_state(msg)
        except contract.ContractError as err:
            self._publish_disabled(stamp_ns)
            reason = f'bad filtered measurement: {err}'
            if self._machine.enabled:
                self._enter_fault(reason, publish_now=False)
            else:
                self._log_once('measurement', reason)
            return
        # Status changes found in the loop go out after the reference (latency first).
        self._defer_status = True
        try:
            self._step(stamp_ns, sample)
        except Exception as err:  # noqa: BLE001 - never die in the loop; fail safe
            self._publish_disabled(stamp_ns)
            self._enter_fault(f'internal error: {err!r}', publish_now=False)
        finally:
            self._defer_status = False
            if self._status_dirty:
                self._publish_status()

    def _step(self, stamp_ns: int, sample: contract.JointSample) -> None:
        if self._epoch_ns is None:
            self._epoch_ns = stamp_ns
        if self._latest_stamp_ns is not None and stamp_ns < self._latest_stamp_ns:
            self._log_once('stamp', f'measurement stamp went backwards '
                           f'({self._latest_stamp_ns} -> {stamp_ns} ns)')
        t = self._time(stamp_ns)
        y = sample.position
        v = sample.velocity if sample.velocity is not None else np.zeros(2)
        self._latest_stamp_ns, self._latest_t, self._position = stamp_ns, t, y
        self._rx_node_ns = self.get_clock().now().nanoseconds
        self._rx_wall = time.monotonic()
        if self._wall_stalled:
            self._wall_stalled = False
            self.get_logger().info('filtered measurements flow again (wall clock)')
            self._publish_status()
        self._sync_error = float(y[0] - y[1])
        if self._enable_on_start:
            self._enable_on_start = False
            if self._machine.state is LiftState.IDLE:
                self._after_transition(self._machine.enable(True))
                self._hold_here()

        fault = self._position_fault(y)
        reference = None
        if self._machine.enabled:
            if self._machine.state is LiftState.MOVING and t >= self._motion_end:
                self._trajectory = ReferenceTrajectory.hold(self._trajectory.final_position)
                self._after_transition(self._machine.motion_done())
            reference = self._trajectory.sample(t)
            self._tracking_error = reference[0] - y
            fault = fault or self._sync_fault() or self._tracking_fault()
        else:
            self._tracking_error = np.full(2, np.nan)
        if fault and self._machine.state not in LATCHED_STATES:
            self._enter_fault(fault, publish_now=False)
        if reference is not None and self._machine.enabled:
            self._reference_pub.publish(contract.make_reference(stamp_ns, *reference))
        else:
            self._publish_disabled(stamp_ns)
        self._state_pub.publish(contract.make_joint_state(stamp_ns, position=y, velocity=v))
        self._update_in_position(stamp_ns, y)

    def _position_fault(self, y: np.ndarray) -> str:
        low, high = -POSITION_SLACK, self._p['stroke'] + POSITION_SLACK
        for side, value in zip(SIDES, y):
            if value < low or value > high:
                return (f'{side} position {value:.4f} m outside [{low:.3f}, {high:.3f}] m '
                        '(sensor or plant fault)')
        return ''

    def _sync_fault(self) -> str:
        limit = self._p['sync_fault_limit']
        if abs(self._sync_error) > limit:
            return (f'cylinders {abs(self._sync_error) * 1e3:.1f} mm apart, more than '
                    f'sync_fault_limit {limit * 1e3:.1f} mm')
        return ''

    def _tracking_fault(self) -> str:
        limit = self._p['tracking_fault_limit']
        for side, error in zip(SIDES, self._tracking_error):
            if abs(error) > limit:
                return (f'{side} tracking error {error * 1e3:.1f} mm beyond '
                        f'tracking_fault_limit {limit * 1e3:.1f} mm')
        return ''

    def _update_in_position(self, stamp_ns: int, y: np.ndarray) -> None:
        inside = False
        if self._machine.state is LiftState.HOLDING:
            error = float(np.max(np.abs(y - self._trajectory.final_position)))
            if error <= self._p['in_position_tolerance']:
                since = self._in_tolerance_since_ns
                if since is None or stamp_ns < since:
                    since = self._in_tolerance_since_ns = stamp_ns
                inside = stamp_ns - since >= contract.sec_to_ns(self._p['in_position_time'])
            else:
                self._in_tolerance_since_ns = None
        else:
            self._in_tolerance_since_ns = None
        if inside != self._in_position:
            self._set_in_position(inside)
            self._publish_status()

    # --- timers ---------------------------------------------------------------------------

    def _check_measurement_age(self) -> None:
        """Node-clock interlock: stale filtered measurement while enabled -> FAULT."""
        if not self._machine.enabled or self._rx_node_ns is None:
            return
        age = (self.get_clock().now().nanoseconds - self._rx_node_ns) * 1e-9
        if age > self._p['measurement_timeout']:
            self._enter_fault(f'no filtered measurement for {age:.2f} s (measurement_timeout '
                              f'{self._p["measurement_timeout"]:.2f} s)', publish_now=True)

    def _check_wall_watchdog(self) -> None:
        """Wall-clock watchdog: only flags a stalled loop (lockstep may pause)."""
        if not self._machine.enabled or self._rx_wall is None or self._wall_stalled:
            return
        age = time.monotonic() - self._rx_wall
        if age > self._p['measurement_timeout']:
            self._wall_stalled = True
            self.get_logger().warn(f'no filtered measurement for {age:.2f} s of wall time '
                                   '(flag only; the node-clock interlock decides)')
            self._publish_status()

    # --- command --------------------------------------------------------------------------

    def _on_command(self, msg: JointTrajectory) -> None:
        reason = self._machine.check_command()
        if reason:
            self._refuse(reason)
            return
        try:
            stamp_ns = contract.stamp_to_ns(msg.header.stamp)
            request = CommandRequest(
                joint_names=list(msg.joint_names),
                positions=[list(p.positions) for p in msg.points],
                velocities=[list(p.velocities) for p in msg.points],
                accelerations=[list(p.accelerations) for p in msg.points],
                time_from_start=[contract.duration_to_sec(p.time_from_start)
                                 for p in msg.points],
                start_time=None if stamp_ns == 0 else self._time(stamp_ns))
            result = validate_command(request, self._trajectory, self._latest_t, self._config,
                                      self._planner)
        except Exception as err:  # noqa: BLE001 - a command must never crash the node
            self._refuse(f'invalid command: {err!r}')
            return
        if not result.accepted:
            self._refuse(result.reason)
            return
        self._goal_count += 1
        self._goal_id = f'goal-{self._goal_count}'
        # Pieces that ended a control period before now are never sampled again.
        self._trajectory = result.trajectory.trimmed(self._latest_t - self._p['control_period'])
        self._motion_end = result.end_time
        self.get_logger().info(f'{self._goal_id} accepted: {result.describe()}')
        self._after_transition(self._machine.start_motion(), force_status=True)

    # --- services -------------------------------------------------------------------------

    def _respond(self, response, transition: Transition):
        response.success = transition.accepted
        response.message = transition.message
        if not transition.accepted:
            self._refuse(transition.message)
        return response

    def _on_enable(self, request: SetBool.Request, response: SetBool.Response):
        if request.data:
            transition = self._machine.enable(self._position is not None)
            if transition.changed:
                self._hold_here()
        else:
            transition = self._machine.disable()
        self._after_transition(transition)
        return self._respond(response, transition)

    def _on_stop(self, request: Trigger.Request, response: Trigger.Response):
        transition = self._machine.stop()
        if self._machine.state is LiftState.MOVING:
            now = self._latest_t
            try:
                stop = self._planner.plan_stop(self._trajectory.state_at(now), now,
                                               self._config.limits())
            except PlanningError as err:
                self.get_logger().error(f'stop profile failed ({err}): holding here')
                stop = ReferenceTrajectory.hold(self._trajectory.state_at(now).position)
            self._trajectory = self._trajectory.spliced(now, stop).trimmed(
                now - self._p['control_period'])
            self._motion_end = max(self._trajectory.end_time, now)
            self.get_logger().info(f'stopping: at rest in {self._motion_end - now:.2f} s')
            self._publish_status()
        return self._respond(response, transition)

    def _on_estop(self, request: Trigger.Request, response: Trigger.Response):
        transition = self._machine.estop()
        if transition.changed:
            if self._latest_stamp_ns is not None:
                self._publish_disabled(self._latest_stamp_ns)
            self.get_logger().error('ESTOP: valves to zero, latched until reset')
        self._after_transition(transition)
        return self._respond(response, transition)

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response):
        transition = self._machine.reset()
        self._after_transition(transition)
        return self._respond(response, transition)

    # --- parameters -----------------------------------------------------------------------

    def _on_set_parameters(self, parameters) -> SetParametersResult:
        values = dict(self._p)
        for parameter in parameters:
            if parameter.name in values:
                values[parameter.name] = parameter.value
        try:
            config = ValidationConfig(**{k: float(values[k]) for k in CONFIG_KEYS})
        except (TypeError, ValueError) as err:
            return SetParametersResult(successful=False, reason=str(err))
        self._p = values
        self._config = config
        self._planner = TrajectoryPlanner(config.limits())
        return SetParametersResult(successful=True)

    # --- status ---------------------------------------------------------------------------

    def _publish_status(self, refusal: str = '') -> None:
        if self._defer_status and not refusal:
            self._status_dirty = True
            return
        self._status_dirty = False
        state = self._machine.state
        if state is LiftState.FAULT:
            fault = self._machine.fault_reason
        elif state is LiftState.ESTOP:
            fault = 'emergency stop (latched until reset)'
        else:
            fault = ''
        status = DiagnosticStatus(name=NODE_NAME, hardware_id=HARDWARE_ID)
        if state in LATCHED_STATES:
            status.level = DiagnosticStatus.ERROR
            status.message = f'{state}: {fault}'
        elif refusal:
            status.level = DiagnosticStatus.WARN
            status.message = f'{state}: {refusal}'
        else:
            status.level = DiagnosticStatus.OK
            status.message = str(state)
        goal = (self._trajectory.final_position if self._trajectory is not None
                and self._machine.enabled else np.full(2, np.nan))
        values = {
            'state': str(state),
            'goal_id': self._goal_id,
            'tracking_error_left': _fmt(self._tracking_error[0]),
            'tracking_error_right': _fmt(self._tracking_error[1]),
            'sync_error': _fmt(self._sync_error),
            'fault': fault,
            'last_refusal': self._last_refusal,
            'refusals': str(self._refusals),
            'goal_left': _fmt(goal[0]),
            'goal_right': _fmt(goal[1]),
            'in_position': str(self._in_position).lower(),
            'measurement_stalled_wall': str(self._wall_stalled).lower(),
        }
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        array = DiagnosticArray()
        if self._latest_stamp_ns is not None:
            array.header.stamp = contract.ns_to_stamp(self._latest_stamp_ns)
        else:
            array.header.stamp = self.get_clock().now().to_msg()
        array.status = [status]
        self._status_pub.publish(array)


def main(args=None) -> int:
    return _runtime.run_node(LiftManagerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
