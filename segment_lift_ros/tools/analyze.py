"""``segment-lift analyze``: metrics table, JSON and plots of bags (docs/design.md §6).

    segment-lift analyze BAG... [--json FILE] [--plots DIR] [--signal true|raw|filtered]
                         [--label NAME ...] [--namespace NS] [--band M] [--final-window S]
                         [--move-eps M/S] [--join auto|exact|previous]

Needs no ROS runtime: bags are read with ``rosbags`` (bagio/runs.py), metrics come from
core/metrics.py (their definitions are in its docstring and in the JSON), figures from
tools/plots.py. Every bag is read before anything is written, so a bad bag changes nothing.

Python API: :func:`analyze_bags` (paths in, list of per-run dicts out, SI units, NaN where a
metric is undefined; the JSON file writes NaN as null).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Sequence

import numpy as np

from segment_lift_ros.core import metrics as M
from segment_lift_ros import names
from segment_lift_ros.bagio import JOIN_MODES, SIGNAL_TOPICS, BagDataError, RunData, load_run


def analyze_run(run: RunData, *, band: float = M.DEFAULT_BAND,
                final_window: float = M.DEFAULT_FINAL_WINDOW,
                eps: float = M.DEFAULT_MOVE_EPS,
                rated: float = M.RATED_CURRENT) -> tuple[dict, list[M.MotionMetrics]]:
    """Metrics of one loaded run: (result dict, the MotionMetrics list)."""
    motions = M.run_metrics(run.t, run.r, run.r_dot, run.y, enabled=run.enabled, u=run.u,
                            band=band, final_window=final_window, eps=eps, rated=rated)
    valve = run.series.get(names.VALVE_COMMAND)
    if valve is not None and len(valve):
        sat = M.valve_saturation_time((valve.stamp_ns - valve.stamp_ns[0]) * 1e-9,
                                      valve.effort, rated).tolist()
        latency = M.latency_stats(valve.log_ns, valve.stamp_ns)
    else:
        sat, latency = [math.nan, math.nan], M.latency_stats(np.zeros(0), np.zeros(0))
    result = {
        'bag': str(run.path), 'label': run.label, 'scenario': run.scenario,
        'method': run.method, 'namespace': run.namespace, 'signal': run.signal,
        'join': run.join, 'samples': len(run), 'duration': run.duration, 't0_ns': run.t0_ns,
        'topics': dict(run.topics),
        # short entries only: the recorder also embeds whole params/scenario YAML files
        'custom_data': {k: v for k, v in run.custom_data.items() if len(v) <= 200},
        'motions': [{'index': i, **mo.to_dict()} for i, mo in enumerate(motions)],
        'summary': M.summarize(motions),
        'valve_saturation_time': sat,
        'command_latency': latency,
        'warnings': dict(run.warnings),
    }
    return result, motions


def analyze_bags(paths: Sequence[str | Path], *, labels: Sequence[str] | None = None,
                 signal: str | None = None, namespace: str | None = None,
                 band: float = M.DEFAULT_BAND, final_window: float = M.DEFAULT_FINAL_WINDOW,
                 eps: float = M.DEFAULT_MOVE_EPS, rated: float = M.RATED_CURRENT,
                 join: str = 'auto', plots_dir: str | Path | None = None,
                 json_path: str | Path | None = None) -> list[dict]:
    """Analyse bags; return one dict per bag (in order), SI units, NaN = undefined.

    Each dict: ``bag, label, scenario, method, namespace, signal, join, samples, duration,
    t0_ns, topics, custom_data (entries up to 200 characters), warnings``; ``motions``
    (list of dicts: ``index, t_start,
    t_stop, t_end, samples, r_start, r_end, settling_time, steady_state_error, peak_error,
    rms_error, final_error, valve_saturation_time`` ([left, right]) and ``sync_max,
    sync_rms, sync_rel_max, sync_rel_rms``); ``summary`` (worst case over motions,
    :func:`metrics.summarize`); run-level ``valve_saturation_time`` [L, R] and
    ``command_latency`` {median, p99, max, count}. With ``plots_dir``: ``plots`` (paths of
    this run's PNGs) and, for several bags, ``overlay_plots`` (same list in every dict).
    With ``json_path``: the document of :func:`json_document` is written there.
    Raises BagDataError (nothing written) if any bag cannot be analysed.
    """
    paths = list(paths)
    if not paths:
        raise BagDataError('no bag given')
    if labels is not None and len(labels) != len(paths):
        raise BagDataError(f'{len(labels)} labels for {len(paths)} bags')
    for name, value in (('band', band), ('final_window', final_window), ('eps', eps),
                        ('rated', rated)):
        if not (math.isfinite(value) and value > 0):
            raise BagDataError(f'{name} must be a positive number, got {value}')
    runs = [load_run(p, signal=signal, namespace=namespace,
                     label=None if labels is None else labels[i], join=join)
            for i, p in enumerate(paths)]
    results, all_motions = [], []
    for run in runs:
        result, motions = analyze_run(run, band=band, final_window=final_window, eps=eps,
                                      rated=rated)
        results.append(result)
        all_motions.append(motions)
    if plots_dir is not None:
        from segment_lift_ros.tools import plots
        stems = _unique_stems([plots.slug(r.label) for r in runs])
        for run, motions, stem, result in zip(runs, all_motions, stems, results):
            result['plots'] = [str(p) for p in plots.plot_run(run, motions, plots_dir, stem,
                                                              band=band, rated=rated)]
        if len(runs) > 1:
            overlay = [str(p) for p in plots.plot_overlay(runs, plots_dir, band=band)]
            for result in results:
                result['overlay_plots'] = overlay
    if json_path is not None:
        doc = json_document(results, band=band, final_window=final_window, eps=eps,
                            rated=rated)
        Path(json_path).parent.mkdir(parents=True, exist_ok=True)
        Path(json_path).write_text(json.dumps(doc, indent=2, allow_nan=False) + '\n')
    return results


def json_document(results: list[dict], **parameters: float) -> dict:
    """The JSON file's content: version, definitions, parameters, runs (NaN -> null)."""
    return jsonable({'metrics_version': M.METRICS_VERSION, 'units': 'SI (m, s, A, Pa)',
                      'definitions': M.DEFINITIONS, 'parameters': parameters,
                      'runs': results})


def jsonable(value):
    """Plain Python for JSON/YAML dumps: numpy scalars and arrays to numbers and lists,
    non-finite floats to None, keys other than str/int to str (int keys stay: json.dumps
    writes them as strings, YAML keeps them)."""
    if isinstance(value, dict):
        return {(k if isinstance(k, (str, int)) else str(k)): jsonable(v)
                for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    return value


def _unique_stems(stems: list[str]) -> list[str]:
    if len(set(stems)) == len(stems):
        return stems
    return [f'{i:02d}_{s}' for i, s in enumerate(stems)]


# --- table --------------------------------------------------------------------------------

_COLUMNS = (('run', 24), ('#', 3), ('t0 s', 7), ('e_ss L mm', 10), ('e_ss R mm', 10),
            ('sync max mm', 12), ('sync RMS mm', 12), ('settle L s', 11), ('settle R s', 11),
            ('final L mm', 11), ('final R mm', 11))


def _fmt(value, scale: float = 1.0, digits: int = 3) -> str:
    if value is None or not math.isfinite(value):
        return '-'
    return f'{value * scale:.{digits}f}'


def format_table(results: list[dict]) -> str:
    """One row per bag and motion: e_ss, sync max/RMS, settling and final error (mm, s)."""
    header = ' '.join(f'{name:>{w}}' if i else f'{name:<{w}}'
                      for i, (name, w) in enumerate(_COLUMNS))
    lines = [header, '-' * len(header)]
    for res in results:
        label = res['label'][:_COLUMNS[0][1]]
        if not res['motions']:
            lines.append(f'{label:<{_COLUMNS[0][1]}} (no motion: the reference never moves)')
            continue
        for mo in res['motions']:
            e_ss = mo['steady_state_error']
            cells = [label, str(mo['index']), _fmt(mo['t_start'], 1, 2),
                     _fmt(e_ss[0], 1e3), _fmt(e_ss[1], 1e3),
                     _fmt(mo['sync_max'], 1e3), _fmt(mo['sync_rms'], 1e3),
                     _fmt(mo['settling_time'][0], 1, 2), _fmt(mo['settling_time'][1], 1, 2),
                     _fmt(mo['final_error'][0], 1e3), _fmt(mo['final_error'][1], 1e3)]
            lines.append(' '.join(f'{c:>{w}}' if i else f'{c:<{w}}'
                                  for i, (c, (_, w)) in enumerate(zip(cells, _COLUMNS))))
    return '\n'.join(lines)


def format_run_notes(results: list[dict]) -> str:
    """Run-level lines: signal, saturation, latency, skipped messages."""
    lines = []
    for res in results:
        sat = res['valve_saturation_time']
        lat = res['command_latency']
        lines.append(f'{res["label"]}: signal={res["signal"]} join={res["join"]} '
                     f'samples={res["samples"]} duration={_fmt(res["duration"], 1, 2)} s '
                     f'valve saturated L/R={_fmt(sat[0], 1, 2)}/{_fmt(sat[1], 1, 2)} s '
                     f'latency median/p99={_fmt(lat["median"], 1e3)}/{_fmt(lat["p99"], 1e3)} ms')
        for reason, count in res['warnings'].items():
            lines.append(f'  skipped {count} message(s): {reason}')
    return '\n'.join(lines)


# --- command line -------------------------------------------------------------------------

def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='segment-lift analyze',
                                description='Metrics, JSON and plots from lift run bags.')
    p.add_argument('bags', nargs='+', metavar='BAG', help='rosbag2 bag directory')
    p.add_argument('--json', metavar='FILE', help='write the metrics as JSON (SI units)')
    p.add_argument('--plots', metavar='DIR', help='write PNG figures into DIR')
    p.add_argument('--signal', choices=tuple(SIGNAL_TOPICS),
                   help='displacement analysed: true (default when recorded), raw, filtered')
    p.add_argument('--label', nargs='+', metavar='NAME',
                   help='one label per bag (default: metadata scenario/method, else dir name)')
    p.add_argument('--namespace', help='node namespace (default: detected from the bag)')
    p.add_argument('--band', type=float, default=M.DEFAULT_BAND,
                   help='settling band |e| (m), default %(default)s')
    p.add_argument('--final-window', type=float, default=M.DEFAULT_FINAL_WINDOW,
                   help='final-error averaging window at the end of the hold (s), '
                        'default %(default)s')
    p.add_argument('--move-eps', type=float, default=M.DEFAULT_MOVE_EPS,
                   help='|r_dot| above which the reference moves (m/s), default %(default)s')
    p.add_argument('--rated', type=float, default=M.RATED_CURRENT,
                   help='rated valve current (A), default %(default)s')
    p.add_argument('--join', choices=JOIN_MODES, default='auto',
                   help='reference-to-displacement join: exact stamps, previous reference, '
                        'or auto (exact unless most stamps do not match)')
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        results = analyze_bags(args.bags, labels=args.label, signal=args.signal,
                               namespace=args.namespace, band=args.band,
                               final_window=args.final_window, eps=args.move_eps,
                               rated=args.rated, join=args.join, plots_dir=args.plots,
                               json_path=args.json)
    except BagDataError as err:
        print(f'segment-lift analyze: error: {err}', file=sys.stderr)
        return 1
    print(format_table(results))
    print()
    print(format_run_notes(results))
    if args.json:
        print(f'metrics written to {args.json}')
    if args.plots:
        count = len({p for r in results for p in r.get('plots', []) + r.get('overlay_plots', [])})
        print(f'{count} figure(s) written to {args.plots}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
