"""``plant``: the simulated dual-cylinder lift behind the contract (docs/design.md §3, §4).

Publishes the raw sensor reading (effort = net hydraulic force), the ground truth and the
chamber pressures; subscribes the valve command and the reference (motion authority). The
time keeping is ``core.lockstep``, its rclpy wiring ``nodes._plant_modes``: in lockstep the
plant owns ``/clock`` and steps on the valve command of each step (docs/contract.md §6.1); in
real time a steady timer integrates one period per elapsed slot, stamps the measurement with
its slot time and counts late steps and missed periods on ``plant/status`` (§6.2). Valve
commands pass ``core.stages.actuator.ActuatorGuard``. Physics, faults and sensor are
``hydraulics.*``, ``disturbance.*`` and ``sensor.*``: one parameter per field, with its unit
and range.
"""
from __future__ import annotations

import time

from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from .. import contract
from ..core.lockstep import PLANT_PARAMETERS, SimulatedLift, plant_mode
from . import _runtime
from ._plant_modes import LockstepMode, RealtimeMode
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
        mode_class = LockstepMode if self.mode == 'lockstep' else RealtimeMode
        self.timing = mode_class(self, values, Clock(clock_type=ClockType.STEADY_TIME))
        self.pacer = self.timing.pacer
        # real time: the spin loop may run the step at its slot (``_runtime.spin_nodes``)
        self.spin_deadline = self.timing if self.mode == 'realtime' else None
        self.get_logger().info(f'plant ready ({self.mode}, period {self.period} s; '
                               f'integration kernel loaded in {self.lift.kernel_load_s:.3f} s)')

    # -- live parameters (ROS has already refused read-only ones and scalars out of range) ---
    def _check_parameters(self, parameters) -> SetParametersResult:
        return _runtime.configure_live(self.lift.disturbances_with,
                                       {p.name: p.value for p in parameters})

    def _apply_parameters(self, parameters) -> None:
        """Applied from the next step: disturbances, lockstep timing and the command timeout."""
        self.lift.apply_live({p.name: p.value for p in parameters},
                             self.pacer if self.mode == 'lockstep' else None)

    # -- publishing ------------------------------------------------------------------------
    def publish_step(self, stamp: int) -> None:
        """Read the sensor at ``stamp`` (ns) and publish the step's messages."""
        state = self.plant.state                 # one snapshot serves the step's messages
        self._reading = (stamp, self.lift.read(stamp, state))
        self.publish_cached(state)

    def publish_cached(self, state=None) -> None:
        """The last step's messages again, in the order of the timing mode (``state``: the
        plant's snapshot of this step, if the caller has one)."""
        stamp = self._reading[0]
        state = self.plant.state if state is None else state
        self.guard.sent(stamp, time.monotonic())
        self.timing.publish(stamp, *contract.plant_messages(*self._reading, state,
                                                            self.lift.pressures(state)))

    # -- inputs ----------------------------------------------------------------------------
    def _on_command(self, msg: JointState) -> None:
        stamp_ns = contract.stamp_to_ns(msg.header.stamp)
        current, reason = self.lift.command(list(msg.name), list(msg.effort), stamp_ns,
                                            self.timing.command_time())
        if current is None:
            self._problems.report('command', f'{contract.VALVE_COMMAND} refused: {reason}')
        else:
            self.timing.on_command(stamp_ns, current)

    def _on_reference(self, msg: JointTrajectory) -> None:
        try:
            has_points = contract.read_reference(msg) is not None
            refused = self.guard.reference(contract.stamp_to_ns(msg.header.stamp), has_points,
                                           time.monotonic())
        except contract.ContractError as err:
            refused = str(err)
        if refused:
            self._problems.report('reference', f'{contract.REFERENCE} refused: {refused}')
        else:
            self.timing.on_reference()


def main(args=None) -> int:
    return run_node(PlantNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
