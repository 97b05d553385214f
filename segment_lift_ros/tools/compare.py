"""``segment-lift compare``: every scenario × method, recorded, analysed, reported.

    segment-lift compare [--scenarios S ...] [--methods M ...] [--out reports/compare]
                         [--short [F]] [--batch] [--seed N] [--single-process]
                         [--config-dir DIR] [--jobs 2] [--reanalyse]

Default (lockstep): each scenario × method runs through ``launcher.run`` (every node its own
process, or ``--single-process``) with ``scenario.method_overlay(method)`` (the tuned gains
of ``config/tuned/<method>.yaml``) merged into the overrides, recorded to
``OUT/bags/<scenario>_<method>/``; the bags of a scenario are analysed with
``analyze.analyze_bags``. ``--batch`` runs ``core.batch`` in one process instead (no ROS,
bit-identical numbers for the same seed) and analyses the arrays with the same code
(``tools.batch.batch_metrics``). ``--short F`` time-scales every scenario by F (default
0.25: script times, duration and travel; ``tools.batch.shorten``) for tests — the metric
definitions stay the same, but the targets are meant for the full scenarios.

Writes ``OUT/report.md`` (per scenario: the project's figures next to the paper's
(docs/design.md §6), the baseline-to-proposed synchronisation ratios, and each proposed_dz
target met / not met with the figure reached), ``OUT/report.json`` (the same plus every run's
full analysis) and ``OUT/plots/<scenario>_tracking.png`` / ``_sync.png`` (methods overlaid,
like the paper's Figures 8/9, 12–17, 18–21).

Python API: :func:`run_compare` (runs + report, returns the JSON document),
:func:`build_report` (results -> document), :func:`render_markdown`, :data:`PAPER`,
:data:`TARGETS`.
"""
from __future__ import annotations

import argparse
import datetime as dt
import json
import math
import shutil
import sys
import time
from pathlib import Path
from typing import Any, Sequence

import yaml

from segment_lift_ros.core import metrics as M
from segment_lift_ros.core.evaluation import DIVERGED_ERROR, DIVERGED_SYNC, worst_case
from segment_lift_ros.core.methods import METHODS
from segment_lift_ros.tools.batch import resolve_scenario

SCENARIOS = ('paper_sim', 'bench_unloaded', 'bench_loaded', 'compound_unloaded',
             'compound_loaded', 'slow_sensor', 'heavy_full_stroke')
DEFAULT_SHORT = 0.25
BASELINES = ('pid', 'smc')
PROPOSED = ('proposed', 'proposed_dz')

# docs/design.md §6 (the paper's figures; mm and s). Paper method per project method: the paper's
# "proposed" is compared with both project variants (proposed_dz adds the dead-zone
# compensation the paper did not have).
PAPER: dict[str, dict[str, Any]] = {
    'paper_sim': {'source': 'paper simulation, Fig. 8-9', 'methods': {
        'pid': {'e_ss': (38.7, 32.2), 'sync': 6.46, 'settling': 18.0},
        'smc': {'e_ss': (24.7, 18.7), 'sync': 5.99, 'settling': 9.0},
        'proposed': {'e_ss': (1.0, 1.48), 'sync': 0.49, 'settling': 7.0}}},
    'bench_unloaded': {'source': 'paper bench unloaded, Fig. 12-14', 'methods': {
        'pid': {'e_ss': (5.05, 11.67), 'sync': 6.62},
        'smc': {'e_ss': (9.1, 18.68), 'sync': 9.58},
        'proposed': {'e_ss': (1.96, 3.59), 'sync': 1.63}}},
    'bench_loaded': {'source': 'paper bench 3.3 t, Fig. 15-17', 'methods': {
        'pid': {'e_ss': (2.5, 8.68), 'sync': 6.18, 'settling': 26.0},
        'smc': {'e_ss': (7.89, 13.67), 'sync': 5.78, 'settling': 21.0},
        'proposed': {'e_ss': (0.23, 1.66), 'sync': 2.0, 'settling': 19.0}}},
    'compound_unloaded': {'source': 'paper bench compound unloaded, Fig. 18', 'methods': {
        'proposed': {'e_ss': (0.517, 0.452), 'sync': 0.97}}},
    'compound_loaded': {'source': 'paper bench compound loaded, Fig. 19-21', 'methods': {
        'proposed': {'e_ss': (1.09, 0.629), 'sync': 1.72}}},
}
PAPER_METHOD = {'pid': 'pid', 'smc': 'smc', 'proposed': 'proposed', 'proposed_dz': 'proposed'}

# Issue targets for proposed_dz (lockstep, from bags): m, m, m, s.
_DEFAULT_TARGET = {'e_ss': 0.5e-3, 'sync': 0.5e-3, 'final': 0.1e-3, 'settling': 3.0}
TARGETS: dict[str, dict[str, float]] = {
    **{name: dict(_DEFAULT_TARGET) for name in ('paper_sim', 'bench_unloaded', 'bench_loaded',
                                                 'compound_unloaded', 'compound_loaded',
                                                 'heavy_full_stroke')},
    'slow_sensor': {'e_ss': 1.0e-3, 'sync': 1.0e-3, 'final': 0.3e-3, 'settling': 5.0},
}
TARGET_METHOD = 'proposed_dz'
_LIMITS = f'|e| > {DIVERGED_ERROR * 1e3:g} mm or sync > {DIVERGED_SYNC * 1e3:g} mm'


# --- running ------------------------------------------------------------------------------

def _batch_job(args: tuple) -> tuple:
    name, method, short, seed, config_dir, overlay = args
    from segment_lift_ros.tools.batch import batch_run
    run, info = batch_run(resolve_scenario(name, short), method, overlay, seed=seed,
                          config_dir=config_dir)
    return name, method, run, info


def _run_batch(pairs, short, seed, config_dir, jobs, log,
               overlays: dict[str, dict] | None = None) -> dict[tuple, dict]:
    from segment_lift_ros.tools.analyze import analyze_run
    jobs_args = [(s, m, short, seed, None if config_dir is None else str(config_dir),
                  (overlays or {}).get(s)) for s, m in pairs]
    if jobs > 1 and len(jobs_args) > 1:
        from segment_lift_ros.tools.tune import worker_pool
        with worker_pool(min(jobs, len(jobs_args))) as pool:
            outputs = list(pool.map(_batch_job, jobs_args))
    else:
        outputs = [_batch_job(a) for a in jobs_args]
    out = {}
    for name, method, run, info in outputs:
        result, _ = analyze_run(run)
        result.update(info, bag=None, mode='batch')
        out[(name, method)] = {'result': result, 'run': run}
        log(f'{name} / {method}: {info["sim_time"]:.1f} s simulated in {info["wall_time"]:.1f} s '
            f'wall ({info["sim_per_wall"]:.1f} sim s per wall s, batch)')
    return out


def _write_scenario(sc, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    data = {'name': sc.name, 'description': sc.description, 'duration': sc.duration,
            'params': sc.params, 'script': sc.script}
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _run_lockstep(pairs, short, seed, config_dir, out_dir: Path, single_process: bool,
                  log, reanalyse: bool = False,
                  overlays: dict[str, dict] | None = None) -> dict[tuple, dict]:
    from segment_lift_ros.tools.analyze import analyze_bags
    from segment_lift_ros.bagio import load_run
    from segment_lift_ros.tools.scenario import merge_overlays, method_overlay
    from segment_lift_ros.tools.launcher import RunConfig, run
    done: dict[tuple, dict] = {}
    for name, method in pairs:
        sc = resolve_scenario(name, short)
        if sc.path is None:     # shortened: the run's scenario file, recorded with the bag
            sc.path = _write_scenario(sc, out_dir / 'scenarios' / f'{name}.yaml')
        bag = out_dir / 'bags' / f'{name}_{method}'
        if reanalyse:
            if not (bag / 'metadata.yaml').is_file():
                raise FileNotFoundError(f'--reanalyse: no bag {bag}')
            done[(name, method)] = {'bag': bag, 'info': {
                'scenario': name, 'method': method, 'sim_time': sc.duration, 'wall_time': None,
                'sim_per_wall': None, 'refusals': [], 'mode': 'lockstep'}}
            continue
        if bag.exists():
            shutil.rmtree(bag)
        config = RunConfig(scenario=sc, bag_dir=bag, seed=seed, single_process=single_process,
                           overrides=merge_overlays(method_overlay(method, config_dir),
                                                    (overlays or {}).get(name)),
                           log_dir=None)
        started = time.monotonic()
        suite, orchestrator = run(config)
        wall = time.monotonic() - started
        steady = ((suite.script_done_at - suite.nodes_up_at)
                  if suite.script_done_at and suite.nodes_up_at else wall)
        info = {'scenario': name, 'method': method, 'sim_time': sc.duration, 'wall_time': wall,
                'sim_per_wall': sc.duration / steady if steady > 0 else math.inf,
                'refusals': list(orchestrator.refusals), 'mode': 'lockstep',
                'single_process': single_process}
        done[(name, method)] = {'info': info, 'bag': bag}
        log(f'{name} / {method}: {sc.duration:.1f} s simulated in {wall:.1f} s wall '
            f'({info["sim_per_wall"]:.1f} sim s per wall s once the nodes were up), bag {bag}')
    out = {}
    scenarios = list(dict.fromkeys(n for n, _ in pairs))
    for name in scenarios:
        keys = [k for k in pairs if k[0] == name]
        results = analyze_bags([str(done[k]['bag']) for k in keys],
                               labels=[f'{k[0]} / {k[1]}' for k in keys])
        for key, result in zip(keys, results):
            result.update(done[key]['info'])
            run_data = load_run(str(done[key]['bag']), label=f'{key[0]} / {key[1]}')
            out[key] = {'result': result, 'run': run_data}
    return out


# --- report -------------------------------------------------------------------------------

def _mm(value) -> float | None:
    return None if value is None or not math.isfinite(value) else 1e3 * float(value)


def fault_time(run) -> float | None:
    """Time (s) the reference was disabled after having been enabled (a FAULT of the lift
    manager, or of the lift supervisor in a batch run, or a disable during the run), or
    None."""
    import numpy as np
    enabled = np.asarray(run.enabled, dtype=bool)
    on = np.flatnonzero(enabled)
    if on.size == 0:
        return None
    off = np.flatnonzero(~enabled[on[0]:])
    return float(run.t[on[0] + off[0]]) if off.size else None


def _row(result: dict) -> dict[str, Any]:
    """A report row (mm, s) of one analysed run; ``diverged`` by core.evaluation."""
    s = result['summary']
    return {'fault_at': result.get('fault_at'), 'diverged': worst_case(result)['diverged'],
            'e_ss': [_mm(v) for v in s['steady_state_error']],
            'sync_max': _mm(s['sync_max']), 'sync_rms': _mm(s['sync_rms']),
            'final': [_mm(v) for v in s['final_error']],
            'settling': [None if not math.isfinite(v) else float(v) for v in s['settling_time']],
            'peak': [_mm(v) for v in s['peak_error']],
            'motions': s['motions'], 'unsettled': s['unsettled']}


def check_targets(row: dict, target: dict[str, float]) -> dict[str, dict[str, Any]]:
    """Each target of ``target`` (SI) against a row (mm, s): {name: {reached, limit, met}}."""
    def worst(values):
        return None if any(v is None for v in values) else max(values)

    checks = {
        'e_ss_left': (row['e_ss'][0], 1e3 * target['e_ss']),
        'e_ss_right': (row['e_ss'][1], 1e3 * target['e_ss']),
        'sync_max': (row['sync_max'], 1e3 * target['sync']),
        'final': (worst(row['final']), 1e3 * target['final']),
        'settling': (worst(row['settling']), target['settling']),
    }
    out = {k: {'reached': v, 'limit': limit, 'met': v is not None and v <= limit}
           for k, (v, limit) in checks.items()}
    # the motion must complete: no lift-manager FAULT, no divergence
    fault = row.get('fault_at')
    out['completed'] = {'reached': fault, 'limit': None,
                        'met': fault is None and not row.get('diverged', False)}
    return out


def _ratio(a, b) -> float | None:
    if a is None or b is None or b <= 0:
        return None
    return a / b


def build_report(results: dict[tuple, dict], *, mode: str, short: float | None,
                 seed: int | None, methods: Sequence[str], scenarios: Sequence[str],
                 plots: dict[str, list[str]] | None = None,
                 config_dir: str | Path | None = None) -> dict[str, Any]:
    """The report document from ``{(scenario, method): analysis result}``."""
    per_scenario = {name: _scenario_report(name, results, methods, (plots or {}).get(name, []))
                    for name in scenarios}
    return {
        'generated': dt.datetime.now().astimezone().isoformat(timespec='seconds'),
        'mode': mode, 'short': short, 'seed': seed,
        'methods': list(methods), 'scenarios': list(scenarios),
        'tuned': _tuned_files(methods, config_dir),
        'units': 'mm and s in rows/targets; SI in runs',
        'metrics_version': M.METRICS_VERSION, 'definitions': M.DEFINITIONS,
        'targets': {k: {'e_ss_mm': 1e3 * v['e_ss'], 'sync_mm': 1e3 * v['sync'],
                        'final_mm': 1e3 * v['final'], 'settling_s': v['settling']}
                    for k, v in TARGETS.items()},
        'target_method': TARGET_METHOD,
        'per_scenario': per_scenario,
        'runs': [results[(s, m)] for s in scenarios for m in methods if (s, m) in results],
    }


def _tuned_files(methods: Sequence[str], config_dir: str | Path | None) -> dict[str, dict]:
    """Per method: its ``tuned/<method>.yaml`` (file, best cost, budget, scenario, date)."""
    from segment_lift_ros.paths import config_dir as shipped
    tuned_dir = Path(config_dir) if config_dir is not None else shipped()
    tuned = {}
    for method in methods:
        path = tuned_dir / 'tuned' / f'{method}.yaml'
        if path.is_file():
            proc = (yaml.safe_load(path.read_text()) or {}).get('procedure') or {}
            tuned[method] = {'file': str(path), 'best_cost': proc.get('best_cost'),
                             'budget': proc.get('budget'), 'scenario': proc.get('scenario'),
                             'date': proc.get('date')}
        else:
            tuned[method] = {'file': None}
    return tuned


def _scenario_report(name: str, results: dict[tuple, dict], methods: Sequence[str],
                     plots: list[str]) -> dict[str, Any]:
    """One scenario's rows, paper figures, sync ratios, targets and run details."""
    rows = {m: _row(results[(name, m)]) for m in methods if (name, m) in results}
    paper = PAPER.get(name)
    ratios = {f'{base}/{prop}': _ratio(rows[base]['sync_max'], rows[prop]['sync_max'])
              for base in BASELINES for prop in PROPOSED if base in rows and prop in rows}
    paper_ratios = {}
    if paper:
        pm = paper['methods']
        paper_ratios = {f'{base}/proposed': pm[base]['sync'] / pm['proposed']['sync']
                        for base in BASELINES if base in pm and 'proposed' in pm}
    targets = None
    if name in TARGETS and TARGET_METHOD in rows:
        targets = check_targets(rows[TARGET_METHOD], TARGETS[name])
    return {
        'rows': rows,
        'winners': winners(rows),
        'paper': paper,
        'sync_ratios': ratios,
        'paper_sync_ratios': paper_ratios,
        'targets': targets,
        'targets_met': None if targets is None else all(t['met'] for t in targets.values()),
        'plots': plots,
        'runs': {m: {k: results[(name, m)].get(k) for k in
                     ('sim_time', 'wall_time', 'sim_per_wall', 'bag', 'refusals')}
                 for m in methods if (name, m) in results},
    }


def winners(rows: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per figure (sync max, the worse e_ss, the worse final error; mm): the method with the
    smallest among the runs that completed (no FAULT, no divergence), and the ratio
    runner-up / winner (None with fewer than two such runs)."""
    figures = {'sync_max': lambda r: r['sync_max'],
               'e_ss': lambda r: _worse(r['e_ss']), 'final': lambda r: _worse(r['final'])}
    out = {}
    for key, get in figures.items():
        ranked = sorted((get(row), method) for method, row in rows.items()
                        if _completed(row) == 'yes' and get(row) is not None)
        if not ranked:
            continue
        ratio = _ratio(ranked[1][0], ranked[0][0]) if len(ranked) > 1 else None
        out[key] = {'method': ranked[0][1], 'value': ranked[0][0], 'runner_up':
                    ranked[1][1] if len(ranked) > 1 else None, 'ratio': ratio}
    return out


def _worse(pair) -> float | None:
    values = [v for v in pair if v is not None]
    return max(values) if values else None


def _f(value, digits: int = 3) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return '—'
    return f'{value:.{digits}f}'


def _pair(values, digits=3) -> str:
    return ' / '.join(_f(v, digits) for v in values)


def _missed(name: str, check: dict, row: dict) -> str:
    if name == 'completed':
        return f'motion not completed: {_completed(row)}'
    if check['reached'] is None:
        return f'{name} not reached (undefined: never settled or no hold)'
    return f'{name} {_f(check["reached"])} > {check["limit"]:g}'


def _completed(row: dict) -> str:
    if row.get('fault_at') is not None:
        return f'FAULT at {row["fault_at"]:.2f} s (reference disabled)'
    if row.get('diverged'):
        return f'diverged ({_LIMITS})'
    return 'yes'


def render_markdown(doc: dict[str, Any]) -> str:
    """The Markdown report of a document from :func:`build_report`."""
    lines = _md_introduction(doc) + _md_targets(doc)
    for name, sc in doc['per_scenario'].items():
        lines += _md_scenario(name, sc, doc['target_method'])
    lines += _md_runs(doc['runs'])
    return '\n'.join(lines) + '\n'


def _md_introduction(doc: dict[str, Any]) -> list[str]:
    """Title, how the runs were made, the tuned gains and the metric definitions."""
    lines = [f'# segment-lift compare — {doc["mode"]}', '']
    how = ('lockstep ROS runs (launcher.run, one bag per run, analysed with analyze_bags)'
           if doc['mode'] == 'lockstep' else
           'batch runs (core.batch, no ROS; bit-identical to lockstep for the same seed), '
           'analysed with the analysis tool\'s code')
    seed = doc['seed'] if doc['seed'] is not None else 'of the params file'
    lines += [f'Generated {doc["generated"]}: {how}; seed {seed}.', '']
    if doc['short']:
        lines += [f'**Shortened runs** (times and travel × {doc["short"]:g}): the numbers are for '
                  'machinery checks, not for the targets, which are stated for the full '
                  'scenarios.', '']
    lines += ['Gains: `config/tuned/<method>.yaml`, all from `segment-lift tune` (same procedure, '
              'cost and budget on the nominal scenario):', '']
    for method, info in doc['tuned'].items():
        if info.get('file'):
            lines.append(f'- {method}: best cost J = {_f(info.get("best_cost"), 3)} '
                         f'(budget {info.get("budget")}, {info.get("scenario")}, '
                         f'{info.get("date")})')
        else:
            lines.append(f'- {method}: no tuned file — params-file defaults')
    lines += ['', 'Metrics (core/metrics.py, analysis of the ground-truth displacement): e_ss = '
              'max |e| from settling to the end of the movement (a cylinder that never '
              'settles within the 2 mm band during the movement has no e_ss: "—"); sync = '
              'max |y_L − y_R| over the motion; final = mean |e| over the last 0.5 s of the '
              'hold; settling = first time from the motion start after which |e| ≤ 2 mm. By '
              'these definitions e_ss cannot exceed 2 mm; the paper reads its figures off '
              'its plots, so its settling times are not the same measure. A run whose lift '
              f'manager FAULTs ({_LIMITS} interlocks; batch runs have the same lift '
              'supervisor) ends its motion there: its metrics cover the motion up to the '
              'fault only ("completed" column); a run beyond those limits without a FAULT '
              'shows as diverged.', '']
    return lines


def _md_targets(doc: dict[str, Any]) -> list[str]:
    """The table of the target method's targets, one row per scenario that has targets."""
    method = doc['target_method']
    lines = [f'## Targets of {method}', '',
             '| scenario | e_ss L mm | e_ss R mm | sync mm | final mm | settling s | completed '
             '| all met |',
             '|---|---|---|---|---|---|---|---|']

    def cell(c, digits=3):
        mark = 'met' if c['met'] else 'NOT met'
        return f'{_f(c["reached"], digits)} ({mark}, ≤ {c["limit"]:g})'

    for name, sc in doc['per_scenario'].items():
        t = sc['targets']
        if t is None:
            continue
        lines.append(f'| {name} | {cell(t["e_ss_left"])} | {cell(t["e_ss_right"])} | '
                     f'{cell(t["sync_max"])} | {cell(t["final"])} | {cell(t["settling"], 2)} | '
                     f'{_completed(sc["rows"][method])} | '
                     f'{"yes" if sc["targets_met"] else "**no**"} |')
    lines.append('')
    return lines


def _md_scenario(name: str, sc: dict[str, Any], target_method: str) -> list[str]:
    """One scenario's section: rows next to the paper's, ratios, targets, refusals, plots."""
    paper = sc['paper']
    source = paper['source'] if paper else 'no paper figure'
    lines = [f'## {name} — {source}', '']
    lines += ['| method | e_ss L / R mm | sync max mm | sync RMS mm | final L / R mm | '
              'settling L / R s | completed | paper e_ss L / R mm | paper sync mm | '
              'paper settling s |',
              '|---|---|---|---|---|---|---|---|---|---|']
    for method, row in sc['rows'].items():
        pm = (paper or {}).get('methods', {}).get(PAPER_METHOD[method]) if paper else None
        p_ess = _pair(pm['e_ss'], 2) if pm else '—'
        p_sync = _f(pm['sync'], 2) if pm else '—'
        p_set = _f(pm.get('settling'), 0) if pm else '—'
        lines.append(f'| {method} | {_pair(row["e_ss"])} | {_f(row["sync_max"])} | '
                     f'{_f(row["sync_rms"])} | {_pair(row["final"])} | '
                     f'{_pair(row["settling"], 2)} | {_completed(row)} | {p_ess} | {p_sync} | '
                     f'{p_set} |')
    lines.append('')
    if sc.get('winners'):
        lines.append('Best: ' + '; '.join(
            f'{key} {w["method"]} ({_f(w["value"])} mm'
            + (f', ×{_f(w["ratio"], 2)} better than {w["runner_up"]})' if w['ratio'] else ')')
            for key, w in sc['winners'].items()) + '.')
        lines.append('')
    lines += _md_sync_ratios(sc)
    if sc['targets'] is not None:
        missed = [_missed(k, c, sc['rows'][target_method])
                  for k, c in sc['targets'].items() if not c['met']]
        lines.append(f'Targets of {target_method}: '
                     + ('all met.' if not missed else 'not met — ' + '; '.join(missed) + '.'))
        lines.append('')
    for method, run in sc['runs'].items():
        if run.get('refusals'):
            lines.append(f'{method}: refused commands: {"; ".join(run["refusals"])}')
    for path in sc['plots']:
        rel = Path(path).name
        lines.append(f'![{name} {rel}](plots/{rel})')
    lines.append('')
    return lines


def _md_sync_ratios(sc: dict[str, Any]) -> list[str]:
    """The baseline / proposed sync ratios (a run that did not complete is flagged) and the
    paper's."""
    if not sc['sync_ratios']:
        return []

    def flag(key):
        incomplete = [m for m in key.split('/') if _completed(sc['rows'][m]) != 'yes']
        return f' (* {", ".join(incomplete)} did not complete)' if incomplete else ''

    parts = [f'{k} = {_f(v, 2)}{flag(k)}' for k, v in sc['sync_ratios'].items()]
    lines = ['Synchronisation error ratio baseline / proposed (sync max): '
             + ', '.join(parts) + '.']
    if sc['paper_sync_ratios']:
        lines.append('Paper: ' + ', '.join(f'{k} = {_f(v, 2)}'
                                            for k, v in sc['paper_sync_ratios'].items()) + '.')
    lines.append('')
    return lines


def _md_runs(runs: list[dict[str, Any]]) -> list[str]:
    """Number of runs, simulated and wall time."""
    total_sim = sum((r.get('sim_time') or 0) for r in runs)
    walls = [r.get('wall_time') for r in runs]
    lines = ['## Runs', '']
    if any(w is None for w in walls):
        lines += [f'{len(runs)} runs, {total_sim:.0f} s simulated; re-analysed from '
                  'existing bags (wall time not measured).', '']
    else:
        lines += [f'{len(runs)} runs, {total_sim:.0f} s simulated, {sum(walls):.0f} s '
                  'wall summed over runs.', '']
    return lines


def run_compare(scenarios: Sequence[str] = SCENARIOS, methods: Sequence[str] = METHODS,
                out: str | Path = 'reports/compare', *, short: float | None = None,
                batch: bool = False, seed: int | None = None, single_process: bool = False,
                config_dir: str | Path | None = None, jobs: int = 2,
                reanalyse: bool = False, commissioned: bool = False,
                log=print) -> dict[str, Any]:
    """Run scenario × method, write OUT/report.md, report.json and plots; return the document.
    ``commissioned``: each scenario's machine is commissioned once (``tools.commissioned``)
    and every method runs with that overlay on top of its tuned gains."""
    from segment_lift_ros.tools import plots as P
    from segment_lift_ros.tools.analyze import jsonable
    for method in methods:
        if method not in METHODS:
            raise ValueError(f'unknown method {method!r}; known: {METHODS}')
    for name in scenarios:
        resolve_scenario(name)               # unknown scenario: error before any run
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    pairs = [(s, m) for s in scenarios for m in methods]
    started = time.monotonic()
    overlays = None
    if commissioned:
        from segment_lift_ros.tools.commissioned import commission_overlay
        overlays = {}
        for name in scenarios:
            overlays[name] = commission_overlay(resolve_scenario(name), seed, config_dir)
            log(f'{name}: commissioned; every method takes the same overlay')
    if batch:
        runs = _run_batch(pairs, short, seed, config_dir, jobs, log, overlays)
    else:
        runs = _run_lockstep(pairs, short, seed, config_dir, out, single_process, log,
                             reanalyse, overlays)
    plots: dict[str, list[str]] = {}
    for name in scenarios:
        data = [runs[(name, m)]['run'] for m in methods if (name, m) in runs]
        for run, m in zip(data, [m for m in methods if (name, m) in runs]):
            run.label = f'{name} / {m}'
            run.scenario, run.method = name, m
        plots[name] = [str(p) for p in P.plot_overlay(data, out / 'plots', stem=P.slug(name))]
    for value in runs.values():
        value['result']['fault_at'] = fault_time(value['run'])
    results = {k: v['result'] for k, v in runs.items()}
    doc = build_report(results, mode='batch' if batch else 'lockstep', short=short, seed=seed,
                       methods=methods, scenarios=scenarios, plots=plots, config_dir=config_dir)
    doc['wall_time'] = time.monotonic() - started
    doc['commissioned'] = overlays
    (out / 'report.json').write_text(json.dumps(jsonable(doc), indent=2, allow_nan=False) + '\n')
    (out / 'report.md').write_text(render_markdown(doc))
    return doc


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='segment-lift compare', description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--scenarios', nargs='+', default=list(SCENARIOS), metavar='S')
    p.add_argument('--methods', nargs='+', default=list(METHODS), metavar='M', choices=METHODS)
    p.add_argument('--out', type=Path, default=Path('reports/compare'))
    p.add_argument('--short', type=float, nargs='?', const=DEFAULT_SHORT, default=None,
                   metavar='F', help=f'time-scale the scenarios x F (default {DEFAULT_SHORT})')
    p.add_argument('--batch', action='store_true', help='core.batch instead of ROS lockstep')
    p.add_argument('--seed', type=int, default=None, help='plant seed (default: params file)')
    p.add_argument('--single-process', action='store_true',
                   help='lockstep: all nodes in one process')
    p.add_argument('--config-dir', type=Path, default=None,
                   help='directory holding tuned/<method>.yaml (default: the shipped config)')
    p.add_argument('--jobs', type=int, default=2, help='batch: worker processes')
    p.add_argument('--reanalyse', action='store_true',
                   help='lockstep: do not run; analyse the bags already in OUT/bags')
    p.add_argument('--commissioned', action='store_true',
                   help='commission each scenario machine once; every method takes that overlay')
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        doc = run_compare(args.scenarios, args.methods, args.out, short=args.short,
                          batch=args.batch, seed=args.seed, single_process=args.single_process,
                          config_dir=args.config_dir, jobs=args.jobs,
                          reanalyse=args.reanalyse, commissioned=args.commissioned)
    except (FileNotFoundError, ValueError) as err:
        print(f'segment-lift compare: error: {err}', file=sys.stderr)
        return 1
    print((args.out / 'report.md').read_text())
    print(f'report: {args.out / "report.md"}, {args.out / "report.json"}; '
          f'{doc["wall_time"]:.0f} s wall in all')
    return 0


if __name__ == '__main__':
    sys.exit(main())
