"""``synchroniser``: deviation coupling + single-neuron PID, the valve command (DESIGN §5.5).

Computes step k once it holds ``filtered/displacement``, ``reference`` and both
``<side>/control_effort`` stamped t_k: mixes the demands with the coupling correction (and
dead-zone compensation for ``proposed_dz``), saturates to ±rated and publishes
``valve_command`` with that stamp. A reference without points sends 0 A and resets the
coupling. Watches the synchronisation error y_L − y_R and reports it on
``synchroniser/status`` (diagnostic_msgs) at 1 Hz.
"""
from __future__ import annotations

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from sensor_msgs.msg import JointState

from .. import contract
from ..core import methods
from ..core.synchronisation import synchronisation_error
from ._runtime import declare, run_node
from ._stamps import LoopInputs, StampJoiner


class SynchroniserNode(Node):
    def __init__(self, node_name: str = 'synchroniser', **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        self.params = methods.declare_all(lambda *a: declare(self, *a))
        self.mixer = methods.build_mixer(self.params)
        self.max_sync_error = 0.0
        self.last_sync_error = 0.0
        self.pub = self.create_publisher(JointState, contract.VALVE_COMMAND, contract.LOOP_QOS)
        self.pub_status = self.create_publisher(DiagnosticArray, 'synchroniser/status',
                                                contract.LATCHED_QOS)
        self.joiner = StampJoiner(('filtered', 'reference', 'left', 'right'), self._compute,
                                  self.pub.publish)
        self.inputs = LoopInputs(self, self.joiner)
        for side in contract.SIDES:
            self.create_subscription(JointState, contract.effort_topic(side),
                                     lambda msg, s=side: self._on_effort(msg, s), contract.LOOP_QOS)
        self.create_timer(1.0, self._publish_status)
        self.get_logger().info(f'synchroniser ready (method {self.params["method"]})')

    def _on_effort(self, msg: JointState, side: str) -> None:
        try:
            stamp, current = contract.read_effort(msg, side)
        except contract.ContractError as err:
            self.inputs.log_once(side, f'{side} control effort ignored: {err}')
            return
        self.joiner.add(side, stamp, current)

    def _compute(self, stamp: int, inputs: dict) -> JointState:
        sample, reference = inputs['filtered'], inputs['reference']
        self.last_sync_error = synchronisation_error(sample.position)
        if reference is None:
            self.mixer.reset()
            current = np.zeros(2)
        else:
            self.max_sync_error = max(self.max_sync_error, abs(self.last_sync_error))
            demand = np.array([inputs['left'], inputs['right']])
            current, _ = self.mixer.mix(demand, reference.position - sample.position,
                                        stamp * 1e-9)
        return contract.make_joint_state(stamp, effort=current)

    def _publish_status(self) -> None:
        status = DiagnosticStatus(name='synchroniser', hardware_id='segment_lift',
                                  level=DiagnosticStatus.OK, message='running')
        status.values = [KeyValue(key='sync_error', value=f'{self.last_sync_error:.6g}'),
                         KeyValue(key='max_sync_error', value=f'{self.max_sync_error:.6g}'),
                         KeyValue(key='method', value=str(self.params['method']))]
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self.pub_status.publish(array)


def main(args=None) -> int:
    return run_node(SynchroniserNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
