"""``plant``: the simulated dual-cylinder lift behind the contract (docs/design.md §3, §4).

Publishes the raw sensor reading (effort = net hydraulic force), the ground truth and the
chamber pressures; subscribes the valve command and the reference (motion authority). The
time keeping is ``core.lockstep``: in lockstep the plant owns ``/clock`` and steps on the
valve command of each step (docs/contract.md §6.1); in real time a steady timer integrates one
period per elapsed slot, stamps the measurement with its slot time and counts late steps and
missed periods on ``plant/status`` (§6.2). Valve commands pass
``core.stages.actuator.ActuatorGuard``. Physics, faults and sensor are ``hydraulics.*``,
``disturbance.*`` and ``sensor.*``: one parameter per field, with its unit and range.
"""
from __future__ import annotations

import time

from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Header
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from .. import contract, names
from ..core.lockstep import (PLANT_PARAMETERS, LockstepPacer, RealtimePacer, SimulatedLift,
                             plant_mode)
from . import _runtime
from ._diagnostics import status_array
from ._runtime import run_node


class PlantNode(Node):
    """Thin adapter around ``core.lockstep`` (pacers, the simulated machine)."""

    def __init__(self, node_name: str = 'plant', **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        values = _runtime.declare_table(self, PLANT_PARAMETERS)
        self.mode, self.period = plant_mode(values), values['period']
        self.lift = SimulatedLift(values)
        self.plant, self.sensor, self.guard = self.lift.plant, self.lift.sensor, self.lift.guard
        self._problems = _runtime.ProblemLog(self)
        self.add_on_set_parameters_callback(self._check_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self.pub_meas, self.pub_true, self.pub_pressure = (
            self.create_publisher(JointState, topic, contract.LOOP_QOS) for topic in (
                contract.PLANT_DISPLACEMENT, contract.PLANT_TRUE_DISPLACEMENT,
                contract.PLANT_PRESSURES))
        self.sub_cmd, _ = (_runtime.bounded_subscription(
            self, msg_type, topic, callback, contract.LOOP_QOS, contract.MAX_LOOP_MESSAGE_BYTES,
            self._problems) for msg_type, topic, callback in (
                (JointState, contract.VALVE_COMMAND, self._on_command),
                (JointTrajectory, contract.REFERENCE, self._on_reference)))
        self._wall = Clock(clock_type=ClockType.STEADY_TIME)
        if self.mode == 'lockstep':
            self.pacer = LockstepPacer.from_values(values)
            self.start_subscribers = values['start_subscribers']
            self.pub_clock = self.create_publisher(ClockMsg, contract.CLOCK, contract.CLOCK_QOS)
            if values['pace_topic']:
                self.create_subscription(Header, values['pace_topic'], self._on_progress,
                                         contract.LATCHED_QOS)
            self.create_service(Trigger, contract.SRV_PLANT_START, self._on_start)
            self.create_timer(0.05, self._lockstep_watchdog, clock=self._wall)
        else:
            self.pacer = RealtimePacer(contract.sec_to_ns(self.period))
            self.pub_status = self.create_publisher(DiagnosticArray, names.PLANT_STATUS,
                                                    contract.LATCHED_QOS)
            self._status_period, self._status_timer = values['status_period'], None
            self.pacer.start()                  # t_0 of the slots: the timer's start
            self.create_timer(self.period, self._realtime_tick, clock=self._wall)
            self._publish_status()
        self.get_logger().info(f'plant ready ({self.mode}, period {self.period} s)')

    # -- live parameters (ROS has already refused read-only ones and scalars out of range) ---
    def _check_parameters(self, parameters) -> SetParametersResult:
        return _runtime.configure_live(self.lift.disturbances_with,
                                       {p.name: p.value for p in parameters})

    def _apply_parameters(self, parameters) -> None:
        """Applied from the next step: disturbances, lockstep timing and the command timeout."""
        self.lift.apply_live({p.name: p.value for p in parameters},
                             self.pacer if self.mode == 'lockstep' else None)

    # -- publishing ------------------------------------------------------------------------
    def _publish_step(self, stamp: int) -> None:
        self._reading = (stamp, self.lift.read(stamp))
        self._publish_cached()

    def _publish_cached(self) -> None:
        """The step's messages; in real time the measurement first (the loop waits for it)."""
        stamp = self._reading[0]
        self.guard.sent(stamp, time.monotonic())
        meas, truth, pressures = contract.plant_messages(*self._reading, self.plant.state,
                                                         self.lift.pressures())
        lockstep = self.mode == 'lockstep'
        if lockstep:      # /clock first, the measurement last: the loop runs on its arrival
            self.pub_clock.publish(ClockMsg(clock=contract.ns_to_stamp(stamp)))
        else:
            self.pub_meas.publish(meas)
        self.pub_true.publish(truth)
        self.pub_pressure.publish(pressures)
        if lockstep:
            self.pub_meas.publish(meas)
            self.pacer.last_send = time.monotonic()

    # -- lockstep --------------------------------------------------------------------------
    def _on_start(self, request: Trigger.Request, response: Trigger.Response):
        response.success, response.message = True, self.pacer.release()
        return response

    def _lockstep_watchdog(self) -> None:
        if self.pacer.may_start(self.pacer.matched(
                self.pub_meas.get_subscription_count(), self.pub_true.get_subscription_count(),
                self.sub_cmd.get_publisher_count(), self.start_subscribers)):
            self._publish_step(self.pacer.stamp_ns)
        elif self.pacer.resend_due(time.monotonic()):
            self._publish_cached()

    def _on_command(self, msg: JointState) -> None:
        stamp_ns, realtime = contract.stamp_to_ns(msg.header.stamp), self.mode == 'realtime'
        current, reason = self.lift.command(list(msg.name), list(msg.effort), stamp_ns,
                                            time.monotonic() if realtime else None)
        if current is None:
            self._problems.report('command', f'{contract.VALVE_COMMAND} refused: {reason}')
        elif realtime:
            if self._status_timer is None:      # phased after the end of a step, off the loop
                self._status_timer = self.create_timer(self._status_period,
                                                       self._publish_status, clock=self._wall)
        elif self.pacer.command(stamp_ns, current):
            self._step_if_authorised()

    def _on_reference(self, msg: JointTrajectory) -> None:
        try:
            has_points = contract.read_reference(msg) is not None
            refused = self.guard.reference(contract.stamp_to_ns(msg.header.stamp), has_points,
                                           time.monotonic())
        except contract.ContractError as err:
            refused = str(err)
        if refused:
            self._problems.report('reference', f'{contract.REFERENCE} refused: {refused}')
        elif self.mode == 'lockstep':
            self._step_if_authorised()

    def _step_if_authorised(self) -> None:
        """Lockstep: integrate step k once its command and its motion authority are in."""
        publish, ended = self.pacer.step_lift(self.lift)
        if ended:
            self.get_logger().info(f'end of simulation at {self.pacer.end_time} s')
        if publish:                   # else published when the pace observer catches up
            self._publish_step(self.pacer.stamp_ns)

    def _on_progress(self, msg) -> None:
        if self.pacer.acknowledge(contract.stamp_to_ns(msg.stamp)):
            self._publish_step(self.pacer.stamp_ns)

    # -- real time -------------------------------------------------------------------------
    def _realtime_tick(self) -> None:
        """One period per slot elapsed, the measurement stamped with its slot time."""
        tick = self.pacer.tick()
        if tick.steps:
            self.lift.integrate(self.guard.current(time.monotonic()), self.period, tick.steps)
            self._publish_step(tick.slot_ns + time.time_ns() - time.monotonic_ns())

    def _publish_status(self) -> None:
        self.pub_status.publish(status_array(self.get_fully_qualified_name(), 'segment_lift',
                                             *self.pacer.status(),
                                             self.get_clock().now().to_msg()))


def main(args=None) -> int:
    return run_node(PlantNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
