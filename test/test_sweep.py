"""The Monte Carlo robustness sweep: draws, their mapping onto the params, percentiles."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from segment_lift_ros.core.batch import BatchRun
from segment_lift_ros.tools import sweep
from segment_lift_ros.tools.batch import node_params_of, resolve_scenario
from segment_lift_ros.tools.scenario import load_scenario, merge_overlays, method_overlay

PNG_MAGIC = b'\x89PNG\r\n\x1a\n'


def test_draws_are_reproducible_for_a_seed_and_stay_in_their_ranges():
    a, b = sweep.make_draws(400, seed=7), sweep.make_draws(400, seed=7)
    assert a == b
    assert sweep.make_draws(400, seed=8) != a
    r = sweep.RANGES

    def inside(value, key):
        values = value if isinstance(value, list) else [value]
        return all(r[key]['low'] <= v <= r[key]['high'] for v in values)

    for d in a:
        for key in ('segment_mass', 'load_split', 'dead_zone', 'dead_zone_identification',
                    'noise_factor', 'leakage_factor', 'friction_factor'):
            assert inside(d[key], key), (key, d[key])
    # log-uniform noise factor: log F is uniform on [log 0.5, log 3], median sqrt(1.5)
    logs = np.log([d['noise_factor'] for d in a])
    assert np.median(np.exp(logs)) == pytest.approx(math.sqrt(0.5 * 3.0), rel=0.15)
    # per-valve draws are independent: left and right dead zones differ
    assert np.mean([d['dead_zone'][0] == d['dead_zone'][1] for d in a]) == 0.0
    assert len({d['seed'] for d in a}) == len(a)


def test_a_draw_reaches_the_plant_and_the_controllers_identified_dead_zone():
    sc = load_scenario('bench_loaded')
    base = sweep.nominal(sc)
    assert base['cylinder_spacing'] == pytest.approx(1.2)
    assert base['rated_current'] == pytest.approx(0.04)
    draw = {'segment_mass': 2500.0, 'load_split': 0.70, 'dead_zone': [0.10, 0.02],
            'dead_zone_identification': [1.1, 0.9], 'noise_factor': 2.0,
            'leakage_factor': [3.0, 1.5], 'friction_factor': [0.7, 1.3], 'seed': 99}
    overlay = merge_overlays(method_overlay('proposed_dz'),
                             sweep.draw_overrides(draw, base))
    params = node_params_of(sc, overlay)
    loop = BatchRun(params, sc.script, sc.duration).loop
    plant = loop.plant.params
    assert plant.segment_mass == 2500.0
    assert plant.com_offset == pytest.approx(0.24)            # (0.70 - 0.5) * 1.2 m
    assert plant.dead_zone == pytest.approx([0.10, 0.02])
    assert plant.coulomb_friction == pytest.approx([0.7 * base['coulomb_friction'][0],
                                                    1.3 * base['coulomb_friction'][1]])
    assert plant.static_friction == pytest.approx([0.7 * base['static_friction'][0],
                                                   1.3 * base['static_friction'][1]])
    assert loop.plant.disturbances.leakage_factor == pytest.approx(
        [3.0 * base['leakage_factor'][0], 1.5 * base['leakage_factor'][1]])
    assert loop.sensor.params.noise_std == pytest.approx(2.0 * base['noise_std'])
    # the compensator uses the identified widths (A), not the true ones
    assert loop.mixer.compensator.width == pytest.approx([0.10 * 0.04 * 1.1, 0.02 * 0.04 * 0.9])
    for side in ('smc_left', 'smc_right', 'synchroniser'):
        assert params[side]['dead_zone_left'] == pytest.approx(0.0044)


def test_tiny_sweep_gives_percentiles_of_its_draws_and_repeats_for_a_seed(tmp_path):
    out = tmp_path / 'sweep'
    doc = sweep.run_sweep(4, 'proposed_dz', seed=3, short=0.15, jobs=2, out=out,
                          log=lambda *_: None)
    assert doc['draws'] == 4 and len(doc['rows']) == 4
    for key in sweep.METRICS:
        values = [r['metrics'][key] for r in doc['rows']]
        st = doc['percentiles'][key]
        assert st['p50'] == pytest.approx(np.percentile(values, 50))
        assert st['p95'] == pytest.approx(np.percentile(values, 95))
        assert st['max'] == pytest.approx(max(values))
        assert st['p50'] <= st['p95'] <= st['max']
    for key, target in doc['targets'].items():
        assert target['met'] == (doc['percentiles'][key]['p95'] <= sweep.TARGETS[key])
    assert doc['sim_per_wall'] > 0
    short = resolve_scenario('bench_loaded', 0.15)
    assert doc['sim_time'] == pytest.approx(4 * short.duration)
    data = json.loads((out / 'sweep.json').read_text())
    assert data['draws'] == 4 and set(data['percentiles']) == set(sweep.METRICS)
    md = (out / 'sweep.md').read_text()
    assert '| e_ss_mm |' in md and 'p95' in md
    for name in ('sweep_hist.png', 'sweep_sensitivity.png'):
        assert (out / name).read_bytes()[:8] == PNG_MAGIC
    # same seed, same draws, same numbers (serial this time)
    again = sweep.run_sweep(4, 'proposed_dz', seed=3, short=0.15, jobs=1, log=lambda *_: None)
    assert [r['draw'] for r in again['rows']] == [r['draw'] for r in doc['rows']]
    assert [r['metrics'] for r in again['rows']] == [r['metrics'] for r in doc['rows']]
    # different loads give different runs
    assert len({round(r['metrics']['sync_max_mm'], 9) for r in doc['rows']}) == 4


@pytest.mark.slow
def test_parallel_sweep_works_after_rclpy_ran_in_this_process(ros_env):
    """Workers never fork a process holding DDS threads (that child crashed, the map hung)."""
    import rclpy
    rclpy.init(args=['test'])
    node = rclpy.create_node('sweep_pool_probe')
    try:
        doc = sweep.run_sweep(2, 'proposed_dz', seed=1, short=0.1, jobs=2, log=lambda *_: None)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    assert doc['draws'] == 2
    assert all(math.isfinite(r['metrics']['sync_max_mm']) for r in doc['rows'])
