"""Plant physics (core/hydraulics.py) without ROS: the figures follow from Table 1."""
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from segment_lift_ros.core.hydraulics import G, LPM, Disturbances, DualCylinderPlant, PlantParams
from segment_lift_ros.core.sensor import SensorParams

REPO = Path(__file__).resolve().parent.parent


def run(plant, current, seconds, period=0.01):
    states = []
    for _ in range(int(round(seconds / period))):
        states.append(plant.step(current, period))
    return states


def test_areas_and_ratio_match_table_1():
    p = PlantParams()
    assert p.area_cap == pytest.approx(132.665e-4, rel=1e-3)
    assert p.area_rod == pytest.approx(82.467e-4, rel=1e-3)
    assert p.area_cap / p.area_rod == pytest.approx(1.61, abs=0.01)


def test_natural_frequency_in_the_design_band():
    p = PlantParams()
    for y in (0.05, 0.6, 1.15):
        assert 20.0 < p.natural_frequency(y) < 60.0


def test_holds_the_load_with_the_valve_closed():
    plant = DualCylinderPlant(PlantParams(segment_mass=3300.0, com_offset=0.15))
    plant.reset((0.5, 0.5))
    state = run(plant, [0.0, 0.0], 10.0)[-1]
    # only leakage creep: well under 1 mm in 10 s, both pressures inside (0, supply)
    assert np.all(np.abs(state.position - 0.5) < 1e-3)
    assert np.all(state.p_rod < PlantParams().supply_pressure)
    # the rod chamber carries the weight: p_rod·A_rod − p_cap·A_cap = m g share + F_L, less
    # what static friction holds once the cylinder has stuck (at most F_s = 4000 N), plus
    # the frame's racking force k (y_L − y_R) between the two
    p = plant.params
    rack = p.frame_stiffness * (state.position[0] - state.position[1])
    load = ((p.segment_mass * p.load_share() + np.asarray(p.moving_mass)) * G + 9000.0
            + np.array([rack, -rack]))
    assert np.all(np.abs(state.net_force - load) <= 4000.0 + 50.0)


def test_speed_at_full_current_is_rated_flow_over_area():
    # pump large enough that flow sharing does not cap the valves
    params = PlantParams(pump_flow=1000 * LPM, segment_mass=1000.0)
    plant = DualCylinderPlant(params)
    plant.reset((0.1, 0.1))
    state = run(plant, [0.04, 0.04], 1.5)[-1]
    expected = 160 * LPM / params.area_rod
    assert state.velocity == pytest.approx([expected, expected], rel=0.05)
    assert np.all(state.p_rod <= params.supply_pressure)
    assert np.all(state.p_cap >= 0)


def test_shared_pump_flow_limits_both_cylinders():
    params = PlantParams(segment_mass=1000.0)      # 2 × 160 L/min demanded, 240 available
    plant = DualCylinderPlant(params)
    plant.reset((0.1, 0.1))
    state = run(plant, [0.04, 0.04], 1.5)[-1]
    expected = 120 * LPM / params.area_rod
    assert state.velocity == pytest.approx([expected, expected], rel=0.05)


def test_dead_zone_blocks_small_currents():
    params = PlantParams(dead_zone=[0.08, 0.08])
    plant = DualCylinderPlant(params)
    plant.reset((0.3, 0.3))
    before = plant.state.position.copy()
    state = run(plant, [0.0030, 0.0030], 2.0)[-1]      # 7.5 % < 8 % dead zone
    assert np.all(np.abs(state.position - before) < 5e-4)
    moving = run(plant, [0.0060, 0.0060], 2.0)[-1]     # 15 %: (0.15-0.08)/0.92 of full flow
    expected = 0.07 / 0.92 * params.rated_flow[0] / params.area_rod
    assert moving.velocity == pytest.approx([expected, expected], rel=0.1)


def test_uneven_load_puts_more_pressure_on_the_heavier_side():
    plant = DualCylinderPlant(PlantParams(segment_mass=4000.0, com_offset=0.2))
    plant.reset((0.4, 0.4))
    state = run(plant, [0.0, 0.0], 1.0)[-1]
    assert state.p_rod[1] > state.p_rod[0] * 1.2


def test_end_stops_hold_the_stroke():
    plant = DualCylinderPlant(PlantParams(segment_mass=500.0))
    plant.reset((1.15, 1.15))
    state = run(plant, [0.04, 0.04], 2.0)[-1]
    assert np.all(state.position <= 1.2 + 1e-12)
    assert np.all(np.abs(state.velocity) < 1e-9)


def test_stuck_valve_does_not_move_its_cylinder():
    plant = DualCylinderPlant(PlantParams(), Disturbances(valve_stuck=[1.0, 0.0]))
    plant.reset((0.3, 0.3))
    state = run(plant, [0.01, 0.01], 1.0)[-1]
    # the left moves only by oil compression, dragged through the frame's racking stiffness
    assert abs(state.position[0] - 0.3) < 5e-3
    assert state.position[1] - 0.3 > 0.02


def test_bad_step_input_is_refused_and_changes_nothing():
    plant = DualCylinderPlant()
    plant.reset((0.2, 0.2))
    before = plant.state
    for current in ([math.nan, 0.0], [0.0], [0.0, math.inf]):
        with pytest.raises(ValueError):
            plant.step(current, 0.01)
    with pytest.raises(ValueError):
        plant.step([0.0, 0.0], 0.0)
    after = plant.state
    assert after.t == before.t and np.array_equal(after.position, before.position)


def test_unknown_parameter_names_are_rejected():
    with pytest.raises(ValueError, match='unknown plant parameters'):
        PlantParams.from_dict({'segmnt_mass': 3000})
    with pytest.raises(ValueError):
        PlantParams.from_dict({'dead_zone': [0.1, 1.5]})


UNITS = {'m', 's', 'A', 'Pa', 'N', 'kg', 'Hz', 'm/s', 'm³', 'm³/s', 'm³/(s·Pa)', 'N·s/m', 'N/m',
         '-'}


@pytest.mark.parametrize('cls', [PlantParams, Disturbances, SensorParams])
def test_every_physics_parameter_has_an_si_unit_a_description_and_a_range_holding_its_default(cls):
    for f in dataclasses.fields(cls):
        meta = f.metadata
        assert meta['unit'] in UNITS, f.name
        assert meta['description'], f.name
        assert meta['low'] < meta['high'], f.name
        default = getattr(cls(), f.name)
        for value in (default if isinstance(default, list) else [default]):
            assert meta['low'] <= value <= meta['high'], f.name


def _plant_sections():
    config = yaml.safe_load((REPO / 'config' / 'segment_lift.yaml').read_text())
    yield 'segment_lift.yaml', config['/**/plant']['ros__parameters']
    for path in sorted((REPO / 'config' / 'scenarios').glob('*.yaml')):
        yield path.name, (yaml.safe_load(path.read_text()).get('params') or {}).get('plant', {})


def test_shipped_config_and_every_scenario_lie_inside_the_parameter_ranges():
    sections = list(_plant_sections())
    assert len(sections) > 5
    for name, plant in sections:
        PlantParams.from_dict(plant.get('hydraulics') or {})          # raises when outside
        Disturbances.from_dict(plant.get('disturbance') or {})
        SensorParams.from_dict(plant.get('sensor') or {})


def test_a_value_outside_its_range_is_refused_with_the_range_and_unit():
    with pytest.raises(ValueError, match=r'spool_tau .* outside \[0.001, 0.2\] s'):
        PlantParams.from_dict({'spool_tau': [0.015, 0.5]})
    with pytest.raises(ValueError, match='supply_drop'):
        Disturbances.from_dict({'supply_drop': 1.5})
    with pytest.raises(ValueError, match='noise_std'):
        SensorParams.from_dict({'noise_std': -1e-5})


def test_loading_the_kernel_ahead_leaves_the_plant_as_it_was():
    params = PlantParams(valve_delay=[0.003, 0.004])       # a transport delay: a delay line
    plant = DualCylinderPlant(params)
    plant.reset(np.array([0.1, 0.12]))
    plant.advance(np.array([0.01, 0.012]), 0.01)      # commands in the delay line, time > 0
    assert plant._delay_line.any()
    before = plant.state
    twin = DualCylinderPlant(params)
    twin.reset(np.array([0.1, 0.12]))
    twin.advance(np.array([0.01, 0.012]), 0.01)
    assert plant.load_kernel() >= 0.0
    after = plant.state
    for name in ('t', 'position', 'velocity', 'p_rod', 'p_cap', 'spool', 'valve_flow'):
        assert np.array_equal(getattr(before, name), getattr(after, name)), name
    for p in (plant, twin):
        p.advance(np.array([0.02, 0.0]), 0.01)
    assert np.array_equal(plant.state.position, twin.state.position)
    assert np.array_equal(plant.state.p_rod, twin.state.p_rod)


def test_load_kernel_loads_the_numba_kernel_before_any_step():
    """In a fresh process: no kernel before, the kernel loaded after (numba's dispatcher)."""
    import subprocess
    import sys
    code = ('from segment_lift_ros.core import hydraulics as h\n'
            'k = h.integrate\n'
            'if not hasattr(k, "signatures"):\n'
            '    print("no numba"); raise SystemExit(0)\n'
            'assert not k.signatures, k.signatures\n'
            'plant = h.DualCylinderPlant()\n'
            'plant.load_kernel()\n'
            'assert len(k.signatures) == 1, k.signatures\n'
            'plant.advance([0.01, 0.0], 0.01)\n'
            'assert len(k.signatures) == 1, k.signatures   # the same one serves the steps\n'
            'print("loaded")\n')
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    if done.stdout.strip() == 'no numba':
        pytest.skip('numba is not installed: the kernel is plain Python')
    assert done.stdout.strip() == 'loaded'
