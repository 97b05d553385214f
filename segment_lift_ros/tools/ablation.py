"""Ablation of the deviation coupling on asymmetric disturbances (batch runs, no ROS).

For each disturbance of one cylinder (``CASES``: a +10 kN load step mid-lift, the valve 30 %
weaker lifting, Coulomb and static friction ×2 as a step mid-lift or from the start; and
the undisturbed lift) and each seed, the same lift (bench_loaded at half travel: 3.3 t,
centre of mass 0.15 m right, 0 → 70 mm at 7 mm/s, 5 s hold) is run three times with the
shipped proposed_dz gains:

* ``none``       no coupling (``sync_gain`` 0);
* ``current``    the shipped coupling: the synchroniser adds the single neuron's current to
                 the valve demands (``sync_mode: current``), which each side's ESO, told only
                 its own demand, largely cancels;
* ``reference``  the coupling in each controller's reference (``sync_mode: reference``,
                 ``core.synchronisation.ReferenceCoupling``).

The figures (``FIGURES``) are the analysis tool's synchronisation error max |y_L − y_R| over
the motion and the hold after it (``tools.analyze.analyze_run`` on the batch arrays, ground
truth), the same while the reference moves (the reference coupling stands aside at rest) and
from the onset of a step disturbance (the motion start for the others), and the worse
cylinder's steady-state error (what the coupling costs the leading side); p50 and max over
the seeds.

The reference coupling takes both cylinders' filtered and reference positions in each
controller stage (``ControllerStage.step(..., pair=...)``), which ``core/closed_loop.py`` and
the smc_controller node pass.

Python API: :func:`run_case`, :func:`ablation` -> dict, :func:`format_table`; :func:`main`
prints the table (``python -m segment_lift_ros.tools.ablation``).
"""
from __future__ import annotations

import argparse
import math
from dataclasses import dataclass, replace
from typing import Any, Callable

import numpy as np

from segment_lift_ros.core.batch import BatchRun
from segment_lift_ros.core.closed_loop import RunLog
from segment_lift_ros.tools.batch import node_params_of, resolve_scenario, run_data_from_arrays
from segment_lift_ros.tools.scenario import merge_overlays, method_overlay

__all__ = ['CASES', 'FIGURES', 'VARIANTS', 'Case', 'run_case', 'ablation',
           'format_table', 'main']


@dataclass(frozen=True)
class Case:
    """One asymmetric disturbance: plant overrides from the start and/or a step at ``at``."""

    name: str
    description: str
    hydraulics: dict | None = None                 # plant.hydraulics overrides from t = 0
    step: Callable[[Any], dict] | None = None      # PlantParams -> changed fields, at ``at``
    at: float = 0.0                                # s (0 with a step: mid-lift, see run_case)


LOAD_STEP = 10000.0   # N: ≈ +1 t on one side


def _load_step(params) -> dict:
    return {'load_force': [params.load_force[0] + LOAD_STEP, params.load_force[1]]}


def _friction_step(params) -> dict:
    return {'coulomb_friction': [2.0 * params.coulomb_friction[0], params.coulomb_friction[1]],
            'static_friction': [2.0 * params.static_friction[0], params.static_friction[1]]}


CASES: dict[str, Case] = {c.name: c for c in (
    Case('nominal', 'no disturbance'),
    Case('load_step', 'left load +10 kN (≈ +1 t on one side) as a step mid-lift',
         step=_load_step),
    Case('weak_valve', 'left valve 30 % weaker lifting (valve_gain_extend 0.7)',
         hydraulics={'valve_gain_extend': [0.7, 1.0]}),
    Case('friction_step', 'left Coulomb and static friction ×2 as a step mid-lift',
         step=_friction_step),
    Case('friction', 'left Coulomb and static friction ×2 from the start (breakaway)',
         hydraulics={'coulomb_friction': [6400.0, 3200.0], 'static_friction': [8000.0, 4000.0]}),
)}

VARIANTS: dict[str, dict] = {
    'none': {'sync_gain': 0.0, 'sync_mode': 'current'},
    'current': {'sync_mode': 'current'},
    'reference': {'sync_mode': 'reference'},
}


def run_case(case: Case | str | None, variant: str, seed: int, *,
             scenario: str = 'bench_loaded', short: float = 0.5,
             control: dict | None = None) -> dict[str, Any]:
    """One batch run: ``case`` (None = undisturbed) with coupling ``variant`` and ``seed``.

    The scenario (shipped params ∘ scenario ∘ tuned proposed_dz ∘ case ∘ variant ∘
    ``control`` on all controllers ∘ seed) is shortened by ``short`` (``tools.batch.shorten``);
    a step disturbance acts at the middle of the lift (the plant's parameters are changed
    and its kernel rows repacked between two steps). The loop is stepped as
    ``core.batch.BatchRun.run`` steps it (no commissioning here). Returns ``summary`` (the
    analysis summary, SI, plus ``sync_moving`` and ``sync_after_onset``), ``arrays`` and
    ``onset`` (s).
    """
    from segment_lift_ros.tools.analyze import analyze_run
    case = CASES[case] if isinstance(case, str) else case
    if case is not None and case.hydraulics is None and case.step is None:
        case = None                                       # the undisturbed lift
    sc = resolve_scenario(scenario, short)
    controls = {**VARIANTS[variant], **(control or {})}
    layers = [method_overlay('proposed_dz'), {'all_controllers': controls},
              {'plant': {'seed': int(seed)}}]
    if case is not None and case.hydraulics:
        layers.insert(1, {'plant': {'hydraulics': case.hydraulics}})
    params = node_params_of(sc, merge_overlays(*layers))
    runner = BatchRun(params, sc.script, sc.duration)
    moves = [s for s in sc.script if s.get('action') == 'move']
    t_move = float(moves[0]['at']) if moves else 0.0
    speed = float(params.get('lift_manager', {}).get('default_speed', 0.007))
    start = np.asarray(params.get('plant', {}).get('initial_position', (0.0, 0.0)), float)
    travel = float(np.max(np.abs(np.asarray(moves[0]['positions']) - start))) if moves else 0.0
    t_step = (case.at or t_move + 0.5 * travel / speed) if case is not None else math.inf
    onset = t_step if case is not None and case.step is not None else t_move
    log = RunLog()
    steps = int(math.floor(runner.duration / runner.period + 1e-9)) + 1
    plant = runner.loop.plant
    for _ in range(steps):
        if case is not None and case.step is not None and plant.t >= t_step - 1e-9:
            plant.params = replace(plant.params, **case.step(plant.params))
            plant.set_disturbances(plant.disturbances)       # repacks the kernel rows
            t_step = math.inf
        runner.loop.step(log)
        runner._issue_due(runner.loop.supervisor.latest_stamp_ns * 1e-9)
    arrays = log.arrays()
    run = run_data_from_arrays(arrays, label=f'{getattr(case, "name", "nominal")}/{variant}',
                               scenario=sc.name, method='proposed_dz')
    result, _ = analyze_run(run)
    after = arrays['t'] >= onset - 1e-9
    deviation = np.abs(arrays['y_true'][after, 0] - arrays['y_true'][after, 1])
    summary = dict(result['summary'])
    summary['sync_after_onset'] = float(np.max(deviation)) if deviation.size else math.nan
    moving = np.any(arrays['dr'] != 0, axis=1) & np.all(np.isfinite(arrays['dr']), axis=1)
    summary['sync_moving'] = (float(np.max(np.abs(arrays['y_true'][moving, 0]
                                                   - arrays['y_true'][moving, 1])))
                              if np.any(moving) else math.nan)
    return {'summary': summary, 'arrays': arrays, 'onset': onset}


FIGURES = {'sync_max': 'sync error max |y_L - y_R| over the motion and the hold after it',
           'sync_moving': 'the same while the reference moves',
           'sync_after_onset': 'the same from the onset of a step (mid-lift) to the end',
           'e_ss': 'steady-state error, worse cylinder'}


def ablation(seeds=(11, 12, 13), cases=tuple(CASES), variants=tuple(VARIANTS), *,
             scenario: str = 'bench_loaded', short: float = 0.5,
             control: dict | None = None) -> dict[str, Any]:
    """Per figure (``FIGURES``, m), case and variant: per-seed values, p50 and max."""
    table: dict[str, dict] = {name: {} for name in FIGURES}
    for name in cases:
        for variant in variants:
            runs = [run_case(name, variant, s, scenario=scenario, short=short,
                             control=control)['summary'] for s in seeds]
            values = {figure: [r[figure] for r in runs] for figure in FIGURES if figure != 'e_ss'}
            values['e_ss'] = [max(r['steady_state_error']) for r in runs]
            for figure, v in values.items():
                table[figure][(name, variant)] = {'per_seed': dict(zip(seeds, v)),
                                                  'p50': float(np.median(v)),
                                                  'max': float(np.max(v))}
    return {'seeds': list(seeds), 'scenario': scenario, 'short': short,
            'control': dict(control or {}), **table}


def format_table(result: dict[str, Any]) -> str:
    """The ablation as text tables: p50 / max (mm) per case and variant, one per figure."""
    lines = [f"proposed_dz on {result['scenario']} x{result['short']:g}, p50 / max over seeds "
             f"{result['seeds']}, mm; coupling: none | current (shipped) | reference"]
    for figure, title in FIGURES.items():
        variants = list(dict.fromkeys(v for _, v in result[figure]))
        cases = list(dict.fromkeys(c for c, _ in result[figure]))
        lines += ['', title, f"{'disturbance':16s}" + ''.join(f'{v:>18s}' for v in variants)]
        for case in cases:
            cells = [result[figure][(case, v)] for v in variants]
            lines.append(f'{case:16s}' + ''.join(
                f"{1e3 * c['p50']:>11.3f} / {1e3 * c['max']:<4.3f}" for c in cells))
    return '\n'.join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog='python -m segment_lift_ros.tools.ablation',
                                description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--seeds', default='11,12,13', help='comma-separated seeds')
    p.add_argument('--cases', default=','.join(CASES), help='comma-separated cases')
    p.add_argument('--short', type=float, default=0.5, help='shorten factor of the scenario')
    p.add_argument('--ref-gain', type=float, default=None,
                   help='sync_ref_gain of the reference coupling (1/s; default: the core '
                        'default)')
    args = p.parse_args(argv)
    control = {} if args.ref_gain is None else {'sync_ref_gain': args.ref_gain}
    result = ablation(tuple(int(s) for s in args.seeds.split(',')),
                      tuple(args.cases.split(',')), short=args.short, control=control)
    print(format_table(result))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
