"""Joining loop inputs by header stamp, for deterministic lockstep and idempotent resends.

A loop node computes step k only when it holds every input stamped t_k (compared as integer
nanoseconds), computes each stamp at most once, and answers a repeated stamp (the plant
resends a measurement when a message was lost) with the output it already sent.
"""
from __future__ import annotations

from typing import Any, Callable, Iterable


class StampJoiner:
    """Collect named inputs per stamp; call ``compute(stamp, inputs)`` once all are present."""

    def __init__(self, names: Iterable[str], compute: Callable[[int, dict[str, Any]], Any],
                 publish: Callable[[Any], None], window: int = 64) -> None:
        self.names = tuple(names)
        self.compute = compute
        self.publish = publish
        self.window = window
        self._pending: dict[int, dict[str, Any]] = {}
        self._done: dict[int, Any] = {}
        self.last_stamp: int | None = None

    def add(self, name: str, stamp: int, value: Any) -> None:
        if stamp in self._done:
            if name == self.names[0]:
                self.publish(self._done[stamp])  # a resent driving input: answer again
            return
        if self.last_stamp is not None and stamp < self.last_stamp:
            return  # older than what we already computed: stale
        slot = self._pending.setdefault(stamp, {})
        slot[name] = value
        if len(slot) == len(self.names):
            del self._pending[stamp]
            output = self.compute(stamp, slot)
            self.last_stamp = stamp
            self._done[stamp] = output
            for old in [s for s in self._done if s < stamp][:-self.window or None]:
                del self._done[old]
            for old in [s for s in self._pending if s < stamp]:
                del self._pending[old]
            if output is not None:
                self.publish(output)
        elif len(self._pending) > self.window:
            del self._pending[min(self._pending)]

    def reset(self) -> None:
        self._pending.clear()
        self._done.clear()
        self.last_stamp = None
