"""``smc_controller``: one cylinder's controller (``side:=left|right``), docs/design.md §5.3–5.4.

Adapter of :class:`core.stages.controller.ControllerStage`. Subscribes ``filtered/displacement``
and ``reference``; computes step k when it holds both stamped t_k and publishes
``<side>/control_effort`` (valve-current demand, A) with that stamp. A reference without
points (no motion authority) resets the controller and answers 0 A. The law is picked by
``method`` (pid | smc | proposed | proposed_dz; ``core/methods.py``); gains set live apply
from the next step. With ``adaptive: true`` the nominal model follows ``<side>/model``.
"""
from __future__ import annotations

from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from .. import contract
from ..core import methods
from ..core.adaptation import ADAPTATION_KEYS, ADAPTATION_PARAMETERS, AdaptationGuard
from ..core.stages.controller import ControllerStage
from ..core.stages.stamps import GATE_PARAMETERS, window_from
from . import _runtime
from ._runtime import Param, run_node
from ..core.stages.joiner import StampJoiner
from ._stamps import LoopInputs

PARAMETERS = (
    Param('side', 'left', 'which cylinder this controller drives: left|right', read_only=True),
) + ADAPTATION_PARAMETERS


class SMCControllerNode(Node):
    def __init__(self, node_name: str = 'smc_controller', **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        self.options = _runtime.declare_table(self, PARAMETERS)
        self.side = contract.check_side(self.options['side'])
        self.index = contract.side_index(self.side)
        self.params = _runtime.declare_table(self, methods.parameter_table())
        gate = _runtime.declare_table(self, GATE_PARAMETERS)
        self.stage = ControllerStage(self.params, self.side)
        self.guard = AdaptationGuard.from_params(self.options)
        self._problems = _runtime.ProblemLog(self)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.pub = self.create_publisher(JointState, contract.effort_topic(self.side),
                                         contract.LOOP_QOS)
        self.joiner = StampJoiner(('filtered', 'reference'), self._compute, self.pub.publish,
                                  window_from(gate, self.params['period']), self._now_ns)
        self.inputs = LoopInputs(self, self.joiner, self._problems,
                                 require=('position', 'velocity'))
        _runtime.bounded_subscription(self, Float64MultiArray, contract.model_topic(self.side),
                                      self._on_model, contract.LATCHED_QOS,
                                      contract.MAX_LOOP_MESSAGE_BYTES, self._problems)
        self.get_logger().info(f'{self.side} controller ready (method {self.params["method"]})')

    @property
    def controller(self):
        return self.stage.controller

    def _now_ns(self) -> int:
        return _runtime.now_ns(self)

    def _compute(self, stamp: int, inputs: dict) -> JointState:
        sample, ref = inputs['filtered'], inputs['reference']
        i = self.index
        side_ref = None if ref is None else (ref.position[i], ref.velocity[i],
                                             ref.acceleration[i])
        pair = None if ref is None else (sample.position, ref.position)
        demand = self.stage.step(sample.position[i], sample.velocity[i], side_ref,
                                 ref is not None and ref.effort is not None, pair)
        return contract.make_effort(stamp, self.side, demand)

    def _on_set_parameters(self, parameters) -> SetParametersResult:
        changed = {p.name: p.value for p in parameters}
        law = {k: v for k, v in changed.items() if k in methods.DEFAULTS}
        guard = {k: v for k, v in changed.items() if k in ADAPTATION_KEYS}
        try:
            AdaptationGuard.from_params({**self.guard.settings(), **guard})
        except ValueError as err:
            return SetParametersResult(successful=False, reason=str(err))
        result = _runtime.configure_live(self.stage.configure, law)
        if result.successful:
            self.params.update(law)
            self.options.update({k: v for k, v in changed.items() if k in self.options})
            self.guard.configure(guard)
        return result

    def _on_model(self, msg: Float64MultiArray) -> None:
        if not self.guard.adaptive:
            return
        try:
            theta = contract.read_model(msg)
        except contract.ContractError as err:
            self._problems.report('model', f'model ignored: {err}')
            return
        previous = self.stage.controller.model if hasattr(self.stage.controller, 'model') \
            else None
        outcome, text = self.guard.offer(self.stage, theta)
        if outcome == 'rejected':
            self._problems.report('model', text)
        elif outcome == 'fallback':
            self._problems.report('model_fallback', text)
        elif outcome == 'adopted':
            adopted = self.stage.controller.model
            if previous is None or self.guard.counts['adopted'] == 1 \
                    or abs(adopted.bb0 / previous.bb0 - 1.0) > 0.05:
                self.get_logger().info(f'switched to identified model {adopted} ({text})')


def main(args=None) -> int:
    return run_node(SMCControllerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
