"""``plant``: the simulated dual-cylinder lift behind the contract (docs/design.md §3, §4).

Publishes the raw sensor reading (effort = net hydraulic force), the ground truth and the
chamber pressures; subscribes the valve command. Lockstep: the plant owns ``/clock``; it sends
the measurement of step k, integrates to k+1 on the valve command stamped t_k, and resends the
measurement when that command is late (a message lost during discovery cannot stall the loop).
Real time: a wall timer integrates every ``period`` with the latest command held. Valve
commands pass ``core.stages.actuator.ActuatorGuard`` (refused, never clipped, unless exactly
the two cylinders, finite, within ±rated, answering a measurement sent) and the valves get
current only under the lift manager's motion authority (``reference`` with points). Physics,
faults and sensor are ``hydraulics.*``, ``disturbance.*`` and ``sensor.*``: one parameter per
field of core/hydraulics.py and core/sensor.py, with its unit and range.
"""
from __future__ import annotations

import time

import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Header
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from .. import contract
from ..core.hydraulics import Disturbances, DualCylinderPlant, PlantParams, parameter_rows
from ..core.sensor import DisplacementSensor, SensorParams
from ..core.stages.actuator import ActuatorGuard
from . import _runtime
from ._runtime import Param, run_node

NODE_PARAMETERS = (
    Param('mode', 'lockstep', "timing: 'lockstep' (owns /clock) or 'realtime'", read_only=True),
    Param('period', 0.01, 'control and measurement period', 's', 1e-4, 1.0, True),
    Param('seed', 0, 'random seed of the sensor model', '-', 0, 2**31 - 1, True),
    Param('initial_position', [0.0, 0.0], 'positions at start, [left, right]', 'm',
          read_only=True),
    Param('start_paused', False, f'lockstep: step 0 waits for {contract.SRV_PLANT_START}, so '
          'an orchestrator that joins late still sees the run from t = 0', read_only=True),
    Param('start_subscribers', 1, f'lockstep: {contract.PLANT_DISPLACEMENT} subscribers '
          'needed before step 0 (2 when a recorder must see t = 0)', '-', 1, 100, True),
    Param('pace_topic', '', 'lockstep: std_msgs/Header stamps of an observer (e.g. '
          f'{contract.RECORDER_PROGRESS}); step k waits for its acknowledgement of step '
          "k - pace_lag, step 0 for its first message ('' = off)", read_only=True),
    Param('pace_lag', 20, 'lockstep: steps the pace_topic observer may lag', '-', 1, 10000),
    Param('resend_timeout', 0.3, 'lockstep: resend the measurement when its valve command is '
          'this late (wall time)', 's', 0.05, 60.0),
    Param('end_time', 0.0, 'lockstep: stop stepping at this sim time (0 = never)', 's', 0.0, 1e9),
    Param('command_timeout', 0.1, 'realtime: close the valves when the last command, or the '
          'last reference granting motion authority, is older than this', 's', 0.001, 10.0),
    Param('require_authority', True, f'follow the lift manager\'s motion authority on '
          f'{contract.REFERENCE} (no valve current without it); false only for a plant driven '
          'without a lift manager (tests)', read_only=True),
)
# The machine is fixed at start; faults and disturbances are injected live during a run.
SECTIONS = (('hydraulics', PlantParams, True), ('disturbance', Disturbances, False),
            ('sensor', SensorParams, True))
LIVE = ('resend_timeout', 'end_time', 'pace_lag', 'command_timeout')


def _section(values: dict, prefix: str) -> dict:
    return {k[len(prefix) + 1:]: v for k, v in values.items() if k.startswith(prefix + '.')}


class PlantNode(Node):
    """Thin adapter around ``core.hydraulics.DualCylinderPlant`` and ``core.sensor``."""

    def __init__(self, node_name: str = 'plant', **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        values = _runtime.declare_table(self, NODE_PARAMETERS + tuple(
            Param(*row, read_only=fixed) for prefix, cls, fixed in SECTIONS
            for row in parameter_rows(prefix, cls)))
        for name in ('mode', 'period', 'seed', 'start_paused', 'start_subscribers',
                     'pace_topic') + LIVE:
            setattr(self, name, values[name])
        if self.mode not in ('lockstep', 'realtime'):
            raise ValueError(f'mode must be lockstep or realtime, got {self.mode!r}')
        self.plant = DualCylinderPlant(PlantParams.from_dict(_section(values, 'hydraulics')),
                                       Disturbances.from_dict(_section(values, 'disturbance')))
        self.plant.reset(np.asarray(values['initial_position'], dtype=float))
        self.sensor = DisplacementSensor(SensorParams.from_dict(_section(values, 'sensor')),
                                         seed=self.seed)
        self._problems = _runtime.ProblemLog(self)
        self.add_on_set_parameters_callback(self._check_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)

        self.pub_meas = self._loop_publisher(contract.PLANT_DISPLACEMENT)
        self.pub_true = self._loop_publisher(contract.PLANT_TRUE_DISPLACEMENT)
        self.pub_pressure = self._loop_publisher(contract.PLANT_PRESSURES)
        self.sub_cmd = _runtime.bounded_subscription(
            self, JointState, contract.VALVE_COMMAND, self._on_command, contract.LOOP_QOS,
            contract.MAX_LOOP_MESSAGE_BYTES, self._problems)
        _runtime.bounded_subscription(self, JointTrajectory, contract.REFERENCE,
                                      self._on_reference, contract.LOOP_QOS,
                                      contract.MAX_LOOP_MESSAGE_BYTES, self._problems)
        self.guard = ActuatorGuard(rated=self.plant.params.rated_current,
                                   command_timeout=self.command_timeout,
                                   require_authority=values['require_authority'])
        self._pending: tuple[int, np.ndarray] | None = None   # lockstep: awaits authority
        self.current = np.zeros(2)
        self.step_index = 0
        self.period_ns = contract.sec_to_ns(self.period)
        self._wall = Clock(clock_type=ClockType.STEADY_TIME)
        if self.mode == 'lockstep':
            self.pub_clock = self.create_publisher(ClockMsg, contract.CLOCK, contract.CLOCK_QOS)
            self._started = self._finished = self._held_step = False
            self._last_send = 0.0
            self._released = not self.start_paused
            self._acknowledged = -1
            if self.pace_topic:
                self.create_subscription(Header, self.pace_topic, self._on_progress,
                                         contract.LATCHED_QOS)
            self.create_service(Trigger, contract.SRV_PLANT_START, self._on_start)
            self.create_timer(0.05, self._lockstep_watchdog, clock=self._wall)
        else:
            self.create_timer(self.period, self._realtime_tick, clock=self._wall)
        self.get_logger().info(f'plant ready ({self.mode}, period {self.period} s)')

    def _loop_publisher(self, topic: str):
        return self.create_publisher(JointState, topic, contract.LOOP_QOS)

    # -- live parameters (ROS has already refused read-only ones and scalars out of range) ---
    def _disturbances_with(self, parameters) -> Disturbances:
        values = {p.name: p.value for p in parameters}
        return Disturbances.from_dict({name: values.get(f'disturbance.{name}', value)
                                       for name, value in vars(self.plant.disturbances).items()})

    def _check_parameters(self, parameters) -> SetParametersResult:
        try:
            self._disturbances_with(parameters)
            return SetParametersResult(successful=True)
        except ValueError as err:
            return SetParametersResult(successful=False, reason=str(err))

    def _apply_parameters(self, parameters) -> None:
        """Applied from the next step: disturbances, lockstep timing and the command timeout."""
        names = {p.name for p in parameters}
        if any(name.startswith('disturbance.') for name in names):
            self.plant.set_disturbances(self._disturbances_with(parameters))
        for p in parameters:
            if p.name in LIVE:
                setattr(self, p.name, p.value)
        self.guard.command_timeout = self.command_timeout
        if 'end_time' in names and self.mode == 'lockstep':
            self._finished = False      # resumes (resend) when the new end lies ahead

    # -- publishing ------------------------------------------------------------------------
    def _publish_step(self) -> None:
        stamp = (self.step_index * self.period_ns if self.mode == 'lockstep'
                 else self.get_clock().now().nanoseconds)
        self._reading = (stamp, self.sensor.read(stamp * 1e-9, self.plant.state.position))
        self._publish_cached()

    def _publish_cached(self) -> None:
        stamp, reading = self._reading
        state = self.plant.state
        if self.mode == 'lockstep':
            self.pub_clock.publish(ClockMsg(clock=contract.ns_to_stamp(stamp)))
        self.pub_true.publish(contract.make_joint_state(stamp, state.position, state.velocity,
                                                        state.net_force))
        self.pub_pressure.publish(contract.make_joint_state(
            stamp, [state.p_cap[0], state.p_rod[0], state.p_cap[1], state.p_rod[1]],
            names=contract.PRESSURE_JOINTS))
        self.guard.sent(stamp, time.monotonic())
        self.pub_meas.publish(contract.make_joint_state(stamp, reading, effort=state.net_force))
        self._last_send = time.monotonic()

    # -- lockstep --------------------------------------------------------------------------
    def _on_start(self, request: Trigger.Request, response: Trigger.Response):
        response.success = True
        response.message = 'already running' if self._released else 'simulation released'
        self._released = True
        return response

    def _lockstep_watchdog(self) -> None:
        if not self._started:
            observer_ready = not self.pace_topic or self._acknowledged >= 0
            if (self._released and observer_ready
                    and self.pub_meas.get_subscription_count() >= self.start_subscribers
                    and self.pub_true.get_subscription_count() >= self.start_subscribers - 1
                    and self.sub_cmd.get_publisher_count() > 0):
                self._started = True
                self._publish_step()
            return
        if (not self._finished and not self._held_step
                and time.monotonic() - self._last_send > self.resend_timeout):
            self._publish_cached()

    def _on_command(self, msg: JointState) -> None:
        stamp_ns = contract.stamp_to_ns(msg.header.stamp)
        now = time.monotonic()
        current, reason = self.guard.check_command(list(msg.name), list(msg.effort), stamp_ns,
                                                   now if self.mode == 'realtime' else None)
        if current is None:
            self._problems.report('command', f'{contract.VALVE_COMMAND} refused: {reason}')
            return
        if self.mode == 'realtime':
            self.guard.accept(stamp_ns, current, now)
            return
        if not self._started or stamp_ns != self._reading[0]:
            return  # a stale or early command: lockstep waits for the one of step k
        self._pending = (stamp_ns, current)
        self._step_if_authorised()

    def _on_reference(self, msg: JointTrajectory) -> None:
        try:
            has_points = contract.read_reference(msg) is not None
        except contract.ContractError as err:
            self._problems.report('reference', f'{contract.REFERENCE} refused: {err}')
            return
        refused = self.guard.reference(contract.stamp_to_ns(msg.header.stamp), has_points,
                                       time.monotonic())
        if refused:
            self._problems.report('reference', f'{contract.REFERENCE} refused: {refused}')
            return
        if self.mode == 'lockstep':
            self._step_if_authorised()

    def _step_if_authorised(self) -> None:
        """Lockstep: integrate step k once its command and its motion authority are in."""
        if self._pending is None:
            return
        stamp_ns, current = self._pending
        authorised = self.guard.authorised(stamp_ns)
        if authorised is None:
            return                                  # the reference of step k is not in yet
        self._pending = None
        self.current = current if authorised else np.zeros(2)
        if self.end_time > 0 and (self.step_index + 1) * self.period > self.end_time + 1e-9:
            if not self._finished:
                self._finished = True
                self.get_logger().info(f'end of simulation at {self.end_time} s')
            return
        self.plant.step(self.current, self.period)
        self.step_index += 1
        self._held_step = self._paced_out()     # then published when the observer catches up
        if not self._held_step:
            self._publish_step()

    def _paced_out(self) -> bool:
        return bool(self.pace_topic) and self._acknowledged < (
            (self.step_index - self.pace_lag) * self.period_ns)

    def _on_progress(self, msg) -> None:
        self._acknowledged = max(self._acknowledged, contract.stamp_to_ns(msg.stamp))
        if self._held_step and not self._paced_out():
            self._held_step = False
            self._publish_step()

    # -- real time -------------------------------------------------------------------------
    def _realtime_tick(self) -> None:
        self.current = self.guard.current(time.monotonic())
        self.plant.step(self.current, self.period)
        self._publish_step()


def main(args=None) -> int:
    return run_node(PlantNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
