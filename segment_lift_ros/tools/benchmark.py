"""Suite benchmark, every mode side by side (prints figures; not a test).

    segment-lift bench [--scenario bench_loaded] [--duration 20] [--rt SPEC]
                       [--parts reference,batch,lockstep,realtime,two-hosts,rates]
                       [--rates 100,125,150,200,250,300,400]
                       [--rates-duration 10] [--rt-variants] [--json FILE] [--domain-id N]
                       [--dds-transport loopback-udp|environment] [--joiners S]
    segment-lift bench probe [--goals 0.05,...] [--duration S] [--json FILE]   (the probe alone)

DDS (``tools.dds_transport``): under LOCALHOST the suite, this process's probes and
orchestrators run over loopback UDP (the launcher's default; ``--dds-transport environment``:
rmw's shared memory and UDP); the reference ring keeps the environment's transports, so its
figures compare with earlier days'. ``--joiners S``: in each real-time window a bare rclpy
node of the environment's own configuration starts every S s (an operator's tool coming and
going; ``bench_dds_joins.Joiners``).

Machine reference (``reference``, ``tools.ring_reference``): a ring of 5 rclpy nodes passing
one message around, as 5 processes and in one process: the machine's speed for rclpy, so
figures of different days' machines can be compared (issue 12's targets were set on a
machine at 816-869 cycles/s for 5 processes).

Batch (``batch``, ``tools.bench_batch``): the scenario in one process without ROS, best of 3
runs, in a child process with one OpenBLAS thread (as the launcher gives the loop
processes): simulated seconds per wall and per CPU second, µs per control step.

Lockstep (``lockstep``): the scenario's script run with :func:`launcher.run` (no bag), every
node as its own process, composed in one process with the intra-process hand-over (what the
launcher runs) and composed with in-process DDS (``--no-intra-process``), each without and
with the real-time set-up (``--rt``, default ``launcher.LOOP_RT``); the orchestrator paces
the plant, so every layout follows the script. Wall time is taken from the moment every node
is visible in the graph (``Suite.nodes_up_at``, so process start-up is not counted) to the
script's ``end`` step (``Suite.script_done_at``); simulated seconds per wall second (× real
time) and the ring rate (steps/s) follow, and the loop processes' CPU seconds over the same
span (sim s per CPU s: what the machine's other work hardly moves). A best-effort
``/clock`` monitor in its own rclpy context also gives the steady ring rate from ``/clock``
(sim 1 s to the end: without the discovery wait and the first-step resend before it) and
the start-up (wall time from nodes up to the plant's first step, extrapolated) —
``--no-clock-monitor`` drops it. The summary takes the /clock rate only from a monitor that
kept up (:func:`monitor_kept_up`), else the nodes-up figure.

Real time (``realtime``): the suite in ``mode: realtime`` with the recorder (the plant
integrates one period per slot of its steady timer and stamps each measurement with its slot
time on the wall clock, so latencies count from the slot), separate
processes and composed. A probe node enables the lift, restarts the ``loop_timing`` counts,
commands one move (single point, stamp 0) and for ``--duration`` s records the wall receive
time of every ``plant/displacement`` and ``valve_command``. Figures, per mode:

* at the plant (``loop_timing``, beside the plant in its process — what the valve sees):
  measurement → valve command latency median/p99/max, missing commands (no command before
  the next measurement), missed periods (lost ticks), late steps (a measurement arriving
  > period/4 after its slot);
* at the probe (another process, one more hop; at the station processes' priority when the
  loop is real-time): the same latency, the plant → probe hop (measurement stamp → probe;
  a composed loop writes its measurement for other processes once the step's chain is done,
  ``intra_process`` ``hold_chain_start``, so its hop includes that chain, about 1 ms here),
  measurements without a command, missed periods (stamp gaps > 1.5 periods);
* the lift manager's states, CPU and page faults per process, warnings in the node logs,
  and the lift's control figures from the recorded bag (``analyze``).

Two hosts (``two-hosts``; root only, ``tools.two_hosts``): the cabinet (composed loop) in one
network namespace, the station (recorder, link watch) in another, joined by a veth pair; the
probe runs on the station, so its plant → probe hop is the cross-host hop (the composed
cabinet's step chain included, as above).

Rates (``rates``): the composed loop holding at each rate of ``--rates`` (every node's
period set to match) for ``--rates-duration`` s: the highest rate whose p99 at the plant stays
below a quarter period (with under 1 % missing commands) is stated. ``--rt-variants``: the
composed real-time run once per real-time set-up (none, FIFO, FIFO + memory lock, FIFO + one
CPU, gc modes, PM QoS), to see what helps. A 10-minute run: ``--parts realtime --duration 600``.

The machine is shared: numbers are noisy; run it more than once.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from . import cpu_reference, dds_transport

GAP_FACTOR = 1.5          # a plant period counts as missed when a stamp gap exceeds this × period
GRACE = 0.5               # s of wall time to wait for late valve commands after the window
STEADY_FROM = 1.0         # s of sim time: the /clock ring rate is taken from here to the end
LOG_LEVEL = re.compile(r'^\[(WARN|ERROR|FATAL)\]')
PARTS = ('reference', 'batch', 'lockstep', 'realtime', 'two-hosts', 'rates')
BATCH_REPEAT = 3
RT_VARIANTS = ('off', 'priority=80', 'priority=80,gc=freeze', 'priority=80,gc=manual',
               'priority=80,gc=freeze,mlock=1', 'priority=80,gc=freeze,cpus=1',
               'priority=80,gc=freeze,cpu_latency=0')
DDS = {'transport': dds_transport.LOOPBACK_UDP}   # every suite's --dds-transport (main sets it)
# --joiners: a bare node started every ``every_s`` s in each real-time window, with the
# environment the bench was started in (an operator's shell), not the suite's transport
JOINERS: dict = {'every_s': 0.0, 'env': None}


# --- helpers ------------------------------------------------------------------------------

def _stats_ms(values_ns) -> dict:
    """median / p99 / max of a latency sample, in ms (empty sample -> NaN)."""
    values = np.asarray(values_ns, dtype=float) * 1e-6
    if values.size == 0:
        return {'n': 0, 'median_ms': float('nan'), 'p99_ms': float('nan'),
                'max_ms': float('nan')}
    return {'n': int(values.size), 'median_ms': float(np.median(values)),
            'p99_ms': float(np.percentile(values, 99)), 'max_ms': float(values.max())}


def scan_logs(log_dir: Path, keep: int = 4) -> dict:
    """Per node log: number of WARN/ERROR/FATAL lines and tracebacks, first few lines."""
    out = {}
    for path in sorted(Path(log_dir).glob('*.log')):
        lines = path.read_text(errors='replace').splitlines()
        bad = [line for line in lines if LOG_LEVEL.match(line)]
        tracebacks = sum(line.startswith('Traceback') for line in lines)
        if bad or tracebacks:
            out[path.stem] = {'warn_error_lines': len(bad), 'tracebacks': tracebacks,
                              'first': bad[:keep]}
    return out


def _end_time(scenario) -> float:
    """Simulated time of the script's ``end`` step (s), else the scenario duration."""
    ends = [float(step['at']) for step in scenario.script if step.get('action') == 'end']
    return min(ends) if ends else float(scenario.duration)


def _period(params: dict) -> float:
    from .scenario import node_params
    return float(node_params(params, 'plant').get('period', 0.01))


def _late_steps(scenario, orchestrator, slack: float = 1.0) -> list[dict]:
    """Script steps the orchestrator issued too late: a move after its start stamp, any
    other step more than ``slack`` s (sim) after its time.

    A late step means the run did not follow the script (e.g. the plant started stepping
    before the orchestrator had discovered the suite), so it is not the scenario's run.
    """
    late = []
    sent = [line.split() for line in orchestrator.log]       # '<sim s> s <action>'
    for step, fields in zip(scenario.script, sent):
        due = float(step['at'])
        at = float(fields[0])
        if at - due > (0.0 if step['action'] == 'move' else slack):
            late.append({'action': step['action'], 'due_s': due, 'sent_s': at})
    return late


MONITOR_SHARE = 0.9       # the /clock monitor's rate counts if it heard this share of the steps
MONITOR_SLACK = 0.1       # ... and its rate and start-up account for the wall time to this share


class ClockMonitor:
    """Records (wall monotonic, sim ns) of ``/clock`` in its own context and thread.

    Best-effort QoS, so it never holds the plant back; only the first and last samples
    are used.
    """

    def __init__(self) -> None:
        import rclpy
        from rclpy.experimental import EventsExecutor
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock as ClockMsg

        from ..names import CLOCK
        self.context = rclpy.Context()
        rclpy.init(args=['bench_clock_monitor'], context=self.context)
        self.node = rclpy.create_node('bench_clock_monitor', namespace='/bench',
                                      context=self.context)
        self.first: tuple[float, int] | None = None
        self.steady: tuple[float, int] | None = None   # first sample at sim >= STEADY_FROM
        self.last: tuple[float, int] | None = None
        self.count = 0
        self.node.create_subscription(
            ClockMsg, CLOCK, self._on_clock,
            QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _on_clock(self, msg) -> None:
        sim_ns = int(msg.clock.sec) * 1_000_000_000 + int(msg.clock.nanosec)
        sample = (time.monotonic(), sim_ns)
        if self.first is None:
            self.first = sample
        if self.steady is None and sim_ns >= STEADY_FROM * 1e9:
            self.steady = sample
        self.last = sample
        self.count += 1

    def _spin(self) -> None:
        while not self._stop.is_set() and self.context.ok():
            self.executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        self._stop.set()
        self.thread.join(timeout=2.0)
        self.executor.remove_node(self.node)
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()


def _page_faults(pid: int) -> tuple[int, int]:
    """(minor, major) page faults of a process so far (``/proc/<pid>/stat``). A major fault
    reads a page back from disk: on this VM DAMON pages cold file pages out (kdamond action
    ``pageout``), so library code the loop has not run for a while can stall it."""
    with open(f'/proc/{pid}/stat', encoding='ascii') as stream:
        fields = stream.read().rsplit(')', 1)[1].split()
    return int(fields[7]), int(fields[9])        # minflt, majflt (fields 10, 12 of stat)


def _rt_label(spec: str) -> str:
    return spec or 'off'


def _period_overrides(period: float) -> dict:
    """Every node's control period set to ``period`` (s), for the rate sweep."""
    return {'plant': {'period': period}, 'lift_manager': {'control_period': period},
            'displacement_filter': {'period': period}, 'smc_left': {'period': period},
            'smc_right': {'period': period}, 'synchroniser': {'period': period}}


def _start_witness(duration: float, path: Path) -> subprocess.Popen:
    """The machine's wake-up floor over the same window (``tools.stall_witness``)."""
    from ..nodes._realtime import start_ordinary
    return start_ordinary(lambda: subprocess.Popen(   # its imports not at the probe's FIFO
        [sys.executable, '-m', 'segment_lift_ros.tools.stall_witness',
         '--duration', f'{duration:g}', '--json', str(path)],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))


def _finish_witness(proc: subprocess.Popen | None, path: Path) -> dict | None:
    if proc is None:
        return None
    try:
        proc.wait(30.0)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _control_figures(bag: Path) -> dict:
    """The lift's figures from a recorded bag (first motion), via ``analyze``."""
    from .analyze import analyze_bags
    try:
        result = analyze_bags([str(bag)])[0]
    except Exception as err:  # noqa: BLE001 - a figure, not the benchmark, is lost
        return {'error': f'{type(err).__name__}: {err}'}
    motions = result.get('motions') or []
    if not motions:
        return {'motions': 0}
    m = motions[0]
    return {'motions': len(motions), 'steady_state_error_m': m.get('steady_state_error'),
            'sync_max_m': m.get('sync_max'), 'final_error_m': m.get('final_error'),
            'settling_time_s': m.get('settling_time'), 'r_end_m': m.get('r_end')}


# --- lockstep -----------------------------------------------------------------------------

def measure_lockstep(scenario_name: str, single_process: bool, clock_monitor: bool = True,
                     rt: str = '', intra_process: bool = True) -> dict:
    """Run the scenario in lockstep once; return wall/sim seconds and rates."""
    from .launcher import RunConfig, run
    from .scenario import load_scenario
    scenario = load_scenario(scenario_name)
    config = RunConfig(scenario=scenario, single_process=single_process, record=False,
                       realtime=rt, intra_process=intra_process,
                       lockstep_handover=intra_process, dds=DDS['transport'])
    monitor = ClockMonitor() if clock_monitor else None
    layout = ('separate processes' if not single_process else
              'composed, hand-over' if intra_process else 'composed, in-process DDS')
    result: dict = {'mode': 'lockstep', 'hosts': 1, 'rt': _rt_label(rt), 'layout': layout}
    try:
        suite, orchestrator = run(config)
    finally:
        if monitor is not None:
            monitor.close()
    period = _period(suite.params)
    sim = _end_time(scenario)
    wall = suite.script_done_at - suite.nodes_up_at
    result.update(sim_s=sim, wall_s=wall, period_s=period, sim_per_wall=sim / wall,
                  late_script_steps=_late_steps(scenario, orchestrator),
                  steps_per_s=sim / wall / period, refusals=list(orchestrator.refusals),
                  log_dir=str(suite.log_dir), logs=scan_logs(suite.log_dir),
                  exit_codes={name: proc.returncode for name, proc in suite.processes})
    up, done = suite.cpu_at.get('up', {}), suite.cpu_at.get('done', {})
    cpu = {name: done[name] - up[name] for name in done if name in up}
    if cpu:
        # the loop's own CPU: a figure the other work on a shared machine hardly moves
        result.update(cpu_s=cpu, loop_cpu_s=sum(cpu.values()),
                      sim_per_cpu=sim / max(sum(cpu.values()), 1e-9))
    if (monitor is not None and monitor.first and monitor.last
            and monitor.last[0] > monitor.first[0]):
        start = monitor.steady if monitor.steady and monitor.last[0] > monitor.steady[0] \
            else monitor.first
        d_wall = monitor.last[0] - start[0]
        d_sim = (monitor.last[1] - start[1]) * 1e-9
        rate = d_sim / d_wall
        # Sim time the plant had reached when run() saw every node (extrapolated back from
        # the monitor's first sample): > 0 means the nodes-up figure misses part of the run.
        sim_at_up = monitor.first[1] * 1e-9 - (monitor.first[0] - suite.nodes_up_at) * rate
        expected = round((monitor.last[1] - monitor.first[1]) * 1e-9 / period) + 1
        startup = result_startup(monitor, suite, rate)
        result.update(clock_samples=monitor.count, clock_samples_expected=expected,
                      first_clock_sim_s=monitor.first[1] * 1e-9, startup_s=startup,
                      sim_at_nodes_up_s=max(0.0, sim_at_up),
                      ring_sim_per_wall=rate, ring_steps_per_s=rate / period,
                      ring_trusted=monitor_kept_up(monitor.count, expected, wall, startup,
                                                   sim, rate))
    return result


def result_startup(monitor: 'ClockMonitor', suite, rate: float) -> float:
    """Wall s from nodes up to the plant's first step, extrapolated back from the monitor's
    first sample at ``rate`` (sim s per wall s)."""
    return monitor.first[0] - suite.nodes_up_at - monitor.first[1] * 1e-9 / rate


def monitor_kept_up(samples: int, expected: int, wall: float, startup: float, sim: float,
                    rate: float, share: float = MONITOR_SHARE) -> bool:
    """Whether the ``/clock`` monitor's rate describes the run: it heard at least ``share`` of
    the steps between its first and last sample (a resent or held step's /clock counts
    again, so this check is loose; the next one is not), and start-up plus ``sim`` s at ``rate``
    account for the run's ``wall`` s within ``MONITOR_SLACK`` (of it, or 0.2 s). A monitor
    that falls behind (starved by a real-time loop, say) takes the queued samples (best
    effort, keep-last 10) in bursts, and their arrival times then understate the wall time
    they span: one composed FIFO run read 94.9x from /clock against 22.5x overall, leaving
    0.93 of its 1.42 s unexplained; two healthy runs of that layout heard 97-98 % of the steps
    and left -0.02 and 0.02 s."""
    unexplained = wall - startup - sim / rate if rate > 0 else float('inf')
    return (expected > 0 and samples >= share * expected
            and abs(unexplained) <= max(0.2, MONITOR_SLACK * wall))


# --- the real-time probe ------------------------------------------------------------------

def _make_probe(namespace: str):
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Bool
    from std_srvs.srv import SetBool, Trigger
    from trajectory_msgs.msg import JointTrajectory

    from .. import contract
    from ..names import LOOP_TIMING, SRV_LOOP_TIMING_RESET

    class RealtimeProbe(Node):
        """Receive times (``time.time_ns()``, = the node's system clock) of the loop's ends."""

        def __init__(self) -> None:
            super().__init__('bench_probe', namespace=namespace)
            self.meas: list[tuple[int, int]] = []      # (stamp ns, receive ns)
            self.valve: dict[int, int] = {}            # stamp ns -> first receive ns
            self.valve_repeats = 0
            self.last_position = None
            self.states: list[tuple[int, str, str]] = []  # (receive ns, state, message)
            self.state_rx: list[int] = []              # receive ns of every `state`
            self.in_position: list[tuple[int, bool]] = []
            self.timing: tuple[int, dict] | None = None   # (receive ns, loop_timing values)
            self.create_subscription(JointState, contract.PLANT_DISPLACEMENT, self._on_meas,
                                     contract.LOOP_QOS)
            self.create_subscription(JointState, contract.VALVE_COMMAND, self._on_valve,
                                     contract.LOOP_QOS)
            self.create_subscription(JointState, contract.STATE,
                                     lambda _m: self.state_rx.append(time.time_ns()),
                                     contract.LOOP_QOS)
            self.create_subscription(DiagnosticArray, contract.STATUS, self._on_status,
                                     contract.LATCHED_QOS)
            self.create_subscription(Bool, contract.IN_POSITION, lambda m: self.in_position
                                     .append((time.time_ns(), bool(m.data))),
                                     contract.LATCHED_QOS)
            self.create_subscription(DiagnosticArray, LOOP_TIMING, self._on_timing,
                                     contract.LATCHED_QOS)
            self.enable = self.create_client(SetBool, contract.SRV_ENABLE)
            self.reset_timing = self.create_client(Trigger, SRV_LOOP_TIMING_RESET)
            self.command = self.create_publisher(JointTrajectory, contract.COMMAND,
                                                 contract.LOOP_QOS)

        def _on_meas(self, msg) -> None:
            now = time.time_ns()
            self.meas.append((contract.stamp_to_ns(msg.header.stamp), now))
            self.last_position = list(msg.position)

        def _on_valve(self, msg) -> None:
            now = time.time_ns()
            stamp = contract.stamp_to_ns(msg.header.stamp)
            if stamp in self.valve:
                self.valve_repeats += 1
            else:
                self.valve[stamp] = now

        def _on_status(self, msg) -> None:
            for status in msg.status:
                if status.name != 'lift_manager':
                    continue
                values = {kv.key: kv.value for kv in status.values}
                state = values.get('state', '?')
                if not self.states or self.states[-1][1] != state:
                    self.states.append((time.time_ns(), state, status.message))

        def _on_timing(self, msg) -> None:
            for status in msg.status:
                self.timing = (time.time_ns(), {kv.key: kv.value for kv in status.values})

        @property
        def state(self) -> str:
            return self.states[-1][1] if self.states else ''

    return RealtimeProbe()


def _goal(position: float):
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from .. import contract
    msg = JointTrajectory()           # header stamp zero: start at once
    msg.joint_names = list(contract.JOINT_NAMES)
    point = JointTrajectoryPoint()
    point.positions = [float(position), float(position)]
    point.time_from_start = contract.sec_to_duration(0.0)
    msg.points = [point]
    return msg


def _spin_until(executor, predicate, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            return False
        executor.spin_once(timeout_sec=0.05)
    return True


def probe_session(probe, executor, goals: list[float], duration: float, period: float,
                  settle: float = 60.0, timing: bool = True, emit=lambda event: None,
                  on_window=lambda phase: None, alive=lambda: []) -> dict:
    """Enable, restart the loop timing counts, command ``goals`` one after the other (each but
    the last waited for until in position, at most ``settle`` s), then measure ``duration``
    s from the last command. ``emit`` gets each event (move, in_position, ...) as it
    happens; ``on_window('start'|'end')`` marks the window; ``alive()`` lists dead processes.
    Returns the figures (``_realtime_figures`` plus the ``loop_timing`` totals)."""
    from std_srvs.srv import SetBool, Trigger

    from .loop_timing import figures_from_status
    result: dict = {}
    ready = _spin_until(executor, lambda: bool(probe.meas) and bool(probe.valve)
                        and bool(probe.states) and probe.enable.service_is_ready()
                        and probe.command.get_subscription_count() > 0
                        and (not timing or probe.reset_timing.service_is_ready()), 30.0)
    if not ready:
        raise RuntimeError(f'loop not flowing: {len(probe.meas)} measurements, '
                           f'{len(probe.valve)} valve commands, enable ready '
                           f'{probe.enable.service_is_ready()}, loop_timing ready '
                           f'{probe.reset_timing.service_is_ready()}')
    future = probe.enable.call_async(SetBool.Request(data=True))
    if not _spin_until(executor, future.done, 10.0):
        raise RuntimeError('enable service did not answer within 10 s')
    response = future.result()
    result['enable'] = {'success': bool(response.success), 'message': response.message}
    if timing:
        future = probe.reset_timing.call_async(Trigger.Request())
        _spin_until(executor, future.done, 5.0)
    on_window('start')
    start_ns = time.time_ns()
    emit({'event': 'window', 'wall_ns': start_ns})
    dead: list[str] = []
    for i, goal in enumerate(goals):
        seen = len(probe.in_position)
        probe.command.publish(_goal(goal))
        emit({'event': 'move', 'index': i, 'goal': goal, 'wall_ns': time.time_ns()})
        if i == len(goals) - 1:
            break
        arrived = _spin_until(executor, lambda: any(v for _, v in probe.in_position[seen:])
                              or bool(alive()), settle)
        emit({'event': 'in_position' if arrived else 'not_in_position', 'index': i,
              'wall_ns': time.time_ns(), 'state': probe.state})
    last_command = time.monotonic()
    reported = len(probe.in_position)
    while time.monotonic() - last_command < duration and not dead:
        executor.spin_once(timeout_sec=0.05)
        for t, value in probe.in_position[reported:]:
            emit({'event': 'in_position' if value else 'left_position', 'wall_ns': t,
                  'state': probe.state})
        reported = len(probe.in_position)
        dead = alive()
    end_ns = time.time_ns()
    on_window('end')
    _spin_until(executor, lambda: False, GRACE)   # late valve commands of the window
    if timing:
        _spin_until(executor, lambda: probe.timing is not None and probe.timing[0] > end_ns,
                    2.5)
        if probe.timing is not None:
            result['loop_timing'] = figures_from_status(probe.timing[1])
    result['dead_processes'] = dead
    result.update(_realtime_figures(probe, start_ns, end_ns, period))
    result['final_position_m'] = probe.last_position
    result['in_position'] = [{'t_s': (t - start_ns) * 1e-9, 'value': v}
                             for t, v in probe.in_position if t >= start_ns]
    rx = np.array([t for t in probe.state_rx if start_ns <= t <= end_ns], dtype=np.int64)
    gaps = np.diff(rx) if rx.size > 1 else np.zeros(0, dtype=np.int64)
    result['state_gaps'] = [{'from_s': (rx[i] - start_ns) * 1e-9, 'gap_s': gaps[i] * 1e-9}
                            for i in np.flatnonzero(gaps > 0.3e9)]
    result['window'] = {'start_ns': start_ns, 'end_ns': end_ns}
    return result


def _realtime_figures(probe, start_ns: int, end_ns: int, period: float) -> dict:
    meas = sorted((s, r) for s, r in probe.meas if start_ns <= s <= end_ns)
    stamps = np.array([s for s, _ in meas], dtype=np.int64)
    hop = [r - s for s, r in meas]
    latency = [probe.valve[s] - s for s, _ in meas if s in probe.valve]
    lost = np.array([s not in probe.valve for s, _ in meas], dtype=bool)
    missing = int(lost.sum())
    # Runs of consecutive measurements without a command: isolated drops or stall bursts?
    edges = np.diff(np.concatenate(([0], lost.astype(np.int8), [0])))
    runs = np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)
    known = {s for s, _ in probe.meas}
    unmatched = sum(1 for s in probe.valve if start_ns <= s <= end_ns and s not in known)
    gaps = np.diff(stamps) * 1e-9 if stamps.size > 1 else np.zeros(0)
    missed = gaps[gaps > GAP_FACTOR * period]
    window = (end_ns - start_ns) * 1e-9
    lat = np.asarray(latency, dtype=float) * 1e-9
    return {
        'measurements': int(stamps.size),
        'expected_measurements': int(round(window / period)),
        'measurement_rate_hz': stamps.size / window if window > 0 else float('nan'),
        'latency': _stats_ms(latency),
        'late_fraction': float(np.mean(lat > period)) if lat.size else float('nan'),
        'hop_plant_to_probe': _stats_ms(hop),
        'no_valve_command': missing,
        'no_valve_command_fraction': missing / stamps.size if stamps.size else float('nan'),
        'no_valve_command_runs': int(runs.size),
        'no_valve_command_longest_run': int(runs.max()) if runs.size else 0,
        'valve_without_measurement': unmatched,
        'valve_repeats': probe.valve_repeats,
        'missed_periods': int(missed.size),
        'missed_periods_lost_ticks': int(np.sum(np.round(missed / period) - 1)),
        'worst_gap_ms': float(gaps.max() * 1e3) if gaps.size else float('nan'),
        'states': [{'t_s': (t - start_ns) * 1e-9, 'state': state, 'message': message}
                   for t, state, message in probe.states],
    }


# --- real time, one host --------------------------------------------------------------------

def _probe_priority(loop_rt: str):
    """With a real-time loop the probe (this thread, and the DDS threads of the context made
    next) runs at the station's priority, so its figures are the link's and the loop's, not
    this process's turn on a busy CPU; returns the undo."""
    from ..nodes import _realtime
    from .launcher import STATION_RT
    if not loop_rt:
        return lambda: None
    return _realtime.apply_undoable(_realtime.parse(STATION_RT))


def measure_realtime(scenario_name: str, duration: float, goal: float | None = 0.05,
                     single_process: bool = False, raw: Path | None = None,
                     record: bool = True, rt: str | None = None, period: float | None = None,
                     intra_process: bool = True) -> dict:
    """Start the suite in real time, command a move, measure the loop for ``duration`` s."""
    import rclpy

    from ..nodes._runtime import make_executor
    from .bench_recorder import cpu_seconds
    from .launcher import RunConfig, Suite
    from .scenario import load_scenario

    bag_root = Path(tempfile.mkdtemp(prefix='bench_bag_'))
    config = RunConfig(scenario=load_scenario(scenario_name), mode='realtime', record=record,
                       bag_dir=bag_root / 'bag' if record else None,
                       single_process=single_process, realtime=rt,
                       intra_process=intra_process, dds=DDS['transport'],
                       overrides=_period_overrides(period) if period else {})
    suite = Suite(config)
    period = _period(suite.params)
    result: dict = {'mode': 'realtime', 'hosts': 1, 'rt': _rt_label(config.started_rt),
                    'duration_s': duration, 'period_s': period, 'goal_m': goal,
                    'layout': ('composed' if single_process else 'separate processes')
                    + (' + recorder' if record else ''), 'log_dir': str(suite.log_dir)}
    restore = _probe_priority(config.loop_rt)
    rclpy.init(args=['bench'])
    probe = executor = None
    marks: dict = {}

    witness_path = bag_root / 'witness.json'

    def on_window(phase: str) -> None:
        pids = {name: proc.pid for name, proc in suite.processes if proc.poll() is None}
        marks[phase] = (time.monotonic(), {n: (cpu_seconds(p), _page_faults(p))
                                           for n, p in pids.items()})
        if phase == 'start':
            marks['witness'] = _start_witness(duration, witness_path)
            if JOINERS['every_s'] > 0:
                from .bench_dds_joins import Joiners
                marks['joiners'] = Joiners(JOINERS['env'] or dict(os.environ),
                                           JOINERS['every_s']).start()
        if phase == 'end' and 'joiners' in marks:
            result['joiners'] = marks.pop('joiners').stop()
    try:
        suite.start()
        suite.wait_for_nodes(40.0)
        probe = _make_probe(config.namespace)
        executor = make_executor()
        executor.add_node(probe)
        result.update(probe_session(probe, executor, [] if goal is None else [goal], duration,
                                    period, on_window=on_window, alive=suite.check_alive))
        if 'start' in marks and 'end' in marks:
            (t0, before), (t1, after) = marks['start'], marks['end']
            result['cpu_percent'] = {n: 100.0 * (after[n][0] - before[n][0]) / (t1 - t0)
                                     for n in after if n in before}
            result['page_faults'] = {n: after[n][1][0] - before[n][1][0]
                                     for n in after if n in before}
            result['major_page_faults'] = {n: after[n][1][1] - before[n][1][1]
                                           for n in after if n in before}
        if raw is not None:
            window = result['window']
            np.savez(raw, start_ns=window['start_ns'], end_ns=window['end_ns'],
                     meas=np.array(probe.meas, dtype=np.int64).reshape(-1, 2),
                     valve=np.array(sorted(probe.valve.items()), dtype=np.int64).reshape(-1, 2))
    except Exception as err:  # noqa: BLE001 - report it with the logs below
        result['error'] = f'{err}\n{suite.log_tail(8)}'
    finally:
        if 'joiners' in marks:
            result['joiners'] = marks.pop('joiners').stop()
        if executor is not None and probe is not None:
            executor.remove_node(probe)
            executor.shutdown()
            probe.destroy_node()
        suite.stop()
        rclpy.try_shutdown()
        restore()
    result['machine'] = _finish_witness(marks.get('witness'), witness_path)
    result['exit_codes'] = {name: proc.returncode for name, proc in suite.processes}
    result['logs'] = scan_logs(suite.log_dir)
    if record and goal is not None and 'error' not in result:
        result['control'] = _control_figures(Path(config.bag_dir))
    shutil.rmtree(bag_root, ignore_errors=True)
    return result


def measure_rates(scenario_name: str, rates: list[float], duration: float,
                  rt: str | None = None) -> list[dict]:
    """The composed loop holding at each rate (Hz): timing at the plant per rate."""
    out = []
    for rate in rates:
        entry = cpu_reference.bracket(
            lambda: measure_realtime(scenario_name, duration, goal=None, single_process=True,
                                     record=True, rt=rt, period=1.0 / rate))
        entry['rate_hz'] = rate
        out.append(entry)
    return out


def _rate_qualifies(e: dict) -> bool:
    timing = e.get('loop_timing') or {}
    p99 = timing.get('latency', {}).get('p99_ms', math.nan)
    n = max(1, timing.get('measurements', 0))
    return ('error' not in e and p99 < 0.25 * e['period_s'] * 1e3
            and timing.get('missing_commands', n) < 0.01 * n)


def highest_sustained_rate(entries: list[dict]) -> float | None:
    """The highest rate that, with every lower rate swept, has its p99 at the plant below a
    quarter period and its missing commands below 1 % (None when the lowest fails): a rate
    that passes above one that failed is luck of its window, not a rate the loop sustains.
    Missed periods are reported beside it: they follow the machine's stalls (the floor),
    not the rate."""
    best = None
    for e in sorted(entries, key=lambda e: e['rate_hz']):
        if not _rate_qualifies(e):
            break
        best = e['rate_hz']
    return best


# --- real time, two hosts --------------------------------------------------------------------

def measure_two_hosts(scenario_name: str, duration: float, goal: float = 0.05,
                      composed: bool = True, rt: str | None = None,
                      domain_id: int | None = None) -> dict:
    """The cabinet (loop) and the station (recorder, link watch, probe) in two network
    namespaces joined by a veth pair; the probe's plant -> probe hop crosses the link."""
    from . import two_hosts
    result: dict = {'mode': 'realtime', 'hosts': 2, 'duration_s': duration, 'goal_m': goal,
                    'layout': ('composed' if composed else 'separate processes')
                    + ' + recorder on the station'}
    reason = two_hosts.unavailable()
    if reason:
        result['skipped'] = reason
        return result
    from .launcher import LOOP_RT, STATION_RT, with_poll
    from .scenario import load_scenario, run_params
    spec = LOOP_RT if rt is None else rt
    result['rt'] = _rt_label(with_poll(spec, composed))
    result['period_s'] = _period(run_params(load_scenario(scenario_name)))
    work = Path(tempfile.mkdtemp(prefix='bench_two_hosts_'))
    log_dirs: dict[str, str] = {}
    domain = int(domain_id if domain_id is not None else os.environ.get('ROS_DOMAIN_ID', 0))
    up = [sys.executable, '-m', 'segment_lift_ros.tools.cli', 'up', '--mode', 'realtime',
          '--scenario', scenario_name]
    try:
        with two_hosts.TwoHosts(domain) as net:
            cabinet = net.spawn('cabinet', up + ['--host', 'cabinet']
                                + (['--composed'] if composed else [])
                                + (['--rt', rt] if rt is not None else []), work / 'cabinet.log')
            station = net.spawn('station', up + ['--host', 'station', '--bag',
                                                 str(work / 'station_bag')],
                                work / 'station.log')
            for name, proc in (('cabinet', cabinet), ('station', station)):
                line = two_hosts.wait_for_line(work / f'{name}.log', 'suite up', 60.0, proc)
                found = re.search(r'logs in (\S+?);', line)
                if found:
                    log_dirs[name] = found.group(1)
            probe = net.spawn('station', [sys.executable, '-m', 'segment_lift_ros.tools.cli',
                                          'bench', 'probe', '--goals', str(goal), '--duration',
                                          str(duration), '--json', str(work / 'probe.json')],
                              work / 'probe.log', env=dict(os.environ, SEGMENT_LIFT_RT=(
                                  STATION_RT if result['rt'] != 'off' else '')))
            _wait_for_window(work / 'probe.log', probe, 60.0)
            witness = _start_witness(duration, work / 'witness.json')
            try:
                probe.wait(duration + 120.0)
            except subprocess.TimeoutExpired:
                net.stop(probe)
            result['machine'] = _finish_witness(witness, work / 'witness.json')
            net.stop(station)
            net.stop(cabinet)
        if (work / 'probe.json').exists():
            result.update(json.loads((work / 'probe.json').read_text()))
        else:
            result['error'] = 'the probe wrote no figures:\n' + (work / 'probe.log').read_text(
                errors='replace')[-3000:]
        if 'error' not in result:
            result['control'] = _control_figures(work / 'station_bag')
        result['logs'] = {f'{host}/{node}': info for host, path in log_dirs.items()
                          for node, info in scan_logs(Path(path)).items()}
    except Exception as err:  # noqa: BLE001 - report and go on
        result['error'] = str(err)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return result


def _wait_for_window(log: Path, proc: subprocess.Popen, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        if log.exists() and '"event": "window"' in log.read_text(errors='replace'):
            return
        time.sleep(0.05)


def probe_main(argv: list[str]) -> int:
    """``segment-lift bench probe``: the real-time probe on its own (e.g. on the station),
    printing each event as a JSON line and the figures to ``--json``."""
    parser = argparse.ArgumentParser(prog='segment-lift bench probe')
    parser.add_argument('--namespace', default='/lift')
    parser.add_argument('--goals', default='0.05', help='comma-separated goals (m); "" = hold')
    parser.add_argument('--duration', type=float, default=20.0,
                        help='s measured after the last move command')
    parser.add_argument('--settle', type=float, default=60.0,
                        help='s to wait for each goal but the last')
    parser.add_argument('--period', type=float, default=0.01)
    parser.add_argument('--no-timing', action='store_true', help='no loop_timing expected')
    parser.add_argument('--json', type=Path, default=None)
    args = parser.parse_args(argv)
    import rclpy

    from ..nodes import _realtime
    from ..nodes._runtime import make_executor
    goals = [float(g) for g in args.goals.split(',') if g.strip()]
    _realtime.apply_process(_realtime.from_env())      # e.g. at the station's priority
    rclpy.init(args=['bench_probe'])
    probe = _make_probe(args.namespace)
    executor = make_executor()
    executor.add_node(probe)

    def emit(event: dict) -> None:
        print('EVENT ' + json.dumps(event), flush=True)
    try:
        result = probe_session(probe, executor, goals, args.duration, args.period,
                               settle=args.settle, timing=not args.no_timing, emit=emit)
    except Exception as err:  # noqa: BLE001 - the figures say what failed
        result = {'error': str(err)}
    finally:
        executor.remove_node(probe)
        executor.shutdown()
        probe.destroy_node()
        rclpy.try_shutdown()
    if args.json:
        args.json.write_text(json.dumps(result, indent=2, default=str))
    emit({'event': 'done', 'error': result.get('error', '')})
    return 0 if 'error' not in result else 1


# --- report -------------------------------------------------------------------------------

def _fmt_logs(logs: dict) -> list[str]:
    lines = []
    for name, info in logs.items():
        lines.append(f'    {name}: {info["warn_error_lines"]} warn/error lines, '
                     f'{info["tracebacks"]} tracebacks')
        lines += [f'      {text[:150]}' for text in info['first']]
    return lines


def _num(value, digits: int = 2, width: int = 7) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return f'{"-":>{width}}'
    return f'{value:{width}.{digits}f}'


def summary_rows(results: dict) -> list[dict]:
    """One row per measured mode: layout, hosts, rt, × real time, latency, misses."""
    rows = []
    for entry in (results.get('lockstep') or {}).values():
        rows.append({'mode': 'lockstep', 'layout': entry.get('layout', ''), 'hosts': 1,
                     'rt': entry.get('rt', ''),
                     'x_rt': (entry['ring_sim_per_wall']
                              if 'ring_sim_per_wall' in entry and entry.get('ring_trusted', True)
                              else entry.get('sim_per_wall')),
                     'cpu_ref': entry.get('cpu_ref'), 'error': entry.get('error')})
    realtime = list((results.get('realtime') or {}).values())
    realtime += list((results.get('rt_variants') or {}).values())
    if results.get('two_hosts'):
        realtime.append(results['two_hosts'])
    for entry in realtime:
        timing = entry.get('loop_timing') or {}
        lat = timing.get('latency') or {}
        rows.append({'mode': 'real time', 'layout': entry.get('layout', ''),
                     'hosts': entry.get('hosts', 1), 'rt': entry.get('rt', ''),
                     'rate_hz': 1.0 / entry.get('period_s', 0.01),
                     'median_ms': lat.get('p50_ms'), 'p99_ms': lat.get('p99_ms'),
                     'max_ms': lat.get('max_ms'),
                     'missing': timing.get('missing_commands'),
                     'missed': timing.get('missed_periods'), 'late': timing.get('late_steps'),
                     'probe': entry.get('latency') or {},
                     'hop': entry.get('hop_plant_to_probe') or {},
                     'floor': (entry.get('machine') or {}).get('max_ms'),
                     'cpu_ref': entry.get('cpu_ref'),
                     'error': entry.get('error') or entry.get('skipped')})
    return rows


def format_table(results: dict) -> list[str]:
    rows = summary_rows(results)
    if not rows:
        return []
    lines = ['summary (real time: measurement -> valve command at the plant, ms; probe = '
             'the same seen one hop further; hop = plant -> probe; floor = the machine\'s '
             'worst wake-up of a FIFO thread over the same window; cpu ref = µs of a fixed '
             'piece of Python just before/after the row (tools.cpu_reference: lower is a '
             'faster machine))',
             f'  {"mode":<10}{"layout":<40}{"hosts":>5}  {"real-time set-up":<46}{"x RT":>6}'
             f'{"median":>8}{"p99":>7}{"max":>7}{"missing":>8}{"missed":>7}{"late":>5}'
             f'   {"probe p99":>9}{"hop p50":>8}{"hop p99":>8}{"floor":>7}{"cpu ref":>12}']
    for r in rows:
        head = f'  {r["mode"]:<10}{r["layout"][:39]:<40}{r["hosts"]:>5}  {r["rt"][:45]:<46}'
        if r.get('error'):
            lines.append(head + f'  {str(r["error"]).splitlines()[0][:70]}')
            continue
        ref = f'{cpu_reference.describe(r.get("cpu_ref")):>12}'
        if r['mode'] == 'lockstep':
            lines.append(head + _num(r['x_rt'], 1, 6) + f'{"":>77}' + ref)
            continue
        lines.append(head + f'{"":>6}' + _num(r['median_ms'], 2, 8) + _num(r['p99_ms'], 2, 7)
                     + _num(r['max_ms'], 1, 7)
                     + f'{r["missing"] if r["missing"] is not None else "-":>8}'
                     + f'{r["missed"] if r["missed"] is not None else "-":>7}'
                     + f'{r["late"] if r["late"] is not None else "-":>5}'
                     + '   ' + _num(r['probe'].get('p99_ms'), 2, 9)
                     + _num(r['hop'].get('median_ms'), 2, 8) + _num(r['hop'].get('p99_ms'), 2, 8)
                     + _num(r['floor'], 1, 7) + ref)
    return lines


def _format_lockstep(results: dict) -> list[str]:
    lines = []
    lock = results.get('lockstep')
    if not lock:
        return lines
    first = next(iter(lock.values()))
    lines.append(f'lockstep, {results["scenario"]}: {first.get("sim_s", float("nan")):.1f} s '
                 f'simulated, period {first.get("period_s", 0.01) * 1e3:.0f} ms')
    lines.append(f'  {"layout":<26}{"rt":<24}{"wall s":>8}{"sim s/wall s":>14}{"steps/s":>9}'
                 f'{"loop CPU s":>11}{"sim s/CPU s":>12}'
                 f'   | /clock from {STEADY_FROM:g} s sim:{"sim s/wall s":>13}{"steps/s":>9}'
                 f'{"start-up s":>11}')
    for entry in lock.values():
        head = f'  {entry["layout"]:<26}{entry.get("rt", ""):<24}'
        if 'error' in entry:
            lines.append(head + f'FAILED: {entry["error"].splitlines()[0]}')
            continue
        ring = '  (no monitor)'
        if 'ring_sim_per_wall' in entry:
            ring = (f'{entry["ring_sim_per_wall"]:13.2f}{entry["ring_steps_per_s"]:9.0f}'
                    f'{entry["startup_s"]:11.2f}')
            if not entry.get('ring_trusted', True):
                ring += (f'  (monitor starved: {entry["clock_samples"]} of '
                         f'{entry["clock_samples_expected"]} /clock samples; not used)')
        lines.append(head + f'{entry["wall_s"]:8.2f}{entry["sim_per_wall"]:14.2f}'
                     f'{entry["steps_per_s"]:9.0f}' + _num(entry.get('loop_cpu_s'), 2, 11)
                     + _num(entry.get('sim_per_cpu'), 2, 12) + f'   | {"":21}{ring}')
        if entry.get('sim_at_nodes_up_s', 0.0) > 0.05:
            lines.append(f'    the plant was already at ~{entry["sim_at_nodes_up_s"]:.1f} s '
                         'when the launcher saw every node: the nodes-up figure overstates '
                         'the speed; the /clock figure holds')
        for step in entry.get('late_script_steps', []):
            lines.append(f'    script step {step["action"]} sent at {step["sent_s"]:.2f} s '
                         f'sim for {step["due_s"]:.2f} s: this run did not follow the script')
        if entry.get('refusals'):
            lines.append(f'    refusals: {entry["refusals"]}')
        codes = entry.get('exit_codes', {})
        if any(code != 0 for code in codes.values()):
            lines.append(f'    exit codes after stop: {codes}')
        lines += _fmt_logs(entry.get('logs', {}))
    return lines


def _format_realtime(title: str, rt: dict) -> list[str]:
    lines = [f'{title}: {1 / rt.get("period_s", 0.01):.0f} Hz, {rt.get("duration_s", 0):.1f} s '
             f'window from the move command, {rt.get("layout", "")}, hosts {rt.get("hosts", 1)}, '
             f'real-time set-up {rt.get("rt", "")}']
    if 'skipped' in rt:
        return lines + [f'  skipped: {rt["skipped"]}']
    if 'error' in rt:
        lines.append(f'  FAILED: {rt["error"]}')
    else:
        lat, hop = rt['latency'], rt['hop_plant_to_probe']
        timing = rt.get('loop_timing')
        if timing:
            t = timing['latency']
            lines.append(f'  at the plant            median {t["p50_ms"]:.2f} ms, p99 '
                         f'{t["p99_ms"]:.2f} ms, max {t["max_ms"]:.2f} ms ({t["n"]} commands); '
                         f'missing commands {timing["missing_commands"]}, late commands '
                         f'{timing["late_commands"]}, missed periods '
                         f'{timing["missed_periods"]}, late steps {timing["late_steps"]} '
                         f'(max lateness {timing["max_lateness_ms"]:.2f} ms), worst gap '
                         f'{timing["worst_gap_ms"]:.1f} ms; gc collections '
                         f'{timing["gc_collections"]} (max pause '
                         f'{timing["gc_max_pause_ms"]:.2f} ms)')
        lines += [
            f'  enable                  {"ok" if rt["enable"]["success"] else "REFUSED"}: '
            f'{rt["enable"]["message"]}',
            f'  measurements            {rt["measurements"]} of {rt["expected_measurements"]} '
            f'expected ({rt["measurement_rate_hz"]:.1f} Hz)',
            f'  at the probe            median {lat["median_ms"]:.2f} ms, '
            f'p99 {lat["p99_ms"]:.2f} ms, max {lat["max_ms"]:.1f} ms; '
            f'later than one period {100 * rt["late_fraction"]:.2f} %',
            f'  plant -> probe hop      median {hop["median_ms"]:.2f} ms, '
            f'p99 {hop["p99_ms"]:.2f} ms, max {hop["max_ms"]:.1f} ms',
            f'  no valve command        {100 * rt["no_valve_command_fraction"]:.2f} % '
            f'({rt["no_valve_command"]} of {rt["measurements"]}, in '
            f'{rt["no_valve_command_runs"]} runs, longest '
            f'{rt["no_valve_command_longest_run"]}) at the probe;'
            f' commands without a received measurement {rt["valve_without_measurement"]},'
            f' repeats {rt["valve_repeats"]}',
            f'  missed periods          {rt["missed_periods"]} gaps > '
            f'{GAP_FACTOR * rt["period_s"] * 1e3:.0f} ms ({rt["missed_periods_lost_ticks"]} '
            f'ticks lost), worst gap {rt["worst_gap_ms"]:.1f} ms (probe)',
            '  lift_manager states     ' + ' -> '.join(
                f'{s["state"]} ({s["t_s"]:+.2f} s)' for s in rt['states']),
        ]
        for s in rt['states']:
            if s['state'] in ('FAULT', 'ESTOP'):
                lines.append(f'    {s["state"]}: {s["message"]}')
        if rt.get('joiners'):
            lines.append(f'  joiners                 {rt["joiners"]} bare nodes started during '
                         'the window (--joiners)')
        pos = rt.get('final_position_m')
        if pos and rt.get('goal_m') is not None:
            lines.append(f'  final position          left {pos[0]:.4f} m, right '
                         f'{pos[1]:.4f} m (goal {rt["goal_m"]:.3f} m)')
        control = rt.get('control') or {}
        if control.get('motions'):
            ess = control.get('steady_state_error_m') or [math.nan, math.nan]
            lines.append(f'  control (bag)           e_ss {1e3 * max(ess):.3f} mm, sync max '
                         f'{1e3 * (control.get("sync_max_m") or math.nan):.3f} mm, final '
                         f'{1e3 * max(control.get("final_error_m") or [math.nan]):.3f} mm')
        elif control:
            lines.append(f'  control (bag)           {control}')
        machine = rt.get('machine')
        if machine:
            lines.append(f'  machine floor           a {machine["scheduler"]} thread woken every '
                         f'{machine["interval_ms"]:g} ms: late p50 {machine["p50_ms"]:.3f} ms, '
                         f'p99 {machine["p99_ms"]:.3f} ms, max {machine["max_ms"]:.1f} ms; '
                         f'{machine["over_1ms"]} > 1 ms, {machine["over_5ms"]} > 5 ms, '
                         f'{machine["over_20ms"]} > 20 ms (stall_witness)')
        if rt.get('cpu_percent'):
            lines.append('  CPU (% of one core)     ' + ', '.join(
                f'{name} {value:.0f}' for name, value in rt['cpu_percent'].items()))
        if rt.get('page_faults'):
            lines.append('  page faults (window)    ' + ', '.join(
                f'{name} {value} minor, {rt.get("major_page_faults", {}).get(name, 0)} major'
                for name, value in rt['page_faults'].items()))
        if rt.get('dead_processes'):
            lines.append(f'  DIED during the window: {rt["dead_processes"]}')
    codes = rt.get('exit_codes', {})
    if any(code != 0 for code in codes.values()):
        lines.append(f'  exit codes after stop   {codes}')
    if rt.get('logs'):
        lines.append('  node logs with warnings/errors:')
        lines += _fmt_logs(rt['logs'])
    if rt.get('log_dir'):
        lines.append(f'  logs: {rt["log_dir"]}')
    return lines


def measure_batch(scenario: str, repeat: int = BATCH_REPEAT, timeout: float = 600.0) -> dict:
    """``segment-lift bench-batch --json`` of ``scenario`` in a child process with one
    OpenBLAS thread."""
    from .ring_reference import last_error_line, last_json_line
    done = subprocess.run([sys.executable, '-m', 'segment_lift_ros.tools.bench_batch', '--json',
                           '--scenario', scenario, '--repeat', str(repeat)],
                          env=dict(os.environ, OPENBLAS_NUM_THREADS='1'), capture_output=True,
                          text=True, timeout=timeout)
    entry = last_json_line(done.stdout)
    if entry is None:
        return {'scenario': scenario, 'repeat': repeat, 'error': f'batch run failed (exit '
                f'{done.returncode}): {last_error_line(done.stderr)}'}
    return entry


def _format_batch(entry: dict) -> list[str]:
    if 'error' in entry:
        return [f'batch, {entry.get("scenario", "")}: FAILED: {entry["error"].splitlines()[0]}']
    return [f'batch (no ROS, one process), {entry["scenario"]}: {entry["sim_per_wall"]:.0f} sim s '
            f'per wall s (best of {entry.get("repeat", BATCH_REPEAT)}; median '
            f'{entry["median_sim_per_wall"]:.0f}), {entry["us_per_step"]:.0f} µs per step; '
            f'{entry["sim_per_cpu"]:.0f} sim s per CPU s; cpu ref '
            f'{cpu_reference.describe(entry.get("cpu_ref"))} µs']


def format_report(results: dict) -> str:
    from .ring_reference import format_lines
    head = format_lines(results['reference']) if results.get('reference') else []
    if results.get('batch'):
        head += _format_batch(results['batch'])
    lines: list[str] = []
    for section in (head, format_table(results)):
        if section:
            lines += section + ['']
    lines += _format_lockstep(results)
    for key, entry in (results.get('realtime') or {}).items():
        lines += _format_realtime(f'real time ({key}), {results["scenario"]}', entry)
    for key, entry in (results.get('rt_variants') or {}).items():
        lines += _format_realtime(f'real-time set-up {key}', entry)
    if results.get('two_hosts'):
        lines += _format_realtime('two hosts', results['two_hosts'])
    rates = results.get('rates')
    if rates:
        lines.append('loop rates, composed, holding (at the plant):')
        for e in rates:
            t = (e.get('loop_timing') or {}).get('latency') or {}
            timing = e.get('loop_timing') or {}
            head = f'  {e["rate_hz"]:6.0f} Hz  period/4 {e["period_s"] * 250:.2f} ms  '
            if 'error' in e:
                lines.append(head + f'FAILED: {e["error"].splitlines()[0]}')
                continue
            lines.append(head + f'median {_num(t.get("p50_ms"))} ms  p99 '
                         f'{_num(t.get("p99_ms"))} ms  max {_num(t.get("max_ms"), 1)} ms  '
                         f'missing {timing.get("missing_commands")}  missed '
                         f'{timing.get("missed_periods")}  late {timing.get("late_steps")}  '
                         f'cpu ref {cpu_reference.describe(e.get("cpu_ref"))} µs')
        best = highest_sustained_rate(rates)
        lines.append(f'  highest rate with p99 below a quarter period (missing commands < 1 %), '
                     f'every lower rate too: {best:.0f} Hz' if best
                     else '  the lowest rate did not meet p99 < period/4')
    return '\n'.join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == 'probe':
        return probe_main(argv[1:])
    from .launcher import LOOP_RT, add_dds_argument
    parser = argparse.ArgumentParser(prog='segment-lift bench', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--scenario', default='bench_loaded', help='scenario name or YAML path')
    parser.add_argument('--parts', default=','.join(PARTS),
                        help=f'comma-separated parts to run, of {", ".join(PARTS)}')
    parser.add_argument('--duration', type=float, default=20.0,
                        help='real-time measurement window after the move command (s)')
    parser.add_argument('--goal', type=float, default=0.05,
                        help='real-time move: goal position of both cylinders (m)')
    parser.add_argument('--rt', default=LOOP_RT,
                        help=f"real-time set-up of the loop processes (default '{LOOP_RT}'; "
                        "'off' = none)")
    parser.add_argument('--rates', default='100,125,150,200,250,300,400',
                        help='loop rates (Hz) of the rate sweep')
    parser.add_argument('--rates-duration', type=float, default=10.0,
                        help='s held at each rate of the sweep')
    parser.add_argument('--rt-variants', action='store_true',
                        help='also the composed real-time run once per real-time set-up '
                        f'({"; ".join(RT_VARIANTS)})')
    parser.add_argument('--skip-lockstep', action='store_true')
    parser.add_argument('--skip-realtime', action='store_true')
    parser.add_argument('--realtime-single-process', action='store_true',
                        help='real-time part: the composed suite only')
    parser.add_argument('--no-clock-monitor', action='store_true',
                        help='lockstep: no /clock monitor (no first-/clock ring rate)')
    parser.add_argument('--json', type=Path, default=None, help='write the figures as JSON')
    parser.add_argument('--raw', type=Path, default=None,
                        help='real time (composed): save (stamp, receive) ns of every '
                        'measurement and valve command as .npz (arrays meas, valve, start_ns, '
                        'end_ns)')
    parser.add_argument('--domain-id', type=int, default=None,
                        help='ROS_DOMAIN_ID for this run (default: the environment\'s)')
    add_dds_argument(parser)
    parser.add_argument('--joiners', type=float, default=0.0, metavar='S',
                        help='real time: start a bare rclpy node (the environment\'s '
                        'transport: an operator\'s tool) every S s during each window')
    args = parser.parse_args(argv)
    if args.duration <= 0:
        parser.error('--duration must be > 0')
    parts = {p.strip() for p in args.parts.split(',') if p.strip()}
    unknown = parts - set(PARTS)
    if unknown:
        parser.error(f'unknown parts {sorted(unknown)}')
    if args.skip_lockstep:
        parts.discard('lockstep')
    if args.skip_realtime:
        parts -= {'realtime', 'two-hosts', 'rates'}
    rt = '' if args.rt.lower() in ('off', 'none', '') else args.rt
    if args.domain_id is not None:
        os.environ['ROS_DOMAIN_ID'] = str(args.domain_id)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    DDS['transport'] = args.dds_transport
    JOINERS.update(every_s=max(0.0, args.joiners), env=dict(os.environ))
    results: dict = {'scenario': args.scenario, 'domain_id': os.environ.get('ROS_DOMAIN_ID', '0'),
                     'cpus': os.cpu_count(), 'loadavg_before': list(os.getloadavg()),
                     'rt': _rt_label(rt)}
    status = 0

    def attempt(store: dict, key: str, run, fallback: dict) -> None:
        nonlocal status
        try:
            store[key] = cpu_reference.bracket(run)
        except Exception as err:  # noqa: BLE001 - report and go on with the next part
            store[key] = {**fallback, 'error': str(err)}
            status = 1
        if 'error' in store[key]:
            status = 1

    if 'reference' in parts:
        from .ring_reference import measure_both
        attempt(results, 'reference', measure_both, {})
        if any('error' in entry for key, entry in results['reference'].items()
               if isinstance(entry, dict) and key != 'cpu_ref'):
            status = 1
    # After the reference (its ring keeps the environment's transports, comparable with the
    # figures of earlier days): the probes and orchestrators of this process as the suite.
    dds_transport.apply(os.environ, args.dds_transport)
    results['dds'] = dds_transport.describe(os.environ)
    if 'batch' in parts:
        attempt(results, 'batch', lambda: measure_batch(args.scenario), {'scenario': args.scenario})
    if 'lockstep' in parts:
        results['lockstep'] = {}
        for single, intra in ((False, True), (True, True), (True, False)):
            for spec in ('', rt) if rt else ('',):
                key = (f'{"composed" if single else "separate"}{"" if intra else "_dds"}'
                       f'{"_rt" if spec else ""}')
                attempt(results['lockstep'], key,
                        lambda: measure_lockstep(args.scenario, single,
                                                 not args.no_clock_monitor, spec, intra),
                        {'layout': 'composed' if single else 'separate processes',
                         'rt': _rt_label(spec)})
    if 'realtime' in parts:
        results['realtime'] = {}
        layouts = (True,) if args.realtime_single_process else (False, True)
        for single in layouts:
            key = 'composed' if single else 'separate'
            attempt(results['realtime'], key,
                    lambda: measure_realtime(args.scenario, args.duration, args.goal, single,
                                             args.raw if single else None, rt=rt),
                    {'layout': key, 'period_s': 0.01, 'duration_s': args.duration})
    if args.rt_variants:
        results['rt_variants'] = {}
        for spec in RT_VARIANTS:
            attempt(results['rt_variants'], spec,
                    lambda: measure_realtime(args.scenario, args.duration, args.goal, True,
                                             rt=spec),
                    {'layout': 'composed', 'period_s': 0.01, 'duration_s': args.duration})
    if 'two-hosts' in parts:
        holder: dict = {}
        attempt(holder, 'two_hosts',
                lambda: measure_two_hosts(args.scenario, args.duration, args.goal, True, rt),
                {'layout': 'composed', 'hosts': 2, 'period_s': 0.01,
                 'duration_s': args.duration})
        results['two_hosts'] = holder['two_hosts']
    if 'rates' in parts:
        rates = [float(r) for r in args.rates.split(',') if r.strip()]
        try:
            results['rates'] = measure_rates(args.scenario, rates, args.rates_duration, rt)
        except Exception as err:  # noqa: BLE001
            results['rates'] = [{'rate_hz': 0.0, 'period_s': 0.01, 'error': str(err)}]
            status = 1
        results['highest_sustained_rate_hz'] = highest_sustained_rate(results['rates'])
    results['loadavg_after'] = list(os.getloadavg())
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(results, indent=2, default=str))
    print(format_report(results))
    print(results['dds'])
    print(f'load average before {results["loadavg_before"][0]:.2f}, after '
          f'{results["loadavg_after"][0]:.2f} ({results["cpus"]} CPUs)')
    if args.json:
        print(f'figures written to {args.json}')
    return status
