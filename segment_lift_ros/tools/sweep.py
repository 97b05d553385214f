"""``segment-lift sweep``: Monte Carlo robustness sweep in batch mode (no ROS).

    segment-lift sweep [--draws 200] [--method proposed_dz] [--seed 0] [--out reports/sweep]
                       [--scenario bench_loaded] [--jobs 2] [--short F] [--config-dir DIR]
    segment-lift sweep --family wide [--draws N] [--choose-seed S] [--report-seed S]
                       [--variants shipped,reference_coupling,smooth_hold]

``--family wide`` is ``tools/family_sweep.py``: plants far from the nominal, each commissioned
before its lift, rules chosen on one set of draws and reported on another.

Each draw perturbs the nominal scenario (default ``bench_loaded``, its params as a lockstep
run would use them, with the method's tuned gains) and runs it with ``tools.batch``:

==========================  ==================================================================
segment_mass                U(0, 4000) kg (both cylinders together)
load split                  U(40, 70) % on the right ->
                            ``hydraulics.com_offset = (split − 0.5) · cylinder_spacing``
valve dead zone (plant)     U(0, 0.12) of rated current, drawn per valve
dead zone (controllers)     the identified width ``dead_zone_left/right`` = true width ×
                            rated current × U(0.9, 1.1) per valve (identification is not
                            perfect), on smc_left, smc_right and the synchroniser
sensor noise_std            nominal × F, F log-uniform on [0.5, 3] (both sensors)
leakage_factor              nominal × U(1, 5), per cylinder
coulomb & static friction   nominal × U(0.7, 1.3), one factor per cylinder for both
plant/sensor seed           a fresh integer per draw
==========================  ==================================================================

The displacement filter keeps its configuration (it is not told the noise changed). The
draws come from ``numpy.random.default_rng(seed)`` in order, so a seed gives the same draws
(and, batch runs being deterministic, the same numbers).

Reported per metric (mm, s): p50, p95 and max over all draws (``numpy.percentile``, linear).
e_ss and final are the worse cylinder's; a cylinder that never settles within its motion
(e_ss undefined) counts its peak error as e_ss and the motion length as settling time — the
count of such draws is reported. Writes ``OUT/sweep.md`` (table), ``OUT/sweep.json``
(every draw's parameters and metrics, the percentiles, the targets) and histogram PNGs
``OUT/sweep_hist.png`` and ``OUT/sweep_sensitivity.png`` (metric vs drawn parameter).

Python API: :func:`make_draws`, :func:`draw_overrides`, :func:`run_sweep`,
:func:`percentiles`.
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

from segment_lift_ros.core.evaluation import DIVERGED_ERROR, DIVERGED_SYNC, worst_case
from segment_lift_ros.core.hydraulics import Disturbances, PlantParams
from segment_lift_ros.core.sensor import SensorParams
from segment_lift_ros.tools.scenario import Scenario

RANGES: dict[str, dict[str, Any]] = {
    'segment_mass': {'low': 0.0, 'high': 4000.0, 'unit': 'kg', 'law': 'uniform'},
    'load_split': {'low': 0.40, 'high': 0.70, 'unit': 'fraction on the right',
                   'law': 'uniform'},
    'dead_zone': {'low': 0.0, 'high': 0.12, 'unit': 'fraction of rated current',
                  'law': 'uniform, per valve'},
    'dead_zone_identification': {'low': 0.9, 'high': 1.1, 'unit': 'x true width',
                                 'law': 'uniform, per valve'},
    'noise_factor': {'low': 0.5, 'high': 3.0, 'unit': 'x nominal noise_std',
                     'law': 'log-uniform'},
    'leakage_factor': {'low': 1.0, 'high': 5.0, 'unit': 'x nominal',
                       'law': 'uniform, per cylinder'},
    'friction_factor': {'low': 0.7, 'high': 1.3, 'unit': 'x nominal Coulomb and static',
                        'law': 'uniform, per cylinder'},
}
TARGETS = {'e_ss_mm': 1.0, 'sync_max_mm': 1.0}      # p95 over all draws (issue)
METRICS = ('e_ss_mm', 'sync_max_mm', 'sync_rms_mm', 'final_mm', 'settling_s', 'peak_mm')


def nominal(scenario: Scenario) -> dict[str, Any]:
    """The nominal plant values the draws scale (from the run params of the scenario)."""
    from segment_lift_ros.tools.batch import node_params_of
    plant = node_params_of(scenario).get('plant', {})
    hydraulics = PlantParams.from_dict(dict(plant.get('hydraulics') or {}))
    disturbance = Disturbances.from_dict(dict(plant.get('disturbance') or {}))
    sensor = SensorParams.from_dict(dict(plant.get('sensor') or {}))
    return {'cylinder_spacing': hydraulics.cylinder_spacing,
            'rated_current': hydraulics.rated_current,
            'coulomb_friction': list(hydraulics.coulomb_friction),
            'static_friction': list(hydraulics.static_friction),
            'leakage_factor': list(disturbance.leakage_factor),
            'noise_std': sensor.noise_std, 'bulk_modulus': hydraulics.bulk_modulus}


def make_draws(n: int, seed: int = 0) -> list[dict[str, Any]]:
    """``n`` draws of the perturbation factors (plain floats), reproducible for ``seed``."""
    if n < 1:
        raise ValueError(f'draws must be >= 1, got {n}')
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        r = RANGES
        dead_zone = rng.uniform(r['dead_zone']['low'], r['dead_zone']['high'], 2)
        ident = rng.uniform(r['dead_zone_identification']['low'],
                            r['dead_zone_identification']['high'], 2)
        noise = math.exp(rng.uniform(math.log(r['noise_factor']['low']),
                                     math.log(r['noise_factor']['high'])))
        out.append({
            'index': i,
            'segment_mass': float(rng.uniform(r['segment_mass']['low'], r['segment_mass']['high'])),
            'load_split': float(rng.uniform(r['load_split']['low'], r['load_split']['high'])),
            'dead_zone': [float(v) for v in dead_zone],
            'dead_zone_identification': [float(v) for v in ident],
            'noise_factor': float(noise),
            'leakage_factor': [float(v) for v in rng.uniform(r['leakage_factor']['low'],
                                                             r['leakage_factor']['high'], 2)],
            'friction_factor': [float(v) for v in rng.uniform(r['friction_factor']['low'],
                                                              r['friction_factor']['high'], 2)],
            'seed': int(rng.integers(0, 2 ** 31 - 1)),
        })
    return out


def draw_overrides(draw: dict[str, Any], base: dict[str, Any]) -> dict[str, Any]:
    """The params overlay of one draw, given the :func:`nominal` values ``base``."""
    rated = base['rated_current']
    identified = [dz * rated * f
                  for dz, f in zip(draw['dead_zone'], draw['dead_zone_identification'])]
    return {
        'plant': {
            'seed': int(draw['seed']),
            'hydraulics': {
                'segment_mass': draw['segment_mass'],
                'com_offset': (draw['load_split'] - 0.5) * base['cylinder_spacing'],
                'dead_zone': list(draw['dead_zone']),
                'coulomb_friction': [c * f for c, f in zip(base['coulomb_friction'],
                                                           draw['friction_factor'])],
                'static_friction': [c * f for c, f in zip(base['static_friction'],
                                                          draw['friction_factor'])],
            },
            'disturbance': {'leakage_factor': [c * f for c, f in zip(base['leakage_factor'],
                                                                     draw['leakage_factor'])]},
            'sensor': {'noise_std': base['noise_std'] * draw['noise_factor']},
        },
        'all_controllers': {'dead_zone_left': float(identified[0]),
                            'dead_zone_right': float(identified[1])},
    }


def _draw_metrics(result: dict[str, Any]) -> dict[str, Any]:
    w = worst_case(result)
    s = result['summary']
    return {'e_ss_mm': 1e3 * max(w['e_ss']), 'e_ss_left_mm': 1e3 * w['e_ss'][0],
            'e_ss_right_mm': 1e3 * w['e_ss'][1], 'sync_max_mm': 1e3 * w['sync'],
            'sync_rms_mm': 1e3 * s['sync_rms'], 'final_mm': 1e3 * max(w['final']),
            'settling_s': max(w['settling']), 'peak_mm': 1e3 * max(w['peak']),
            'unsettled': w['unsettled'], 'diverged': w['diverged'], 'motions': w['motions']}


def _job(args: tuple) -> dict[str, Any]:
    scenario, method, draw, base, config_dir = args
    from segment_lift_ros.tools.batch import batch_metrics
    result = batch_metrics(scenario, method, draw_overrides(draw, base), config_dir=config_dir)
    return {'draw': draw, 'metrics': _draw_metrics(result), 'sim_time': result['sim_time'],
            'wall_time': result['wall_time']}


def percentiles(rows: Sequence[dict[str, Any]], keys: Sequence[str] = METRICS) -> dict:
    """p50, p95, max of each metric over ``rows`` (their ``metrics`` dicts)."""
    out = {}
    for key in keys:
        values = np.array([r['metrics'][key] for r in rows], dtype=float)
        finite = values[np.isfinite(values)]
        if finite.size == 0:
            out[key] = {'p50': math.nan, 'p95': math.nan, 'max': math.nan, 'n': 0}
            continue
        out[key] = {'p50': float(np.percentile(finite, 50)),
                    'p95': float(np.percentile(finite, 95)),
                    'max': float(np.max(finite)), 'n': int(finite.size)}
    return out


def run_sweep(draws: int = 200, method: str = 'proposed_dz', seed: int = 0,
              scenario: Scenario | str = 'bench_loaded', *, jobs: int = 2,
              short: float | None = None, config_dir: str | Path | None = None,
              out: str | Path | None = None, log=print) -> dict[str, Any]:
    """Run the sweep; return the document (and write it with plots under ``out``)."""
    from segment_lift_ros.tools.batch import resolve_scenario
    sc = resolve_scenario(scenario, short)
    base = nominal(sc)
    plan = make_draws(draws, seed)
    cfg = None if config_dir is None else str(config_dir)
    jobs_args = [(sc, method, d, base, cfg) for d in plan]
    started = time.perf_counter()
    if jobs > 1 and len(jobs_args) > 1:
        from segment_lift_ros.tools.tune import worker_pool
        with worker_pool(min(jobs, len(jobs_args))) as pool:
            rows = []
            for row in pool.map(_job, jobs_args):
                rows.append(row)
                if len(rows) % 20 == 0:
                    log(f'  {len(rows)}/{len(plan)} draws')
    else:
        rows = [_job(a) for a in jobs_args]
    wall = time.perf_counter() - started
    sim = sum(r['sim_time'] for r in rows)
    stats = percentiles(rows)
    targets = {k: {'p95': stats[k]['p95'], 'limit': v, 'met': stats[k]['p95'] <= v}
               for k, v in TARGETS.items()}
    doc = {
        'scenario': sc.name, 'short': short, 'method': method, 'seed': seed, 'draws': len(rows),
        'ranges': RANGES, 'nominal': base,
        'percentiles': stats, 'targets': targets,
        'unsettled_draws': int(sum(r['metrics']['unsettled'] for r in rows)),
        'diverged_draws': int(sum(r['metrics']['diverged'] for r in rows)),
        'sim_time': sim, 'wall_time': wall, 'sim_per_wall': sim / wall if wall > 0 else math.inf,
        'jobs': jobs,
        'rows': rows,
    }
    if out is not None:
        write_outputs(doc, Path(out))
    return doc


def format_table(doc: dict[str, Any]) -> str:
    lines = ['| metric | p50 | p95 | max |', '|---|---|---|---|']
    for key, st in doc['percentiles'].items():
        lines.append(f'| {key} | {st["p50"]:.3f} | {st["p95"]:.3f} | {st["max"]:.3f} |')
    return '\n'.join(lines)


def render_markdown(doc: dict[str, Any]) -> str:
    lines = [f'# segment-lift sweep — {doc["method"]} on {doc["scenario"]}', '',
             f'{doc["draws"]} draws (seed {doc["seed"]}), batch mode on {doc["jobs"]} process(es): '
             f'{doc["sim_time"]:.0f} s simulated in {doc["wall_time"]:.0f} s wall = '
             f'{doc["sim_per_wall"]:.1f} sim s per wall s.'
             + (f' Shortened x{doc["short"]:g}.' if doc['short'] else ''), '',
             'Ranges: ' + '; '.join(f'{k} {v["law"]} [{v["low"]:g}, {v["high"]:g}] {v["unit"]}'
                                    for k, v in doc['ranges'].items()) + '.', '',
             'e_ss and final are the worse cylinder\'s; an unsettled cylinder counts its peak '
             f'error as e_ss ({doc["unsettled_draws"]} draw(s) unsettled; '
             f'{doc["diverged_draws"]} diverged: peak > {DIVERGED_ERROR * 1e3:g} mm or sync > '
             f'{DIVERGED_SYNC * 1e3:g} mm).', '',
             format_table(doc), '', 'Targets (issue, all draws):', '']
    for key, t in doc['targets'].items():
        lines.append(f'- p95 {key} = {t["p95"]:.3f} ≤ {t["limit"]:g}: '
                     + ('met' if t['met'] else '**NOT met**'))
    lines += ['', '![histograms](sweep_hist.png)', '', '![sensitivity](sweep_sensitivity.png)', '']
    return '\n'.join(lines)


def write_outputs(doc: dict[str, Any], out: Path) -> list[Path]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from segment_lift_ros.tools.analyze import jsonable
    out.mkdir(parents=True, exist_ok=True)
    (out / 'sweep.json').write_text(json.dumps(jsonable(doc), indent=2, allow_nan=False) + '\n')
    (out / 'sweep.md').write_text(render_markdown(doc))
    rows = doc['rows']
    fig = Figure(figsize=(12, 7), dpi=100, layout='constrained')
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, 3).ravel()
    fig.suptitle(f'{doc["method"]} on {doc["scenario"]}: {doc["draws"]} draws')
    for ax, key in zip(axes, METRICS):
        values = np.array([r['metrics'][key] for r in rows], dtype=float)
        values = values[np.isfinite(values)]
        ax.hist(values, bins=max(5, min(40, len(values) // 4 or 5)), color='tab:blue', alpha=0.8)
        st = doc['percentiles'][key]
        for name, style in (('p50', ':'), ('p95', '--')):
            ax.axvline(st[name], color='k', ls=style, lw=1.0, label=f'{name} {st[name]:.3g}')
        if key in TARGETS:
            ax.axvline(TARGETS[key], color='tab:red', lw=1.2,
                       label=f'target p95 ≤ {TARGETS[key]:g}')
        ax.set_xlabel(key)
        ax.set_ylabel('draws')
        ax.legend(fontsize=8)
        ax.grid(True, alpha=0.3)
    hist = out / 'sweep_hist.png'
    fig.savefig(hist)

    params = (('segment_mass', lambda d: d['segment_mass'], 'segment mass (kg)'),
              ('load_split', lambda d: 100 * d['load_split'], 'load on the right (%)'),
              ('dead_zone', lambda d: 100 * max(d['dead_zone']), 'max dead zone (% rated)'),
              ('noise_factor', lambda d: d['noise_factor'], 'noise factor'),
              ('leakage_factor', lambda d: max(d['leakage_factor']), 'max leakage factor'),
              ('friction_factor', lambda d: max(d['friction_factor']), 'max friction factor'))
    fig = Figure(figsize=(14, 6), dpi=100, layout='constrained')
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, len(params))
    for col, (_, get, label) in enumerate(params):
        x = [get(r['draw']) for r in rows]
        for row, key in enumerate(('e_ss_mm', 'sync_max_mm')):
            ax = axes[row, col]
            ax.scatter(x, [r['metrics'][key] for r in rows], s=6)
            ax.axhline(TARGETS[key], color='tab:red', lw=0.8)
            ax.set_xlabel(label, fontsize=8)
            if col == 0:
                ax.set_ylabel(key)
            ax.grid(True, alpha=0.3)
    sens = out / 'sweep_sensitivity.png'
    fig.savefig(sens)
    return [hist, sens]


def build_parser() -> argparse.ArgumentParser:
    from segment_lift_ros.core.methods import METHODS
    p = argparse.ArgumentParser(prog='segment-lift sweep', description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--draws', type=int, default=200)
    p.add_argument('--method', default='proposed_dz', choices=METHODS)
    p.add_argument('--seed', type=int, default=0)
    p.add_argument('--out', type=Path, default=Path('reports/sweep'))
    p.add_argument('--scenario', default='bench_loaded')
    p.add_argument('--jobs', type=int, default=2)
    p.add_argument('--short', type=float, default=None, metavar='F',
                   help='shorten the scenario x F (tests only)')
    p.add_argument('--config-dir', type=Path, default=None,
                   help='directory holding tuned/<method>.yaml (default: the shipped config)')
    p.add_argument('--family', choices=('narrow', 'wide'), default='narrow',
                   help="narrow: this module's draws on --scenario; wide: tools/family_sweep.py "
                        '(commissioning per draw, choose and report sets)')
    from segment_lift_ros.tools.family_sweep import add_arguments
    add_arguments(p)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.family == 'wide':
        from segment_lift_ros.tools.family_sweep import main_family
        return main_family(args)
    try:
        doc = run_sweep(args.draws, args.method, args.seed, args.scenario, jobs=args.jobs,
                        short=args.short, config_dir=args.config_dir, out=args.out)
    except (FileNotFoundError, ValueError) as err:
        print(f'segment-lift sweep: error: {err}', file=sys.stderr)
        return 1
    print(render_markdown(doc))
    print(f'{doc["draws"]} draws: {doc["sim_time"]:.0f} s simulated in {doc["wall_time"]:.1f} s '
          f'wall = {doc["sim_per_wall"]:.1f} sim s per wall s; written to {args.out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
