"""Real-time set-up of a node process: scheduling, CPU affinity, memory, garbage collector.

What a real-time Linux program does to bound its worst case, for an rclpy process:

* ``priority``: SCHED_FIFO at that priority (1..99), set *before* ``rclpy.init`` so every
  DDS thread created afterwards (receive, event, timer threads) inherits it. A FIFO thread
  is never preempted by ordinary (CFS) work, which is what keeps the loop's period on a
  busy machine. The kernel's real-time throttling (``sched_rt_runtime_us``) still leaves
  ordinary tasks 5 % of each CPU should a FIFO thread spin.
* ``cpus``: CPU affinity (``0``, ``1``, ``0-1``).
* ``mlock``: ``mlockall(MCL_CURRENT | MCL_FUTURE)``: no page fault on the hot path.
* ``timerslack``: the thread's timer slack in ns (default 50 µs for an ordinary thread;
  ignored by the kernel for FIFO threads).
* ``cpu_latency``: hold ``/dev/cpu_dma_latency`` at this many µs while the process runs (the
  PM QoS request every real-time program makes): 0 keeps idle CPUs polling instead of
  halting, so a wake-up does not wait for the CPU (on a VM: the host) to bring it back.
* ``poll``: the spin loop's longest wait in µs (0 = wait for the next event however long):
  with ``poll=200`` an idle loop wakes every 200 µs. A loop that sleeps through most of its
  period runs its next step on a cold CPU (the VM's host reclaims an idle vCPU, caches go
  cold): on the 2-core VMs here the composed loop's step took 1.3-1.4 ms after an 8 ms sleep
  and well under 1 ms when busy. Polling costs a few % of a core per process.
* ``lead``: µs before a node's next deadline (the real-time plant's slot,
  ``_runtime.spin_nodes``) at which the spin loop stops waiting, busy-waits, and runs that
  node's step itself at the deadline, instead of the node's timer: the step then starts
  within a few µs of its slot, not after the executor's wake-up (175 µs median on the
  2-core VM here, up to 1 ms). Costs ``lead`` µs of a core per period.
* ``gc``: ``auto`` leaves Python's collector alone; ``freeze`` collects once before the
  nodes are built and freezes the start-up heap once they are (``gc.freeze``), so later
  collections scan only objects made since; ``manual`` also disables automatic collection
  and collects explicitly, at most every ``gc_period`` s, when the spin loop is idle (off
  the hot path; see :class:`GcPacer`).

Options come from the environment variable ``SEGMENT_LIFT_RT`` (the launcher sets it per
process), e.g. ``SEGMENT_LIFT_RT=priority=80,gc=freeze`` or ``priority=80,cpus=1,mlock=1``;
unset or empty = nothing changes. Whatever the kernel refuses (no CAP_SYS_NICE, a cgroup
without real-time budget) is reported and skipped: the node runs anyway.

This module has no rclpy import.
"""
from __future__ import annotations

import ctypes
import ctypes.util
import gc
import os
import struct
import threading
import time
from dataclasses import dataclass, field
from typing import Callable, TypeVar

ENV = 'SEGMENT_LIFT_RT'
GC_MODES = ('auto', 'freeze', 'manual')
_MCL_CURRENT, _MCL_FUTURE = 1, 2
_PR_SET_TIMERSLACK = 29


@dataclass(frozen=True)
class RealtimeOptions:
    priority: int = 0                     # SCHED_FIFO priority; 0 = scheduler untouched
    cpus: tuple[int, ...] = ()            # CPU affinity; () = untouched
    mlock: bool = False
    timerslack_ns: int = 0                # 0 = untouched
    cpu_latency_us: int = -1              # /dev/cpu_dma_latency request; -1 = none
    poll_us: int = 0                      # longest wait of the spin loop; 0 = none
    lead_us: int = 0                      # busy-wait before a node's deadline; 0 = its timer
    gc: str = 'auto'
    gc_period: float = 1.0                # manual: explicit collection at most this often, s

    @property
    def active(self) -> bool:
        return self != RealtimeOptions()

    def spec(self) -> str:
        """The ``SEGMENT_LIFT_RT`` text of these options ('' when none)."""
        parts = []
        if self.priority:
            parts.append(f'priority={self.priority}')
        if self.cpus:
            parts.append('cpus=' + '+'.join(str(c) for c in self.cpus))
        if self.mlock:
            parts.append('mlock=1')
        if self.timerslack_ns:
            parts.append(f'timerslack={self.timerslack_ns}')
        if self.cpu_latency_us >= 0:
            parts.append(f'cpu_latency={self.cpu_latency_us}')
        if self.poll_us:
            parts.append(f'poll={self.poll_us}')
        if self.lead_us:
            parts.append(f'lead={self.lead_us}')
        if self.gc != 'auto':
            parts.append(f'gc={self.gc}')
        if self.gc == 'manual' and self.gc_period != 1.0:
            parts.append(f'gc_period={self.gc_period:g}')
        return ','.join(parts)


def _cpus(text: str) -> tuple[int, ...]:
    cpus: set[int] = set()
    for part in text.replace('+', ' ').replace(';', ' ').split():
        low, _, high = part.partition('-')
        cpus.update(range(int(low), int(high or low) + 1))
    return tuple(sorted(cpus))


def parse(text: str | None) -> RealtimeOptions:
    """Options from ``key=value`` pairs separated by commas (see the module docstring).

    ``off``/``none``/'' give the defaults (nothing changes). Raises ValueError on an
    unknown key or a bad value."""
    text = (text or '').strip()
    if text.lower() in ('', 'off', 'none', '0'):
        return RealtimeOptions()
    values: dict = {}
    for item in text.split(','):
        if not item.strip():
            continue
        key, sep, value = item.partition('=')
        key, value = key.strip(), value.strip()
        if not sep:
            raise ValueError(f'{ENV}: expected key=value, got {item!r}')
        if key == 'priority':
            values['priority'] = int(value)
            if not 0 <= values['priority'] <= 99:
                raise ValueError(f'{ENV}: priority must be 0..99, got {value}')
        elif key == 'cpus':
            values['cpus'] = _cpus(value)
        elif key == 'mlock':
            values['mlock'] = value.lower() in ('1', 'true', 'yes', 'on')
        elif key == 'timerslack':
            values['timerslack_ns'] = int(value)
        elif key == 'cpu_latency':
            values['cpu_latency_us'] = int(value)
            if values['cpu_latency_us'] < 0:
                raise ValueError(f'{ENV}: cpu_latency must be >= 0 µs, got {value}')
        elif key == 'poll':
            values['poll_us'] = int(value)
            if values['poll_us'] < 0:
                raise ValueError(f'{ENV}: poll must be >= 0 µs, got {value}')
        elif key == 'lead':
            values['lead_us'] = int(value)
            if not 0 <= values['lead_us'] < 1_000_000:
                raise ValueError(f'{ENV}: lead must be 0..999999 µs, got {value}')
        elif key == 'gc':
            if value not in GC_MODES:
                raise ValueError(f'{ENV}: gc must be one of {GC_MODES}, got {value!r}')
            values['gc'] = value
        elif key == 'gc_period':
            values['gc_period'] = float(value)
        else:
            raise ValueError(f'{ENV}: unknown option {key!r}')
    return RealtimeOptions(**values)


def from_env(environ=None) -> RealtimeOptions:
    return parse((environ if environ is not None else os.environ).get(ENV, ''))


# --- process set-up (before rclpy.init) ---------------------------------------------------

def _libc():
    return ctypes.CDLL(ctypes.util.find_library('c') or 'libc.so.6', use_errno=True)


_PM_QOS: list[int] = []     # the open /dev/cpu_dma_latency (the request lasts while it is open)


def apply_undoable(options: RealtimeOptions):
    """:func:`apply_process` for a thread that must give its priority back (an orchestrator
    or a probe beside a real-time loop); returns the function restoring the scheduling policy
    and priority it had (affinity, mlock and timer slack are not undone)."""
    policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
    apply_process(options)

    def restore() -> None:
        try:
            os.sched_setscheduler(0, policy, param)
        except OSError:
            pass
    return restore


_RESET_ON_FORK = getattr(os, 'SCHED_RESET_ON_FORK', 0)
T = TypeVar('T')


def start_ordinary(start: Callable[[], T]) -> T:
    """``start()`` (a ``subprocess.Popen``) run so that the process it starts begins at the
    ordinary (SCHED_OTHER) priority, whatever the calling thread's; returns its result.

    A child inherits its parent thread's policy, and a Python child spends its first
    100-200 ms importing (on the 2-core VMs here): forked from a FIFO thread, that start-up
    runs at FIFO and keeps every thread of the parent's priority or lower off one CPU until
    it is done (measured: a probe at FIFO 40 starting the stall witness received nothing for
    87 ms). From a real-time thread, ``start`` therefore runs on a short-lived thread that
    first lowers itself to SCHED_OTHER (always permitted, unlike clearing
    ``SCHED_RESET_ON_FORK`` without CAP_SYS_NICE); the calling thread's own scheduling is
    never touched. A child that wants real time sets it itself (``SEGMENT_LIFT_RT``)."""
    if os.sched_getscheduler(0) & ~_RESET_ON_FORK not in (os.SCHED_FIFO, os.SCHED_RR):
        return start()
    outcome: dict = {}

    def run() -> None:
        try:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        except OSError:
            pass                        # started at the caller's priority, as before
        try:
            outcome['value'] = start()
        except BaseException as err:  # noqa: BLE001 - raised again in the caller
            outcome['error'] = err
    thread = threading.Thread(target=run, name='start_ordinary')
    thread.start()
    thread.join()
    if 'error' in outcome:
        raise outcome['error']
    return outcome['value']


# Timer slack of every spin thread (``_runtime.spin_nodes``) unless ``timerslack`` is given:
# an ordinary thread's default 50 µs slack is added to every timed wait, and the executor's
# zero-timeout look (``EventsExecutor.spin_once(0)``) is one: 63 µs with the default slack,
# 11 µs with 1 ns (2026-12-24, 2-core VM, 0-6 nodes alike). A composed lockstep step looks
# about once, so the default slack alone cost a tenth of its time.
SPIN_TIMER_SLACK_NS = 1


def set_timer_slack(ns: int) -> bool:
    """``prctl(PR_SET_TIMERSLACK, ns)`` for the calling thread (threads it starts later inherit
    it); False if the kernel refused. Ignored by the kernel for a SCHED_FIFO thread."""
    return _libc().prctl(_PR_SET_TIMERSLACK, ctypes.c_ulong(int(ns)), 0, 0, 0) == 0


def apply_process(options: RealtimeOptions) -> dict:
    """Scheduling, affinity, memory lock and timer slack of the calling thread (and of every
    thread it creates afterwards). Returns what was done and what was refused, by item."""
    report: dict = {}
    if options.cpus:
        try:
            os.sched_setaffinity(0, options.cpus)
            report['cpus'] = sorted(os.sched_getaffinity(0))
        except OSError as err:
            report['cpus'] = f'refused: {err.strerror}'
    if options.priority:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(options.priority))
            report['scheduler'] = f'SCHED_FIFO {options.priority}'
        except (OSError, AttributeError) as err:
            report['scheduler'] = f'SCHED_FIFO refused: {getattr(err, "strerror", err)}'
    if options.timerslack_ns:
        if not set_timer_slack(options.timerslack_ns):
            report['timerslack'] = f'refused: {os.strerror(ctypes.get_errno())}'
        else:
            report['timerslack'] = f'{options.timerslack_ns} ns'
    if options.cpu_latency_us >= 0:
        try:
            fd = os.open('/dev/cpu_dma_latency', os.O_WRONLY)
            os.write(fd, struct.pack('i', options.cpu_latency_us))
            _PM_QOS.append(fd)
            report['cpu_latency'] = f'{options.cpu_latency_us} us'
        except OSError as err:
            report['cpu_latency'] = f'refused: {err.strerror}'
    if options.mlock:
        if _libc().mlockall(_MCL_CURRENT | _MCL_FUTURE):
            report['mlock'] = f'refused: {os.strerror(ctypes.get_errno())}'
        else:
            report['mlock'] = 'mlockall(current|future)'
    return report


def describe(report: dict) -> str:
    return ', '.join(f'{key} {value}' for key, value in report.items()) or 'none'


# --- garbage collector --------------------------------------------------------------------

@dataclass
class GcStats:
    """Collections seen by ``gc.callbacks`` in this process: count and pause by generation."""

    collections: list[int] = field(default_factory=lambda: [0, 0, 0])
    max_pause_ns: int = 0
    total_pause_ns: int = 0
    _start_ns: int = 0

    def callback(self, phase: str, info: dict) -> None:
        if phase == 'start':
            self._start_ns = time.perf_counter_ns()
            return
        pause = time.perf_counter_ns() - self._start_ns
        self.collections[info.get('generation', 2)] += 1
        self.total_pause_ns += pause
        self.max_pause_ns = max(self.max_pause_ns, pause)

    def reset(self) -> None:
        """Counts from now on (a measurement window)."""
        self.collections = [0, 0, 0]
        self.max_pause_ns = self.total_pause_ns = 0


GC_STATS = GcStats()


def watch_gc() -> GcStats:
    """Count this process's collections and their pauses (idempotent)."""
    if GC_STATS.callback not in gc.callbacks:
        gc.callbacks.append(GC_STATS.callback)
    return GC_STATS


def collect_before_build(options: RealtimeOptions) -> None:
    """With gc ``freeze`` or ``manual``: the full collection of the imported heap, before the
    nodes are built. Done after the build it kept a node that other processes already
    matched off its spin loop for 28-93 ms (2-core VM, gen-2 in each loop node), and the first
    messages it then answered were that old (the plant refused the valve command)."""
    if options.gc != 'auto':
        gc.collect()


def after_startup(options: RealtimeOptions) -> str:
    """Apply the gc mode once the nodes are built (the start-up heap is then frozen; its
    full collection ran before the build, :func:`collect_before_build`)."""
    poll = f'spin loop polls every {options.poll_us} µs; ' if options.poll_us else ''
    if options.lead_us:
        poll += f'a deadline is busy-waited from {options.lead_us} µs before; '
    if options.gc == 'auto':
        return poll + 'gc automatic'
    gc.collect(1)           # the build's young garbage (cheap: the old heap is not scanned)
    gc.freeze()
    frozen = gc.get_freeze_count()
    if options.gc == 'manual':
        gc.disable()
        return poll + f'gc frozen ({frozen} objects), automatic collection off, ' \
            f'explicit every {options.gc_period:g} s when idle'
    return poll + f'gc frozen ({frozen} objects), automatic collection on'


class GcPacer:
    """``manual`` gc: an explicit collection when one is due and the spin loop is idle.

    The spin loop asks :meth:`timeout` for its wait (a short one while a collection is due,
    so an idle millisecond is noticed) and calls :meth:`idle` when a wait ran out without an
    event (nothing is in flight then: the step's work is done).
    """

    IDLE_PROBE = 0.001       # s: the wait while a collection is due

    def __init__(self, options: RealtimeOptions) -> None:
        self.enabled = options.gc == 'manual'
        self.period = float(options.gc_period)
        self._next = time.monotonic() + self.period

    def timeout(self, default: float) -> float:
        if self.enabled and time.monotonic() >= self._next:
            return min(default, self.IDLE_PROBE)
        return default

    def idle(self) -> None:
        if not self.enabled:
            return
        if time.monotonic() >= self._next:
            gc.collect()
            self._next = time.monotonic() + self.period
