"""The control methods of the comparison, built from one flat parameter dict.

Methods (docs/design.md §6):

* ``pid``          PID per cylinder, no coupling, no dead-zone compensation;
* ``smc``          plain SMC (classic exponential reaching law, no ESO disturbance, no AFC);
* ``proposed``     improved-reaching-law SMC + ESO + AFC + deviation coupling with a
                   single-neuron PID (the paper's method);
* ``proposed_dz``  the proposed method plus valve dead-zone compensation (shipped default).

The same builders serve the ROS nodes (smc_controller builds one side, synchroniser the mixer)
and the ROS-free batch loop, so a batch run and a node run compute the same numbers.
"""
from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from ..parameters import Param
from .baselines import PIDController
from .deadzone import DeadZoneCompensator
from .excitation import PRBS
from .observers import AdaptiveFeedforward
from .smc import (ClassicSMC, NominalModel, SlidingModeController, SMCGains,
                  adapt_velocity_gain, plausible_model)
from .synchronisation import (DeviationCoupling, ReferenceCoupling, SingleNeuronPID,
                              ValveMixer)

METHODS = ('pid', 'smc', 'proposed', 'proposed_dz')
SYNC_MODES = ('current', 'reference')

# One controller node per side reads these from its own params section (the shipped file
# gives smc_left k0 = k1 = 2.4 and smc_right 2.9, the paper's gains); the synchroniser, which
# drives both valves, takes the per-valve dead-zone widths *_left / *_right.
DEFAULTS: dict[str, Any] = {
    'method': 'proposed_dz',
    'period': 0.01,
    'rated_current': 0.040,
    # nominal model (eq. 16 via eq. 6): velocity gain per ampere of valve current beyond the
    # dead zone, bandwidth, damping
    'velocity_gain': 8.8, 'model_bandwidth': 60.0, 'model_damping': 0.8,
    'observer_bandwidth': 40.0,
    # improved reaching law (paper gains)
    'c1': 30.0, 'c2': 30.0, 'k0': 2.4, 'k1': 2.4, 'phi': 1.0,
    # classic SMC baseline
    'smc_epsilon': 2.4, 'smc_rate': 5.0,
    # AFC (paper eq. 29: ω_d = 10 rad/s; λ scaled to A/m per sample)
    'afc_omega': 10.0, 'afc_step': 0.0, 'afc_phase': 0.0, 'afc_limit': 0.004,
    # PID baseline
    'pid_kp': 0.5, 'pid_ki': 0.1, 'pid_kd': 0.0,
    # single-neuron PID coupling (paper kp = ki = 0.01, kd = 0 as learning rates)
    'sync_gain': 2.0e-4, 'sync_gain_rate': 0.0, 'sync_eta_p': 0.01, 'sync_eta_i': 0.01,
    'sync_eta_d': 0.0, 'sync_limit': 0.008,
    # where the coupling acts: 'current' (added to the valve currents by the synchroniser, the
    # paper's arrangement) or 'reference' (in each controller's reference, stages.controller)
    'sync_mode': 'current', 'sync_ref_gain': 5.0, 'sync_ref_limit': 0.002,
    'sync_ref_offset_limit': 0.002, 'sync_ref_release': 1.0,
    # dead zone (identified width, A) and compensation smoothing
    'dead_zone_left': 0.0032, 'dead_zone_right': 0.0032, 'dead_zone_smoothing': 2.0e-6,
    # per direction (commissioning): retracting width (< 0 = as the extending one) and each
    # direction's flow gain relative to velocity_gain, equalised by the compensator
    'dead_zone_retract_left': -1.0, 'dead_zone_retract_right': -1.0,
    'flow_gain_extend_left': 1.0, 'flow_gain_extend_right': 1.0,
    'flow_gain_retract_left': 1.0, 'flow_gain_retract_right': 1.0,
    # hold mode, on (0.2 mA; 0 = off): deadzone.py says what it does and costs; chosen by the
    # wide plant family's choose set (tools/family_sweep.py, docs/results.md §8)
    # (no coil reversals at rest) and costs (final error after short holds)
    'dead_zone_hysteresis': 0.0, 'dead_zone_hold_hysteresis': 2.0e-4, 'dead_zone_hold_side': 1.0,
    'dead_zone_hold_band': 1.0e-4, 'dead_zone_hold_dwell': 1.5,
    # identification excitation added to the valve demand (synchroniser; 0 A = off)
    'excitation_amplitude': 0.0, 'excitation_bit_period': 0.05, 'excitation_start': 0.0,
    'excitation_stop': 0.0, 'excitation_seed': 0,
}


def _get(params: dict[str, Any], key: str, side: str | None = None) -> Any:
    if side is not None and f'{key}_{side}' in params:
        return params[f'{key}_{side}']
    if key in params:
        return params[key]
    if side is not None and f'{key}_{side}' in DEFAULTS:
        return DEFAULTS[f'{key}_{side}']
    return DEFAULTS[key]


def merged(params: dict[str, Any] | None) -> dict[str, Any]:
    values = dict(DEFAULTS)
    values.update(params or {})
    if values['method'] not in METHODS:
        raise ValueError(f'method must be one of {METHODS}, got {values["method"]!r}')
    if values['sync_mode'] not in SYNC_MODES:
        raise ValueError(f'sync_mode must be one of {SYNC_MODES}, got {values["sync_mode"]!r}')
    return values


def nominal_model(params: dict[str, Any], side: str) -> NominalModel:
    return NominalModel.valve_cylinder(float(_get(params, 'velocity_gain', side)),
                                       float(_get(params, 'model_bandwidth', side)),
                                       float(_get(params, 'model_damping', side)))


def demand_gain_factor(params: dict[str, Any], side: str) -> float:
    """Cylinder speed per ampere of controller demand over speed per ampere beyond the dead zone.

    ``velocity_gain`` is the valve-cylinder's own figure: m/s per ampere of valve current beyond
    the dead zone (what the identifier measures, ``identification.effective_current``). With
    dead-zone compensation (``proposed_dz``) the controller's demand u reaches the valve as
    C(u) = u·(1 − w/I_r) + w·sgn(u) (``deadzone.py``), so per ampere of *demand* the cylinder moves
    ``velocity_gain·(1 − w/I_r)``; without compensation the demand is the valve current and the
    factor is 1 (the dead zone is then a disturbance for the ESO, as in the paper).
    """
    p = merged(params)
    if p['method'] != 'proposed_dz':
        return 1.0
    width, rated = float(_get(p, 'dead_zone', side)), float(p['rated_current'])
    if not 0.0 <= width < rated:
        raise ValueError(f'dead_zone_{side} must lie in [0, rated_current = {rated:g} A), '
                         f'got {width:g} A')
    return 1.0 - width / rated


def controller_model(params: dict[str, Any], side: str) -> NominalModel:
    """The nominal model as the controller's demand sees it: bb0 scaled by
    :func:`demand_gain_factor`."""
    model = nominal_model(params, side)
    return replace(model, bb0=model.bb0 * demand_gain_factor(params, side))


def adopt_identified(identified: NominalModel, nominal: NominalModel, mode: str,
                     demand_factor: float, tolerance: float = 3.0,
                     current: NominalModel | None = None, max_step: float | None = None,
                     bounds: tuple[float, float] | None = None) -> NominalModel:
    """The controller model to switch to for an identified model (adaptive controllers).

    ``identified``, ``nominal`` and ``current`` are per ampere beyond the dead zone (the
    identifier's and ``velocity_gain``'s unit); the guard ``smc.plausible_model`` compares the
    first two. ``mode`` 'gain' keeps the nominal poles and takes the identified velocity gain
    K = bb0/aa1 (``smc.adapt_velocity_gain``), 'full' takes the whole model. Guards:
    ``bounds`` (K_min, K_max) in m/(s·A) (e.g. from commissioning; default nominal ÷/×
    ``tolerance``) refuse a gain outside them; ``max_step`` limits the change against the
    ``current`` model's gain to a factor (1 + max_step) per adoption (the gain moves toward the
    identified one, never jumps). The result is scaled to the controller's own demand by
    ``demand_factor`` (:func:`demand_gain_factor`). Raises ValueError (the controller keeps
    its model) for an implausible model, a gain out of bounds or an unknown mode.
    """
    if mode not in ('gain', 'full'):
        raise ValueError(f"adapt mode must be 'gain' or 'full', got {mode!r}")
    ok, reason = plausible_model(identified, nominal, tolerance)
    if not ok:
        raise ValueError(f'identified model kept out: {reason}')
    gain = identified.bb0 / identified.aa1
    if bounds is not None and not bounds[0] <= gain <= bounds[1]:
        raise ValueError(f'identified model kept out: velocity gain {gain:.3g} m/(s·A) outside '
                         f'the bounds [{bounds[0]:.3g}, {bounds[1]:.3g}]')
    model = adapt_velocity_gain(nominal, identified) if mode == 'gain' else identified
    if current is not None and max_step is not None and current.aa1 > 0 and current.bb0 > 0:
        now = current.bb0 / current.aa1
        limited = min(max(gain, now / (1.0 + max_step)), now * (1.0 + max_step))
        model = replace(model, bb0=model.bb0 * limited / gain)
    return replace(model, bb0=model.bb0 * float(demand_factor))


def build_controller(params: dict[str, Any] | None, side: str):
    """One cylinder's controller for ``params['method']``; ``update(y, ẏ, r, ṙ, r̈, u_eff)``."""
    p = merged(params)
    method = p['method']
    period = float(p['period'])
    limit = float(p['rated_current'])
    if method == 'pid':
        return PIDController(kp=float(_get(p, 'pid_kp', side)), ki=float(_get(p, 'pid_ki', side)),
                             kd=float(_get(p, 'pid_kd', side)), period=period, output_limit=limit)
    gains = SMCGains(c1=float(_get(p, 'c1', side)), c2=float(_get(p, 'c2', side)),
                     k0=float(_get(p, 'k0', side)), k1=float(_get(p, 'k1', side)),
                     phi=float(_get(p, 'phi', side)))
    model = controller_model(p, side)
    if method == 'smc':
        return ClassicSMC(model=model, gains=gains, period=period,
                          observer_bandwidth=float(_get(p, 'observer_bandwidth', side)),
                          output_limit=limit, epsilon=float(_get(p, 'smc_epsilon', side)),
                          rate=float(_get(p, 'smc_rate', side)))
    afc = AdaptiveFeedforward(omega=float(_get(p, 'afc_omega', side)), period=period,
                              step=float(_get(p, 'afc_step', side)),
                              phase=float(_get(p, 'afc_phase', side)),
                              limit=float(_get(p, 'afc_limit', side)))
    return SlidingModeController(model=model, gains=gains, period=period,
                                 observer_bandwidth=float(_get(p, 'observer_bandwidth', side)),
                                 output_limit=limit, afc=afc)


def build_reference_coupling(params: dict[str, Any] | None,
                             side: str) -> ReferenceCoupling | None:
    """One side's deviation coupling in its reference (``sync_mode: reference``, methods
    proposed and proposed_dz; None otherwise). The neuron has gain ``sync_ref_gain`` (mm/s of
    reference velocity per mm of coupling error, i.e. 1/s), output limit ``sync_ref_limit``
    (m/s), the synchroniser's η_P, η_D and no integral weight (the reference integrates
    already: ``synchronisation.ReferenceCoupling``)."""
    p = merged(params)
    if p['sync_mode'] != 'reference' or p['method'] not in ('proposed', 'proposed_dz'):
        return None
    neuron = SingleNeuronPID(gain=float(_get(p, 'sync_ref_gain', side)) * 1e-3,
                             learning=(float(_get(p, 'sync_eta_p', side)), 0.0,
                                       float(_get(p, 'sync_eta_d', side))),
                             initial_weights=(1.0, 0.0, 0.0),
                             period=float(p['period']),
                             output_limit=float(_get(p, 'sync_ref_limit', side)))
    return ReferenceCoupling(neuron, period=float(p['period']),
                             offset_limit=float(_get(p, 'sync_ref_offset_limit', side)),
                             release=float(_get(p, 'sync_ref_release', side)))


def build_mixer(params: dict[str, Any] | None) -> ValveMixer:
    """The synchroniser's output stage for ``params['method']``."""
    p = merged(params)
    method = p['method']
    coupling = None
    if method in ('proposed', 'proposed_dz') and p['sync_mode'] == 'current':
        def neuron(side: str) -> SingleNeuronPID:
            return SingleNeuronPID(gain=float(_get(p, 'sync_gain', side)),
                                   gain_rate=float(_get(p, 'sync_gain_rate', side)),
                                   learning=(float(_get(p, 'sync_eta_p', side)),
                                             float(_get(p, 'sync_eta_i', side)),
                                             float(_get(p, 'sync_eta_d', side))),
                                   period=float(p['period']),
                                   output_limit=float(_get(p, 'sync_limit', side)))
        coupling = DeviationCoupling(neuron('left'), neuron('right'))
    compensator = None
    if method == 'proposed_dz':
        def pair(key: str) -> np.ndarray:
            return np.array([float(_get(p, key, 'left')), float(_get(p, key, 'right'))])

        width = pair('dead_zone')
        retract = pair('dead_zone_retract')
        compensator = DeadZoneCompensator(
            width, width_retract=np.where(retract < 0, width, retract),
            gain_extend=pair('flow_gain_extend'), gain_retract=pair('flow_gain_retract'),
            rated=float(p['rated_current']), smoothing=float(p['dead_zone_smoothing']),
            hysteresis=float(p['dead_zone_hysteresis']),
            hold_hysteresis=float(p['dead_zone_hold_hysteresis']),
            hold_side=float(p['dead_zone_hold_side']),
            hold_band=float(p['dead_zone_hold_band']),
            hold_dwell=float(p['dead_zone_hold_dwell']), period=float(p['period']))
    excitation = ()
    if float(p['excitation_amplitude']) > 0:
        excitation = tuple(PRBS(float(p['excitation_amplitude']), float(p['excitation_bit_period']),
                                float(p['excitation_start']), float(p['excitation_stop']),
                                int(p['excitation_seed']), channel) for channel in (0, 1))
    return ValveMixer(coupling, compensator, rated=float(p['rated_current']),
                      excitation=excitation)


# Description, unit and range of every key above (ROS parameter descriptors). ``method``,
# ``period`` and ``rated_current`` shape the law itself and are fixed at start; every other
# key is a gain or a model figure that the stages take live (``core.stages``).
_FIXED = frozenset({'method', 'period', 'rated_current'})
PARAMETER_DOC: dict[str, tuple[str, str, float | None, float | None]] = {
    'method': ('control method: pid | smc | proposed | proposed_dz', '', None, None),
    'period': ('control period', 's', 1e-4, 1.0),
    'rated_current': ('valve rated current', 'A', 1e-4, 1.0),
    'velocity_gain': ('nominal model: cylinder speed per ampere of valve current beyond the dead '
                      'zone', 'm/(s·A)', 0.0, 1e4),
    'model_bandwidth': ('nominal model: valve/hydraulic bandwidth ω', 'rad/s', 0.1, 1e4),
    'model_damping': ('nominal model: damping ratio ζ', '-', 0.0, 10.0),
    'observer_bandwidth': ('ESO bandwidth ω_o', 'rad/s', 0.1, 1e4),
    'c1': ('sliding surface c1', '1/s²', 0.0, 1e6),
    'c2': ('sliding surface c2', '1/s', 0.0, 1e6),
    'k0': ('reaching law k0 (paper units)', 'mm/s³', 0.0, 1e9),
    'k1': ('reaching law k1 (paper units)', 'mm/s³', 0.0, 1e9),
    'phi': ('reaching law boundary layer φ', 'mm/s²', 1e-9, 1e9),
    'smc_epsilon': ('classic SMC switching gain ε', 'mm/s³', 0.0, 1e9),
    'smc_rate': ('classic SMC exponential rate k', '1/s', 0.0, 1e6),
    'afc_omega': ('AFC disturbance frequency ω_d', 'rad/s', 0.0, 1e4),
    'afc_step': ('AFC step size λ per sample; 0 = off', 'A/m', 0.0, 1e3),
    'afc_phase': ('AFC phase advance θ', 'rad', -7.0, 7.0),
    'afc_limit': ('AFC bound on |p|, |q|', 'A', 0.0, 1.0),
    'pid_kp': ('PID proportional gain', 'A/m', 0.0, 1e6),
    'pid_ki': ('PID integral gain', 'A/(m·s)', 0.0, 1e6),
    'pid_kd': ('PID derivative gain', 'A·s/m', 0.0, 1e6),
    'sync_gain': ('single-neuron gain K0', 'A/mm', 0.0, 1.0),
    'sync_gain_rate': ('single-neuron gain rate η_u', 'A/mm²', 0.0, 1.0),
    'sync_eta_p': ('single-neuron learning rate η_P (paper kp)', '-', 0.0, 10.0),
    'sync_eta_i': ('single-neuron learning rate η_I (paper ki)', '-', 0.0, 10.0),
    'sync_eta_d': ('single-neuron learning rate η_D (paper kd)', '-', 0.0, 10.0),
    'sync_limit': ('synchronising current limit', 'A', 0.0, 1.0),
    'sync_mode': ("where the deviation coupling acts: 'current' (added to the valve currents by "
                  "the synchroniser; the controllers' observers cancel most of it) or "
                  "'reference' (in each controller's reference: r + Δr, ṙ + Δṙ)", '', None,
                  None),
    'sync_ref_gain': ('reference coupling: single-neuron gain, reference velocity per '
                      'coupling error (mm/s per mm)', '1/s', 0.0, 100.0),
    'sync_ref_limit': ('reference coupling: bound on the reference velocity correction |Δṙ|',
                       'm/s', 0.0, 1.0),
    'sync_ref_offset_limit': ('reference coupling: bound on the reference offset |Δr|', 'm', 0.0,
                              1.0),
    'sync_ref_release': ('reference coupling: at rest (a hold) the offset Δr returns to 0 with '
                         'this time constant', 's', 0.0, 100.0),
    'dead_zone_left': ('identified dead-zone width of the left valve (extending; both ways '
                       'unless dead_zone_retract_left >= 0)', 'A', 0.0, 1.0),
    'dead_zone_right': ('identified dead-zone width of the right valve (extending; both ways '
                        'unless dead_zone_retract_right >= 0)', 'A', 0.0, 1.0),
    'dead_zone_smoothing': ('dead-zone compensation smoothing δ', 'A', 1e-9, 1.0),
    'dead_zone_retract_left': ('dead-zone width of the left valve retracting (lowering); < 0 = '
                               'dead_zone_left', 'A', -1.0, 1.0),
    'dead_zone_retract_right': ('dead-zone width of the right valve retracting (lowering); < 0 '
                                '= dead_zone_right', 'A', -1.0, 1.0),
    'flow_gain_extend_left': ('left valve extending: velocity gain / velocity_gain (the '
                              'compensator divides the demand by it)', '-', 0.05, 20.0),
    'flow_gain_extend_right': ('right valve extending: velocity gain / velocity_gain', '-', 0.05,
                               20.0),
    'flow_gain_retract_left': ('left valve retracting: velocity gain / velocity_gain', '-', 0.05,
                               20.0),
    'flow_gain_retract_right': ('right valve retracting: velocity gain / velocity_gain', '-',
                                0.05, 20.0),
    'excitation_amplitude': ('PRBS identification excitation added to each valve demand; '
                             '0 = off', 'A', 0.0, 0.04),
    'excitation_bit_period': ('PRBS bit period', 's', 1e-3, 10.0),
    'excitation_start': ('PRBS window start, stamp time', 's', 0.0, 1e9),
    'excitation_stop': ('PRBS window end, stamp time', 's', 0.0, 1e9),
    'excitation_seed': ('PRBS seed', '-', 0, 2**31 - 1),
    'dead_zone_hysteresis': ('dead-zone compensation: remembered overlap side, switched beyond '
                             '±h; 0 = smooth tanh inverse', 'A', 0.0, 1.0),
    'dead_zone_hold_hysteresis': ('dead-zone compensation while the reference is at rest '
                                  '(holding): remembered overlap side, switched beyond ±h, so '
                                  'a dithering hold demand does not chatter the coil (0.2 mA: '
                                  'no reversals on the loaded bench); 0 = as in motion', 'A',
                                  0.0, 1.0),
    'dead_zone_hold_side': ('side of the overlap a hold starts on: +1 lifting (what a carried '
                            'load needs against leakage), -1 lowering, 0 the side the motion '
                            'ended on', '-', -1.0, 1.0),
    'dead_zone_hold_band': ('hold hysteresis left by a cylinder while its low-passed |r - y| '
                            'exceeds twice this (an overshoot, a disturbance: the smooth '
                            'inverse corrects both ways), taken within it; 0 = never left',
                            'm', 0.0, 0.1),
    'dead_zone_hold_dwell': ('hold hysteresis taken only after the cylinder has stayed within '
                             'dead_zone_hold_band for this long at rest (0 = at once): short '
                             'holds and the end-of-motion overshoot keep the smooth inverse',
                             's', 0.0, 100.0),
}


def parameter_table() -> tuple[Param, ...]:
    """The method parameters as node parameter rows (controllers and synchroniser)."""
    return tuple(Param(key, default, *PARAMETER_DOC[key], read_only=key in _FIXED)
                 for key, default in DEFAULTS.items())
