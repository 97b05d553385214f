"""``synchroniser``: deviation coupling + single-neuron PID, the valve command (docs/design.md §5.5).

Adapter of :class:`core.stages.valve.ValveStage`. Computes step k once it holds
``filtered/displacement``, ``reference`` and both ``<side>/control_effort`` stamped t_k: mixes
the demands with the coupling correction (and dead-zone compensation for ``proposed_dz``),
saturates to ±rated and publishes ``valve_command`` with that stamp. A reference without
points sends 0 A and resets the coupling. Reports the synchronisation error y_L − y_R on
``synchroniser/status`` at 1 Hz. Parameters set live apply from the next step.
"""
from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from sensor_msgs.msg import JointState

from .. import contract
from ..core import methods
from ..core.stages.stamps import GATE_PARAMETERS, window_from
from ..core.stages.valve import ValveStage
from . import _runtime
from ._runtime import run_node
from ..core.stages.joiner import StampJoiner
from ._stamps import LoopInputs


class SynchroniserNode(Node):
    def __init__(self, node_name: str = 'synchroniser', **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        self.params = _runtime.declare_table(self, methods.parameter_table())
        gate = _runtime.declare_table(self, GATE_PARAMETERS)
        self.stage = ValveStage(self.params)
        self._problems = _runtime.ProblemLog(self)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.pub = self.create_publisher(JointState, contract.VALVE_COMMAND, contract.LOOP_QOS)
        self.pub_status = self.create_publisher(DiagnosticArray, contract.SYNCHRONISER_STATUS,
                                                contract.LATCHED_QOS)
        self.joiner = StampJoiner(('filtered', 'reference', 'left', 'right'), self._compute,
                                  self.pub.publish, window_from(gate, self.params['period']),
                                  self._now_ns)
        self.inputs = LoopInputs(self, self.joiner, self._problems)
        for side in contract.SIDES:
            _runtime.bounded_subscription(self, JointState, contract.effort_topic(side),
                                          lambda msg, s=side: self._on_effort(msg, s),
                                          contract.LOOP_QOS, contract.MAX_LOOP_MESSAGE_BYTES,
                                          self._problems)
        self.create_timer(1.0, self._publish_status)
        self.get_logger().info(f'synchroniser ready (method {self.params["method"]})')

    @property
    def mixer(self):
        return self.stage.mixer

    def _on_effort(self, msg: JointState, side: str) -> None:
        try:
            stamp, current = contract.read_effort(msg, side)
        except contract.ContractError as err:
            self._problems.report(side, f'{side} control effort ignored: {err}')
            return
        self.joiner.add(side, stamp, current)

    def _now_ns(self) -> int:
        return _runtime.now_ns(self)

    def _compute(self, stamp: int, inputs: dict) -> JointState:
        sample, reference = inputs['filtered'], inputs['reference']
        at_rest = reference is not None and not (reference.velocity.any()
                                                 or reference.acceleration.any())
        current = self.stage.step(stamp, sample.position,
                                  None if reference is None else reference.position,
                                  [inputs['left'], inputs['right']], at_rest,
                                  None if reference is None else reference.effort)
        return contract.make_joint_state(stamp, effort=current)

    def _on_set_parameters(self, parameters) -> SetParametersResult:
        law = {p.name: p.value for p in parameters if p.name in methods.DEFAULTS}
        result = _runtime.configure_live(self.stage.configure, law)
        if result.successful:
            self.params.update(law)
        return result

    def _publish_status(self) -> None:
        status = DiagnosticStatus(name='synchroniser', hardware_id='segment_lift',
                                  level=DiagnosticStatus.OK, message='running')
        status.values = [KeyValue(key='sync_error', value=f'{self.stage.sync_error:.6g}'),
                         KeyValue(key='max_sync_error', value=f'{self.stage.max_sync_error:.6g}'),
                         KeyValue(key='method', value=str(self.params['method'])),
                         KeyValue(key='refused_inputs', value=str(self._problems.total())),
                         KeyValue(key='refused_stamps', value=str(self.joiner.gate.refused_total))]
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self.pub_status.publish(array)


def main(args=None) -> int:
    return run_node(SynchroniserNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
