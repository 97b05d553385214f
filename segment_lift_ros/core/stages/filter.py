"""The displacement filter's step: raw readings of one stamp in, filtered estimate out.

Wraps ``core.filtering.DisplacementKalman`` with what the ``displacement_filter`` node does
around it: every stamp passes the stamp gate (``stamps.StampGate``: one step per period of
the measurement clock; extras, far-future and backward stamps are refused and counted; a
lasting restart of the time base re-anchors the gate and restarts the filter), a reading that
cannot be used yields the prediction for that stamp — NaN/inf (a sensor dropout) or a
reading outside the physical stroke ``[position_min, position_max]`` (a cylinder cannot be
there: a sensor spike, whatever the innovation gate says) — and every outcome is counted.
After ``max_invalid`` consecutive unusable fresh samples of a cylinder its output is NaN:
the sensor is lost, and the lift manager faults on it instead of trusting a prediction that
drifts. One output per accepted or repeated stamp, none for a refused one.
"""
from __future__ import annotations

import math
from typing import Any, Mapping, NamedTuple

import numpy as np

from ..filtering import DisplacementKalman, KalmanConfig, Outcome
from .stamps import StampGate, StampWindow, Verdict
from ...parameters import Param

COUNTED_OUTCOMES = ('accepted', 'rejected', 'invalid', 'held', 'reinitialised')
# Plain ints on the per-step path (an Enum member lookup costs a microsecond there).
_ACCEPTED, _INITIALISED, _REINITIALISED, _REJECTED, _INVALID, _HELD, _IGNORED = (
    int(o) for o in Outcome)
# The tally besides 'accepted' that an outcome adds to (INITIALISED: none).
_COUNTED_NAME = {_REJECTED: 'rejected', _INVALID: 'invalid', _HELD: 'held',
                 _REINITIALISED: 'reinitialised'}


class FilterStage:
    """``step(stamp_ns, y, valid) -> (position m, velocity m/s)`` for both cylinders."""

    def __init__(self, config: KalmanConfig | None = None,
                 window: StampWindow | None = None,
                 position_range: tuple[float, float] = (-0.005, 1.205),
                 max_invalid: int = 10) -> None:
        self.kalman = DisplacementKalman(config)
        self.gate = StampGate(window or StampWindow())
        self.position_range = (float(position_range[0]), float(position_range[1]))
        self.max_invalid = int(max_invalid)
        self.invalid_run = np.zeros(2, dtype=np.int64)
        self.per_cylinder = {name: np.zeros(2, dtype=np.int64) for name in COUNTED_OUTCOMES}
        self.time_resets = 0
        self.repeated_stamps = 0
        self.last_stamp_ns: int | None = None
        self.last_outcome = np.full(2, int(Outcome.IGNORED))
        self.problems: list[tuple[str, str]] = []

    @property
    def config(self) -> KalmanConfig:
        return self.kalman.config

    def configure(self, config: KalmanConfig) -> None:
        """New tuning from the next step (the state is kept when the model order is)."""
        self.kalman.configure(config)

    def step(self, stamp_ns: int, y: np.ndarray, valid: np.ndarray,
             now_ns: int | None = None) -> tuple[np.ndarray, np.ndarray] | None:
        """Filter the readings ``y`` (m, NaN where missing) stamped ``stamp_ns``, the node
        clock reading ``now_ns`` (None: no clock check). None for a refused stamp."""
        verdict = self.gate.check(stamp_ns, now_ns)
        if verdict.refused:
            self.problems.append((f'stamp_{verdict.value}', f'refused a measurement stamped '
                                  f'{stamp_ns} ns ({verdict.value}; last step '
                                  f'{self.gate.last_ns} ns)'))
            return None
        if verdict is Verdict.RELOCKED and self.last_stamp_ns is not None:
            self.time_resets += 1
            self.problems.append(('time_base', f'measurement time base restarted at {stamp_ns} '
                                  f'ns (last step {self.last_stamp_ns} ns): filter reset'))
            self.kalman.reset()
        self.last_stamp_ns = stamp_ns
        y = np.asarray(y, dtype=float)
        low, high = self.position_range
        readings = y.tolist()
        outside = [math.isfinite(v) and not low <= v <= high for v in readings]
        if any(outside):
            self.problems.append(('outside', f'reading {readings} m outside the stroke '
                                  f'[{low}, {high}] m: treated as missing'))
        usable = [ok and not out
                  for ok, out in zip(np.asarray(valid, dtype=bool).tolist(), outside)]
        position, velocity, _ = self.kalman.step(stamp_ns * 1e-9, y, usable)
        outcome = self.kalman.last_outcome.tolist()
        self._count(outcome)
        run = self.invalid_run
        for i, o in enumerate(outcome):
            if o == _INVALID:
                run[i] += 1
            elif o != _HELD and run[i]:
                run[i] = 0
        lost = [count >= self.max_invalid for count in run.tolist()] if self.max_invalid > 0 else ()
        if any(lost):
            self.problems.append(('sensor_lost', f'{int(run.max())} unusable '
                                  'samples in a row: output NaN (sensor lost)'))
            position = np.where(lost, np.nan, position)
            velocity = np.where(lost, np.nan, velocity)
        return position, velocity

    def estimate(self) -> tuple[np.ndarray, np.ndarray]:
        """The current estimate (answer for a stamp whose reading could not be used)."""
        return self.kalman.position, self.kalman.velocity

    def drain_problems(self) -> list[tuple[str, str]]:
        problems, self.problems = self.problems, []
        return problems

    def apply(self, settings: FilterSettings) -> bool:
        """Take validated ``settings`` from the next step; True when the tuning changed."""
        self.position_range = settings.position_range
        self.max_invalid = settings.max_invalid
        if settings.config == self.config:
            return False
        self.configure(settings.config)
        return True

    def counts(self, node_counts: dict[str, int]) -> dict[str, int]:
        """Totals since start: the node's message counts, then the stage's stamp and
        per-outcome tallies (summed over both cylinders)."""
        totals = dict(node_counts, repeated_stamps=self.repeated_stamps,
                      time_resets=self.time_resets, refused_stamps=self.gate.refused_total)
        totals.update({k: int(v.sum()) for k, v in self.per_cylinder.items()})
        return totals

    def _count(self, outcome: list[int]) -> None:
        """Tally this step's ``Outcome`` codes (one per cylinder) and note spikes and
        re-initialisations."""
        self.last_outcome = np.array(outcome)
        c = self.per_cylinder
        for i, o in enumerate(outcome):
            if o <= _REINITIALISED:                   # used: was_used()
                c['accepted'][i] += 1
            name = _COUNTED_NAME.get(o)
            if name is not None:
                c[name][i] += 1
        if _REJECTED in outcome:
            self.problems.append(('spike', 'rejected a displacement spike'))
        if _REINITIALISED in outcome:
            self.problems.append(('reinitialised', f'{self.config.max_rejections} consecutive '
                                  'rejections: re-initialised to the measurement (a real '
                                  'jump?)'))
        if all(o == _IGNORED for o in outcome):
            self.repeated_stamps += 1


# The displacement_filter node's parameters (names as KalmanConfig fields).
FILTER_PARAMETERS = (
    Param('model', 'ca', "kinematic model: 'ca' constant acceleration (state y, ẏ, ÿ) or 'cv' "
          'constant velocity (state y, ẏ)'),
    Param('measurement_noise', 5e-5, 'standard deviation of the displacement sensor noise',
          'm', 1e-7, 0.01),
    Param('process_noise', 3e-5, "white-noise spectral density driving the model: jerk for "
          "model 'ca' (m²/s⁵), acceleration for 'cv' (m²/s³); larger = less lag, noisier "
          'velocity. The default keeps the lag of a 20 mm/s start within 0.2 mm at 100 Hz; '
          'never go below 1e-5 with sensor_period 0.1 (core/filtering.py)', 'm²/s⁵',
          0.0, 1e3),
    Param('gate_sigma', 6.0, 'spike gate: a sample is rejected when its innovation exceeds '
          'gate_sigma·sqrt(S) and gate_min_abs (standard deviations)', '-', 1.0, 1e3),
    Param('gate_min_abs', 0.002, 'innovations below this are never spikes', 'm', 0.0, 1.2),
    Param('max_rejections', 5, 'consecutive rejected samples after which the filter '
          're-initialises to the measurement, so a real jump is followed', '-', 0, 1000),
    Param('sensor_period', 0.0, 'sensor sample period: only stamps crossing a multiple of it '
          'are new measurements, the plant repeats the last sample in between; 0 = every '
          'message is a new sample', 's', 0.0, 10.0),
    Param('sample_detection', 'clock', "with sensor_period > 0, how a new sample is "
          "recognised: 'clock' = stamp crosses a multiple of sensor_period (lockstep plant); "
          "'change' = the reading changed or sensor_period passed since the last new sample "
          '(a sensor of unknown phase, real time)'),
    Param('initial_position', 0.0, 'estimate published before the first valid sample', 'm',
          0.0, 1.2),
    Param('initial_velocity_variance', 4e-4, 'velocity variance at (re)initialisation',
          '(m/s)²', 1e-12, 1.0),
    Param('initial_acceleration_variance', 1e-2, "acceleration variance at (re)initialisation,"
          " model 'ca' only", '(m/s²)²', 1e-12, 100.0),
)

STATUS_PERIOD = Param('status_period', 1.0, 'period of filter/status on the node clock', 's',
                      0.05, 60.0, read_only=True)
RANGE_PARAMETERS = (
    Param('position_min', -0.005, 'a reading below this cannot be the cylinder (below its '
          'lowest position): treated as missing', 'm', -1.0, 1.0),
    Param('position_max', 1.205, 'a reading above this cannot be the cylinder (beyond the '
          'stroke): treated as missing', 'm', 0.0, 10.0),
    Param('max_invalid', 10, 'consecutive unusable fresh samples of a cylinder after which its '
          'output is NaN (sensor lost); 0 = never', '-', 0, 100000),
)
PERIOD = Param('period', 0.01, 'measurement period of plant/displacement (the stamp gate\'s '
               'step)', 's', 1e-4, 1.0, read_only=True)


class FilterSettings(NamedTuple):
    """The validated live settings of the filter node: tuning, stroke (m), lost-sensor run."""

    config: KalmanConfig
    position_range: tuple[float, float]
    max_invalid: int


_SETTING_NAMES = tuple(p.name for p in FILTER_PARAMETERS + RANGE_PARAMETERS)


def filter_settings(values: Mapping[str, Any]) -> FilterSettings:
    """The settings of parameter ``values`` (every name of FILTER_PARAMETERS and
    RANGE_PARAMETERS); ValueError (or TypeError) naming what is wrong."""
    missing = [n for n in _SETTING_NAMES if n not in values]
    if missing:
        raise ValueError(f'missing filter parameters {missing}')
    config = KalmanConfig(**{p.name: values[p.name] for p in FILTER_PARAMETERS})
    low, high = float(values['position_min']), float(values['position_max'])
    if not low < high:
        raise ValueError(f'position_min {low} must be below position_max {high}')
    return FilterSettings(config, (low, high), int(values['max_invalid']))


# Status lines: the count that warns when it grew since the last status, and its label.
_TROUBLE = (('rejected', 'rejected spikes'), ('invalid', 'invalid samples'),
            ('invalid_messages', 'malformed messages'), ('reinitialised', 're-initialisations'),
            ('dropped_messages', 'dropped messages'), ('time_resets', 'time resets'),
            ('refused_stamps', 'refused stamps'))


def status_content(stage: FilterStage, totals: Mapping[str, int],
                   previous: Mapping[str, int], last_problem: str,
                   joints: tuple[str, str]) -> tuple[int, str, dict[str, str]]:
    """(level 0 OK / 1 WARN, message, key -> value) of the filter status: WARN when a
    trouble count grew since ``previous`` totals or a cylinder's last sample was unusable;
    the totals, per-cylinder tallies, estimate (m, m/s), position σ (m) and last problem."""
    grown = {k: totals.get(k, 0) - previous.get(k, 0) for k, _ in _TROUBLE}
    trouble = [f'{grown[k]} {label}' for k, label in _TROUBLE if grown[k] > 0]
    dropout = bool(np.any(stage.last_outcome == Outcome.INVALID))
    if trouble or dropout:
        level = 1
        message = 'since last status: ' + ', '.join(trouble) if trouble else 'sensor dropout'
    else:
        level, message = 0, 'ok' if totals['messages'] else 'waiting for measurements'
    values = {k: str(v) for k, v in totals.items()}
    for name, array in stage.per_cylinder.items():
        values.update({f'{name}_{joint}': str(int(n)) for joint, n in zip(joints, array)})
    f = stage.kalman
    values.update({f'position_{j}': f'{p:.6f}' for j, p in zip(joints, f.position)})
    values.update({f'velocity_{j}': f'{v:.6f}' for j, v in zip(joints, f.velocity)})
    values['position_std'] = ' '.join(f'{s:.3g}' for s in f.position_std)
    values['last_problem'] = last_problem
    return level, message, values
