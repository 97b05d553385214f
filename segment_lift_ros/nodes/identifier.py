"""``identifier``: online identification of model (7) per cylinder (docs/design.md §5.2).

Adapter of :class:`core.stages.identifier.IdentifierStage`. Subscribes
``filtered/displacement`` (position) and ``valve_command`` (effort = valve current in A,
header stamp = the measurement it answers); the stage pairs them by stamp and steps one
estimator (``core.identification``) per side. Every ``publish_period`` of measurement time
each side is validated and, only if it passes, ``<side>/model`` = [a1, a2, a3, b1, d] is
published with LATCHED_QOS so a controller that starts late still gets the last good model.
``identification/status`` reports per side: innovation RMS, σ̂², trace P, excitation, fit,
valid flag and reason. The estimator settings are fixed at start; the publishing rules apply
live.
"""
from __future__ import annotations

import math

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from segment_lift_ros import contract
from segment_lift_ros.core.identification import METHODS, ArxStructure, EstimatorConfig
from segment_lift_ros.core.model_conversion import ValidityLimits
from segment_lift_ros.core.stages.identifier import IdentifierStage, PublishRules
from segment_lift_ros.nodes import _runtime
from segment_lift_ros.nodes._runtime import Param

NODE_NAME = 'identifier'

ESTIMATOR_PARAMETERS = (
    Param('method', 'improved', "estimator: 'rls' (RLS with forgetting factor), 'bcrls' "
          "(bias-compensated) or 'improved' (the paper's moving-window-mean BCRLS-FF)",
          read_only=True),
    Param('forgetting_factor', 0.999, 'forgetting factor λ; memory 1/(1-λ) samples', '-',
          0.9, 1.0, read_only=True),
    Param('window', 20, 'moving-window mean length of the improved method (samples)', '-',
          1, 1000, read_only=True),
    Param('na', 3, 'output lags of the model (samples); eq. 7 has 3', '-', 1, 10,
          read_only=True),
    Param('nb', 1, 'input taps of the model; eq. 7 has 1', '-', 1, 10, read_only=True),
    Param('delay', 1, 'input delay (samples); eq. 7 has 1', '-', 1, 50, read_only=True),
    Param('estimate_d', True, 'estimate the constant disturbance d of eq. 7 (m per sample)',
          read_only=True),
    Param('p0', 1e10, 'initial covariance P(0) = p0·I (regressor input in units of u_scale)',
          '-', 1e-3, 1e12, read_only=True),
    Param('u_scale', 0.04, 'input scaling of the regressor; the rated valve current', 'A',
          1e-6, 10.0, read_only=True),
    Param('outlier_threshold', 0.0, 'reject a sample whose innovation exceeds this many '
          'running innovation RMS; 0 = off (the filter node already rejects spikes)', '-',
          0.0, 100.0, read_only=True),
    Param('min_input_std', 1e-4, 'learning pauses while the valve current standard deviation '
          'over excitation_window is below this; 0 = always learn', 'A', 0.0, 0.04,
          read_only=True),
    Param('excitation_window', 100, 'samples over which the input excitation is measured',
          '-', 1, 100000, read_only=True),
    Param('dead_zone_left', 0.0, 'valve dead zone removed from the left command before '
          'identification: sign(u)·max(|u|-dz, 0), so b1 is per ampere beyond the dead zone '
          'as velocity_gain; 0 = identify on the command itself', 'A', 0.0, 0.04,
          read_only=True),
    Param('dead_zone_right', 0.0, 'the same for the right valve', 'A', 0.0, 0.04,
          read_only=True),
)
# Publishing and validity rules: applied live.
PUBLISH_PARAMETERS = (
    Param('min_samples', 500, 'learnt samples before a model may be published', '-',
          0, 10_000_000),
    Param('publish_period', 1.0, 'period of the validity check, model and status '
          '(measurement time)', 's', 0.01, 3600.0),
    Param('sample_period', 0.01, 'sample period of filtered/displacement; gaps longer than '
          '1.5 periods restart the regressors', 's', 1e-4, 10.0),
    Param('fit_window', 500, 'samples of the free-run fit check', '-', 20, 1_000_000),
    Param('min_fit', 0.5, 'smallest free-run simulation fit 1-|y-ŷ|/|y-mean y| to publish',
          '-', -1e6, 1.0),
    Param('max_pole_radius', 0.999, 'largest |z| of a non-integrating pole', '-', 0.0, 1.0),
    Param('integrator_tol', 0.05, '|ln z|/dt below which a pole is the integrator', 'rad/s',
          0.0, 100.0),
    Param('min_b1', 0.0, 'smallest b1 to publish; positive current lifts', 'm/(A·sample)',
          0.0, 1e6),
    Param('min_damping', 0.0, 'smallest damping ratio of a complex pole pair of the '
          'continuous model to publish; 0 = no limit', '-', 0.0, 1.0),
)


class IdentifierNode(Node):
    """Thin adapter: measurements and valve commands in, ``IdentifierStage``, models out."""

    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        est = _runtime.declare_table(self, ESTIMATOR_PARAMETERS)
        self._values = _runtime.declare_table(self, PUBLISH_PARAMETERS)
        if est['method'] not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {est['method']!r}")
        self.structure = ArxStructure(na=est['na'], nb=est['nb'], delay=est['delay'],
                                      estimate_d=est['estimate_d'])
        self.config = EstimatorConfig(
            structure=self.structure, forgetting_factor=est['forgetting_factor'],
            window=est['window'], p0=est['p0'], u_scale=est['u_scale'],
            outlier_threshold=est['outlier_threshold'] or None,
            min_input_std=est['min_input_std'] or None,
            excitation_window=est['excitation_window'])
        self.method = est['method']
        self.stage = IdentifierStage(self.method, self.config,
                                     np.array([est['dead_zone_left'], est['dead_zone_right']]),
                                     self._rules(self._values))
        self._problems = _runtime.ProblemLog(
            self, hint=f'see {contract.IDENTIFICATION_STATUS}')
        self._invalid_messages = 0
        self._model_pubs = {side: self.create_publisher(
            Float64MultiArray, contract.model_topic(side), contract.LATCHED_QOS)
            for side in contract.SIDES}
        self._status_pub = self.create_publisher(DiagnosticArray, contract.IDENTIFICATION_STATUS,
                                                 contract.LATCHED_QOS)
        self.create_subscription(JointState, contract.FILTERED_DISPLACEMENT,
                                 self._on_measurement, contract.LOOP_QOS)
        self.create_subscription(JointState, contract.VALVE_COMMAND, self._on_command,
                                 contract.LOOP_QOS)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.get_logger().info(f'identifying {self.method} {self.structure} '
                               f'λ={self.config.forgetting_factor} on '
                               f'{contract.FILTERED_DISPLACEMENT} + {contract.VALVE_COMMAND}')

    @staticmethod
    def _rules(v: dict) -> PublishRules:
        limits = ValidityLimits(max_pole_radius=v['max_pole_radius'],
                                integrator_tol=v['integrator_tol'], min_b1=v['min_b1'],
                                min_fit=v['min_fit'], min_damping=v['min_damping'])
        return PublishRules(min_samples=v['min_samples'], publish_period=v['publish_period'],
                            sample_period=v['sample_period'], fit_window=v['fit_window'],
                            limits=limits)

    def _on_set_parameters(self, parameters) -> SetParametersResult:
        values = dict(self._values)
        values.update({p.name: p.value for p in parameters if p.name in values})
        try:
            if any(isinstance(v, float) and not math.isfinite(v) for v in values.values()):
                raise ValueError('publishing parameters must be finite')
            rules = self._rules(values)
        except (TypeError, ValueError) as err:
            return SetParametersResult(successful=False, reason=str(err))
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

    def _on_measurement(self, msg: JointState) -> None:
        sample = self._read(msg, 'position', contract.FILTERED_DISPLACEMENT)
        if sample is not None:
            self.stage.measurement(sample.stamp_ns, sample.position)
            self._after_input()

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
            statuses.append(self._status(verdict))
        array = DiagnosticArray(status=statuses)
        array.header.stamp = (contract.ns_to_stamp(stamp_ns) if stamp_ns is not None
                              else self.get_clock().now().to_msg())
        self._status_pub.publish(array)

    def _status(self, verdict) -> DiagnosticStatus:
        side = self.stage.sides[verdict.side]
        est = side.estimator
        st = est.state
        status = DiagnosticStatus(name=f'{self.get_fully_qualified_name()}/{verdict.side}',
                                  hardware_id='segment_lift')
        status.level = DiagnosticStatus.OK if verdict.valid else DiagnosticStatus.WARN
        status.message = 'model published' if verdict.valid else verdict.reason
        values = [('method', self.method), ('valid', str(verdict.valid).lower()),
                  ('reason', verdict.reason), ('samples', str(est.learnt_samples)),
                  ('gated', str(st.gated)), ('outliers', str(st.outliers)),
                  ('p_resets', str(st.p_resets)), ('published', str(side.published)),
                  ('innovation_rms', f'{math.sqrt(st.innovation_ms):.6g}'),
                  ('sigma2', f'{est.sigma2:.6g}'), ('trace_p', f'{est.trace_p:.6g}'),
                  ('excitation', f'{est.excitation():.6g}'), ('fit', f'{verdict.fit:.4f}')]
        if verdict.model is not None:
            values += [(k, f'{v:.9g}') for k, v in zip(contract.MODEL_FIELDS, verdict.model)]
        values += [(k, str(v)) for k, v in self.counts.items()]
        values.append(('last_problem', self._problems.last))
        status.values = [KeyValue(key=k, value=v) for k, v in values]
        return status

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
