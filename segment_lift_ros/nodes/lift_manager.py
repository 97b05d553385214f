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
        self._out = _lift_io.create_publishers(self)
        _lift_io.subscribe(self, self._problems, self._on_measurement, self._on_command,
                           self.logic.output, self._on_raw)
        _lift_io.create_services(self, self.supervisor, self._after_request)
        self.create_timer(self._p['status_period'], self._publish_status)
        self.create_timer(self.logic.check_period, self._check_measurement_age)
        self.create_timer(self.logic.check_period, self._check_wall_watchdog,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._out.in_position.publish(Bool(data=False))
        self._publish_status()
        self.get_logger().info('lift_manager ready: IDLE')

    @property
    def state(self):
        return self.supervisor.state

    def _now_ns(self) -> int:
        return _runtime.now_ns(self)

    # --- the loop --------------------------------------------------------------------------

    def _on_measurement(self, msg: JointState) -> None:
        stamp_ns = contract.stamp_to_ns(msg.header.stamp)
        try:
            sample = contract.read_joint_state(msg)
        except contract.ContractError as err:
            if self.logic.malformed(stamp_ns, self._now_ns(), str(err)):
                self._out.reference.publish(contract.make_disabled_reference(stamp_ns))
            return self._flush()
        answered, reference = self.logic.measurement(stamp_ns, sample.position, self._now_ns())
        if answered:           # a refused stamp is not a step: nothing published
            self._out.reference.publish(_lift_io.reference_message(stamp_ns, reference))
            self._out.state.publish(_lift_io.state_message(sample))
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
            self._out.in_position.publish(Bool(data=out.in_position))
        if self.supervisor.status_changed:
            self._publish_status()

    def _disable_now(self) -> None:
        """A latched state found outside the loop: no motion authority at once."""
        stamp = self.logic.revoke_stamp()
        if stamp is not None:
            self._out.reference.publish(contract.make_disabled_reference(stamp))

    def _on_raw(self, msg: JointState) -> None:
        sample = _lift_io.raw_sample(msg)
        if sample is not None:
            self.logic.raw(sample.stamp_ns, sample.position)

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

    def _after_request(self) -> None:
        """After a service call: revoke the motion authority of a latched state, publish."""
        self._disable_now()
        self._flush()

    def _on_set_parameters(self, parameters):
        def apply(values: dict) -> None:        # refused as a whole, or applied from the next step
            self.logic.configure(values)
            self._p.update(values)
        return _runtime.configure_live(apply, {p.name: p.value for p in parameters})

    def _publish_status(self) -> None:
        """``status``, stamped with the latest measurement (the node clock before one)."""
        stamp = self.supervisor.latest_stamp_ns
        self._out.status.publish(_diagnostics.status_array(
            NODE_NAME, HARDWARE_ID, *self.logic.status(self._problems.counts),
            contract.ns_to_stamp(stamp) if stamp is not None else self.get_clock().now().to_msg()))


def main(args=None) -> int:
    return _runtime.run_node(LiftManagerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
