"""The plant family (core/hydraulics.py) without ROS: a machine that differs from the nominal one
by a transport delay, a valve gain and a dead zone per valve and direction, its spool lag and its
hydraulic stiffness. The defaults are the nominal plant, bit for bit."""
import dataclasses
import math

import numpy as np
import pytest

from segment_lift_ros.core.hydraulics import LPM, Disturbances, DualCylinderPlant, PlantParams

H = PlantParams().dt_sub        # s, the sub-step: the resolution of the transport delay

# The nominal plant's final state (y, v, p_rod, p_cap, spool, cbv of both cylinders, then both
# mean valve flows) after 2 s of three runs, as float.hex: the family parameters at their
# defaults reproduce it bit for bit.
GOLDEN = {
    'lift_and_lower': (
        '0x1.2b19f8d0bc2b9p-2', '-0x1.0b14aa1b4e8f5p-4', '0x1.5cd2bc21687d6p+22',
        '0x1.a30eeb3a4628bp+16', '-0x1.fffffffffffb9p-3', '0x1.d0f516617f917p-6',
        '0x1.1dd1c9753ef7fp-2', '-0x1.a0bc075c9d20fp-5', '0x1.ca4f9c826e907p+19',
        '0x1.b3c42a36c1f91p+20', '-0x1.333333333330ep-2', '0x1.5538aced0c8bfp-3',
        '0x1.02584592985d8p-11', '0x1.4e541dccc52f5p-11',
    ),
    'faults': (
        '0x1.fdeb7cbdba4aap-2', '-0x1.176c29ad7f632p-3', '0x1.8b8865006fc74p+21',
        '0x1.d733e242c2dcfp+18', '-0x1.bce52a894ced7p-2', '0x1.9c4bbd41e3657p-4',
        '0x1.ffe5a0fd8e4cfp-2', '-0x1.152aa1378da1bp-6', '0x1.3a03dbfdefd61p+22',
        '0x1.5308381eee20ep+19', '0x0.0p+0', '0x0.0p+0',
        '0x1.2cb2eef08b60fp-10', '0x0.0p+0',
    ),
    'dead_zone_and_pump': (
        '0x1.5d4540378961bp-2', '0x1.f0894b0bfaaaap-3', '0x1.b2ad14e065b9ep+21',
        '0x1.c550f1a6e21f0p+19', '0x1.fffffffffffdbp-1', '0x0.0p+0',
        '0x1.5d3ccefed207bp-2', '0x1.f0897bb8b247dp-3', '0x1.b0c50783fcf5bp+21',
        '0x1.c5510a24a4e51p+19', '0x1.fffffffffffdbp-1', '0x0.0p+0',
        '0x1.0624dd2f1aa02p-9', '0x1.0624dd2f1aa02p-9',
    ),
}


def golden_runs():
    yield 'lift_and_lower', PlantParams(segment_mass=3300.0, com_offset=0.15), Disturbances(), \
        (0.2, 0.2), lambda t: [0.012, 0.011] if t < 1.5 else [-0.010, -0.012]
    yield 'faults', PlantParams(segment_mass=4000.0, com_offset=-0.1), Disturbances(
        vibration_force=[800.0, 300.0], leakage_factor=[3.0, 1.5], supply_drop=0.1,
        translate_flow=3.0e-3, translate_start=0.3, translate_duration=1.0,
        translate_vibration=1500.0, valve_slow_factor=[2.0, 1.0], valve_stuck=[0.0, 1.0]), \
        (0.5, 0.5), lambda t: [0.03 * math.sin(2 * math.pi * (0.5 + t) * t), 0.01]
    yield 'dead_zone_and_pump', PlantParams(segment_mass=600.0, dead_zone=[0.10, 0.05]), \
        Disturbances(), (0.1, 0.1), lambda t: [0.0041, 0.0021] if t < 1.0 else [0.04, 0.04]


def test_default_family_parameters_reproduce_the_nominal_plant_bit_for_bit():
    for name, params, disturbances, start, current in golden_runs():
        plant = DualCylinderPlant(params, disturbances)
        plant.reset(start)
        for k in range(200):
            state = plant.step(current(k * 0.01), 0.01)
        final = np.concatenate([plant._state.ravel(), state.valve_flow])
        assert [v.hex() for v in final] == list(GOLDEN[name]), name


def first_motion(params: PlantParams, current, start=0.3, seconds=0.3, rise=1e-4):
    """Time (s) at which each cylinder has moved ``rise`` m, stepping one sub-step at a time."""
    plant = DualCylinderPlant(params)
    plant.reset((start, start))
    moved = [math.nan, math.nan]
    for _ in range(int(round(seconds / params.dt_sub))):
        state = plant.step(current, params.dt_sub)
        for i in range(2):
            if math.isnan(moved[i]) and abs(state.position[i] - start) > rise:
                moved[i] = state.t
    return np.array(moved)


@pytest.mark.parametrize('delay', [0.005, 0.02, 0.05])
@pytest.mark.parametrize('current', [[0.02, 0.02], [0.03, 0.012], [-0.02, -0.02]],
                         ids=['lift', 'uneven', 'lower'])
def test_valve_delay_is_a_dead_time_of_the_position_response_within_one_substep(delay, current):
    nominal = first_motion(PlantParams(com_offset=0.15), current)
    delayed = first_motion(PlantParams(com_offset=0.15, valve_delay=[delay, delay]), current)
    assert np.all(np.isfinite(nominal)) and np.all(nominal < 0.03)
    assert delayed - nominal == pytest.approx([delay, delay], abs=H + 1e-12)


def test_each_valve_delays_its_own_spool():
    delay = [0.02, 0.035]               # 100 and 175 sub-steps
    plant = DualCylinderPlant(PlantParams(valve_delay=delay))
    plant.reset((0.3, 0.3))
    spool = []
    for _ in range(250):
        spool.append(plant.step([0.02, 0.02], H).spool)
    spool = np.array(spool)
    for i in range(2):
        steps = int(round(delay[i] / H))
        assert np.all(spool[:steps, i] == 0.0)            # the command is still in transit
        assert spool[steps, i] > 0.0                       # and reaches the spool at t = delay
    plant.reset((0.3, 0.3))                                # reset empties the delay line
    assert plant.step([0.0, 0.0], 0.01).spool.tolist() == [0.0, 0.0]


def mean_speed(params: PlantParams, current, start, window=(1.0, 1.5)):
    """Mean velocity (m/s) of each cylinder over ``window`` (s) after a current step at t = 0."""
    plant = DualCylinderPlant(params)
    plant.reset(start)
    positions = {}
    for k in range(1, int(round(window[1] / 0.01)) + 1):
        state = plant.step(current, 0.01)
        if k in (round(window[0] / 0.01), round(window[1] / 0.01)):
            positions[k] = state.position
    first, last = positions.values()
    return (last - first) / (window[1] - window[0])


def test_per_direction_valve_gain_sets_the_extend_and_retract_speeds():
    # The compensated meter-in edge sets the speed whatever the friction and load, as long as
    # the supply margin exceeds comp_dp: v = g·Q_rated·opening / A of the fed chamber
    # (rod chamber lifting, cap chamber lowering). Lowering is resistive only without the
    # segment (grab, 150 kg, and the 9 kN interference force): with it the load overruns and the
    # balance valve meters it. The frame is decoupled so each cylinder follows its own valve;
    # the pump is large enough not to share.
    gains = dict(valve_gain_extend=[1.5, 0.8], valve_gain_retract=[0.6, 1.25])
    base = dict(frame_stiffness=0.0, frame_damping=0.0, pump_flow=1000 * LPM, segment_mass=0.0)
    current = 0.008                                        # 20 % of rated, 8 % dead zone
    opening = (current / 0.040 - 0.08) / (1 - 0.08)
    for extra in ({}, {'segment_mass': 3300.0, 'com_offset': 0.15}):
        params = PlantParams(**{**base, **extra}, **gains)
        q = np.array(params.rated_flow) * opening
        extend = mean_speed(params, [current, current], (0.2, 0.2))
        assert extend == pytest.approx(np.array(gains['valve_gain_extend']) * q
                                       / params.area_rod, rel=0.01)
        if extra:
            continue
        retract = -mean_speed(params, [-current, -current], (0.8, 0.8))
        assert retract == pytest.approx(np.array(gains['valve_gain_retract']) * q
                                        / params.area_cap, rel=0.01)
        ratio = (np.array(gains['valve_gain_extend']) / gains['valve_gain_retract']
                 * params.area_cap / params.area_rod)     # [4.02, 1.03]
        assert extend / retract == pytest.approx(ratio, rel=0.02)


def smallest_moving_current(params: PlantParams, sign: float) -> np.ndarray:
    """Bisection (to 3 µA) for the smallest current (A) per valve that moves its cylinder by
    0.3 mm within 2 s of a step from rest."""
    low, high = np.zeros(2), np.full(2, 0.3 * params.rated_current)
    for _ in range(12):
        middle = (low + high) / 2
        plant = DualCylinderPlant(params)
        plant.reset((0.5, 0.5))
        for _ in range(200):
            state = plant.step(sign * middle, 0.01)
        moved = np.abs(state.position - 0.5) > 3e-4
        high, low = np.where(moved, middle, high), np.where(moved, low, middle)
    return high


def test_per_direction_dead_zone_is_the_smallest_current_that_moves_each_cylinder():
    params = PlantParams(segment_mass=3300.0, frame_stiffness=0.0, frame_damping=0.0,
                         dead_zone=[0.08, 0.05], dead_zone_extend_factor=[1.0, 1.6],
                         dead_zone_retract_factor=[1.5, 0.6])
    for direction, sign in (('extend', 1.0), ('retract', -1.0)):
        width = np.array(params.dead_zones(direction)) * params.rated_current
        found = smallest_moving_current(params, sign)
        # Just past the dead zone the opening is tiny: 0.3 mm in 2 s needs about 0.1 mA more
        # (0.25 % of rated) to build the breakaway pressure against stiction and leakage.
        assert np.all(found > width), direction
        assert found == pytest.approx(width, abs=1.0e-4), direction
    assert params.dead_zones('extend') == pytest.approx([0.08, 0.08])
    assert params.dead_zones('retract') == pytest.approx([0.12, 0.03])


def test_dead_zone_alone_means_both_directions_and_a_closed_valve_is_refused():
    params = PlantParams.from_dict({'dead_zone': [0.1, 0.05]})
    assert params.dead_zones('extend') == params.dead_zones('retract') == [0.1, 0.05]
    with pytest.raises(ValueError, match='dead_zone_retract_factor'):
        PlantParams.from_dict({'dead_zone': [0.4, 0.1], 'dead_zone_retract_factor': [3.0, 1.0]})


def metadata(name: str) -> dict:
    return next(f.metadata for f in dataclasses.fields(PlantParams) if f.name == name)


def test_spool_lag_and_hydraulic_stiffness_ranges_cover_the_family():
    nominal = PlantParams()
    tau = metadata('spool_tau')
    assert tau['low'] <= 0.005 and tau['high'] >= 0.04
    for name in ('bulk_modulus', 'hose_volume'):
        assert metadata(name)['low'] <= 0.5 * getattr(nominal, name) <= 2 * getattr(
            nominal, name) <= metadata(name)['high'], name
    # stiffness √(β/V) at the corners: the natural frequency follows, and the stiffest corner
    # still lifts at the compensated speed (the 0.2 ms sub-step resolves it)
    small_hoses = 0.5 * nominal.hose_volume
    stiff = PlantParams(bulk_modulus=2 * nominal.bulk_modulus, hose_volume=small_hoses)
    assert stiff.natural_frequency(0.0) == pytest.approx(
        math.sqrt(2) * PlantParams(hose_volume=small_hoses).natural_frequency(0.0), rel=1e-12)
    for params in (stiff, PlantParams(bulk_modulus=0.5 * nominal.bulk_modulus,
                                      hose_volume=2 * nominal.hose_volume, spool_tau=[0.04, 0.04]),
                   PlantParams(spool_tau=[0.005, 0.005])):
        opening = (0.02 / 0.04 - 0.08) / 0.92
        speed = mean_speed(params, [0.02, 0.02], (0.1, 0.1))
        assert speed == pytest.approx(params.rated_flow[0] * opening / params.area_rod, rel=0.02)
