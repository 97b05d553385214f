"""The wide plant family (tools/family_sweep.py): draws, their mapping onto the plant, one
commissioning + lift per draw with the shipped defaults, choose/report sets; and the
commissioned comparison (tools/commissioned.py, compare's winners)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from segment_lift_ros.core.batch import BatchRun
from segment_lift_ros.tools import family_sweep as F
from segment_lift_ros.tools.batch import node_params_of, resolve_scenario
from segment_lift_ros.tools.compare import winners


def test_family_draws_are_reproducible_and_cover_the_issue_ranges():
    a = F.make_family_draws(300, seed=5)
    assert a == F.make_family_draws(300, seed=5) and a != F.make_family_draws(300, seed=6)
    r = F.FAMILY
    pairs = {'valve_gain_extend': 'valve_gain', 'valve_gain_retract': 'valve_gain',
             'dead_zone_extend': 'dead_zone', 'dead_zone_retract': 'dead_zone',
             'valve_delay': 'valve_delay', 'spool_tau': 'spool_tau',
             'friction_factor': 'friction_factor', 'leakage_factor': 'leakage_factor'}
    for d in a:
        for key, family in pairs.items():
            assert all(r[family]['low'] <= v <= r[family]['high'] for v in d[key]), key
        for key in ('stiffness', 'segment_mass', 'load_split', 'noise_factor'):
            assert r[key]['low'] <= d[key] <= r[key]['high'], key
        assert d['sensor_rate'] in (10, 100)
    # both rates, both extremes of the valve gain reached, per valve and direction independent
    assert 0.35 < np.mean([d['sensor_rate'] == 10 for d in a]) < 0.65
    gains = np.array([d['valve_gain_extend'] + d['valve_gain_retract'] for d in a])
    assert gains.min() < 0.35 and gains.max() > 1.8
    assert np.mean(gains[:, 0] == gains[:, 2]) == 0.0


def test_a_family_draw_reaches_the_plant_per_valve_and_direction():
    sc = resolve_scenario(F.SCENARIO)
    base = F.nominal(sc)
    draw = F.make_family_draws(1, seed=3)[0]
    draw.update(valve_gain_extend=[0.3, 2.0], valve_gain_retract=[1.5, 0.5],
                dead_zone_extend=[0.0, 0.15], dead_zone_retract=[0.12, 0.03],
                valve_delay=[0.04, 0.0], spool_tau=[0.005, 0.04], stiffness=0.5,
                sensor_rate=10)
    params = node_params_of(sc, F.family_overrides(draw, base, {'sync_mode': 'reference'}))
    loop = BatchRun(params, sc.script, sc.duration).loop
    plant = loop.plant.params
    assert plant.valve_gain_extend == pytest.approx([0.3, 2.0])
    assert plant.valve_gain_retract == pytest.approx([1.5, 0.5])
    assert plant.dead_zones('extend') == pytest.approx([0.0, 0.15])
    assert plant.dead_zones('retract') == pytest.approx([0.12, 0.03])
    assert plant.valve_delay == pytest.approx([0.04, 0.0])
    assert plant.spool_tau == pytest.approx([0.005, 0.04])
    assert plant.bulk_modulus == pytest.approx(0.5 * base['bulk_modulus'])
    assert loop.sensor.params.sample_period == pytest.approx(0.1)
    assert params['smc_left']['sync_mode'] == 'reference'           # the variant's keys
    # nothing of the draw reaches the controllers: only commissioning will tell them
    assert 'dead_zone_left' not in F.family_overrides(draw, base).get('all_controllers', {})


def test_commissioning_on_a_hold_that_twisted_leaves_the_segment_level_at_the_held_pose():
    """Wide-family plant (seed 100, draw 8: 4.2 t, the right valve 0.2 mA extending and 5.6 mA
    retracting overlap): the untuned loop lets the hold twist by ~2 mm in the first second.
    Commissioning must hand the lift back at the pose it was told to hold, level, or the whole
    twist is sync error of the next lift (it was: 3.2 mm)."""
    sc = resolve_scenario(F.SCENARIO)
    draw = F.make_family_draws(9, seed=100)[8]
    params = node_params_of(sc, F.family_overrides(draw, F.nominal(sc)))
    runner = BatchRun(params, [{'at': 1.0, 'action': 'commission'}], 40.0)
    arrays = runner.run()
    t, r, y = arrays['t'], np.asarray(arrays['r']), np.asarray(arrays['y_true'])
    assert len(runner.commissioning) == 1 and not runner.faults
    start = np.searchsorted(t, 1.0)
    assert abs(y[start, 0] - y[start, 1]) > 1e-3            # m: the hold had twisted
    np.testing.assert_allclose(r[-1], r[start], atol=1e-9)   # held at the pose it was given
    assert abs(r[-1, 0] - r[-1, 1]) < 5e-5
    assert abs(y[-1, 0] - y[-1, 1]) < 4e-4                   # m: level again, 10 s later
    assert np.max(np.abs(y[-1] - r[-1])) < 4e-4


def test_a_10_hz_family_plant_holds_30_s_after_its_lift_without_chattering_the_coil():
    """Wide-family plant 7 of seed 100 (10 Hz sensor, 4.1 t): after commissioning and the lift,
    a 30 s hold reverses neither valve more than once a second (issue 10; the commissioned
    hold band, 0.2 mm behind a slow sensor: with the 100 Hz band of 0.1 mm the right valve
    reversed 3.4 times a second)."""
    sc = resolve_scenario(F.SCENARIO)
    draw = F.make_family_draws(8, seed=100)[7]
    assert draw['sensor_rate'] == 10
    params = node_params_of(sc, F.family_overrides(draw, F.nominal(sc)))
    script = [s for s in sc.script if s['action'] != 'end']
    runner = BatchRun(params, script, 118.0)                 # the lift ends at ≈ 78 s
    arrays = runner.run()
    assert len(runner.commissioning) == 1 and not runner.faults
    t, u = arrays['t'], np.asarray(arrays['u'])
    hold = t >= t[-1] - 30.0
    for side in range(2):
        sign = np.sign(u[hold, side])
        sign = sign[sign != 0]
        assert np.count_nonzero(sign[1:] != sign[:-1]) / 30.0 <= 1.0, side


def test_a_pinned_variant_key_survives_the_commissioning_overlay():
    """The sweep's variants pin their keys: the smooth hold (hold hysteresis 0) stays off after
    commissioning, which writes 1 mA for a commissioned machine; unpinned, the overlay wins."""
    sc = resolve_scenario(F.SCENARIO)
    draw = F.make_family_draws(1, seed=100)[0]
    variant = F.VARIANTS['smooth_hold']
    params = node_params_of(sc, F.family_overrides(draw, F.nominal(sc), variant))
    script = [{'at': 1.0, 'action': 'commission'}]
    for pinned, expected in ((variant, 0.0), (None, 1e-3)):
        runner = BatchRun(params, script, 32.0, pinned=pinned)
        runner.run()
        assert len(runner.commissioning) == 1
        assert runner.loop.valve.params['dead_zone_hold_hysteresis'] == expected
        for stage in runner.loop.sides:
            assert stage.params['dead_zone_hold_hysteresis'] == expected


def test_short_family_sweep_commissions_each_plant_then_lifts_it(tmp_path):
    doc = F.run_family(1, choose_seed=11, report_seed=12, variants=('shipped',), jobs=1,
                       out=tmp_path, log=lambda *_: None)
    for name in ('choose', 'report'):
        rows = doc['sets'][name]['variants']['shipped']['rows']
        assert len(rows) == 1
        m = rows[0]['metrics']
        assert m['commissioned'] == 1 and m['moved'] == 1 and m['faults'] == 0
        assert not m['diverged'] and math.isfinite(m['sync_max_mm'])
        assert m['sync_max_mm'] < 5.0 and m['e_ss_mm'] < 5.0          # mm: it did lift
        assert 15.0 < rows[0]['commissioning'][0]['duration'] < 54.0  # s of machine time
    assert set(doc['choose_scores']) == {'shipped'} and doc['chosen'] == 'shipped'
    md = (tmp_path / 'family_sweep.md').read_text()
    assert 'Chosen on the choose set' in md and '| e_ss_mm |' in md


def test_the_eligible_variant_of_the_lowest_choose_score_is_chosen_a_tie_to_the_first():
    assert F.choose({'shipped': 1.2, 'reference_coupling': 1.0}) == 'reference_coupling'
    assert F.choose({'shipped': math.inf, 'reference_coupling': 3.0}) == 'reference_coupling'
    assert F.choose({'shipped': 0.8, 'reference_coupling': 0.8}) == 'shipped'
    assert F.choose({'reference_coupling': 0.8, 'shipped': 0.8}) == 'reference_coupling'
    # the smooth hold is reported, never chosen: it chatters while holding
    assert F.choose({'shipped': 1.2, 'smooth_hold': 0.9}) == 'shipped'
    with pytest.raises(ValueError):
        F.choose({'smooth_hold': 0.5})
    with pytest.raises(ValueError):
        F.choose({})


def test_winners_rank_completed_runs_and_give_the_runner_up_ratio():
    rows = {'pid': {'sync_max': 0.8, 'e_ss': [1.0, 1.5], 'final': [0.1, 0.2]},
            'smc': {'sync_max': 0.1, 'e_ss': [3.0, 0.2], 'final': [0.05, 0.04],
                    'fault_at': 2.0},
            'proposed_dz': {'sync_max': 0.2, 'e_ss': [0.3, 0.5], 'final': [0.02, None]}}
    w = winners(rows)
    assert w['sync_max'] == {'method': 'proposed_dz', 'value': 0.2, 'runner_up': 'pid',
                             'ratio': pytest.approx(4.0)}               # smc faulted
    assert w['e_ss']['method'] == 'proposed_dz' and w['e_ss']['ratio'] == pytest.approx(3.0)
    assert w['final']['method'] == 'proposed_dz'


def test_commissioned_overlay_of_a_scenario_machine_is_shared_by_every_method():
    from segment_lift_ros.tools.commissioned import commission_overlay, commissioning_scenario
    sc = resolve_scenario('bench_loaded')
    held = commissioning_scenario(sc)
    assert held.params['plant']['initial_position'] == [0.25, 0.25]
    assert held.params['plant']['hydraulics'] == sc.params['plant']['hydraulics']
    assert 'initial_position' not in (sc.params.get('plant') or {})     # the original kept
    gains = commission_overlay(sc, seed=4)
    assert set(gains) >= {'smc_left', 'smc_right', 'synchroniser', 'displacement_filter'}
    # the bench's valves: 8.08 m/(s·A) lifting, 8 % dead zone = 3.2 mA
    assert gains['smc_left']['velocity_gain'] == pytest.approx(8.08, rel=0.1)
    assert gains['synchroniser']['dead_zone_left'] == pytest.approx(0.0032, abs=2.5e-4)
    assert gains['smc_left']['pid_kp'] > 0 and gains['smc_left']['pid_ki'] > 0
