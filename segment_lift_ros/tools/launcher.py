"""The suite launcher: every node as its own process (or all in one), a scenario, a bag.

    segment-lift demo [--scenario bench_loaded] [--single-process] [--no-record] [--seed N]
    segment-lift up   [--scenario bench_loaded] [--mode lockstep|realtime] [--composed]
                      [--host all|cabinet|station] [--rt SPEC|off] [--identifier]
                      [--script-pace] [--dds-transport loopback-udp|environment]

``demo`` starts the suite in lockstep with the scenario's configuration, records the run
to ``bags/<date>_<scenario>/`` (recorder node), lets the example orchestrator command the
scenario over the topics, stops every process cleanly when the script ends, and analyses
the bag (metrics table, JSON, plots). ``up`` starts the suite and keeps it running until
Ctrl-C (command it with ``segment-lift orchestrate`` or any orchestrator; with
``--script-pace`` the lockstep plant holds on that orchestrator's lease, so its script is
never late, and waits for it before step 0).

``--composed`` (= ``--single-process``): the loop nodes as separate nodes in one process,
handing messages over in-process (``tools.single_process``). ``--host`` splits the suite
over two computers: ``cabinet`` runs the loop (plant or machine driver, filter, lift
manager, both controllers, synchroniser; records only with ``--record``), ``station`` the
recorder, ``link_watch`` and with ``--identifier`` the identifier (the orchestrator
commands from there too); ``all`` (default) is both on one computer.

Real time: every loop process gets the real-time set-up ``--rt`` (``SEGMENT_LIFT_RT``,
``nodes._realtime``; default ``LOOP_RT``: SCHED_FIFO above ordinary work, frozen gc), the
station processes ``STATION_RT`` (FIFO below the loop), and the plant's process hosts the
``loop_timing`` monitor (``tools.loop_timing``). Lockstep runs without it unless ``--rt``;
so does a :class:`Suite` built in Python (tests) unless ``RunConfig.realtime`` asks.

``up`` degrades instead of dying: a recorder, identifier or link watch that exits is
restarted (at most ``--restarts`` times; the recorder into a new bag ``<bag>-2``, ...,
and in lockstep the plant stops pacing itself on the dead recorder first), a loop process
that exits is reported with its log tail while everything else keeps running (the lift
manager faults on the missing loop output and holds); the suite stops on Ctrl-C.

DDS: under ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` every process started here (and this
one) talks Fast DDS over UDP on 127.0.0.1 only, without the shared-memory transport whose
port health check can block a writer for 333 ms (``tools.dds_transport``;
``--dds-transport environment`` keeps the environment's transports).

Each node is started exactly as a user would with ``ros2 run``:
``<exe> --ros-args -r __ns:=/lift [-r __node:=smc_left] --params-file <run params>
[-p use_sim_time:=true]``, with ``python -m segment_lift_ros.nodes.<exe>`` standing in for
the installed executable so a source checkout works too.
"""
from __future__ import annotations

import argparse
import datetime as dt
import os
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import yaml

from .. import contract, names
from ..nodes._realtime import start_ordinary
from . import dds_transport
from .scenario import Scenario, load_scenario, node_params, run_params

# (node name, module, extra ros args)
LOOP_NODES = (
    ('plant', 'plant', []),
    ('displacement_filter', 'displacement_filter', []),
    ('lift_manager', 'lift_manager', []),
    ('smc_left', 'smc_controller', ['-r', '__node:=smc_left', '-p', 'side:=left']),
    ('smc_right', 'smc_controller', ['-r', '__node:=smc_right', '-p', 'side:=right']),
    ('synchroniser', 'synchroniser', []),
)


STATION_NODES = ('recorder', 'identifier', 'link_watch')
RESTARTABLE = STATION_NODES          # what `up` restarts; a loop process is only reported
LOOP_RT = 'priority=80,gc=freeze'    # real-time set-up of every loop process (real time)
STATION_RT = 'priority=40,gc=freeze'  # recorder, identifier, link watch: FIFO below the loop
PACE_RELEASED = 10000                # plant pace_lag (steps) once an observer is given up
# In real time the composed process hands messages over in-process; its DDS writes only
# serve other processes (recorder, orchestrator, another host), so they are sent from Fast
# DDS's own thread, off the loop's path (measured: p99 at the plant 2.1-2.9 -> 1.6-1.9 ms with
# the recorder on another host). Between separate processes every write is a hop of the loop,
# and in lockstep the bag must hold every step: there the default synchronous write is kept.
COMPOSED_ENV = {'RMW_FASTRTPS_PUBLICATION_MODE': 'ASYNCHRONOUS'}
# In real time every loop process's spin loop polls (``nodes._realtime``, ``poll``): a loop
# that sleeps out most of its period runs its next step on a cold CPU. Measured 2026-12-24
# (2-core VM, 20-30 s windows, recorder on): composed with a 200 µs poll, 6 runs against 7,
# median 1.8 -> 1.4 ms, p99 2.6 -> 2.2 ms, for a few % of a core; separate processes with a
# 1 ms poll, 2 runs against 2, median 4.1 -> 3.5 ms, p99 6.3 -> 5.2 ms, for no more CPU (a
# 200 µs poll there took 38 % of a core more: six processes wake). ``--rt`` with its own
# ``poll`` or ``lead`` (``=0``: none) overrides that one. The composed process also
# busy-waits the last 300 µs before the plant's slot and runs the step itself (``lead``,
# chosen on bench_loaded): the timer's wake-up
# took 175 µs median, p99 about 300 µs. Measured 2026-12-24 (20 s windows, recorder on):
# holding, 2 runs against 2, slot -> valve command median 1.39-1.42 -> 1.20-1.22 ms, p99
# 1.93-1.96 -> 1.57-1.60 ms; moving (bench, bench_loaded), p99 1.97-2.28 -> 1.83-1.85 ms,
# for 5-8 % of a core; 2-minute windows, one each: median 1.88 -> 1.48, p99 2.40 -> 2.10,
# max 4.8 -> 3.4 ms. Checked on heavy_full_stroke (not used to choose), 4 runs against 4:
# median 1.57-1.79 -> 1.15-1.38, p99 1.92-2.39 -> 1.65-1.89 ms; max 2.8-4.1 against
# 3.1-13.9 ms (one step 13 ms late in one run, the machine's witness then below 1 ms: not
# explained). The separate plant with it, 2 runs against 2: p99 5.44-6.08 against
# 5.79-6.21 ms, within the layout's noise, so that layout keeps its timer.
COMPOSED_POLL = 'poll=200,lead=300'
SEPARATE_POLL = 'poll=1000'


def with_poll(spec: str, composed: bool) -> str:
    """A real-time loop process's set-up: ``spec`` plus each of the layout's ``poll`` and
    ``lead`` that ``spec`` does not set itself (none when ``spec`` is off)."""
    from ..nodes import _realtime
    try:
        if not _realtime.parse(spec).active:
            return spec                 # off ('', 'off', '0')
    except ValueError:
        return spec                     # the process reports the bad spec
    given = {item.partition('=')[0].strip() for item in spec.split(',')}
    extra = [item for item in (COMPOSED_POLL if composed else SEPARATE_POLL).split(',')
             if item.partition('=')[0] not in given]
    return ','.join([spec, *extra])


@dataclass
class RunConfig:
    scenario: Scenario
    namespace: str = contract.DEFAULT_NAMESPACE
    mode: str = 'lockstep'
    single_process: bool = False
    record: bool = True
    bag_dir: Path | None = None
    seed: int | None = None
    overrides: dict = field(default_factory=dict)
    log_dir: Path | None = None
    with_identifier: bool = False
    host: str = 'all'                  # 'all' | 'cabinet' (the loop) | 'station'
    realtime: str | None = None        # SEGMENT_LIFT_RT of the loop processes; None/'' = off
                                       # (`up --mode realtime` and `bench` pass LOOP_RT)
    intra_process: bool = True         # composed: hand messages over in-process
    lockstep_handover: bool = True     # ... in lockstep too
    loop_timing: bool | None = None    # the loop_timing monitor (default: in real time)
    restarts: int = 3                  # up: restarts of a station process
    dds: str = dds_transport.LOOPBACK_UDP   # the children's DDS transport (tools.dds_transport)

    @property
    def loop_rt(self) -> str:
        text = (self.realtime or '').strip()
        return '' if text.lower() in ('', 'off', 'none') else text

    @property
    def started_rt(self) -> str:
        """The loop processes' real-time set-up as started: in real time with the layout's
        poll (``with_poll``)."""
        return self.loop_rt if self.mode == 'lockstep' else with_poll(self.loop_rt,
                                                                      self.single_process)

    @property
    def has_loop(self) -> bool:
        return self.host in ('all', 'cabinet')

    @property
    def has_station(self) -> bool:
        return self.host in ('all', 'station')

    @property
    def timing_monitor(self) -> bool:
        wanted = self.mode == 'realtime' if self.loop_timing is None else self.loop_timing
        return wanted and self.mode == 'realtime' and self.has_loop


class Suite:
    """Starts, watches and stops the node processes of one run.

    ``script_paced`` (lockstep): the plant also paces itself on the example orchestrator's
    lease (``orchestrator/progress``), so a script step is never late however fast the loop
    runs; :func:`run` sets it, as it runs that orchestrator. Without it (``up``, a Suite
    commanded by a test) the plant runs as soon as it is released."""

    def __init__(self, config: RunConfig, script_paced: bool = False) -> None:
        if config.host not in ('all', 'cabinet', 'station'):
            raise ValueError(f"host must be all, cabinet or station, got {config.host!r}")
        self.config = config
        self.processes: list[tuple[str, subprocess.Popen]] = []
        # time.monotonic() when run() saw every node up / the script end (benchmark hook).
        self.nodes_up_at: float | None = None
        self.script_done_at: float | None = None
        self.cpu_at: dict[str, dict[str, float]] = {}   # 'up'/'done': cpu_seconds() then
        self.restarts: dict[str, int] = {}
        self.bags: list[Path] = []               # every bag the recorder(s) were given
        self.events: list[str] = []              # what supervise() saw and did
        self._argv: dict[str, tuple[list[str], dict[str, str]]] = {}
        self._handled: set[int] = set()          # pids whose exit supervise() has handled
        overrides = dict(config.overrides)
        plant = dict(overrides.get('plant', {}))
        plant['mode'] = config.mode
        plant.setdefault('start_paused', config.mode == 'lockstep')
        plant.setdefault('start_subscribers', 2 if config.record else 1)
        if config.record and config.mode == 'lockstep':
            plant.setdefault('pace_topic', names.RECORDER_PROGRESS)
        if config.mode == 'lockstep' and self.runs_identifier:
            # without it a fast loop left the identifier seconds of sim time behind
            plant.setdefault('extra_pace_topics', [names.IDENTIFIER_PROGRESS])
        if script_paced and config.mode == 'lockstep':
            plant.setdefault('script_pace_topic', names.ORCHESTRATOR_PROGRESS)
        if config.seed is not None:
            plant['seed'] = int(config.seed)
        if config.mode == 'realtime':
            plant['end_time'] = 0.0
            # on the wall clock the orchestrator enables the lift; nothing enables itself
            overrides['lift_manager'] = {**overrides.get('lift_manager', {}),
                                         'enable_on_start': False}
        overrides['plant'] = plant
        self.params = run_params(config.scenario, overrides)
        self.workdir = Path(tempfile.mkdtemp(prefix='segment_lift_'))
        self.params_path = self.workdir / 'run_params.yaml'
        self.params_path.write_text(yaml.safe_dump(self.params, sort_keys=False))
        self.log_dir = config.log_dir or self.workdir
        self.method = str(node_params(self.params, 'synchroniser').get('method', 'proposed_dz'))
        if config.record and config.bag_dir is None:
            stamp = dt.datetime.now().strftime('%Y%m%d-%H%M%S')
            where = '' if config.host == 'all' else f'_{config.host}'
            config.bag_dir = Path('bags') / f'{stamp}_{config.scenario.name}_{self.method}{where}'

    # --- starting -------------------------------------------------------------------------

    def _ros_args(self, extra: list[str], sim: bool) -> list[str]:
        args = ['--ros-args', '-r', f'__ns:={self.config.namespace}', '--params-file',
                str(self.params_path)] + extra
        if sim:
            args += ['-p', 'use_sim_time:=true']
        return args

    def _spawn(self, name: str, argv: list[str], rt: str = '',
               env_extra: dict[str, str] | None = None) -> None:
        env = dds_transport.apply(dict(os.environ, PYTHONUNBUFFERED='1'), self.config.dds)
        for key, value in (env_extra or {}).items():
            env.setdefault(key, value)
        env.pop('SEGMENT_LIFT_RT', None)
        if rt:
            env['SEGMENT_LIFT_RT'] = rt
            # no idle BLAS worker threads beside a real-time loop (its arrays are 2 x 2)
            env.setdefault('OPENBLAS_NUM_THREADS', '1')
        self._argv[name] = (argv, env)
        restarts = self.restarts.get(name, 0)
        log = open(self.log_dir / (f'{name}.log' if not restarts else f'{name}.{restarts}.log'),
                   'w')
        proc = start_ordinary(            # the node sets its own real time (SEGMENT_LIFT_RT)
            lambda: subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, env=env,
                                     start_new_session=True))
        self.processes = [(n, p) for n, p in self.processes if n != name] + [(name, proc)]

    @property
    def loop_names(self) -> list[str]:
        """The loop node names this suite runs (``loop_timing`` with them in real time)."""
        if not self.config.has_loop:
            return []
        names = [n for n, _, _ in LOOP_NODES]
        return names + (['loop_timing'] if self.config.timing_monitor else [])

    @property
    def station_names(self) -> list[str]:
        config, names = self.config, []
        if config.record:
            names.append('recorder')
        if self.runs_identifier:
            names.append('identifier')
        if config.host == 'station':
            names.append('link_watch')
        return names

    @property
    def runs_identifier(self) -> bool:
        return bool(self.config.with_identifier or self.config.scenario.extra.get('identifier'))

    @property
    def station_rt(self) -> str:
        return STATION_RT if self.config.loop_rt else ''

    def start(self) -> None:
        config = self.config
        sim = config.mode == 'lockstep'
        if 'recorder' in self.station_names:
            self._start_recorder(sim)
        if config.has_loop and config.single_process:
            names = ','.join(self.loop_names)
            self._spawn('suite', [sys.executable, '-m', 'segment_lift_ros.tools.single_process',
                                  '--nodes', names]
                        + ([] if config.intra_process and (not sim or config.lockstep_handover)
                           else ['--no-intra-process'])
                        + self._ros_args([], False) + (['-p', 'use_sim_time:=true'] if sim else []),
                        config.started_rt,
                        {} if sim else COMPOSED_ENV)
        elif config.has_loop:
            for name, module, extra in LOOP_NODES:
                node_sim = sim and name != 'plant'
                if name == 'plant' and config.timing_monitor:
                    # the monitor hears the valve command where the plant does
                    argv = [sys.executable, '-m', 'segment_lift_ros.tools.single_process',
                            '--nodes', 'plant,loop_timing']
                else:
                    argv = [sys.executable, '-m', f'segment_lift_ros.nodes.{module}']
                self._spawn(name, argv + self._ros_args(extra, node_sim), config.started_rt)
        for name in self.station_names:
            if name == 'identifier':
                self._spawn(name, [sys.executable, '-m', 'segment_lift_ros.nodes.identifier']
                            + self._ros_args([], sim), self.station_rt)
            elif name == 'link_watch':
                self._spawn(name, [sys.executable, '-m', 'segment_lift_ros.tools.link_watch']
                            + self._ros_args([], False), self.station_rt)

    def _start_recorder(self, sim: bool, bag: Path | None = None) -> None:
        bag = Path(bag or self.config.bag_dir)
        bag.parent.mkdir(parents=True, exist_ok=True)
        self.bags.append(bag)
        extra = ['-p', f'output_dir:={bag.resolve()}', '-p', f'scenario:={self.config.scenario.name}',
                 '-p', f"params_files:=['{self.params_path}']",
                 '-p', f"custom_data:=['method={self.method}','mode={self.config.mode}',"
                 f"'host={self.config.host}']"]
        if self.config.scenario.path:      # an in-memory scenario has no file to embed
            extra += ['-p', f'scenario_file:={self.config.scenario.path}']
        self._spawn('recorder', [sys.executable, '-m', 'segment_lift_ros.nodes.recorder']
                    + self._ros_args(extra, sim), self.station_rt)

    # --- watching -------------------------------------------------------------------------

    def pid(self, name: str) -> int | None:
        return next((proc.pid for n, proc in self.processes if n == name), None)

    def cpu_seconds(self) -> dict[str, float]:
        """User + system CPU time (s) of each running process so far (``/proc/<pid>/stat``)."""
        out = {}
        for name, proc in self.processes:
            try:
                with open(f'/proc/{proc.pid}/stat', encoding='ascii') as stream:
                    fields = stream.read().rsplit(')', 1)[1].split()
            except OSError:
                continue
            out[name] = (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')
        return out

    def check_alive(self) -> list[str]:
        return [name for name, proc in self.processes if proc.poll() is not None]

    def expected_nodes(self) -> set[str]:
        """Node names this suite puts in the graph."""
        return set(self.loop_names) | set(self.station_names)

    def wait_for_nodes(self, timeout: float = 30.0) -> None:
        """Block until every node is visible in the ROS graph (or raise with the logs' tail)."""
        import rclpy
        expected = self.expected_nodes()
        probe = rclpy.create_node('launcher_probe')
        try:
            deadline = time.monotonic() + timeout
            while True:
                seen = {name for name, ns in probe.get_node_names_and_namespaces()
                        if ns == self.config.namespace}
                if expected <= seen:
                    return
                dead = self.check_alive()
                if dead or time.monotonic() > deadline:
                    raise RuntimeError(f'nodes not up: {sorted(expected - seen)}; exited: {dead}\n'
                                       + self.log_tail())
                time.sleep(0.1)
        finally:
            probe.destroy_node()

    def log_tail(self, lines: int = 15, names: list[str] | None = None) -> str:
        out = []
        for path in sorted(self.log_dir.glob('*.log')):
            if names is not None and path.name.split('.')[0] not in names:
                continue
            text = path.read_text(errors='replace').splitlines()[-lines:]
            out.append(f'--- {path.name}\n' + '\n'.join(text))
        return '\n'.join(out)

    def supervise_once(self, report: Callable[[str], None] = print) -> list[str]:
        """Handle every process that exited since the last call: restart a station process
        (bounded), report a loop process. Returns the messages it reported."""
        said = []
        for name, proc in list(self.processes):
            if proc.poll() is None or proc.pid in self._handled:
                continue
            self._handled.add(proc.pid)
            code = proc.returncode
            if name in RESTARTABLE and self.restarts.get(name, 0) < self.config.restarts:
                said.append(self._restart(name, code))
            elif name in RESTARTABLE:
                note = ('; ' + self._release_pace()) if self._paces_on(name) else ''
                said.append(f'{name} exited (code {code}) and was restarted '
                            f'{self.restarts.get(name, 0)} times already: not restarted; '
                            f'the loop keeps running without it{note}')
            else:
                what = ('the composed loop process' if name == 'suite'
                        else f'loop node {name}')
                said.append(f'{what} exited (code {code}): the loop is broken there; the lift '
                            'manager faults on the missing loop output and holds; every other '
                            'process keeps running (Ctrl-C stops the suite)\n'
                            + self.log_tail(8, [name]))
        for text in said:
            self.events.append(text)
            report(f'[{time.strftime("%H:%M:%S")}] {text}')
        return said

    def _restart(self, name: str, code: int | None) -> str:
        self.restarts[name] = self.restarts.get(name, 0) + 1
        count = self.restarts[name]
        if name != 'recorder':
            argv, env = self._argv[name]
            self._spawn(name, argv, env.get('SEGMENT_LIFT_RT', ''))
            return (f'{name} exited (code {code}): restarted ({count}/{self.config.restarts}) '
                    f'as pid {self.pid(name)}')
        # a lockstep plant waits for the new recorder: its first ('ready') message
        # acknowledges the step the plant stands at (contract §6.1)
        note = '; the plant waits for it' if self._paces_on(name) else ''
        base = Path(self.config.bag_dir)
        bag = base.with_name(f'{base.name}-{count + 1}')
        self._start_recorder(self.config.mode == 'lockstep', bag)
        return (f'recorder exited (code {code}): restarted ({count}/{self.config.restarts}) '
                f'as pid {self.pid(name)} into a new bag {bag}{note}')

    def _paces_on(self, name: str) -> bool:
        """Whether the lockstep plant of this suite waits for station process ``name``."""
        config = self.config
        if config.mode != 'lockstep' or not config.has_loop:
            return False
        return (name == 'recorder' and config.record) or (name == 'identifier'
                                                          and self.runs_identifier)

    def _release_pace(self) -> str:
        """Lockstep: the plant waits for its pace observers' acknowledgements; with one of
        them given up it would wait for ever, so let it run ahead (pace_lag to its maximum,
        for every observer: the plant takes one lag)."""
        import rclpy
        from rclpy.parameter import Parameter
        from rclpy.parameter_client import AsyncParameterClient
        if not rclpy.ok():
            return 'plant pacing left as it is (no ROS context in the launcher)'
        node = rclpy.create_node('launcher_pace')
        try:
            client = AsyncParameterClient(node, f'{self.config.namespace.rstrip("/")}/plant')
            if not client.wait_for_services(10.0):
                return 'plant parameter service not reachable: pacing left as it is'
            future = client.set_parameters([Parameter('pace_lag', value=PACE_RELEASED)])
            rclpy.spin_until_future_complete(node, future, timeout_sec=10.0)
            if not future.done() or future.result() is None:
                return 'plant did not answer the pace_lag change'
            refused = [r.reason for r in future.result().results if not r.successful]
            return (f'plant refused the pace_lag change: {refused}' if refused else
                    f'plant no longer waits for its observers (pace_lag {PACE_RELEASED})')
        finally:
            node.destroy_node()

    def supervise(self, poll: float = 0.2, report: Callable[[str], None] = print,
                  should_stop: Callable[[], bool] = lambda: False) -> int:
        """Keep the suite up until ``should_stop()`` or every process has exited (1)."""
        while not should_stop():
            self.supervise_once(report)
            if all(proc.poll() is not None for _, proc in self.processes):
                report('every process of the suite has exited')
                return 1
            time.sleep(poll)
        return 0

    # --- stopping -------------------------------------------------------------------------

    def stop(self, timeout: float = 10.0) -> None:
        """Stop the loop processes first and the recorder only once they have exited, so the
        last messages in flight still reach the bag; SIGKILL whatever does not stop in time."""
        loop = [(n, p) for n, p in self.processes if n != 'recorder']
        recorder = [(n, p) for n, p in self.processes if n == 'recorder']
        deadline = time.monotonic() + timeout
        for group in (loop, recorder):
            for _, proc in group:
                if proc.poll() is None:
                    try:
                        os.killpg(proc.pid, signal.SIGINT)
                    except ProcessLookupError:
                        pass
            for _, proc in group:
                try:
                    proc.wait(timeout=max(0.1, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    os.killpg(proc.pid, signal.SIGKILL)
                    proc.wait()


def _parser(prog: str) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=prog, description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--scenario', default='bench_loaded', help='scenario name or YAML path')
    parser.add_argument('--namespace', default=contract.DEFAULT_NAMESPACE)
    parser.add_argument('--single-process', '--composed', dest='single_process',
                        action='store_true',
                        help='the loop nodes as separate nodes in one process (composed)')
    parser.add_argument('--no-intra-process', action='store_true',
                        help='composed: every hop through DDS (no in-process hand-over)')
    parser.add_argument('--no-record', action='store_true', help='do not record a bag')
    parser.add_argument('--record', action='store_true',
                        help='record although the host is the cabinet')
    parser.add_argument('--bag', type=Path, default=None, help='bag directory to create')
    parser.add_argument('--seed', type=int, default=None)
    parser.add_argument('--method', default=None, choices=['pid', 'smc', 'proposed', 'proposed_dz'])
    parser.add_argument('--identifier', action='store_true', help='also start the identifier')
    parser.add_argument('--rt', default=None, metavar='SPEC',
                        help='real-time set-up of the loop processes (SEGMENT_LIFT_RT, e.g. '
                        f"'{LOOP_RT}', 'priority=80,cpus=1,mlock=1'; 'off'); default "
                        f"'{LOOP_RT}' in real time, off in lockstep")
    add_dds_argument(parser)
    return parser


def add_dds_argument(parser: argparse.ArgumentParser) -> None:
    """``--dds-transport`` (``tools.dds_transport``) of a tool that starts the suite."""
    parser.add_argument('--dds-transport', default=dds_transport.LOOPBACK_UDP,
                        choices=dds_transport.CHOICES,
                        help='under ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST: loopback-udp = '
                        'Fast DDS over UDP on 127.0.0.1 only (no shared memory: its port '
                        'health check can block a writer 333 ms), environment = as configured '
                        '(default %(default)s)')


def _config(args, mode: str) -> RunConfig:
    overrides = {}
    if args.method:
        from .scenario import method_overlay
        overrides = method_overlay(args.method)
    host = getattr(args, 'host', 'all')
    realtime = args.rt if args.rt is not None else (LOOP_RT if mode == 'realtime' else '')
    record = not args.no_record and (host != 'cabinet' or args.record or args.bag is not None)
    return RunConfig(scenario=load_scenario(args.scenario), namespace=args.namespace, mode=mode,
                     single_process=args.single_process, record=record,
                     bag_dir=args.bag, seed=args.seed, overrides=overrides,
                     with_identifier=args.identifier, host=host, realtime=realtime,
                     intra_process=not args.no_intra_process,
                     restarts=getattr(args, 'restarts', 3), dds=args.dds_transport)


def run(config: RunConfig, ready_timeout: float = 40.0):
    """Start the suite, run the scenario's script in lockstep, stop; return (suite, orchestrator)."""
    import rclpy
    from .orchestrator import run_scenario
    suite = Suite(config, script_paced=True)
    restore = _orchestrator_priority(config)
    rclpy.init(args=['launcher'])
    try:
        suite.start()
        suite.wait_for_nodes(ready_timeout)
        suite.nodes_up_at = time.monotonic()
        suite.cpu_at = {'up': suite.cpu_seconds()}
        orchestrator = run_scenario(config.scenario, config.namespace, sim_time=True,
                                    stop_check=lambda: bool(suite.check_alive()),
                                    period=float(node_params(suite.params, 'plant')['period']))
        suite.script_done_at = time.monotonic()
        suite.cpu_at['done'] = suite.cpu_seconds()
        dead = suite.check_alive()
        if dead:
            raise RuntimeError(f'node processes died: {dead}\n{suite.log_tail()}')
        orchestrator.destroy_node()
    finally:
        suite.stop()
        rclpy.try_shutdown()
        restore()
    return suite, orchestrator


def _orchestrator_priority(config: RunConfig) -> Callable[[], None]:
    """With a real-time loop, the orchestrator (this thread and the DDS threads its context
    starts) runs FIFO just below it, so a busy machine cannot make it miss script steps the
    loop runs through; returns the undo for this thread."""
    from ..nodes import _realtime
    options = _realtime.parse(config.loop_rt)
    if not options.priority:
        return lambda: None
    return _realtime.apply_undoable(
        _realtime.RealtimeOptions(priority=max(1, options.priority - 10)))


def demo_main(argv: list[str]) -> int:
    args = _parser('segment-lift demo').parse_args(argv)
    config = _config(args, 'lockstep')
    dds_transport.apply(os.environ, config.dds)     # the orchestrator here, like the nodes
    started = time.monotonic()
    suite, orchestrator = run(config)
    wall = time.monotonic() - started
    print(f'scenario {config.scenario.name}: {config.scenario.duration:.1f} s simulated in '
          f'{wall:.1f} s wall ({"one process" if config.single_process else "separate processes"}, '
          f'method {suite.method})')
    for line in orchestrator.log:
        print('  ' + line)
    if orchestrator.refusals:
        print('refused commands:', *orchestrator.refusals, sep='\n  ')
    if not config.record:
        return 0
    print(f'bag: {config.bag_dir}')
    from .analyze import main as analyze_main
    report = Path(config.bag_dir).with_name(Path(config.bag_dir).name + '_report')
    return analyze_main([str(config.bag_dir), '--json', str(report / 'metrics.json'),
                         '--plots', str(report)])


def up_main(argv: list[str]) -> int:
    parser = _parser('segment-lift up')
    parser.add_argument('--mode', default='lockstep', choices=['lockstep', 'realtime'])
    parser.add_argument('--host', default='all', choices=['all', 'cabinet', 'station'],
                        help='cabinet: the loop; station: recorder, link watch (identifier); '
                        'all: both (one computer)')
    parser.add_argument('--restarts', type=int, default=3,
                        help='restarts of a recorder/identifier/link watch that exits')
    parser.add_argument('--script-pace', action='store_true',
                        help=f'lockstep: the plant holds on {names.ORCHESTRATOR_PROGRESS} '
                        '(segment-lift orchestrate publishes it), so the script is never late')
    args = parser.parse_args(argv)
    import rclpy
    config = _config(args, args.mode)
    if config.host == 'station' and config.mode == 'lockstep':
        parser.error('--host station runs beside a cabinet on the wall clock: use --mode realtime')
    dds_transport.apply(os.environ, config.dds)     # this process's orchestrator side too
    suite = Suite(config, script_paced=args.script_pace)
    stop = {'flag': False}

    def on_signal(*_):
        stop['flag'] = True

    for sig in (signal.SIGINT, signal.SIGTERM):   # also when started with SIGINT ignored
        signal.signal(sig, on_signal)
    rclpy.init(args=['launcher'])
    try:
        suite.start()
        suite.wait_for_nodes()
        parts = ', '.join(f'{n} {proc.pid}' for n, proc in suite.processes)
        print(f'suite up in {config.namespace} ({config.mode}, host {config.host}: {parts}); '
              f'logs in {suite.log_dir}; {dds_transport.describe(os.environ)}'
              + (f'; recording to {config.bag_dir}' if config.record else '')
              + (f'; loop real-time set-up {config.started_rt}'
                 if config.loop_rt and config.has_loop else '') + '; Ctrl-C stops', flush=True)
        return suite.supervise(report=lambda text: print(text, flush=True),
                               should_stop=lambda: stop['flag'])
    except KeyboardInterrupt:
        return 0
    finally:
        suite.stop()
        rclpy.try_shutdown()
