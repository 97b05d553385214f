"""Discrete model (7) <-> continuous model (16) and the validity check. No ROS."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import lfilter

from segment_lift_ros.core.model_conversion import (
    ContinuousModel, ValidityLimits, continuous_poles, continuous_to_discrete,
    discrete_to_continuous, model_is_valid, step_response, zoh_transfer)

DT = 0.01


def cylinder_model(omega_h: float, zeta: float = 0.8, velocity_gain: float = 5.0,
                   leak: float = 0.0) -> ContinuousModel:
    """Valve-controlled cylinder (paper eq. 6): velocity_gain (m/s per A) · ω² /
    ((s + leak)(s² + 2ζω s + ω²)); leak = 0 is the pure integrator."""
    den = np.polymul([1.0, leak], [1.0, 2 * zeta * omega_h, omega_h ** 2])
    return ContinuousModel(aa0=den[3], aa1=den[2], aa2=den[1],
                           bb0=velocity_gain * omega_h ** 2 * (1.0 if leak == 0 else leak))


# Hydraulic natural frequency 40 Hz (docs/design.md §4) and a slow 5 Hz variant, both integrating.
CASES = [cylinder_model(2 * np.pi * 40), cylinder_model(2 * np.pi * 5),
         ContinuousModel(aa0=0.0, aa1=900.0, aa2=50.0, bb0=4500.0, dc=-30.0)]


@pytest.mark.parametrize('model', CASES)
def test_round_trip_continuous_discrete_continuous(model):
    theta = continuous_to_discrete(model, DT)
    back = discrete_to_continuous(theta, DT)
    assert np.allclose(back.as_tuple(), model.as_tuple(), rtol=1e-6, atol=1e-9)
    # back through the poles' logarithm (np.roots): the 40 Hz case's gain comes back 1.3e-9
    # off on an AMD EPYC with numpy 2.4.6 (2.5 rad per sample), within 1e-9 before; a wrong formula
    # is off by percent
    assert np.allclose(continuous_to_discrete(back, DT), theta, rtol=1e-8, atol=1e-14)


@pytest.mark.parametrize('model', CASES)
def test_step_responses_agree_at_the_sample_instants(model):
    """Eq. 7 (one numerator tap) vs the exact ZOH response of eq. 16 over 2 s: the single tap
    only shifts the transient by about a sample, < 1 % of the 2 s response."""
    theta = continuous_to_discrete(model, DT)
    n = 200
    num, den = zoh_transfer(model, DT)
    exact = lfilter(num, den, np.ones(n))
    discrete = step_response(theta, n)
    assert np.max(np.abs(discrete - exact)) < 0.01 * np.max(np.abs(exact))
    # Integrating: the steady ramp rate (m/s per A) is matched exactly.
    assert np.isclose(np.diff(discrete)[-1], np.diff(exact)[-1], rtol=1e-6)


def test_non_integrating_model_keeps_its_dc_gain():
    model = ContinuousModel(aa0=200.0, aa1=150.0, aa2=27.0, bb0=400.0, dc=10.0)  # s=-2,-5,-20
    theta = continuous_to_discrete(model, DT)
    dc_discrete = theta[3] / (1.0 + theta[:3].sum())
    assert np.isclose(dc_discrete, model.bb0 / model.aa0, rtol=1e-9)
    back = discrete_to_continuous(theta, DT)
    assert np.allclose(back.as_tuple(), model.as_tuple(), rtol=1e-6)
    assert np.allclose(sorted(back.poles.real), [-20.0, -5.0, -2.0], rtol=1e-6)


def test_identified_integrator_slightly_off_the_unit_circle_becomes_an_integrator():
    theta = continuous_to_discrete(CASES[0], DT)
    # An estimate puts the integrator at z = 1.0002 (s = +0.02 rad/s): still an integrator.
    z = np.roots(np.r_[1.0, theta[:3]])
    z[np.argmin(np.abs(z - 1.0))] = 1.0002
    perturbed = theta.copy()
    perturbed[:3] = np.real(np.poly(z))[1:]
    model = discrete_to_continuous(perturbed, DT)
    assert model.aa0 == 0.0
    assert np.isclose(model.bb0 / model.aa1, 5.0, rtol=0.01)   # 5 m/s per A ramp rate


def test_complex_pair_maps_to_complex_pair():
    s, integrator = continuous_poles(continuous_to_discrete(CASES[1], DT), DT)
    expected = np.roots(CASES[1].denominator)
    assert np.allclose(np.sort_complex(s), np.sort_complex(expected), atol=1e-6)
    assert integrator.sum() == 1


def test_negative_real_pole_is_refused_with_a_clear_error():
    # (z − 1)(z + 0.5)(z − 0.5): z = −0.5 has no continuous equivalent.
    theta = np.r_[np.poly([1.0, -0.5, 0.5])[1:], 0.05, 0.0]
    with pytest.raises(ValueError, match='negative real axis'):
        discrete_to_continuous(theta, DT)
    valid, reason = model_is_valid(theta, DT)
    assert not valid and 'negative real' in reason


def test_model_validity_check():
    good = continuous_to_discrete(CASES[0], DT)
    assert model_is_valid(good, DT, fit=0.9) == (True, 'ok')
    valid, reason = model_is_valid(good, DT, fit=0.2)
    assert not valid and 'fit' in reason
    wrong_sign = good.copy()
    wrong_sign[3] = -good[3]
    valid, reason = model_is_valid(wrong_sign, DT)
    assert not valid and 'b1' in reason
    unstable = np.r_[np.poly([1.05, 0.5, 0.3])[1:], 0.05, 0.0]
    valid, reason = model_is_valid(unstable, DT)
    assert not valid and 'outside' in reason
    double_integrator = np.r_[np.poly([1.0, 1.0, 0.3])[1:], 0.05, 0.0]
    valid, reason = model_is_valid(double_integrator, DT)
    assert not valid and 'integrating' in reason
    assert model_is_valid(double_integrator, DT, limits=ValidityLimits(max_integrators=2))[0]
    light = continuous_to_discrete(cylinder_model(2 * np.pi * 5, zeta=0.05), DT)
    assert model_is_valid(light, DT)[0]
    valid, reason = model_is_valid(light, DT, limits=ValidityLimits(min_damping=0.2))
    assert not valid and 'damping' in reason
    assert model_is_valid(good, DT, limits=ValidityLimits(min_damping=0.2))[0]   # ζ = 0.8
    assert not model_is_valid([np.nan, 0, 0, 0.1, 0], DT)[0]
    assert not model_is_valid([0.1, 0.2], DT)[0]
