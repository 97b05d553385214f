"""The stamp gate: one step per period of the measurement clock, hostile stamps refused,
a real restart of the time base followed after a bounded number of messages."""
from __future__ import annotations

import pytest

from segment_lift_ros.core.stages.stamps import StampGate, StampWindow, Verdict

MS = 1_000_000
P = 10 * MS


def _gate(**kw) -> StampGate:
    return StampGate(StampWindow(period=0.01, **kw))


def test_regular_stamps_are_steps_and_a_resend_is_a_repeat():
    gate = _gate()
    assert [gate.check(k * P, k * P) for k in range(3)] == [Verdict.NEW] * 3
    assert gate.check(2 * P, 2 * P) is Verdict.REPEAT
    assert gate.last_ns == 2 * P


def test_one_far_future_or_past_stamp_is_refused_and_the_loop_goes_on():
    gate = _gate()
    for k in range(10):
        gate.check(k * P, k * P)
    assert gate.check(10 * P + 10**6 * 10**9, 10 * P) is Verdict.AHEAD   # +1e6 s
    assert gate.check(10 * P + 5 * 10**9, 10 * P) is Verdict.AHEAD       # +5 s
    assert gate.check(3 * P, 10 * P) is Verdict.BACKWARD                 # out of order
    assert gate.last_ns == 9 * P                                         # none adopted
    assert gate.check(10 * P, 10 * P) is Verdict.NEW                     # no stall
    assert gate.refused_total == 3


def test_extra_messages_between_periods_are_refused_not_steps():
    gate = _gate()
    gate.check(0, 0)
    verdicts = [gate.check(t * MS, t * MS) for t in (1, 2, 3, 4)]      # 4 extras in 4 ms
    assert verdicts == [Verdict.EARLY] * 4
    assert gate.check(P, P) is Verdict.NEW
    assert gate.counts['early'] == 4


def test_a_burst_of_extras_never_relocks():
    gate = _gate(relock_after=3)
    gate.check(0, 0)
    assert all(gate.check(t * MS, t * MS) is Verdict.EARLY for t in range(1, 5))
    assert gate.last_ns == 0


def test_a_restarted_time_base_is_followed_after_relock_after_consistent_stamps():
    gate = _gate(relock_after=5)
    for k in range(100):
        gate.check(k * P, k * P)
    # the plant restarts at 0 (and its /clock with it): stamps near the node clock again
    verdicts = [gate.check(k * P, k * P) for k in range(6)]
    assert verdicts[:4] == [Verdict.BACKWARD] * 4
    assert verdicts[4] is Verdict.RELOCKED and verdicts[5] is Verdict.NEW
    assert gate.last_ns == 5 * P


def test_hostile_stamps_far_from_the_node_clock_never_relock():
    gate = _gate(relock_after=3)
    gate.check(0, 0)
    for i in range(20):
        assert gate.check(10**15 + i * P, i * P).refused
    assert gate.check(P, P) is Verdict.NEW


def test_window_is_validated():
    with pytest.raises(ValueError):
        StampWindow(period=0.01, max_ahead=0.001)
    with pytest.raises(ValueError):
        StampWindow(period=0.0)
