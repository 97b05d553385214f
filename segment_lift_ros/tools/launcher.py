"""The suite launcher: every node as its own process (or all in one), a scenario, a bag.

    segment-lift demo [--scenario bench_loaded] [--single-process] [--no-record] [--seed N]
    segment-lift up   [--scenario bench_loaded] [--mode lockstep|realtime] [--single-process]

``demo`` starts the suite in lockstep with the scenario's configuration, records the run
to ``bags/<date>_<scenario>/`` (recorder node), lets the example orchestrator command the
scenario over the topics, stops every process cleanly when the script ends, and analyses
the bag (metrics table, JSON, plots). ``up`` starts the suite and keeps it running until
Ctrl-C (command it with ``segment-lift orchestrate`` or any orchestrator).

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

import yaml

from .. import contract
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


# What the recorder must have subscribed before a lockstep run is released.
RECORDED_LOOP_TOPICS = (contract.PLANT_DISPLACEMENT, 'plant/true_displacement',
                        contract.PLANT_PRESSURES, contract.FILTERED_DISPLACEMENT,
                        contract.REFERENCE, contract.VALVE_COMMAND, 'left/control_effort',
                        'right/control_effort', contract.STATE, contract.STATUS,
                        contract.IN_POSITION, contract.COMMAND)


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


class Suite:
    """Starts and stops the node processes of one run."""

    def __init__(self, config: RunConfig) -> None:
        self.config = config
        self.processes: list[tuple[str, subprocess.Popen]] = []
        # time.monotonic() when run() saw every node up / the script end (benchmark hook).
        self.nodes_up_at: float | None = None
        self.script_done_at: float | None = None
        overrides = dict(config.overrides)
        plant = dict(overrides.get('plant', {}))
        plant['mode'] = config.mode
        plant.setdefault('start_paused', config.mode == 'lockstep')
        plant.setdefault('start_subscribers', 2 if config.record else 1)
        if config.record and config.mode == 'lockstep':
            plant.setdefault('pace_topic', 'recorder/progress')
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
            config.bag_dir = Path('bags') / f'{stamp}_{config.scenario.name}_{self.method}'

    def _ros_args(self, extra: list[str], sim: bool) -> list[str]:
        args = ['--ros-args', '-r', f'__ns:={self.config.namespace}', '--params-file',
                str(self.params_path)] + extra
        if sim:
            args += ['-p', 'use_sim_time:=true']
        return args

    def _spawn(self, name: str, argv: list[str]) -> None:
        log = open(self.log_dir / f'{name}.log', 'w')
        env = dict(os.environ, PYTHONUNBUFFERED='1')
        proc = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, env=env,
                                start_new_session=True)
        self.processes.append((name, proc))

    def start(self) -> None:
        sim = self.config.mode == 'lockstep'
        nodes = list(LOOP_NODES)
        if self.config.with_identifier or self.config.scenario.extra.get('identifier'):
            nodes.append(('identifier', 'identifier', []))
        if self.config.record:
            self._start_recorder(sim)
        if self.config.single_process:
            names = ','.join(n for n, _, _ in nodes)
            self._spawn('suite', [sys.executable, '-m', 'segment_lift_ros.tools.single_process',
                                  '--nodes', names] + self._ros_args([], False)
                        + (['-p', 'use_sim_time:=true'] if sim else []))
        else:
            for name, module, extra in nodes:
                node_sim = sim and name != 'plant'
                self._spawn(name, [sys.executable, '-m', f'segment_lift_ros.nodes.{module}']
                            + self._ros_args(extra, node_sim))

    def _start_recorder(self, sim: bool) -> None:
        bag = Path(self.config.bag_dir)
        bag.parent.mkdir(parents=True, exist_ok=True)
        extra = ['-p', f'output_dir:={bag.resolve()}', '-p', f'scenario:={self.config.scenario.name}',
                 '-p', f"params_files:=['{self.params_path}']",
                 '-p', f"custom_data:=['method={self.method}','mode={self.config.mode}']"]
        if self.config.scenario.path:      # an in-memory scenario has no file to embed
            extra += ['-p', f'scenario_file:={self.config.scenario.path}']
        self._spawn('recorder', [sys.executable, '-m', 'segment_lift_ros.nodes.recorder']
                    + self._ros_args(extra, sim))

    def check_alive(self) -> list[str]:
        return [name for name, proc in self.processes if proc.poll() is not None]

    def wait_for_nodes(self, timeout: float = 30.0) -> None:
        """Block until every node is visible in the ROS graph (or raise with the logs' tail)."""
        import rclpy
        expected = {n for n, _, _ in LOOP_NODES}
        if self.config.record:
            expected.add('recorder')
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

    def log_tail(self, lines: int = 15) -> str:
        out = []
        for path in sorted(self.log_dir.glob('*.log')):
            text = path.read_text(errors='replace').splitlines()[-lines:]
            out.append(f'--- {path.name}\n' + '\n'.join(text))
        return '\n'.join(out)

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
    parser.add_argument('--single-process', action='store_true',
                        help='run all nodes in one process on one EventsExecutor')
    parser.add_argument('--no-record', action='store_true', help='do not record a bag')
    parser.add_argument('--bag', type=Path, default=None, help='bag directory to create')
    parser.add_argument('--seed', type=int, default=None)
    parser.add_argument('--method', default=None, choices=['pid', 'smc', 'proposed', 'proposed_dz'])
    parser.add_argument('--identifier', action='store_true', help='also start the identifier')
    return parser


def _config(args, mode: str) -> RunConfig:
    overrides = {}
    if args.method:
        from .scenario import method_overlay
        overrides = method_overlay(args.method)
    return RunConfig(scenario=load_scenario(args.scenario), namespace=args.namespace, mode=mode,
                     single_process=args.single_process, record=not args.no_record,
                     bag_dir=args.bag, seed=args.seed, overrides=overrides,
                     with_identifier=args.identifier)


def run(config: RunConfig, ready_timeout: float = 40.0):
    """Start the suite, run the scenario's script in lockstep, stop; return (suite, orchestrator)."""
    import rclpy
    from .orchestrator import run_scenario
    suite = Suite(config)
    rclpy.init(args=['launcher'])
    try:
        suite.start()
        suite.wait_for_nodes(ready_timeout)
        suite.nodes_up_at = time.monotonic()
        orchestrator = run_scenario(config.scenario, config.namespace, sim_time=True,
                                    stop_check=lambda: bool(suite.check_alive()))
        suite.script_done_at = time.monotonic()
        dead = suite.check_alive()
        if dead:
            raise RuntimeError(f'node processes died: {dead}\n{suite.log_tail()}')
        orchestrator.destroy_node()
    finally:
        suite.stop()
        rclpy.try_shutdown()
    return suite, orchestrator


def demo_main(argv: list[str]) -> int:
    args = _parser('segment-lift demo').parse_args(argv)
    config = _config(args, 'lockstep')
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
    args = parser.parse_args(argv)
    import rclpy
    config = _config(args, args.mode)
    suite = Suite(config)
    rclpy.init(args=['launcher'])
    try:
        suite.start()
        suite.wait_for_nodes()
        print(f'suite up in {config.namespace} ({config.mode}); logs in {suite.log_dir}'
              + (f'; recording to {config.bag_dir}' if config.record else '') + '; Ctrl-C stops')
        while not suite.check_alive():
            time.sleep(0.2)
        print(f'a node exited: {suite.check_alive()}\n{suite.log_tail()}')
        return 1
    except KeyboardInterrupt:
        return 0
    finally:
        suite.stop()
        rclpy.try_shutdown()
