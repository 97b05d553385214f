"""``identifier``: online identification of model (7) per cylinder (docs/design.md §5.2).

Adapter of :class:`core.stages.identifier.IdentifierStage`. Subscribes
``filtered/displacement`` (position), ``valve_command`` (effort = valve current in A, stamp =
the measurement it answers) and ``reference`` (the instrument of method ``motion``); the stage
pairs them by stamp and steps one estimator per side. Every ``publish_period`` of measurement
time each side is validated and, only if it passes, ``<side>/model`` = [a1, a2, a3, b1, d] is
published latched, so a controller that starts late still gets the last good model.
``identification/progress`` (``progress_topic``) says ``ready`` once both loop inputs have
matched, then echoes each measurement's stamp, so a lockstep plant can wait for the
identifier as it waits for the recorder.
``identification/status`` reports per side the estimator's figures, valid flag and reason.
Estimator settings are fixed at start; dead zones, flow gains and publishing rules apply live.
"""
from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, Header
from trajectory_msgs.msg import JointTrajectory

from segment_lift_ros import contract, fast_messages, names
from segment_lift_ros.core.stages.identifier import (ESTIMATOR_PARAMETERS, LIVE_KEYS, MOTION,
                                                    PROGRESS_PARAMETERS, PUBLISH_PARAMETERS,
                                                    live_settings, side_status,
                                                    stage_from_parameters)
from segment_lift_ros.nodes import _diagnostics, _runtime

NODE_NAME = 'identifier'
READY_LOOK_PERIOD = 0.1     # s (steady clock): how often the inputs' matching is looked at
INPUT_DEPTH = 200           # reader history of the loop inputs (2 s at 100 Hz)


class IdentifierNode(Node):
    """Thin adapter: measurements and valve commands in, ``IdentifierStage``, models out."""

    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        est = _runtime.declare_table(self, ESTIMATOR_PARAMETERS)
        self._values = _runtime.declare_table(self, PUBLISH_PARAMETERS)
        self.stage = stage_from_parameters(est, self._values)
        self._live = {k: est[k] for k in LIVE_KEYS}
        self.method = est['method']
        self._problems = _runtime.ProblemLog(
            self, hint=f'see {contract.IDENTIFICATION_STATUS}')
        self._invalid_messages = 0
        self._model_pubs = {side: self.create_publisher(
            Float64MultiArray, contract.model_topic(side), contract.LATCHED_QOS)
            for side in contract.SIDES}
        self._status_pub = self.create_publisher(DiagnosticArray, contract.IDENTIFICATION_STATUS,
                                                 contract.LATCHED_QOS)
        progress = _runtime.declare_table(self, PROGRESS_PARAMETERS)['progress_topic']
        self._progress_pub = (self.create_publisher(Header, progress, contract.LATCHED_QOS)
                              if progress else None)
        # a deeper reader history than LOOP_QOS's 10: beside a lockstep loop that runs up to
        # pace_lag (20) steps ahead, a backlog of more than 10 lost samples (the first model
        # came 26.2-31.2 s into adaptive_loaded; with this depth 26.19 s in 4 of 4 runs)
        inputs = contract.qos_profile(names.QosSpec(depth=INPUT_DEPTH))
        self._inputs = [_runtime.bounded_subscription(
            self, JointState, topic, callback, inputs, contract.MAX_LOOP_MESSAGE_BYTES,
            self._problems)
            for topic, callback in ((contract.FILTERED_DISPLACEMENT, self._on_measurement),
                                    (contract.VALVE_COMMAND, self._on_command))]
        self._matched_looks = 0
        self._ready_timer = (self.create_timer(READY_LOOK_PERIOD, self._announce_when_matched,
                                               clock=Clock(clock_type=ClockType.STEADY_TIME))
                             if self._progress_pub is not None else None)
        _runtime.bounded_subscription(self, JointTrajectory, contract.REFERENCE,
                                      self._on_reference, inputs,
                                      contract.MAX_LOOP_MESSAGE_BYTES, self._problems)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        c = self.stage.config
        what = (f'velocity gain (reference as instrument, dead zones '
                f'{self.stage.dead_zone.tolist()} / {self.stage.retract_dead_zone.tolist()} A)'
                if self.method == MOTION else f'{c.structure} λ={c.forgetting_factor}')
        self.get_logger().info(f'identifying {self.method} {what} on '
                               f'{contract.FILTERED_DISPLACEMENT} + {contract.VALVE_COMMAND}')

    def _on_set_parameters(self, parameters) -> SetParametersResult:
        """Dead zones, flow gains (commissioning) and publishing rules apply live."""
        changed = {p.name: p.value for p in parameters}
        live = {k: v for k, v in changed.items() if k in LIVE_KEYS}
        values = {**self._values, **{k: v for k, v in changed.items() if k in self._values}}
        try:
            dead_zones, rules = live_settings({**self._live, **live}, values)
        except (TypeError, ValueError) as err:
            return SetParametersResult(successful=False, reason=str(err))
        if live:
            self.stage.set_dead_zones(dead_zones)
            self._live.update(live)
        self._values = values
        self.stage.set_rules(rules)
        return SetParametersResult(successful=True)

    # --- inputs --------------------------------------------------------------------------

    def _read(self, msg: JointState, field: str, topic: str):
        try:
            return contract.read_joint_state(msg, require=(field,))
        except contract.ContractError as exc:
            self._invalid_messages += 1
            self._problems.report(f'bad_{field}', f'ignored a malformed {topic}: {exc}')
            return None

    def _on_command(self, msg: JointState) -> None:
        sample = self._read(msg, 'effort', contract.VALVE_COMMAND)
        if sample is not None:
            self.stage.command(sample.stamp_ns, sample.effort)
            self._after_input()

    def _on_reference(self, msg: JointTrajectory) -> None:
        try:
            ref = contract.read_reference(msg)
        except contract.ContractError as exc:
            self._invalid_messages += 1
            self._problems.report('bad_reference', f'ignored a malformed reference: {exc}')
            return
        stamp = contract.stamp_to_ns(msg.header.stamp)
        if ref is None or ref.effort is not None:       # no authority, or an open-loop stimulus
            self.stage.reference(stamp, None)
        else:
            self.stage.reference(stamp, ref.velocity, ref.acceleration)

    def _on_measurement(self, msg: JointState) -> None:
        sample = self._read(msg, 'position', contract.FILTERED_DISPLACEMENT)
        if sample is not None:
            self.stage.measurement(sample.stamp_ns, sample.position)
            self._after_input()
        if self._progress_pub is not None and self._ready_timer is None:
            # taken in, used or refused: a run of refused estimates must not hold the plant
            self._progress_pub.publish(fast_messages.header(contract.stamp_to_ns(
                msg.header.stamp)))

    def _announce_when_matched(self) -> None:
        """``ready`` on the progress topic once both loop inputs have had a publisher at two
        looks in a row (a plant pacing on it runs ``pace_lag`` steps at once, and a reader
        that matches after them would have nothing to echo); then the echoes begin."""
        matched = all(sub.get_publisher_count() > 0 for sub in self._inputs)
        self._matched_looks = self._matched_looks + 1 if matched else 0
        if self._matched_looks >= 2:
            self._ready_timer.cancel()
            self.destroy_timer(self._ready_timer)
            self._ready_timer = None
            self._progress_pub.publish(Header(frame_id=names.PROGRESS_READY))

    def _after_input(self) -> None:
        for kind, text in self.stage.drain_problems():
            self._problems.report(kind, text)
        due = self.stage.take_due()
        if due is not None:
            self.check_and_publish(due)

    # --- publishing ------------------------------------------------------------------------

    def check_and_publish(self, stamp_ns: int | None = None) -> None:
        """Validate both sides, publish the valid models, publish the status."""
        statuses = []
        for verdict in self.stage.check():
            if verdict.valid:
                self._model_pubs[verdict.side].publish(contract.make_model(verdict.model))
            level, message, values = side_status(self.stage, verdict, self.counts,
                                                 self._problems.last)
            statuses.append(_diagnostics.status(
                f'{self.get_fully_qualified_name()}/{verdict.side}', 'segment_lift', level,
                message, values))
        stamp = (contract.ns_to_stamp(stamp_ns) if stamp_ns is not None
                 else self.get_clock().now().to_msg())
        self._status_pub.publish(_diagnostics.array_of(statuses, stamp))

    @property
    def counts(self) -> dict[str, int]:
        return dict(self.stage.counts, invalid_messages=self._invalid_messages)

    def estimator(self, side: str):
        """The side's estimator (for tests and tools)."""
        return self.stage.sides[contract.check_side(side)].estimator


def main(args=None) -> int:
    return _runtime.run_node(IdentifierNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
