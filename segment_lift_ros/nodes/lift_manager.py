"""``lift_manager``: the orchestrator-facing side of the lift (docs/contract.md §3, §4).

Contract in, step, contract out: each ``filtered/displacement`` is stepped by
:class:`core.stages.manager.ManagerLogic` around :class:`core.stages.supervisor.LiftSupervisor`
(state machine, command validation and planning, interlocks, in-position, loop timing, the
wall watchdog, status content) and answered with one ``reference`` of its stamp (no points =
no motion authority) and one ``state``. Goals (``command``), the services ``enable``,
``stop``, ``estop``, ``reset``, ``commission`` and the timers (stale measurement, wall-clock
stall, ``status``) call the same objects; a latched state found outside the loop publishes a
no-authority reference at once.
"""
from __future__ import annotations

from functools import partial

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from trajectory_msgs.msg import JointTrajectory

from .. import contract
from ..core.stages.manager import ManagerLogic, commissioning_report
from ..core.stages.supervisor import PARAMETERS, LiftSupervisor, SupervisorConfig
from . import _adoption, _diagnostics, _lift_io, _runtime

NODE_NAME = 'lift_manager'
HARDWARE_ID = 'segment_lift'


class LiftManagerNode(Node):
    """Topics and services around the lift supervisor."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        self._p = _runtime.declare_table(self, PARAMETERS)
        self.supervisor = LiftSupervisor(SupervisorConfig.from_flat(self._p))
        self.add_on_set_parameters_callback(self._on_set_parameters)
        # Messages refused before the supervisor sees them count on status too.
        self._problems = _runtime.ProblemLog(self, on_report=lambda k: self.logic.counted(k))
        self.logic = ManagerLogic(self.supervisor, self._problems.report,
                                  partial(_runtime.log_at, self.get_logger()))
        publisher = self.create_publisher
        self._reference_pub = publisher(JointTrajectory, contract.REFERENCE, contract.LOOP_QOS)
        self._state_pub = publisher(JointState, contract.STATE, contract.LOOP_QOS)
        self._status_pub = publisher(DiagnosticArray, contract.STATUS, contract.LATCHED_QOS)
        self._in_position_pub = publisher(Bool, contract.IN_POSITION, contract.LATCHED_QOS)
        # The loop outputs are watched for liveness and timed from the measurement; raw
        # readings serve commissioning (the sensor's own period and noise).
        loop_bytes = contract.MAX_LOOP_MESSAGE_BYTES
        for kind, topic, callback, limit in (
                (JointState, contract.FILTERED_DISPLACEMENT, self._on_measurement, loop_bytes),
                (JointTrajectory, contract.COMMAND, self._on_command, contract.MAX_COMMAND_BYTES),
                (JointState, contract.effort_topic('left'), partial(self._on_output, 'left'), loop_bytes),
                (JointState, contract.effort_topic('right'), partial(self._on_output, 'right'), loop_bytes),
                (JointState, contract.VALVE_COMMAND, partial(self._on_output, 'valve'), loop_bytes),
                (JointState, contract.PLANT_DISPLACEMENT, self._on_raw, loop_bytes)):
            _runtime.bounded_subscription(self, kind, topic, callback, contract.LOOP_QOS, limit,
                                          self._problems)
        for kind, name, request in _lift_io.services(self.supervisor):
            self.create_service(kind, name, lambda req, res, r=request: self._serve(res, r, req))
        self.create_timer(self._p['status_period'], self._publish_status)
        self.create_timer(self.logic.check_period, self._check_measurement_age)
        self.create_timer(self.logic.check_period, self._check_wall_watchdog,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._in_position_pub.publish(Bool(data=False))
        self._publish_status()
        self.get_logger().info('lift_manager ready: IDLE')

    @property
    def state(self):
        return self.supervisor.state

    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    # --- the loop --------------------------------------------------------------------------

    def _on_measurement(self, msg: JointState) -> None:
        stamp_ns = contract.stamp_to_ns(msg.header.stamp)
        try:
            sample = contract.read_joint_state(msg)
        except contract.ContractError as err:
            if self.logic.malformed(stamp_ns, self._now_ns(), str(err)):
                self._reference_pub.publish(contract.make_disabled_reference(stamp_ns))
            return self._flush()
        answered, reference = self.logic.measurement(stamp_ns, sample.position, self._now_ns())
        if answered:           # a refused stamp is not a step: nothing published
            self._reference_pub.publish(_lift_io.reference_message(stamp_ns, reference))
            self._state_pub.publish(_lift_io.state_message(sample))
            self.logic.received(self._now_ns())
        self._flush()

    def _flush(self) -> None:
        """Log what the calls produced, adopt a finished commissioning, publish in_position
        and a changed status."""
        out = self.logic.flush()
        if out.commissioned is not None:
            path = _adoption.adopt(self, out.commissioned.overlay, self._p['commission_output'])
            self.logic.commissioning = commissioning_report(out.commissioned, path)
        if out.in_position is not None:
            self._in_position_pub.publish(Bool(data=out.in_position))
        if self.supervisor.status_changed:
            self._publish_status()

    def _disable_now(self) -> None:
        """A latched state found outside the loop: no motion authority at once."""
        stamp = self.logic.revoke_stamp()
        if stamp is not None:
            self._reference_pub.publish(contract.make_disabled_reference(stamp))

    def _on_raw(self, msg: JointState) -> None:
        sample = _lift_io.raw_sample(msg)
        if sample is not None:
            self.logic.raw(sample.stamp_ns, sample.position)

    def _on_output(self, name: str, msg: JointState) -> None:
        """A loop output ``name``: only a well-formed one counts as alive."""
        try:
            stamp_ns = _lift_io.output_stamp(name, msg)
        except contract.ContractError as err:
            self._problems.report('output', f'loop output {name} refused: {err}')
            return
        self.logic.output(name, stamp_ns)

    # --- timers ----------------------------------------------------------------------------

    def _check_measurement_age(self) -> None:
        if self.logic.rx_node_ns is None:
            return
        if self.logic.check_age(self._now_ns()):
            self._disable_now()
        self._flush()

    def _check_wall_watchdog(self) -> None:
        if self.logic.check_wall():
            self._publish_status()

    # --- requests --------------------------------------------------------------------------

    def _on_command(self, msg: JointTrajectory) -> None:
        try:
            self.supervisor.command(*_lift_io.command_arguments(msg))
        finally:
            self._flush()

    def _serve(self, response, request, message):
        """A service call: the supervisor's answer; an internal error refuses, never kills."""
        try:
            transition = request(message)
            response.success, response.message = transition.accepted, transition.message
            self._disable_now()
            self._flush()
        except Exception as err:  # noqa: BLE001 - a request never takes the node down
            response.success, response.message = False, f'internal error: {err!r}'
            self.get_logger().error(response.message)
        return response

    def _on_set_parameters(self, parameters):
        def apply(values: dict) -> None:        # refused as a whole, or applied from the next step
            self.logic.configure(values)
            self._p.update(values)
        return _runtime.configure_live(apply, {p.name: p.value for p in parameters})

    def _publish_status(self) -> None:
        """``status``, stamped with the latest measurement (the node clock before one)."""
        stamp = self.supervisor.latest_stamp_ns
        self._status_pub.publish(_diagnostics.status_array(
            NODE_NAME, HARDWARE_ID, *self.logic.status(self._problems.counts),
            contract.ns_to_stamp(stamp) if stamp is not None else self.get_clock().now().to_msg()))


def main(args=None) -> int:
    return _runtime.run_node(LiftManagerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
