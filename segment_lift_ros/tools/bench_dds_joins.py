"""Benchmark: does a joining participant stall a running 100 Hz publisher? (prints figures)

    python -m segment_lift_ros.tools.bench_dds_joins [--transport loopback-udp,environment]
        [--joins 6] [--join-life 3] [--join-gap 2] [--domain-id N]
    segment-lift bench-dds-joins ...

Per transport (``tools.dds_transport``: ``loopback-udp`` = the launcher's default,
``environment`` = rmw_fastrtps as the environment configures it, shared memory included
under LOCALHOST): one process publishes a JointState every 10 ms (reliable, keep-last 10,
EventsExecutor timer) and times each ``publish()`` call; two readers in other processes
(reliable, best effort) record stamp and arrival of every message; after a settle, a third
reader process joins ``--joins`` times, each living ``--join-life`` s, ``--join-gap`` s
apart — what a node restarted by hand or a late recorder does. Printed per transport: the
longest ``publish()``, how many took over 50 ms, the publisher's ticks lost (timer gaps over
15 ms), and per reader the samples that arrived over 20 ms late and the stamp gaps.

Found with it (docs/design.md §8): under LOCALHOST, ``publish()`` blocked for 324-337 ms
1-4 times in six joins, in each of 7 runs (Fast DDS's shared-memory port health check
sleeping 333 ms under a lock, eProsima/Fast-DDS#6535); over loopback UDP the longest was
5.4-5.7 ms (3 runs).
A figure, not a test: the stall depends on timing.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np

from ..nodes._realtime import start_ordinary
from . import dds_transport
from .ring_reference import last_error_line, last_json_line

TOPIC = 'bench_dds_joins_{run}'
PERIOD_S = 0.01
SETTLE_S = 6.0            # before the first join: the readers' own start-up stalls pass
SLOW_PUBLISH_MS = 50.0
LATE_MS = 20.0
GAP_MS = 15.0
_STOP = {'flag': False}      # joiner_loop: set on SIGINT


def _child(role: str, run: str, seconds: float) -> int:
    """One process of the bench: ``pub``, ``reliable``, ``best_effort`` or ``joiner``.
    Prints one JSON line: the publisher's (stamp ns, publish ns) pairs or a reader's
    (stamp ns, arrival ns)."""
    import rclpy
    from rclpy.experimental.events_executor import EventsExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    rclpy.init()
    node = rclpy.create_node(f'bench_dds_joins_{role}_{os.getpid()}')
    executor = EventsExecutor()
    executor.add_node(node)
    topic = TOPIC.format(run=run)
    rows: list[tuple[int, int]] = []
    if role == 'pub':
        publisher = node.create_publisher(JointState, topic, QoSProfile(
            depth=10, reliability=ReliabilityPolicy.RELIABLE))

        def tick() -> None:
            msg = JointState()
            msg.name, msg.position = ['left', 'right'], [0.0, 0.0]
            now = time.time_ns()
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(now, 10 ** 9)
            publisher.publish(msg)
            rows.append((now, time.time_ns() - now))
        node.create_timer(PERIOD_S, tick)
    else:
        reliability = (ReliabilityPolicy.BEST_EFFORT if role == 'best_effort'
                       else ReliabilityPolicy.RELIABLE)

        def heard(msg) -> None:
            rows.append((msg.header.stamp.sec * 10 ** 9 + msg.header.stamp.nanosec,
                         time.time_ns()))
        node.create_subscription(JointState, topic, heard,
                                 QoSProfile(depth=10, reliability=reliability))
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
    print(json.dumps({'role': role, 'rows': rows}), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def _spawn(role: str, run: str, seconds: float, env: dict[str, str]) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, '-m', __name__, '--child', role, '--run', run,
                             '--seconds', str(seconds)], env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def _collect(proc: subprocess.Popen) -> list[tuple[int, int]]:
    try:
        out, err = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
    result = last_json_line(out)
    if result is None:
        raise RuntimeError(f'bench child failed: {last_error_line(err)}')
    return [tuple(row) for row in result['rows']]


def _joiner_loop(every_s: float, life_s: float, seconds: float) -> int:
    """Child ``joiner_loop``: a ``joiner`` process (a new participant: a tool's own process)
    every ``every_s`` s, each living ``life_s`` s, for ``seconds`` s or until SIGINT or the
    parent is gone. It and its joiners run at the ordinary priority, whatever the parent's
    (an operator's tool is no real-time process). Prints the number of joiners started."""
    try:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except (AttributeError, OSError):
        pass
    started, end = 0, time.monotonic() + seconds
    parent, run = os.getppid(), f'joiners_{os.getpid()}'
    while time.monotonic() < end and os.getppid() == parent and not _STOP['flag']:
        began = time.monotonic()
        proc = _spawn('joiner', run, life_s, dict(os.environ))
        started += 1
        while time.monotonic() - began < every_s and not _STOP['flag']:
            time.sleep(0.05)
        if proc.poll() is None and _STOP['flag']:
            proc.send_signal(signal.SIGINT)     # a clean exit leaves no stale shared memory
        try:
            proc.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()
    print(json.dumps({'role': 'joiner_loop', 'rows': [], 'started': started}), flush=True)
    return 0


class Joiners:
    """A bare participant started every ``every_s`` s, each living ``life_s`` s, until
    :meth:`stop`: an operator's tool coming and going beside a running suite (``segment-lift
    bench --joiners``). One child process (``joiner_loop``) starts them, so the measuring
    process never forks while it measures. ``env``: the tool's environment (the
    shell's, not the suite's)."""

    def __init__(self, env: dict[str, str], every_s: float, life_s: float | None = None) -> None:
        self.env, self.every_s = dict(env), float(every_s)
        self.life_s = float(life_s) if life_s is not None else max(0.5, 0.75 * self.every_s)
        self._proc: subprocess.Popen | None = None

    def start(self, seconds: float = 3600.0) -> 'Joiners':
        self._proc = start_ordinary(      # not even its imports at the measurer's FIFO
            lambda: subprocess.Popen(
                [sys.executable, '-m', __name__, '--child', 'joiner_loop', '--run', '-',
                 '--seconds', str(seconds), '--every', str(self.every_s),
                 '--life', str(self.life_s)], env=self.env, text=True,
                stdout=subprocess.PIPE, stderr=subprocess.PIPE))
        return self

    def stop(self) -> int:
        """Stop the joiners; returns how many participants were created."""
        if self._proc is None:
            return 0
        self._proc.send_signal(signal.SIGINT)
        try:
            out, _ = self._proc.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            out, _ = self._proc.communicate()
        result = last_json_line(out or '')
        return int(result['started']) if result else 0


def publisher_figures(rows: list[tuple[int, int]]) -> dict:
    """Longest publish() (ms), publishes over SLOW_PUBLISH_MS, ticks lost (gaps > GAP_MS)."""
    if not rows:
        return {'publishes': 0}
    data = np.array(rows, dtype=np.int64)
    took = data[:, 1] / 1e6
    gaps = np.diff(data[:, 0]) / 1e6
    lost = int(np.sum(np.round(gaps[gaps > GAP_MS] / (PERIOD_S * 1e3)) - 1))
    return {'publishes': len(rows), 'max_publish_ms': round(float(took.max()), 1),
            'slow_publishes': int(np.sum(took > SLOW_PUBLISH_MS)), 'ticks_lost': lost}


def reader_figures(rows: list[tuple[int, int]], skip_s: float) -> dict:
    """After the first ``skip_s`` s: samples, p99/max delay (ms), samples later than LATE_MS
    and stamp gaps over GAP_MS."""
    data = np.array(rows, dtype=np.int64).reshape(-1, 2)
    if len(data):
        data = data[data[:, 0] - data[0, 0] > skip_s * 1e9]
    if not len(data):
        return {'samples': 0}
    delay = (data[:, 1] - data[:, 0]) / 1e6
    gaps = np.diff(data[:, 0]) / 1e6
    return {'samples': len(data), 'p99_ms': round(float(np.percentile(delay, 99)), 2),
            'max_ms': round(float(delay.max()), 1), 'late': int(np.sum(delay > LATE_MS)),
            'gaps': int(np.sum(gaps > GAP_MS))}


def measure(transport: str, joins: int, join_life: float, join_gap: float) -> dict:
    """One transport's run (see the module docstring)."""
    env = dds_transport.apply(dict(os.environ, PYTHONUNBUFFERED='1'), transport)
    run = f'{os.getpid()}_{os.urandom(3).hex()}'
    total = SETTLE_S + joins * (join_life + join_gap) + 2.0
    pub = _spawn('pub', run, total + 2.0, env)
    time.sleep(0.5)
    readers = [_spawn(role, run, total, env) for role in ('reliable', 'best_effort')]
    time.sleep(SETTLE_S)
    for _ in range(joins):
        _collect(_spawn('joiner', run, join_life, env))
        time.sleep(join_gap)
    figures = {'transport': transport, 'describe': dds_transport.describe(env),
               'publisher': publisher_figures(_collect(pub))}
    for role, proc in zip(('reliable', 'best_effort'), readers):
        figures[role] = reader_figures(_collect(proc), SETTLE_S - 1.0)
    return figures


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='segment-lift bench-dds-joins',
                                     description=__doc__.split('\n\n')[0])
    parser.add_argument('--transport', default=','.join(dds_transport.CHOICES),
                        help='comma-separated transports to compare')
    parser.add_argument('--joins', type=int, default=6)
    parser.add_argument('--join-life', type=float, default=3.0)
    parser.add_argument('--join-gap', type=float, default=2.0)
    parser.add_argument('--domain-id', type=int, default=None)
    parser.add_argument('--json', action='store_true', help='one JSON line per transport')
    parser.add_argument('--child', help=argparse.SUPPRESS)
    parser.add_argument('--run', help=argparse.SUPPRESS)
    parser.add_argument('--seconds', type=float, default=0.0, help=argparse.SUPPRESS)
    parser.add_argument('--every', type=float, default=4.0, help=argparse.SUPPRESS)
    parser.add_argument('--life', type=float, default=3.0, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child == 'joiner_loop':
        signal.signal(signal.SIGINT, lambda *_: _STOP.update(flag=True))
        return _joiner_loop(args.every, args.life, args.seconds)
    if args.child:
        return _child(args.child, args.run, args.seconds)
    if args.domain_id is not None:
        os.environ['ROS_DOMAIN_ID'] = str(args.domain_id)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')   # as segment-lift bench
    for transport in [t.strip() for t in args.transport.split(',') if t.strip()]:
        figures = measure(transport, args.joins, args.join_life, args.join_gap)
        if args.json:
            print(json.dumps(figures))
            continue
        p, rel, be = figures['publisher'], figures['reliable'], figures['best_effort']
        print(f'{transport}: {figures["describe"]}')
        print(f'  publisher    {p.get("publishes", 0)} publishes, longest '
              f'{p.get("max_publish_ms", "-")} ms, {p.get("slow_publishes", 0)} over '
              f'{SLOW_PUBLISH_MS:.0f} ms, {p.get("ticks_lost", 0)} ticks lost')
        for name, r in (('reliable', rel), ('best effort', be)):
            print(f'  {name:<12} {r.get("samples", 0)} samples, p99 {r.get("p99_ms", "-")} ms, '
                  f'max {r.get("max_ms", "-")} ms, {r.get("late", 0)} over {LATE_MS:.0f} ms late, '
                  f'{r.get("gaps", 0)} stamp gaps over {GAP_MS:.0f} ms')
    return 0


if __name__ == '__main__':
    sys.exit(main())
