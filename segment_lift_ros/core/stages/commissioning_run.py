"""One commissioning run inside the lift supervisor: stimulus out, data in, result at the end.

The supervisor enters COMMISSIONING from a hold; every measurement it asks the run for the
open-loop valve currents of the next period (``core.commissioning.CommissioningPlan``) and
records (time, stimulus, raw reading). The run is aborted when a cylinder leaves
``abort_travel`` of its start (the plan itself stays within ``max_travel``); the lift
supervisor's other interlocks (synchronisation error, position, liveness) stay armed. When
the plan ends, :meth:`finish` analyses the record (``commissioning.analyse``), derives the
gains (``commissioning.design_gains``) and builds the params overlay.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class CommissioningOutcome:
    """What a finished run identified and derived."""

    result: Any                  # commissioning.CommissioningResult
    gains: dict[str, dict]       # per node params section
    overlay: dict                # params file structure
    duration: float              # s of machine time
    travel: np.ndarray           # m, largest |y - start| per cylinder


@dataclass
class CommissioningRun:
    """Drives one plan and keeps its record (times s from the start, SI units)."""

    config: Any                  # commissioning.CommissioningConfig
    start_stamp_ns: int
    start_position: np.ndarray
    abort_factor: float = 1.5    # abort beyond abort_factor · max_travel
    finish_position: np.ndarray | None = None   # m, the hold reference the finish returns to
    t: list = field(default_factory=list)
    current: list = field(default_factory=list)
    position: list = field(default_factory=list)

    def __post_init__(self) -> None:
        from .. import commissioning
        self.start_position = np.asarray(self.start_position, dtype=float).copy()
        self.plan = commissioning.CommissioningPlan(self.config, self.start_position,
                                                    self.finish_position)

    @property
    def abort_travel(self) -> float:
        return self.abort_factor * float(self.config.max_travel)

    def step(self, stamp_ns: int, raw: np.ndarray, filtered: np.ndarray
             ) -> tuple[np.ndarray | None, str]:
        """(stimulus A for the next period, '') — or (None, '') when the plan has finished
        its programme, or (None, reason) when the run is aborted: beyond ``abort_travel``, or
        the plan ended itself early (its travel, twist, sensor or duration bound), whose
        record is then not analysed."""
        t = (stamp_ns - self.start_stamp_ns) * 1e-9
        travel = np.abs(np.asarray(filtered) - self.start_position)
        if np.any(travel > self.abort_travel):
            return None, (f'travel {travel.max() * 1e3:.1f} mm beyond the commissioning '
                          f'limit {self.abort_travel * 1e3:.1f} mm')
        stimulus = self.plan.stimulus(t, np.asarray(raw, dtype=float))
        if stimulus is None:
            reason = self.plan.reason
            return None, '' if reason == 'done' else reason.removeprefix('aborted: ')
        stimulus = np.asarray(stimulus, dtype=float)
        self.t.append(t)
        self.current.append(stimulus)
        self.position.append(np.asarray(raw, dtype=float))
        return stimulus, ''

    def finish(self) -> CommissioningOutcome:
        from .. import commissioning
        t, u, y = np.asarray(self.t), np.asarray(self.current), np.asarray(self.position)
        result = commissioning.analyse(t, u, y, self.config)
        gains = commissioning.design_gains(result, float(self.config.period))
        return CommissioningOutcome(result, gains, commissioning.overlay(result, gains),
                                    float(t[-1]) if len(t) else 0.0,
                                    np.max(np.abs(y - self.start_position), axis=0)
                                    if len(y) else np.zeros(2))
