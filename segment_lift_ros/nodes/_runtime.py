"""Shared node plumbing: the parameter tables, the rate-limited problem log, the spin loop.

Every node declares its parameters from a table of :class:`Param` rows (name, default,
description, unit, range, read-only) through :func:`declare_table`, so ``ros2 param
describe`` gives the unit and range of each. Every node reports bad input through one
:class:`ProblemLog` (counted, remembered, logged at most once per kind per interval).

docs/design.md §8: MultiThreadedExecutor is unusably slow here and ``EventsExecutor.spin()`` neither
idles nor returns on SIGINT, so every executable drives an EventsExecutor with
``spin_once`` in a ``rclpy.ok()`` loop and exits cleanly on Ctrl-C or external shutdown.
A process started with ``SEGMENT_LIFT_RT`` set gets the real-time set-up of ``_realtime``
(scheduling, affinity, memory lock, gc) before ``rclpy.init``.
"""
from __future__ import annotations

import signal
import sys
import threading
import time
from typing import Any, Callable, Iterable, Protocol, Sequence

import rclpy
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType, SetParametersResult)
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from ..parameters import Param  # noqa: F401 - the table row type of every node
from . import _realtime

_TYPES = {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
          float: ParameterType.PARAMETER_DOUBLE, str: ParameterType.PARAMETER_STRING}


def declare(node: Node, name: str, default: Any, description: str,
            low: float | None = None, high: float | None = None,
            read_only: bool = False) -> Any:
    """Declare a parameter with a descriptor (description with unit, numeric range).

    Returns the parameter's value after overrides (params file, ``-p``). Lists are
    declared with their element type (float lists: ``[0.0, 0.0]``).
    """
    descriptor = ParameterDescriptor(name=name, description=description, read_only=read_only)
    if isinstance(default, (list, tuple)):
        sample = default[0] if default else 0.0
        descriptor.type = {bool: ParameterType.PARAMETER_BOOL_ARRAY,
                           int: ParameterType.PARAMETER_INTEGER_ARRAY,
                           float: ParameterType.PARAMETER_DOUBLE_ARRAY,
                           str: ParameterType.PARAMETER_STRING_ARRAY}[type(sample)]
        default = list(default)
    else:
        descriptor.type = _TYPES[type(default)]
        if low is not None and high is not None:
            if isinstance(default, float):
                descriptor.floating_point_range = [FloatingPointRange(
                    from_value=float(low), to_value=float(high), step=0.0)]
            elif isinstance(default, int) and not isinstance(default, bool):
                descriptor.integer_range = [IntegerRange(
                    from_value=int(low), to_value=int(high), step=1)]
    value = node.declare_parameter(name, default, descriptor).value
    if isinstance(default, float) and isinstance(value, int):
        value = float(value)
    return value


def declare_table(node: Node, table: Iterable[Param]) -> dict[str, Any]:
    """Declare every row of ``table``; return name -> value after overrides."""
    return {p.name: declare(node, p.name, p.default, p.text, p.low, p.high, p.read_only)
            for p in table}


def log_at(logger, level: str, text: str) -> None:
    """Log ``text`` at ``level`` ('info' | 'warn' | 'warning' | 'error'): one call site per
    severity, as rclpy requires."""
    if level == 'error':
        logger.error(text)
    elif level in ('warn', 'warning'):
        logger.warning(text)
    else:
        logger.info(text)


class ProblemLog:
    """Bad input and faults of one node: counted per kind, the last one remembered, each kind
    logged at most once per ``interval`` seconds of wall time (a flood of bad messages costs
    a counter increment, not a log line)."""

    def __init__(self, node: Node, interval: float = 10.0, hint: str = '',
                 on_report: Callable[[str], None] | None = None) -> None:
        self._logger = node.get_logger()
        self._on_report = on_report
        self._interval = float(interval)
        self._hint = hint
        self._next_log: dict[str, float] = {}
        self.counts: dict[str, int] = {}
        self.last = ''

    def report(self, kind: str, text: str, level: str = 'warning') -> None:
        self.counts[kind] = self.counts.get(kind, 0) + 1
        self.last = f'{kind}: {text}'
        if self._on_report is not None:
            self._on_report(kind)
        now = time.monotonic()
        if now < self._next_log.get(kind, -1.0):
            return
        self._next_log[kind] = now + self._interval
        repeats = self.counts[kind]
        suffix = f' ({repeats} so far{"; " + self._hint if self._hint else ""})' \
            if repeats > 1 or self._hint else ''
        log_at(self._logger, level, text + suffix)

    def total(self) -> int:
        return sum(self.counts.values())


def configure_live(configure: Callable[[dict], None], values: dict) -> SetParametersResult:
    """The answer to a live parameter set: ``configure(values)`` (a stage's ``configure``)
    applies them from the next step, or refuses them with its ValueError's reason."""
    try:
        if values:
            configure(values)
    except (TypeError, ValueError) as err:
        return SetParametersResult(successful=False, reason=str(err))
    return SetParametersResult(successful=True)


def bounded_subscription(node: Node, msg_type, topic: str, callback: Callable, qos,
                         max_bytes: int, problems: 'ProblemLog'):
    """A subscription that refuses a message larger than ``max_bytes`` (serialized) before
    deserializing it, and one that does not deserialize, counting both in ``problems``.
    A loop message type is read by ``fast_decode`` (the deserializer decides what that does
    not read)."""
    from rclpy.serialization import deserialize_message

    from .. import fast_decode
    fast = fast_decode.decoder_for(msg_type)

    def on_raw(data: bytes) -> None:
        if len(data) > max_bytes:
            problems.report('oversize', f'{topic}: refused a {len(data)}-byte message unread '
                            f'(at most {max_bytes})')
            return
        try:
            msg = fast(data) if fast is not None else None
            if msg is None:
                msg = deserialize_message(data, msg_type)
        except Exception as err:  # noqa: BLE001 - a node never crashes on a message
            problems.report('undecodable', f'{topic}: undecodable message: {err}')
            return
        callback(msg)

    return node.create_subscription(msg_type, topic, on_raw, qos, raw=True)


def now_ns(node: Node) -> int:
    """``node.get_clock().now().nanoseconds`` without building an ``rclpy.time.Time`` (whose
    constructor makes an rcl time point: 3.6 µs a call against 2.4 here; the composed loop
    reads its clocks about 11 times a step). Reads the clock's rcl handle under the same
    guard ``Clock.now`` takes."""
    handle = node.get_clock().handle
    with handle:
        return handle.get_now().nanoseconds


def make_executor():
    """The executor every node and the single-process suite use (EventsExecutor)."""
    from rclpy.experimental import EventsExecutor
    return EventsExecutor()


# Wall time of intra-process deliveries between two looks at the executor's events. An
# unpaced lockstep chain never ends, and the looks must keep up with what other processes
# send (commands, services, the recorder's progress); a look (EventsExecutor.spin_once(0))
# runs every ready event but costs about 70 µs even when none is. History: with a look every
# 64 deliveries (≈ 4 steps) a malformed command's refusal timed out in 2 of 8 runs on a
# loaded machine; every 16 (≈ 1 step): 0 of 8, but the look then cost a quarter of a composed
# lockstep step on a fast machine (20× against 27× with 64, 2026-12-24). Counted in time, a
# look comes at least every millisecond of deliveries whatever the machine's speed: more
# often than every 16 where a step takes over 1 ms (a slow or loaded machine), and a real-time
# step's chain (≈ 0.5 ms) runs through without a look in its middle.
BUS_LOOK_PERIOD = 1e-3


# An explicit collection (gc manual) not closer than this to a deadline. Not measured for gc
# manual: the only collection pause the bench saw after a freeze was 0.12 ms (gen 0), and
# 1 ms still leaves idle waits that qualify at 400 Hz (2.5 ms period, chain about 1 ms).
GC_DEADLINE_ROOM_NS = 1_000_000


class DeadlineStep(Protocol):
    """A node's step that :func:`spin_nodes` may run at its deadline (``spin_deadline``)."""

    def next_deadline_ns(self) -> int:
        """When the next step is due (ns, ``time.monotonic_ns``)."""

    def take_over(self) -> None:
        """The spin loop runs the steps from now on: stop the node's own timer."""

    def run_deadline(self) -> None:
        """The step that is due; afterwards :meth:`next_deadline_ns` is later than now."""

    def hand_back(self) -> None:
        """A spin loop without lead starts: the node's own timer runs the steps again if an
        earlier loop took them over (nothing otherwise)."""


def spin_nodes(nodes: Sequence[Node], should_stop: Callable[[], bool] = lambda: False,
               period: float = 0.05, bus=None, gc_pacer: _realtime.GcPacer | None = None,
               look_period: float | None = BUS_LOOK_PERIOD) -> None:
    """Spin ``nodes`` on one EventsExecutor until shutdown, Ctrl-C or ``should_stop()``.

    ``bus`` (``tools.intra_process.IntraProcessBus``): its queued deliveries run before the
    executor waits again, so a step's chain inside the process finishes before any timer or
    service of the process; a chain that never ends (lockstep) lets one executor event in
    every ``look_period`` s of deliveries (None: a chain runs to its end first, as in real
    time, where the plant's timer starts every chain and the valve command ends it; a look in
    its middle would delay the command by the look and by the DDS writes the bus holds until
    the drain ends). ``gc_pacer``: explicit collections when a wait ran out
    without an event (``_realtime``, gc mode ``manual``). The calling thread's timer slack
    becomes ``_realtime.SPIN_TIMER_SLACK_NS`` unless the real-time set-up gives one; its
    ``poll`` caps every wait.

    With the real-time ``lead`` a node's ``spin_deadline`` (a :class:`DeadlineStep`, the
    real-time plant's slots) is run by this loop: it stops waiting ``lead`` µs before the
    deadline, busy-waits to it and runs the step (the node's own timer is stopped; a
    later spin without lead hands the steps back to it), after the chain in flight; events
    that come during the busy wait are taken after the step, and the executor is looked at
    at least once between two steps, so a step that runs late (or a lead longer than the
    period) never starves it.
    """
    options = REALTIME['options']
    if not options.timerslack_ns:
        _realtime.set_timer_slack(_realtime.SPIN_TIMER_SLACK_NS)   # before the executor's threads
    if options.poll_us:
        period = min(period, options.poll_us * 1e-6)               # keep the CPU warm
    lead_ns = options.lead_us * 1000
    steps = [step for step in (getattr(node, 'spin_deadline', None) for node in nodes)
             if step is not None]
    deadlines = steps if lead_ns else []
    for step in steps:
        if lead_ns:
            step.take_over()
        else:
            step.hand_back()        # taken over by an earlier spin: the node's timer again
    looked = True                   # the executor was looked at since the last deadline step
    executor = make_executor()
    for node in nodes:
        executor.add_node(node)
    try:
        while rclpy.ok() and not should_stop():
            if bus is not None and bus.pending:
                bus.drain(until=None if look_period is None
                          else time.perf_counter() + look_period)
                if bus.pending:
                    executor.spin_once(timeout_sec=0.0)
                continue
            timeout, due = period, None
            if deadlines:
                due, step = min(((s.next_deadline_ns(), s) for s in deadlines),
                                key=lambda pair: pair[0])
                if due - time.monotonic_ns() <= lead_ns:
                    if not looked:          # one look between two steps, however late
                        executor.spin_once(timeout_sec=0.0)
                        looked = True
                        continue
                    while time.monotonic_ns() < due:
                        pass
                    step.run_deadline()
                    looked = False
                    continue
                timeout = min(period, (due - time.monotonic_ns() - lead_ns) * 1e-9)
            looked = True
            if gc_pacer is None:
                executor.spin_once(timeout_sec=max(timeout, 0.0))
                continue
            timeout = max(gc_pacer.timeout(timeout), 0.0)
            started = time.monotonic()
            executor.spin_once(timeout_sec=timeout)
            if time.monotonic() - started >= 0.9 * timeout and not (bus and bus.pending) \
                    and (due is None or due - time.monotonic_ns() > GC_DEADLINE_ROOM_NS):
                gc_pacer.idle()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for node in nodes:
            executor.remove_node(node)
        executor.shutdown()


# The real-time set-up of this process (``_realtime``): options and what was applied.
REALTIME: dict = {'options': _realtime.RealtimeOptions(), 'report': {}}


def init_with_stop_flag(args: Sequence[str] | None) -> threading.Event:
    """``rclpy.init`` without rclpy's own signal handler; SIGINT/SIGTERM set the returned flag.

    rclpy's handler shuts the context down inside the signal, while a callback may still be
    publishing ("publisher's context is invalid", a crash in spin_once). Here the spin loop
    sees the flag, returns, and the context is shut down after the last callback.

    The real-time options of ``SEGMENT_LIFT_RT`` (``_realtime``) are applied first, so the
    DDS threads rclpy starts inherit the scheduling policy and affinity.
    """
    from rclpy.signals import SignalHandlerOptions
    options = _realtime.from_env()
    REALTIME['options'] = options
    REALTIME['report'] = _realtime.apply_process(options)
    if options.active:
        _realtime.watch_gc()
    stop = threading.Event()
    rclpy.init(args=args if args is not None else sys.argv,
               signal_handler_options=SignalHandlerOptions.NO)
    _realtime.collect_before_build(options)     # no node exists yet to be kept waiting
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    return stop


def realtime_ready(node: Node) -> _realtime.GcPacer | None:
    """After start-up: apply the gc mode, log the real-time set-up once (when there is one);
    the pacer for :func:`spin_nodes` in gc mode ``manual``."""
    options = REALTIME['options']
    if not options.active:
        return None
    text = _realtime.after_startup(options)
    node.get_logger().info(f'real-time set-up: {_realtime.describe(REALTIME["report"])}; '
                           f'{text}')
    return _realtime.GcPacer(options) if options.gc == 'manual' else None


def run_node(factory: Callable[[], Node], args: Sequence[str] | None = None) -> int:
    """``main()`` body of an executable: init, build the node, spin, clean up."""
    stop = init_with_stop_flag(args)
    node = None
    try:
        node = factory()
        pacer = realtime_ready(node)
        spin_nodes([node], should_stop=stop.is_set, gc_pacer=pacer)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            close = getattr(node, 'close', None)
            if callable(close):
                close()
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


def declare_many(node: Node, specs: Iterable[tuple]) -> dict[str, Any]:
    """Transitional: declare ``(name, default, description[, low, high])`` tuples."""
    return {spec[0]: declare(node, *spec) for spec in specs}
