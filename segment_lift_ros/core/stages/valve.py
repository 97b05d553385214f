"""The synchroniser's step: both demands + deviation coupling -> the valve currents.

``step(stamp_ns, position, reference, demand)`` is what the ``synchroniser`` node computes for
each stamp: without motion authority the coupling resets and both valves get 0 A; otherwise
``core.synchronisation.ValveMixer`` adds the coupling correction (and the dead-zone
compensation of ``proposed_dz``) and saturates to ±rated. The synchronisation error
y_L − y_R is tracked for the status.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from .. import methods
from ..synchronisation import synchronisation_error


class ValveStage:
    """Valve currents (A) for each stamp; ``configure`` applies new parameters live."""

    def __init__(self, params: dict[str, Any]) -> None:
        self.params = methods.merged(params)
        self.mixer = methods.build_mixer(self.params)
        self.sync_error = 0.0
        self.max_sync_error = 0.0
        self.last_sync = np.zeros(2)

    def step(self, stamp_ns: int, position: np.ndarray, reference: np.ndarray | None,
             demand: np.ndarray, at_rest: bool = False,
             open_loop: np.ndarray | None = None) -> np.ndarray:
        """Valve currents for the filtered positions (m), the reference positions (m; None =
        no motion authority), the two controllers' demands (A) and whether the reference is
        at rest (zero velocity and acceleration: a hold). ``open_loop`` (A, the reference's
        effort: a commissioning stimulus) is sent as it is, saturated to ±rated, with the
        coupling reset."""
        self.sync_error = synchronisation_error(position)
        if reference is not None and open_loop is not None:
            self.mixer.reset()
            self.last_sync = np.zeros(2)
            rated = float(self.params['rated_current'])
            return np.clip(np.asarray(open_loop, dtype=float), -rated, rated)
        if reference is None:
            self.mixer.reset()
            self.last_sync = np.zeros(2)
            return np.zeros(2)
        self.max_sync_error = max(self.max_sync_error, abs(self.sync_error))
        current, self.last_sync = self.mixer.mix(np.asarray(demand, dtype=float),
                                                 np.asarray(reference) - position,
                                                 stamp_ns * 1e-9, at_rest)
        return current

    def configure(self, params: dict[str, Any]) -> None:
        """New coupling/dead-zone parameters from the next step (the coupling's learnt
        weights restart: the neuron is rebuilt); ``method``, ``period``, ``rated_current``
        are fixed at start."""
        merged = methods.merged({**self.params, **params})
        fixed = [k for k in ('method', 'period', 'rated_current') if merged[k] != self.params[k]]
        if fixed:
            raise ValueError(f'{", ".join(sorted(fixed))} cannot change while running')
        self.params, self.mixer = merged, methods.build_mixer(merged)
