"""The machine reference ring (tools.ring_reference): it cycles, in one process and across
processes, and a token lost to a link that had not matched yet is sent again."""
from __future__ import annotations

import time

import pytest

from segment_lift_ros.tools import ring_reference


def test_a_token_lost_before_the_ring_closed_is_sent_again(ros_env):
    import rclpy
    rclpy.init()
    try:
        run = ring_reference.new_run_id()
        head, last = ring_reference.RingMember(0, 3, run), ring_reference.RingMember(2, 3, run)
        head.send()                           # no member 1 to take it yet: lost
        middle = ring_reference.RingMember(1, 3, run)
        # another run's ring has topics of its own: two rings on one domain never mix
        assert ring_reference.RingMember(0, 3, ring_reference.new_run_id()).inbound != head.inbound
        from rclpy.experimental import EventsExecutor
        executor = EventsExecutor()
        for m in (head, middle, last):
            executor.add_node(m.node)
        started = time.monotonic()
        while len(head.returned_at) < 20 and time.monotonic() - started < 10.0:
            executor.spin_once(timeout_sec=0.05)
            head.resend_if_lost()
        executor.shutdown()
        assert len(head.returned_at) >= 20, f'{len(head.returned_at)} cycles in 10 s'
        assert head.resent >= 1                 # the first token was given up and sent again
        # every token sent came back once under its own number, was given up, or is the
        # one under way: none counted twice, none dropped uncounted
        assert head.token == len(head.cycles) + head.resent + 1
        assert len(head.returned_at) == len(head.cycles) and all(c > 0 for c in head.cycles)
    finally:
        rclpy.try_shutdown()


@pytest.mark.parametrize('composed', [True, False])
def test_the_ring_cycles_and_reports_its_rate(ros_env, composed):
    result = ring_reference.measure(size=3, seconds=1.0, composed=composed, env=ros_env)
    assert 'error' not in result, result
    assert result['layout'] == ('one process' if composed else '3 processes')
    # a ring of 3 on the slowest machine seen here passes hundreds of cycles a second
    assert result['cycles_per_s'] > 100, result
    assert result['cycles'] >= 100, result
    assert 0.0 < result['hop_median_ms'] < 10.0, result
    lines = ring_reference.format_lines({'x': result})
    assert f'{result["cycles_per_s"]:8.0f} cycles/s' in lines[1]
