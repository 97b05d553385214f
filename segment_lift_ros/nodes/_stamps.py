"""The loop subscriptions of the controllers and the synchroniser, feeding a stamp joiner.

The joining itself (one computation per stamp, resends answered, the stamp gate) is
``core.stages.joiner.StampJoiner``.
"""
from __future__ import annotations

from ..core.stages.joiner import StampJoiner


class LoopInputs:
    """Subscribes a loop node to ``filtered/displacement`` and ``reference`` for a joiner.

    Both controllers and the synchroniser need the same two inputs of step k; malformed
    messages are counted and logged (rate-limited) by the node's problem log and dropped
    (the plant's resend fills the gap).
    """

    def __init__(self, node, joiner: StampJoiner, problems,
                 require: tuple[str, ...] = ('position',)):
        from sensor_msgs.msg import JointState
        from trajectory_msgs.msg import JointTrajectory

        from .. import contract
        self._contract, self._joiner, self._require = contract, joiner, require
        self._problems = problems
        from ._runtime import bounded_subscription
        for msg_type, topic, callback in ((JointState, contract.FILTERED_DISPLACEMENT,
                                           self._on_filtered),
                                          (JointTrajectory, contract.REFERENCE,
                                           self._on_reference)):
            bounded_subscription(node, msg_type, topic, callback, contract.LOOP_QOS,
                                 contract.MAX_LOOP_MESSAGE_BYTES, problems)

    def _on_filtered(self, msg) -> None:
        try:
            sample = self._contract.read_joint_state(msg, require=self._require)
        except self._contract.ContractError as err:
            self._problems.report('filtered', f'{self._contract.FILTERED_DISPLACEMENT} '
                                  f'ignored: {err}')
            return
        self._joiner.add('filtered', sample.stamp_ns, sample)

    def _on_reference(self, msg) -> None:
        try:
            reference = self._contract.read_reference(msg)
        except self._contract.ContractError as err:
            self._problems.report('reference', f'{self._contract.REFERENCE} ignored: {err}')
            return
        self._joiner.add('reference', self._contract.stamp_to_ns(msg.header.stamp), reference)
