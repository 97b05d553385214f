"""``identifier``: online identification of model (7) per cylinder (paper §3.2, DESIGN §5.2).

Subscribes ``filtered/displacement`` (position, LOOP_QOS) and ``valve_command`` (effort =
valve current in A, header stamp = the measurement it answers; applied from that stamp to the
next sample). The sample pairs are ``(y(k), u(k−1))``: the output at t_k and the current
commanded at t_{k−1}. A measurement is learnt from once the command for t_{k−1} is in — or
the next measurement has arrived (command lost: the latest earlier command was held) — so
the pairing does not depend on which topic is delivered first.

One estimator (``core.identification``) per side. Every ``publish_period`` (measurement
time) each side is checked (``core.model_conversion.model_is_valid``: enough samples, stable
poles with at most one integrator, convertible to eq. 16, b1 > 0, free-run fit over the last
``fit_window`` samples) and, only if it passes, ``<side>/model`` = [a1, a2, a3, b1, d] is
published with LATCHED_QOS so a controller that starts late still gets the last good model.
``identification/status`` (DiagnosticArray) reports per side: innovation RMS, σ̂², trace P,
excitation, fit, valid flag and reason.

A gap in the measurement stamps (> 1.5 sample periods) or time going backwards restarts the
regressor history (θ and P are kept; a backward jump also clears the command buffer).
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from segment_lift_ros import contract
from segment_lift_ros.core.identification import (METHODS, ArxStructure, EstimatorConfig,
                                                  effective_current, make_estimator,
                                                  simulation_fit)
from segment_lift_ros.core.model_conversion import ValidityLimits, model_is_valid
from segment_lift_ros.nodes import _runtime

NODE_NAME = 'identifier'

# Estimator settings, read once (read-only): name, default, description, low, high.
ESTIMATOR_PARAMETERS = (
    ('method', 'improved', "estimator: 'rls' (RLS with forgetting factor), 'bcrls' "
     "(bias-compensated) or 'improved' (the paper's moving-window-mean BCRLS-FF)"),
    ('forgetting_factor', 0.999, 'forgetting factor λ (-); memory 1/(1-λ) samples', 0.9, 1.0),
    ('window', 20, 'moving-window mean length of the improved method (samples)', 1, 1000),
    ('na', 3, 'output lags of the model (samples); eq. 7 has 3', 1, 10),
    ('nb', 1, 'input taps of the model; eq. 7 has 1', 1, 10),
    ('delay', 1, 'input delay (samples); eq. 7 has 1', 1, 50),
    ('estimate_d', True, 'estimate the constant disturbance d of eq. 7 (m per sample)'),
    ('p0', 1e10, 'initial covariance P(0) = p0·I (1/regressor², regressor input in units of '
     'u_scale)', 1e-3, 1e12),
    ('u_scale', 0.04, 'input scaling of the regressor (A); the rated valve current',
     1e-6, 10.0),
    ('outlier_threshold', 0.0, 'reject a sample whose innovation exceeds this many running '
     'innovation RMS (-); 0 = off (the filter node already rejects spikes)', 0.0, 100.0),
    ('min_input_std', 1e-4, 'learning pauses while the valve current standard deviation '
     'over excitation_window is below this (A); 0 = always learn', 0.0, 0.04),
    ('excitation_window', 100, 'samples over which the input excitation is measured', 1, 100000),
    ('dead_zone_left', 0.0, 'valve dead zone removed from the left command before '
     'identification (A): sign(u)·max(|u|-dz, 0), so b1 is per ampere beyond the dead zone '
     'as velocity_gain; 0 = identify on the command itself', 0.0, 0.04),
    ('dead_zone_right', 0.0, 'the same for the right valve (A)', 0.0, 0.04),
)
# Publishing and validity, changeable live: name, default, description, low, high.
PUBLISH_PARAMETERS = (
    ('min_samples', 500, 'learnt samples before a model may be published', 0, 10_000_000),
    ('publish_period', 1.0, 'period of the validity check, model and status (s of '
     'measurement time)', 0.01, 3600.0),
    ('sample_period', 0.01, 'sample period of filtered/displacement (s); gaps longer than '
     '1.5 periods restart the regressors', 1e-4, 10.0),
    ('fit_window', 500, 'samples of the free-run fit check (samples)', 20, 1_000_000),
    ('min_fit', 0.5, 'smallest free-run simulation fit 1-|y-ŷ|/|y-mean y| to publish (-)',
     -1e6, 1.0),
    ('max_pole_radius', 0.999, 'largest |z| of a non-integrating pole (-)', 0.0, 1.0),
    ('integrator_tol', 0.05, '|ln z|/dt below which a pole is the integrator (rad/s)',
     0.0, 100.0),
    ('min_b1', 0.0, 'smallest b1 to publish (m/A per sample); positive current lifts',
     0.0, 1e6),
    ('min_damping', 0.0, 'smallest damping ratio of a complex pole pair of the continuous '
     'model to publish (-); 0 = no limit', 0.0, 1.0),
)
_PUBLISH_NAMES = frozenset(spec[0] for spec in PUBLISH_PARAMETERS)


@dataclass
class _Side:
    """One cylinder's estimator and the recent (y(k), u(k−1)) pairs for the fit check."""

    estimator: object
    recent: deque = field(default_factory=deque)
    valid: bool = False
    reason: str = 'waiting for samples'
    fit: float = float('nan')
    published: int = 0


class IdentifierNode(Node):
    """Thin adapter: pairs measurement and valve command by stamp, steps the estimators,
    publishes validated models and diagnostics."""

    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        est = {spec[0]: _runtime.declare(self, *spec, read_only=True)
               for spec in ESTIMATOR_PARAMETERS}
        self._values = _runtime.declare_many(self, PUBLISH_PARAMETERS)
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
        self.dead_zone = np.array([est['dead_zone_left'], est['dead_zone_right']])
        self._sides = {side: self._new_side() for side in contract.SIDES}
        self._commands: deque[tuple[int, np.ndarray]] = deque(maxlen=256)
        self._pending: deque[tuple[int, np.ndarray]] = deque()
        self._last_stamp: int | None = None       # stamp of the last learnt measurement
        self._last_check: int | None = None
        self._counts = dict(measurements=0, commands=0, learnt=0, invalid_messages=0,
                            gaps=0, time_resets=0, commands_missing=0)
        self._logged: set[str] = set()
        self._last_problem = ''

        self._model_pubs = {side: self.create_publisher(
            Float64MultiArray, contract.model_topic(side), contract.LATCHED_QOS)
            for side in contract.SIDES}
        self._status_pub = self.create_publisher(DiagnosticArray, contract.IDENTIFICATION_STATUS,
                                                 contract.LATCHED_QOS)
        self.create_subscription(JointState, contract.FILTERED_DISPLACEMENT,
                                 self._on_measurement, contract.LOOP_QOS)
        self.create_subscription(JointState, contract.VALVE_COMMAND, self._on_command,
                                 contract.LOOP_QOS)
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        self.get_logger().info(f'identifying {self.method} {self.structure} '
                               f'λ={self.config.forgetting_factor} on '
                               f'{contract.FILTERED_DISPLACEMENT} + {contract.VALVE_COMMAND}')

    def _new_side(self) -> _Side:
        return _Side(make_estimator(self.method, self.config),
                     deque(maxlen=self._values['fit_window']))

    # --- parameters ----------------------------------------------------------------------

    @property
    def limits(self) -> ValidityLimits:
        v = self._values
        return ValidityLimits(max_pole_radius=v['max_pole_radius'],
                              integrator_tol=v['integrator_tol'], min_b1=v['min_b1'],
                              min_fit=v['min_fit'], min_damping=v['min_damping'])

    def _validate_parameters(self, parameters) -> SetParametersResult:
        for p in parameters:
            if p.name in _PUBLISH_NAMES and isinstance(p.value, (int, float)) \
                    and not math.isfinite(p.value):
                return SetParametersResult(successful=False, reason=f'{p.name} must be finite')
        return SetParametersResult(successful=True)

    def _apply_parameters(self, parameters) -> None:
        for p in parameters:
            if p.name in _PUBLISH_NAMES:
                self._values[p.name] = p.value
                if p.name == 'fit_window':
                    for side in self._sides.values():
                        side.recent = deque(side.recent, maxlen=p.value)

    # --- inputs --------------------------------------------------------------------------

    def _problem(self, kind: str, text: str) -> None:
        self._last_problem = f'{kind}: {text}'
        if kind not in self._logged:
            self._logged.add(kind)
            self.get_logger().warning(f'{text} (logged once; see '
                                      f'{contract.IDENTIFICATION_STATUS})')

    def _on_command(self, msg: JointState) -> None:
        try:
            sample = contract.read_joint_state(msg, require=('effort',))
        except contract.ContractError as exc:
            self._counts['invalid_messages'] += 1
            self._problem('bad_command', f'ignored a malformed {contract.VALVE_COMMAND}: {exc}')
            return
        self._counts['commands'] += 1
        if self._commands and sample.stamp_ns <= self._commands[-1][0]:
            if sample.stamp_ns == self._commands[-1][0]:
                self._commands[-1] = (sample.stamp_ns, sample.effort)  # resend: latest wins
                return
            self._commands.clear()                                     # time went back
        self._commands.append((sample.stamp_ns, sample.effort))
        self._drain()

    def _on_measurement(self, msg: JointState) -> None:
        try:
            sample = contract.read_joint_state(msg, require=('position',))
        except contract.ContractError as exc:
            self._counts['invalid_messages'] += 1
            self._problem('bad_measurement',
                          f'ignored a malformed {contract.FILTERED_DISPLACEMENT}: {exc}')
            return
        self._counts['measurements'] += 1
        latest = self._pending[-1][0] if self._pending else self._last_stamp
        if latest is not None and sample.stamp_ns <= latest:
            if sample.stamp_ns == latest:
                return                                      # repeated stamp: already have it
            self._counts['time_resets'] += 1
            self._problem('time_backwards', f'stamp went back from {latest} to '
                          f'{sample.stamp_ns} ns: regressors restarted')
            self._pending.clear()
            self._commands.clear()
            self._last_stamp = None
            self._last_check = None
            for side in self._sides.values():
                side.estimator.restart()
                side.recent.clear()
        self._pending.append((sample.stamp_ns, sample.position))
        self._drain()

    def _command_at(self, stamp_ns: int) -> np.ndarray | None:
        """The valve current in effect from ``stamp_ns``: the latest command stamped ≤ it."""
        for stamp, effort in reversed(self._commands):
            if stamp <= stamp_ns:
                return effort
        return None

    def _drain(self) -> None:
        """Learn from every pending measurement whose input u(k−1) is settled."""
        while self._pending:
            stamp, position = self._pending[0]
            previous = self._last_stamp
            if previous is not None:
                have_exact = bool(self._commands) and self._commands[-1][0] >= previous
                if not have_exact and len(self._pending) < 2:
                    return                                  # wait for the command of t_{k-1}
                if not have_exact:
                    self._counts['commands_missing'] += 1
            self._pending.popleft()
            self._learn(stamp, position, previous)

    # --- learning and publishing -------------------------------------------------------

    def _learn(self, stamp: int, position: np.ndarray, previous: int | None) -> None:
        period_ns = self._values['sample_period'] * 1e9
        u_prev = None
        if previous is not None:
            if stamp - previous > 1.5 * period_ns:
                self._counts['gaps'] += 1
                self._problem('gap', f'gap of {(stamp - previous) * 1e-9:.3f} s in '
                              f'{contract.FILTERED_DISPLACEMENT}: regressors restarted')
                for side in self._sides.values():
                    side.estimator.restart()
                    side.recent.clear()
            else:
                command = self._command_at(previous)
                if command is not None:
                    u_prev = effective_current(command, self.dead_zone)
        for i, side in enumerate(self._sides.values()):
            u = None if u_prev is None else float(u_prev[i])
            try:
                side.estimator.step(float(position[i]), u)
            except ValueError as exc:                       # cannot happen for checked input
                self._problem('estimator', f'estimator refused a sample: {exc}')
                continue
            if u is None:
                side.recent.clear()
            side.recent.append((float(position[i]), math.nan if u is None else u))
        self._counts['learnt'] += 1
        self._last_stamp = stamp
        if self._last_check is None:
            self._last_check = stamp
        elif stamp - self._last_check >= self._values['publish_period'] * 1e9 - 1:
            self._last_check = stamp
            self.check_and_publish(stamp)

    def evaluate(self, side_name: str) -> tuple[bool, str, np.ndarray | None]:
        """Validity of one side's current estimate: (valid, reason, model vector)."""
        side = self._sides[side_name]
        est = side.estimator
        if not self.structure.is_eq7:
            return False, (f'structure na={self.structure.na} nb={self.structure.nb} '
                           f'delay={self.structure.delay} does not map onto eq. 7'), None
        model = self.structure.to_model_vector(est.theta)
        learnt = est.state.samples - est.state.gated
        if learnt < self._values['min_samples']:
            return False, f'{learnt} of {self._values["min_samples"]} samples learnt', model
        side.fit = self._fit(side)
        valid, reason = model_is_valid(model, self._values['sample_period'], side.fit,
                                       self.limits)
        return valid, reason, model

    def _fit(self, side: _Side) -> float:
        """Free-run fit of the estimate over the recent samples (needs ≥ 20)."""
        if len(side.recent) < 20:
            return float('nan')
        pairs = np.asarray(side.recent)
        y, u_prev = pairs[:, 0], pairs[:, 1]
        u = np.append(u_prev[1:], 0.0)                  # u[k] applied from k to k+1
        if not np.all(np.isfinite(u[:-1])):
            return float('nan')
        return simulation_fit(side.estimator.theta, u, y, self.structure)

    def check_and_publish(self, stamp_ns: int | None = None) -> None:
        """Validate both sides, publish the valid models, publish the status."""
        statuses = []
        for name, side in self._sides.items():
            valid, reason, model = self.evaluate(name)
            if valid and not math.isfinite(side.fit):
                valid, reason = False, 'no fit yet (too few recent samples)'
            side.valid, side.reason = valid, reason
            if valid:
                self._model_pubs[name].publish(contract.make_model(model))
                side.published += 1
            statuses.append(self._status(name, side, model))
        array = DiagnosticArray(status=statuses)
        array.header.stamp = (contract.ns_to_stamp(stamp_ns) if stamp_ns is not None
                              else self.get_clock().now().to_msg())
        self._status_pub.publish(array)

    def _status(self, name: str, side: _Side, model: np.ndarray | None) -> DiagnosticStatus:
        est = side.estimator
        st = est.state
        status = DiagnosticStatus(name=f'{self.get_fully_qualified_name()}/{name}',
                                  hardware_id='segment_lift')
        status.level = DiagnosticStatus.OK if side.valid else DiagnosticStatus.WARN
        status.message = 'model published' if side.valid else side.reason
        values = [('method', self.method), ('valid', str(side.valid).lower()),
                  ('reason', side.reason), ('samples', str(st.samples)),
                  ('gated', str(st.gated)), ('outliers', str(st.outliers)),
                  ('p_resets', str(st.p_resets)), ('published', str(side.published)),
                  ('innovation_rms', f'{math.sqrt(st.innovation_ms):.6g}'),
                  ('sigma2', f'{est.sigma2:.6g}'), ('trace_p', f'{est.trace_p:.6g}'),
                  ('excitation', f'{est.excitation():.6g}'), ('fit', f'{side.fit:.4f}')]
        if model is not None:
            values += [(k, f'{v:.9g}') for k, v in zip(contract.MODEL_FIELDS, model)]
        values += [(k, str(v)) for k, v in self._counts.items()]
        values.append(('last_problem', self._last_problem))
        status.values = [KeyValue(key=k, value=v) for k, v in values]
        return status

    @property
    def counts(self) -> dict[str, int]:
        return dict(self._counts)

    def estimator(self, side: str):
        """The side's estimator (for tests and tools)."""
        return self._sides[contract.check_side(side)].estimator


def main(args=None) -> int:
    return _runtime.run_node(IdentifierNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
