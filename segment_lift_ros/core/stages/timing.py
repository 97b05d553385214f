"""Loop timing as the lift manager sees it: measurement → valve command latency, misses.

For each measurement stamp the wall time of its arrival is noted; when the valve command of
the same stamp arrives, the difference is one latency sample. A measurement whose command
has not come when ``miss_after`` newer measurements have arrived is a missed command. The
figures cover the last ``window`` samples.

The plant stamps each measurement with its slot time t_0 + k·T (docs/contract.md §6.2), so a
gap of n·T between consecutive stamps is n − 1 missed periods (slots the plant integrated
without a measurement). T is ``period_ns`` when given, else the smallest stamp gap seen
(the period after two on-time measurements of a plant that stamps its slots; a driver
stamping its acquisition time jitters: give it the period); gaps are rounded to whole
periods.
"""
from __future__ import annotations

import time
from collections import deque

import numpy as np


class LoopTiming:
    """Latency p50/p99/max (ms) and missed commands over a sliding window."""

    def __init__(self, window: int = 1000, miss_after: int = 3,
                 clock=time.monotonic_ns, period_ns: int = 0) -> None:
        self._clock = clock
        self._arrivals: dict[int, int] = {}
        self._order: deque[int] = deque()
        self._latencies: deque[float] = deque(maxlen=window)
        self.miss_after = miss_after
        self.missed = 0
        self.answered_count = 0
        self.missed_periods = 0
        self._last_stamp: int | None = None
        self._fixed_period = period_ns > 0
        self._period_ns = int(period_ns)    # given, or the smallest stamp gap seen

    def measured(self, stamp_ns: int) -> None:
        if stamp_ns in self._arrivals:
            return
        self._arrivals[stamp_ns] = self._clock()
        if self._last_stamp is not None and stamp_ns > self._last_stamp:
            gap = stamp_ns - self._last_stamp
            if not self._fixed_period and (not self._period_ns or gap < self._period_ns):
                self._period_ns = gap
            self.missed_periods += max(0, (gap + self._period_ns // 2) // self._period_ns - 1)
        if self._last_stamp is None or stamp_ns > self._last_stamp:
            self._last_stamp = stamp_ns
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
        """Status key/values: missed_periods, latency_p50_ms, latency_p99_ms, latency_max_ms,
        missed_commands, answered_commands."""
        figures = {'missed_periods': str(self.missed_periods)}
        if self._latencies:
            values = np.asarray(self._latencies)
            p50, p99, peak = np.percentile(values, 50), np.percentile(values, 99), values.max()
            figures.update(latency_p50_ms=f'{p50:.3f}', latency_p99_ms=f'{p99:.3f}',
                           latency_max_ms=f'{peak:.3f}')
        else:
            figures.update(latency_p50_ms='nan', latency_p99_ms='nan', latency_max_ms='nan')
        figures.update(missed_commands=str(self.missed),
                       answered_commands=str(self.answered_count))
        return figures
