"""Loop timing as the lift manager sees it: measurement → valve command latency, misses.

For each measurement stamp the wall time of its arrival is noted; when the valve command of
the same stamp arrives, the difference is one latency sample. A measurement whose command
has not come when ``miss_after`` newer measurements have arrived is a missed command. The
figures cover the last ``window`` samples.
"""
from __future__ import annotations

import time
from collections import deque

import numpy as np


class LoopTiming:
    """Latency p50/p99/max (ms) and missed commands over a sliding window."""

    def __init__(self, window: int = 1000, miss_after: int = 3,
                 clock=time.monotonic_ns) -> None:
        self._clock = clock
        self._arrivals: dict[int, int] = {}
        self._order: deque[int] = deque()
        self._latencies: deque[float] = deque(maxlen=window)
        self.miss_after = miss_after
        self.missed = 0
        self.answered_count = 0

    def measured(self, stamp_ns: int) -> None:
        if stamp_ns in self._arrivals:
            return
        self._arrivals[stamp_ns] = self._clock()
        self._order.append(stamp_ns)
        while len(self._order) > self.miss_after:
            old = self._order.popleft()
            if self._arrivals.pop(old, None) is not None:
                self.missed += 1

    def answered(self, stamp_ns: int) -> None:
        arrived = self._arrivals.pop(stamp_ns, None)
        if arrived is not None:
            self._latencies.append((self._clock() - arrived) * 1e-6)
            self.answered_count += 1

    def summary(self) -> dict[str, str]:
        """Status key/values: latency_p50_ms, latency_p99_ms, latency_max_ms,
        missed_commands, answered_commands."""
        if self._latencies:
            values = np.asarray(self._latencies)
            p50, p99, peak = np.percentile(values, 50), np.percentile(values, 99), values.max()
            figures = {'latency_p50_ms': f'{p50:.3f}', 'latency_p99_ms': f'{p99:.3f}',
                       'latency_max_ms': f'{peak:.3f}'}
        else:
            figures = {'latency_p50_ms': 'nan', 'latency_p99_ms': 'nan',
                       'latency_max_ms': 'nan'}
        figures.update(missed_commands=str(self.missed),
                       answered_commands=str(self.answered_count))
        return figures
