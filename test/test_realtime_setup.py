"""Real-time set-up, loop timing counts, the station's link watch and intra-process delivery."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from segment_lift_ros.nodes import _realtime
from segment_lift_ros.tools.link_watch import LinkState
from segment_lift_ros.tools.loop_timing import (BIN_NS, LatencyHistogram, LoopTimingStats,
                                                figures_from_status)

MS = 1_000_000
PERIOD_NS = 10 * MS


# --- SEGMENT_LIFT_RT ----------------------------------------------------------------------

def test_rt_spec_parses_each_option_and_round_trips():
    options = _realtime.parse('priority=80, cpus=0-1, mlock=1, timerslack=1000, gc=manual,'
                              'gc_period=2, cpu_latency=0, poll=200, lead=300')
    assert options == _realtime.RealtimeOptions(priority=80, cpus=(0, 1), mlock=True,
                                                timerslack_ns=1000, gc='manual', gc_period=2.0,
                                                cpu_latency_us=0, poll_us=200, lead_us=300)
    assert _realtime.parse(options.spec()) == options
    for text in ('', 'off', 'none', None):
        assert not _realtime.parse(text).active


@pytest.mark.parametrize('text', ['priority=100', 'gc=sometimes', 'colour=red', 'priority',
                                  'cpu_latency=-1', 'poll=-5', 'poll=fast', 'lead=-1',
                                  'lead=1000000'])
def test_rt_spec_refuses_bad_options(text):
    with pytest.raises(ValueError):
        _realtime.parse(text)


def _policy_of_threads(pid: int) -> dict[str, int]:
    """Thread name -> scheduling policy (0 other, 1 FIFO) of every thread of ``pid``."""
    out = {}
    for task in Path(f'/proc/{pid}/task').iterdir():
        name = (task / 'comm').read_text().strip()
        fields = (task / 'stat').read_text().rsplit(')', 1)[1].split()
        out[f'{name}/{task.name}'] = int(fields[38])      # field 41 of stat: policy
    return out


def _fifo_permitted() -> bool:
    probe = subprocess.run([sys.executable, '-c', 'import os; os.sched_setscheduler(0, '
                            'os.SCHED_FIFO, os.sched_param(1))'], capture_output=True)
    return probe.returncode == 0


@pytest.mark.ros
def test_a_node_started_with_rt_runs_its_ros_and_dds_threads_fifo_and_freezes_its_gc(
        ros_env, tmp_path):
    """SCHED_FIFO is set before rclpy.init, so every DDS thread inherits it (threads a library
    started at import, before the set-up, stay ordinary)."""
    if not _fifo_permitted():
        pytest.skip('SCHED_FIFO not permitted here (no CAP_SYS_NICE / RT budget)')
    log = tmp_path / 'node.log'
    env = dict(ros_env, SEGMENT_LIFT_RT='priority=7,gc=freeze')
    proc = subprocess.Popen([sys.executable, '-m', 'segment_lift_ros.nodes.synchroniser',
                             '--ros-args', '-r', '__ns:=/rt_test'], env=env,
                            stdout=open(log, 'w'), stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 30.0
        while 'real-time set-up' not in log.read_text():
            assert proc.poll() is None and time.monotonic() < deadline, log.read_text()
            time.sleep(0.1)
        policies = _policy_of_threads(proc.pid)
        dds = {name: p for name, p in policies.items() if name.startswith('dds.')}
        assert len(dds) >= 4, policies                        # receive, event, ... threads
        assert all(p == 1 for p in dds.values()), policies
        assert policies[f'python/{proc.pid}'] == 1            # the spin thread
        line = next(t for t in log.read_text().splitlines() if 'real-time set-up' in t)
        assert 'SCHED_FIFO 7' in line and 'gc frozen' in line, line
    finally:
        proc.terminate()
        assert proc.wait(20.0) == 0, log.read_text()[-2000:]


ORDINARY_START = """
import json, os, subprocess, sys, threading
from segment_lift_ros.nodes._realtime import start_ordinary
os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
ask = [sys.executable, '-c', 'import os; print(os.sched_getscheduler(0))']
def child():
    return int(subprocess.run(ask, capture_output=True, text=True).stdout)
def fails():
    raise FileNotFoundError('no such program')
inherited = child()
inside = start_ordinary(child)
try:
    start_ordinary(fails)
    raised = ''
except FileNotFoundError as err:
    raised = str(err)
after = os.sched_getscheduler(0)
seen = []
thread = threading.Thread(target=lambda: seen.append(os.sched_getscheduler(0)))
thread.start(); thread.join()
os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
ordinary = start_ordinary(child)
print(json.dumps([inherited, inside, raised, after, seen[0], ordinary]))
"""


def test_a_process_started_by_start_ordinary_begins_at_the_ordinary_priority():
    """A FIFO thread's child inherits FIFO (its whole Python start-up at that priority);
    started through ``start_ordinary`` it begins at SCHED_OTHER, the caller's error comes
    back to it, and the caller stays FIFO (its new threads too)."""
    if not _fifo_permitted():
        pytest.skip('SCHED_FIFO not permitted here (no CAP_SYS_NICE / RT budget)')
    out = subprocess.run([sys.executable, '-c', ORDINARY_START], capture_output=True,
                         text=True, env=dict(os.environ,
                                             PYTHONPATH=str(Path(__file__).parent.parent)))
    assert out.returncode == 0, out.stderr
    inherited, inside, raised, after, thread, ordinary = json.loads(out.stdout)
    fifo, other = os.SCHED_FIFO, os.SCHED_OTHER
    assert (inherited, inside, ordinary) == (fifo, other, other)
    assert raised == 'no such program'
    assert (after, thread) == (fifo, fifo)


def test_refused_rt_options_are_reported_and_the_process_runs_on():
    code = ('import json, resource; from segment_lift_ros.nodes import _realtime as r; '
            'resource.setrlimit(resource.RLIMIT_RTPRIO, (0, 0)); '
            'import os; os.setgid(65534); os.setuid(65534); '
            'print(json.dumps(r.apply_process(r.parse("priority=50,cpus=0"))))')
    if os.geteuid() != 0:
        pytest.skip('dropping privileges needs root')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         env=dict(os.environ, PYTHONPATH=str(Path(__file__).parent.parent)))
    assert out.returncode == 0, out.stderr
    assert 'refused' in out.stdout and '"cpus": [0]' in out.stdout, out.stdout


GC_ORDER = """
import gc, json
from segment_lift_ros.nodes import _realtime as r
stats = r.GcStats(); gc.callbacks.append(stats.callback)
out = {}
for mode in ('auto', 'freeze'):
    options = r.RealtimeOptions(gc=mode)
    stats.reset(); gc.disable()      # only the explicit collections are counted
    r.collect_before_build(options)
    before = stats.collections[2]
    nodes = [{'node': i, 'params': [float(i)] * 8} for i in range(20000)]   # "the build"
    stats.reset()
    text = r.after_startup(options)
    out[mode] = [before, stats.collections[2], gc.get_freeze_count(), text]
print(json.dumps(out))
"""


def test_the_full_collection_runs_before_the_nodes_are_built_and_none_after():
    """gc ``freeze``: the start-up collection happens before the build (a built node is
    matched by other processes and must spin at once); after the build only the freeze."""
    out = subprocess.run([sys.executable, '-c', GC_ORDER], capture_output=True, text=True,
                         env=dict(os.environ, PYTHONPATH=str(Path(__file__).parent.parent)))
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout)
    assert result['auto'][:3] == [0, 0, 0] and result['auto'][3] == 'gc automatic'
    before, after, frozen, text = result['freeze']
    assert (before, after) == (1, 0)
    assert frozen > 20000 and 'gc frozen' in text


def test_manual_gc_collects_only_when_due_and_idle():
    pacer = _realtime.GcPacer(_realtime.RealtimeOptions(gc='manual', gc_period=0.3))
    stats = _realtime.GcStats()
    import gc
    gc.callbacks.append(stats.callback)
    try:
        assert pacer.timeout(0.05) == 0.05                    # not due yet: a normal wait
        pacer.idle()
        assert sum(stats.collections) == 0
        time.sleep(0.35)
        assert pacer.timeout(0.05) == pacer.IDLE_PROBE        # due: look for an idle moment
        pacer.idle()
        assert stats.collections[2] == 1 and stats.max_pause_ns > 0
        assert pacer.timeout(0.05) == 0.05
    finally:
        gc.callbacks.remove(stats.callback)


# --- loop timing counts -------------------------------------------------------------------

def _loop(stats: LoopTimingStats, steps: int, latency_ns, t0: int = 10**18) -> int:
    for k in range(steps):
        stamp = t0 + k * PERIOD_NS
        stats.measurement(stamp)
        if latency_ns(k) is not None:
            stats.command(stamp, stamp + latency_ns(k))
    return t0 + steps * PERIOD_NS


def test_latency_quantiles_come_from_the_histogram_to_one_bin():
    rng = np.random.default_rng(3)
    values = (rng.gamma(4.0, 0.4, 5000) * MS).astype(np.int64)
    stats = LoopTimingStats(0.01)
    _loop(stats, values.size, lambda k: int(values[k]))
    fig = stats.figures()['latency']
    assert fig['n'] == values.size
    for q, key in ((50, 'p50_ms'), (99, 'p99_ms')):
        assert abs(fig[key] - np.percentile(values, q) / MS) <= BIN_NS / MS
    assert fig['max_ms'] == pytest.approx(values.max() / MS)


def test_a_measurement_without_its_command_before_the_next_one_is_a_missing_command():
    stats = LoopTimingStats(0.01)
    _loop(stats, 100, lambda k: None if k in (10, 11, 50) else 2 * MS)
    stats.measurement(10**18 + 100 * PERIOD_NS)        # closes step 99
    fig = stats.figures()
    assert fig['missing_commands'] == 3
    assert fig['latency']['n'] == 97
    stats.command(10**18 + 10 * PERIOD_NS, 10**18 + 12 * PERIOD_NS)  # it comes, too late
    assert stats.figures()['late_commands'] == 1


def test_skipped_ticks_are_missed_periods_and_a_late_tick_is_a_late_step():
    stats = LoopTimingStats(0.01)
    t0 = 10**18
    stamps = [t0 + k * PERIOD_NS for k in range(10)]
    stamps += [t0 + 13 * PERIOD_NS]                    # ticks 10, 11, 12 never came
    stamps += [t0 + 14 * PERIOD_NS + 4 * MS]           # tick 14 late by 4 ms (> period/4)
    stamps += [t0 + 15 * PERIOD_NS + 1 * MS]           # ordinary jitter
    stamps += [t0 + 16 * PERIOD_NS + 7 * MS]           # late by 7 ms: late, not skipped
    stamps += [t0 + 17 * PERIOD_NS]                    # back on the grid
    for stamp in stamps:
        stats.measurement(stamp)
        stats.command(stamp, stamp + MS)
    fig = stats.figures()
    assert fig['missed_periods'] == 3
    assert fig['late_steps'] == 2
    assert fig['max_lateness_ms'] == pytest.approx(7.0)
    assert fig['worst_gap_ms'] == pytest.approx(40.0)
    assert fig['missing_commands'] == 0


def test_a_measurement_stamped_on_its_slot_that_arrives_late_is_a_late_step():
    stats = LoopTimingStats(0.01)
    t0 = 10**18
    arrivals = {3: 3 * MS, 7: 6 * MS}                  # late ticks of a slot-stamping plant
    for k in range(10):
        stamp = t0 + k * PERIOD_NS
        stats.measurement(stamp, stamp + arrivals.get(k, MS // 5))
        stats.command(stamp, stamp + 2 * MS)
    fig = stats.figures()
    assert (fig['late_steps'], fig['missed_periods']) == (2, 0)
    assert fig['max_lateness_ms'] == pytest.approx(6.0)


def test_latency_histogram_keeps_an_exact_max_beyond_its_range():
    h = LatencyHistogram()
    h.add(3 * MS)
    h.add(250 * MS)                                    # beyond the 100 ms range
    assert h.max_ns == 250 * MS and h.quantile_ms(1.0) == pytest.approx(250.0)
    assert h.quantile_ms(0.5) == pytest.approx(3.01)


def test_loop_timing_status_values_read_back_as_figures():
    stats = LoopTimingStats(0.01)
    _loop(stats, 50, lambda k: MS)
    fig = stats.figures()
    values = {'period_ms': '10', 'measurements': '50', 'missing_commands': '0',
              'late_commands': '0', 'missed_periods': '0', 'late_steps': '0',
              'max_lateness_ms': '0', 'worst_gap_ms': '10', 'gc_collections': '1/0/0',
              'gc_max_pause_ms': '0.1'}
    for part in ('latency', 'window'):
        values.update({f'{part}_{k}': str(v) for k, v in fig[part].items()})
    back = figures_from_status(values)
    assert back['latency']['p99_ms'] == pytest.approx(fig['latency']['p99_ms'])
    assert back['measurements'] == 50 and back['gc_collections'] == '1/0/0'


# --- the station's link watch ---------------------------------------------------------------

def test_link_watch_marks_a_gap_from_silence_and_its_end():
    link = LinkState(timeout=0.3)
    assert link.values(0.0)['link'] == 'waiting'
    assert link.heard(1.0, 100)                        # waiting -> up
    assert not link.heard(1.01, 110)
    assert not link.check(1.2)
    assert link.check(1.4)                             # 0.39 s silent: down
    values = link.values(3.0)
    assert values['link'] == 'down' and values['down_after_stamp_ns'] == '110'
    assert float(values['down_for_s']) == pytest.approx(1.99)
    assert link.heard(5.01, 900)                       # back: one gap of 4 s
    values = link.values(5.1)
    assert values['link'] == 'up' and values['gaps'] == '1'
    assert float(values['last_gap_s']) == pytest.approx(4.0)
    assert (values['last_before_stamp_ns'], values['first_after_stamp_ns']) == ('110', '900')


# --- intra-process delivery ------------------------------------------------------------------

# The child process of the intra-process tests: the bus installed before two nodes a, b of
# this process are built, a node c in another context (another participant: "another
# process" to DDS), and the helpers each test needs around them. ``{ns}`` is the namespace.
_BUS_CHILD_PRELUDE = r'''
import time, rclpy
from std_msgs.msg import Header, String
from rclpy.experimental import EventsExecutor
from segment_lift_ros.tools import intra_process, single_process
intra_process.install()
from segment_lift_ros.nodes._runtime import spin_nodes
rclpy.init()
a = rclpy.create_node('a', namespace='{ns}'); b = rclpy.create_node('b', namespace='{ns}')
outside = rclpy.Context(); rclpy.init(context=outside)
c = rclpy.create_node('c', namespace='{ns}', context=outside)


def wait_matched(*pairs):
    """Wait (10 s at most) until each (publisher, n) has n matched subscriptions."""
    deadline = time.monotonic() + 10
    while (any(p.get_subscription_count() < n for p, n in pairs)
           and time.monotonic() < deadline):
        time.sleep(0.05)
    return tuple(p.get_subscription_count() for p, _ in pairs)


def far_executor():
    """c's executor, made once c's subscriptions exist."""
    executor = EventsExecutor(context=outside)
    executor.add_node(c)
    return executor


def spin_far(executor, done, timeout=5.0):
    """Spin c until ``done()`` or ``timeout`` s."""
    end = time.monotonic() + timeout
    while not done() and time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
'''


def _run_bus_child(ros_env, namespace: str, body: str) -> subprocess.CompletedProcess:
    """Run ``body`` after the bus child's prelude in a fresh Python process."""
    code = _BUS_CHILD_PRELUDE.replace('{ns}', namespace) + body
    return subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          env=ros_env, timeout=60)


@pytest.mark.ros
def test_composed_nodes_hand_messages_over_in_process_and_still_publish_to_other_processes(
        ros_env):
    """Routed subscriptions get the publisher's object, FIFO, with no executor dispatch; a
    subscriber in another context still gets every message over DDS."""
    out = _run_bus_child(ros_env, '/ipt', r'''
pub = a.create_publisher(Header, 'chain', 100)
got, sent = [], []
b.create_subscription(Header, 'chain', got.append, 100)
far = []
c.create_subscription(Header, 'chain', far.append, 100)
bus = intra_process.IntraProcessBus([a, b])
assert bus.routes == {'/ipt/chain': 1}, bus.routes
wait_matched((pub, 2))
far_ex = far_executor()
for i in range(50):
    msg = Header(frame_id=str(i)); sent.append(msg); pub.publish(msg)
spin_nodes([a, b], should_stop=lambda: len(got) >= 50, bus=bus)
spin_far(far_ex, lambda: len(far) >= 50)
assert all(g is s for g, s in zip(got, sent)) and len(got) == 50
assert [m.frame_id for m in far] == [str(i) for i in range(50)], len(far)
print('OK', bus.delivered)
''')
    assert out.returncode == 0 and 'OK 50' in out.stdout, out.stdout + out.stderr[-3000:]


def test_a_chain_in_the_composed_process_writes_to_other_processes_after_it_ends(ros_env):
    """The message that starts a chain is written to DDS at once (held too with
    ``hold_chain_start``); what is published while the chain is queued or runs reaches the
    next node of the process at once and other processes when the drain ends; what is still
    held when the bus closes goes out then."""
    out = _run_bus_child(ros_env, '/ipd', r'''
first = a.create_publisher(Header, 'first', 10)
second = b.create_publisher(Header, 'second', 10)
lone = b.create_publisher(Header, 'lone', 10)
held_when_delivered = []
b.create_subscription(Header, 'first', lambda m: second.publish(Header(frame_id=m.frame_id)), 10)
a.create_subscription(Header, 'second',
                      lambda m: held_when_delivered.append(len(intra_process._DEFERRED)), 10)
far = []
c.create_subscription(Header, 'first', lambda m: far.append('first ' + m.frame_id), 10)
c.create_subscription(Header, 'second', lambda m: far.append('second ' + m.frame_id), 10)
c.create_subscription(Header, 'lone', lambda m: far.append('lone ' + m.frame_id), 10)
bus = intra_process.IntraProcessBus([a, b])
assert wait_matched((first, 2), (second, 2), (lone, 1)) == (2, 2, 1), 'discovery did not complete'
far_ex = far_executor()
first.publish(Header(frame_id='0'))            # starts a chain: written at once
assert intra_process._DEFERRED == []
lone.publish(Header(frame_id='0'))             # the chain is queued: held until it is done
assert len(intra_process._DEFERRED) == 1
spin_nodes([a, b], should_stop=lambda: len(held_when_delivered) >= 1, bus=bus)
assert held_when_delivered == [2], held_when_delivered    # 'lone', 'second' held meanwhile
assert intra_process._DEFERRED == []                      # and written when the drain ended
first.publish(Header(frame_id='1'))
lone.publish(Header(frame_id='1'))             # held: the bus closes before any drain
bus.close()
assert intra_process._DEFERRED == [] and intra_process.WRITE_FAILURES['count'] == 0
spin_far(far_ex, lambda: len(far) >= 5)
assert sorted(far) == ['first 0', 'first 1', 'lone 0', 'lone 1', 'second 0'], far
bus = intra_process.IntraProcessBus([a, b], hold_chain_start=True)   # the composed loop's bus
first.publish(Header(frame_id='2'))            # starts a chain, and its write is held too
assert len(intra_process._DEFERRED) == 1
bus.close()
spin_far(far_ex, lambda: len(far) >= 6)
assert 'first 2' in far, far
print('OK')
''')
    assert out.returncode == 0 and 'OK' in out.stdout, out.stdout + out.stderr[-3000:]


def test_a_held_write_that_fails_is_counted_and_reported_while_the_process_runs(ros_env):
    """A held DDS write that raises (here: a message of the wrong type) is counted, the
    writes held beside it still go out, and the composed process's watcher logs it within
    its period instead of only at shutdown."""
    out = _run_bus_child(ros_env, '/ipf', r'''
first = a.create_publisher(Header, 'first', 10)
lone = b.create_publisher(Header, 'lone', 10)
done = []
b.create_subscription(Header, 'first', lambda m: done.append(m.frame_id), 10)
far = []
c.create_subscription(Header, 'lone', lambda m: far.append(m.frame_id), 10)
bus = intra_process.IntraProcessBus([a, b])
single_process.WriteFailureWatch(a, period=0.05)
wait_matched((lone, 1))
far_ex = far_executor()
first.publish(Header(frame_id='0'))            # a chain is queued: the next writes are held
lone.publish(String(data='not a Header'))      # raises only when it is written
lone.publish(Header(frame_id='after'))
assert len(intra_process._DEFERRED) == 2
assert intra_process.write_failures_since(0) == (0, '')
end = time.monotonic() + 0.5
spin_nodes([a, b], should_stop=lambda: time.monotonic() > end, bus=bus)
assert done == ['0'] and intra_process._DEFERRED == []
count, warning = intra_process.write_failures_since(0)
assert count == 1 and '/ipf/lone' in warning, (count, warning)
assert intra_process.write_failures_since(1) == (1, '')
spin_far(far_ex, lambda: bool(far))
assert far == ['after'], far
bus.close()
print('OK')
''')
    assert out.returncode == 0 and 'OK' in out.stdout, out.stdout + out.stderr[-3000:]
    assert '1 held DDS write(s) failed (1 so far), the last: /ipf/lone' in out.stderr, (
        out.stderr[-3000:])


def test_the_spin_thread_runs_with_a_tight_timer_slack(ros_env):
    """The executor's zero-timeout look waits out the thread's timer slack (50 µs by
    default): spin_nodes sets 1 ns on the thread that spins."""
    import ctypes
    import threading

    import rclpy

    from segment_lift_ros.nodes._runtime import spin_nodes

    pr_get_timerslack = 30
    libc = ctypes.CDLL(None)
    seen: dict = {}

    def spin() -> None:
        _realtime.set_timer_slack(50_000)              # an ordinary thread's default
        seen['before'] = libc.prctl(pr_get_timerslack, 0, 0, 0, 0)
        spin_nodes([node], should_stop=lambda: True)
        seen['after'] = libc.prctl(pr_get_timerslack, 0, 0, 0, 0)

    rclpy.init()
    try:
        node = rclpy.create_node('slack_probe')
        thread = threading.Thread(target=spin)
        thread.start()
        thread.join(30)
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
    assert seen['before'] == 50_000
    assert seen['after'] == _realtime.SPIN_TIMER_SLACK_NS == 1


def test_the_poll_option_caps_the_spin_loops_wait(ros_env, monkeypatch):
    """poll=2000: an idle spin loop comes round every 2 ms instead of sleeping its 50 ms."""
    import rclpy

    from segment_lift_ros.nodes import _runtime

    def rounds(options) -> int:
        """Rounds of the spin loop in 0.5 s from its first one."""
        monkeypatch.setitem(_runtime.REALTIME, 'options', options)
        count, end = [0], [None]

        def should_stop() -> bool:
            if end[0] is None:
                end[0] = time.monotonic() + 0.5
            count[0] += 1
            return time.monotonic() >= end[0]
        _runtime.spin_nodes([node], should_stop=should_stop)
        return count[0]

    rclpy.init()
    try:
        node = rclpy.create_node('poll_probe')
        polled = rounds(_realtime.RealtimeOptions(poll_us=2000))
        blocking = rounds(_realtime.RealtimeOptions())
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
    assert blocking <= 12, blocking              # 0.5 s / 50 ms = 10
    assert polled >= max(30, 3 * blocking), (polled, blocking)   # 0.5 s / 2 ms = 250


class _Slots:
    """A DeadlineStep every 10 ms; records how late each step ran and whether its own
    timer was taken over."""

    def __init__(self) -> None:
        self.next_ns = time.monotonic_ns() + PERIOD_NS
        self.late_ns: list[int] = []
        self.taken_over = self.handed_back = False

    def next_deadline_ns(self) -> int:
        return self.next_ns

    def take_over(self) -> None:
        self.taken_over = True

    def run_deadline(self) -> None:
        self.late_ns.append(time.monotonic_ns() - self.next_ns)
        self.next_ns += PERIOD_NS

    def hand_back(self) -> None:
        self.handed_back = True


def _spin_for(monkeypatch, nodes, options, seconds: float, **kwargs) -> None:
    """``_runtime.spin_nodes(nodes)`` for ``seconds`` under the real-time ``options``."""
    from segment_lift_ros.nodes import _runtime
    monkeypatch.setitem(_runtime.REALTIME, 'options', options)
    end = time.monotonic() + seconds
    _runtime.spin_nodes(nodes, should_stop=lambda: time.monotonic() >= end, **kwargs)


def test_with_a_lead_the_spin_loop_runs_a_nodes_step_at_its_deadline(ros_env, monkeypatch):
    """lead=300: the loop (no poll: it would otherwise wait 50 ms a round) wakes before each
    10 ms deadline and runs the node's step near it, and the node's timers still run; a lead
    longer than the period does not starve the executor; without a lead the step is the
    node's own business (never run by the loop)."""
    import rclpy

    def run(options) -> tuple[_Slots, int]:
        node.spin_deadline = slots = _Slots()
        fired[0] = 0
        _spin_for(monkeypatch, [node], options, 0.5)
        return slots, fired[0]

    rclpy.init()
    fired = [0]
    try:
        node = rclpy.create_node('deadline_probe')
        node.create_timer(0.02, lambda: fired.__setitem__(0, fired[0] + 1))
        led, led_timer = run(_realtime.RealtimeOptions(lead_us=300))
        long, long_timer = run(_realtime.RealtimeOptions(lead_us=15_000))
        plain, _ = run(_realtime.RealtimeOptions())
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
    assert led.taken_over and not plain.taken_over and plain.late_ns == []
    # a loop with lead keeps the steps to its end; one without hands them back at its start
    assert not led.handed_back and not long.handed_back and plain.handed_back
    assert 45 <= len(led.late_ns) <= 51, len(led.late_ns)        # 0.5 s / 10 ms
    assert np.median(led.late_ns) < 1_000_000, led.late_ns
    assert led_timer >= 15 and long_timer >= 15, (led_timer, long_timer)   # 0.5 s / 20 ms
    assert 45 <= len(long.late_ns) <= 51, len(long.late_ns)


def test_real_time_loop_processes_poll_unless_told_otherwise():
    from segment_lift_ros.tools.launcher import (COMPOSED_POLL, LOOP_RT, SEPARATE_POLL,
                                                 with_poll)
    assert with_poll(LOOP_RT, True) == f'{LOOP_RT},{COMPOSED_POLL}'
    assert with_poll(LOOP_RT, False) == f'{LOOP_RT},{SEPARATE_POLL}'
    assert _realtime.parse(with_poll(LOOP_RT, True)).poll_us == 200
    assert _realtime.parse(with_poll(LOOP_RT, True)).lead_us == 300
    assert _realtime.parse(with_poll(LOOP_RT, False)).lead_us == 0
    assert _realtime.parse(with_poll(LOOP_RT, False)).poll_us == 1000
    assert with_poll('priority=80,poll=0', True) == 'priority=80,poll=0,lead=300'  # own poll
    assert with_poll('priority=80,lead=0', True) == 'priority=80,lead=0,poll=200'  # own lead
    assert _realtime.parse(with_poll('priority=80,lead=0', True)).lead_us == 0
    assert with_poll('', False) == '' and with_poll('0', True) == '0'        # off stays off


def test_a_real_time_plant_spun_again_without_lead_keeps_stepping_on_its_slots(ros_env,
                                                                                monkeypatch):
    """The spin loop runs the plant's slots with a lead; a later spin without one hands them
    back: the plant's own timer, re-armed at a slot, steps it on time (before, the timer
    stayed cancelled and the plant never stepped again; a timer re-armed between two slots
    runs each step late by the same offset: 2.5-3 ms in the runs that caught it)."""
    import rclpy
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import JointState

    from segment_lift_ros import contract
    from segment_lift_ros.nodes.plant import PlantNode

    def spin(options, seconds: float) -> tuple[int, list[int]]:
        got.clear()
        lateness.clear()
        _spin_for(monkeypatch, [plant, probe], options, seconds, period=0.002)
        return len(got), list(lateness)

    rclpy.init()
    got: list = []
    lateness: list[int] = []
    try:
        plant = PlantNode(namespace='/lift_hand_back_test', parameter_overrides=[
            Parameter('mode', value='realtime'), Parameter('require_authority', value=False)])
        pacer_tick = plant.timing.pacer.tick

        def tick():
            result = pacer_tick()
            lateness.append(result.lateness_ns)
            return result

        monkeypatch.setattr(plant.timing.pacer, 'tick', tick)
        probe = rclpy.create_node('hand_back_probe', namespace='/lift_hand_back_test')
        probe.create_subscription(JointState, contract.PLANT_DISPLACEMENT, got.append,
                                  contract.LOOP_QOS)
        led, led_late = spin(_realtime.RealtimeOptions(lead_us=300), 0.6)
        own, own_late = spin(_realtime.RealtimeOptions(), 0.6)
        probe.destroy_node()
        plant.destroy_node()
    finally:
        rclpy.try_shutdown()
    # ticks (the first spin's first one integrates the ~0.3 s since the plant was built)
    assert led >= 20 and len(led_late) >= 20, (led, len(led_late))
    assert own >= 30 and len(own_late) >= 40, (own, len(own_late))    # 0.6 s at 10 ms
    # on the slots: the timer's wake-up late (175 µs median here), not an offset of the grid
    assert np.median(own_late) < 1_500_000, own_late
