"""``displacement_filter``: causal spike rejection and Kalman estimate of both cylinders.

Adapter of :class:`core.stages.filter.FilterStage` (algorithm: ``core.filtering``).
Subscribes ``plant/displacement`` (raw positions), publishes ``filtered/displacement``
(position and velocity) — **exactly one output per input, with the input's header stamp**:
the lockstep loop waits for the valve command derived from each measurement, so a missing
output would stall it. A reading that cannot be used (NaN/inf = sensor dropout) yields the
filter's prediction for that stamp; a malformed message (wrong or missing joint names, wrong
lengths) or a stamp the stamp gate refuses (``core.stages.stamps``: extras between periods,
jumps beyond the window, backward stamps) gets no output and is counted. Tuning parameters set live apply from
the next sample.

``filter/status`` (DiagnosticArray, transient-local) reports every ``status_period`` of the
node clock: counts of accepted samples, rejected spikes, invalid samples and messages,
re-initialisations, and the last problem.
"""
from __future__ import annotations

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from sensor_msgs.msg import JointState

from segment_lift_ros import contract
from segment_lift_ros.core.stages.filter import (FILTER_PARAMETERS, PERIOD, RANGE_PARAMETERS,
                                                STATUS_PERIOD, FilterStage, filter_settings,
                                                status_content)
from segment_lift_ros.core.stages.stamps import GATE_PARAMETERS, window_from
from segment_lift_ros.nodes import _runtime
from segment_lift_ros.nodes._diagnostics import status_array

NODE_NAME = 'displacement_filter'

_LIVE_NAMES = tuple(p.name for p in FILTER_PARAMETERS + RANGE_PARAMETERS)


class DisplacementFilterNode(Node):
    """Thin adapter: JointState in, ``FilterStage.step``, JointState out."""

    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        values = _runtime.declare_table(self, FILTER_PARAMETERS + RANGE_PARAMETERS)
        fixed = _runtime.declare_table(self, (STATUS_PERIOD, PERIOD) + GATE_PARAMETERS)
        settings = filter_settings(values)
        self.stage = FilterStage(settings.config, window_from(fixed, fixed['period']),
                                 settings.position_range, settings.max_invalid)
        self._problems = _runtime.ProblemLog(self, hint=f'counts on {contract.FILTER_STATUS}')
        self._counts = dict(messages=0, published=0, invalid_messages=0, dropped_messages=0)
        self._reported: dict[str, int] = {}
        self._pub = self.create_publisher(JointState, contract.FILTERED_DISPLACEMENT,
                                          contract.LOOP_QOS)
        self._status_pub = self.create_publisher(DiagnosticArray, contract.FILTER_STATUS,
                                                 contract.LATCHED_QOS)
        _runtime.bounded_subscription(self, JointState, contract.PLANT_DISPLACEMENT,
                                      self._on_measurement, contract.LOOP_QOS,
                                      contract.MAX_LOOP_MESSAGE_BYTES, self._problems)
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self.create_timer(fixed['status_period'], self.publish_status)
        self.publish_status()
        self.get_logger().info(f'filtering {contract.PLANT_DISPLACEMENT} -> '
                               f'{contract.FILTERED_DISPLACEMENT} ({self.stage.config})')

    # --- parameters ----------------------------------------------------------------------

    def _values_with(self, parameters) -> dict:
        values = {n: self.get_parameter(n).value for n in _LIVE_NAMES}
        values.update({p.name: p.value for p in parameters if p.name in values})
        return values

    def _validate_parameters(self, parameters) -> SetParametersResult:
        try:
            filter_settings(self._values_with(parameters))
        except (ValueError, TypeError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, parameters) -> None:
        if self.stage.apply(filter_settings(self._values_with([]))):
            self.get_logger().info(f'filter reconfigured: {self.stage.config}')

    # --- the loop ------------------------------------------------------------------------

    def _on_measurement(self, msg: JointState) -> None:
        self._counts['messages'] += 1
        try:
            stamp_ns = contract.stamp_to_ns(msg.header.stamp)
            if stamp_ns < 0:
                raise ValueError(f'negative stamp {stamp_ns} ns')
        except Exception as exc:  # noqa: BLE001 - a node never crashes on a message
            self._counts['dropped_messages'] += 1
            self._problems.report('bad_stamp', f'dropped a message with an unusable stamp: {exc}')
            return
        reading = self._reading(msg)
        if reading is None:
            return
        try:
            estimate = self.stage.step(stamp_ns, *reading, _runtime.now_ns(self))
        except Exception as exc:  # noqa: BLE001 - still answer this stamp
            self._problems.report('internal', f'filter step failed, publishing the estimate: '
                                  f'{exc!r}')
            estimate = self.stage.estimate()
        for kind, text in self.stage.drain_problems():
            self._problems.report(kind, text)
        if estimate is None:
            return                      # a refused stamp: not a step of the loop
        position, velocity = estimate
        out = contract.make_joint_state(stamp_ns, position=position, velocity=velocity)
        out.header.frame_id = msg.header.frame_id
        self._pub.publish(out)
        self._counts['published'] += 1

    def _reading(self, msg: JointState) -> tuple[np.ndarray, np.ndarray] | None:
        """(positions m, valid mask) of a raw message; None for a malformed one (refused:
        not a step). Non-finite readings are a sensor dropout: the prediction answers."""
        try:
            sample = contract.read_joint_state(
                msg, require=('position',), allow_nonfinite=('position', 'velocity', 'effort'))
        except contract.ContractError as exc:
            self._counts['invalid_messages'] += 1
            self._problems.report('malformed', f'refused a malformed '
                                  f'{contract.PLANT_DISPLACEMENT}: {exc}')
            return None
        valid = np.isfinite(sample.position)
        if not valid.all():
            bad = [contract.JOINT_NAMES[i] for i in np.flatnonzero(~valid)]
            self._problems.report('dropout', f'non-finite displacement of {bad} (sensor '
                                  'dropout): publishing the prediction')
        return sample.position, valid

    # --- status --------------------------------------------------------------------------

    @property
    def counts(self) -> dict[str, int]:
        """Totals since start: messages, published, accepted, rejected, invalid, ..."""
        return self.stage.counts(self._counts)

    def publish_status(self) -> None:
        totals = self.counts
        level, message, values = status_content(self.stage, totals, self._reported,
                                                self._problems.last, contract.JOINT_NAMES)
        self._reported = totals
        self._status_pub.publish(status_array(self.get_fully_qualified_name(), 'segment_lift',
                                              level, message, values,
                                              self.get_clock().now().to_msg()))


def main(args=None) -> int:
    return _runtime.run_node(DisplacementFilterNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
