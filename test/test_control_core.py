"""Controllers, observers, coupling and dead zone (core, no ROS)."""
import math

import numpy as np
import pytest

from segment_lift_ros.core import methods
from segment_lift_ros.core.closed_loop import ClosedLoop
from segment_lift_ros.core.deadzone import (DeadZoneCompensator, dead_zone_output,
                                            identify_dead_zone)
from segment_lift_ros.core.hydraulics import DualCylinderPlant, PlantParams
from segment_lift_ros.core.observers import AdaptiveFeedforward, ExtendedStateObserver
from segment_lift_ros.core.smc import improved_reaching_law
from segment_lift_ros.core.synchronisation import SingleNeuronPID
from segment_lift_ros.core.trajectory import KinematicLimits, MotionState, TrajectoryPlanner, Waypoint


# --- reaching law: the sign correction of eq. 25 -----------------------------------------

@pytest.mark.parametrize('s', [-50.0, -1.0, -1e-3, 1e-3, 1.0, 50.0])
def test_corrected_reaching_law_satisfies_s_times_sdot_negative(s):
    s_dot = -improved_reaching_law(s, k0=2.4, k1=2.4, phi=1.0)
    assert s * s_dot < 0


def test_printed_reaching_law_would_violate_lyapunov_for_negative_s():
    s = -2.0
    printed = -2.4 * math.tanh(abs(s)) - 2.4 * abs(s) ** math.tanh(abs(s))
    assert s * printed > 0           # the paper's eq. 25 pushes s further away
    assert s * -improved_reaching_law(s, 2.4, 2.4, 1.0) < 0


def test_reaching_law_is_odd_and_zero_at_zero():
    assert improved_reaching_law(0.0, 2.4, 2.4, 1.0) == 0.0
    for s in (0.3, 4.0):
        assert improved_reaching_law(-s, 2.4, 2.9, 0.5) == -improved_reaching_law(s, 2.4, 2.9, 0.5)


# --- ESO ------------------------------------------------------------------------------

def test_eso_recovers_a_constant_disturbance_of_the_model():
    aa, bb0, period = (0.0, 3600.0, 96.0), 8.8 * 3600.0, 0.01
    eso = ExtendedStateObserver(aa, bb0, bandwidth=40.0, period=period)
    eso.reset(0.0, 0.0)
    # simulate the model exactly with a constant input and disturbance, fine steps
    x = np.zeros(3)
    u, d = 0.001, -20.0
    h = period / 200
    for _ in range(500):
        for _ in range(200):
            jerk = -aa[1] * x[1] - aa[2] * x[2] + bb0 * u + d
            x = x + h * np.array([x[1], x[2], jerk])
        eso.update(x[0], u)
    assert eso.disturbance == pytest.approx(d, rel=0.02)
    assert eso.z[1] == pytest.approx(x[1], rel=0.01)     # velocity estimate


@pytest.mark.parametrize('bandwidth', [21.8, 40.0])
def test_eso_tracks_a_constant_speed_lift_without_bias(bandwidth):
    # A ramp y = v t with constant u and d is an exact trajectory of the model (ẏ = v, ÿ = 0,
    # d = aa1 v − bb0 u). The sampled measurement must not bias ÿ̂: the old zero-order-hold
    # discretisation of y gave ÿ̂ = −10.6 mm/s² at 20 mm/s (ω_o = 21.8 rad/s), which the
    # sliding surface turned into a 0.75 mm steady lead of the cylinders.
    aa, bb0, period, speed, u = (0.0, 3600.0, 96.0), 2.72 * 3600.0, 0.01, 0.020, 0.004
    eso = ExtendedStateObserver(aa, bb0, bandwidth=bandwidth, period=period)
    eso.reset(0.0, 0.0)
    for k in range(1, 1500):
        eso.update(speed * k * period, u)
    assert abs(eso.z[0] - speed * 1499 * period) < 1e-9          # m
    assert eso.z[1] == pytest.approx(speed, abs=1e-9)             # m/s
    assert abs(eso.z[2]) < 1e-6                                    # m/s² (old: 1.06e-2)
    assert eso.disturbance == pytest.approx(aa[1] * speed - bb0 * u, abs=1e-6)


def test_three_state_observer_tracks_a_model_ramp_without_bias():
    # Without a disturbance state (the classic SMC's observer) a ramp is a model trajectory
    # when bb0 u = aa1 v; the first-order hold must then be exact too, and z[3] stays 0.
    aa, period, speed = (0.0, 3600.0, 96.0), 0.01, 0.015
    bb0 = 8.0 * 3600.0
    eso = ExtendedStateObserver(aa, bb0, bandwidth=30.0, period=period,
                                estimate_disturbance=False)
    eso.reset(0.0, 0.0)
    for k in range(1, 1500):
        eso.update(speed * k * period, aa[1] * speed / bb0)
    assert eso.z[1] == pytest.approx(speed, abs=1e-9)
    assert abs(eso.z[2]) < 1e-6 and eso.z[3] == 0.0


def test_eso_poles_are_at_minus_bandwidth():
    eso = ExtendedStateObserver((0.0, 3600.0, 96.0), 31680.0, bandwidth=30.0, period=0.01)
    poles = np.log(np.linalg.eigvals(eso.error_dynamics).astype(complex)) / 0.01
    assert np.allclose(poles.real, -30.0, atol=0.5)


# --- AFC ------------------------------------------------------------------------------

def test_afc_cancels_a_sinusoidal_error_at_its_frequency():
    afc = AdaptiveFeedforward(omega=10.0, period=0.01, step=0.05, phase=0.0, limit=1.0)
    # static plant: error = disturbance − u (the canceller must learn the disturbance)
    errors = []
    for k in range(3000):
        disturbance = 0.003 * math.sin(10.0 * 0.01 * k + 0.4)
        u = afc.update(errors[-1] if errors else 0.0)
        errors.append(disturbance - u)
    assert np.max(np.abs(errors[-300:])) < 0.1 * 0.003


# --- single-neuron PID ----------------------------------------------------------------

def test_single_neuron_output_sign_and_limit():
    neuron = SingleNeuronPID(gain=2e-4, output_limit=0.008)
    assert neuron.update(0.001) > 0            # left lags (ε > 0): more current
    neuron.reset()
    assert neuron.update(-0.001) < 0
    neuron.reset()
    for _ in range(2000):
        u = neuron.update(0.5)
    assert u == pytest.approx(0.008)
    assert abs(neuron.integral) <= neuron.integral_limit


def test_single_neuron_weights_stay_normalised_with_capped_integral_share():
    neuron = SingleNeuronPID()
    for _ in range(500):
        neuron.update(0.002)
    w = neuron.weights / np.sum(np.abs(neuron.weights))
    assert np.all(neuron.weights >= 0)
    # the output uses at most max_integral_share of integral action
    x_integral_only = SingleNeuronPID(initial_weights=(0.0, 1.0, 0.0), learning=(0, 0, 0))
    x_integral_only.integral = 10.0
    u = x_integral_only.update(0.0)
    assert u == pytest.approx(x_integral_only.gain * 0.2 * 10.0, rel=1e-6)
    assert w.sum() == pytest.approx(1.0)


# --- dead zone ------------------------------------------------------------------------

def test_dead_zone_compensation_inverts_the_valve():
    comp = DeadZoneCompensator(np.array([0.0032, 0.0032]), smoothing=2e-6)
    demand = np.array([0.0008, -0.0020])
    delivered = dead_zone_output(comp.compensate(demand), comp.width, comp.rated)
    assert delivered == pytest.approx(demand, abs=1e-6)


def test_dead_zone_identified_from_a_current_sweep_on_the_plant():
    plant = DualCylinderPlant(PlantParams(dead_zone=[0.10, 0.10], segment_mass=2000.0))
    plant.reset((0.5, 0.5))
    currents, velocities = [], []
    for i in np.concatenate([np.linspace(0, 0.008, 400), np.linspace(0, -0.008, 400)]):
        state = plant.step([i, i], 0.01)
        currents.append(i)
        velocities.append(state.velocity[0])
    up, down = identify_dead_zone(np.array(currents), np.array(velocities), threshold=5e-4)
    assert up == pytest.approx(0.004, abs=0.0006)        # 10 % of 40 mA (+ friction, spool lag)


@pytest.mark.parametrize('method', ['proposed', 'proposed_dz'])
def test_controller_model_gain_matches_the_plant_per_ampere_of_demand(method):
    # velocity_gain is per ampere beyond the dead zone; with compensation the controller's
    # demand u reaches the valve as u(1 − w/I_r) beyond the dead zone, so its model gain must
    # be scaled by 0.92 at 8 % dead zone (unscaled it was 9 % too high for proposed_dz).
    params = {'method': method}
    model = methods.controller_model(params, 'left')
    mixer = methods.build_mixer(params)
    plant = DualCylinderPlant(PlantParams(segment_mass=0.0, com_offset=0.0))
    plant.reset((0.3, 0.3))
    demand = 0.010 if method == 'proposed_dz' else 0.010 + 0.0032   # A
    for _ in range(300):
        current, _ = mixer.mix(np.array([demand, demand]), np.zeros(2))
        state = plant.step(current, 0.01)
    speed_per_demand = state.velocity[0] / (0.010 if method == 'proposed_dz' else 0.010)
    expected = model.bb0 / model.aa1 if method == 'proposed_dz' else methods.DEFAULTS['velocity_gain']
    assert speed_per_demand == pytest.approx(expected, rel=0.03)
    assert methods.demand_gain_factor(params, 'left') == pytest.approx(
        0.92 if method == 'proposed_dz' else 1.0)


# --- closed loop on the core plant ------------------------------------------------------

def _lift(control, plant_params, duration=30.0):
    planner = TrajectoryPlanner(KinematicLimits.uniform(0.007, 0.05, 0.5))
    trajectory = planner.plan(MotionState.at_rest([0.0, 0.0]), [Waypoint(np.array([0.14, 0.14]))],
                              1.0)
    loop = ClosedLoop(plant_params, control=control, seed=3)
    data = loop.run(trajectory.sample, duration)
    return data, trajectory


def test_proposed_smc_lifts_the_loaded_segment_within_the_paper_requirement():
    data, trajectory = _lift({'method': 'proposed_dz'},
                             PlantParams(segment_mass=3300.0, com_offset=0.15))
    t, e = data['t'], data['r'] - data['y_true']
    assert np.max(np.abs(e[t > 1.0])) < 4e-3                      # e < 4 mm throughout
    assert np.max(np.abs(data['y_true'][:, 0] - data['y_true'][:, 1])) < 2e-3
    assert np.all(np.abs(e[-50:]) < 2e-4)                          # final error < 0.2 mm
    assert trajectory.end_time < 30.0


def test_proposed_without_dead_zone_compensation_is_worse_than_with_it():
    plant = PlantParams(segment_mass=3300.0, com_offset=0.15)
    with_dz, _ = _lift({'method': 'proposed_dz'}, plant)
    without, _ = _lift({'method': 'proposed'}, plant)
    peak = lambda d: np.max(np.abs((d['r'] - d['y_true'])[d['t'] > 1.0]))  # noqa: E731
    assert peak(with_dz) < 0.5 * peak(without)


def test_dead_zone_hysteresis_keeps_the_overlap_side_for_dithering_demands():
    smooth = DeadZoneCompensator(np.array([0.0032]), smoothing=2e-6)
    sticky = DeadZoneCompensator(np.array([0.0032]), hysteresis=2e-5)
    dither = np.array([3e-5, -5e-6, 8e-6, -1e-5, 4e-6, -2e-6])
    smooth_sides = np.sign([smooth.compensate(np.array([u]))[0] for u in dither])
    sticky_sides = np.sign([sticky.compensate(np.array([u]))[0] for u in dither])
    assert np.count_nonzero(np.diff(smooth_sides)) >= 4      # the tanh inverse flips each time
    assert np.count_nonzero(np.diff(sticky_sides)) == 0      # the remembered side does not
    assert sticky.compensate(np.array([-5e-5]))[0] < -0.0032  # a real reversal crosses over
    sticky.reset()
    assert sticky.compensate(np.array([1e-6]))[0] == pytest.approx(1e-6 * 0.92)


def test_prbs_excitation_is_deterministic_bounded_and_windowed():
    from segment_lift_ros.core.excitation import PRBS
    a, b = PRBS(0.001, 0.05, 1.0, 3.0, seed=4), PRBS(0.001, 0.05, 1.0, 3.0, seed=4)
    t = np.arange(0.0, 4.0, 0.01)
    va, vb = np.array([a.value(x) for x in t]), np.array([b.value(x) for x in t])
    assert np.array_equal(va, vb)
    assert set(np.unique(va[(t >= 1.0) & (t < 3.0)])) == {-0.001, 0.001}
    assert np.all(va[(t < 1.0) | (t >= 3.0)] == 0.0)
    other = PRBS(0.001, 0.05, 1.0, 3.0, seed=4, channel=1)
    assert not np.array_equal(va, [other.value(x) for x in t])   # valves excited independently


def test_identified_model_guard_rejects_non_integrating_or_wrong_gain_models():
    from segment_lift_ros.core.smc import NominalModel, plausible_model
    nominal = NominalModel.valve_cylinder(8.8, 60.0, 0.8)
    assert plausible_model(NominalModel.valve_cylinder(6.0, 40.0, 0.5), nominal)[0]
    assert not plausible_model(NominalModel(322.0, 186.0, 44.6, 382.0), nominal)[0]
    assert not plausible_model(NominalModel.valve_cylinder(40.0, 60.0, 0.8), nominal)[0]
    assert not plausible_model(NominalModel(0.0, -5.0, 10.0, 100.0), nominal)[0]


def test_adopting_an_identified_model_scales_it_to_the_controllers_demand():
    from segment_lift_ros.core.smc import NominalModel
    nominal = NominalModel.valve_cylinder(8.8, 60.0, 0.8)
    identified = NominalModel.valve_cylinder(7.5, 30.0, 0.3)      # per ampere beyond the dz
    factor = methods.demand_gain_factor({'method': 'proposed_dz'}, 'left')   # 0.92
    gain = methods.adopt_identified(identified, nominal, 'gain', factor)
    assert (gain.aa0, gain.aa1, gain.aa2) == (nominal.aa0, nominal.aa1, nominal.aa2)
    assert gain.bb0 / gain.aa1 == pytest.approx(7.5 * 0.92)
    full = methods.adopt_identified(identified, nominal, 'full', factor)
    assert full.aa1 == identified.aa1 and full.bb0 == pytest.approx(identified.bb0 * 0.92)
    # without compensation the demand is the valve current: no scaling
    plain = methods.adopt_identified(identified, nominal, 'gain',
                                     methods.demand_gain_factor({'method': 'proposed'}, 'left'))
    assert plain.bb0 / plain.aa1 == pytest.approx(7.5)
    with pytest.raises(ValueError, match='kept out'):
        methods.adopt_identified(NominalModel.valve_cylinder(40.0, 60.0, 0.8), nominal, 'gain',
                                 factor)
    with pytest.raises(ValueError, match='adapt mode'):
        methods.adopt_identified(identified, nominal, 'both', factor)


@pytest.mark.parametrize('width', [0.040, 0.05, -0.001])
def test_a_dead_zone_at_or_beyond_the_rated_current_is_refused_by_the_controller(width):
    params = {'method': 'proposed_dz', 'dead_zone_left': width}
    with pytest.raises(ValueError, match='dead_zone_left'):
        methods.demand_gain_factor(params, 'left')
    with pytest.raises(ValueError, match='dead_zone_left'):
        methods.build_controller(params, 'left')
    assert methods.demand_gain_factor({**params, 'method': 'smc'}, 'left') == 1.0
