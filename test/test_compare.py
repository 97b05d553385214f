"""The comparison machinery: scenarios, method switch, tuning, batch metrics, the report.

Fast tests run batch mode only (no DDS); one slow test runs a short lockstep compare in ROS.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
import yaml

from segment_lift_ros.core import metrics as M
from segment_lift_ros.core.baselines import PIDController
from segment_lift_ros.core.batch import BatchRun
from segment_lift_ros.core.methods import DEFAULTS, METHODS
from segment_lift_ros.core.smc import ClassicSMC, SlidingModeController
from segment_lift_ros.tools import compare, tune
from segment_lift_ros.tools.batch import batch_metrics, batch_run, node_params_of, shorten
from segment_lift_ros.tools.scenario import load_scenario, method_overlay

PNG_MAGIC = b'\x89PNG\r\n\x1a\n'


def _short(name: str, factor: float = 0.15):
    return shorten(load_scenario(name), factor)


def test_all_seven_comparison_scenarios_load_with_a_move_and_a_hold():
    assert len(compare.SCENARIOS) == 7
    for name in compare.SCENARIOS:
        sc = load_scenario(name)
        assert sc.name == name
        moves = [s for s in sc.script if s['action'] == 'move']
        assert moves, name
        # the last move is commanded well before the end, so there is a hold to measure
        assert sc.duration - float(moves[-1]['at']) > 5.0, name
        params = node_params_of(sc)
        for node in ('plant', 'displacement_filter', 'lift_manager', 'smc_left', 'smc_right',
                     'synchroniser'):
            assert node in params, (name, node)
        assert params['plant']['end_time'] == pytest.approx(sc.duration)
        assert name in compare.TARGETS


def test_shorten_keeps_the_lead_in_and_scales_time_and_travel():
    base = load_scenario('heavy_full_stroke')
    short = shorten(base, 0.2)
    move = next(s for s in short.script if s['action'] == 'move')
    assert move['at'] == pytest.approx(1.0)                       # lead-in unchanged
    assert short.duration == pytest.approx(1.0 + 0.2 * 95.0)
    # target pulled toward the initial 5 mm by the factor: 5 + 0.2 * (1190 - 5) mm
    assert move['positions'] == pytest.approx([0.242, 0.242])
    assert short.params == base.params and short.path is None
    with pytest.raises(ValueError):
        shorten(base, 0.0)


def test_method_switch_builds_that_methods_controllers_and_changes_the_numbers():
    sc = _short('bench_loaded')
    expected = {'pid': (PIDController, False, False), 'smc': (ClassicSMC, False, False),
                'proposed': (SlidingModeController, True, False),
                'proposed_dz': (SlidingModeController, True, True)}
    runs = {}
    for method in METHODS:
        params = node_params_of(sc, method_overlay(method))
        assert params['synchroniser']['method'] == method
        assert params['smc_left']['method'] == params['smc_right']['method'] == method
        loop = BatchRun(params, sc.script, sc.duration).loop
        cls, coupled, compensated = expected[method]
        for controller in loop.controllers:
            assert type(controller) is cls, method
        assert (loop.mixer.coupling is not None) == coupled, method
        assert (loop.mixer.compensator is not None) == compensated, method
        runs[method] = batch_run(sc, method)[0]
    for a in METHODS:
        for b in METHODS:
            if a < b:   # every pair of methods drives the valves differently
                assert np.max(np.abs(runs[a].u - runs[b].u)) > 1e-4, (a, b)


def test_batch_metrics_are_the_analysis_definitions_on_the_true_displacement():
    sc = _short('bench_unloaded', 0.2)
    result = batch_metrics(sc, 'proposed_dz', seed=3)
    run, info = batch_run(sc, 'proposed_dz', seed=3)
    assert info['seed'] == result['seed'] == 3
    direct = M.run_metrics(run.t, run.r, run.r_dot, run.y_true, u=run.u,
                           enabled=np.all(np.isfinite(run.r), axis=1))
    summary = M.summarize(direct)
    assert len(direct) == result['summary']['motions'] == 1
    for key in ('steady_state_error', 'settling_time', 'final_error', 'sync_max', 'sync_rms'):
        np.testing.assert_array_equal(np.asarray(result['summary'][key], dtype=float),
                                      np.asarray(summary[key], dtype=float), err_msg=key)
    assert result['sim_time'] == pytest.approx(sc.duration)
    assert result['sim_per_wall'] > 0


def test_cost_adds_the_documented_terms_and_penalises_divergence():
    def result(e_ss, sync, final, settle, peak):
        return {'summary': {'steady_state_error': e_ss, 'sync_max': sync, 'final_error': final,
                            'settling_time': settle, 'peak_error': peak},
                'motions': [{'t_start': 1.0, 't_end': 21.0}]}

    j, parts = tune.cost(result([1e-3, 2e-3], 0.5e-3, [0.1e-3, 0.3e-3], [4.0, 5.0],
                                [3e-3, 3e-3]))
    assert j == pytest.approx(2.0 + 0.5 + 2 * 0.3 + 0.2 * 2.0)
    assert not parts['diverged']
    # unsettled right cylinder: its peak error stands for e_ss, the motion length for settling
    j, parts = tune.cost(result([1e-3, math.nan], 0.5e-3, [0.1e-3, 0.1e-3], [1.0, math.nan],
                                [3e-3, 4e-3]))
    assert j == pytest.approx(4.0 + 0.5 + 0.2 + 0.2 * (20.0 - 3.0))
    # |e| beyond 30 mm (a lift-manager FAULT) is a divergence: the penalty dominates
    j, parts = tune.cost(result([1e-3, 1e-3], 0.5e-3, [0.1e-3, 0.1e-3], [1.0, 1.0],
                                [35e-3, 1e-3]))
    assert parts['diverged'] and j > tune.DIVERGED_PENALTY
    j, parts = tune.cost(result([1e-3, 1e-3], 11e-3, [0.1e-3, 0.1e-3], [1.0, 1.0], [3e-3, 3e-3]))
    assert parts['diverged'] and j > tune.DIVERGED_PENALTY


def test_search_spaces_cover_the_issue_gains_with_log_scales():
    wanted = {'pid': {'pid_kp', 'pid_ki', 'pid_kd'},
              'smc': {'c1', 'c2', 'smc_epsilon', 'smc_rate', 'observer_bandwidth'},
              'proposed': {'c1', 'c2', 'k0', 'k1', 'phi', 'observer_bandwidth', 'sync_gain'}}
    wanted['proposed_dz'] = wanted['proposed']
    for method in METHODS:
        space = tune.SEARCH_SPACES[method]
        assert {d.name for d in space} == wanted[method]
        for dim in space:
            assert dim.name in DEFAULTS
            assert 0 < dim.low < dim.high
            # log scale: the middle of the unit coordinate is the geometric mean
            assert dim.value(0.5) == pytest.approx(math.sqrt(dim.low * dim.high))
            assert dim.coordinate(dim.value(0.3)) == pytest.approx(0.3)
            assert dim.coordinate(10 * dim.high) == 1.0
    # the same box for the same gain in every method: nobody gets a wider search
    for name in ('c1', 'c2', 'observer_bandwidth'):
        boxes = {(d.low, d.high) for m in METHODS for d in tune.SEARCH_SPACES[m] if d.name == name}
        assert len(boxes) == 1, name


def test_switchable_gains_are_exactly_off_on_the_lower_face_of_the_box():
    off = {d.name for m in METHODS for d in tune.SEARCH_SPACES[m] if d.off_at_low}
    assert off == {'pid_kd'}
    # the AFC is held off for every method (not searched; see the tune module doc)
    for method in METHODS:
        assert tune.held_gains(method)['afc_step'] == 0.0
        assert tune.gains_overlay(method, {})['smc_left']['afc_step'] == 0.0
    for method in ('pid',):
        for dim in tune.SEARCH_SPACES[method]:
            if dim.off_at_low:
                assert dim.value(0.0) == 0.0 and dim.value(-0.1) == 0.0
                assert dim.coordinate(0.0) == 0.0
                assert dim.value(1e-9) == pytest.approx(dim.low, rel=1e-6)  # just inside: low
                assert DEFAULTS[dim.name] == 0.0          # so the defaults' point is "off"
                assert dim.describe()['at_low'] == 'exactly 0 (off)'
    c1 = next(d for d in tune.SEARCH_SPACES['smc'] if d.name == 'c1')
    assert c1.value(0.0) == c1.low and 'at_low' not in c1.describe()


def test_tune_tiny_budget_keeps_or_improves_and_writes_an_overlay_method_overlay_reads(
        tmp_path, monkeypatch, capsys):
    scenario_file = tmp_path / 'tiny.yaml'
    base = load_scenario('bench_unloaded')
    scenario_file.write_text(yaml.safe_dump({
        'name': 'tiny', 'description': 'short unloaded lift', 'duration': 4.0,
        'params': base.params,
        'script': [{'at': 1.0, 'action': 'move', 'positions': [0.03, 0.03]},
                   {'at': 4.0, 'action': 'end'}]}))
    json_path = tmp_path / 'history.json'
    rc = tune.main(['--method', 'pid', '--budget', '7', '--scenario', str(scenario_file),
                    '--seed', '4', '--eval-seeds', '1', '--jobs', '2', '--write',
                    '--config-dir', str(tmp_path), '--json', str(json_path), '--quiet'])
    assert rc == 0
    history = json.loads(json_path.read_text())['history']
    costs = [h['cost'] for h in history]
    assert len(costs) == 7
    assert history[0]['stage'] == 'defaults'
    assert history[0]['gains']['pid_kp'] == pytest.approx(DEFAULTS['pid_kp'])
    assert {h['stage'] for h in history[1:3]} == {'sobol'}
    assert {h['stage'] for h in history[3:]} == {'nelder-mead'}

    path = tmp_path / 'tuned' / 'pid.yaml'
    doc = yaml.safe_load(path.read_text())
    best = doc['procedure']['best_cost']
    assert best == pytest.approx(min(costs), abs=1e-6)
    assert best <= costs[0] + 1e-9                 # never worse than the defaults
    assert doc['method'] == 'pid' and doc['procedure']['budget'] == 7
    assert doc['procedure']['evaluations'] == 7
    assert set(doc['procedure']['search_space']) == {'pid_kp', 'pid_ki', 'pid_kd'}
    gains = doc['params']['smc_left']
    assert doc['params']['smc_right'] == gains == doc['params']['synchroniser']
    # the other methods' searched gains are pinned at the core defaults, not inherited
    assert gains['c1'] == DEFAULTS['c1'] and gains['phi'] == DEFAULTS['phi']
    searched = {d.name for space in tune.SEARCH_SPACES.values() for d in space}
    assert set(gains) == searched | {'afc_step'}

    # scenario.method_overlay reads the file from the config directory...
    from segment_lift_ros import paths
    monkeypatch.setattr(paths, 'config_dir', lambda: tmp_path)
    overlay = method_overlay('pid')
    assert overlay['smc_left']['pid_kp'] == gains['pid_kp']
    assert overlay == method_overlay('pid', tmp_path)
    monkeypatch.undo()
    # ...and a run with those gains (serial, this process) reproduces the tuned cost
    result = batch_metrics(load_scenario(str(scenario_file)), 'pid', seed=4,
                           config_dir=tmp_path)
    assert tune.cost(result)[0] == pytest.approx(best, abs=1e-6)
    params = node_params_of(load_scenario(str(scenario_file)),
                            method_overlay('pid', tmp_path))
    assert params['smc_right']['pid_ki'] == gains['pid_ki']

    # a re-tuning warm-starts from the tuned file: evaluation 2 is exactly the previous best
    rc = tune.main(['--method', 'pid', '--budget', '4', '--scenario', str(scenario_file),
                    '--seed', '4', '--eval-seeds', '1', '--jobs', '1', '--write',
                    '--config-dir', str(tmp_path), '--json', str(json_path), '--quiet'])
    assert rc == 0
    again = json.loads(json_path.read_text())
    assert [h['stage'] for h in again['history'][:2]] == ['defaults', 'warm-start']
    warm = again['history'][1]
    assert warm['gains']['pid_kp'] == pytest.approx(gains['pid_kp'], rel=1e-9)
    assert warm['cost'] == pytest.approx(best, abs=1e-6)
    assert again['procedure']['best_cost'] <= best + 1e-6
    assert 'warm start' in again['procedure']['design']


def test_a_tuned_file_that_cannot_warm_start_is_ignored_with_a_warning(tmp_path, capsys):
    tuned = tmp_path / 'tuned'
    tuned.mkdir()
    good = {d.name: d.value(0.5) for d in tune.SEARCH_SPACES['pid']}
    cases = {
        'broken yaml': 'method: pid\nparams: [unclosed',
        'other method': yaml.safe_dump({'method': 'smc', 'params': {'smc_left': good}}),
        'params not a mapping': yaml.safe_dump({'method': 'pid', 'params': [1, 2]}),
        'missing gain': yaml.safe_dump({'method': 'pid', 'params': {'smc_left': {'pid_kp': 1.0}}}),
        'null gain': yaml.safe_dump({'method': 'pid', 'params': {'smc_left': {**good,
                                                                              'pid_ki': None}}}),
        'nan gain': yaml.safe_dump({'method': 'pid', 'params': {'smc_left': {**good,
                                                                             'pid_kd': math.nan}}}),
    }
    for label, text in cases.items():
        (tuned / 'pid.yaml').write_text(text)
        assert tune.previous_gains('pid', tmp_path) is None, label
        assert 'ignored as a warm start' in capsys.readouterr().err, label
    (tuned / 'pid.yaml').write_text(yaml.safe_dump({'method': 'pid',
                                                    'params': {'smc_left': good}}))
    assert tune.previous_gains('pid', tmp_path) == pytest.approx(good)
    assert tune.previous_gains('smc', tmp_path) is None          # no file for that method


def test_held_gains_pin_what_a_method_does_not_search_at_the_core_defaults():
    assert tune.held_gains('smc')['phi'] == DEFAULTS['phi']
    assert 'c1' not in tune.held_gains('smc') and 'pid_kp' in tune.held_gains('smc')
    assert set(tune.held_gains('proposed_dz')) == {'smc_epsilon', 'smc_rate', 'pid_kp',
                                                   'pid_ki', 'pid_kd', 'afc_step'}
    overlay = tune.gains_overlay('smc', {'c1': 5.0})
    assert overlay['smc_left']['c1'] == 5.0 and overlay['synchroniser']['phi'] == DEFAULTS['phi']


def test_shipped_params_carry_the_tuned_proposed_dz_gains():
    # What `ros2 run` with the shipped params gets is the tuned proposed_dz, to 4 digits.
    from segment_lift_ros.paths import params_file
    shipped = yaml.safe_load(params_file().read_text())
    tuned = method_overlay('proposed_dz')
    for node in ('smc_left', 'smc_right', 'synchroniser'):
        section = shipped[f'/**/{node}']['ros__parameters']
        assert section['method'] == 'proposed_dz'
        for name in [d.name for d in tune.SEARCH_SPACES['proposed_dz']] + ['afc_step']:
            assert section[name] == pytest.approx(tuned[node][name], rel=5e-4, abs=1e-12), \
                (node, name)


def test_method_overlay_with_a_config_dir_without_a_tuned_file_only_switches_the_method(tmp_path):
    assert method_overlay('smc', tmp_path) == {'all_controllers': {'method': 'smc'}}
    with pytest.raises(ValueError):
        method_overlay('lqr', tmp_path)


def test_batch_report_puts_project_figures_next_to_the_papers(tmp_path):
    out = tmp_path / 'cmp'
    compare.run_compare(['paper_sim', 'bench_loaded'], ['pid', 'smc', 'proposed_dz'], out,
                        short=0.15, batch=True, jobs=2, log=lambda *_: None)
    md = (out / 'report.md').read_text()
    data = json.loads((out / 'report.json').read_text())
    assert data['mode'] == 'batch' and data['short'] == 0.15
    for name in ('paper_sim', 'bench_loaded'):
        sc = data['per_scenario'][name]
        assert set(sc['rows']) == {'pid', 'smc', 'proposed_dz'}
        for method, row in sc['rows'].items():
            run = next(r for r in data['runs'] if r['scenario'] == name and r['method'] == method)
            assert row['sync_max'] == pytest.approx(1e3 * run['summary']['sync_max'])
        ratio = sc['sync_ratios']['pid/proposed_dz']
        assert ratio == pytest.approx(sc['rows']['pid']['sync_max']
                                      / sc['rows']['proposed_dz']['sync_max'])
        assert set(sc['targets']) == {'e_ss_left', 'e_ss_right', 'sync_max', 'final', 'settling',
                                      'completed'}
        for key, check in sc['targets'].items():
            if key == 'completed':      # batch: no interlock, so only divergence counts
                assert check['met'] == (not sc['rows']['proposed_dz']['diverged'])
                continue
            assert check['met'] == (check['reached'] is not None
                                    and check['reached'] <= check['limit'])
        assert sc['targets_met'] == all(c['met'] for c in sc['targets'].values())
        for path in sc['plots']:
            assert open(path, 'rb').read(8) == PNG_MAGIC
        names = {p.split('/')[-1] for p in sc['plots']}
        assert {f'{name}_tracking.png', f'{name}_sync.png'} <= names
    # the paper's figures (docs/design.md §6) beside the project's, and the paper's ratios
    assert 'paper e_ss L / R mm' in md
    assert '38.70 / 32.20' in md and '6.46' in md           # paper simulation, PID
    assert '0.23 / 1.66' in md                              # paper bench loaded, proposed
    assert 'pid/proposed_dz' in md and 'Paper: pid/proposed = 13.18' in md
    assert data['per_scenario']['paper_sim']['paper_sync_ratios']['smc/proposed'] == \
        pytest.approx(5.99 / 0.49)
    assert ('met' in md) and ('Targets of proposed_dz' in md)
    assert 'Shortened runs' in md


def test_target_check_reports_the_figure_reached():
    row = {'e_ss': [0.4, None], 'sync_max': 0.6, 'final': [0.05, 0.08], 'settling': [2.0, 4.0]}
    checks = compare.check_targets(row, compare.TARGETS['bench_loaded'])
    assert checks['e_ss_left'] == {'reached': 0.4, 'limit': 0.5, 'met': True}
    assert checks['e_ss_right']['met'] is False and checks['e_ss_right']['reached'] is None
    assert checks['sync_max']['met'] is False and checks['sync_max']['reached'] == 0.6
    assert checks['final'] == {'reached': 0.08, 'limit': pytest.approx(0.1), 'met': True}
    assert checks['settling'] == {'reached': 4.0, 'limit': 3.0, 'met': False}
    slow = compare.check_targets(row, compare.TARGETS['slow_sensor'])
    assert slow['sync_max']['met'] and slow['settling']['met']
    assert checks['completed']['met']
    # a run the lift manager faulted (or that diverged) did not complete its motion
    assert not compare.check_targets({**row, 'fault_at': 12.5},
                                     compare.TARGETS['slow_sensor'])['completed']['met']
    assert not compare.check_targets({**row, 'diverged': True},
                                     compare.TARGETS['slow_sensor'])['completed']['met']


def test_fault_time_is_when_the_reference_is_disabled_after_being_enabled():
    from types import SimpleNamespace
    t = np.arange(10) * 0.01
    enabled = np.array([0, 0, 1, 1, 1, 1, 0, 0, 0, 0], bool)
    assert compare.fault_time(SimpleNamespace(t=t, enabled=enabled)) == pytest.approx(0.06)
    assert compare.fault_time(SimpleNamespace(t=t, enabled=np.r_[False, [True] * 9])) is None
    assert compare.fault_time(SimpleNamespace(t=t, enabled=np.zeros(10, bool))) is None


@pytest.mark.slow
def test_lockstep_compare_records_bags_and_matches_batch(ros_env, tmp_path):
    """Two methods x one short scenario through the ROS suite: bags, report, batch numbers."""
    from segment_lift_ros.bagio import load_run
    out = tmp_path / 'cmp'
    doc = compare.run_compare(['bench_unloaded'], ['pid', 'proposed_dz'], out, short=0.2,
                              seed=5, log=lambda *_: None)
    assert doc['mode'] == 'lockstep'
    for method in ('pid', 'proposed_dz'):
        bag = out / 'bags' / f'bench_unloaded_{method}'
        assert (bag / 'metadata.yaml').is_file() and list(bag.glob('*.mcap'))
        run = load_run(str(bag))
        assert run.method == method and run.duration > 4.0
        # batch mode reproduces the lockstep run: same params, same seed, same numbers
        lock = doc['per_scenario']['bench_unloaded']['rows'][method]
        batch = compare._row(batch_metrics(shorten(load_scenario('bench_unloaded'), 0.2),
                                           method, seed=5))
        assert lock['sync_max'] == pytest.approx(batch['sync_max'], abs=1e-6)
        # the final error is a mean over the last 0.5 s: the bag may miss the very last
        # sample (it races the shutdown), which moves that mean by 1/50 of the difference
        # between that sample's error and the mean (1.6 µm seen with the hold mode's
        # one-sided dither, whose error swings by ~0.1 mm within the window)
        assert lock['final'] == pytest.approx(batch['final'], abs=3e-3)
    md = (out / 'report.md').read_text()
    assert 'lockstep ROS runs' in md and '| pid |' in md and '| proposed_dz |' in md
    assert (out / 'plots' / 'bench_unloaded_sync.png').read_bytes()[:8] == PNG_MAGIC
    assert json.loads((out / 'report.json').read_text())['per_scenario']['bench_unloaded'][
        'targets'] is not None


def test_batch_cli_prints_the_metrics_table_and_the_speed(capsys):
    from segment_lift_ros.tools import batch
    assert batch.main(['--scenario', 'bench_unloaded', '--method', 'smc', '--seed', '2',
                       '--short', '0.1']) == 0
    out = capsys.readouterr().out
    assert 'bench_unloaded / smc' in out and 'e_ss L mm' in out
    assert 'sim s per wall s' in out and '(seed 2)' in out
    assert batch.main(['--scenario', 'no_such_scenario']) == 1
