"""Loop timing seen where the valve command lands: latency, late steps, missed periods and
missing commands of a real-time loop, on ``loop_timing`` (diagnostic_msgs/DiagnosticArray).

The node runs beside the plant (or the valve/sensor driver) in its process: in the composed
suite with every loop node, in the separate-process suite with the plant alone. It hears
``plant/displacement`` (stamped with the wall time of the measurement) and
``valve_command`` (stamped with the measurement it answers), both on the wall clock, and
counts, per measurement k with stamp s_k:

* latency: wall receive time of the valve command stamped s_k minus s_k (the whole loop:
  filter, lift manager, both controllers, synchroniser and every hop);
* missing command: no valve command stamped s_k had arrived when measurement k+1 did (the
  plant then integrated a period on an old command; a command that comes later still is
  also counted as ``late_commands``);
* missed period: a slot of the grid s_0 + n·period kept by the plant's timer without a
  measurement (the timer skips the slots a tick later than a period has passed);
* late step: a measurement more than a quarter period after its slot (a late tick): its
  stamp off the slot grid (a plant that stamps the time its tick ran), or its arrival here
  more than a quarter period after its stamp (the shipped plant stamps the slot time, so a
  late tick shows in the arrival; ``plant/status`` counts the plant's own late steps).

Published every ``publish_period`` s (steady clock, latched, in phase with the end of a
step): totals since start (latency
p50/p99/max from a 10 µs histogram, exact max) and the same for the last window, plus the gc
collections of this process. ``loop_timing/reset`` (std_srvs/Trigger) restarts the counts
(a benchmark's window). Nothing on the hot path allocates beyond the messages rclpy
hands over: counters and a preallocated histogram.
"""
from __future__ import annotations

import math
import time

import numpy as np

from ..names import LOOP_TIMING, SRV_LOOP_TIMING_RESET

BIN_NS = 10_000                       # histogram bin: 10 µs
MAX_NS = 100_000_000                  # latencies above 100 ms land in the last bin (max exact)
LATE_FRACTION = 0.25


class LatencyHistogram:
    """Counts of latencies in ``BIN_NS`` bins; quantiles to a bin, max exact."""

    def __init__(self) -> None:
        self.counts = np.zeros(MAX_NS // BIN_NS + 1, dtype=np.int64)
        self.n = 0
        self.max_ns = 0

    def add(self, ns: int) -> None:
        index = ns // BIN_NS
        self.counts[index if 0 <= index < self.counts.size else
                    (0 if index < 0 else self.counts.size - 1)] += 1
        self.n += 1
        if ns > self.max_ns:
            self.max_ns = ns

    def quantile_ms(self, q: float) -> float:
        """Upper edge of the bin holding quantile ``q`` (ms); NaN when empty."""
        if self.n == 0:
            return math.nan
        rank = max(1, math.ceil(q * self.n))
        index = int(np.searchsorted(np.cumsum(self.counts), rank))
        if index >= self.counts.size - 1:          # the overflow bin: only the max is known
            return self.max_ns * 1e-6
        return min((index + 1) * BIN_NS, self.max_ns) * 1e-6

    def reset(self) -> None:
        self.counts[:] = 0
        self.n = 0
        self.max_ns = 0


class LoopTimingStats:
    """The counting of the module docstring, ROS-free: feed stamps and receive times (ns)."""

    def __init__(self, period: float) -> None:
        self.period_ns = int(round(period * 1e9))
        self.total = LatencyHistogram()
        self.window = LatencyHistogram()
        self.measurements = 0
        self.missing_commands = 0
        self.late_commands = 0
        self.missed_periods = 0
        self.late_steps = 0
        self.max_lateness_ns = 0
        self.worst_gap_ns = 0
        self._grid_ns: int | None = None     # slot of the latest measurement
        self._last_stamp: int | None = None
        self._answered = True

    def measurement(self, stamp_ns: int, received_ns: int | None = None) -> None:
        if self._last_stamp is not None:
            if stamp_ns <= self._last_stamp:
                return                       # a resend or a reordered message
            if not self._answered:
                self.missing_commands += 1
            self.worst_gap_ns = max(self.worst_gap_ns, stamp_ns - self._last_stamp)
            # A timer tick is never early, only late: the slot is the last grid point at or
            # before the stamp (10 % of a period of jitter allowed); rcl skips the slots a
            # tick later than a period has passed.
            slots = max(1, (stamp_ns - self._grid_ns + self.period_ns // 10) // self.period_ns)
            self.missed_periods += slots - 1
            self._grid_ns += slots * self.period_ns
            lateness = stamp_ns - self._grid_ns
            if lateness < 0:                 # the grid was anchored on a late tick
                self._grid_ns = stamp_ns
                lateness = 0
            self._late(lateness, stamp_ns, received_ns)
        else:
            self._grid_ns = stamp_ns
            self._late(0, stamp_ns, received_ns)
        self._last_stamp = stamp_ns
        self._answered = False
        self.measurements += 1

    def _late(self, lateness: int, stamp_ns: int, received_ns: int | None) -> None:
        if received_ns is not None:
            lateness = max(lateness, received_ns - stamp_ns)
        self.max_lateness_ns = max(self.max_lateness_ns, lateness)
        if lateness > LATE_FRACTION * self.period_ns:
            self.late_steps += 1

    def command(self, stamp_ns: int, received_ns: int) -> None:
        if stamp_ns == self._last_stamp:
            if not self._answered:
                self._answered = True
                latency = received_ns - stamp_ns
                self.total.add(latency)
                self.window.add(latency)
        elif self._last_stamp is not None and stamp_ns < self._last_stamp:
            self.late_commands += 1

    def figures(self) -> dict:
        def latency(h: LatencyHistogram) -> dict:
            return {'n': h.n, 'p50_ms': h.quantile_ms(0.5), 'p99_ms': h.quantile_ms(0.99),
                    'max_ms': h.max_ns * 1e-6 if h.n else math.nan}
        return {'period_ms': self.period_ns * 1e-6, 'measurements': self.measurements,
                'latency': latency(self.total), 'window': latency(self.window),
                'missing_commands': self.missing_commands, 'late_commands': self.late_commands,
                'missed_periods': self.missed_periods, 'late_steps': self.late_steps,
                'max_lateness_ms': self.max_lateness_ns * 1e-6,
                'worst_gap_ms': self.worst_gap_ns * 1e-6}


def figures_from_status(values: dict[str, str]) -> dict:
    """The :meth:`LoopTimingStats.figures` of a ``loop_timing`` status's key/values."""
    def f(key: str) -> float:
        try:
            return float(values.get(key, 'nan'))
        except ValueError:
            return math.nan
    out = {'period_ms': f('period_ms'), 'measurements': int(f('measurements') or 0)}
    for part in ('latency', 'window'):
        out[part] = {'n': int(f(f'{part}_n') or 0), 'p50_ms': f(f'{part}_p50_ms'),
                     'p99_ms': f(f'{part}_p99_ms'), 'max_ms': f(f'{part}_max_ms')}
    for key in ('missing_commands', 'late_commands', 'missed_periods', 'late_steps'):
        out[key] = int(f(key) or 0)
    for key in ('max_lateness_ms', 'worst_gap_ms', 'gc_max_pause_ms'):
        out[key] = f(key)
    out['gc_collections'] = values.get('gc_collections', '')
    return out


def make_node(namespace: str | None = None, period: float | None = None, **kwargs):
    """A ``loop_timing`` node (rclpy imported here: the statistics above need none)."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from rclpy.clock import Clock, ClockType
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from std_srvs.srv import Trigger

    from .. import contract
    from ..nodes import _realtime

    class LoopTimingNode(Node):
        """Counts the loop's timing where the valve command lands; see the module text."""

        def __init__(self) -> None:
            if namespace is not None:
                kwargs.setdefault('namespace', namespace)
            super().__init__('loop_timing', **kwargs)
            self.declare_parameter('period', 0.01 if period is None else float(period))
            self.declare_parameter('publish_period', 1.0)
            self.stats = LoopTimingStats(self.get_parameter('period').value)
            self.gc = _realtime.watch_gc()
            self._pub = self.create_publisher(DiagnosticArray, LOOP_TIMING,
                                              contract.LATCHED_QOS)
            self.create_subscription(JointState, contract.PLANT_DISPLACEMENT, self._on_meas,
                                     contract.LOOP_QOS)
            self.create_subscription(JointState, contract.VALVE_COMMAND, self._on_valve,
                                     contract.LOOP_QOS)
            self.create_service(Trigger, SRV_LOOP_TIMING_RESET, self._on_reset)
            self._timer = None
            self._steady = Clock(clock_type=ClockType.STEADY_TIME)
            self._types = (DiagnosticArray, DiagnosticStatus, KeyValue)
            self.publish()

        def _start_timer(self) -> None:
            # Created at the end of a step (the first valve command): the plant's timer and
            # this one keep their phase on the steady clock, so the status work always falls
            # in the idle part of the period, never on the loop's path.
            self._timer = self.create_timer(self.get_parameter('publish_period').value,
                                            self.publish, clock=self._steady)

        def _on_meas(self, msg) -> None:
            received = time.time_ns()
            stamp = msg.header.stamp
            self.stats.measurement(stamp.sec * 1_000_000_000 + stamp.nanosec, received)

        def _on_valve(self, msg) -> None:
            received = time.time_ns()
            stamp = msg.header.stamp
            self.stats.command(stamp.sec * 1_000_000_000 + stamp.nanosec, received)
            if self._timer is None:
                self._start_timer()

        def _on_reset(self, request, response):
            self.stats = LoopTimingStats(self.stats.period_ns * 1e-9)
            self.gc.reset()
            response.success = True
            response.message = 'loop timing counts restarted'
            return response

        def publish(self) -> None:
            array_type, status_type, kv_type = self._types
            fig = self.stats.figures()
            values = {'period_ms': fig['period_ms'], 'measurements': fig['measurements']}
            for part in ('latency', 'window'):
                for key, value in fig[part].items():
                    values[f'{part}_{key}'] = value
            for key in ('missing_commands', 'late_commands', 'missed_periods', 'late_steps',
                        'max_lateness_ms', 'worst_gap_ms'):
                values[key] = fig[key]
            values['gc_collections'] = '/'.join(str(c) for c in self.gc.collections)
            values['gc_max_pause_ms'] = self.gc.max_pause_ns * 1e-6
            bad = fig['missing_commands'] or fig['missed_periods'] or fig['late_steps']
            status = status_type(name='loop_timing', hardware_id='segment_lift',
                                 level=status_type.WARN if bad else status_type.OK,
                                 message=(f'latency p99 {fig["latency"]["p99_ms"]:.2f} ms, '
                                          f'{fig["missing_commands"]} missing commands, '
                                          f'{fig["missed_periods"]} missed periods, '
                                          f'{fig["late_steps"]} late steps'))
            status.values = [kv_type(key=k, value=f'{v:.4g}' if isinstance(v, float) else str(v))
                             for k, v in values.items()]
            msg = array_type(status=[status])
            msg.header.stamp = self.get_clock().now().to_msg()
            self._pub.publish(msg)
            self.stats.window.reset()

    return LoopTimingNode()
