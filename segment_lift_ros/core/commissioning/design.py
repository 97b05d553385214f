"""Controller, observer, synchroniser and filter parameters derived from an identified plant.

Three rules (``RULES``; ``design_gains(..., rule=)``), all deriving the model, the valve
inverse, the filter and the identifier from the commissioning result as below; they differ in
the sliding surface, the reaching law and the observer:

* ``bandwidth``: every gain from the identified loop delay and lag (the placement below);
* ``bench`` (default): the bench prototype's surface and reaching law (``BENCH``: the design
  ``segment-lift tune`` found on the bench, whose dead time is 20 ms), with the identified
  velocity gain, dead zones and flow gains per direction, the model lag ω_m of the identified
  plant where it is slower than the bench's 60 rad/s, ω_o = min(21.7 rad/s, ω_m, sample
  bound), the coupling gain scaled to the identified valve gains. Behind a slow sensor
  (T_s > 1.5 T) the ESO is limited by the sample hold, ω_o ≤ 0.66/(T/2 + T_s/2) (12 rad/s
  at 10 Hz), and the model lag with it, ω_m ≤ ω_o/0.6 (below that ratio the ESO lags the
  model it inverts). Chosen on the 23 10 Hz plants of the choose set (seed 100), after the
  finish and gate changes; score = max p95/limit of e_ss, sync, final (limits 1, 1, 0.3 mm):

      ω_m / ω_o (rad/s)   60 / 21.7 (bench as is)   30 / 21.7   30 / 18   25 / 15   20 / 12   15 / 9   10 / 6
      FAULTs of 23        1                         0           0         0         0         0        0
      score               inf (sync p95 1.87)       0.93        1.03      0.65      0.56      0.63     1.66

  60 / 15 (the ESO slowed alone) FAULTed 13 of 23: the ratio matters, not the ESO alone;
  the model lag is lowered only where the hold bound lowers the ESO, so 20 Hz and faster
  sensors keep the bench's ESO and model lag (the bound is then above 21.7 rad/s);
* ``bench_scaled``: the bench prototype slowed to the identified dead time
  (``bench_time_scale``, ``bench_law``).

**How the default was chosen** (``segment-lift sweep --family wide``'s plants, choose seed
100, 14 plants, one commissioning each, the lift with each rule's gains; max over plants, mm):
bandwidth e_ss 1.27, sync 1.22; bench_scaled diverged on 2 of 14 (its slow surface against
a fast valve); bench e_ss 0.87, sync 0.86, final 0.11, none diverged. The pole placement of
``bandwidth`` puts the surface poles at (s + ω_c)², a position loop of a few rad/s; the bench
design's surface c2 ≈ 175 s⁻¹, c1/c2 ≈ 0.15 s⁻¹ is a stiff velocity loop with a slow position
correction, which keeps the two cylinders' velocities together and tolerates a 40 ms valve
delay through the ESO. The figures reported are those of the report seed (the sweep).

The ``bandwidth`` placement (docs/design.md §5; gains per node params section, keys of
config/segment_lift.yaml). Per cylinder i, from the commissioning result:

* **Model figures.** K_i = max(K_extend, K_retract) (m/(s·A) beyond the dead zone): the ESO of
  the SMC works with b₀ ≥ b (an overestimated input gain only slows the direction with the
  smaller gain, by K_small/K_large, and the observer takes up the difference as disturbance;
  an underestimated one raises the loop gain beyond the margins designed below). The dead
  zone is taken per direction (below).
* **Valve inverse per direction** (controllers and synchroniser, ``deadzone.py``): the
  extending and retracting widths w₊, w₋ and flow gains g± = K_± / K_i, so the compensator
  delivers K_i per ampere of demand both ways (the slower direction's demand is raised, never
  the faster one's: g± ≤ 1). The valve's dead time and lag
  D_i, τ_i (the same spool drive moves it both ways); a figure of quality 0 is replaced by the
  other direction's.
* **Loop delay.** θ_i = D_i + τ_i + T/2 + T_s/2 (T control period, the zero-order hold of the
  command costs T/2; a sensor that samples every T_s > T holds its reading T_s/2 on average,
  0 for a sensor as fast as the loop).
* **Nominal model** (``smc.NominalModel.valve_cylinder``): the valve lag and dead time as the
  second-order lag of eq. 6 with the same first moment, 2ζ_m/ω_m = D_i + τ_i + T/2, ζ_m = 0.8:
  ω_m = 1.6/(D_i + τ_i + T/2). A hydraulic mode seen in the data (ω_h, quality ≥ 0.3, above
  2π·15 rad/s; a lower peak is the frame or an alias) caps ω_m at ω_h/2.
* **ESO bandwidth** ω_o = min(ω_m, 2/(T/2 + T_s/2)): the observer must be as fast as the model
  dynamics it inverts (slower, the model's ω_m² velocity term is cancelled with estimates that
  lag and the loop limit-cycles: seen below ω_o ≈ 0.6 ω_m), and no faster than the samples
  carry information.
* **Closed-loop bandwidth**, common to both sides (equal error dynamics keep the cylinders
  together: the synchronisation error is the difference of the tracking errors):

      ω_c = min_i min(κ/θ_i, ω_o,i/4),   κ = 0.6

  κ/θ: an integrating loop L = (ω_c/s)·e^{−θs} has phase margin 90° − ω_c θ = 90° − 34° = 56°;
  ω_o/4: the observer four times faster than the loop it serves.
* **SMC** (``smc.py``): error poles (s + ω_c)² for the surface, c1 = ω_c², c2 = 2ω_c; the
  reaching law's rate k1 = ω_c/2 (for |s| ≫ 1 mm/s² the law is ṡ ≈ −k1 s: a third pole at
  ω_c/2) and k0 = ω_c/2 mm/s³ with boundary layer φ = 1 mm/s² (a small switching term; with
  s = ω_c² e it acts below e ≈ 1/ω_c² mm).
* **PID baseline** (``baselines.py``, no feed-forward): the same crossover, K_i·kp = ω_c,
  kp = ω_c/K_i (A/m), and the PI zero two octaves below it, ki = kp·ω_c/4 (A/(m·s)), kd = 0:
  the baseline gets the same identified model as the SMC family (``compare --commissioned``).
* **Synchroniser** (deviation coupling): the coupling error ε = e_L − e_R closes through both
  valves at rate 1000·K0·(K_L + K_R) (K0 in A/mm); K0 is chosen for a rate of ω_c/5, below the
  position loops it couples: sync_gain = ω_c/(5000 (K_L + K_R)).
* **Displacement filter** (``filtering.py``): sensor_period = T_s (0 for a sensor as fast as
  the loop), measurement_noise = σ, process_noise = q_ref (σ/50 µm)² with q_ref = 3e-5 m²/s⁵
  (100 Hz) or 1e-5 (slow sensor) — the tuning table's choices, scaled so the filter's
  bandwidth (q/(σ² T_s))^{1/6} stays the tuned one for another noise; a slow sensor of unknown
  phase uses sample_detection 'change' and max_rejections 2, and the spike gate's floor
  gate_min_abs = 2 mm + v_gate·T_s (v_gate = 30 mm/s): between two samples of a slow sensor
  the filter predicts from its own kinematics while the controllers move the cylinder, so a
  sample can lie v_err·T_s off the prediction without being a spike. With the 2 mm floor of
  a 100 Hz sensor, 2 of 23 10 Hz plants of the choose set (seed 100) rejected the samples of
  a loop that had started to swing (3.5 mm off the prediction), coasted blind for two
  samples, re-initialised 7 mm away and tripped the 10 mm synchronisation interlock; with
  5 mm none did, and no other plant's run changed (their innovations never reach 2 mm). A
  sensor as fast as the loop gets the 2 mm floor written too, so an overlay set live after
  a slow one does not leave its wider gate behind.
* **Hold band of the valve inverse** (``dead_zone_hold_band``, ``deadzone.py``): 0.1 mm (the
  shipped default), 0.2 mm behind a slow sensor. Behind a 10 Hz sensor the held cylinder's
  low-passed error crosses 2 × 0.1 mm often enough to leave the hold mode and chatter the
  coil: in a 30 s loaded hold after the lift, 5 of the 11 10 Hz plants among the choose set's
  first 16 (seed 100) reversed a valve more than once a second (2.9–6.4 /s); with 0.2 mm one
  did (1.7 /s, sensor noise ×2.8), as with 0.3 mm. The 100 Hz plants reversed ≤ 0.07 /s with
  0.1 mm.
* **Hold hysteresis of the valve inverse** (``dead_zone_hold_hysteresis``): 1 mA on a
  commissioned machine (the bench's tuned 0.2 mA stays the shipped default). The bench's
  value is ten times its holding demand's noise; on the wide family (noise ×0.5–×3, valve
  gains ×0.3–×2) the demand's noise is larger and a hold reverses the coil through the
  overlap. Chosen on the choose set (seed 100; a 30 s loaded hold after the lift on the 40
  plants, and the sweep's targets on 60):

      h (mA)                              0.2 (bench)    0.5            1.0
      plants reversing > 1 /s, 100 Hz     4 of 22        1              1 (a 0.1 mA overlap)
      the same, 10 Hz                     2 of 18        0              0
      hold drift p95 / max, 100 Hz (mm)   0.163 / 0.421  0.124 / 0.285  0.124 / 0.161
      hold drift p95, 10 Hz (mm)          0.319          0.233          0.206
      sweep score (max p95/limit)         0.79           0.96           0.92

  The cost is final error (a correction smaller than h in a hold is not delivered): 100 Hz
  final p95 0.079 → 0.092 mm, 10 Hz 0.132 → 0.171 mm, both within target. The remaining
  100 Hz plant reverses a valve of 0.1 mA overlap by less than a milliampere: a zero-lap
  valve dithering, not the ±3 mA swing of a closed-centre one.
* **Identifier**: the valve inverse's widths and flow gains per direction, so its samples
  within the dead zone of their direction are left out and its velocity gain is per ampere
  of demand beyond it (``core/stages/identifier.py``).

The AFC stays off (afc_step 0): its phase window needs a measurement of the loop's phase at
ω_d (``observers.py``), which this commissioning does not make.
"""
from __future__ import annotations

import math

from ..methods import DEFAULTS
from .analysis import DIRECTIONS, CommissioningResult
from .plan import SIDES

ZETA_MODEL = 0.8          # nominal model damping ζ_m
KAPPA = 0.6               # ω_c θ: phase margin 90° − 34°
OBSERVER_RATIO = 4.0      # ω_o / ω_c
SYNC_RATIO = 5.0          # ω_c / coupling rate
NOISE_REF = 5e-5          # m: σ of the filter's tuning table
Q_FAST, Q_SLOW = 3e-5, 1e-5   # m²/s⁵: the table's process noise at 100 Hz and 10 Hz
HOLD_PHASE = 0.66         # rad: ω_o (T/2 + T_s/2) of the bench rule behind a slow sensor
MODEL_OBSERVER_RATIO = 0.6   # ω_o / ω_m below which the ESO lags the model it inverts
HOLD_BAND = DEFAULTS['dead_zone_hold_band']   # m: the valve inverse's hold band (shipped)
HOLD_BAND_SLOW = 2.0 * HOLD_BAND                 # m: the same behind a slow sensor
HOLD_HYSTERESIS = 1e-3    # A: the hold mode's reversal threshold on a commissioned machine
GATE_FLOOR = 0.002        # m: the filter's spike-gate floor for a sensor as fast as the loop
GATE_SPEED = 0.030        # m/s: speed a cylinder may be off the filter's prediction (slow sensor)
MIN_HYDRAULIC = 2 * math.pi * 15.0   # rad/s: a lower peak is not taken for the hydraulic mode
RULES = ('bandwidth', 'bench', 'bench_scaled')
DEFAULT_RULE = 'bench'
# The bench prototype of 'bench_scaled': proposed_dz as `segment-lift tune` found it on the
# bench (config/segment_lift.yaml, tuned on bench_loaded), whose loop dead time is
# D + τ + T/2 = 0 + 15 + 5 ms, and whose two velocity gains (per ampere beyond the dead zone)
# sum to 2 × 8.78 m/(s·A).
BENCH = {'dead_time': 0.020, 'c1': 26.33, 'c2': 174.6, 'k0': 28.63, 'k1': 20.1, 'phi': 2.067,
         'observer_bandwidth': 21.72, 'model_bandwidth': 60.0, 'sync_gain': 3.925e-05,
         'gains_sum': 17.56}


def _pick(result: CommissioningResult, name: str, side: str) -> dict[str, float]:
    """{direction: value} of the directions whose figure has a positive quality."""
    out = {}
    for d in DIRECTIONS:
        value, quality = getattr(result, name)[side][d]
        if math.isfinite(value) and quality > 0:
            out[d] = float(value)
    return out


def plant_figures(result: CommissioningResult, period: float) -> dict[str, dict]:
    """Per side the figures the rule uses: K, w, D, τ (SI); ValueError if one is missing."""
    out = {}
    for side in SIDES:
        figures = {name: _pick(result, name, side)
                   for name in ('velocity_gain', 'dead_zone', 'delay', 'lag')}
        missing = [name for name, values in figures.items() if not values]
        if missing:
            raise ValueError(f'commissioning identified no {", ".join(missing)} of the {side} '
                             'cylinder: cannot derive its gains')
        hydraulic = (result.hydraulic_frequency or {}).get(side)
        gains, widths = figures['velocity_gain'], figures['dead_zone']
        out[side] = {
            'velocity_gain': max(gains.values()),
            # per direction, a figure of quality 0 replaced by the other direction's
            'gain_by_direction': {d: gains.get(d, max(gains.values())) for d in DIRECTIONS},
            'dead_zone_by_direction': {d: widths.get(d, min(widths.values()))
                                       for d in DIRECTIONS},
            'delay': max(figures['delay'].values()),
            'lag': max(figures['lag'].values()),
            'hydraulic_frequency': (hydraulic[0] if hydraulic and hydraulic[1] >= 0.3
                                    and hydraulic[0] >= MIN_HYDRAULIC else math.inf),
        }
    return out


def bench_time_scale(plant: dict[str, dict], period: float) -> float:
    """The 'bench_scaled' rule's λ = θ_bench / max_i θ_i (θ_i = D_i + τ_i + T/2), 0.2 ≤ λ ≤ 1."""
    theta = max(p['delay'] + p['lag'] + 0.5 * float(period) for p in plant.values())
    return min(1.0, max(0.2, BENCH['dead_time'] / theta))


def bench_law(lam: float) -> dict[str, float]:
    """The bench prototype's surface and reaching law (``BENCH``) in time scaled by ``lam``:
    rates by λ (c2, k1), c1 by λ² (1/s²), the surface-valued φ by λ² (mm/s²), k0 by λ³
    (mm/s³). The observer is not slowed with them: it must stay as fast as the model lag it
    inverts (an ESO at 0.27 ω_m diverged), see :func:`design_gains`."""
    law = {'c1': BENCH['c1'] * lam ** 2, 'c2': BENCH['c2'] * lam, 'k0': BENCH['k0'] * lam ** 3,
           'k1': BENCH['k1'] * lam, 'phi': BENCH['phi'] * lam ** 2}
    return {k: _round(v) for k, v in law.items()}


def design_gains(result: CommissioningResult, period: float,
                 rule: str | None = None) -> dict[str, dict]:
    """Per node params sections ('smc_left', 'smc_right', 'synchroniser',
    'displacement_filter', 'identifier') derived by the rule of the module docstring
    (``rule``: one of ``RULES``, default ``DEFAULT_RULE``)."""
    rule = DEFAULT_RULE if rule is None else rule
    if rule not in RULES:
        raise ValueError(f'unknown design rule {rule!r}; known: {RULES}')
    T = float(period)
    plant = plant_figures(result, T)
    sensor_period, _ = result.sensor_period
    sensor_period = float(sensor_period) if math.isfinite(sensor_period) else T
    slow = sensor_period > 1.5 * T
    hold = 0.5 * sensor_period if slow else 0.0
    sigma, _ = result.sensor_noise
    sigma = float(sigma) if math.isfinite(sigma) and sigma > 0 else NOISE_REF
    sigma = max(sigma, 1e-6)

    bench = rule in ('bench', 'bench_scaled')
    sample_bound = 2.0 / (0.5 * T + hold)        # ω_o no faster than the samples carry
    model, limits = {}, []
    for side in SIDES:
        p = plant[side]
        dead_time = p['delay'] + p['lag'] + 0.5 * T
        omega_m = min(2.0 * ZETA_MODEL / dead_time, 0.5 * p['hydraulic_frequency'])
        omega_o = min(omega_m, sample_bound)
        limits += [KAPPA / (dead_time + hold), omega_o / OBSERVER_RATIO]
        if bench:   # the bench's model lag unless the plant is slower, its ESO no faster
            omega_m = min(omega_m, BENCH['model_bandwidth'])
            omega_o = min(BENCH['observer_bandwidth'], sample_bound, omega_m)
            hold_bound = HOLD_PHASE / (0.5 * T + hold)
            if hold_bound < omega_o:    # behind a slow hold: the ESO by it, the model with it
                omega_o = hold_bound
                omega_m = min(omega_m, omega_o / MODEL_OBSERVER_RATIO)
        model[side] = (omega_m, omega_o)
    omega_c = min(limits)
    valve = {}
    for side in SIDES:
        p = plant[side]
        valve[f'dead_zone_{side}'] = _round(p['dead_zone_by_direction']['extend'])
        valve[f'dead_zone_retract_{side}'] = _round(p['dead_zone_by_direction']['retract'])
        for d in DIRECTIONS:
            valve[f'flow_gain_{d}_{side}'] = _round(p['gain_by_direction'][d]
                                                    / p['velocity_gain'])

    valve_hold = {'dead_zone_hold_band': HOLD_BAND_SLOW if slow else HOLD_BAND,
                  'dead_zone_hold_hysteresis': HOLD_HYSTERESIS}
    gains_sum = sum(plant[side]['velocity_gain'] for side in SIDES)
    sync_gain = omega_c / (SYNC_RATIO * 1000.0 * gains_sum)
    law = None
    if bench:
        lam = bench_time_scale(plant, T) if rule == 'bench_scaled' else 1.0
        law = bench_law(lam)
        sync_gain = BENCH['sync_gain'] * lam * BENCH['gains_sum'] / gains_sum

    def controller(side: str) -> dict:
        omega_m, omega_o = model[side]
        section = {
            'velocity_gain': _round(plant[side]['velocity_gain']),
            'model_bandwidth': _round(omega_m),
            'model_damping': ZETA_MODEL,
            'observer_bandwidth': _round(omega_o),
            'c1': _round(omega_c ** 2),
            'c2': _round(2.0 * omega_c),
            'k0': _round(0.5 * omega_c),
            'k1': _round(0.5 * omega_c),
            'phi': 1.0,
            'afc_step': 0.0,
            'pid_kp': _round(omega_c / plant[side]['velocity_gain']),
            'pid_ki': _round(omega_c ** 2 / (4.0 * plant[side]['velocity_gain'])),
            'pid_kd': 0.0,
            **valve,
            **valve_hold,
        }
        section.update(law or {})
        return section

    filter_section = {
        'measurement_noise': _round(sigma),
        'process_noise': _round((Q_SLOW if slow else Q_FAST) * (sigma / NOISE_REF) ** 2),
        'sensor_period': _round(sensor_period) if slow else 0.0,
        'max_rejections': 2 if slow else 5,
        'gate_min_abs': _round(GATE_FLOOR + (GATE_SPEED * sensor_period if slow else 0.0)),
    }
    if slow:
        filter_section['sample_detection'] = 'change'
    return {
        'smc_left': controller('left'),
        'smc_right': controller('right'),
        'synchroniser': {'sync_gain': _round(sync_gain), 'afc_step': 0.0, **valve, **valve_hold},
        'displacement_filter': filter_section,
        'identifier': dict(valve),          # per direction, as the valve inverse
    }


def overlay(result: CommissioningResult, gains: dict[str, dict]) -> dict:
    """A params file structure ``{'/**/<node>': {'ros__parameters': {...}}}`` for
    ``yaml.safe_dump`` (plain floats, ints and strings), plus ``/**/commissioning_record``
    with the identified figures and their qualities (no node of the suite has that name, so
    none reads it)."""
    out = {f'/**/{node}': {'ros__parameters': {key: _plain(value)
                                                 for key, value in section.items()}}
           for node, section in gains.items()}
    out['/**/commissioning_record'] = {'ros__parameters': _plain(result.record())}
    return out


def _round(value: float) -> float:
    """A float with 4 significant digits (readable in the YAML, far below the figures'
    accuracy)."""
    return float(f'{float(value):.4g}')


def _plain(value):
    """Builtin types only (numpy scalars, tuples and nested dicts converted)."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, bool) or isinstance(value, str):
        return value
    if isinstance(value, int):
        return int(value)
    return float(value)
