"""The comparison issue's targets for the proposed method with dead-zone compensation.

One test per target row: the scenario runs in lockstep (all nodes, one process, recorded to a
bag) and the bag is analysed with the analysis tool, as the targets are stated. A target the
method does not reach yet is an ``xfail(strict=True)`` carrying the figure reached, so the
suite says so plainly and turns red the day it is reached (then drop the mark). The sweep
row runs in batch mode (bit-identical to lockstep, tested in test_suite_lockstep).
"""
from __future__ import annotations

import math

import pytest

pytestmark = [pytest.mark.slow]

FULL = {'e_ss': 0.5e-3, 'sync': 0.5e-3, 'final': 0.1e-3, 'settling': 3.0}
SLOW = {'e_ss': 1.0e-3, 'sync': 1.0e-3, 'final': 0.3e-3, 'settling': 5.0}
TARGETS = {
    'paper_sim': FULL, 'bench_unloaded': FULL, 'bench_loaded': FULL,
    'compound_unloaded': FULL, 'compound_loaded': FULL, 'heavy_full_stroke': FULL,
    'slow_sensor': SLOW,
}
# Figures reached (lockstep, seed of the params file) where a target is not met; see the
# comparison report. Keep the reason exact: it is what the closing note quotes.
NOT_MET: dict[str, str] = {}   # every row met (lockstep compare 2026-12-14, README)


def _params(scenario):
    marks = [pytest.mark.ros]
    if scenario in NOT_MET:
        marks.append(pytest.mark.xfail(strict=True, reason=NOT_MET[scenario]))
    return pytest.param(scenario, marks=marks, id=scenario)


def _worst(values) -> float:
    values = [float('nan') if v is None else float(v) for v in values]
    return math.inf if any(math.isnan(v) for v in values) else max(values)


@pytest.mark.parametrize('scenario', [_params(name) for name in TARGETS])
def test_proposed_dz_meets_the_target_row(scenario, ros_env, tmp_path):
    from segment_lift_ros.tools.analyze import analyze_bags
    from segment_lift_ros.tools.launcher import RunConfig, run
    from segment_lift_ros.tools.scenario import load_scenario, method_overlay

    bag = tmp_path / scenario
    suite, orchestrator = run(RunConfig(scenario=load_scenario(scenario), single_process=True,
                                        bag_dir=bag, overrides=method_overlay('proposed_dz')))
    assert not orchestrator.refusals
    result = analyze_bags([str(bag)])[0]
    target = TARGETS[scenario]
    motion = result['motions'][-1]
    reached = {'e_ss': _worst(motion['steady_state_error']), 'sync': float(motion['sync_max']),
               'final': _worst(motion['final_error']),
               'settling': _worst(motion['settling_time'])}
    missed = {k: v for k, v in reached.items() if not v <= target[k]}
    assert not missed, f'{scenario}: reached {reached}, targets {target}'


SWEEP_NOT_MET = ''


@pytest.mark.xfail(bool(SWEEP_NOT_MET), strict=True, reason=SWEEP_NOT_MET or 'met')
def test_sweep_p95_of_e_ss_and_sync_within_one_millimetre(tmp_path):
    from segment_lift_ros.tools.sweep import run_sweep
    doc = run_sweep(draws=60, method='proposed_dz', seed=0, jobs=2, out=tmp_path,
                    log=lambda *a: None)
    p = doc['percentiles']
    assert p['e_ss_mm']['p95'] <= 1.0 and p['sync_max_mm']['p95'] <= 1.0, p
