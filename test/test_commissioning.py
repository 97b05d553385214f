"""Commissioning (core/commissioning/) without ROS: the bounded open-loop stimulus against the
plant simulator and its sensor, the identification of each cylinder and direction, and the
gains derived from it closing the loop on the same plant.

Three deliberately different plants (start 0.25 m, a hold):

* ``nominal``: the paper's 3.3 t segment, 0.15 m off centre, 100 Hz sensor;
* ``slow``: the same load, valve gains ×0.5 left / ×1.6 right lifting (×0.6 / ×1.4 lowering),
  dead zones 8 % / 7 % lifting and 12 % / 13 % lowering, 30 ms transport delay, 35 ms spool
  lag, a 10 Hz sensor (reading held ten control periods);
* ``fast``: no segment, valve gains ×2, 5 ms delay, dead zones 12 % left / 2 % right.

The true velocity gain follows from the valve: its pressure-compensated meter-in edge passes
Q_r·g·opening whatever the load, into the rod (lifting) chamber when extending and into the
cap chamber when retracting, so Q_r g / (A I_r) per ampere of effective current
(``core/deadzone.py``), A = A_rod lifting, A_cap lowering, and K = Q_r g / (A I_r (1 − w/I_r))
per ampere of valve current beyond the dead zone w (the controllers' ``velocity_gain``).

Tolerances: gain 10 % (a 20 % error changes the tracking error by ~0.1 mm, measured);
dead zone 0.25 mA (0.3 mA of over-compensation doubles the tracking error, measured);
delay + lag 10 ms, the loop's dead time that the design rule uses, and delay 10 ms. The
identified delay is "command to motion onset beyond the spool lag": it takes in the rise of
the lightly damped hydraulic mode and the Stribeck breakaway, which the split between delay
and lag feels most (over 12 noise seeds at this start: delay within 8.3 ms, delay + lag
within 6.2 ms, gain within 4.5 %, dead zone within 0.05 mA).
"""
import functools
import math

import numpy as np
import pytest
import yaml

from segment_lift_ros.core.closed_loop import ClosedLoop
from segment_lift_ros.core.commissioning import design
from segment_lift_ros.core.commissioning import (CommissioningConfig, CommissioningPlan,
                                                 CommissioningResult, analyse, design_gains,
                                                 overlay)
from segment_lift_ros.core.filtering import DisplacementKalman, KalmanConfig
from segment_lift_ros.core.hydraulics import LPM, DualCylinderPlant, PlantParams
from segment_lift_ros.core.methods import PARAMETER_DOC
from segment_lift_ros.core.sensor import DisplacementSensor, SensorParams
from segment_lift_ros.core.stages.filter import (FILTER_PARAMETERS, RANGE_PARAMETERS,
                                                 filter_settings)
from segment_lift_ros.core.stages.identifier import ESTIMATOR_PARAMETERS, PUBLISH_PARAMETERS
from segment_lift_ros.core.stages.supervisor import LiftSupervisor, SupervisorConfig
from segment_lift_ros.core.trajectory import (KinematicLimits, MotionState, TrajectoryPlanner,
                                              Waypoint)

START = (0.25, 0.25)
SIDES = ('left', 'right')
PLANTS = {
    'nominal': (PlantParams(segment_mass=3300.0, com_offset=0.15), SensorParams()),
    'slow': (PlantParams(segment_mass=3300.0, com_offset=0.15,
                         valve_gain_extend=[0.5, 1.6], valve_gain_retract=[0.6, 1.4],
                         dead_zone=[0.08, 0.10], dead_zone_extend_factor=[1.0, 0.7],
                         dead_zone_retract_factor=[1.5, 1.3], valve_delay=[0.03, 0.03],
                         spool_tau=[0.035, 0.035]),
             SensorParams(sample_period=0.1)),
    'fast': (PlantParams(segment_mass=0.0, valve_gain_extend=[2.0, 2.0],
                         valve_gain_retract=[2.0, 2.0], dead_zone=[0.12, 0.02],
                         valve_delay=[0.005, 0.005]),
             SensorParams()),
}


def true_figures(params: PlantParams) -> dict:
    """{(side, direction): (K m/(s·A), w A, D s, τ s)} of the plant (module docstring)."""
    out = {}
    for i, side in enumerate(SIDES):
        for direction, area in (('extend', params.area_rod), ('retract', params.area_cap)):
            gain = getattr(params, f'valve_gain_{direction}')[i]
            beyond = 1.0 - params.dead_zones(direction)[i]   # per ampere beyond the dead zone
            out[side, direction] = (
                params.rated_flow[i] * gain / (area * params.rated_current * beyond),
                params.dead_zones(direction)[i] * params.rated_current,
                params.valve_delay[i], params.spool_tau[i])
    return out


def commission(params: PlantParams, sensor: SensorParams, config=None, seed: int = 1,
               start=START, finish_position=None):
    """Run a plan open loop on the plant: each period the sensor reads the plant, the plan
    answers the currents, the plant integrates one period with them."""
    config = config or CommissioningConfig()
    plant = DualCylinderPlant(params)
    plant.reset(start)
    reader = DisplacementSensor(sensor, seed=seed)
    plan = CommissioningPlan(config, np.array(start), finish_position)
    t, current, reading, true = [], [], [], []
    for k in range(int(100 / config.period)):
        stamp = k * config.period
        y = reader.read(stamp, plant.state.position)
        u = plan.stimulus(stamp, y)
        if u is None:
            break
        t.append(stamp)
        current.append(u)
        reading.append(y)
        true.append(plant.state.position)
        plant.step(u, config.period)
    return plan, np.array(t), np.array(current), np.array(reading), np.array(true)


@functools.lru_cache(maxsize=None)
def commissioned(name: str):
    """One commissioning of a test plant (plan, t, current, reading, true position, result,
    derived gains), shared by the tests."""
    params, sensor = PLANTS[name]
    plan, t, current, reading, true = commission(params, sensor)
    result = analyse(t, current, reading, plan.config)
    return plan, t, current, reading, true, result, design_gains(result, plan.config.period)


@pytest.mark.parametrize('name', PLANTS)
def test_stimulus_stays_within_its_current_travel_twist_and_time_bounds_and_ends_near_start(
        name):
    plan, t, current, _, true, _, _ = commissioned(name)
    c = plan.config
    assert plan.reason == 'done'
    assert plan.duration_bound < 60.0 and t[-1] <= plan.duration_bound
    assert 10.0 < t[-1] < 30.0                                    # machine time, s
    assert np.all(np.abs(current) <= c.max_current + 1e-12)
    assert np.all(current[:, 0] * current[:, 1] >= 0)              # never twisting the segment
    travel = np.abs(true - np.array(START))
    assert travel.max() < c.max_travel                             # ±30 mm
    assert travel.max() > 0.5 * c.max_travel                       # it used the room it had
    twist = (true[:, 0] - true[:, 1]) - (START[0] - START[1])
    assert np.max(np.abs(twist)) < c.max_twist
    assert np.all(np.abs(true[-1] - np.array(START)) < 0.002)      # back at the start


@pytest.mark.parametrize('name', PLANTS)
def test_displacement_filter_keeps_following_the_stimulus_within_its_gate(name):
    # The lift supervisor's interlocks (synchronisation, position) stay armed during
    # commissioning and judge the filtered position: the speed steps must not throw the
    # filter (tuned for the sensor, filtering.py's table) out of its 2 mm innovation gate.
    sensor = PLANTS[name][1]
    plan, t, _, reading, true, _, _ = commissioned(name)
    slow = sensor.sample_period > 0
    kalman = DisplacementKalman(KalmanConfig(initial_position=START[0],
                                             sensor_period=sensor.sample_period,
                                             process_noise=1e-5 if slow else 3e-5))
    filtered = np.array([kalman.step(stamp, y)[0] for stamp, y in zip(t, reading)])
    assert np.max(np.abs(filtered - true)[int(0.5 / plan.config.period):]) < 1.5e-3


@pytest.mark.parametrize('name', PLANTS)
def test_commissioning_recovers_gain_dead_zone_and_dead_time_per_cylinder_and_direction(name):
    result = commissioned(name)[5]
    for (side, direction), (gain, width, delay, lag) in true_figures(PLANTS[name][0]).items():
        k, q_k = result.velocity_gain[side][direction]
        w, q_w = result.dead_zone[side][direction]
        d, _ = result.delay[side][direction]
        tau, _ = result.lag[side][direction]
        where = f'{name} {side} {direction}'
        assert k == pytest.approx(gain, rel=0.10), where
        assert abs(w - width) < 2.5e-4, where
        assert abs((d + tau) - (delay + lag)) < 0.010, where
        assert abs(d - delay) < 0.010, where
        assert q_k > 0.3 and q_w > 0.3, where                     # and it says it is good
    described = result.describe()
    assert len(described.splitlines()) == 1 + 4 * 4 + 2
    assert 'left extend velocity gain' in described and 'quality' in described


@pytest.mark.parametrize('name', PLANTS)
def test_sensor_period_and_noise_are_identified_and_configure_the_filter(name):
    result, gains = commissioned(name)[5:]
    sensor = PLANTS[name][1]
    period, q_period = result.sensor_period
    assert period == pytest.approx(sensor.sample_period or 0.01, abs=1e-9)   # exact
    assert q_period > 0.9
    # the readings scatter by the noise and the rounding to 10 um
    expected = math.sqrt(sensor.noise_std ** 2 + sensor.quantum ** 2 / 12)
    assert result.sensor_noise[0] == pytest.approx(expected, rel=0.2)
    f = gains['displacement_filter']
    assert f['sensor_period'] == pytest.approx(sensor.sample_period)
    assert f['measurement_noise'] == pytest.approx(result.sensor_noise[0], rel=1e-3)
    assert f['process_noise'] >= (1e-5 if sensor.sample_period else 3e-5) * 0.6


def lift(params: PlantParams, sensor: SensorParams, gains: dict, seed: int = 3,
         travel: float = 0.02):
    """A lift of ``travel`` (m; < 0 lowers) at 7 mm/s from the start position with the derived
    parameters."""
    planner = TrajectoryPlanner(KinematicLimits.uniform(0.007, 0.05, 0.5))
    trajectory = planner.plan(MotionState.at_rest(list(START)),
                              [Waypoint(np.array(START) + travel)], 1.0)
    loop = ClosedLoop(params, sensor_params=sensor, seed=seed, initial_position=START,
                      filter_config=KalmanConfig(initial_position=START[0],
                                                 **gains['displacement_filter']),
                      control={'method': 'proposed_dz', **gains['synchroniser']},
                      side_control={'left': gains['smc_left'], 'right': gains['smc_right']})
    return loop.run(trajectory.sample, trajectory.end_time + 2.0), trajectory


@pytest.mark.parametrize('name', PLANTS)
def test_gains_derived_from_the_identified_model_track_a_lift_on_that_plant(name):
    params, sensor = PLANTS[name]
    gains = commissioned(name)[6]
    data, trajectory = lift(params, sensor, gains)
    t, e = data['t'], data['r'] - data['y_true']
    assert np.all(np.isfinite(data['y_true']))
    assert np.max(np.abs(e[t > 1.0])) < 2e-3                          # tracking, m
    assert np.max(np.abs(data['y_true'][:, 0] - data['y_true'][:, 1])) < 1e-3   # sync, m
    assert np.max(np.abs(e[t > trajectory.end_time + 1.0])) < 5e-4    # settled at the goal


@pytest.mark.parametrize('name', ['slow', 'fast'])
def test_lowering_is_compensated_per_direction_on_a_valve_with_unequal_dead_zones(name):
    # 'slow' lowers through dead zones 1.5x / 1.3x its lifting ones and gains x0.6 / x1.4:
    # with one width per valve (the smaller) this lowering erred by 6.8 mm.
    params, sensor = PLANTS[name]
    gains = commissioned(name)[6]
    valve = gains['synchroniser']
    assert valve['dead_zone_retract_left'] > valve['dead_zone_left'] or name == 'fast'
    data, trajectory = lift(params, sensor, gains, travel=-0.02)
    t, e = data['t'], data['r'] - data['y_true']
    assert np.max(np.abs(e[t > 1.0])) < 2e-3                          # tracking, m
    assert np.max(np.abs(data['y_true'][:, 0] - data['y_true'][:, 1])) < 1e-3   # sync, m
    assert np.max(np.abs(e[t > trajectory.end_time + 1.0])) < 5e-4    # settled at the goal


def _result(gain=(8.0, 5.0), width=(0.0032, 0.0040), delay=0.030, lag=0.035,
            sensor_period=0.1, noise=5e-5, hydraulic=None) -> CommissioningResult:
    result = CommissioningResult(sensor_period=(sensor_period, 1.0), sensor_noise=(noise, 1.0),
                                 hydraulic_frequency=hydraulic)
    for side in SIDES:
        for j, direction in enumerate(('extend', 'retract')):
            result.velocity_gain[side][direction] = (gain[j], 0.9)
            result.dead_zone[side][direction] = (width[j], 0.9)
            result.delay[side][direction] = (delay, 0.5)
            result.lag[side][direction] = (lag, 0.5)
    return result


def test_design_rule_places_bandwidths_by_the_loop_delay_and_the_model_lag():
    gains = design_gains(_result(), 0.01, 'bandwidth')
    smc = gains['smc_left']
    # θ = D + τ + T/2 + T_s/2 = 0.12 s; ω_m = 1.6/(D + τ + T/2) = 22.9 rad/s;
    # ω_o = min(ω_m, 2/(T/2 + T_s/2)) = 22.9; ω_c = min(0.6/θ, ω_o/4) = 5 rad/s
    assert smc['model_bandwidth'] == pytest.approx(1.6 / 0.07, rel=1e-3)
    assert smc['observer_bandwidth'] == pytest.approx(1.6 / 0.07, rel=1e-3)
    assert smc['c2'] == pytest.approx(10.0, rel=1e-3) and smc['c1'] == pytest.approx(25.0)
    assert smc['k1'] == pytest.approx(2.5) and smc['k0'] == pytest.approx(2.5)
    assert smc['velocity_gain'] == 8.0                      # the larger of the directions
    assert smc['dead_zone_left'] == 0.0032                  # per direction in the valve inverse
    assert smc['dead_zone_retract_left'] == 0.0040
    assert smc['flow_gain_extend_left'] == 1.0 and smc['flow_gain_retract_left'] == 0.625
    assert gains['identifier']['dead_zone_retract_left'] == 0.0040   # per direction too
    assert gains['synchroniser']['sync_gain'] == pytest.approx(5.0 / (5000 * 16.0), rel=1e-3)
    # a fast sensor, no dead time: the observer bound ω_o/4 decides
    fast = design_gains(_result(delay=0.0, lag=0.015, sensor_period=0.01), 0.01,
                        'bandwidth')['smc_left']
    assert fast['model_bandwidth'] == pytest.approx(80.0)
    assert fast['c2'] == pytest.approx(2 * 20.0)
    # a hydraulic mode seen in the data caps the model bandwidth at half of it
    capped = design_gains(_result(delay=0.0, lag=0.015, sensor_period=0.01,
                                  hydraulic={'left': (120.0, 0.9)}), 0.01, 'bandwidth')
    assert capped['smc_left']['model_bandwidth'] == pytest.approx(60.0)
    assert capped['smc_right']['model_bandwidth'] == pytest.approx(80.0)


def test_bench_rule_keeps_the_bench_law_and_takes_the_identified_model():
    # default rule: the surface and reaching law of the bench design, the identified gain,
    # dead zones and flow gains, the model lag of the identified plant when slower than 60 rad/s
    assert design.DEFAULT_RULE == 'bench'
    smc = design_gains(_result(), 0.01)['smc_left']
    bench = design.BENCH
    assert (smc['c1'], smc['c2'], smc['k0'], smc['k1'], smc['phi']) == (
        bench['c1'], bench['c2'], bench['k0'], bench['k1'], bench['phi'])
    assert smc['velocity_gain'] == 8.0 and smc['flow_gain_retract_left'] == 0.625
    # behind the 10 Hz sensor of _result: the ESO by the hold (0.66/(T/2 + T_s/2) = 12 rad/s)
    # and the model lag with it (ω_o/0.6 = 20 rad/s, below the plant's 1.6/0.07 = 22.9)
    assert smc['observer_bandwidth'] == pytest.approx(0.66 / 0.055, rel=1e-3)
    assert smc['model_bandwidth'] == pytest.approx(0.66 / 0.055 / 0.6, rel=1e-3)
    fast = design_gains(_result(sensor_period=0.01), 0.01)['smc_left']
    assert fast['model_bandwidth'] == pytest.approx(1.6 / 0.07, rel=1e-3)   # slower plant
    assert fast['observer_bandwidth'] == 21.72          # the bench's, below the model lag
    twenty = design_gains(_result(sensor_period=0.05), 0.01)['smc_left']   # 20 Hz: unchanged
    assert twenty['observer_bandwidth'] == 21.72
    quick20 = design_gains(_result(delay=0.0, lag=0.005, sensor_period=0.05), 0.01)['smc_left']
    assert quick20['model_bandwidth'] == 60.0 and quick20['observer_bandwidth'] == 21.72
    quick = design_gains(_result(delay=0.0, lag=0.005, sensor_period=0.01), 0.01)['smc_left']
    assert quick['model_bandwidth'] == 60.0 and quick['observer_bandwidth'] == 21.72
    # time-scaled variant: a plant with 4x the bench's dead time gets a 4x slower law
    scaled = design_gains(_result(delay=0.03, lag=0.045, sensor_period=0.01), 0.01,
                          'bench_scaled')['smc_left']
    assert scaled['c2'] == pytest.approx(bench['c2'] / 4, rel=1e-3)
    assert scaled['c1'] == pytest.approx(bench['c1'] / 16, rel=1e-3)
    with pytest.raises(ValueError, match='unknown design rule'):
        design_gains(_result(), 0.01, 'tuned')


def test_design_refuses_a_result_without_a_moving_cylinder():
    params, sensor = PLANTS['nominal']
    # 3 mA never opens an 8 % (3.2 mA) dead zone: no direction moves
    plan, t, current, reading, true = commission(params, sensor,
                                                 CommissioningConfig(max_current=0.003))
    assert plan.reason == 'done' and np.max(np.abs(true - np.array(START))) < 5e-4
    result = analyse(t, current, reading, plan.config)
    assert all(result.velocity_gain[s][d][1] == 0.0 for s in SIDES
               for d in ('extend', 'retract'))
    with pytest.raises(ValueError, match='no velocity_gain'):
        design_gains(result, 0.01)


def test_overlay_is_a_params_file_of_parameters_the_nodes_declare():
    result, gains = commissioned('slow')[5:]
    params = overlay(result, gains)
    text = yaml.safe_dump(params, sort_keys=False)             # builtin types only
    assert yaml.safe_load(text) == params
    known = {
        'smc_left': set(PARAMETER_DOC), 'smc_right': set(PARAMETER_DOC),
        'synchroniser': set(PARAMETER_DOC),
        'displacement_filter': {p.name for p in FILTER_PARAMETERS},
        'identifier': {p.name for p in ESTIMATOR_PARAMETERS + PUBLISH_PARAMETERS},
    }
    for node, names in known.items():
        values = params[f'/**/{node}']['ros__parameters']
        assert values and set(values) <= names, node
    assert not any('lift_manager' in key for key in params)
    record = params['/**/commissioning_record']['ros__parameters']
    assert record['sensor_period']['value'] == pytest.approx(0.1)
    assert record['velocity_gain']['right']['extend']['value'] > 0
    assert params['/**/displacement_filter']['ros__parameters']['max_rejections'] == 2


def test_abort_and_a_lost_sensor_end_the_plan_at_once():
    plan = CommissioningPlan(CommissioningConfig(), np.array(START))
    assert plan.stimulus(0.0, np.array(START)) is not None
    plan.abort('estop')
    assert plan.stimulus(0.01, np.array(START)) is None and plan.reason == 'aborted: estop'
    plan = CommissioningPlan(CommissioningConfig(), np.array(START))
    answers = [plan.stimulus(k * 0.01, np.full(2, np.nan)) for k in range(80)]
    assert answers[0] is not None and answers[-1] is None
    assert 'no valid reading' in plan.reason


def test_stimulus_stays_within_travel_on_a_fast_valve_with_almost_no_dead_zone():
    params = PlantParams(segment_mass=0.0, valve_gain_extend=[3.0, 3.0],
                         valve_gain_retract=[3.0, 3.0], dead_zone=[0.01, 0.01],
                         rated_flow=[160 * LPM, 160 * LPM])
    plan, t, current, reading, true = commission(params, SensorParams(sample_period=0.1))
    assert plan.reason == 'done'
    assert np.max(np.abs(true - np.array(START))) < plan.config.max_travel
    result = analyse(t, current, reading, plan.config)
    gain = true_figures(params)['left', 'extend'][0]
    assert result.velocity_gain['left']['extend'][0] == pytest.approx(gain, rel=0.10)


@pytest.mark.parametrize('name', ['nominal', 'slow'])
def test_the_finish_levels_a_segment_that_started_twisted_at_the_pose_it_was_held_at(name):
    """An untuned loop lets a hold twist before commissioning (2.5 mm on a wide-family plant,
    all of it sync error of the next lift): the finish takes each cylinder to the hold
    reference, not back to where it started."""
    params, sensor = PLANTS[name]
    start, level = (0.2500, 0.2520), np.array([0.2508, 0.2508])
    plan, t, _, _, true = commission(params, sensor, start=start, finish_position=level)
    assert plan.reason == 'done'
    np.testing.assert_array_equal(plan.finish_position, level)
    c = plan.config
    ended = true[-1]
    assert np.all(np.abs(ended - level) <= c.finish_tolerance + 2e-4), ended - level
    assert abs(ended[0] - ended[1]) < 1e-3 < abs(start[0] - start[1])


def test_a_finish_position_out_of_reach_or_invalid_falls_back_to_the_start_of_both():
    config = CommissioningConfig()
    start = np.array([0.25, 0.30])
    far = start + np.array([config.finish_reach + 1e-4, -0.001])
    plan = CommissioningPlan(config, start, far)     # one out of reach: neither moves there
    np.testing.assert_array_equal(plan.finish_position, start)
    plan = CommissioningPlan(config, start, np.array([math.nan, 0.301]))
    np.testing.assert_array_equal(plan.finish_position, start)
    plan = CommissioningPlan(config, start, start + np.array([0.001, -0.001]))
    np.testing.assert_array_equal(plan.finish_position, [0.251, 0.299])
    np.testing.assert_array_equal(CommissioningPlan(config, start).finish_position, start)


def test_a_finish_position_past_a_bound_of_the_plan_or_twisting_the_segment_is_not_taken():
    config = CommissioningConfig()
    # no nearer a stroke end than end_margin (5 mm), unless the start already was
    plan = CommissioningPlan(config, np.array([0.006, 0.006]), np.array([0.003, 0.0065]))
    np.testing.assert_array_equal(plan.finish_position, [0.006, 0.006])
    plan = CommissioningPlan(config, np.array([1.194, 1.194]), np.array([1.1955, 1.193]))
    np.testing.assert_array_equal(plan.finish_position, [1.194, 1.194])
    plan = CommissioningPlan(config, np.array([0.004, 0.004]), np.array([0.0045, 0.0042]))
    np.testing.assert_array_equal(plan.finish_position, [0.0045, 0.0042])  # away from the end
    # within the travel budget: 0.8 x 4 mm = 3.2 mm, below finish_reach
    small = CommissioningConfig(max_travel=0.004)
    plan = CommissioningPlan(small, np.array([0.25, 0.25]), np.array([0.2535, 0.2520]))
    np.testing.assert_array_equal(plan.finish_position, [0.25, 0.25])
    plan = CommissioningPlan(small, np.array([0.25, 0.25]), np.array([0.2530, 0.2520]))
    np.testing.assert_array_equal(plan.finish_position, [0.2530, 0.2520])
    # each within reach, but 7 mm more twist than the start: the plan would abort at 6 mm
    start = np.array([0.250, 0.254])
    plan = CommissioningPlan(config, start, np.array([0.2535, 0.2505]))
    np.testing.assert_array_equal(plan.finish_position, start)
    plan = CommissioningPlan(config, start, np.array([0.2512, 0.2527]))    # 2.5 mm: taken
    np.testing.assert_array_equal(plan.finish_position, [0.2512, 0.2527])


P_NS = 10_000_000               # ns, the supervisor's 10 ms measurements


def _supervisor_commissioning(held, position, raw=None, stop_at=None, steps=1500):
    """A supervisor that holds ``held`` (enabled there), then measures ``position`` (m) with
    the raw reading ``raw`` (default the same) and runs a commissioning from that hold on
    it; a fixed reading moves no valve, so the plan skips both directions and finishes in
    ~8 s. ``stop_at`` (step) calls stop. Returns (supervisor, events, last reference)."""
    supervisor = LiftSupervisor(SupervisorConfig(enable_on_start=True, output_timeout_periods=0))
    supervisor.step(0, np.asarray(held))
    supervisor.step(P_NS, np.asarray(position))
    config = CommissioningConfig(max_current=0.003, ramp_rate=0.0015)
    assert supervisor.commission(config).accepted
    events, reference = [], None
    for k in range(2, steps):
        if k == stop_at:
            supervisor.stop()
        reference = supervisor.step(k * P_NS, np.asarray(position),
                                    raw=None if raw is None else np.asarray(raw))
        events += supervisor.drain_events()
        if supervisor.state.name == 'HOLDING':
            break
    assert supervisor.state.name == 'HOLDING'
    return supervisor, events, reference


def test_a_finished_commissioning_holds_the_reference_it_was_given_an_ended_one_where_it_is():
    held, twisted = np.array([0.25, 0.25]), np.array([0.2505, 0.2515])
    supervisor, events, reference = _supervisor_commissioning(held, twisted)
    # the programme ran to its end (the fixed reading identifies nothing: the analysis says so)
    assert any('no velocity_gain' in e.reason for e in events if e.kind == 'commissioning')
    np.testing.assert_array_equal(reference.position, held)
    np.testing.assert_array_equal(supervisor.goal, held)
    # stopped (or aborted) on the way: held where the lift is, nothing analysed
    supervisor, events, reference = _supervisor_commissioning(held, twisted, stop_at=100)
    np.testing.assert_array_equal(reference.position, twisted)
    assert [e.reason for e in events if e.kind == 'commissioning'] == ['stop requested']


def test_a_plan_that_ends_itself_early_is_an_aborted_commissioning_not_analysed():
    """The plan's own bounds (here no valid reading for sensor_timeout) abort the run: the
    lift holds where it is and no overlay comes of it (it was analysed and adopted as
    'done')."""
    held = np.array([0.25, 0.25])
    supervisor, events, reference = _supervisor_commissioning(
        held, np.array([0.2505, 0.2515]), raw=np.full(2, np.nan), steps=200)
    assert supervisor.commissioned is None
    aborted = [e for e in events if e.kind == 'commissioning']
    assert aborted and aborted[0].reason.startswith('no valid reading for'), aborted
    assert not any('done' in e.text for e in events)
    np.testing.assert_array_equal(reference.position, [0.2505, 0.2515])


def test_a_slow_sensors_gate_floor_reaches_the_filter_as_a_setting_it_accepts_live():
    """gate_min_abs = 2 mm + 30 mm/s · T_s behind a slow sensor (5 mm at 10 Hz), the 2 mm
    floor for one as fast as the loop (written, so a live overlay after a slow one does not
    keep the wide gate); the overlay's filter section over the node's defaults is a valid
    live setting (``filter_settings``, as the node validates a parameter change) and within
    each parameter's declared range."""
    slow = design_gains(_result(sensor_period=0.1), 0.01)['displacement_filter']
    assert slow['gate_min_abs'] == pytest.approx(0.005)
    assert design_gains(_result(sensor_period=0.05), 0.01)['displacement_filter'][
        'gate_min_abs'] == pytest.approx(0.0035)
    assert design_gains(_result(sensor_period=0.01), 0.01)['displacement_filter'][
        'gate_min_abs'] == pytest.approx(0.002)
    declared = {p.name: p for p in FILTER_PARAMETERS + RANGE_PARAMETERS}
    values = {name: p.default for name, p in declared.items()}
    for name, value in slow.items():
        p = declared[name]
        assert not getattr(p, 'read_only', False), name
        if isinstance(value, float) and p.low is not None:
            assert p.low <= value <= p.high, name
    settings = filter_settings({**values, **slow})
    assert settings.config.gate_min_abs == pytest.approx(0.005)
    assert settings.config.sample_detection == 'change' and settings.config.max_rejections == 2


def test_commissioning_sets_the_valve_inverses_hold_band_and_hysteresis_in_every_valve_section():
    """dead_zone_hold_band 0.2 mm behind a slow sensor, the shipped 0.1 mm otherwise (written
    both ways, so a live overlay after a slow one does not keep the wide band), in each
    section that builds the valve inverse and in none that does not."""
    for period, band in ((0.1, 2e-4), (0.05, 2e-4), (0.01, 1e-4)):
        gains = design_gains(_result(sensor_period=period), 0.01)
        for node in ('smc_left', 'smc_right', 'synchroniser'):
            assert gains[node]['dead_zone_hold_band'] == pytest.approx(band), (node, period)
            assert gains[node]['dead_zone_hold_hysteresis'] == pytest.approx(1e-3)
        assert 'dead_zone_hold_band' not in gains['identifier']
    from segment_lift_ros.core.methods import DEFAULTS
    assert design.HOLD_BAND == DEFAULTS['dead_zone_hold_band']        # the shipped default
