"""Benchmark the recorder: sustained messages/s and MB/s without drops, and its CPU share.

``python -m segment_lift_ros.tools.bench_recorder [--rates 2000,5000,...] [--duration S]``

The recorder runs as its own process (``segment_lift_ros.nodes.recorder``); this process is
the publisher: ``--topics`` JointState topics (reliable, keep-last 1000) under ``/bench``,
publishing pre-serialized CDR bytes round-robin at each target total rate for ``--duration``
seconds. After each step every publisher waits for all its messages to be acknowledged, the
recorder is stopped with SIGINT, and the bag's per-topic counts are compared with what was
published: a drop is a published message missing from the bag. The recorder's CPU time comes
from ``/proc/<pid>/stat`` (utime + stime), so psutil is not needed. A last step measures the
CPU share at a plain 100 Hz x ``--topics`` load (the suite's real-time load).

Also home of the small process helpers the recorder/recover/replay tests share:
:func:`recorder_command`, :func:`start_recorder`, :func:`stop_process`, :func:`cpu_seconds`,
:func:`wait_until`.
"""
from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Mapping

from segment_lift_ros.names import DEFAULT_NAMESPACE

REPO = Path(__file__).resolve().parents[2]


# --- helpers shared with the tests --------------------------------------------------------

def recorder_command(output_dir: str | Path, namespace: str = DEFAULT_NAMESPACE,
                     params: Mapping[str, object] | None = None) -> list[str]:
    """argv that runs the recorder node as a process (``-p`` for each parameter)."""
    argv = [sys.executable, '-m', 'segment_lift_ros.nodes.recorder', '--ros-args',
            '-r', f'__ns:={namespace}', '-p', f'output_dir:={output_dir}']
    for key, value in (params or {}).items():
        if isinstance(value, bool):
            text = 'true' if value else 'false'
        elif isinstance(value, (list, tuple)):
            text = '[' + ', '.join(f"'{v}'" for v in value) + ']'
        else:
            text = str(value)
        argv += ['-p', f'{key}:={text}']
    return argv


def process_env(env: Mapping[str, str] | None = None) -> dict[str, str]:
    """Environment for a node process: the given one (or ours) with the repo importable."""
    out = dict(os.environ if env is None else env)
    if str(REPO) not in out.get('PYTHONPATH', '').split(os.pathsep):
        out['PYTHONPATH'] = os.pathsep.join(p for p in (str(REPO), out.get('PYTHONPATH'))
                                            if p)
    out.setdefault('PYTHONUNBUFFERED', '1')
    out.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    return out


def start_recorder(output_dir: str | Path, *, namespace: str = DEFAULT_NAMESPACE,
                   params: Mapping[str, object] | None = None,
                   env: Mapping[str, str] | None = None, log: Path | None = None,
                   ) -> subprocess.Popen:
    """Start a recorder process writing ``output_dir``; stdout/stderr to ``log`` if given."""
    stream = open(log, 'w') if log is not None else subprocess.DEVNULL
    return subprocess.Popen(recorder_command(output_dir, namespace, params),
                            env=process_env(env), stdout=stream, stderr=subprocess.STDOUT)


def stop_process(proc: subprocess.Popen, sig: int = signal.SIGINT,
                 timeout: float = 30.0) -> int:
    """Send ``sig`` and wait; kill after ``timeout`` s. Returns the exit code."""
    if proc.poll() is None:
        proc.send_signal(sig)
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)
    return proc.returncode


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process (s), from ``/proc/<pid>/stat``."""
    with open(f'/proc/{pid}/stat', encoding='ascii') as stream:
        fields = stream.read().rsplit(')', 1)[1].split()
    ticks = int(fields[11]) + int(fields[12])  # utime, stime (fields 14, 15 of stat)
    return ticks / os.sysconf('SC_CLK_TCK')


def wait_until(predicate: Callable[[], bool], timeout: float, period: float = 0.02) -> bool:
    """Poll ``predicate`` until true or ``timeout`` s; returns its last value."""
    deadline = time.monotonic() + timeout
    while True:
        if predicate():
            return True
        if time.monotonic() >= deadline:
            return False
        time.sleep(period)


# --- the benchmark ----------------------------------------------------------------------------

@dataclass
class StepResult:
    target_rate: float
    published: int
    recorded: int
    duration_s: float
    payload_bytes: int
    cpu_s: float

    @property
    def rate(self) -> float:
        return self.published / self.duration_s

    @property
    def drops(self) -> int:
        return self.published - self.recorded

    @property
    def mb_per_s(self) -> float:
        return self.recorded * self.payload_bytes / self.duration_s / 1e6

    @property
    def cpu_percent(self) -> float:
        return 100.0 * self.cpu_s / self.duration_s


def _payloads(joints: int, count: int) -> list[bytes]:
    """``count`` distinct JointState CDR messages with ``joints`` joints (rosbags serializer)."""
    import numpy as np
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    types = store.types
    names = [f'joint_{j}' for j in range(joints)]
    out = []
    for k in range(count):
        header = types['std_msgs/msg/Header'](
            stamp=types['builtin_interfaces/msg/Time'](sec=k // 100, nanosec=(k % 100) * 10**7),
            frame_id='')
        msg = types['sensor_msgs/msg/JointState'](
            header=header, name=names, position=np.linspace(0, 1, joints) * k * 1e-3,
            velocity=np.full(joints, 0.013), effort=np.full(joints, 1.5e4 + k))
        out.append(bytes(store.serialize_cdr(msg, 'sensor_msgs/msg/JointState')))
    return out


class _Publishers:
    """``n`` raw JointState publishers in their own rclpy context."""

    def __init__(self, n: int, namespace: str) -> None:
        import rclpy
        from rclpy.node import Node
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        self.context = rclpy.Context()
        self.context.init()
        self.node = Node('bench_publisher', namespace=namespace, context=self.context)
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.pubs = [self.node.create_publisher(JointState, f'topic_{i}', qos)
                     for i in range(n)]
        self.topics = [f'{namespace}/topic_{i}' for i in range(n)]

    def connected(self) -> bool:
        return all(p.get_subscription_count() > 0 for p in self.pubs)

    def wait_acked(self, timeout: float) -> bool:
        from rclpy.duration import Duration
        return all(p.wait_for_all_acked(Duration(seconds=timeout)) for p in self.pubs)

    def close(self) -> None:
        self.node.destroy_node()
        self.context.try_shutdown()


def run_step(rate: float, duration: float, topics: int, joints: int, workdir: Path,
             index: int, namespace: str = '/bench') -> StepResult:
    """One benchmark step at ``rate`` messages/s in total over ``topics`` topics."""
    from segment_lift_ros.bagio import load_metadata
    payloads = _payloads(joints, 500)
    pubs = _Publishers(topics, namespace)
    bag = workdir / f'step_{index}_{int(rate)}'
    rec = start_recorder(bag, namespace=namespace, log=workdir / f'step_{index}.log',
                         params={'extra_topics': [''], 'flush_period': 1.0})
    try:
        if not wait_until(pubs.connected, 20.0):
            raise RuntimeError('recorder did not subscribe within 20 s')
        time.sleep(0.2)  # let the recorder's other start-up work settle before timing it
        counts = [0] * topics
        period = 0.002   # publish in bursts, every 2 ms, what is due by then
        cpu0 = cpu_seconds(rec.pid)
        start = time.monotonic()
        k = 0
        while True:
            now = time.monotonic() - start
            if now >= duration:
                break
            due = rate * now
            while k < due:
                i = k % topics
                pubs.pubs[i].publish(payloads[k % len(payloads)])
                counts[i] += 1
                k += 1
            sleep = (now + period) - (time.monotonic() - start)
            if sleep > 0:
                time.sleep(sleep)
        elapsed = time.monotonic() - start
        pubs.wait_acked(10.0)
        cpu = cpu_seconds(rec.pid) - cpu0
    finally:
        stop_process(rec)
        pubs.close()
    meta = load_metadata(bag)
    recorded = sum(t.message_count for t in meta.topics if t.name in pubs.topics)
    return StepResult(rate, sum(counts), recorded, elapsed, len(payloads[0]), cpu)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='bench_recorder', description=__doc__.split('\n')[0])
    parser.add_argument('--rates', default='1000,2000,5000,10000,15000,20000',
                        help='total publish rates to try, messages/s (comma separated)')
    parser.add_argument('--duration', type=float, default=5.0, help='seconds per step')
    parser.add_argument('--topics', type=int, default=10, help='number of topics')
    parser.add_argument('--joints', type=int, default=2,
                        help='joints per JointState (2 = the contract messages, ~130 B)')
    parser.add_argument('--cpu-rate', type=float, default=100.0,
                        help='per-topic rate of the CPU-share step, Hz (0 = skip)')
    parser.add_argument('--keep', action='store_true', help='keep the bags (prints the dir)')
    args = parser.parse_args(argv)
    rates = [float(r) for r in args.rates.split(',') if r]
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    workdir = Path(tempfile.mkdtemp(prefix='bench_recorder_'))
    results: list[StepResult] = []
    print(f'{"target/s":>9} {"sent/s":>9} {"recorded":>9} {"drops":>6} {"MB/s":>6} '
          f'{"rec CPU%":>8}  (one core = 100 %)')
    try:
        for i, rate in enumerate(rates):
            res = run_step(rate, args.duration, args.topics, args.joints, workdir, i)
            results.append(res)
            print(f'{rate:9.0f} {res.rate:9.0f} {res.recorded:9d} {res.drops:6d} '
                  f'{res.mb_per_s:6.2f} {res.cpu_percent:8.1f}', flush=True)
            if res.rate < 0.9 * rate:
                print('  publisher could not reach the target rate; stopping the ramp')
                break
        clean = [r for r in results if r.drops == 0]
        if clean:
            best = max(clean, key=lambda r: r.rate)
            print(f'sustained without drops: {best.rate:.0f} msg/s, {best.mb_per_s:.2f} MB/s '
                  f'({best.payload_bytes} B messages), recorder CPU {best.cpu_percent:.0f} %')
        if args.cpu_rate > 0:
            res = run_step(args.cpu_rate * args.topics, max(args.duration, 10.0), args.topics,
                           args.joints, workdir, len(rates))
            print(f'CPU share at {args.cpu_rate:.0f} Hz x {args.topics} topics: '
                  f'{res.cpu_percent:.1f} % of one core ({res.drops} drops of {res.published})')
    finally:
        if args.keep:
            print(f'bags kept in {workdir}')
        else:
            import shutil
            shutil.rmtree(workdir, ignore_errors=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
