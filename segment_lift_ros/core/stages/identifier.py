"""The online identifier's step: pair measurements with valve commands, learn, validate.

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

from ..identification import (ArxStructure, EstimatorConfig, effective_current, make_estimator,
                              simulation_fit)
from ..model_conversion import ValidityLimits, model_is_valid
from ...parameters import Param

SIDE_NAMES: tuple[str, str] = ('left', 'right')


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


@dataclass
class _Side:
    estimator: object
    recent: deque
    verdict: SideVerdict | None = None
    published: int = 0


class IdentifierStage:
    """Both cylinders' estimators fed by stamp-paired measurements and commands."""

    def __init__(self, method: str, config: EstimatorConfig, dead_zone: np.ndarray,
                 rules: PublishRules | None = None) -> None:
        self.method = method
        self.config = config
        self.structure: ArxStructure = config.structure
        self.dead_zone = np.asarray(dead_zone, dtype=float)
        self.rules = rules or PublishRules()
        self.sides = {name: _Side(make_estimator(method, config),
                                  deque(maxlen=self.rules.fit_window)) for name in SIDE_NAMES}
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

    def drain_problems(self) -> list[tuple[str, str]]:
        problems, self.problems = self.problems, []
        return problems

    # --- inputs --------------------------------------------------------------------------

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
        u_prev = self._input_before(stamp, previous)
        for i, side in enumerate(self.sides.values()):
            u = None if u_prev is None else float(u_prev[i])
            side.estimator.step(float(position[i]), u)
            if u is None:
                side.recent.clear()
            side.recent.append((float(position[i]), math.nan if u is None else u))
        self.counts['learnt'] += 1
        self._last_stamp = stamp
        if self._last_check is None:
            self._last_check = stamp
        elif stamp - self._last_check >= self.rules.publish_period * 1e9 - 1:
            self._last_check = stamp
            self.due = stamp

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
