"""``segment-lift``: one command, one sub-command per tool.

Each sub-command lives in its own module with a ``main(argv) -> int``; this file only
dispatches, so ``segment-lift analyze --help`` costs no import of the launcher and back.
"""
from __future__ import annotations

import importlib
import sys

COMMANDS = {
    'demo': ('segment_lift_ros.tools.launcher', 'demo_main',
             'set up the suite, run a scenario in lockstep, record it, analyse the bag'),
    'up': ('segment_lift_ros.tools.launcher', 'up_main',
           'start every node as its own process (or --single-process) and keep them running'),
    'commission': ('segment_lift_ros.tools.commission', 'main',
                   'identify the plant of a running, holding suite and adopt the result'),
    'orchestrate': ('segment_lift_ros.tools.orchestrator', 'main',
                    'command a scenario to a running suite over the topics'),
    'replay': ('segment_lift_ros.tools.replay', 'main',
               'republish a bag with its original timing and /clock'),
    'analyze': ('segment_lift_ros.tools.analyze', 'main',
                'metrics table, JSON and plots from one or more bags'),
    'recover': ('segment_lift_ros.tools.recover', 'main',
                'rewrite a truncated MCAP bag (writer killed) and its metadata.yaml'),
    'identify': ('segment_lift_ros.tools.identify', 'main',
                 'offline pre-processing and model identification from a bag or CSV'),
    'tune': ('segment_lift_ros.tools.tune', 'main',
             'tune a method\'s gains on the nominal scenario (same cost and budget for all)'),
    'compare': ('segment_lift_ros.tools.compare', 'main',
                'every scenario x method in lockstep, recorded and analysed; report'),
    'sweep': ('segment_lift_ros.tools.sweep', 'main',
              'Monte Carlo robustness sweep in batch mode (no ROS)'),
    'batch': ('segment_lift_ros.tools.batch', 'main',
              'run a scenario in one process without ROS and print its metrics'),
    'bench': ('segment_lift_ros.tools.benchmark', 'main',
              'lockstep speed and real-time latency of the suite'),
    'bench-batch': ('segment_lift_ros.tools.bench_batch', 'main',
                    'speed of the batch loop (sim s per wall and CPU s, us per step, profile)'),
    'bench-dds-joins': ('segment_lift_ros.tools.bench_dds_joins', 'main',
                        'does a joining participant stall a 100 Hz publisher (per transport)'),
}


def usage() -> str:
    lines = ['usage: segment-lift <command> [options]', '', 'commands:']
    lines += [f'  {name:<12} {help_}' for name, (_, _, help_) in COMMANDS.items()]
    return '\n'.join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ('-h', '--help', 'help'):
        print(usage())
        return 0
    name, rest = argv[0], argv[1:]
    if name not in COMMANDS:
        print(f'segment-lift: unknown command {name!r}\n\n{usage()}', file=sys.stderr)
        return 2
    module_name, function, _ = COMMANDS[name]
    module = importlib.import_module(module_name)
    return int(getattr(module, function)(rest) or 0)


if __name__ == '__main__':
    sys.exit(main())
