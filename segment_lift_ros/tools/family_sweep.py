"""``segment-lift sweep --family wide``: the shipped suite on plants it was never tuned on.

Each draw is a new machine: the ``commission_lift`` scenario (a hold at 0.25 m, the lift
manager's ``commission`` at 1 s — the bounded stimulus, the identification and the derived
gains adopted by the stages exactly as the nodes take them — then the 3.3 t lift 0.25 → 0.39 m
at 7 mm/s and a 5 s hold) on a plant drawn from the family below, with the shipped defaults
and the method's tuned gains as the starting point. Nothing is told about the draw but what
commissioning measures.

==========================  ==================================================================
valve_gain                  ×0.3–×2 log-uniform, per valve and direction (extend, retract)
dead_zone                   U(0, 0.15) of rated current, per valve and direction
valve_delay                 U(0, 40) ms transport delay, per valve
spool_tau                   U(5, 40) ms spool lag, per valve
stiffness                   bulk modulus ×0.5–×2 log-uniform (hydraulic stiffness)
segment_mass                U(0, 4500) kg
load_split                  U(35, 70) % on the right
friction_factor             Coulomb and static ×0.5–×2 log-uniform, per cylinder
leakage_factor              ×1–×5 uniform, per cylinder
noise_factor                sensor noise ×0.5–×3 log-uniform
sensor_rate                 100 Hz or 10 Hz (sample-and-hold), even odds
==========================  ==================================================================

**Choose on one set, report on another.** A rule (``VARIANTS``: where the deviation coupling
acts, the hold mode of the valve inverse on or off; a variant's keys are pinned, so the
commissioning overlay does not override them) is chosen on the draws of ``choose_seed`` by the
score max over targets of p95/limit (lower is better; a FAULT or divergence counts as a
missed target), among the variants that meet the requirements the score does not measure
(``INELIGIBLE``: the smooth hold chatters while holding), and every variant is then reported
on the fresh draws of ``report_seed``, so the reported figures of the chosen variant were
not used to choose it.

Targets (issue 10, per sensor rate, p95 over that rate's draws; mm): 100 Hz e_ss ≤ 0.5,
sync ≤ 0.5, final ≤ 0.1; 10 Hz ≤ 1, ≤ 1, ≤ 0.3; no FAULT, no divergence.

Python API: :func:`make_family_draws`, :func:`family_overrides`, :func:`run_family`,
:func:`render_markdown`.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from segment_lift_ros.tools.sweep import METRICS as SWEEP_METRICS
from segment_lift_ros.tools.sweep import _draw_metrics, nominal, percentiles

METRICS = SWEEP_METRICS + ('hold_reversals_per_s',)

SCENARIO = 'commission_lift'
RATES = (100, 10)                  # Hz
FAMILY: dict[str, dict[str, Any]] = {
    'valve_gain': {'low': 0.3, 'high': 2.0, 'unit': 'x nominal',
                   'law': 'log-uniform, per valve and direction'},
    'dead_zone': {'low': 0.0, 'high': 0.15, 'unit': 'fraction of rated current',
                  'law': 'uniform, per valve and direction'},
    'valve_delay': {'low': 0.0, 'high': 0.040, 'unit': 's', 'law': 'uniform, per valve'},
    'spool_tau': {'low': 0.005, 'high': 0.040, 'unit': 's', 'law': 'uniform, per valve'},
    'stiffness': {'low': 0.5, 'high': 2.0, 'unit': 'x nominal bulk modulus',
                  'law': 'log-uniform'},
    'segment_mass': {'low': 0.0, 'high': 4500.0, 'unit': 'kg', 'law': 'uniform'},
    'load_split': {'low': 0.35, 'high': 0.70, 'unit': 'fraction on the right',
                   'law': 'uniform'},
    'friction_factor': {'low': 0.5, 'high': 2.0, 'unit': 'x nominal Coulomb and static',
                        'law': 'log-uniform, per cylinder'},
    'leakage_factor': {'low': 1.0, 'high': 5.0, 'unit': 'x nominal',
                       'law': 'uniform, per cylinder'},
    'noise_factor': {'low': 0.5, 'high': 3.0, 'unit': 'x nominal noise_std',
                     'law': 'log-uniform'},
    'sensor_rate': {'low': 10, 'high': 100, 'unit': 'Hz', 'law': '100 or 10, even odds'},
}
TARGETS = {100: {'e_ss_mm': 0.5, 'sync_max_mm': 0.5, 'final_mm': 0.1},
           10: {'e_ss_mm': 1.0, 'sync_max_mm': 1.0, 'final_mm': 0.3}}
VARIANTS: dict[str, dict[str, Any]] = {
    'shipped': {},
    'reference_coupling': {'sync_mode': 'reference'},
    'smooth_hold': {'dead_zone_hold_hysteresis': 0.0},     # the hold mode off
}
# Variants reported for comparison but never chosen: they break a requirement the sweep's
# score does not measure.
INELIGIBLE: dict[str, str] = {
    'smooth_hold': 'chatters while holding: > 5 coil reversals/s on the loaded bench hold '
                   '(test_hold_chatter), where issue 10 allows 1',
}
_DEAD_ZONE_BASE = 0.15             # the plant's dead_zone; the factors give each direction


def _log_uniform(rng: np.random.Generator, key: str, size=None):
    r = FAMILY[key]
    return np.exp(rng.uniform(math.log(r['low']), math.log(r['high']), size))


def _uniform(rng: np.random.Generator, key: str, size=None):
    r = FAMILY[key]
    return rng.uniform(r['low'], r['high'], size)


def make_family_draws(n: int, seed: int) -> list[dict[str, Any]]:
    """``n`` plants of the family (plain floats; per valve/cylinder lists [left, right]),
    reproducible for ``seed``."""
    if n < 1:
        raise ValueError(f'draws must be >= 1, got {n}')
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        out.append({
            'index': i,
            'valve_gain_extend': _log_uniform(rng, 'valve_gain', 2).tolist(),
            'valve_gain_retract': _log_uniform(rng, 'valve_gain', 2).tolist(),
            'dead_zone_extend': _uniform(rng, 'dead_zone', 2).tolist(),
            'dead_zone_retract': _uniform(rng, 'dead_zone', 2).tolist(),
            'valve_delay': _uniform(rng, 'valve_delay', 2).tolist(),
            'spool_tau': _uniform(rng, 'spool_tau', 2).tolist(),
            'stiffness': float(_log_uniform(rng, 'stiffness')),
            'segment_mass': float(_uniform(rng, 'segment_mass')),
            'load_split': float(_uniform(rng, 'load_split')),
            'friction_factor': _log_uniform(rng, 'friction_factor', 2).tolist(),
            'leakage_factor': _uniform(rng, 'leakage_factor', 2).tolist(),
            'noise_factor': float(_log_uniform(rng, 'noise_factor')),
            'sensor_rate': int(RATES[int(rng.integers(0, 2))]),
            'seed': int(rng.integers(0, 2 ** 31 - 1)),
        })
    return out


def family_overrides(draw: dict[str, Any], base: dict[str, Any],
                     variant: dict[str, Any] | None = None) -> dict[str, Any]:
    """The params overlay of one draw (plant only, plus the variant's controller keys), given
    the :func:`tools.sweep.nominal` values ``base`` of the scenario."""
    def scaled(key: str, factors: Sequence[float]) -> list[float]:
        return [float(c * f) for c, f in zip(base[key], factors)]

    hydraulics = {
        'valve_gain_extend': list(draw['valve_gain_extend']),
        'valve_gain_retract': list(draw['valve_gain_retract']),
        'dead_zone': [_DEAD_ZONE_BASE, _DEAD_ZONE_BASE],
        'dead_zone_extend_factor': [w / _DEAD_ZONE_BASE for w in draw['dead_zone_extend']],
        'dead_zone_retract_factor': [w / _DEAD_ZONE_BASE for w in draw['dead_zone_retract']],
        'valve_delay': list(draw['valve_delay']),
        'spool_tau': list(draw['spool_tau']),
        'bulk_modulus': float(base['bulk_modulus'] * draw['stiffness']),
        'segment_mass': draw['segment_mass'],
        'com_offset': (draw['load_split'] - 0.5) * base['cylinder_spacing'],
        'coulomb_friction': scaled('coulomb_friction', draw['friction_factor']),
        'static_friction': scaled('static_friction', draw['friction_factor']),
    }
    out: dict[str, Any] = {'plant': {
        'seed': int(draw['seed']),
        'hydraulics': hydraulics,
        'disturbance': {'leakage_factor': scaled('leakage_factor', draw['leakage_factor'])},
        'sensor': {'noise_std': base['noise_std'] * draw['noise_factor'],
                   'sample_period': 0.0 if draw['sensor_rate'] == 100 else 0.1},
    }}
    if variant:
        out['all_controllers'] = dict(variant)
    return out


def hold_reversals(t: np.ndarray, u: np.ndarray, r_dot: np.ndarray, after: float = 1.0) -> float:
    """Coil current reversals per second of the worse valve (zero samples skipped) over the
    final hold, from ``after`` s after the reference last moved to the end; NaN without a
    hold of at least 1 s."""
    moving = np.flatnonzero(np.any(np.nan_to_num(r_dot) != 0, axis=1))
    start = (t[moving[-1]] if moving.size else t[0]) + after
    window = t >= start
    if not window.any() or t[-1] - start < 1.0:
        return math.nan
    worst = 0
    for i in range(u.shape[1]):
        sign = np.sign(u[window, i])
        sign = sign[sign != 0]
        worst = max(worst, int(np.count_nonzero(sign[1:] != sign[:-1])))
    return worst / float(t[-1] - start)


def _job(args: tuple) -> dict[str, Any]:
    scenario, method, draw, base, variant_name, config_dir = args
    from segment_lift_ros.tools.batch import batch_metrics
    overrides = family_overrides(draw, base, VARIANTS[variant_name])
    result = batch_metrics(scenario, method, overrides, config_dir=config_dir, keep_run=True,
                           pinned=VARIANTS[variant_name])    # commissioning keeps the variant
    metrics = _draw_metrics(result)
    run = result.pop('run')
    metrics['hold_reversals_per_s'] = hold_reversals(run.t, run.u, run.r_dot)
    metrics['faults'] = len(result['faults'])
    metrics['commissioned'] = len(result['commissioned'])
    metrics['moved'] = int(metrics['motions'] > 0)
    return {'draw': draw, 'variant': variant_name, 'metrics': metrics,
            'faults': result['faults'], 'refusals': result['refusals'],
            'commissioning': result['commissioned'],
            'sim_time': result['sim_time'], 'wall_time': result['wall_time']}


def _failed(row: dict[str, Any]) -> bool:
    m = row['metrics']
    return bool(m['faults'] or m['diverged'] or not m['commissioned'] or not m['moved'])


def summarise(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Per sensor rate: percentiles, failure count, each target's p95 against its limit and the
    score max(p95/limit) (inf when a draw failed: FAULT, divergence, no commissioning, no
    motion)."""
    out = {}
    for rate in RATES:
        group = [r for r in rows if r['draw']['sensor_rate'] == rate]
        if not group:
            continue
        stats = percentiles(group, METRICS)
        failed = sum(_failed(r) for r in group)
        targets = {key: {'p95': stats[key]['p95'], 'limit': limit,
                         'met': stats[key]['p95'] <= limit}
                   for key, limit in TARGETS[rate].items()}
        ratios = [t['p95'] / t['limit'] for t in targets.values()]
        score = math.inf if failed else max(ratios)
        out[str(rate)] = {'draws': len(group), 'failed': failed, 'percentiles': stats,
                          'targets': targets, 'score': score}
    return out


def choose(scores: dict[str, float]) -> str:
    """The eligible variant (not in ``INELIGIBLE``) of the lowest score (max p95/limit over
    targets and rates; inf = a draw failed); a tie goes to the variant listed first (the
    shipped defaults come first)."""
    order = [v for v in scores if v not in INELIGIBLE]
    if not order:
        raise ValueError(f'no eligible variant among {sorted(scores)}')
    return min(order, key=lambda v: (scores[v], order.index(v)))


def _score(summary: dict[str, Any]) -> float:
    return max((s['score'] for s in summary.values()), default=math.inf)


def _run_jobs(jobs_args: list[tuple], jobs: int, log) -> list[dict[str, Any]]:
    if jobs > 1 and len(jobs_args) > 1:
        from segment_lift_ros.tools.tune import worker_pool
        with worker_pool(min(jobs, len(jobs_args))) as pool:
            rows = []
            for row in pool.map(_job, jobs_args):
                rows.append(row)
                if len(rows) % 10 == 0:
                    log(f'  {len(rows)}/{len(jobs_args)} runs')
            return rows
    return [_job(a) for a in jobs_args]


def run_family(draws: int = 40, method: str = 'proposed_dz', choose_seed: int = 100,
               report_seed: int = 200, variants: Sequence[str] = tuple(VARIANTS), *,
               jobs: int = 2, config_dir: str | Path | None = None,
               out: str | Path | None = None, log=print) -> dict[str, Any]:
    """Choose a variant on ``draws`` plants of ``choose_seed``, report every variant on
    ``draws`` fresh plants of ``report_seed``; return the document (written under ``out``)."""
    from segment_lift_ros.tools.batch import resolve_scenario
    unknown = [v for v in variants if v not in VARIANTS]
    if unknown:
        raise ValueError(f'unknown variants {unknown}; known: {sorted(VARIANTS)}')
    sc = resolve_scenario(SCENARIO)
    base = nominal(sc)
    cfg = None if config_dir is None else str(config_dir)
    started = time.perf_counter()
    sets = {}
    for name, seed in (('choose', choose_seed), ('report', report_seed)):
        plan = make_family_draws(draws, seed)
        args = [(sc, method, d, base, v, cfg) for v in variants for d in plan]
        log(f'{name} set (seed {seed}): {len(args)} runs')
        rows = _run_jobs(args, jobs, log)
        sets[name] = {'seed': seed,
                      'variants': {v: {'rows': [r for r in rows if r['variant'] == v]}
                                   for v in variants}}
        for v, entry in sets[name]['variants'].items():
            entry['summary'] = summarise(entry['rows'])
            entry['score'] = _score(entry['summary'])
    scores = {v: sets['choose']['variants'][v]['score'] for v in variants}
    chosen = choose(scores)
    wall = time.perf_counter() - started
    all_rows = [r for s in sets.values() for e in s['variants'].values() for r in e['rows']]
    sim = sum(r['sim_time'] for r in all_rows)
    doc = {'scenario': sc.name, 'method': method, 'draws_per_set': draws,
           'family': FAMILY, 'targets': TARGETS, 'variants': {v: VARIANTS[v] for v in variants},
           'choose_scores': scores, 'chosen': chosen, 'sets': sets,
           'sim_time': sim, 'wall_time': wall,
           'sim_per_wall': sim / wall if wall > 0 else math.inf, 'jobs': jobs}
    if out is not None:
        write_outputs(doc, Path(out))
    return doc


def _fmt(value: float) -> str:
    return f'{value:.3f}' if math.isfinite(value) else str(value)


def render_markdown(doc: dict[str, Any]) -> str:
    """The report: the chosen variant, then per variant and sensor rate the report set's
    p50/p95/max of each metric and the targets."""
    lines = [f'# segment-lift sweep --family wide — {doc["method"]}, commissioning per draw', '',
             f'{doc["draws_per_set"]} plants per set; {doc["sim_time"]:.0f} s simulated in '
             f'{doc["wall_time"]:.0f} s wall on {doc["jobs"]} process(es) '
             f'({doc["sim_per_wall"]:.1f} sim s per wall s).', '',
             'Family: ' + '; '.join(f'{k} {v["law"]} [{v["low"]:g}, {v["high"]:g}] {v["unit"]}'
                                    for k, v in doc['family'].items()) + '.', '',
             f'Chosen on the choose set (seed {doc["sets"]["choose"]["seed"]}; score = max '
             'p95/limit, lower is better): '
             + ', '.join(f'{v} {_fmt(s)}' + (' (not eligible)' if v in INELIGIBLE else '')
                         for v, s in doc['choose_scores'].items())
             + f' → **{doc["chosen"]}**.', '',
             *[f'Not eligible: {v}, {why}.' for v, why in INELIGIBLE.items()
               if v in doc['choose_scores']], '',
             f'Reported on the report set (seed {doc["sets"]["report"]["seed"]}, fresh plants):', '']
    for variant, entry in doc['sets']['report']['variants'].items():
        mark = ' (chosen)' if variant == doc['chosen'] else ''
        lines += [f'## {variant}{mark}', '']
        for rate, s in entry['summary'].items():
            lines += [f'{rate} Hz sensor: {s["draws"]} draws, {s["failed"]} failed '
                      '(FAULT, divergence, no commissioning or no motion)', '',
                      '| metric | p50 | p95 | max | target p95 |', '|---|---|---|---|---|']
            for key, st in s['percentiles'].items():
                target = s['targets'].get(key)
                limit = (f'≤ {target["limit"]:g}: ' + ('met' if target['met'] else '**not met**')
                         if target else '')
                lines.append(f'| {key} | {_fmt(st["p50"])} | {_fmt(st["p95"])} | '
                             f'{_fmt(st["max"])} | {limit} |')
            lines.append('')
    return '\n'.join(lines)


def write_outputs(doc: dict[str, Any], out: Path) -> None:
    from segment_lift_ros.tools.analyze import jsonable
    out.mkdir(parents=True, exist_ok=True)
    (out / 'family_sweep.json').write_text(json.dumps(jsonable(doc), indent=2) + '\n')
    (out / 'family_sweep.md').write_text(render_markdown(doc))


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument('--choose-seed', type=int, default=100,
                   help='draws the variant is chosen on (wide family)')
    p.add_argument('--report-seed', type=int, default=200,
                   help='fresh draws every variant is reported on (wide family)')
    p.add_argument('--variants', default=','.join(VARIANTS),
                   help=f'comma-separated, of {", ".join(VARIANTS)} (wide family)')


def main_family(args: argparse.Namespace) -> int:
    try:
        doc = run_family(args.draws, args.method, args.choose_seed, args.report_seed,
                         [v for v in args.variants.split(',') if v], jobs=args.jobs,
                         config_dir=args.config_dir, out=args.out)
    except (FileNotFoundError, ValueError) as err:
        print(f'segment-lift sweep: error: {err}', file=sys.stderr)
        return 1
    print(render_markdown(doc))
    print(f'written to {args.out}')
    return 0
