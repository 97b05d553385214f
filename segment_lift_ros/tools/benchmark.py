"""Suite benchmark: lockstep speed and real-time loop latency (prints figures; not a test).

    segment-lift bench [--scenario bench_loaded] [--duration 20] [--skip-lockstep]
                       [--skip-realtime] [--json FILE] [--domain-id N]

Lockstep: the scenario's script is run with :func:`launcher.run` twice, every node as its
own process and all nodes in one process (no bag). Wall time is taken from the moment every
node is visible in the graph (``Suite.nodes_up_at``, so process start-up is not counted) to
the script's ``end`` step (``Suite.script_done_at``); simulated seconds per wall second and
the ring rate (steps/s = that / plant period) follow. A best-effort ``/clock`` monitor in
its own rclpy context also gives the steady ring rate from ``/clock`` (sim 1 s to the end:
without the discovery wait and the first-step resend before it) and the start-up (wall time from
nodes up to the plant's first step, extrapolated; negative: the plant started stepping before
the launcher saw every node, as in one process) — ``--no-clock-monitor`` drops it.

Real time: the suite is started with ``mode: realtime`` (the plant integrates on a wall
timer and stamps each measurement with the wall clock; every node runs on wall time). A
probe node enables the lift (``enable``), commands one move (single point, stamp 0) and for
``--duration`` s records the wall receive time of every ``plant/displacement`` and
``valve_command``. Figures: measurement -> valve-command latency (receive time of the
command stamped S minus S; both are ``time.time()`` based), the plant -> probe hop for
comparison, the share of measurements that got no valve command, missed plant periods
(gaps between successive stamps > 1.5 periods), the lift manager's states, CPU per process,
and warnings/errors found in the node logs.

The machine is shared: numbers are noisy; run it more than once.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import threading
import time
from pathlib import Path

import numpy as np

GAP_FACTOR = 1.5          # a plant period counts as missed when a stamp gap exceeds this × period
GRACE = 0.5               # s of wall time to wait for late valve commands after the window
STEADY_FROM = 1.0         # s of sim time: the /clock ring rate is taken from here to the end
LOG_LEVEL = re.compile(r'^\[(WARN|ERROR|FATAL)\]')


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
        self.context = rclpy.Context()
        rclpy.init(args=['bench_clock_monitor'], context=self.context)
        self.node = rclpy.create_node('bench_clock_monitor', namespace='/bench',
                                      context=self.context)
        self.first: tuple[float, int] | None = None
        self.steady: tuple[float, int] | None = None   # first sample at sim >= STEADY_FROM
        self.last: tuple[float, int] | None = None
        self.count = 0
        self.node.create_subscription(
            ClockMsg, '/clock', self._on_clock,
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


# --- lockstep -----------------------------------------------------------------------------

def measure_lockstep(scenario_name: str, single_process: bool, clock_monitor: bool = True
                     ) -> dict:
    """Run the scenario in lockstep once; return wall/sim seconds and rates."""
    from .launcher import RunConfig, run
    from .scenario import load_scenario
    scenario = load_scenario(scenario_name)
    config = RunConfig(scenario=scenario, single_process=single_process, record=False)
    monitor = ClockMonitor() if clock_monitor else None
    result: dict = {'layout': 'one process' if single_process else 'separate processes'}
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
        result.update(clock_samples=monitor.count, first_clock_sim_s=monitor.first[1] * 1e-9,
                      startup_s=monitor.first[0] - suite.nodes_up_at
                      - monitor.first[1] * 1e-9 / rate,
                      sim_at_nodes_up_s=max(0.0, sim_at_up),
                      ring_sim_per_wall=rate, ring_steps_per_s=rate / period)
    return result


# --- real time ----------------------------------------------------------------------------

def _make_probe(namespace: str):
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from std_srvs.srv import SetBool
    from trajectory_msgs.msg import JointTrajectory

    from .. import contract

    class RealtimeProbe(Node):
        """Receive times (``time.time_ns()``, = the node's system clock) of the loop's ends."""

        def __init__(self) -> None:
            super().__init__('bench_probe', namespace=namespace)
            self.meas: list[tuple[int, int]] = []      # (stamp ns, receive ns)
            self.valve: dict[int, int] = {}            # stamp ns -> first receive ns
            self.valve_repeats = 0
            self.last_position = None
            self.states: list[tuple[int, str, str]] = []  # (receive ns, state, message)
            self.create_subscription(JointState, contract.PLANT_DISPLACEMENT, self._on_meas,
                                     contract.LOOP_QOS)
            self.create_subscription(JointState, contract.VALVE_COMMAND, self._on_valve,
                                     contract.LOOP_QOS)
            self.create_subscription(DiagnosticArray, contract.STATUS, self._on_status,
                                     contract.LATCHED_QOS)
            self.enable = self.create_client(SetBool, contract.SRV_ENABLE)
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


def measure_realtime(scenario_name: str, duration: float, goal: float = 0.05,
                     single_process: bool = False, raw: Path | None = None) -> dict:
    """Start the suite in real time, command a move, measure the loop for ``duration`` s."""
    import rclpy

    from ..nodes._runtime import make_executor
    from .bench_recorder import cpu_seconds
    from .launcher import RunConfig, Suite
    from .scenario import load_scenario
    from std_srvs.srv import SetBool

    config = RunConfig(scenario=load_scenario(scenario_name), mode='realtime', record=False,
                       single_process=single_process)
    suite = Suite(config)
    period = _period(suite.params)
    result: dict = {'duration_s': duration, 'period_s': period, 'goal_m': goal,
                    'layout': 'one process' if single_process else 'separate processes',
                    'log_dir': str(suite.log_dir)}
    rclpy.init(args=['bench'])
    probe = executor = None
    try:
        suite.start()
        suite.wait_for_nodes(40.0)
        probe = _make_probe(config.namespace)
        executor = make_executor()
        executor.add_node(probe)
        ready = _spin_until(executor, lambda: bool(probe.meas) and bool(probe.valve)
                            and bool(probe.states) and probe.enable.service_is_ready()
                            and probe.command.get_subscription_count() > 0, 20.0)
        if not ready:
            raise RuntimeError(f'loop not flowing: {len(probe.meas)} measurements, '
                               f'{len(probe.valve)} valve commands, enable ready '
                               f'{probe.enable.service_is_ready()}\n{suite.log_tail()}')
        future = probe.enable.call_async(SetBool.Request(data=True))
        if not _spin_until(executor, future.done, 10.0):
            raise RuntimeError('enable service did not answer within 10 s')
        response = future.result()
        result['enable'] = {'success': bool(response.success), 'message': response.message}

        pids = {name: proc.pid for name, proc in suite.processes}
        cpu0 = {name: cpu_seconds(pid) for name, pid in pids.items()}
        start_ns = time.time_ns()
        start = time.monotonic()
        probe.command.publish(_goal(goal))
        dead: list[str] = []
        while time.monotonic() - start < duration and not dead:
            executor.spin_once(timeout_sec=0.05)
            dead = suite.check_alive()
        end_ns = time.time_ns()
        wall = time.monotonic() - start
        cpu1 = {name: cpu_seconds(pid) for name, pid in pids.items() if name not in dead}
        _spin_until(executor, lambda: False, GRACE)   # late valve commands of the window
        result['dead_processes'] = dead
        result['cpu_percent'] = {name: 100.0 * (cpu1[name] - cpu0[name]) / wall
                                 for name in cpu1}
        result.update(_realtime_figures(probe, start_ns, end_ns, period))
        if raw is not None:
            np.savez(raw, start_ns=start_ns, end_ns=end_ns,
                     meas=np.array(probe.meas, dtype=np.int64).reshape(-1, 2),
                     valve=np.array(sorted(probe.valve.items()), dtype=np.int64).reshape(-1, 2))
        result['final_position_m'] = probe.last_position
    except Exception as err:  # noqa: BLE001 - report it with the logs below
        result['error'] = str(err)
    finally:
        if executor is not None and probe is not None:
            executor.remove_node(probe)
            executor.shutdown()
            probe.destroy_node()
        suite.stop()
        rclpy.try_shutdown()
    result['exit_codes'] = {name: proc.returncode for name, proc in suite.processes}
    result['logs'] = scan_logs(suite.log_dir)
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


# --- report -------------------------------------------------------------------------------

def _fmt_logs(logs: dict) -> list[str]:
    lines = []
    for name, info in logs.items():
        lines.append(f'    {name}: {info["warn_error_lines"]} warn/error lines, '
                     f'{info["tracebacks"]} tracebacks')
        lines += [f'      {text[:150]}' for text in info['first']]
    return lines


def format_report(results: dict) -> str:
    lines = []
    lock = results.get('lockstep')
    if lock:
        first = next(iter(lock.values()))
        lines.append(f'lockstep, {results["scenario"]}: {first.get("sim_s", float("nan")):.1f} s '
                     f'simulated, period {first.get("period_s", 0.01) * 1e3:.0f} ms')
        lines.append(f'  {"layout":<20}{"wall s":>8}{"sim s/wall s":>14}{"steps/s":>9}'
                     f'   | /clock from {STEADY_FROM:g} s sim:{"sim s/wall s":>13}{"steps/s":>9}'
                     f'{"start-up s":>11}')
        for entry in lock.values():
            if 'error' in entry:
                lines.append(f'  {entry["layout"]:<20}FAILED: {entry["error"].splitlines()[0]}')
                continue
            ring = '  (no monitor)'
            if 'ring_sim_per_wall' in entry:
                ring = (f'{entry["ring_sim_per_wall"]:13.2f}{entry["ring_steps_per_s"]:9.0f}'
                        f'{entry["startup_s"]:11.2f}')
            lines.append(f'  {entry["layout"]:<20}{entry["wall_s"]:8.2f}'
                         f'{entry["sim_per_wall"]:14.2f}{entry["steps_per_s"]:9.0f}'
                         f'   | {"":21}{ring}')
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
    rt = results.get('realtime')
    if rt:
        lines.append(f'real time, {results["scenario"]}: {1 / rt["period_s"]:.0f} Hz, '
                     f'{rt["duration_s"]:.1f} s window from the move command, {rt["layout"]}')
        if 'error' in rt:
            lines.append(f'  FAILED: {rt["error"]}')
        else:
            lat, hop = rt['latency'], rt['hop_plant_to_probe']
            lines += [
                f'  enable                  {"ok" if rt["enable"]["success"] else "REFUSED"}: '
                f'{rt["enable"]["message"]}',
                f'  measurements            {rt["measurements"]} of {rt["expected_measurements"]} '
                f'expected ({rt["measurement_rate_hz"]:.1f} Hz)',
                f'  meas -> valve latency   median {lat["median_ms"]:.2f} ms, '
                f'p99 {lat["p99_ms"]:.2f} ms, max {lat["max_ms"]:.1f} ms; '
                f'later than one period {100 * rt["late_fraction"]:.2f} %',
                f'  plant -> probe hop      median {hop["median_ms"]:.2f} ms, '
                f'p99 {hop["p99_ms"]:.2f} ms, max {hop["max_ms"]:.1f} ms',
                f'  no valve command        {100 * rt["no_valve_command_fraction"]:.2f} % '
                f'({rt["no_valve_command"]} of {rt["measurements"]}, in '
                f'{rt["no_valve_command_runs"]} runs, longest '
                f'{rt["no_valve_command_longest_run"]});'
                f' commands without a received measurement {rt["valve_without_measurement"]},'
                f' repeats {rt["valve_repeats"]}',
                f'  missed periods          {rt["missed_periods"]} gaps > '
                f'{GAP_FACTOR * rt["period_s"] * 1e3:.0f} ms ({rt["missed_periods_lost_ticks"]} '
                f'ticks lost), worst gap {rt["worst_gap_ms"]:.1f} ms',
                '  lift_manager states     ' + ' -> '.join(
                    f'{s["state"]} ({s["t_s"]:+.2f} s)' for s in rt['states']),
            ]
            for s in rt['states']:
                if s['state'] in ('FAULT', 'ESTOP'):
                    lines.append(f'    {s["state"]}: {s["message"]}')
            pos = rt.get('final_position_m')
            if pos:
                lines.append(f'  final position          left {pos[0]:.4f} m, right '
                             f'{pos[1]:.4f} m (goal {rt["goal_m"]:.3f} m)')
            lines.append('  CPU (% of one core)     ' + ', '.join(
                f'{name} {value:.0f}' for name, value in rt['cpu_percent'].items()))
            if rt['dead_processes']:
                lines.append(f'  DIED during the window: {rt["dead_processes"]}')
        codes = rt.get('exit_codes', {})
        if any(code != 0 for code in codes.values()):
            lines.append(f'  exit codes after stop   {codes}')
        if rt.get('logs'):
            lines.append('  node logs with warnings/errors:')
            lines += _fmt_logs(rt['logs'])
        lines.append(f'  logs: {rt["log_dir"]}')
    return '\n'.join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='segment-lift bench', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--scenario', default='bench_loaded', help='scenario name or YAML path')
    parser.add_argument('--duration', type=float, default=20.0,
                        help='real-time measurement window after the move command (s)')
    parser.add_argument('--goal', type=float, default=0.05,
                        help='real-time move: goal position of both cylinders (m)')
    parser.add_argument('--skip-lockstep', action='store_true')
    parser.add_argument('--skip-realtime', action='store_true')
    parser.add_argument('--realtime-single-process', action='store_true',
                        help='real-time part with all nodes in one process')
    parser.add_argument('--no-clock-monitor', action='store_true',
                        help='lockstep: no /clock monitor (no first-/clock ring rate)')
    parser.add_argument('--json', type=Path, default=None, help='write the figures as JSON')
    parser.add_argument('--raw', type=Path, default=None,
                        help='real time: save (stamp, receive) ns of every measurement and '
                        'valve command as .npz (arrays meas, valve, start_ns, end_ns)')
    parser.add_argument('--domain-id', type=int, default=None,
                        help='ROS_DOMAIN_ID for this run (default: the environment\'s)')
    args = parser.parse_args(argv)
    if args.duration <= 0:
        parser.error('--duration must be > 0')
    if args.domain_id is not None:
        os.environ['ROS_DOMAIN_ID'] = str(args.domain_id)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    results: dict = {'scenario': args.scenario, 'domain_id': os.environ.get('ROS_DOMAIN_ID', '0'),
                     'cpus': os.cpu_count(), 'loadavg_before': list(os.getloadavg())}
    status = 0
    if not args.skip_lockstep:
        results['lockstep'] = {}
        for key, single in (('separate', False), ('single', True)):
            try:
                results['lockstep'][key] = measure_lockstep(args.scenario, single,
                                                            not args.no_clock_monitor)
            except Exception as err:  # noqa: BLE001 - report and go on with the next part
                results['lockstep'][key] = {'layout': 'one process' if single else
                                            'separate processes', 'error': str(err)}
                status = 1
    if not args.skip_realtime:
        try:
            results['realtime'] = measure_realtime(args.scenario, args.duration, args.goal,
                                                   args.realtime_single_process, args.raw)
        except Exception as err:  # noqa: BLE001
            results['realtime'] = {'error': str(err), 'period_s': 0.01,
                                   'duration_s': args.duration, 'layout': '', 'log_dir': ''}
            status = 1
    results['loadavg_after'] = list(os.getloadavg())
    print(format_report(results))
    print(f'load average before {results["loadavg_before"][0]:.2f}, after '
          f'{results["loadavg_after"][0]:.2f} ({results["cpus"]} CPUs)')
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(results, indent=2, default=str))
        print(f'figures written to {args.json}')
    return status
