"""``smc_controller``: one cylinder's controller (``side:=left|right``), DESIGN §5.3–5.4.

Subscribes ``filtered/displacement`` and ``reference``; computes step k when it holds both
stamped t_k and publishes ``<side>/control_effort`` (valve-current demand, A) with that stamp.
A reference without points (no motion authority) resets the controller and answers 0 A.
The law is picked by ``method`` (pid | smc | proposed | proposed_dz; see core/methods.py);
with ``adaptive: true`` the nominal model follows the identifier's ``<side>/model``.
"""
from __future__ import annotations

from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from .. import contract
from ..core import methods
from ._runtime import declare, run_node
from ._stamps import LoopInputs, StampJoiner


class SMCControllerNode(Node):
    def __init__(self, node_name: str = 'smc_controller', **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        self.side = contract.check_side(declare(self, 'side', 'left',
                                                'which cylinder this controller drives: left|right',
                                                read_only=True))
        self.index = contract.side_index(self.side)
        self.params = methods.declare_all(lambda *a: declare(self, *a))
        self.adaptive = declare(self, 'adaptive', False,
                                'follow the identifier\'s <side>/model (discrete eq. 7 -> eq. 16)')
        self.model_tolerance = declare(self, 'model_tolerance', 3.0,
                                       'adaptive: accept an identified model only if its '
                                       'velocity gain is within this factor of the nominal '
                                       'one and it integrates (-)', 1.0, 100.0)
        self.adapt_mode = declare(self, 'adapt_mode', 'gain',
                                  "adaptive: 'gain' takes the identified velocity gain "
                                  "bb0/aa1 and keeps the nominal bandwidth and damping (the "
                                  "hydraulic pole pair is poorly determined at 10 ms "
                                  "sampling); 'full' takes all of aa0, aa1, aa2, bb0")
        if self.adapt_mode not in ('gain', 'full'):
            raise ValueError(f"adapt_mode must be 'gain' or 'full', got {self.adapt_mode!r}")
        self.nominal = methods.nominal_model(self.params, self.side)
        self.demand_factor = methods.demand_gain_factor(self.params, self.side)
        self.controller = methods.build_controller(self.params, self.side)
        self.period = float(self.params['period'])
        self.last_demand = 0.0
        self._switches = 0
        self.pub = self.create_publisher(JointState, contract.effort_topic(self.side),
                                         contract.LOOP_QOS)
        self.joiner = StampJoiner(('filtered', 'reference'), self._compute, self.pub.publish)
        self.inputs = LoopInputs(self, self.joiner, require=('position', 'velocity'))
        self.create_subscription(Float64MultiArray, contract.model_topic(self.side),
                                 self._on_model, contract.LATCHED_QOS)
        self.get_logger().info(f'{self.side} controller ready (method {self.params["method"]})')

    def _compute(self, stamp: int, inputs: dict) -> JointState:
        sample, reference = inputs['filtered'], inputs['reference']
        i = self.index
        if reference is None:
            self.controller.reset()
            self.last_demand = 0.0
        else:
            self.last_demand = self.controller.update(
                float(sample.position[i]), float(sample.velocity[i]), float(reference.position[i]),
                float(reference.velocity[i]), float(reference.acceleration[i]), self.last_demand)
        return contract.make_effort(stamp, self.side, self.last_demand)

    def _on_model(self, msg: Float64MultiArray) -> None:
        if not self.adaptive:
            return
        try:
            theta = contract.read_model(msg)
            from ..core.model_conversion import discrete_to_continuous
            model = discrete_to_continuous(theta, self.period)
            if not hasattr(self.controller, 'set_model'):
                return
            from ..core.smc import NominalModel
            identified = NominalModel(float(model.aa0), float(model.aa1), float(model.aa2),
                                      float(model.bb0))
            identified = methods.adopt_identified(identified, self.nominal, self.adapt_mode,
                                                  self.demand_factor, self.model_tolerance)
            previous = self.controller.model
            self.controller.set_model(identified)
            change = abs(identified.bb0 / previous.bb0 - 1.0)
            if self._switches == 0 or change > 0.05:
                self.get_logger().info(
                    f'switched to identified model {identified} (velocity gain '
                    f'{identified.bb0 / identified.aa1 / self.demand_factor:.3g} m/(s·A))')
            self._switches += 1
        except (contract.ContractError, ValueError, ImportError) as err:
            self.inputs.log_once('model', f'model ignored: {err}')


def main(args=None) -> int:
    return run_node(SMCControllerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
