"""Adaptation of a controller to identified models, with its guards and a bounded fallback.

The identifier publishes a model (7) per side when its own checks pass (excitation: enough
steady motion beyond the dead zone, ``stages.identifier``). Each controller then takes it
through :class:`AdaptationGuard`:

* **bounds** on the velocity gain K (m/(s·A)): ``gain_min``/``gain_max``, or, when 0, the
  nominal (shipped or commissioned ``velocity_gain``) ÷/× ``model_tolerance``;
* **rate limit**: K moves toward the identified one by at most a factor (1 + ``max_gain_step``)
  per adoption (one per ``publish_period`` of the identifier, 1 s by default), so a wrong
  estimate cannot jump the loop gain;
* **fallback**: a rejected model changes nothing (the controller keeps its present model);
  after ``fallback_after`` rejections in a row the controller returns to its nominal model
  (the commissioned one when commissioning ran) — the identified models stopped being
  believable, so neither is the last one adopted. Each rejection is counted and reported
  (the node logs them rate-limited), never raised into the loop.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from ..parameters import Param

ADAPTATION_PARAMETERS = (
    Param('adaptive', True, "follow the identifier's <side>/model (discrete eq. 7 -> eq. 16) "
          'within the guards (bounds, rate limit, fallback: core/adaptation.py)'),
    Param('model_tolerance', 3.0, 'adaptive: accept an identified model only if its velocity '
          'gain is within this factor of the nominal one and it integrates', '-', 1.0, 100.0),
    Param('adapt_mode', 'gain', "adaptive: 'gain' takes the identified velocity gain bb0/aa1 "
          "and keeps the nominal bandwidth and damping (the hydraulic pole pair is poorly "
          "determined at 10 ms sampling); 'full' takes all of aa0, aa1, aa2, bb0"),
    Param('max_gain_step', 0.25, 'adaptive: largest relative change of the velocity gain per '
          'adopted model', '-', 0.0, 10.0),
    Param('gain_min', 0.0, 'adaptive: smallest velocity gain accepted (e.g. commissioned '
          'value ÷ its uncertainty); 0 = nominal / model_tolerance', 'm/(s·A)', 0.0, 1e4),
    Param('gain_max', 0.0, 'adaptive: largest velocity gain accepted; 0 = nominal × '
          'model_tolerance', 'm/(s·A)', 0.0, 1e4),
    Param('fallback_after', 5, 'adaptive: rejected models in a row after which the controller '
          'returns to its nominal model', '-', 1, 1_000_000),
)
ADAPTATION_KEYS = frozenset(p.name for p in ADAPTATION_PARAMETERS)


@dataclass
class AdaptationGuard:
    """One controller's adaptation state; :meth:`offer` takes an identified model."""

    adaptive: bool = True
    model_tolerance: float = 3.0
    adapt_mode: str = 'gain'
    max_gain_step: float = 0.25
    gain_min: float = 0.0
    gain_max: float = 0.0
    fallback_after: int = 5
    counts: dict = field(default_factory=lambda: dict(offered=0, adopted=0, rejected=0,
                                                      fallbacks=0))
    consecutive_rejections: int = 0
    last_reason: str = ''

    @classmethod
    def from_params(cls, values: dict) -> 'AdaptationGuard':
        """From node parameter values by name (missing ones take the table's defaults)."""
        defaults = {p.name: p.default for p in ADAPTATION_PARAMETERS}
        v = {**defaults, **{k: values[k] for k in ADAPTATION_KEYS if k in values}}
        guard = cls(bool(v['adaptive']), float(v['model_tolerance']), str(v['adapt_mode']),
                    float(v['max_gain_step']), float(v['gain_min']), float(v['gain_max']),
                    int(v['fallback_after']))
        guard.check()
        return guard

    def check(self) -> None:
        if self.adapt_mode not in ('gain', 'full'):
            raise ValueError(f"adapt_mode must be 'gain' or 'full', got {self.adapt_mode!r}")
        if not (self.model_tolerance >= 1 and self.max_gain_step >= 0 and self.fallback_after >= 1
                and self.gain_min >= 0 and self.gain_max >= 0):
            raise ValueError('model_tolerance >= 1, max_gain_step >= 0, fallback_after >= 1 '
                             'and gain bounds >= 0 required')
        if self.gain_max and self.gain_min > self.gain_max:
            raise ValueError(f'gain_min {self.gain_min} above gain_max {self.gain_max}')

    def configure(self, values: dict) -> None:
        """New guard settings (by name) from the next model; ValueError changes nothing."""
        fresh = AdaptationGuard.from_params({**self.settings(), **values})
        for key in ADAPTATION_KEYS:
            setattr(self, key, getattr(fresh, key))

    def settings(self) -> dict:
        return {key: getattr(self, key) for key in ADAPTATION_KEYS}

    def bounds(self, stage) -> tuple[float, float]:
        """(K_min, K_max) in m/(s·A) for the stage's nominal model."""
        nominal = stage.nominal.bb0 / stage.nominal.aa1
        low = self.gain_min or nominal / self.model_tolerance
        high = self.gain_max or nominal * self.model_tolerance
        return low, high

    def offer(self, stage, theta: np.ndarray) -> tuple[str, str]:
        """Offer model (7) ``theta`` to ``stage`` (a ``stages.ControllerStage``); returns
        (outcome, text): 'adopted', 'rejected', 'fallback' or 'off' (adaptation off)."""
        if not self.adaptive:
            return 'off', 'adaptation off'
        self.counts['offered'] += 1
        try:
            adopted = stage.adopt_model(np.asarray(theta, dtype=float), self.adapt_mode,
                                        self.model_tolerance, self.max_gain_step,
                                        self.bounds(stage))
        except ValueError as err:
            return self._reject(stage, str(err))
        self.consecutive_rejections = 0
        self.counts['adopted'] += 1
        gain = adopted.bb0 / adopted.aa1 / stage.demand_factor
        return 'adopted', f'velocity gain {gain:.4g} m/(s·A)'

    def _reject(self, stage, reason: str) -> tuple[str, str]:
        self.counts['rejected'] += 1
        self.consecutive_rejections += 1
        self.last_reason = reason
        if self.consecutive_rejections < self.fallback_after:
            return 'rejected', f'model ignored: {reason}'
        self.consecutive_rejections = 0
        if not hasattr(stage.controller, 'set_model'):
            return 'rejected', f'model ignored: {reason}'
        nominal = replace(stage.nominal, bb0=stage.nominal.bb0 * stage.demand_factor)
        if stage.controller.model == nominal:
            return 'rejected', f'model ignored: {reason} (already on the nominal model)'
        stage.controller.set_model(nominal)
        self.counts['fallbacks'] += 1
        gain = stage.nominal.bb0 / stage.nominal.aa1
        return 'fallback', (f'{self.fallback_after} models in a row rejected ({reason}): back '
                            f'to the nominal velocity gain {gain:.4g} m/(s·A)')


def finite_gain(theta: np.ndarray, dt: float) -> float:
    """Velocity gain (m/(s·A)) of model (7), NaN when it does not convert (for reports)."""
    from .model_conversion import discrete_to_continuous
    try:
        model = discrete_to_continuous(theta, dt)
    except ValueError:
        return math.nan
    return model.bb0 / model.aa1 if model.aa1 else math.nan
