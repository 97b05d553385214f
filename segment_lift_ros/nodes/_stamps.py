"""Joining loop inputs by header stamp, for deterministic lockstep and idempotent resends.

A loop node computes step k only when it holds every input stamped t_k (compared as integer
nanoseconds), computes each stamp at most once, and answers a repeated stamp (the plant
resends a measurement when a message was lost) with the output it already sent.
"""
from __future__ import annotations

from typing import Any, Callable, Iterable


class StampJoiner:
    """Collect named inputs per stamp; call ``compute(stamp, inputs)`` once all are present."""

    def __init__(self, names: Iterable[str], compute: Callable[[int, dict[str, Any]], Any],
                 publish: Callable[[Any], None], window: int = 64) -> None:
        self.names = tuple(names)
        self.compute = compute
        self.publish = publish
        self.window = window
        self._pending: dict[int, dict[str, Any]] = {}
        self._done: dict[int, Any] = {}
        self.last_stamp: int | None = None

    def add(self, name: str, stamp: int, value: Any) -> None:
        if stamp in self._done:
            if name == self.names[0]:
                self.publish(self._done[stamp])  # a resent driving input: answer again
            return
        if self.last_stamp is not None and stamp < self.last_stamp:
            return  # older than what we already computed: stale
        slot = self._pending.setdefault(stamp, {})
        slot[name] = value
        if len(slot) == len(self.names):
            del self._pending[stamp]
            output = self.compute(stamp, slot)
            self.last_stamp = stamp
            self._done[stamp] = output
            for old in [s for s in self._done if s < stamp][:-self.window or None]:
                del self._done[old]
            for old in [s for s in self._pending if s < stamp]:
                del self._pending[old]
            if output is not None:
                self.publish(output)
        elif len(self._pending) > self.window:
            del self._pending[min(self._pending)]

    def reset(self) -> None:
        self._pending.clear()
        self._done.clear()
        self.last_stamp = None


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
        node.create_subscription(JointState, contract.FILTERED_DISPLACEMENT, self._on_filtered,
                                 contract.LOOP_QOS)
        node.create_subscription(JointTrajectory, contract.REFERENCE, self._on_reference,
                                 contract.LOOP_QOS)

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
