"""Online identification in the closed loop on a plant the suite was not tuned on (issue 10,
item 3): the velocity gain from steady motion with the reference as instrument, the dead zone
kept out, the structure chosen by BIC, the adaptation guards and the fallback.

The unseen plant: 3.3 t, 0.15 m off centre; transport delay 25 ms left / 20 ms right, spool
lag 30 / 20 ms, valve gain ×1.6 left / ×0.6 right lifting, dead zones 10 % / 6 %. Its true
velocity gain per ampere beyond the dead zone is K = Q_r g / (A_rod (I_r − w)) (the valve's
opening is (|i| − w)/(I_r − w), core/hydraulics.py): 14.37 left, 5.16 right, against the
nominal 8.8 m/(s·A). Measured (seed 1, one 7 mm/s lift, dead zones as commissioned): 14.44
and 5.09 m/(s·A) after commissioning, 14.15 and 5.06 with the true widths: within 2.5 %.
Tolerance 5 %.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from segment_lift_ros.core.adaptation import AdaptationGuard
from segment_lift_ros.core.batch import BatchRun
from segment_lift_ros.core.hydraulics import PlantParams
from segment_lift_ros.core.identification import (ArxStructure, EstimatorConfig,
                                                  MotionGainConfig, MotionGainEstimator,
                                                  select_structure)
from segment_lift_ros.core.stages import ControllerStage
from segment_lift_ros.core.stages.identifier import IdentifierStage, stage_from_parameters
from segment_lift_ros.tools.batch import node_params_of
from segment_lift_ros.tools.scenario import load_scenario, merge_overlays

UNSEEN = dict(valve_delay=[0.025, 0.02], valve_gain_extend=[1.6, 0.6],
              valve_gain_retract=[1.4, 0.7], spool_tau=[0.03, 0.02], dead_zone=[0.10, 0.06])
TOLERANCE = 0.05


def true_gain(params: PlantParams) -> np.ndarray:
    """K (m/(s·A) beyond the dead zone) of each valve lifting (module docstring)."""
    widths = params.dead_zones('extend')
    return np.array([params.rated_flow[i] * params.valve_gain_extend[i]
                     / (params.area_rod * params.rated_current * (1.0 - widths[i]))
                     for i in range(2)])


def closed_loop_run(script: list, duration: float, identifier: dict, seed: int = 1):
    """bench_loaded's params (shipped gains, adaptation on by default) on the unseen plant."""
    params = node_params_of(load_scenario('bench_loaded'), merge_overlays(
        {'plant': {'hydraulics': UNSEEN, 'seed': seed}, 'identifier': identifier}))
    run = BatchRun(params, script, duration, identify=True)
    run.run()
    plant = PlantParams.from_dict(params['plant']['hydraulics'])
    return run, true_gain(plant), plant


ONE_LIFT = [{'at': 0.3, 'action': 'enable'}, {'at': 1.0, 'action': 'move',
                                              'positions': [0.14, 0.14]}]


def commissioned_widths(plant: PlantParams, error: float = 0.0) -> dict:
    """The identifier's dead zones as commissioning writes them (A), off by ``error`` A."""
    widths = np.array(plant.dead_zones('extend')) * plant.rated_current + error
    return {'dead_zone_left': float(widths[0]), 'dead_zone_right': float(widths[1])}


def test_identification_converges_in_closed_loop_on_a_delayed_plant_and_is_adopted():
    plant = PlantParams.from_dict({'segment_mass': 3300.0, 'com_offset': 0.15, **UNSEEN})
    # One speed: the gain is as good as the width (a width 0.05 mA high, commissioning's
    # spread over 12 seeds, gives +9.5 % on the left valve, whose 7 mm/s need only 0.49 mA
    # beyond its dead zone); the next test removes that dependence with two speeds.
    run, truth, _ = closed_loop_run(ONE_LIFT, 24.0, commissioned_widths(plant))
    loop = run.loop
    assert loop.identifier is not None, 'adaptation is on by default: the loop identifies'
    verdicts = loop.identifier.check()
    for i, verdict in enumerate(verdicts):
        assert verdict.valid, verdict.reason
        assert (verdict.direction, verdict.basis) == ('extend', 'one speed')
        assert verdict.gain == pytest.approx(truth[i], rel=TOLERANCE)
        # the structure is chosen from the data: some delay beyond one sample (the plant's
        # dead time of delay + lag is 4-6 samples, the filter adds its own)
        assert verdict.delay >= 2 and verdict.order >= 0
    adopted = {side: [t for _, s, outcome, t in loop.adaptation_log
                      if s == side and outcome == 'adopted'] for side in ('left', 'right')}
    for i, stage in enumerate(loop.sides):
        assert adopted[stage.side], f'smc_{stage.side} never adopted a model'
        model = stage.controller.model
        gain = model.bb0 / model.aa1 / stage.demand_factor
        assert gain == pytest.approx(truth[i], rel=TOLERANCE)
        assert abs(gain / 8.8 - 1.0) > 0.4          # unlike the nominal model's gain


def test_two_lift_speeds_make_the_gain_independent_of_the_dead_zone_width():
    plant = PlantParams.from_dict({'segment_mass': 3300.0, 'com_offset': 0.15, **UNSEEN})
    two_speeds = [{'at': 0.3, 'action': 'enable'},
                  {'at': 1.0, 'action': 'move', 'positions': [0.07, 0.07],
                   'time_from_start': 10.0},                        # 7 mm/s
                  {'at': 12.0, 'action': 'move', 'positions': [0.21, 0.21],
                   'time_from_start': 10.0}]                        # 14 mm/s
    wrong = commissioned_widths(plant, 0.2e-3)                      # both widths 0.2 mA high
    run, truth, _ = closed_loop_run(two_speeds, 23.0, wrong)
    for i, side in enumerate(run.loop.identifier.sides.values()):
        gain, how = side.estimator.gain('extend')
        assert how == 'speeds'
        assert gain == pytest.approx(truth[i], rel=TOLERANCE)
    # the same width error with one speed: the ratio is off by 0.2 mA / mean(ue)
    run, truth, _ = closed_loop_run(ONE_LIFT, 24.0, wrong)
    errors = [side.estimator.gain('extend')[0] / truth[i] - 1.0
              for i, side in enumerate(run.loop.identifier.sides.values())]
    assert max(abs(e) for e in errors) > 0.2


def test_structure_search_recovers_delay_order_and_gain_of_a_known_velocity_model():
    rng = np.random.default_rng(3)
    n, delay, pole, gain = 3000, 4, 0.7, 9.0                     # v in m/s, ue in A
    ue = np.repeat(rng.uniform(2e-4, 1.5e-3, n // 20 + 1), 20)[:n]
    v, noise = np.zeros(n), 2e-4 * rng.standard_normal(n)       # equation error (ARX)
    for k in range(delay, n):
        v[k] = pole * v[k - 1] + gain * (1 - pole) * ue[k - delay] + noise[k]
    choice = select_structure(v, ue, np.ones(n, bool), max_delay=10, max_order=2)
    assert (choice.delay, choice.order) == (delay, 1)
    assert choice.gain == pytest.approx(gain, rel=0.02)


def test_excitation_check_holds_a_gain_back_until_steady_motion_beyond_the_dead_zone():
    est = MotionGainEstimator(MotionGainConfig(min_samples=100, settle=0.5), (0.003, 0.003))
    for k in range(400):                                  # holding: current in the dead zone
        est.step(k * 0.01, 0.1, 0.002 * (-1) ** k, 0.0, 0.0)
    assert math.isnan(est.gain('extend')[0]) and est.steady == 0
    y = 0.1
    for k in range(400, 700):                             # 7 mm/s at 0.5 mA beyond: K = 14
        y += 0.007 * 0.01
        est.step(k * 0.01, y, 0.0035, 0.007, 0.0)
    gain, how = est.gain('extend')
    assert gain == pytest.approx(14.0, rel=1e-6) and how == 'one speed'
    assert est.steady == 700 - 400 - 50 - 1               # after the 0.5 s settle time


def counts_of(stage: IdentifierStage) -> list[int]:
    values = list(stage.counts.values())
    for side in stage.sides.values():
        est = side.estimator
        values += ([est.samples, est.steady, est.dead_zone_samples] if stage.method == 'motion'
                   else [est.learnt_samples, est.state.gated, est.state.outliers])
        values.append(side.published)
    return values


@pytest.mark.parametrize('method', ['motion', 'improved'])
def test_status_counters_never_go_negative_through_gaps_resets_and_lost_commands(method):
    stage = stage_from_parameters({'method': method, 'min_samples': 50, 'min_steady': 50,
                                   'publish_period': 0.2}, {})
    rng = np.random.default_rng(0)
    stamp, y = 0, np.zeros(2)
    seen = []
    for k in range(3000):
        stamp += 10_000_000 * (5 if k % 700 == 350 else 1)          # gaps
        if k % 1100 == 1000:
            stamp -= 2_000_000_000                                  # time goes back
        y = y + 7e-5 + 1e-5 * rng.standard_normal(2)
        stage.reference(stamp, np.full(2, 0.007), np.zeros(2))
        stage.measurement(stamp, y.copy())
        if k % 13:                                                  # some commands lost
            stage.command(stamp, np.full(2, 0.0037) + 1e-4 * rng.standard_normal(2))
        if stage.take_due() is not None:
            for verdict in stage.check():
                assert not verdict.reason.startswith('-'), verdict.reason
        seen.append(min(counts_of(stage)))
    assert min(seen) >= 0
    assert stage.counts['gaps'] > 0 and stage.counts['time_resets'] > 0


def nominal_stage() -> ControllerStage:
    return ControllerStage({'method': 'proposed_dz'}, 'left')


def gain_model(gain: float) -> np.ndarray:
    stage = IdentifierStage('motion', EstimatorConfig(ArxStructure()), np.zeros(2))
    return stage.gain_model(gain)


def controller_gain(stage: ControllerStage) -> float:
    model = stage.controller.model
    return model.bb0 / model.aa1 / stage.demand_factor


def test_adoption_is_rate_limited_bounded_and_falls_back_to_the_nominal_model():
    stage = nominal_stage()
    guard = AdaptationGuard(max_gain_step=0.25, fallback_after=3)
    assert controller_gain(stage) == pytest.approx(8.8)
    assert guard.offer(stage, gain_model(20.0))[0] == 'adopted'     # 8.8 -> 20: one step
    assert controller_gain(stage) == pytest.approx(8.8 * 1.25)
    assert guard.offer(stage, gain_model(20.0))[0] == 'adopted'
    assert controller_gain(stage) == pytest.approx(8.8 * 1.25 ** 2)
    # out of the bounds (nominal × 3): kept out, the present model stays ...
    for _ in range(2):
        outcome, text = guard.offer(stage, gain_model(40.0))
        assert outcome == 'rejected' and 'kept out' in text
        assert controller_gain(stage) == pytest.approx(8.8 * 1.25 ** 2)
    # ... until the third in a row: back to the nominal model
    outcome, text = guard.offer(stage, gain_model(40.0))
    assert outcome == 'fallback' and 'nominal' in text
    assert controller_gain(stage) == pytest.approx(8.8)
    assert guard.counts == dict(offered=5, adopted=2, rejected=3, fallbacks=1)
    # commissioning bounds: a gain inside nominal × 3 but outside them is refused too
    bounded = AdaptationGuard(gain_min=7.0, gain_max=11.0)
    assert bounded.offer(stage, gain_model(12.0))[0] == 'rejected'
    assert bounded.offer(stage, gain_model(10.0))[0] == 'adopted'
    assert controller_gain(stage) == pytest.approx(10.0)


def test_adaptation_is_on_by_default_and_off_means_no_identifier_in_the_loop():
    params = node_params_of(load_scenario('bench_loaded'))
    assert BatchRun(params, ONE_LIFT, 1.0, identify=True).loop.identifier is not None
    # without an identifier (as the launcher runs bench_loaded) the loop is the plain one
    assert BatchRun(params, ONE_LIFT, 1.0).loop.identifier is None
    off = node_params_of(load_scenario('bench_loaded'), {'smc_left': {'adaptive': False},
                                                          'smc_right': {'adaptive': False}})
    loop = BatchRun(off, ONE_LIFT, 1.0, identify=True).loop
    assert loop.identifier is None and loop.adaptation == {}
