"""``segment-lift tune``: one documented tuning procedure for every control method.

    segment-lift tune --method M [--budget 80] [--scenario bench_loaded] [--seed 1]
                      [--eval-seeds 2] [--jobs 2] [--short F] [--write] [--config-dir DIR]
                      [--json FILE]

The baselines get exactly what the proposed method gets (issue "comparison": tuned
honestly, same procedure and budget on the nominal scenario):

* **Runs.** Batch mode (``tools.batch``, bit-identical to a lockstep ROS run) of the
  nominal scenario (default ``bench_loaded``) with the candidate gains overlaid on every
  controller section (``smc_left``, ``smc_right``, ``synchroniser``: the same gains on both
  sides). Each candidate is run with the plant/sensor seeds ``seed, seed+1, …`` (``--eval-seeds``,
  default 2) and its cost is the mean over those runs; the seed also scrambles the Sobol
  sequence. A candidate evaluated on all its seeds is one *evaluation* of the budget.
* **Cost** (mm and s, lower is better), from the analysis tool's metrics (worst case over
  the run's motions)::

      J = max(e_ss_L, e_ss_R) + sync_max + 2·max(final_L, final_R)
          + 0.2·max(0, settling − 3 s) + 1000·[diverged]

  ``settling`` is the larger of the two cylinders'. A cylinder that never settles within
  the motion (e_ss undefined) counts its peak error as e_ss and the motion's length as its
  settling time; a missing final error (no hold) counts the peak error. *Diverged*: peak
  |e| > 30 mm or sync_max > 10 mm (where the lift manager would FAULT) or a non-finite
  displacement; the penalty is added to the cost so diverged candidates still rank.
* **Search space** (:data:`SEARCH_SPACES`): a fixed box per method; a log-uniform
  coordinate where a gain spans decades (all of them here). For a gain that can be switched
  off (``pid_kd``) the box's lower face (coordinate 0, which the bounded Nelder–Mead reaches
  by clipping) is exactly 0 = off, and the defaults' 0 maps there.
* **AFC off** (:data:`FIXED_GAINS`: ``afc_step`` = 0 for every method). The AFC cancels a
  periodic disturbance at ω_d = 10 rad/s; the nominal scenario has none, so it can only
  gain noise there, and a non-zero step size is a slow instability the 30 s nominal run
  does not show: with the phase θ = 0 of the paper, λ = 0.00265 (what a search over
  [1e-3, 10] chose) wound p, q up to their 4 mA bound over the 96 s heavy_full_stroke lift
  (sync 2.2 mm against 0.20 mm with the AFC off); the canceller's phase has to match the
  closed loop's at ω_d (measured −111° to −126°, input-to-position, proposed_dz), which
  moves with load and motion. So the procedure keeps it off rather than tune it on a
  scenario that cannot judge it; ``afc_step``/``afc_phase`` remain parameters.
  The searched gains of the *other* methods that this method's space lacks (e.g. ``phi``
  for ``smc``) are held at ``core.methods.DEFAULTS`` in every candidate and in the tuned
  file (:func:`held_gains`), so no method inherits another's tuned values from the shipped
  params file.
* **Budget** ``B`` (default 80): evaluation 1 is the defaults (``core.methods.DEFAULTS``
  clipped into the box); with ``--warm-start`` (the default) evaluation 2 is the method's
  previously tuned gains (``<config-dir>/tuned/<method>.yaml``, if there is one and it is
  a valid file of that method; needs B ≥ 4), so a re-tuning after a change to the code
  continues from where the last one ended instead of starting again — every method gets the
  same treatment (when every method is re-tuned together, each has had the same number of
  tunings and evaluations); the rest of evaluations 2 … ⌊B/2⌋ are a scrambled Sobol
  sequence
  (``scipy.stats.qmc.Sobol``, seed ``seed``) over the box; the remaining ``B − ⌊B/2⌋`` go to
  Nelder–Mead (``scipy.optimize.minimize``, adaptive, bounds = the box, ``maxfev``) started
  from the best point so far with an initial simplex of steps 0.15 of each (unit-scaled)
  coordinate. The best evaluation of all is the result (so the cost never gets worse than
  the defaults'). Repeated points are not re-run or re-counted.
* **Parallel**: evaluations run on ``--jobs`` processes (default 2; numba compiled in each
  worker before the first run): the Sobol design and the initial simplex in one batch, and
  each Nelder–Mead candidate's seeds side by side.

``--write`` stores ``<config-dir>/tuned/<method>.yaml`` (default the shipped config):
``{method, procedure: {...}, metrics: {...}, params: {smc_left, smc_right, synchroniser}}``,
which ``scenario.method_overlay`` reads.

Python API: :func:`tune` (returns a :class:`TuneResult`), :func:`cost`,
:data:`SEARCH_SPACES`, :func:`tuned_document`.
"""
from __future__ import annotations

import argparse
import datetime as dt
import json
import math
import multiprocessing as mp
import sys
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from segment_lift_ros.core.evaluation import (DIVERGED_ERROR, DIVERGED_SYNC, is_number,
                                              worst_case)
from segment_lift_ros.core.methods import DEFAULTS, METHODS
from segment_lift_ros.tools.analyze import jsonable
from segment_lift_ros.tools.batch import resolve_scenario
from segment_lift_ros.tools.scenario import Scenario, load_scenario

DIVERGED_PENALTY = 1000.0   # added to J (mm units)
SETTLING_ALLOWANCE = 3.0    # s, settling beyond this costs 0.2 per s
SETTLING_WEIGHT = 0.2       # per s
FINAL_WEIGHT = 2.0
SIMPLEX_STEP = 0.15         # initial Nelder–Mead step in unit coordinates

COST_DEFINITION = (
    'J = max(e_ss_L, e_ss_R) + sync_max + 2*max(final_L, final_R) + 0.2*max(0, settling - 3 s) '
    '+ 1000*[diverged] (mm, s; worst case over motions; mean over the evaluation seeds). '
    'Unsettled cylinder: e_ss := peak error, settling := motion length; no hold: final := peak '
    f'error. Diverged: peak |e| > {DIVERGED_ERROR * 1e3:g} mm or sync_max > '
    f'{DIVERGED_SYNC * 1e3:g} mm or non-finite displacement.')


@dataclass(frozen=True)
class Dim:
    """One coordinate of a search space: ``low``..``high`` (``unit``), log or linear."""

    name: str
    low: float
    high: float
    log: bool = True
    unit: str = ''
    off_at_low: bool = False    # coordinate 0 (the box's lower face) means exactly 0 = off

    def value(self, u: float) -> float:
        """Unit coordinate ``u`` ∈ [0, 1] -> gain."""
        u = min(max(float(u), 0.0), 1.0)
        if self.off_at_low and u == 0.0:
            return 0.0
        if self.log:
            lo, hi = math.log(self.low), math.log(self.high)
            return float(math.exp(lo + u * (hi - lo)))
        return float(self.low + u * (self.high - self.low))

    def coordinate(self, value: float) -> float:
        """Gain -> unit coordinate (clipped into the box)."""
        if self.off_at_low and float(value) <= 0.0:
            return 0.0
        value = min(max(float(value), self.low), self.high)
        if self.log:
            lo, hi = math.log(self.low), math.log(self.high)
            return (math.log(value) - lo) / (hi - lo)
        return (value - self.low) / (self.high - self.low)

    def describe(self) -> dict[str, Any]:
        doc = {'low': self.low, 'high': self.high, 'scale': 'log' if self.log else 'linear',
               'unit': self.unit}
        if self.off_at_low:
            doc['at_low'] = 'exactly 0 (off)'
        return doc


_C1 = Dim('c1', 1.0, 3000.0, unit='1/s^2')
_C2 = Dim('c2', 1.0, 300.0, unit='1/s')
_OBSERVER = Dim('observer_bandwidth', 5.0, 200.0, unit='rad/s')
_K0 = Dim('k0', 0.1, 1.0e5, unit='mm/s^3')
_K1 = Dim('k1', 0.1, 1.0e5, unit='mm/s^3')

SEARCH_SPACES: dict[str, tuple[Dim, ...]] = {
    'pid': (Dim('pid_kp', 0.1, 100.0, unit='A/m'),
            Dim('pid_ki', 0.01, 100.0, unit='A/(m*s)'),
            Dim('pid_kd', 1.0e-5, 1.0, unit='A*s/m', off_at_low=True)),
    'smc': (_C1, _C2,
            Dim('smc_epsilon', 0.1, 1.0e6, unit='mm/s^3'),
            Dim('smc_rate', 0.1, 1000.0, unit='1/s'),
            _OBSERVER),
    'proposed': (_C1, _C2, _K0, _K1,
                 Dim('phi', 0.01, 100.0, unit='mm/s^2'),
                 _OBSERVER,
                 Dim('sync_gain', 1.0e-5, 4.0e-3, unit='A/mm')),
}
SEARCH_SPACES['proposed_dz'] = SEARCH_SPACES['proposed']


# --- cost ---------------------------------------------------------------------------------

def cost(result: dict[str, Any]) -> tuple[float, dict[str, Any]]:
    """J of one analysed run (``batch_metrics`` / ``analyze_bags`` dict); (J, parts in mm, s).

    The figures are :func:`core.evaluation.worst_case`'s (its substitutions and divergence
    rule)."""
    w = worst_case(result)
    parts = {'e_ss_mm': 1e3 * max(w['e_ss']), 'sync_max_mm': 1e3 * w['sync'],
             'final_mm': 1e3 * max(w['final']), 'settling_s': max(w['settling']),
             'diverged': w['diverged']}
    terms = [parts['e_ss_mm'], parts['sync_max_mm'], FINAL_WEIGHT * parts['final_mm'],
             SETTLING_WEIGHT * max(0.0, parts['settling_s'] - SETTLING_ALLOWANCE)]
    j_value = sum(t if math.isfinite(t) else 1.0e4 for t in terms)
    if w['diverged']:
        j_value += DIVERGED_PENALTY
    return float(j_value), parts


# Gains no method searches, pinned in every candidate and tuned file (see the module doc).
FIXED_GAINS: dict[str, float] = {'afc_step': 0.0}


def held_gains(method: str) -> dict[str, float]:
    """Searched gains of any method outside ``method``'s space, at ``core.methods.DEFAULTS``,
    and :data:`FIXED_GAINS`."""
    own = {d.name for d in SEARCH_SPACES[method]}
    every = {d.name for space in SEARCH_SPACES.values() for d in space}
    held = {name: float(DEFAULTS[name]) for name in sorted(every - own)}
    return {**held, **FIXED_GAINS}


def gains_overlay(method: str, gains: dict[str, float]) -> dict[str, dict[str, Any]]:
    """The overlay a candidate runs with, and the ``params`` a tuned file stores: the gains
    plus :func:`held_gains`, the same on smc_left, smc_right and the synchroniser."""
    values = {**held_gains(method), **{k: float(v) for k, v in gains.items()}}
    return {node: dict(values) for node in ('smc_left', 'smc_right', 'synchroniser')}


def _metrics_of(result: dict[str, Any]) -> dict[str, Any]:
    s = result['summary']

    def mm(v):
        return round(1e3 * v, 4) if is_number(v) else None

    def sec(v):
        return round(v, 3) if is_number(v) else None

    return {'e_ss_left_mm': mm(s['steady_state_error'][0]),
            'e_ss_right_mm': mm(s['steady_state_error'][1]),
            'sync_max_mm': mm(s['sync_max']), 'sync_rms_mm': mm(s['sync_rms']),
            'final_left_mm': mm(s['final_error'][0]), 'final_right_mm': mm(s['final_error'][1]),
            'settling_left_s': sec(s['settling_time'][0]),
            'settling_right_s': sec(s['settling_time'][1]),
            'peak_left_mm': mm(s['peak_error'][0]), 'peak_right_mm': mm(s['peak_error'][1])}


# --- worker side --------------------------------------------------------------------------

def _warm_numba() -> None:
    """Compile (or load from cache) the plant kernels in this process before timing runs."""
    from segment_lift_ros.core.batch import simulate
    from segment_lift_ros.tools.batch import node_params_of
    scenario = load_scenario('bench_loaded')
    simulate(node_params_of(scenario), [], 0.02)


def _job(args: tuple) -> dict[str, Any]:
    scenario, method, gains, seed = args
    from segment_lift_ros.tools.batch import batch_metrics
    overlay = {'all_controllers': {'method': method}, **gains_overlay(method, gains)}
    try:
        result = batch_metrics(scenario, None, overlay, seed)
    except (FloatingPointError, ValueError, ZeroDivisionError, OverflowError) as err:
        return {'seed': seed, 'cost': DIVERGED_PENALTY + 1.0e4, 'parts': {'error': str(err)},
                'metrics': {}, 'wall_time': 0.0, 'sim_time': 0.0}
    j_value, parts = cost(result)
    return {'seed': seed, 'cost': j_value, 'parts': parts, 'metrics': _metrics_of(result),
            'wall_time': result['wall_time'], 'sim_time': result['sim_time']}


# --- the procedure ------------------------------------------------------------------------

@dataclass
class Evaluation:
    index: int
    stage: str                    # 'defaults' | 'sobol' | 'nelder-mead'
    gains: dict[str, float]
    cost: float
    runs: list[dict[str, Any]]


@dataclass
class TuneResult:
    method: str
    scenario: str
    seed: int
    seeds: list[int]
    budget: int
    space: tuple[Dim, ...]
    evaluations: list[Evaluation] = field(default_factory=list)
    wall_time: float = 0.0
    sim_time: float = 0.0
    warm_start: bool = False

    @property
    def best(self) -> Evaluation:
        return min(self.evaluations, key=lambda e: (e.cost, e.index))

    @property
    def start(self) -> Evaluation:
        return self.evaluations[0]


class _BudgetSpent(Exception):
    pass


class _Evaluator:
    """Counts evaluations, caches points, runs batches on the pool."""

    def __init__(self, method: str, scenario: Scenario, seeds: list[int], space, budget: int,
                 pool, result: TuneResult, log) -> None:
        self.method, self.scenario, self.seeds = method, scenario, seeds
        self.space, self.budget, self.pool = space, budget, pool
        self.result, self.log = result, log
        self.cache: dict[tuple, float] = {}

    def gains(self, u: np.ndarray) -> dict[str, float]:
        return {d.name: d.value(x) for d, x in zip(self.space, u)}

    @staticmethod
    def key(u: np.ndarray) -> tuple:
        return tuple(np.round(np.clip(np.asarray(u, dtype=float), 0.0, 1.0), 12))

    def batch(self, points: list[np.ndarray], stage: str | list[str]) -> list[float]:
        """Evaluate the new points among ``points`` (within the budget) in one parallel map."""
        stages = [stage] * len(points) if isinstance(stage, str) else list(stage)
        todo, todo_stages = [], []
        for u, name in zip(points, stages):
            k = self.key(u)
            if k not in self.cache and k not in [self.key(p) for p in todo]:
                todo.append(np.asarray(u, dtype=float))
                todo_stages.append(name)
        todo = todo[:max(0, self.budget - len(self.result.evaluations))]
        jobs = [(self.scenario, self.method, self.gains(u), s) for u in todo for s in self.seeds]
        runs = (list(self.pool.map(_job, jobs)) if self.pool is not None
                else [_job(j) for j in jobs])
        n = len(self.seeds)
        for i, u in enumerate(todo):
            chunk = runs[i * n:(i + 1) * n]
            value = float(np.mean([r['cost'] for r in chunk]))
            self.cache[self.key(u)] = value
            ev = Evaluation(len(self.result.evaluations) + 1, todo_stages[i], self.gains(u),
                            value, chunk)
            self.result.evaluations.append(ev)
            self.result.sim_time += sum(r['sim_time'] for r in chunk)
            self.log(ev, self.result.best.cost)
        return [self.cache.get(self.key(u), math.inf) for u in points]

    def __call__(self, u: np.ndarray) -> float:
        k = self.key(u)
        if k in self.cache:
            return self.cache[k]
        if len(self.result.evaluations) >= self.budget:
            raise _BudgetSpent
        return self.batch([u], 'nelder-mead')[0]


def worker_pool(jobs: int):
    """``jobs`` worker processes for batch runs (None for ``jobs <= 1``).

    A ``concurrent.futures.ProcessPoolExecutor`` (a worker that dies raises BrokenProcessPool
    instead of hanging the map) on the ``forkserver`` start method: workers fork from a clean
    server process, never from a parent that may hold rclpy/DDS threads (forking those
    crashes the child). tools.batch is preloaded in the server and each worker loads
    the numba kernels before its first run.
    """
    if jobs <= 1:
        return None
    from concurrent.futures import ProcessPoolExecutor
    if 'forkserver' in mp.get_all_start_methods():
        ctx = mp.get_context('forkserver')
        ctx.set_forkserver_preload(['segment_lift_ros.tools.batch'])
    else:
        ctx = mp.get_context('spawn')
    return ProcessPoolExecutor(max_workers=jobs, mp_context=ctx, initializer=_warm_numba)


def previous_gains(method: str, config_dir: str | Path | None = None) -> dict[str, float] | None:
    """The searched gains of ``method``'s tuned file (``smc_left`` section), None if none.

    A file that cannot serve as a warm start — unreadable YAML, written for another method,
    a searched gain missing or not a finite number — is reported on stderr and ignored (the
    tuning then runs without a warm start), never fatal.
    """
    from segment_lift_ros.paths import config_dir as shipped
    path = Path(config_dir if config_dir is not None else shipped()) / 'tuned' / f'{method}.yaml'
    if not path.is_file():
        return None
    try:
        doc = yaml.safe_load(path.read_text())
        if not isinstance(doc, dict) or doc.get('method') != method:
            raise ValueError(f"not a tuned file of method {method!r}")
        section = doc['params']['smc_left']
        gains = {d.name: float(section[d.name]) for d in SEARCH_SPACES[method]}
        if not all(math.isfinite(v) for v in gains.values()):
            raise ValueError('a gain is not finite')
    except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError) as err:
        print(f'segment-lift tune: warning: {path} ignored as a warm start: {err}',
              file=sys.stderr)
        return None
    return gains


def tune(method: str, budget: int = 80, scenario: Scenario | str = 'bench_loaded', seed: int = 1,
         eval_seeds: int = 2, jobs: int = 2, log=None, warm_start: bool = False,
         config_dir: str | Path | None = None) -> TuneResult:
    """Run the procedure of the module docstring; return every evaluation and the best."""
    from scipy.optimize import minimize
    from scipy.stats import qmc
    if method not in METHODS:
        raise ValueError(f'unknown method {method!r}; known: {METHODS}')
    if budget < 1:
        raise ValueError(f'budget must be >= 1, got {budget}')
    if eval_seeds < 1:
        raise ValueError(f'eval_seeds must be >= 1, got {eval_seeds}')
    sc = resolve_scenario(scenario)
    space = SEARCH_SPACES[method]
    seeds = [int(seed) + i for i in range(eval_seeds)]
    result = TuneResult(method, sc.name, int(seed), seeds, int(budget), space)
    log = log or (lambda ev, best: None)
    started = time.perf_counter()
    pool = worker_pool(jobs)
    try:
        evaluator = _Evaluator(method, sc, seeds, space, budget, pool, result, log)
        dim = len(space)
        start = np.array([d.coordinate(DEFAULTS[d.name]) for d in space])
        n_design = max(1, budget // 2)
        design, stages = [start], ['defaults']
        previous = previous_gains(method, config_dir) if warm_start else None
        if previous is not None and n_design > 1:
            design.append(np.array([d.coordinate(previous[d.name]) for d in space]))
            stages.append('warm-start')
            result.warm_start = True
        if n_design > len(design):
            with warnings.catch_warnings():
                warnings.simplefilter('ignore')      # n need not be a power of 2
                sobol = qmc.Sobol(dim, scramble=True, seed=int(seed)).random(n_design - len(design))
            design += list(sobol)
            stages += ['sobol'] * len(sobol)
        evaluator.batch(design, stages)
        remaining = budget - len(result.evaluations)
        if remaining > 0:
            best = result.best
            x0 = np.array([d.coordinate(best.gains[d.name]) for d in space])
            simplex = [x0]
            for i in range(dim):
                x = x0.copy()
                x[i] = x[i] + SIMPLEX_STEP if x[i] + SIMPLEX_STEP <= 1.0 else x[i] - SIMPLEX_STEP
                simplex.append(x)
            evaluator.batch(simplex, 'nelder-mead')   # in parallel; NM then reads the cache
            try:
                minimize(evaluator, x0, method='Nelder-Mead', bounds=[(0.0, 1.0)] * dim,
                         options={'maxfev': budget * 10, 'initial_simplex': np.array(simplex),
                                  'adaptive': True, 'xatol': 1e-4, 'fatol': 1e-4})
            except _BudgetSpent:
                pass
    finally:
        if pool is not None:
            pool.shutdown(wait=True)
    result.wall_time = time.perf_counter() - started
    return result


# --- output -------------------------------------------------------------------------------

def tuned_document(result: TuneResult) -> dict[str, Any]:
    """The ``config/tuned/<method>.yaml`` content of a tuning result."""
    best = result.best
    per_seed = {int(r['seed']): r['metrics'] for r in best.runs}
    return {
        'method': result.method,
        'procedure': {
            'tool': 'segment-lift tune (segment_lift_ros/tools/tune.py, module docstring)',
            'scenario': result.scenario,
            'seed': result.seed,
            'evaluation_seeds': list(result.seeds),
            'budget': result.budget,
            'cost': COST_DEFINITION,
            'search_space': {d.name: d.describe() for d in result.space},
            'held_at_defaults': held_gains(result.method),
            'design': ('evaluation 1 = core.methods.DEFAULTS clipped into the box; '
                       + ('evaluation 2 = the previously tuned gains of this method (warm '
                          'start); ' if result.warm_start else '')
                       + f'then scrambled Sobol (seed {result.seed}) up to budget//2; then '
                       'Nelder-Mead (scipy, adaptive, bounded, maxfev = the rest) from the '
                       'best; best of all kept'),
            'date': dt.datetime.now().astimezone().isoformat(timespec='seconds'),
            'best_cost': round(best.cost, 6),
            'best_evaluation': best.index,
            'start_cost': round(result.start.cost, 6),
            'evaluations': len(result.evaluations),
            'simulated_s': round(result.sim_time, 1),
            'wall_s': round(result.wall_time, 1),
        },
        'metrics': {'cost_parts': {int(r['seed']): r['parts'] for r in best.runs},
                    'per_seed': per_seed},
        'params': gains_overlay(result.method, best.gains),
    }


def write_tuned(result: TuneResult, config_dir: str | Path | None = None) -> Path:
    from segment_lift_ros.paths import config_dir as shipped
    directory = Path(config_dir) if config_dir is not None else shipped()
    path = directory / 'tuned' / f'{result.method}.yaml'
    path.parent.mkdir(parents=True, exist_ok=True)
    header = (f'# Tuned gains of method {result.method!r}, written by `segment-lift tune`.\n'
              '# Procedure (same for every method): see procedure below and the docstring of\n'
              '# segment_lift_ros/tools/tune.py. Read by scenario.method_overlay().\n')
    path.write_text(header + yaml.safe_dump(jsonable(tuned_document(result)), sort_keys=False))
    return path


def _format_gains(gains: dict[str, float]) -> str:
    return ' '.join(f'{k}={v:.4g}' for k, v in gains.items())


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='segment-lift tune', description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--method', required=True, choices=METHODS)
    p.add_argument('--budget', type=int, default=80, help='evaluations (default %(default)s)')
    p.add_argument('--scenario', default='bench_loaded', help='nominal scenario (name or YAML)')
    p.add_argument('--seed', type=int, default=1, help='Sobol and first plant seed')
    p.add_argument('--eval-seeds', type=int, default=2,
                   help='plant seeds per evaluation: seed, seed+1, ... (default %(default)s)')
    p.add_argument('--jobs', type=int, default=2, help='worker processes (default %(default)s)')
    p.add_argument('--short', type=float, default=None, metavar='F',
                   help='shorten the scenario x F (tests only; 0 < F <= 1)')
    p.add_argument('--write', action='store_true',
                   help='store <config-dir>/tuned/<method>.yaml')
    p.add_argument('--config-dir', type=Path, default=None,
                   help='config directory for --write (default: the shipped config/)')
    p.add_argument('--json', type=Path, default=None, metavar='FILE',
                   help='write every evaluation as JSON')
    p.add_argument('--warm-start', action=argparse.BooleanOptionalAction, default=True,
                   help="evaluate the method's previously tuned gains (tuned/<method>.yaml in "
                        "--config-dir) as evaluation 2 (default: on)")
    p.add_argument('--quiet', action='store_true', help='no line per evaluation')
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        scenario = resolve_scenario(args.scenario, args.short)
    except (FileNotFoundError, ValueError) as err:
        print(f'segment-lift tune: error: {err}', file=sys.stderr)
        return 1

    def log(ev: Evaluation, best: float) -> None:
        if not args.quiet:
            print(f'{ev.index:4d} {ev.stage:<12} J={ev.cost:10.4f} best={best:10.4f}  '
                  f'{_format_gains(ev.gains)}', flush=True)

    try:
        result = tune(args.method, args.budget, scenario, args.seed, args.eval_seeds, args.jobs,
                      log=log, warm_start=args.warm_start, config_dir=args.config_dir)
    except ValueError as err:
        print(f'segment-lift tune: error: {err}', file=sys.stderr)
        return 1
    best = result.best
    print(f'\n{args.method} on {result.scenario}: {len(result.evaluations)} evaluations x '
          f'{len(result.seeds)} seed(s) in {result.wall_time:.1f} s wall '
          f'({result.sim_time:.0f} s simulated = {result.sim_time / result.wall_time:.1f} '
          f'sim s per wall s)')
    print(f'start (defaults) J = {result.start.cost:.4f}; best J = {best.cost:.4f} '
          f'(evaluation {best.index}, {best.stage})')
    print(f'best gains: {_format_gains(best.gains)}')
    for run in best.runs:
        print(f'  seed {run["seed"]}: {run["metrics"]}')
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        doc = {**jsonable(tuned_document(result)),
               'history': [{'index': e.index, 'stage': e.stage, 'cost': e.cost, 'gains': e.gains,
                            'runs': e.runs} for e in result.evaluations]}
        args.json.write_text(json.dumps(jsonable(doc), indent=2) + '\n')
        print(f'history written to {args.json}')
    if args.write:
        path = write_tuned(result, args.config_dir)
        print(f'tuned gains written to {path}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
