"""``segment-lift batch``: one scenario run in one process without ROS, and its metrics.

    segment-lift batch --scenario S [--method M] [--seed N] [--short F] [--json FILE]
                       [--config-dir DIR]

The run is ``core.batch.simulate`` on the params a lockstep ROS run of the same scenario,
method and seed would use (shipped params ∘ scenario ∘ method overlay ∘ overrides ∘ seed),
so its numbers are those of the bag such a run records. The metrics are computed by the
analysis tool's own code (``tools.analyze.analyze_run``, definitions in core/metrics.py) on
a :class:`~segment_lift_ros.bagio.RunData` built from the batch arrays, with the same
choices as ``segment-lift analyze`` on a bag: ``y`` = ground truth (``y_true``, the bag's
``plant/true_displacement``), ``r``/``ṙ`` the reference, motions segmented on ``ṙ``, samples
without a reference count as disabled.

Python API:

* :func:`batch_metrics` ``(scenario, method=None, overrides=None, seed=None) -> dict`` —
  the analysis result of one run (``motions``, ``summary`` … as ``analyze_bags``) plus
  ``sim_time``, ``wall_time``, ``sim_per_wall``, ``seed``, ``refusals``;
* :func:`batch_run` — the same run returning ``(RunData, info)`` for plots;
* :func:`shorten` — a time-scaled copy of a scenario for quick tests.
"""
from __future__ import annotations

import argparse
import copy
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from segment_lift_ros.core import metrics as M
from segment_lift_ros.core.batch import BatchRun
from segment_lift_ros.bagio import RunData
from segment_lift_ros.tools.scenario import (Scenario, load_scenario, merge_overlays,
                                             method_overlay, run_params)

__all__ = ['batch_metrics', 'batch_run', 'node_params_of', 'resolve_scenario', 'shorten',
           'run_data_from_arrays', 'main']


def resolve_scenario(scenario: Scenario | str, short: float | None = None) -> Scenario:
    """A scenario object, name or YAML path, time-scaled by ``short`` (:func:`shorten`) if set."""
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(str(scenario))
    return shorten(sc, short) if short else sc


def node_params_of(scenario: Scenario, overrides: dict | None = None) -> dict[str, dict]:
    """``run_params`` turned into ``core.batch`` input: node name -> ros__parameters."""
    content = run_params(scenario, overrides)
    return {key[4:]: value['ros__parameters'] for key, value in content.items()}


def shorten(scenario: Scenario | str, factor: float) -> Scenario:
    """A copy of ``scenario`` with time and travel scaled by ``factor`` (0 < factor ≤ 1).

    The lead-in up to the first move (time ``t0``) is kept as it is; every later script time
    and the duration become ``t0 + factor·(t − t0)``; each move's target is pulled toward the
    plant's initial position by the same factor (at the configured speed a move then takes
    ``factor`` of its time, so the hold after it shrinks alike). Explicit ``time_from_start``
    values scale too. Plant, disturbance and controller parameters are unchanged, and so are
    the metric definitions. ``path`` is None (the result is not that file's scenario).
    """
    base = resolve_scenario(scenario)
    if not (0.0 < factor <= 1.0):
        raise ValueError(f'shorten factor must lie in (0, 1], got {factor}')
    if factor == 1.0:
        return base
    plant = (base.params.get('plant') or {})
    start = np.asarray(plant.get('initial_position', (0.0, 0.0)), dtype=float)

    def target(positions):
        return [float(s + factor * (float(p) - s)) for s, p in zip(start, positions)]

    moves = [float(step['at']) for step in base.script if step.get('action') == 'move']
    t0 = min(moves) if moves else 0.0

    def when(t: float) -> float:
        return round(t if t <= t0 else t0 + factor * (t - t0), 6)

    script = []
    for step in base.script:
        step = copy.deepcopy(step)
        step['at'] = when(float(step['at']))
        if step.get('action') == 'move':
            if 'positions' in step:
                step['positions'] = target(step['positions'])
            if 'time_from_start' in step:
                step['time_from_start'] = float(step['time_from_start']) * factor
            for point in step.get('points') or []:
                point['positions'] = target(point['positions'])
                if 'time_from_start' in point:
                    point['time_from_start'] = float(point['time_from_start']) * factor
        script.append(step)
    return Scenario(name=base.name, description=f'{base.description} (shortened x{factor:g})',
                    duration=when(base.duration), params=copy.deepcopy(base.params),
                    script=script, path=None, extra={**base.extra, 'shortened': factor})


def run_data_from_arrays(arrays: dict[str, np.ndarray], *, label: str,
                         scenario: str | None, method: str | None) -> RunData:
    """A RunData (as read from a bag, signal 'true') from ``core.batch`` arrays."""
    t = np.asarray(arrays['t'], dtype=float)
    r = np.asarray(arrays['r'], dtype=float).reshape(len(t), 2)
    enabled = np.all(np.isfinite(r), axis=1)
    y_true = np.asarray(arrays['y_true'], dtype=float).reshape(len(t), 2)
    stamp_ns = np.round(t * 1e9).astype(np.int64)
    return RunData(path=Path(f'<batch:{label}>'), label=label, namespace='', custom_data={},
                   scenario=scenario, method=method, topics={}, signal='true', join='exact',
                   t0_ns=int(stamp_ns[0]) if len(stamp_ns) else 0, stamp_ns=stamp_ns,
                   t=t - (t[0] if len(t) else 0.0), enabled=enabled, r=r,
                   r_dot=np.asarray(arrays['dr'], dtype=float).reshape(len(t), 2),
                   r_ddot=np.full((len(t), 2), np.nan), y=y_true,
                   y_raw=np.asarray(arrays['y_meas'], dtype=float).reshape(len(t), 2),
                   y_true=y_true,
                   y_filtered=np.asarray(arrays['y_filt'], dtype=float).reshape(len(t), 2),
                   v_filtered=np.asarray(arrays['v_filt'], dtype=float).reshape(len(t), 2),
                   u=np.asarray(arrays['u'], dtype=float).reshape(len(t), 2),
                   p_cap=np.asarray(arrays['p_cap'], dtype=float).reshape(len(t), 2),
                   p_rod=np.asarray(arrays['p_rod'], dtype=float).reshape(len(t), 2))


def batch_run(scenario: Scenario | str, method: str | None = None,
              overrides: dict | None = None, seed: int | None = None, *,
              config_dir: str | Path | None = None, label: str | None = None,
              pinned: dict[str, Any] | None = None) -> tuple[RunData, dict[str, Any]]:
    """Run one scenario in batch mode; return (RunData, info).

    Params: shipped ∘ scenario ∘ ``method_overlay(method, config_dir)`` (if a method is
    given) ∘ ``overrides`` ∘ ``{plant: {seed}}`` (if a seed is given). ``info``: scenario,
    method, seed, sim_time (s), wall_time (s), sim_per_wall, refusals, faults (the FAULT
    reasons), commissioned (duration s and travel m of each finished commissioning).
    ``pinned``: controller parameters a commissioning overlay does not override
    (``core.batch.BatchRun``).
    """
    sc = resolve_scenario(scenario)
    layers = [method_overlay(method, config_dir) if method else None, overrides]
    if seed is not None:
        layers.append({'plant': {'seed': int(seed)}})
    params = node_params_of(sc, merge_overlays(*layers))
    used_method = str(params.get('synchroniser', {}).get('method', 'proposed_dz'))
    used_seed = int(params.get('plant', {}).get('seed', 0))
    started = time.perf_counter()
    runner = BatchRun(params, sc.script, sc.duration, pinned=pinned,
                      identify=bool(sc.extra.get('identifier')))    # as the launcher starts it
    arrays = runner.run()
    wall = time.perf_counter() - started
    sim = float(arrays['t'][-1]) if len(arrays['t']) else 0.0
    run = run_data_from_arrays(arrays, label=label or f'{sc.name} / {used_method}',
                               scenario=sc.name, method=used_method)
    info = {'scenario': sc.name, 'method': used_method, 'seed': used_seed, 'sim_time': sim,
            'wall_time': wall, 'sim_per_wall': sim / wall if wall > 0 else math.inf,
            'refusals': list(runner.refusals),
            'faults': [event.reason for event in runner.faults],
            'commissioned': [{'duration': outcome.duration,
                              'travel': [float(v) for v in outcome.travel]}
                             for outcome in runner.commissioning]}
    return run, info


def batch_metrics(scenario: Scenario | str, method: str | None = None,
                  overrides: dict | None = None, seed: int | None = None, *,
                  config_dir: str | Path | None = None,
                  band: float = M.DEFAULT_BAND, final_window: float = M.DEFAULT_FINAL_WINDOW,
                  eps: float = M.DEFAULT_MOVE_EPS, keep_run: bool = False,
                  pinned: dict[str, Any] | None = None) -> dict[str, Any]:
    """docs/design.md §6 metrics of one batch run, computed as ``segment-lift analyze`` does.

    Returns the dict of ``analyze.analyze_run`` (``motions``, ``summary`` worst case over
    motions, ``valve_saturation_time`` …; SI units, NaN = undefined) with the keys of
    :func:`batch_run`'s info added (and the RunData as ``run`` with ``keep_run``).
    """
    from segment_lift_ros.tools.analyze import analyze_run
    run, info = batch_run(scenario, method, overrides, seed, config_dir=config_dir,
                          pinned=pinned)
    result, motions = analyze_run(run, band=band, final_window=final_window, eps=eps)
    result['bag'] = None
    result['valve_saturation_time'] = (
        M.summarize(motions)['valve_saturation_time'] if motions
        else M.valve_saturation_time(run.t, run.u).tolist())
    result.update(info)
    if keep_run:
        result['run'] = run
    return result


# --- command line -------------------------------------------------------------------------

def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='segment-lift batch', description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--scenario', default='bench_loaded', help='scenario name or YAML path')
    p.add_argument('--method', default=None,
                   choices=['pid', 'smc', 'proposed', 'proposed_dz'],
                   help='control method with its tuned gains (default: the params file as is)')
    p.add_argument('--seed', type=int, default=None, help='plant/sensor seed')
    p.add_argument('--short', type=float, default=None, metavar='F',
                   help='shorten the scenario: times and travel x F (0 < F <= 1)')
    p.add_argument('--config-dir', type=Path, default=None,
                   help='directory holding tuned/<method>.yaml (default: the shipped config)')
    p.add_argument('--json', type=Path, default=None, metavar='FILE',
                   help='write the metrics as JSON')
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from segment_lift_ros.tools.analyze import jsonable, format_table
    try:
        scenario = resolve_scenario(args.scenario, args.short)
        result = batch_metrics(scenario, args.method, seed=args.seed, config_dir=args.config_dir)
    except (FileNotFoundError, ValueError) as err:
        print(f'segment-lift batch: error: {err}', file=sys.stderr)
        return 1
    print(format_table([result]))
    print(f'\n{result["scenario"]} / {result["method"]} (seed {result["seed"]}): '
          f'{result["sim_time"]:.2f} s simulated in {result["wall_time"]:.2f} s wall = '
          f'{result["sim_per_wall"]:.1f} sim s per wall s')
    if result['refusals']:
        print('refused commands:', *result['refusals'], sep='\n  ')
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(jsonable(result), indent=2, allow_nan=False) + '\n')
        print(f'metrics written to {args.json}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
