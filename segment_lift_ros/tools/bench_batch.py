"""Benchmark of the batch loop (no ROS, one process): simulated seconds per wall second.

    python -m segment_lift_ros.tools.bench_batch [--scenario S ...] [--repeat N] [--seed N]
                                                 [--profile K] [--json]

Each scenario is run ``repeat`` times in this process with ``core.batch.BatchRun`` on the
params ``segment-lift batch`` uses (``tools.batch.node_params_of``); the first run also
pays for importing and loading the plant's compiled kernels (numba cache) and is reported
apart. The figures are wall time per run (best and median of the repeats), simulated
seconds per wall second of the best run and the time per control step (µs), and the same
from the process CPU time (best run). On a shared machine the best of several repeats is
the figure to compare (CPU time suffers less from the other processes); the median shows
the noise.

``--json`` prints each scenario's figures as one JSON line (what ``segment-lift bench``'s batch
part reads) instead of the table. ``--profile K`` adds a cProfile of one more run per
scenario: the K functions with the largest own time, in µs per control step (cProfile's
overhead inflates every entry alike, so the figures compare code paths, not absolute speed).
"""
from __future__ import annotations

import argparse
import cProfile
import io
import json
import pstats
import statistics
import sys
import time
from typing import Any

from segment_lift_ros.core.batch import BatchRun
from segment_lift_ros.tools.batch import node_params_of, resolve_scenario
from segment_lift_ros.tools.scenario import merge_overlays

DEFAULT_SCENARIOS = ('bench_loaded', 'heavy_full_stroke', 'slow_sensor')


def _runner(scenario: str, seed: int) -> BatchRun:
    sc = resolve_scenario(scenario)
    return BatchRun(node_params_of(sc, merge_overlays({'plant': {'seed': int(seed)}})),
                    sc.script, sc.duration)


def _timed_run(scenario: str, seed: int) -> tuple[float, float, float, int]:
    """(wall s, process CPU s, simulated s, steps) of one run (construction excluded)."""
    runner = _runner(scenario, seed)
    started, cpu = time.perf_counter(), time.process_time()
    arrays = runner.run()
    wall, cpu = time.perf_counter() - started, time.process_time() - cpu
    t = arrays['t']
    return wall, cpu, float(t[-1]) if len(t) else 0.0, len(t)


def measure(scenario: str, repeat: int = 5, seed: int = 7) -> dict[str, Any]:
    """Timings of ``repeat`` runs of ``scenario`` after a first one (reported apart)."""
    first, _, sim, steps = _timed_run(scenario, seed)
    runs = [_timed_run(scenario, seed) for _ in range(max(1, int(repeat)))]
    walls = [run[0] for run in runs]
    best, cpu = min(walls), min(run[1] for run in runs)
    return {'scenario': scenario, 'steps': steps, 'sim_time': sim, 'first_wall': first,
            'best_wall': best, 'median_wall': statistics.median(walls),
            'sim_per_wall': sim / best, 'median_sim_per_wall': sim / statistics.median(walls),
            'us_per_step': 1e6 * best / steps, 'sim_per_cpu': sim / cpu,
            'cpu_us_per_step': 1e6 * cpu / steps}


def profile(scenario: str, top: int = 20, seed: int = 7) -> str:
    """The ``top`` functions by own time of one run, in µs per control step."""
    runner = _runner(scenario, seed)
    profiler = cProfile.Profile()
    profiler.enable()
    arrays = runner.run()
    profiler.disable()
    steps = max(1, len(arrays['t']))
    stats = pstats.Stats(profiler, stream=io.StringIO())
    rows = sorted(stats.stats.items(), key=lambda item: item[1][2], reverse=True)
    total = sum(entry[2] for _, entry in stats.stats.items())
    lines = [f'  {"own µs/step":>11}  {"cum µs/step":>11}  {"calls/step":>10}  function',
             f'  {1e6 * total / steps:11.1f}  {"":>11}  {"":>10}  (total own time)']
    for (path, line, name), (_, calls, own, cum, _) in rows[:top]:
        where = path.split('segment_lift_ros/')[-1].split('site-packages/')[-1]
        lines.append(f'  {1e6 * own / steps:11.1f}  {1e6 * cum / steps:11.1f}  '
                     f'{calls / steps:10.2f}  {where}:{line}({name})')
    return '\n'.join(lines)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='bench_batch', description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--scenario', nargs='+', default=list(DEFAULT_SCENARIOS),
                   help='scenario names or YAML paths')
    p.add_argument('--repeat', type=int, default=5, help='timed runs per scenario')
    p.add_argument('--seed', type=int, default=7, help='plant/sensor seed')
    p.add_argument('--profile', type=int, default=0, metavar='K',
                   help='also profile one run: the K largest own times per step')
    p.add_argument('--json', action='store_true',
                   help='print each scenario\'s figures as one JSON line instead of the table')
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.json:
        for scenario in args.scenario:
            print(json.dumps({**measure(scenario, args.repeat, args.seed), 'repeat': args.repeat}),
                  flush=True)
        return 0
    print(f'{"scenario":<20} {"steps":>6} {"sim s":>6} {"first s":>8} {"best s":>7} '
          f'{"median s":>8} {"sim/wall":>8} {"(median)":>8} {"µs/step":>8} {"sim/cpu":>8} '
          f'{"cpu µs/step":>11}')
    for scenario in args.scenario:
        r = measure(scenario, args.repeat, args.seed)
        print(f'{r["scenario"]:<20} {r["steps"]:6d} {r["sim_time"]:6.1f} {r["first_wall"]:8.2f} '
              f'{r["best_wall"]:7.2f} {r["median_wall"]:8.2f} {r["sim_per_wall"]:8.1f} '
              f'{r["median_sim_per_wall"]:8.1f} {r["us_per_step"]:8.0f} {r["sim_per_cpu"]:8.1f} '
              f'{r["cpu_us_per_step"]:11.0f}', flush=True)
    for scenario in args.scenario if args.profile else ():
        print(f'\nprofile of {scenario} (µs per control step, under cProfile):')
        print(profile(scenario, args.profile, args.seed))
    return 0


if __name__ == '__main__':
    sys.exit(main())
