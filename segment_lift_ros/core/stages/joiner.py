"""Joining loop inputs by header stamp, for deterministic lockstep and idempotent resends.

A loop node (controllers, synchroniser) computes step k only when it holds every input
stamped t_k (compared as integer nanoseconds), computes each stamp at most once, and answers
a repeated stamp (the plant resends a measurement when a message was lost) with the output
it already sent. Every new stamp passes the stamp gate (``stamps.StampGate``): a stamp that
jumps beyond the window, goes backward or comes between two periods opens no slot and is
counted, so a hostile stamp can neither stall the node nor make it step twice.
"""
from __future__ import annotations

from typing import Any, Callable, Iterable

from .stamps import StampGate, StampWindow, Verdict


class StampJoiner:
    """Collect named inputs per stamp; call ``compute(stamp, inputs)`` once all are present."""

    def __init__(self, names: Iterable[str], compute: Callable[[int, dict[str, Any]], Any],
                 publish: Callable[[Any], None], window: StampWindow | None = None,
                 clock: Callable[[], int | None] = lambda: None, depth: int = 64) -> None:
        self.names = tuple(names)
        self.compute = compute
        self.publish = publish
        self.gate = StampGate(window or StampWindow())
        self.clock = clock
        self.depth = depth
        self._pending: dict[int, dict[str, Any]] = {}
        self._done: dict[int, Any] = {}

    @property
    def last_stamp(self) -> int | None:
        return self.gate.last_ns

    def add(self, name: str, stamp: int, value: Any) -> None:
        if stamp in self._done:
            if name == self.names[0]:
                self.publish(self._done[stamp])  # a resent driving input: answer again
            return
        now = self.clock()
        if stamp not in self._pending and not self._admit(stamp, now):
            return
        slot = self._pending.setdefault(stamp, {})
        slot[name] = value
        if len(slot) == len(self.names):
            self._complete(stamp, slot, now)
        elif len(self._pending) > self.depth:
            del self._pending[min(self._pending)]

    def _admit(self, stamp: int, now: int | None) -> bool:
        """Whether a message with a new stamp may open a slot."""
        if not self.gate.judge(stamp, now).refused:
            return True
        verdict = self.gate.check(stamp, now)   # counted; a restarted time base relocks
        if verdict is Verdict.RELOCKED:
            self._pending.clear()
            self._done.clear()
            return True
        return False

    def _complete(self, stamp: int, slot: dict[str, Any], now: int | None) -> None:
        del self._pending[stamp]
        if self.gate.last_ns != stamp and not self.gate.check(stamp, now).accepted:
            return                                  # overtaken by a later step meanwhile
        output = self.compute(stamp, slot)
        self._done[stamp] = output
        # The cache holds this stamp and the ``depth`` before it. Stamps enter it in rising
        # order (the gate accepts no stamp behind the last one), so the oldest is first.
        done = self._done
        while len(done) > self.depth + 1:
            del done[next(iter(done))]
        if self._pending:
            for old in [s for s in self._pending if s < stamp]:
                del self._pending[old]
        if output is not None:
            self.publish(output)

    def reset(self) -> None:
        self._pending.clear()
        self._done.clear()
        self.gate.reset()
