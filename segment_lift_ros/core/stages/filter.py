"""The displacement filter's step: raw readings of one stamp in, filtered estimate out.

Wraps ``core.filtering.DisplacementKalman`` with what the ``displacement_filter`` node does
around it: a stamp earlier than the previous one (a restarted plant or bag) restarts the
filter, a reading that cannot be used (NaN/inf, a malformed message) yields the prediction
for that stamp, and every outcome is counted. One output per input stamp.
"""
from __future__ import annotations

import numpy as np

from ..filtering import DisplacementKalman, KalmanConfig, Outcome, was_used

COUNTED_OUTCOMES = ('accepted', 'rejected', 'invalid', 'held', 'reinitialised')


class FilterStage:
    """``step(stamp_ns, y, valid) -> (position m, velocity m/s)`` for both cylinders."""

    def __init__(self, config: KalmanConfig | None = None) -> None:
        self.kalman = DisplacementKalman(config)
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

    def step(self, stamp_ns: int, y: np.ndarray, valid: np.ndarray) -> tuple[np.ndarray,
                                                                         np.ndarray]:
        """Filter the readings ``y`` (m, NaN where missing) stamped ``stamp_ns``."""
        if self.last_stamp_ns is not None and stamp_ns < self.last_stamp_ns:
            self.time_resets += 1
            self.problems.append(('time_backwards', f'stamp went back from '
                                  f'{self.last_stamp_ns} to {stamp_ns} ns: filter reset'))
            self.kalman.reset()
        self.last_stamp_ns = stamp_ns
        position, velocity, _ = self.kalman.step(stamp_ns * 1e-9, y, valid)
        self._count(self.kalman.last_outcome)
        return position, velocity

    def estimate(self) -> tuple[np.ndarray, np.ndarray]:
        """The current estimate (answer for a stamp whose reading could not be used)."""
        return self.kalman.position, self.kalman.velocity

    def drain_problems(self) -> list[tuple[str, str]]:
        problems, self.problems = self.problems, []
        return problems

    def _count(self, outcome: np.ndarray) -> None:
        self.last_outcome = outcome.copy()
        c = self.per_cylinder
        c['accepted'] += was_used(outcome)
        c['rejected'] += outcome == Outcome.REJECTED
        c['invalid'] += outcome == Outcome.INVALID
        c['held'] += outcome == Outcome.HELD
        c['reinitialised'] += outcome == Outcome.REINITIALISED
        if np.any(outcome == Outcome.REJECTED):
            self.problems.append(('spike', 'rejected a displacement spike'))
        if np.any(outcome == Outcome.REINITIALISED):
            self.problems.append(('reinitialised', f'{self.config.max_rejections} consecutive '
                                  'rejections: re-initialised to the measurement (a real '
                                  'jump?)'))
        if np.all(outcome == Outcome.IGNORED):
            self.repeated_stamps += 1
