"""Identification excitation: a pseudo-random binary sequence added to the valve demand.

Under closed-loop position hold the loop barely moves the valve, so the identifier sees no
excitation (its input-variance gate stays shut). ``PRBS`` adds ``±amplitude`` (A, effective
current, i.e. before dead-zone compensation) switched at random multiples of ``bit_period``
(s) inside the window [start, stop) of the stamp time (s). The bits come from a seeded
generator and are indexed by time, so a lockstep run stays deterministic and both valves can
be excited independently (``channel`` offsets the seed).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass
class PRBS:
    amplitude: float = 0.0      # A (0 = off)
    bit_period: float = 0.05    # s
    start: float = 0.0          # s
    stop: float = 0.0           # s
    seed: int = 0
    channel: int = 0
    _bits: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if self.amplitude < 0 or self.bit_period <= 0:
            raise ValueError('PRBS amplitude must be >= 0 and bit_period > 0')
        n = max(0, int(math.ceil((self.stop - self.start) / self.bit_period)))
        rng = np.random.default_rng([int(self.seed), int(self.channel)])
        self._bits = np.where(rng.random(n) < 0.5, -1.0, 1.0)

    def value(self, t: float) -> float:
        """Excitation (A) at time t (s); 0 outside the window."""
        if self.amplitude == 0 or not self.start <= t < self.stop:
            return 0.0
        index = min(int((t - self.start) / self.bit_period), self._bits.size - 1)
        return float(self.amplitude * self._bits[index])
