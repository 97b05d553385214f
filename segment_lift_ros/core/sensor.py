"""Displacement sensor model: noise, quantisation, spikes, vibration, dropout, slow sampling.

The bench's pull-wire/magnetostrictive sensors (paper Table 4) are read by the PLC; the
simulated reading of cylinder i at loop step t is

    y_meas = Q(y_true + a_vib sin(2π f_vib t + φ_i) + n),  n ~ N(0, σ²),  Q = round to ``quantum``

plus, with probability ``spike_probability`` per sample, a spike of ±``spike_amplitude``; inside
the dropout window the reading is NaN (the driver reports no valid value). With
``sample_period`` > 0 the sensor produces a new value only every ``sample_period`` seconds and
the reading is held in between (the bench samples at 0.1 s while the loop runs at 10 ms).
All random draws come from one seeded generator: a run is reproducible for a seed.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from .hydraulics import check_ranges
from .hydraulics import param_field as _param


@dataclass
class SensorParams:
    """The displacement sensor of each cylinder (the same model for both)."""

    noise_std: float = _param(5.0e-5, 'm', 0.0, 0.01, 'standard deviation of the reading noise')
    quantum: float = _param(1.0e-5, 'm', 0.0, 0.01,
                            'resolution the reading is rounded to (0 = none)')
    spike_probability: float = _param(0.0, '-', 0.0, 1.0,
                                      'probability of a spike per sample and cylinder')
    spike_amplitude: float = _param(0.02, 'm', 0.0, 1.2, 'size of a spike (either sign)')
    vibration_amplitude: float = _param(0.0, 'm', 0.0, 0.05,
                                        'amplitude of the structural vibration seen by the sensor')
    vibration_frequency: float = _param(12.0, 'Hz', 0.0, 1000.0,
                                        'frequency of the vibration seen by the sensor')
    dropout_start: float = _param(-1.0, 's', -1.0, 1.0e6,
                                  'start of the dropout window (< 0: no dropout)')
    dropout_duration: float = _param(0.0, 's', 0.0, 1.0e6, 'length of the dropout window')
    dropout_side: int = _param(0, '-', 0, 2, 'cylinder that drops out: 0 left, 1 right, 2 both')
    sample_period: float = _param(0.0, 's', 0.0, 10.0,
                                  'time between new samples, held in between (0 = every read)')

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> 'SensorParams':
        """Build from a (partial) dict; unknown keys or values out of range raise ValueError."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(f'unknown sensor parameters: {unknown}')
        params = cls(**{k: (int(v) if k == 'dropout_side' else float(v))
                        for k, v in values.items()})
        check_ranges(params, 'sensor')
        return params


class DisplacementSensor:
    """Turns true positions into readings; ``read(t, y_true) -> y_meas`` (m, NaN on dropout)."""

    def __init__(self, params: SensorParams | None = None, seed: int = 0) -> None:
        self.params = params or SensorParams()
        self.seed = int(seed)
        self.reset()

    def reset(self) -> None:
        self._rng = np.random.default_rng(self.seed)
        self._phase = self._rng.uniform(0, 2 * math.pi, size=2)
        self._held: np.ndarray | None = None
        self._next_sample_t = -math.inf

    def read(self, t: float, y_true: np.ndarray) -> np.ndarray:
        """The readings (m) of both cylinders at loop time ``t`` (s) for the true positions
        ``y_true`` (m); NaN where the sensor drops out."""
        p, rng = self.params, self._rng
        # The draws happen on every read so the random stream does not depend on sampling.
        noise = [v * p.noise_std for v in rng.normal(0.0, 1.0, size=2).tolist()]
        draws = rng.random(4).tolist()          # the same stream as two draws of 2
        spike_draw, sign_draw = draws[:2], draws[2:]
        if p.sample_period > 0 and self._held is not None and t < self._next_sample_t - 1e-9:
            reading = list(self._held)
        else:
            reading = self._sample(t, y_true, noise, spike_draw, sign_draw)
            if p.sample_period > 0:
                if self._next_sample_t == -math.inf:
                    self._next_sample_t = t
                while self._next_sample_t <= t + 1e-9:
                    self._next_sample_t += p.sample_period
            self._held = tuple(reading)
        if p.dropout_start >= 0 and p.dropout_start <= t < p.dropout_start + p.dropout_duration:
            if p.dropout_side in (0, 2):
                reading[0] = math.nan
            if p.dropout_side in (1, 2):
                reading[1] = math.nan
        return np.array(reading)

    def _sample(self, t: float, y_true, noise: list[float], spike_draw: list[float],
                sign_draw: list[float]) -> list[float]:
        """A new sample: Q(y_true + a_vib sin(2π f_vib t + φ) + n), then the spikes.
        Elementwise in Python floats, the same operations as numpy's on the pair (the
        vibration's sin stays numpy's; a zero amplitude adds nothing, which can differ from
        adding 0·sin only in the sign of a zero reading)."""
        p = self.params
        reading = [y + n for y, n in zip(np.asarray(y_true, dtype=float).tolist(), noise)]
        if p.vibration_amplitude != 0.0:
            vibration = p.vibration_amplitude * np.sin(2 * math.pi * p.vibration_frequency * t
                                                        + self._phase)
            reading = [v + w for v, w in zip(reading, vibration.tolist())]
        if p.quantum > 0:
            reading = [_round_half_even(v / p.quantum) * p.quantum for v in reading]
        return [v + (-1.0 if sign < 0.5 else 1.0) * p.spike_amplitude
                if draw < p.spike_probability else v
                for v, draw, sign in zip(reading, spike_draw, sign_draw)]


def _round_half_even(x: float) -> float:
    """``np.round(x)`` for one float: nearest integer, ties to even, the sign of x kept on a
    zero result, NaN/inf unchanged."""
    if not math.isfinite(x):
        return x
    return math.copysign(float(round(x)), x)
