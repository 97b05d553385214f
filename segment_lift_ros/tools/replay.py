"""``segment-lift replay BAG``: republish a recorded bag with its original timing and /clock.

Real-time mode (default): each message is published from its recorded CDR bytes when its log
time comes round, scaled by ``--rate``; ``/clock`` is published from the bag's log times —
before every message whose log time advances it, and every ``1/--clock-hz`` s in between — so
nodes with ``use_sim_time`` follow the bag (the recorded ``/clock`` topic itself is then not
republished; with ``--no-clock`` it is, if selected). By default every recorded topic except
``/rosout`` and ``/parameter_events`` is replayed; ``--topics`` selects (names relative to
``--namespace`` are resolved, default ``/lift``) and ``--remap FROM:=TO`` renames.

Publishers are reliable, keep-last 1000 (a latched topic — all recorded publishers
transient-local — is republished transient-local, depth 1). Replay starts once every
publisher has a subscriber (``/clock`` too in deterministic mode or with ``--wait-clock``),
or after ``--subscriber-timeout`` s (default 5 s) with a warning. At the end it waits until
every message is acknowledged, so nothing is left in flight when the process exits.

Deterministic mode (``--wait-for TOPIC``): wall timing is ignored; after each message of a
*driving* topic (``--drive``, default every selected topic) the replay waits until the node
under test has answered on TOPIC — its k-th output for the k-th driving message
(``--match count``), or an output whose header stamp is at least the driving message's
(``--match stamp``) — for at most ``--wait-timeout`` s. Re-running a node on recorded data
then gives the same results whatever the CPU speed. Python API: :func:`replay_bag`; e.g. the
displacement filter re-run::

    replay_bag(bag, topics=['plant/displacement'], clock=True,
               wait_for='/lift/filtered/displacement')
"""
from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Mapping, Sequence

from segment_lift_ros import names
from segment_lift_ros.bagio import msgdefs
from segment_lift_ros.bagio.metadata import is_transient_local
from segment_lift_ros.bagio.reader import read_bag_info, read_messages

# Recorded but not replayed by default: the run's log and parameter events (/rosout,
# /parameter_events), which the replaying graph produces for itself.
DEFAULT_EXCLUDED = tuple(t for t in names.GLOBAL_RECORDED_TOPICS if t != names.CLOCK)


@dataclass
class ReplayStats:
    """What a replay did; times in s."""

    published: dict[str, int] = field(default_factory=dict)
    clock_messages: int = 0
    wall_time_s: float = 0.0
    bag_time_s: float = 0.0
    loops: int = 0
    outputs_received: int = 0
    wait_timeouts: int = 0
    missing_subscribers: list[str] = field(default_factory=list)

    @property
    def message_count(self) -> int:
        return sum(self.published.values())

    def summary(self) -> str:
        lines = [f'replayed {self.message_count} messages ({self.clock_messages} /clock) of '
                 f'{self.bag_time_s:.3f} s bag time in {self.wall_time_s:.3f} s'
                 + (f', {self.loops} loops' if self.loops > 1 else '')]
        lines += [f'  {topic}: {n}' for topic, n in sorted(self.published.items())]
        if self.outputs_received or self.wait_timeouts:
            lines.append(f'  outputs received: {self.outputs_received}, '
                         f'wait timeouts: {self.wait_timeouts}')
        if self.missing_subscribers:
            lines.append(f'  no subscriber on: {", ".join(self.missing_subscribers)}')
        return '\n'.join(lines)


def parse_remaps(remaps: Iterable[str] | Mapping[str, str] | None) -> dict[str, str]:
    """``['FROM:=TO', ...]`` (or a mapping) -> ``{FROM: TO}``; ValueError for a bad entry."""
    if remaps is None:
        return {}
    if isinstance(remaps, Mapping):
        return dict(remaps)
    out: dict[str, str] = {}
    for item in remaps:
        src, sep, dst = item.partition(':=')
        if not sep or not src or not dst:
            raise ValueError(f'remap must be FROM:=TO, got {item!r}')
        out[src] = dst
    return out


def select_topics(available: Mapping[str, str], topics: Sequence[str] | None, clock: bool,
                  namespace: str = names.DEFAULT_NAMESPACE) -> list[str]:
    """Recorded topics to republish (see the module docstring); ValueError for unknown ones."""
    if topics:
        chosen = [names.topic_name(namespace, t) for t in topics]
        unknown = [t for t in chosen if t not in available]
        if unknown:
            raise ValueError(f'topics not in the bag: {unknown}; bag has {sorted(available)}')
    else:
        chosen = [t for t in available if t not in DEFAULT_EXCLUDED]
    if clock:
        chosen = [t for t in chosen if t != names.CLOCK]
    return chosen


class BagReplayer:
    """Publishes a bag's messages from ``node``; :meth:`run` drives it. See module docstring.

    :param spin: called with a timeout (s) whenever the replay waits; it must process the
        node's callbacks (``executor.spin_once``).
    """

    def __init__(self, bag: str | Path, node, spin: Callable[[float], None], *,
                 topics: Sequence[str] | None = None,
                 remap: Iterable[str] | Mapping[str, str] | None = None, clock: bool = True,
                 clock_hz: float = 100.0, rate: float = 1.0, start_offset: float = 0.0,
                 loop: bool = False, wait_for: str | None = None,
                 drive: Sequence[str] | None = None, match: str = 'count',
                 wait_timeout: float = 5.0, namespace: str = names.DEFAULT_NAMESPACE) -> None:
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        if not rate > 0:
            raise ValueError(f'rate must be > 0, got {rate}')
        if start_offset < 0:
            raise ValueError(f'start offset must be >= 0 s, got {start_offset}')
        if match not in ('count', 'stamp'):
            raise ValueError(f"match must be 'count' or 'stamp', got {match!r}")
        self.info = read_bag_info(bag)
        self.bag = bag
        self.node = node
        self.spin = spin
        self.rate = float(rate)
        self.loop = loop
        self.clock = clock
        self.clock_period = 1.0 / clock_hz if clock_hz > 0 else 0.0
        self.match = match
        self.wait_timeout = wait_timeout
        self.start_ns = self.info.start_ns + int(round(start_offset * 1e9))
        types = {t.name: t.type for t in self.info.metadata.topics}
        self.topics = select_topics(types, topics, clock, namespace)
        self.remap = parse_remaps(remap)
        self.out_name = {t: self.remap.get(t, t) for t in self.topics}
        self.drive = set(names.topic_name(namespace, t) for t in drive) if drive else \
            set(self.topics)
        unknown = self.drive - set(self.topics)
        if unknown:
            raise ValueError(f'driving topics not replayed: {sorted(unknown)}')
        self.headers = {t for t in self.topics if msgdefs.starts_with_header(types[t])}
        self.publishers = {}
        for topic in self.topics:
            latched = is_transient_local(self.info.topics[topic].offered_qos_profiles)
            qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1 if latched else 1000,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                                         else DurabilityPolicy.VOLATILE))
            self.publishers[topic] = node.create_publisher(
                msgdefs.message_class(types[topic]), self.out_name[topic], qos)
        self.clock_pub = None
        if clock:
            from rosgraph_msgs.msg import Clock
            self._clock_msg = Clock
            self.clock_pub = node.create_publisher(Clock, names.CLOCK, QoSProfile(
                depth=100, reliability=ReliabilityPolicy.RELIABLE))
        self.wait_for = wait_for
        self._outputs = 0
        self._last_output_stamp = -1
        self._output_sub = None
        self.stats = ReplayStats(published={self.out_name[t]: 0 for t in self.topics})

    # --- set-up -----------------------------------------------------------------------

    def _subscribe_output(self, timeout: float) -> bool:
        """Subscribe (raw) to ``wait_for`` once it has a publisher; its type from the graph."""
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        deadline = time.monotonic() + timeout
        while True:
            infos = self.node.get_publishers_info_by_topic(self.wait_for)
            if infos:
                break
            if time.monotonic() >= deadline:
                return False
            self.spin(0.02)
        cls = msgdefs.message_class(infos[0].topic_type)
        has_header = msgdefs.starts_with_header(infos[0].topic_type)

        def on_output(data: bytes) -> None:
            self._outputs += 1
            if has_header:
                stamp = msgdefs.header_stamp_ns(data)
                if stamp is not None:
                    self._last_output_stamp = max(self._last_output_stamp, stamp)
        self._output_sub = self.node.create_subscription(
            cls, self.wait_for, on_output,
            QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE), raw=True)
        return True

    def wait_for_subscribers(self, timeout: float = 5.0,
                             wait_clock: bool | None = None) -> list[str]:
        """Wait until every publisher (and the ``wait_for`` output) is matched; return misses.

        ``/clock`` is waited for when ``wait_clock`` (default: in deterministic mode, where
        the node under test runs on sim time; a real-time replay may have no sim-time node).
        """
        deadline = time.monotonic() + timeout
        if wait_clock is None:
            wait_clock = self.wait_for is not None
        if self.wait_for and not self._output_sub:
            if not self._subscribe_output(timeout):
                self.stats.missing_subscribers = [f'{self.wait_for} (no publisher)']
                return self.stats.missing_subscribers
        pubs = dict((self.out_name[t], p) for t, p in self.publishers.items())
        if self.clock_pub is not None and wait_clock:
            pubs[names.CLOCK] = self.clock_pub

        def missing() -> list[str]:
            out = [name for name, p in pubs.items() if p.get_subscription_count() == 0]
            if self._output_sub is not None and self._output_sub.get_publisher_count() == 0:
                out.append(f'{self.wait_for} (no publisher)')
            return out
        while missing() and time.monotonic() < deadline:
            self.spin(0.02)
        self.stats.missing_subscribers = missing()
        return self.stats.missing_subscribers

    # --- replay -----------------------------------------------------------------------

    def _publish_clock(self, ns: int) -> None:
        if self.clock_pub is None or ns <= self._last_clock:
            return
        msg = self._clock_msg()
        msg.clock.sec, msg.clock.nanosec = divmod(int(ns), 1_000_000_000)
        self.clock_pub.publish(msg)
        self._last_clock = ns
        self.stats.clock_messages += 1

    def _wait_wall(self, due: float, first_ns: int, wall0: float) -> None:
        """Wait until wall time ``due``, spinning, with interpolated /clock ticks."""
        while True:
            now = time.monotonic()
            if now >= due:
                return
            wake = due
            if self.clock_pub is not None and self.clock_period:
                if now >= self._next_tick:
                    self._publish_clock(first_ns + int((now - wall0) * self.rate * 1e9))
                    self._next_tick = now + self.clock_period
                wake = min(due, self._next_tick)
            self.spin(max(0.0, wake - time.monotonic()))

    def _wait_output(self, target_count: int, target_stamp: int | None) -> None:
        deadline = time.monotonic() + self.wait_timeout
        while True:
            if self.match == 'stamp' and target_stamp is not None:
                done = self._last_output_stamp >= target_stamp
            else:
                done = self._outputs >= target_count
            if done:
                return
            if time.monotonic() >= deadline:
                self.stats.wait_timeouts += 1
                self.node.get_logger().warning(
                    f'no output on {self.wait_for} within {self.wait_timeout} s '
                    f'(driving message {target_count}); carrying on')
                self._outputs = max(self._outputs, target_count)
                return
            self.spin(0.01)

    def run(self, should_stop: Callable[[], bool] = lambda: False) -> ReplayStats:
        """Replay (once, or until ``should_stop`` with ``loop``); returns the statistics."""
        started = time.monotonic()
        deterministic = self.wait_for is not None
        driven = 0
        self._outputs = 0
        while True:
            self._last_clock = -1
            first_ns: int | None = None
            last_ns = 0
            wall0 = time.monotonic()
            self._next_tick = wall0
            for msg in read_messages(self.bag, topics=self.topics, start_ns=self.start_ns):
                if should_stop():
                    break
                if first_ns is None:
                    first_ns = msg.log_time_ns
                    wall0 = time.monotonic()
                    self._next_tick = wall0
                if not deterministic:
                    self._wait_wall(wall0 + (msg.log_time_ns - first_ns) / 1e9 / self.rate,
                                    first_ns, wall0)
                self._publish_clock(msg.log_time_ns)
                name = self.out_name[msg.topic]
                self.publishers[msg.topic].publish(msg.data)
                self.stats.published[name] += 1
                last_ns = msg.log_time_ns
                if deterministic and msg.topic in self.drive:
                    driven += 1
                    stamp = msgdefs.header_stamp_ns(msg.data) if msg.topic in self.headers \
                        else None
                    self._wait_output(driven, stamp)
                else:
                    self.spin(0.0)
            self.stats.loops += 1
            if first_ns is not None:
                self.stats.bag_time_s += (last_ns - first_ns) / 1e9
            if not self.loop or should_stop() or first_ns is None:
                break
        self.stats.outputs_received = self._outputs if deterministic else 0
        self.wait_acked()
        self.stats.wall_time_s = time.monotonic() - started
        return self.stats

    def wait_acked(self, timeout: float = 5.0) -> bool:
        """Block until every subscriber acknowledged every message (reliable delivery)."""
        from rclpy.duration import Duration
        pubs = list(self.publishers.values()) + ([self.clock_pub] if self.clock_pub else [])
        deadline = time.monotonic() + timeout
        ok = True
        for pub in pubs:
            left = max(0.0, deadline - time.monotonic())
            ok = pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))) and ok
        return ok


def replay_bag(bag: str | Path, *, rate: float = 1.0, start_offset: float = 0.0,
               loop: bool = False, topics: Sequence[str] | None = None,
               remap: Iterable[str] | Mapping[str, str] | None = None, clock: bool = True,
               clock_hz: float = 100.0, wait_for: str | None = None,
               drive: Sequence[str] | None = None, match: str = 'count',
               wait_timeout: float = 5.0, subscriber_timeout: float = 5.0,
               wait_clock: bool | None = None, namespace: str = names.DEFAULT_NAMESPACE,
               spin_with: Sequence = (), context=None, linger: float = 0.2,
               should_stop: Callable[[], bool] = lambda: False) -> ReplayStats:
    """Replay ``bag`` from a node of its own; see the module docstring for the modes.

    :param spin_with: nodes of the caller spun by the replay's executor while it waits (e.g.
        in-process subscribers or a node under test); they must share ``context``.
    :param context: rclpy context (default: that of ``spin_with[0]``, else a new one that is
        shut down afterwards).
    :param linger: s the ``spin_with`` nodes are still spun after the last message (all of
        it is acknowledged by then, so this only covers their callbacks).
    """
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node
    own = context is None and not spin_with
    if context is None:
        if spin_with:
            context = spin_with[0].context
        else:
            context = rclpy.Context()
            context.init()
    node = Node('bag_replay', context=context, start_parameter_services=False)
    executor = None
    nodes = [node, *spin_with]
    try:
        replayer = BagReplayer(bag, node, lambda t: executor.spin_once(timeout_sec=t),
                               topics=topics, remap=remap, clock=clock, clock_hz=clock_hz,
                               rate=rate, start_offset=start_offset, loop=loop,
                               wait_for=wait_for, drive=drive, match=match,
                               wait_timeout=wait_timeout, namespace=namespace)
        executor = EventsExecutor(context=context)
        for item in nodes:
            executor.add_node(item)
        missing = replayer.wait_for_subscribers(subscriber_timeout, wait_clock)
        if missing:
            node.get_logger().warning(f'starting without subscribers on {missing}')
        stats = replayer.run(should_stop)
        # Everything is acknowledged (delivered); give the caller's nodes time to call back
        # what they received last, before they leave this executor.
        end = time.monotonic() + (linger if spin_with else 0.0)
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)
        return stats
    finally:
        if executor is not None:
            for item in nodes:
                executor.remove_node(item)
            executor.shutdown()
        node.destroy_node()
        if own:
            context.try_shutdown()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='segment-lift replay',
                                     description=__doc__.split('\n')[0])
    parser.add_argument('bag', help='bag directory (or a single .mcap file)')
    parser.add_argument('--rate', type=float, default=1.0, help='playback speed factor')
    parser.add_argument('--start-offset', type=float, default=0.0,
                        help='skip this many seconds of bag time')
    parser.add_argument('--loop', action='store_true', help='replay until Ctrl-C')
    parser.add_argument('--topics', nargs='+', metavar='T', help='topics to replay')
    parser.add_argument('--remap', nargs='+', default=[], metavar='FROM:=TO')
    parser.add_argument('--clock', action=argparse.BooleanOptionalAction, default=True,
                        help='publish /clock from the bag log times (default on)')
    parser.add_argument('--clock-hz', type=float, default=100.0,
                        help='/clock ticks between messages, Hz (0 = only at messages)')
    parser.add_argument('--wait-for', metavar='TOPIC',
                        help='deterministic mode: wait for an output on TOPIC after each '
                             'driving message')
    parser.add_argument('--drive', nargs='+', metavar='T',
                        help='driving topics of --wait-for (default: every replayed topic)')
    parser.add_argument('--match', choices=('count', 'stamp'), default='count')
    parser.add_argument('--wait-timeout', type=float, default=5.0)
    parser.add_argument('--subscriber-timeout', type=float, default=5.0)
    parser.add_argument('--wait-clock', action=argparse.BooleanOptionalAction, default=None,
                        help='wait for a /clock subscriber too (default: with --wait-for)')
    parser.add_argument('--namespace', default=names.DEFAULT_NAMESPACE,
                        help='namespace for relative topic names (default %(default)s)')
    args = parser.parse_args(argv)
    try:
        stats = replay_bag(args.bag, rate=args.rate, start_offset=args.start_offset,
                           loop=args.loop, topics=args.topics, remap=args.remap,
                           clock=args.clock, clock_hz=args.clock_hz, wait_for=args.wait_for,
                           drive=args.drive, match=args.match, wait_timeout=args.wait_timeout,
                           subscriber_timeout=args.subscriber_timeout,
                           wait_clock=args.wait_clock, namespace=args.namespace)
    except KeyboardInterrupt:
        return 130
    except (FileNotFoundError, ValueError, msgdefs.UnknownTypeError) as exc:
        print(f'segment-lift replay: {exc}', file=sys.stderr)
        return 2
    print(stats.summary())
    return 0


if __name__ == '__main__':
    sys.exit(main())
