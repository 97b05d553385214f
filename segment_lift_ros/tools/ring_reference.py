"""The machine's rclpy reference: how fast a ring of nodes passes one message around (Fast
DDS, EventsExecutor), as separate processes and as nodes of one process, and what one hop
costs. Nothing of the suite runs in it.

Why: the suite's lockstep and real-time figures follow the machine, and the 2-core VMs this
project runs on have differed by more than 2x from one day to the next. Printed beside a
benchmark, these figures say which machine it ran on. For comparison, issue 12's text gives
a 5-process rclpy ring at 816-869 cycles/s and five nodes in one process at about 6,000 on
the machine its targets were set on (how that ring was built is not known).

The ring: member i subscribes ``ring_reference_<run>/m<i>`` and publishes the message it gets
on ``ring_reference_<run>/m<i+1>`` (``<run>`` is unique to a run, so two rings on one domain
never mix) (std_msgs/Header, reliable, volatile, depth 10); member 0 closes
the ring. Member 0 sends a token (``frame_id`` = its sequence number). When the token comes
back it counts one cycle and sends the next one. A token that has not come back after
``RESEND_S`` is sent again under a new number: a link that had not matched yet loses the
first token. Tokens that come back late under an old number are dropped. The first
``WARMUP_CYCLES`` are not counted. Cycles/s is measured over ``seconds``. A hop is the
median cycle time / size.

    python -m segment_lift_ros.tools.ring_reference [--size 5] [--seconds 5]
        [--composed | --member I --run R]

``--member I`` is one member of a multi-process ring (the parent starts them; a member also
stops on SIGINT, when its parent is gone, or at the run's deadline); without it the tool runs
the two rings and prints their figures.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import time

import numpy as np

TOPIC = 'ring_reference_{run}/m{index}'
RESEND_S = 0.5
WARMUP_CYCLES = 50
DEFAULT_SIZE = 5
START_TIMEOUT_S = 30.0


def new_run_id() -> str:
    """A name for one run's topics: the process id and random bits."""
    return f'{os.getpid()}_{os.urandom(4).hex()}'


def last_json_line(stdout: str) -> dict | None:
    """The last line of a child's ``stdout`` that is a JSON object, or None."""
    lines = [line for line in stdout.splitlines() if line.startswith('{')]
    return json.loads(lines[-1]) if lines else None


def last_error_line(stderr: str) -> str:
    """The last non-empty line of a child's ``stderr`` (the exception, in a traceback)."""
    lines = [line.strip() for line in stderr.splitlines() if line.strip()]
    return lines[-1] if lines else ''


def _qos():
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    return QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


class RingMember:
    """One member: forwards what it gets to the next member; member 0 also times the
    cycles."""

    def __init__(self, index: int, size: int, run: str) -> None:
        import rclpy
        from std_msgs.msg import Header
        self.index, self.size = index, size
        self.inbound = TOPIC.format(run=run, index=index)
        self.node = rclpy.create_node(f'ring_member_{index}')
        self.publisher = self.node.create_publisher(
            Header, TOPIC.format(run=run, index=(index + 1) % size), _qos())
        self.node.create_subscription(Header, self.inbound, self._on_message, _qos())
        self.token = 0
        self.sent_at = 0.0
        self.cycles: list[float] = []        # member 0: each cycle's duration (s)
        self.returned_at: list[float] = []   # member 0: the perf-counter time each came back
        self.resent = 0                      # member 0: tokens given up as lost
        self._header = Header

    def send(self) -> None:
        """Member 0: send the next token."""
        self.token += 1
        self.sent_at = time.perf_counter()
        self.publisher.publish(self._header(frame_id=str(self.token)))

    def _on_message(self, msg) -> None:
        if self.index != 0:
            self.publisher.publish(msg)
            return
        if msg.frame_id != str(self.token):
            return                            # an old token sent again: dropped
        now = time.perf_counter()
        self.cycles.append(now - self.sent_at)
        self.returned_at.append(now)
        self.send()

    def resend_if_lost(self) -> None:
        if self.token and time.perf_counter() - self.sent_at > RESEND_S:
            self.resent += 1
            self.send()


def figures(member: RingMember, seconds: float) -> dict:
    """Cycles/s over the timed window and the median hop (ms), from member 0's counts."""
    times, cycles = member.returned_at[WARMUP_CYCLES:], member.cycles[WARMUP_CYCLES:]
    if len(times) < 2:
        return {'size': member.size, 'cycles': len(times), 'error': 'the ring did not cycle'}
    span = times[-1] - times[0]
    return {'size': member.size, 'seconds': seconds, 'cycles': len(times),
            'cycles_per_s': (len(times) - 1) / span if span > 0 else float('nan'),
            'hop_median_ms': 1e3 * statistics.median(cycles) / member.size,
            'cycle_p99_ms': 1e3 * float(np.percentile(cycles, 99))}


def _spin_ring(members: list[RingMember], seconds: float,
               start_timeout: float = START_TIMEOUT_S) -> dict:
    """Spin the members of this process on one EventsExecutor. Member 0 (if here) starts
    the ring, times it, and returns its figures. Other members spin until SIGTERM or SIGINT,
    until their parent is gone, or until the run's deadline (start timeout + window + 10 s)."""
    from ..nodes._runtime import make_executor
    executor = make_executor()                # the suite's executor (EventsExecutor)
    for m in members:
        executor.add_node(m.node)
    head = next((m for m in members if m.index == 0), None)
    stop = {'flag': False}
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.update(flag=True))
    parent, started = os.getppid(), time.monotonic()
    try:
        if head is None:
            deadline = started + start_timeout + seconds + 10.0
            while not stop['flag'] and os.getppid() == parent and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.1)
            return {}
        while head.publisher.get_subscription_count() == 0 or head.node.count_publishers(
                head.inbound) == 0:
            if time.monotonic() - started > start_timeout or stop['flag']:
                return {'size': head.size, 'error': 'ring members not discovered'}
            executor.spin_once(timeout_sec=0.05)
        head.send()
        deadline = None
        while (deadline is None or time.perf_counter() < deadline) and not stop['flag']:
            executor.spin_once(timeout_sec=0.05)
            head.resend_if_lost()
            if deadline is None and len(head.returned_at) >= WARMUP_CYCLES:
                deadline = time.perf_counter() + seconds
            if time.monotonic() - started > start_timeout + seconds:
                break
        return figures(head, seconds)
    finally:
        executor.shutdown()


def _run_here(indices: list[int], size: int, seconds: float, run: str) -> dict:
    import rclpy
    rclpy.init()
    try:
        members = [RingMember(i, size, run) for i in indices]
        return _spin_ring(members, seconds)
    finally:
        rclpy.try_shutdown()


def _python() -> list[str]:
    return [sys.executable, '-m', 'segment_lift_ros.tools.ring_reference']


def measure(size: int = DEFAULT_SIZE, seconds: float = 5.0, composed: bool = False,
            timeout: float = 90.0, env: dict[str, str] | None = None) -> dict:
    """Run one ring in child processes (every member its own process, or all in one) and
    return member 0's figures, plus the layout. ``env``: the children's environment
    (default this process's)."""
    from .bench_recorder import stop_process
    env = dict(os.environ if env is None else env, PYTHONUNBUFFERED='1')
    args = ['--size', str(size), '--seconds', str(seconds), '--run', new_run_id()]
    others = []
    if composed:
        head_argv = _python() + args + ['--composed']
    else:
        others = [subprocess.Popen(_python() + args + ['--member', str(i)], env=env,
                                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                  for i in range(1, size)]
        head_argv = _python() + args + ['--member', '0']
    try:
        done = subprocess.run(head_argv, env=env, capture_output=True, text=True,
                              timeout=timeout)
        result = last_json_line(done.stdout) or {
            'error': f'no figures (exit {done.returncode}): {last_error_line(done.stderr)}'}
    except subprocess.TimeoutExpired:
        result = {'error': f'the ring did not finish in {timeout:.0f} s'}
    finally:
        for proc in others:
            stop_process(proc, signal.SIGTERM, timeout=5.0)
    result['layout'] = 'one process' if composed else f'{size} processes'
    return result


def measure_both(size: int = DEFAULT_SIZE, seconds: float = 5.0) -> dict:
    return {'processes': measure(size, seconds, composed=False),
            'composed': measure(size, seconds, composed=True)}


def format_lines(reference: dict) -> list[str]:
    lines = ['machine reference (rclpy ring, Fast DDS, EventsExecutor; issue 12 gives 816-869 '
             'cycles/s for 5 processes and about 6,000 in one process on the machine its '
             'targets were set on):']
    if 'error' in reference:                  # the part itself failed
        return lines + [f'  FAILED: {str(reference["error"]).splitlines()[0]}']
    for key, entry in reference.items():
        if key == 'cpu_ref':                  # tools.cpu_reference, beside a benchmark
            from .cpu_reference import describe
            lines.append(f'  cpu ref        {describe(entry)} µs before/after the rings')
            continue
        if not isinstance(entry, dict) or 'error' in entry:
            error = entry.get('error') if isinstance(entry, dict) else entry
            layout = entry.get('layout', '') if isinstance(entry, dict) else ''
            lines.append(f'  {layout:<14} FAILED: {error}')
            continue
        lines.append(f'  {entry["layout"]:<14} {entry["cycles_per_s"]:8.0f} cycles/s  '
                     f'hop median {entry["hop_median_ms"]:.3f} ms  cycle p99 '
                     f'{entry["cycle_p99_ms"]:.2f} ms  ({entry["cycles"]} cycles, '
                     f'{entry["size"]} members)')
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='ring_reference', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--size', type=int, default=DEFAULT_SIZE, help='members of the ring')
    parser.add_argument('--seconds', type=float, default=5.0, help='timed window (s)')
    group = parser.add_mutually_exclusive_group()
    group.add_argument('--composed', action='store_true', help='every member in this process')
    group.add_argument('--member', type=int, default=None, help='this process is member I')
    parser.add_argument('--run', default='', help='the run name of the ring topics (default: new)')
    args = parser.parse_args(argv)
    if args.size < 2 or args.seconds <= 0:
        parser.error('--size must be at least 2 and --seconds > 0')
    if args.member is not None and not 0 <= args.member < args.size:
        parser.error('--member must be in [0, size)')
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    run = args.run or new_run_id()
    if args.composed:
        print(json.dumps(_run_here(list(range(args.size)), args.size, args.seconds, run)))
    elif args.member is not None:
        if not args.run:
            parser.error('--member needs the --run of its ring')
        result = _run_here([args.member], args.size, args.seconds, run)
        if args.member == 0:
            print(json.dumps(result))
    else:
        reference = measure_both(args.size, args.seconds)
        print('\n'.join(format_lines(reference)))
    return 0


if __name__ == '__main__':
    sys.exit(main())
