"""The online identifier's step: pair measurements with valve commands, learn, validate.

Method ``motion`` (the default): the velocity gain per direction from closed-loop lift data
with the reference as instrument and the dead zone of each direction kept out
(``identification.MotionGainEstimator``), the structure (velocity-model order, delay) chosen
by BIC; the published model is the integrator with the nominal valve lag (``model_bandwidth``,
``model_damping``) and the identified gain, which is what the controllers' 'gain' adaptation
takes. It needs the reference (:meth:`IdentifierStage.reference`). Methods ``rls``, ``bcrls``,
``improved``: the recursive ARX fit of eq. 7 below.

What the ``identifier`` node computes (docs/design.md §5.2). Inputs arrive as two streams:
filtered positions y(k) stamped t_k and valve commands stamped with the measurement they
answer (applied from that stamp to the next). The pairs learnt are ``(y(k), u(k−1))``; a
measurement is learnt once the command for t_{k−1} is in — or once the next measurement has
arrived (command lost: the latest earlier command is held) — so the pairing does not depend
on which topic is delivered first. The dead zone is removed from the command before the
linear fit (``identification.effective_current``), so b1 is per ampere beyond the dead zone.

Every ``publish_period`` of measurement time both sides are checked
(``model_conversion.model_is_valid`` plus a free-run fit over the last ``fit_window``
samples); :meth:`IdentifierStage.check` returns each side's verdict and model. A gap in the
stamps (> 1.5 sample periods) restarts the regressors; time going backwards also clears the
command buffer.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from ..identification import (METHODS, ArxStructure, EstimatorConfig, MotionGainConfig,
                              MotionGainEstimator, effective_current, make_estimator,
                              simulation_fit)
from ..model_conversion import (ContinuousModel, ValidityLimits, continuous_to_discrete,
                                model_is_valid)
from ...names import IDENTIFIER_PROGRESS, MODEL_FIELDS
from ...names import SIDES as SIDE_NAMES
from ...parameters import Param



@dataclass
class PublishRules:
    """When a model may be published (SI units; counts in samples)."""

    min_samples: int = 500
    publish_period: float = 1.0      # s of measurement time
    sample_period: float = 0.01      # s
    fit_window: int = 500            # samples
    limits: ValidityLimits = field(default_factory=ValidityLimits)


@dataclass
class SideVerdict:
    """One side's check: valid, the reason if not, the model [a1, a2, a3, b1, d], the fit."""

    side: str
    valid: bool
    reason: str
    model: np.ndarray | None
    fit: float
    gain: float = math.nan            # velocity gain behind the model, m/(s·A) (motion)
    direction: str = ''               # 'extend' | 'retract' (motion)
    delay: int = 0                    # chosen input delay, samples (motion; 0 = none yet)
    order: int = -1                   # chosen velocity-model order (motion; -1 = none yet)
    basis: str = ''                   # 'one speed' (needs the dead-zone width) | 'speeds'


@dataclass
class _Side:
    estimator: object
    recent: deque
    verdict: SideVerdict | None = None
    published: int = 0


MOTION = 'motion'


class IdentifierStage:
    """Both cylinders' estimators fed by stamp-paired measurements and commands."""

    def __init__(self, method: str, config: EstimatorConfig, dead_zone: np.ndarray,
                 rules: PublishRules | None = None, motion: MotionGainConfig | None = None,
                 retract_dead_zone: np.ndarray | None = None,
                 model_lag: tuple[float, float] = (60.0, 0.8)) -> None:
        """``dead_zone`` [left, right] (A; the extend direction for ``motion``),
        ``retract_dead_zone`` the retract widths (default the same), ``model_lag`` the
        bandwidth (rad/s) and damping of the published model's valve lag (``motion``)."""
        self.method = method
        self.config = config
        self.structure: ArxStructure = config.structure
        self.dead_zone = np.asarray(dead_zone, dtype=float)
        retract = self.dead_zone if retract_dead_zone is None else retract_dead_zone
        self.retract_dead_zone = np.asarray(retract, dtype=float)
        self.rules = rules or PublishRules()
        self.motion = motion or MotionGainConfig(sample_period=self.rules.sample_period)
        self.model_lag = (float(model_lag[0]), float(model_lag[1]))
        # The valve inverse's flow gain per direction (commissioning, deadzone.py): the
        # controllers' velocity_gain is K_direction / flow_gain_direction.
        self.flow_gain = {d: np.ones(2) for d in MotionGainEstimator.DIRECTIONS}

        def estimator(i: int):
            if method == MOTION:
                return MotionGainEstimator(self.motion, (self.dead_zone[i],
                                                         self.retract_dead_zone[i]))
            return make_estimator(method, config)
        self.sides = {name: _Side(estimator(i), deque(maxlen=self.rules.fit_window))
                      for i, name in enumerate(SIDE_NAMES)}
        self._references: deque[tuple[int, np.ndarray | None, np.ndarray | None]] = \
            deque(maxlen=256)
        self._commands: deque[tuple[int, np.ndarray]] = deque(maxlen=256)
        self._pending: deque[tuple[int, np.ndarray]] = deque()
        self._last_stamp: int | None = None
        self._last_check: int | None = None
        self.counts = dict(measurements=0, commands=0, learnt=0, gaps=0, time_resets=0,
                           commands_missing=0)
        self.problems: list[tuple[str, str]] = []
        self.due: int | None = None   # stamp of a check that is due (set by _learn)

    def set_rules(self, rules: PublishRules) -> None:
        """New publishing rules from the next sample (the fit window keeps its samples)."""
        self.rules = rules
        for side in self.sides.values():
            side.recent = deque(side.recent, maxlen=rules.fit_window)

    def set_dead_zones(self, section: dict, valve: dict | None = None) -> None:
        """New dead zones (A) from a commissioning overlay: ``valve`` (the synchroniser's
        section: ``dead_zone_<side>`` extending, ``dead_zone_retract_<side>``) first, else
        ``section`` (the identifier's: ``dead_zone_<side>``, optional
        ``dead_zone_retract_<side>``); sides not given keep theirs."""
        valve = valve or {}
        for i, (name, side) in enumerate(self.sides.items()):
            extend = valve.get(f'dead_zone_{name}', section.get(f'dead_zone_{name}'))
            if extend is None:
                continue
            retract = valve.get(f'dead_zone_retract_{name}',
                                section.get(f'dead_zone_retract_{name}', extend))
            self.dead_zone[i], self.retract_dead_zone[i] = float(extend), float(retract)
            if self.method == MOTION:
                side.estimator.set_dead_zone((float(extend), float(retract)))
        for direction, gains in self.flow_gain.items():
            for i, name in enumerate(SIDE_NAMES):
                key = f'flow_gain_{direction}_{name}'
                value = valve.get(key, section.get(key))
                if value is not None and float(value) > 0:
                    gains[i] = float(value)

    def drain_problems(self) -> list[tuple[str, str]]:
        problems, self.problems = self.problems, []
        return problems

    # --- inputs --------------------------------------------------------------------------

    def reference(self, stamp_ns: int, velocity: np.ndarray | None,
                  acceleration: np.ndarray | None = None) -> None:
        """The reference velocity (m/s) and acceleration (m/s²) of both cylinders from
        ``stamp_ns``; None = no motion authority (method ``motion`` learns nothing then)."""
        if self._references and stamp_ns < self._references[-1][0]:
            self._references.clear()                        # time went back
        acc = None if velocity is None else (np.zeros(2) if acceleration is None
                                             else np.asarray(acceleration, dtype=float))
        vel = None if velocity is None else np.asarray(velocity, dtype=float)
        if self._references and stamp_ns == self._references[-1][0]:
            self._references[-1] = (stamp_ns, vel, acc)
        else:
            self._references.append((stamp_ns, vel, acc))

    def _reference_at(self, stamp_ns: int):
        for stamp, velocity, acceleration in reversed(self._references):
            if stamp <= stamp_ns:
                return velocity, acceleration
        return None, None

    def command(self, stamp_ns: int, effort: np.ndarray) -> None:
        """A valve command (A) stamped with the measurement it answers."""
        self.counts['commands'] += 1
        if self._commands and stamp_ns <= self._commands[-1][0]:
            if stamp_ns == self._commands[-1][0]:
                self._commands[-1] = (stamp_ns, effort)     # resend: the latest wins
                return
            self._commands.clear()                          # time went back
        self._commands.append((stamp_ns, effort))
        self._drain()

    def measurement(self, stamp_ns: int, position: np.ndarray) -> None:
        """A filtered position (m) of both cylinders stamped ``stamp_ns``."""
        self.counts['measurements'] += 1
        latest = self._pending[-1][0] if self._pending else self._last_stamp
        if latest is not None and stamp_ns <= latest:
            if stamp_ns == latest:
                return                                      # repeated stamp: already have it
            self.counts['time_resets'] += 1
            self.problems.append(('time_backwards', f'stamp went back from {latest} to '
                                  f'{stamp_ns} ns: regressors restarted'))
            self._pending.clear()
            self._commands.clear()
            self._last_stamp = None
            self._last_check = None
            self._restart()
        self._pending.append((stamp_ns, position))
        self._drain()

    def _restart(self) -> None:
        for side in self.sides.values():
            side.estimator.restart()
            side.recent.clear()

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
                    self.counts['commands_missing'] += 1
            self._pending.popleft()
            self._learn(stamp, position, previous)

    # --- learning --------------------------------------------------------------------------

    def _input_before(self, stamp: int, previous: int | None) -> np.ndarray | None:
        """u(k−1) beyond the dead zone, or None after a gap (the regressors restart)."""
        if previous is None:
            return None
        if stamp - previous > 1.5 * self.rules.sample_period * 1e9:
            self.counts['gaps'] += 1
            self.problems.append(('gap', f'gap of {(stamp - previous) * 1e-9:.3f} s in the '
                                  'measurements: regressors restarted'))
            self._restart()
            return None
        command = self._command_at(previous)
        return None if command is None else effective_current(command, self.dead_zone)

    def _learn(self, stamp: int, position: np.ndarray, previous: int | None) -> None:
        if self.method == MOTION:
            self._learn_motion(stamp, position, previous)
        else:
            self._learn_arx(stamp, position, previous)
        self.counts['learnt'] += 1
        self._last_stamp = stamp
        if self._last_check is None:
            self._last_check = stamp
        elif stamp - self._last_check >= self.rules.publish_period * 1e9 - 1:
            self._last_check = stamp
            self.due = stamp

    def _learn_motion(self, stamp: int, position: np.ndarray, previous: int | None) -> None:
        """The raw command u(k−1) (each estimator removes its own dead zones) and the
        reference at t_k; no reference or no command restarts the estimators' history."""
        command = None
        if previous is not None:
            if stamp - previous > 1.5 * self.rules.sample_period * 1e9:
                self.counts['gaps'] += 1
                self.problems.append(('gap', f'gap of {(stamp - previous) * 1e-9:.3f} s in the '
                                      'measurements: regressors restarted'))
            else:
                command = self._command_at(previous)
        velocity, acceleration = self._reference_at(stamp)
        for i, side in enumerate(self.sides.values()):
            if command is None or velocity is None:
                side.estimator.restart()
                side.estimator.step(stamp * 1e-9, float(position[i]), 0.0, 0.0, 0.0)
                continue
            side.estimator.step(stamp * 1e-9, float(position[i]), float(command[i]),
                                float(velocity[i]), float(acceleration[i]))

    def _learn_arx(self, stamp: int, position: np.ndarray, previous: int | None) -> None:
        u_prev = self._input_before(stamp, previous)
        for i, side in enumerate(self.sides.values()):
            u = None if u_prev is None else float(u_prev[i])
            side.estimator.step(float(position[i]), u)
            if u is None:
                side.recent.clear()
            side.recent.append((float(position[i]), math.nan if u is None else u))

    # --- validity ----------------------------------------------------------------------------

    def take_due(self) -> int | None:
        """The stamp of a check that became due since the last call (or None)."""
        due, self.due = self.due, None
        return due

    def check(self) -> list[SideVerdict]:
        """Validate both sides' current estimates; a valid one counts as published."""
        verdicts = []
        for name, side in self.sides.items():
            verdict = self._evaluate(name, side)
            side.verdict = verdict
            if verdict.valid:
                side.published += 1
            verdicts.append(verdict)
        return verdicts

    def _evaluate(self, name: str, side: _Side) -> SideVerdict:
        if self.method == MOTION:
            return self._evaluate_motion(name, side)
        est = side.estimator
        if not self.structure.is_eq7:
            return SideVerdict(name, False, f'structure na={self.structure.na} '
                               f'nb={self.structure.nb} delay={self.structure.delay} does not '
                               'map onto eq. 7', None, math.nan)
        model = self.structure.to_model_vector(est.theta)
        learnt = est.learnt_samples
        if learnt < self.rules.min_samples:
            return SideVerdict(name, False, f'{learnt} of {self.rules.min_samples} samples '
                               'learnt', model, math.nan)
        fit = self._fit(side)
        if not math.isfinite(fit):
            return SideVerdict(name, False, 'no fit yet (too few recent samples)', model, fit)
        valid, reason = model_is_valid(model, self.rules.sample_period, fit, self.rules.limits)
        return SideVerdict(name, valid, reason, model, fit)

    def _evaluate_motion(self, name: str, side: _Side) -> SideVerdict:
        """The gain of the direction with the most steady samples behind it (over the valve
        inverse's flow gain of that direction), as model (7)."""
        est: MotionGainEstimator = side.estimator
        choice = est.structure()
        delay, order = (choice.delay, choice.order) if choice is not None else (0, -1)
        direction = max(est.DIRECTIONS, key=est.count)
        gain, basis = est.gain(direction)
        if not math.isfinite(gain):
            return SideVerdict(name, False, basis, None, math.nan, gain, direction, delay, order)
        gain /= self.flow_gain[direction][SIDE_NAMES.index(name)]
        model = self.gain_model(gain)
        valid, reason = model_is_valid(model, self.rules.sample_period, None, self.rules.limits)
        return SideVerdict(name, valid, reason, model, math.nan, gain, direction, delay, order,
                           basis)

    def gain_model(self, gain: float) -> np.ndarray:
        """[a1, a2, a3, b1, d] of the integrator behind the valve lag with velocity gain K
        (m/(s·A)): K ω²/(s (s² + 2ζωs + ω²)) sampled with ZOH (model_conversion)."""
        key = (self.model_lag, self.rules.sample_period)
        if getattr(self, '_unit_key', None) != key:       # b1 is linear in K: sample K = 1 once
            omega, zeta = self.model_lag
            self._unit_model = continuous_to_discrete(
                ContinuousModel(0.0, omega ** 2, 2.0 * zeta * omega, omega ** 2),
                self.rules.sample_period)
            self._unit_key = key
        model = self._unit_model.copy()
        model[3] *= gain
        return model

    def _fit(self, side: _Side) -> float:
        """Free-run fit of the estimate over the recent samples (needs ≥ 20)."""
        if len(side.recent) < 20:
            return math.nan
        pairs = np.asarray(side.recent)
        y, u_prev = pairs[:, 0], pairs[:, 1]
        u = np.append(u_prev[1:], 0.0)                  # u[k] applied from k to k+1
        if not np.all(np.isfinite(u[:-1])):
            return math.nan
        return simulation_fit(side.estimator.theta, u, y, self.structure)


# The identifier node's parameters: estimator settings (fixed at start), publishing rules (live).
ESTIMATOR_PARAMETERS = (
    Param('method', MOTION, "estimator: 'motion' (velocity gain per direction from steady "
          "motion, the reference as instrument, structure by BIC), 'rls' (ARX by RLS with "
          "forgetting factor), 'bcrls' (bias-compensated) or 'improved' (the paper's "
          "moving-window-mean BCRLS-FF)", read_only=True),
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
          'as velocity_gain; 0 = identify on the command itself (set live by commissioning)',
          'A', 0.0, 0.04),
    Param('dead_zone_right', 0.0, 'the same for the right valve', 'A', 0.0, 0.04),
    Param('dead_zone_retract_left', -1.0, "motion: the left valve's dead zone when retracting "
          '(dead_zone_left is the extend one); < 0 = the same as dead_zone_left', 'A', -1.0,
          0.04),
    Param('dead_zone_retract_right', -1.0, 'the same for the right valve', 'A', -1.0, 0.04),
    Param('flow_gain_extend_left', 1.0, "motion: the valve inverse's flow gain g+ of the left "
          'valve (commissioning): the published velocity gain is K_extend / g+', '-', 0.01,
          100.0),
    Param('flow_gain_extend_right', 1.0, 'the same for the right valve', '-', 0.01, 100.0),
    Param('flow_gain_retract_left', 1.0, 'the same when retracting (g-), left valve', '-', 0.01,
          100.0),
    Param('flow_gain_retract_right', 1.0, 'the same when retracting, right valve', '-', 0.01,
          100.0),
    Param('min_speed', 1.0e-3, 'motion: reference speed that counts as motion', 'm/s', 1e-5,
          1.0, read_only=True),
    Param('settle', 1.0, 'motion: time at a constant reference speed before samples count',
          's', 0.0, 100.0, read_only=True),
    Param('margin', 1.0e-4, 'motion: current beyond the dead zone a sample needs', 'A', 0.0,
          0.04, read_only=True),
    Param('memory', 30.0, 'motion: forgetting time constant of the gain sums (s of steady '
          'motion)', 's', 0.1, 1e6, read_only=True),
    Param('min_steady', 300, 'motion: steady samples behind a gain before it is published '
          '(excitation check)', '-', 1, 10_000_000, read_only=True),
    Param('min_current', 1.0e-4, 'motion: mean current beyond the dead zone below which no gain '
          'is formed (excitation check)', 'A', 1e-7, 0.04, read_only=True),
    Param('search_window', 1500, 'motion: samples of the structure search', '-', 20, 100_000,
          read_only=True),
    Param('max_delay', 15, 'motion: largest input delay of the structure search', '-', 1, 50,
          read_only=True),
    Param('max_order', 2, 'motion: largest velocity-model order of the structure search', '-',
          0, 4, read_only=True),
    Param('model_bandwidth', 60.0, "motion: valve lag ω of the published model (the "
          "controllers' 'gain' adaptation keeps their own)", 'rad/s', 0.1, 1e4,
          read_only=True),
    Param('model_damping', 0.8, 'motion: valve lag damping ζ of the published model', '-',
          0.1, 10.0, read_only=True),
)


def stage_from_parameters(est: dict, publish: dict) -> IdentifierStage:
    """The stage configured by the identifier node's parameter values (ESTIMATOR_PARAMETERS
    and PUBLISH_PARAMETERS, by name; missing ones take their defaults)."""
    values = {p.name: p.default for p in ESTIMATOR_PARAMETERS + PUBLISH_PARAMETERS}
    values.update({k: v for k, v in {**est, **publish}.items() if k in values})
    if values['method'] not in METHODS + (MOTION,):
        raise ValueError(f"method must be one of {METHODS + (MOTION,)}, got "
                         f"{values['method']!r}")
    structure = ArxStructure(na=int(values['na']), nb=int(values['nb']),
                             delay=int(values['delay']), estimate_d=bool(values['estimate_d']))
    config = EstimatorConfig(
        structure=structure, forgetting_factor=float(values['forgetting_factor']),
        window=int(values['window']), p0=float(values['p0']), u_scale=float(values['u_scale']),
        outlier_threshold=float(values['outlier_threshold']) or None,
        min_input_std=float(values['min_input_std']) or None,
        excitation_window=int(values['excitation_window']))
    motion = MotionGainConfig(
        sample_period=float(values['sample_period']), min_speed=float(values['min_speed']),
        settle=float(values['settle']), margin=float(values['margin']),
        memory=float(values['memory']), min_samples=int(values['min_steady']),
        min_current=float(values['min_current']), search_window=int(values['search_window']),
        max_delay=int(values['max_delay']), max_order=int(values['max_order']))
    extend = np.array([values['dead_zone_left'], values['dead_zone_right']], dtype=float)
    retract = np.array([values['dead_zone_retract_left'], values['dead_zone_retract_right']],
                       dtype=float)
    retract = np.where(retract < 0, extend, retract)
    stage = IdentifierStage(str(values['method']), config, extend, publish_rules(values), motion,
                            retract, (float(values['model_bandwidth']),
                                      float(values['model_damping'])))
    stage.set_dead_zones(live_values(values))
    return stage


LIVE_KEYS = tuple(f'{name}_{side}' for name in ('dead_zone', 'dead_zone_retract',
                                                'flow_gain_extend', 'flow_gain_retract')
                  for side in SIDE_NAMES)


def live_values(values: dict) -> dict:
    """The dead-zone and flow-gain values of ``values`` that :meth:`IdentifierStage.set_dead_zones`
    takes (a negative retract width = the extend one)."""
    out = {k: float(values[k]) for k in LIVE_KEYS if k in values}
    for side in SIDE_NAMES:
        key = f'dead_zone_retract_{side}'
        if out.get(key, 0.0) < 0:
            out.pop(key)
    return out


def publish_rules(values: dict) -> PublishRules:
    """PublishRules from PUBLISH_PARAMETERS values (by name)."""
    limits = ValidityLimits(max_pole_radius=values['max_pole_radius'],
                            integrator_tol=values['integrator_tol'], min_b1=values['min_b1'],
                            min_fit=values['min_fit'], min_damping=values['min_damping'])
    return PublishRules(min_samples=values['min_samples'], publish_period=values['publish_period'],
                        sample_period=values['sample_period'], fit_window=values['fit_window'],
                        limits=limits)

# The node's pacing output (docs/contract.md §6.1), apart from the identification settings.
PROGRESS_PARAMETERS = (
    Param('progress_topic', IDENTIFIER_PROGRESS, 'std_msgs/Header with the stamp of each '
          'filtered measurement taken in (the first: stamp 0, frame_id ready, once the loop '
          "inputs have matched), latched: a lockstep plant may pace itself on it ('' = none)",
          read_only=True),
)

PUBLISH_PARAMETERS = (
    Param('min_samples', 500, 'ARX methods (rls, bcrls, improved): learnt samples before a '
          'model may be published', '-', 0, 10_000_000),
    Param('publish_period', 1.0, 'period of the validity check, model and status '
          '(measurement time)', 's', 0.01, 3600.0),
    Param('sample_period', 0.01, 'sample period of filtered/displacement; gaps longer than '
          '1.5 periods restart the regressors', 's', 1e-4, 10.0),
    Param('fit_window', 500, 'ARX methods: samples of the free-run fit check', '-', 20, 1_000_000),
    Param('min_fit', 0.5, 'ARX methods: smallest free-run fit 1-|y-ŷ|/|y-mean y| to publish',
          '-', -1e6, 1.0),
    Param('max_pole_radius', 0.999, 'ARX methods: largest |z| of a non-integrating pole', '-', 0.0, 1.0),
    Param('integrator_tol', 0.05, 'ARX methods: |ln z|/dt below which a pole is the integrator', 'rad/s',
          0.0, 100.0),
    Param('min_b1', 0.0, 'ARX methods: smallest b1 to publish; positive current lifts', 'm/(A·sample)',
          0.0, 1e6),
    Param('min_damping', 0.0, 'ARX methods: smallest damping ratio of a complex pole pair of the '
          'continuous model to publish; 0 = no limit', '-', 0.0, 1.0),
)


def live_settings(live: dict, publish: dict) -> tuple[dict, PublishRules]:
    """The dead zones / flow gains (``live_values`` of ``live``, LIVE_KEYS by name, A and -)
    and the publishing rules (``publish``, PUBLISH_PARAMETERS by name) of a live parameter
    set; ValueError when a value is not finite (or the rules cannot be built)."""
    if not all(math.isfinite(float(v)) for v in live.values()):
        raise ValueError('dead zones and flow gains must be finite')
    if any(isinstance(v, float) and not math.isfinite(v) for v in publish.values()):
        raise ValueError('publishing parameters must be finite')
    return live_values(live), publish_rules(publish)


def side_status(stage: IdentifierStage, verdict: SideVerdict, counts: dict[str, int],
                last_problem: str) -> tuple[int, str, dict[str, str]]:
    """(level 0 OK / 1 WARN, message, key -> value) of one side's status after a check:
    method, validity and reason, models published, the estimator's figures, the model
    [a1, a2, a3, b1, d], the ``counts`` and the last problem."""
    side = stage.sides[verdict.side]
    values = {'method': stage.method, 'valid': str(verdict.valid).lower(),
              'reason': verdict.reason, 'published': str(side.published)}
    values.update(_estimator_values(stage.method, side.estimator, verdict))
    if verdict.model is not None:
        values.update({k: f'{v:.9g}' for k, v in zip(MODEL_FIELDS, verdict.model)})
    values.update({k: str(v) for k, v in counts.items()})
    values['last_problem'] = last_problem
    level, message = (0, 'model published') if verdict.valid else (1, verdict.reason)
    return level, message, values


def _estimator_values(method: str, est, verdict: SideVerdict) -> dict[str, str]:
    if method == MOTION:
        return {'samples': str(est.samples), 'steady': str(est.steady),
                'dead_zone_samples': str(est.dead_zone_samples),
                'direction': verdict.direction, 'velocity_gain': f'{verdict.gain:.6g}',
                'basis': verdict.basis, 'delay': str(verdict.delay), 'order': str(verdict.order)}
    st = est.state
    return {'samples': str(est.learnt_samples), 'gated': str(st.gated),
            'outliers': str(st.outliers), 'p_resets': str(st.p_resets),
            'innovation_rms': f'{math.sqrt(st.innovation_ms):.6g}',
            'sigma2': f'{est.sigma2:.6g}', 'trace_p': f'{est.trace_p:.6g}',
            'excitation': f'{est.excitation():.6g}', 'fit': f'{verdict.fit:.4f}'}
