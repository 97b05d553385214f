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
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from sensor_msgs.msg import JointState

from segment_lift_ros import contract
from segment_lift_ros.core.filtering import KalmanConfig, Outcome
from segment_lift_ros.core.stages.filter import (FILTER_PARAMETERS, PERIOD, RANGE_PARAMETERS,
                                                STATUS_PERIOD, FilterStage)
from segment_lift_ros.core.stages.stamps import GATE_PARAMETERS, window_from
from segment_lift_ros.nodes import _runtime

NODE_NAME = 'displacement_filter'

_FILTER_NAMES = frozenset(p.name for p in FILTER_PARAMETERS)


class DisplacementFilterNode(Node):
    """Thin adapter: JointState in, ``FilterStage.step``, JointState out."""

    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        values = _runtime.declare_table(self, FILTER_PARAMETERS)
        fixed = _runtime.declare_table(self, (STATUS_PERIOD, PERIOD) + GATE_PARAMETERS)
        limits = _runtime.declare_table(self, RANGE_PARAMETERS)
        self.stage = FilterStage(KalmanConfig(**values), window_from(fixed, fixed['period']),
                                 (limits['position_min'], limits['position_max']),
                                 limits['max_invalid'])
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

    def _config_with(self, parameters) -> KalmanConfig:
        values = {p.name: self.get_parameter(p.name).value for p in FILTER_PARAMETERS}
        values.update({p.name: p.value for p in parameters if p.name in values})
        return KalmanConfig(**values)

    def _validate_parameters(self, parameters) -> SetParametersResult:
        try:
            self._config_with(parameters)
            low, high = self._range_with(parameters)
            if not low < high:
                raise ValueError(f'position_min {low} must be below position_max {high}')
        except (ValueError, TypeError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _range_with(self, parameters) -> tuple[float, float]:
        values = {p.name: p.value for p in parameters}
        return tuple(float(values.get(n, self.get_parameter(n).value))
                     for n in ('position_min', 'position_max'))

    def _apply_parameters(self, parameters) -> None:
        if any(p.name in _FILTER_NAMES for p in parameters):
            self.stage.configure(self._config_with([]))
            self.get_logger().info(f'filter reconfigured: {self.stage.config}')
        self.stage.position_range = self._range_with([])
        self.stage.max_invalid = int(self.get_parameter('max_invalid').value)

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
            estimate = self.stage.step(stamp_ns, *reading, self.get_clock().now().nanoseconds)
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
        totals = dict(self._counts, repeated_stamps=self.stage.repeated_stamps,
                      time_resets=self.stage.time_resets,
                      refused_stamps=self.stage.gate.refused_total)
        totals.update({k: int(v.sum()) for k, v in self.stage.per_cylinder.items()})
        return totals

    def publish_status(self) -> None:
        totals = self.counts
        new = {k: v - self._reported.get(k, 0) for k, v in totals.items()}
        self._reported = totals
        trouble = [f'{new[k]} {label}' for k, label in (
            ('rejected', 'rejected spikes'), ('invalid', 'invalid samples'),
            ('invalid_messages', 'malformed messages'), ('reinitialised', 're-initialisations'),
            ('dropped_messages', 'dropped messages'), ('time_resets', 'time resets'),
            ('refused_stamps', 'refused stamps'))
            if new[k] > 0]
        dropout = bool(np.any(self.stage.last_outcome == Outcome.INVALID))
        status = DiagnosticStatus(name=self.get_fully_qualified_name(),
                                  hardware_id='segment_lift')
        if trouble or dropout:
            status.level = DiagnosticStatus.WARN
            status.message = ('since last status: ' + ', '.join(trouble) if trouble
                              else 'sensor dropout')
        else:
            status.level = DiagnosticStatus.OK
            status.message = 'ok' if totals['messages'] else 'waiting for measurements'
        values = [(k, str(v)) for k, v in totals.items()]
        for name, array in self.stage.per_cylinder.items():
            values += [(f'{name}_{joint}', str(int(n)))
                       for joint, n in zip(contract.JOINT_NAMES, array)]
        f = self.stage.kalman
        values += [(f'position_{j}', f'{p:.6f}') for j, p in zip(contract.JOINT_NAMES, f.position)]
        values += [(f'velocity_{j}', f'{v:.6f}') for j, v in zip(contract.JOINT_NAMES, f.velocity)]
        values += [('position_std', ' '.join(f'{s:.3g}' for s in f.position_std)),
                   ('last_problem', self._problems.last)]
        status.values = [KeyValue(key=k, value=v) for k, v in values]
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self._status_pub.publish(array)


def main(args=None) -> int:
    return _runtime.run_node(DisplacementFilterNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
