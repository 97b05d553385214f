"""Nonlinear dual-cylinder electro-hydraulic lift plant (docs/design.md §4).

Each cylinder (index 0 = left, 1 = right) is a differential cylinder hanging from the erector:
the **rod chamber** (area ``A_rod`` = A_0 = 82.425 cm²) is the lifting chamber and carries the
segment, the **cap chamber** (``A_cap`` = A_p = 132.665 cm², area ratio k = 1.61) opposes it
(paper eq. 3: m ÿ + B_p ẏ + p_2 A_p + F_L = A_0 p_1). Positive valve current lifts.

Modelled per cylinder:

* proportional valve: transport delay from command to spool (``valve_delay``, whole sub-steps),
  first-order spool lag (time constant ``spool_tau``), current saturation at the rated current,
  spool overlap = dead zone (fraction of rated current; ``dead_zone`` × a factor per direction),
  pressure-compensated meter-in edge (flow ∝ opening while the supply margin exceeds
  ``comp_dp``, √Δp below it), plain orifice meter-out edge (flow ∝ opening·√(Δp/Δp_rated)),
  flow regularised near Δp = 0; the rated flow times a gain per direction (``valve_gain_*``);
* balance (counterbalance) valve on the lifting chamber: free flow in through its check valve,
  flow out only when the pilot (cap pressure × ``cbv_pilot_ratio``) plus load pressure exceeds
  the setting ``cbv_crack``; its poppet opening lags with ``cbv_tau``; in series with the main
  valve's meter-out edge;
* both chamber pressures: ṗ = β_e / V(y) · (Q − A ẏ − leakage), with hose volume plus swept volume,
  internal (cross-piston) and external leakage, shock/relief valves and cavitation floor;
* rigid-body motion: both cylinders carry one segment, a rigid body with heave and pitch whose
  centre of mass may sit off the middle (uneven load); its mass matrix couples the cylinders,
  the erector frame adds a racking stiffness/damping between them; gravity, viscous damping
  B_p, Stribeck (Coulomb + static) friction, the load interference force F_L, end stops;
* the pump: ``pump_flow`` shared by both valves and by a translation motion (compound move);
  when the demand exceeds it every meter-in flow is scaled (flow sharing);
* disturbances: structural vibration force, leakage change, supply/flow drop, stuck or slow valve.

Integration: linearly implicit Euler with sub-step ``dt_sub`` (default 0.2 ms, well under the
≈ 30–50 Hz hydraulic natural frequency): spool and balance-valve lags exactly, pressures
explicitly, velocities implicitly in the friction and viscous terms (so stiction at v = 0 is
stable), positions from the new velocities. The kernel is numba-compiled when numba is
present and runs as plain Python otherwise; both give the same numbers.

The sensor (noise, quantisation, spikes, dropout, slow sampling) lives in ``core/sensor.py``.
"""
from __future__ import annotations

import math
import time
from collections import namedtuple
from dataclasses import asdict, dataclass, field, fields
from typing import Any

import numpy as np

try:  # numba makes the 50 sub-steps per control period cost microseconds.
    from numba import njit
except ImportError:  # pragma: no cover - exercised only without numba
    def njit(*args, **kwargs):  # type: ignore[no-redef]
        if args and callable(args[0]):
            return args[0]
        return lambda f: f

G = 9.81  # m/s²
LPM = 1.0 / 60000.0  # (m³/s) per (L/min)


def _pair(value: float) -> list[float]:
    return [float(value), float(value)]


def param_field(default, unit: str, low: float, high: float, description: str):
    """A dataclass field carrying its SI ``unit`` ('-' = dimensionless), the inclusive range
    ``[low, high]`` a real machine can have and a short ``description``. A list default is
    per cylinder [left, right]; the range then bounds each element."""
    metadata = {'unit': unit, 'low': low, 'high': high, 'description': description}
    if isinstance(default, list):
        return field(default_factory=lambda: list(default), metadata=metadata)
    return field(default=default, metadata=metadata)


def check_ranges(instance, what: str) -> None:
    """ValueError naming the first field of ``instance`` outside its ``[low, high]``."""
    for f in fields(instance):
        value = getattr(instance, f.name)
        low, high = f.metadata['low'], f.metadata['high']
        if not all(low <= v <= high for v in (value if isinstance(value, list) else [value])):
            raise ValueError(f'{what} {f.name} = {value} outside [{low}, {high}] '
                             f'{f.metadata["unit"]}')


def parameter_rows(prefix: str, cls) -> list[tuple]:
    """``(name, default, description, unit, low, high)`` of every field of the dataclass ``cls``,
    named ``prefix.<field>``: the rows of a node's parameter table. A per-cylinder field has no
    scalar range (ROS has none for arrays); its description states the range of each element."""
    rows = []
    for f in fields(cls):
        default, meta = getattr(cls(), f.name), f.metadata
        name = f'{prefix}.{f.name}'
        if isinstance(default, list):
            rows.append((name, [float(v) for v in default], f'{meta["description"]}; [left, '
                         f'right], each in [{meta["low"]:g}, {meta["high"]:g}]', meta['unit'],
                         None, None))
        else:
            rows.append((name, default, meta['description'], meta['unit'], meta['low'],
                         meta['high']))
    return rows


def _fill(instance, values: dict[str, Any], what: str):
    """Set dataclass fields from a (partial) dict: unknown keys raise, scalars widen to pairs."""
    known = {f.name for f in fields(instance)}
    unknown = sorted(set(values) - known)
    if unknown:
        raise ValueError(f'unknown {what} parameters: {unknown}')
    for name, value in values.items():
        if isinstance(getattr(instance, name), list):
            value = _pair(value) if np.isscalar(value) else [float(v) for v in value]
            if len(value) != 2:
                raise ValueError(f'{name} needs [left, right], got {value}')
        else:
            value = float(value)
        setattr(instance, name, value)
    return instance


@dataclass
class PlantParams:
    """Physical parameters; per-cylinder values are [left, right]. Defaults: paper Table 1."""

    # Valve (proportional multi-way valve with pressure compensator)
    rated_current: float = param_field(0.040, 'A', 0.001, 3.0,
                                       'valve current of full spool travel (saturation)')
    rated_flow: list[float] = param_field(_pair(160 * LPM), 'm³/s', 1e-5, 0.02,
                                          'flow at rated current, compensated meter-in edge')
    comp_dp: float = param_field(1.0e6, 'Pa', 1.0e5, 5.0e6,
                                 'pressure compensator setting: meter-in Δp held constant')
    meter_out_dp: float = param_field(0.5e6, 'Pa', 1.0e5, 5.0e6,
                                      'meter-out edge Δp that passes rated flow')
    spool_tau: list[float] = param_field(_pair(0.015), 's', 0.001, 0.2,
                                         'spool first-order lag time constant')
    dead_zone: list[float] = param_field(_pair(0.08), '-', 0.0, 0.5,
                                         'spool overlap as a fraction of rated current')
    # The plant family: a machine that differs from the nominal one (defaults = nominal)
    valve_delay: list[float] = param_field(_pair(0.0), 's', 0.0, 0.05,
                                           'transport delay from valve command to spool, in '
                                           'whole sub-steps dt_sub')
    valve_gain_extend: list[float] = param_field(_pair(1.0), '-', 0.1, 3.0,
                                                 'factor on rated flow while extending (lifting)')
    valve_gain_retract: list[float] = param_field(_pair(1.0), '-', 0.1, 3.0,
                                                  'factor on rated flow while retracting '
                                                  '(lowering)')
    dead_zone_extend_factor: list[float] = param_field(_pair(1.0), '-', 0.0, 4.0,
                                                       'factor on dead_zone while extending')
    dead_zone_retract_factor: list[float] = param_field(_pair(1.0), '-', 0.0, 4.0,
                                                        'factor on dead_zone while retracting')
    # Cylinder
    piston_diameter: float = param_field(0.130, 'm', 0.02, 0.5, 'piston diameter')
    rod_diameter: float = param_field(0.080, 'm', 0.01, 0.45, 'rod diameter (< piston diameter)')
    stroke: float = param_field(1.2, 'm', 0.05, 5.0, 'cylinder stroke')
    hose_volume: float = param_field(0.0015, 'm³', 1.0e-5, 0.05,
                                     'dead volume of each chamber (hose, valve block)')
    bulk_modulus: float = param_field(1.7e9, 'Pa', 1.0e8, 4.0e9,
                                      'effective bulk modulus of the oil')
    supply_pressure: float = param_field(25.0e6, 'Pa', 1.0e6, 42.0e6, 'pump supply pressure')
    tank_pressure: float = param_field(0.2e6, 'Pa', 0.0, 2.0e6, 'return line (tank) pressure')
    relief_pressure: float = param_field(28.0e6, 'Pa', 1.0e6, 50.0e6,
                                         'shock valve setting: chamber pressure limit')
    internal_leakage: list[float] = param_field(_pair(2.0e-13), 'm³/(s·Pa)', 0.0, 1.0e-10,
                                                'cross-piston leakage coefficient')
    external_leakage: list[float] = param_field(_pair(2.0e-14), 'm³/(s·Pa)', 0.0, 1.0e-10,
                                                'leakage coefficient of each chamber to tank')
    # Balance (counterbalance) valve on the rod (lifting) chamber
    cbv_crack: float = param_field(6.0e6, 'Pa', 0.0, 40.0e6,
                                   'balance valve setting: p_rod + ratio·p_cap that cracks it')
    cbv_pilot_ratio: float = param_field(3.0, '-', 0.0, 20.0, 'balance valve pilot area ratio')
    cbv_span: float = param_field(1.5e6, 'Pa', 1.0e4, 20.0e6,
                                  'balance valve pressure rise from cracked to fully open')
    cbv_tau: float = param_field(0.010, 's', 1.0e-4, 0.5, 'balance valve poppet time constant')
    cbv_flow: float = param_field(200 * LPM, 'm³/s', 1.0e-5, 0.05,
                                  'balance valve flow fully open at cbv_dp')
    cbv_dp: float = param_field(1.0e6, 'Pa', 1.0e4, 1.0e7, 'balance valve Δp that passes cbv_flow')
    # Mechanics
    segment_mass: float = param_field(3300.0, 'kg', 0.0, 20000.0,
                                      'segment mass carried by both cylinders')
    com_offset: float = param_field(0.0, 'm', -2.5, 2.5,
                                    'centre of mass toward the right cylinder (< spacing/2)')
    cylinder_spacing: float = param_field(1.2, 'm', 0.2, 5.0, 'distance between the cylinders')
    segment_length: float = param_field(2.5, 'm', 0.1, 10.0,
                                        'segment length, for its pitch inertia')
    moving_mass: list[float] = param_field(_pair(150.0), 'kg', 1.0, 5000.0,
                                           'piston, rod and grab of each cylinder')
    viscous_damping: list[float] = param_field(_pair(1500.0), 'N·s/m', 0.0, 1.0e6,
                                               'viscous damping B_p')
    coulomb_friction: list[float] = param_field(_pair(3200.0), 'N', 0.0, 1.0e5, 'Coulomb friction')
    static_friction: list[float] = param_field(_pair(4000.0), 'N', 0.0, 1.0e5,
                                               'static (breakaway) friction')
    stribeck_velocity: float = param_field(0.004, 'm/s', 1.0e-4, 0.1,
                                           'Stribeck velocity: static to Coulomb friction')
    friction_smoothing: float = param_field(1.0e-5, 'm/s', 1.0e-7, 1.0e-3,
                                            'tanh regularisation of friction at v = 0')
    load_force: list[float] = param_field(_pair(9000.0), 'N', -1.0e5, 1.0e5,
                                          'load interference force F_L against lifting')
    frame_stiffness: float = param_field(2.0e6, 'N/m', 0.0, 1.0e9,
                                         'erector frame racking stiffness between the cylinders')
    frame_damping: float = param_field(2.0e4, 'N·s/m', 0.0, 1.0e7,
                                       'erector frame racking damping between the cylinders')
    # Pump
    pump_flow: float = param_field(240 * LPM, 'm³/s', 1.0e-5, 0.05,
                                   'pump flow shared by all motions')
    # Integration
    dt_sub: float = param_field(2.0e-4, 's', 1.0e-6, 1.0e-3, 'integration sub-step')

    @property
    def area_cap(self) -> float:
        return math.pi / 4.0 * self.piston_diameter ** 2

    @property
    def area_rod(self) -> float:
        return math.pi / 4.0 * (self.piston_diameter ** 2 - self.rod_diameter ** 2)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> 'PlantParams':
        """Build from a (partial) dict; unknown keys raise ValueError; scalars widen to pairs."""
        params = _fill(cls(), values, 'plant')
        params.validate()
        return params

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def validate(self) -> None:
        """ValueError unless every field lies in its range and the geometry is consistent."""
        check_ranges(self, 'plant')
        if not self.rod_diameter < self.piston_diameter:
            raise ValueError('rod diameter must be smaller than the piston diameter')
        if abs(self.com_offset) >= self.cylinder_spacing / 2:
            raise ValueError('centre of mass must lie between the cylinders')
        for direction in ('extend', 'retract'):
            if max(self.dead_zones(direction)) >= 1.0:
                raise ValueError(f'dead_zone × dead_zone_{direction}_factor must be < 1, got '
                                 f'{self.dead_zones(direction)}')

    def dead_zones(self, direction: str) -> list[float]:
        """[left, right] dead zone (fraction of rated current) when extending or retracting."""
        factors = getattr(self, f'dead_zone_{direction}_factor')
        return [dz * f for dz, f in zip(self.dead_zone, factors)]

    def delay_steps(self) -> list[int]:
        """[left, right] valve transport delay in whole sub-steps ``dt_sub``."""
        return [int(round(d / self.dt_sub)) for d in self.valve_delay]

    def load_share(self) -> np.ndarray:
        """Fraction of the segment weight on [left, right] (static, from the CoM offset)."""
        w_right = 0.5 + self.com_offset / self.cylinder_spacing
        return np.array([1.0 - w_right, w_right])

    def natural_frequency(self, y: float) -> float:
        """Hydraulic natural frequency (Hz) of one cylinder at stroke position y (linearised)."""
        v_rod = self.hose_volume + self.area_rod * y
        v_cap = self.hose_volume + self.area_cap * (self.stroke - y)
        stiffness = self.bulk_modulus * (self.area_rod ** 2 / v_rod + self.area_cap ** 2 / v_cap)
        mass = self.segment_mass / 2 + self.moving_mass[0]
        return math.sqrt(stiffness / mass) / (2 * math.pi)


@dataclass
class Disturbances:
    """Switchable disturbances and faults acting on the physics (the sensor has its own)."""

    vibration_force: list[float] = param_field(_pair(0.0), 'N', 0.0, 1.0e5,
                                               'amplitude of the structural vibration force')
    vibration_frequency: float = param_field(12.0, 'Hz', 0.0, 1000.0,
                                             'frequency of the structural vibration')
    leakage_factor: list[float] = param_field(_pair(1.0), '-', 0.0, 50.0,
                                              'factor on both nominal leakage coefficients')
    supply_drop: float = param_field(0.0, '-', 0.0, 1.0, 'fraction of the supply pressure lost')
    translate_flow: float = param_field(0.0, 'm³/s', 0.0, 0.05,
                                        'pump flow drawn by the translation while it runs')
    translate_start: float = param_field(0.0, 's', 0.0, 1.0e6, 'start time of the translation')
    translate_duration: float = param_field(0.0, 's', 0.0, 1.0e6,
                                            'duration of the translation (0 = none)')
    translate_vibration: float = param_field(0.0, 'N', 0.0, 1.0e5,
                                             'vibration force amplitude added while translating')
    valve_stuck: list[float] = param_field(_pair(0.0), '-', 0.0, 1.0,
                                           'stuck valve flag: 1 = spool frozen where it is')
    valve_slow_factor: list[float] = param_field(_pair(1.0), '-', 0.1, 100.0,
                                                 'factor on the spool time constant (slow valve)')

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> 'Disturbances':
        """Build from a (partial) dict; unknown keys or values out of range raise ValueError."""
        disturbances = _fill(cls(), values, 'disturbance')
        check_ranges(disturbances, 'disturbance')
        return disturbances

    def translating(self, t: float) -> bool:
        return (self.translate_duration > 0
                and self.translate_start <= t < self.translate_start + self.translate_duration)


# ---- the numerical kernel ---------------------------------------------------------------
# State of cylinder i: row i of a 2 x NS array.
S_Y, S_V, S_PROD, S_PCAP, S_SPOOL, S_CBV = range(6)
NS = 6

# The kernel's parameters: one Cylinder row per cylinder and one Shared row, packed as float
# arrays in field order (cheap to pass) and read back into these tuples once per call, so the
# sub-step loop hands its helpers plain values (array arguments cost reference counting).
Cylinder = namedtuple('Cylinder', [
    'q_extend',     # m³/s valve flow at rated current, extending (× valve gain)
    'q_retract',    # m³/s valve flow at rated current, retracting (× valve gain)
    'tau',          # s spool time constant (× slow-valve factor)
    'dz_extend',    # - spool overlap while extending, fraction of full travel
    'dz_retract',   # - spool overlap while retracting
    'delay',        # sub-steps of transport delay from command to spool
    'c_int',        # m³/(s·Pa) cross-piston leakage (× leakage factor)
    'c_ext',        # m³/(s·Pa) external leakage of each chamber (× leakage factor)
    'mass',         # kg piston, rod and grab
    'damping',      # N·s/m viscous damping
    'f_coulomb',    # N
    'f_static',     # N (at least f_coulomb)
    'f_load',       # N load interference force
    'f_vib',        # N vibration force amplitude
    'stuck',        # - 1 = spool frozen
    'gravity',      # N weight carried: segment share and moving mass
])
Shared = namedtuple('Shared', [
    'i_rated', 'comp_dp', 'mo_dp',               # A, Pa, Pa: valve
    'a_rod', 'a_cap', 'stroke', 'v_hose', 'beta',  # m², m², m, m³, Pa: cylinders and oil
    'ps', 'pt', 'p_relief',                      # Pa: supply (after any drop), tank, shock valves
    'cbv_crack', 'cbv_ratio', 'cbv_span', 'cbv_tau', 'cbv_k',  # Pa, -, Pa, s, m³/(s·√Pa)
    'm11', 'm12', 'm22',                         # kg: the segment's mass matrix
    'k_frame', 'c_frame',                        # N/m, N·s/m: frame racking
    'v_strib', 'v_smooth',                       # m/s: friction
    'pump', 'vib_w', 'dp_lin',                   # m³/s, rad/s, Pa
])
C_VIB = Cylinder._fields.index('f_vib')


@njit(cache=True)
def _cylinder(cyl, i):
    """Row ``i`` of the packed cylinder parameters as a ``Cylinder``."""
    r = cyl[i]
    return Cylinder(r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7], r[8], r[9], r[10], r[11],
                    r[12], r[13], r[14], r[15])


@njit(cache=True)
def _shared(g):
    """The packed shared parameters as a ``Shared``."""
    return Shared(g[0], g[1], g[2], g[3], g[4], g[5], g[6], g[7], g[8], g[9], g[10], g[11],
                  g[12], g[13], g[14], g[15], g[16], g[17], g[18], g[19], g[20], g[21], g[22],
                  g[23], g[24], g[25])


@njit(cache=True, inline='always')
def _sqrt_signed(dp, dp_lin):
    """√|Δp|·sign(Δp), linear for |Δp| < dp_lin (laminar region; keeps the flow Lipschitz)."""
    if dp >= dp_lin:
        return math.sqrt(dp)
    if dp <= -dp_lin:
        return -math.sqrt(-dp)
    return dp / math.sqrt(dp_lin)


@njit(cache=True, inline='always')
def _lag(x, target, h, tau):
    """First-order lag ``tau`` (s) of ``x`` toward a constant ``target`` over ``h`` s, exact."""
    return target + (x - target) * math.exp(-h / tau)


@njit(cache=True, inline='always')
def _opening(x, dz_extend, dz_retract):
    """Signed valve opening (-1..1) of the normalised spool position ``x``: the overlap of each
    direction (fraction of full travel) is its dead zone, the rest of the travel maps linearly
    onto the full opening."""
    if x > dz_extend:
        return (x - dz_extend) / (1.0 - dz_extend)
    if x < -dz_retract:
        return (x + dz_retract) / (1.0 - dz_retract)
    return 0.0


@njit(cache=True, inline='always')
def _compensation(margin, k):
    """Meter-in flow factor of the pressure compensator: 1 while the supply margin (Pa) over
    the fed chamber exceeds its setting ``comp_dp``, then the orifice law √(margin/comp_dp)."""
    if margin < k.comp_dp:
        return _sqrt_signed(margin, k.dp_lin) / math.sqrt(k.comp_dp)
    return 1.0


@njit(cache=True, inline='always')
def _extend_flows(opening, q_rated, p_rod, p_cap, k):
    """Lifting (opening ≥ 0): P -> rod chamber through the compensated edge (the balance valve's
    check valve lets no flow back), cap chamber -> T through the plain orifice edge that passes
    ``q_rated`` at ``mo_dp``. Returns the flows (m³/s) into the rod and the cap chamber."""
    q_in = q_rated * opening * _compensation(k.ps - p_rod, k)
    q_out = q_rated * opening * _sqrt_signed(p_cap - k.pt, k.dp_lin) / math.sqrt(k.mo_dp)
    return (q_in if q_in > 0.0 else 0.0), -q_out


@njit(cache=True, inline='always')
def _balance_valve_target(p_rod, p_cap, k):
    """Opening (0..1) the balance valve's poppet settles at: the pilot p_rod + ratio·p_cap
    above the crack setting, over the span (Pa) from cracked to fully open."""
    target = (p_rod + k.cbv_ratio * p_cap - k.cbv_crack) / k.cbv_span
    if target < 0.0:
        return 0.0
    if target > 1.0:
        return 1.0
    return target


@njit(cache=True, inline='always')
def _retract_flows(opening, q_rated, p_rod, p_cap, cbv, k):
    """Lowering (opening < 0): P -> cap chamber through the compensated edge, rod chamber ->
    balance valve (opening ``cbv``) -> meter-out edge -> T, the two orifices in series
    (k_eq = 1/√(1/k_valve² + 1/k_cbv²), flow k_eq·√Δp). Returns the flows (m³/s) into the rod
    and the cap chamber."""
    q_in = -q_rated * opening * _compensation(k.ps - p_cap, k)
    k_valve = -q_rated * opening / math.sqrt(k.mo_dp)
    k_cbv = k.cbv_k * cbv
    q_out = 0.0
    if k_cbv > 1e-12 and k_valve > 1e-12:
        k_eq = 1.0 / math.sqrt(1.0 / k_valve ** 2 + 1.0 / k_cbv ** 2)
        q_out = k_eq * _sqrt_signed(p_rod - k.pt, k.dp_lin)
        if q_out < 0.0:
            q_out = 0.0
    return -q_out, (q_in if q_in > 0.0 else 0.0)


@njit(cache=True, inline='always')
def _valve(spool, cbv, p_rod, p_cap, current, h, c, k):
    """Valve and balance valve of one cylinder over a sub-step ``h`` (s) with ``current`` (A):
    spool lag toward the saturated command (frozen when stuck), balance-valve poppet lag (it
    closes while lifting), edge flows. Returns the new spool and poppet openings, the flows
    (m³/s) into the rod and the cap chamber and the meter-in flow drawn from the pump."""
    cmd = min(max(current / k.i_rated, -1.0), 1.0)
    if c.stuck < 0.5:
        spool = _lag(spool, cmd, h, c.tau)
    opening = _opening(spool, c.dz_extend, c.dz_retract)
    if opening >= 0.0:
        q_rod, q_cap = _extend_flows(opening, c.q_extend, p_rod, p_cap, k)
        return spool, cbv * math.exp(-h / k.cbv_tau), q_rod, q_cap, q_rod
    cbv = _lag(cbv, _balance_valve_target(p_rod, p_cap, k), h, k.cbv_tau)
    q_rod, q_cap = _retract_flows(opening, c.q_retract, p_rod, p_cap, cbv, k)
    return spool, cbv, q_rod, q_cap, q_cap


@njit(cache=True, inline='always')
def _pump_scale(demand, extra_flow, k):
    """Factor (0..1) on every meter-in flow when the valves' ``demand`` (m³/s) exceeds the pump
    flow left after ``extra_flow`` (m³/s, other motions): the pump's flow sharing."""
    available = k.pump - extra_flow
    if available < 0.0:
        available = 0.0
    if demand > available and demand > 0.0:
        return available / demand
    return 1.0


@njit(cache=True, inline='always')
def _chamber_pressures(y, v, p_rod, p_cap, q_rod, q_cap, h, c, k):
    """Both chamber pressures (Pa) of one cylinder after ``h`` s (explicit Euler):
    ṗ = β_e / V · (Q ∓ A ẏ ∓ Q_int − C_ext p) with V = hose volume + swept volume and the
    cross-piston leakage Q_int = C_int (p_rod − p_cap); clipped to [2·10⁴ Pa cavitation floor,
    shock valve setting]."""
    v_rod = k.v_hose + k.a_rod * y
    v_cap = k.v_hose + k.a_cap * (k.stroke - y)
    q_int = c.c_int * (p_rod - p_cap)
    dp_rod = k.beta / v_rod * (q_rod - k.a_rod * v - q_int - c.c_ext * p_rod)
    dp_cap = k.beta / v_cap * (q_cap + k.a_cap * v + q_int - c.c_ext * p_cap)
    return (min(max(p_rod + h * dp_rod, 2.0e4), k.p_relief),
            min(max(p_cap + h * dp_cap, 2.0e4), k.p_relief))


@njit(cache=True, inline='always')
def _friction(v, fc, fs, v_strib, v_smooth):
    """Stribeck friction force (N) and its slope dF/dv (N·s/m), regularised at v = 0."""
    level = fc + (fs - fc) * math.exp(-(v / v_strib) ** 2)
    th = math.tanh(v / v_smooth)
    dlevel = (fs - fc) * math.exp(-(v / v_strib) ** 2) * (-2.0 * v / v_strib ** 2)
    force = level * th
    slope = level * (1.0 - th * th) / v_smooth + dlevel * th
    return force, slope


@njit(cache=True, inline='always')
def _cylinder_force(v, p_rod, p_cap, vib_phase, c, k):
    """Net force (N) on one cylinder: pressures, gravity, load interference F_L, viscous
    damping, Stribeck friction and vibration; and its slope −dF/dv (N·s/m) for the implicit
    velocity update."""
    f_fric, df = _friction(v, c.f_coulomb, c.f_static, k.v_strib, k.v_smooth)
    force = (k.a_rod * p_rod - k.a_cap * p_cap - c.gravity - c.f_load - c.damping * v - f_fric
             + c.f_vib * vib_phase)
    return force, c.damping + df


@njit(cache=True, inline='always')
def _velocity_change(rack, rack_v, f0, f1, s0, s1, h, c0, c1, k):
    """Velocity changes (m/s) of both cylinders over ``h`` s, linearly implicit:
    (M + h·D) Δv = h·F with M the coupled mass matrix (segment heave and pitch plus each
    cylinder's moving mass), D the force slopes ``s0``, ``s1`` and the frame damping, F the
    cylinder forces ``f0``, ``f1`` less the frame's racking force k·``rack`` + c·``rack_v``."""
    f_frame = k.k_frame * rack + k.c_frame * rack_v
    f0 -= f_frame
    f1 += f_frame
    m11 = k.m11 + c0.mass + h * (s0 + k.c_frame)
    m22 = k.m22 + c1.mass + h * (s1 + k.c_frame)
    m12 = k.m12 - h * k.c_frame
    det = m11 * m22 - m12 * m12
    return h * (m22 * f0 - m12 * f1) / det, h * (m11 * f1 - m12 * f0) / det


@njit(cache=True, inline='always')
def _end_stops(y, v, stroke):
    """Position (m) and velocity (m/s) held at the end stops 0 and ``stroke``: a cylinder at a
    stop keeps no velocity into it."""
    if y <= 0.0:
        return 0.0, (0.0 if v < 0.0 else v)
    if y >= stroke:
        return stroke, (0.0 if v > 0.0 else v)
    return y, v


@njit(cache=True)
def integrate(state, cyl, glob, current, t0, duration, dt_sub, extra_flow, out_flow,
              delay_line, delay_pos):
    """Integrate ``state`` (2 x NS, modified in place) over ``duration`` s with ``current`` (A).

    ``cyl`` (2 x len(Cylinder)) and ``glob`` (len(Shared)) are the parameters in field order;
    ``extra_flow`` (m³/s) is pump flow drawn by other motions over this interval; ``out_flow``
    (length 2) receives the mean meter-in flow of each valve. ``delay_line`` (2 x at least the
    longest delay) and ``delay_pos`` (2 integers) are the ring buffers of the commands in
    transit to the spools, modified in place. Returns the end time. A sub-step: transport
    delay, valves, pump flow sharing, chamber pressures, then the velocities with the new
    pressures and the positions with the new velocities.
    """
    n = max(1, int(round(duration / dt_sub)))
    h = duration / n
    k = _shared(glob)
    cs = (_cylinder(cyl, 0), _cylinder(cyl, 1))
    q_rod = np.zeros(2)
    q_cap = np.zeros(2)
    out_flow[:] = 0.0
    t = t0
    for _ in range(n):
        demand = 0.0
        for i in range(2):
            command = current[i]
            n_delay = int(cs[i].delay)
            if n_delay > 0:     # the command of n_delay sub-steps ago reaches the spool now
                j = delay_pos[i]
                command, delay_line[i, j] = delay_line[i, j], command
                delay_pos[i] = (j + 1) % n_delay
            state[i, S_SPOOL], state[i, S_CBV], q_rod[i], q_cap[i], q_in = _valve(
                state[i, S_SPOOL], state[i, S_CBV], state[i, S_PROD], state[i, S_PCAP],
                command, h, cs[i], k)
            demand += q_in
        scale = _pump_scale(demand, extra_flow, k)
        for i in range(2):
            if q_rod[i] > 0.0:
                q_rod[i] *= scale
            if q_cap[i] > 0.0:
                q_cap[i] *= scale
            out_flow[i] += (q_rod[i] if q_rod[i] > 0.0 else q_cap[i]) / n
            state[i, S_PROD], state[i, S_PCAP] = _chamber_pressures(
                state[i, S_Y], state[i, S_V], state[i, S_PROD], state[i, S_PCAP], q_rod[i],
                q_cap[i], h, cs[i], k)
        vib_phase = math.sin(k.vib_w * t)
        f0, s0 = _cylinder_force(state[0, S_V], state[0, S_PROD], state[0, S_PCAP], vib_phase,
                                 cs[0], k)
        f1, s1 = _cylinder_force(state[1, S_V], state[1, S_PROD], state[1, S_PCAP], vib_phase,
                                 cs[1], k)
        dv0, dv1 = _velocity_change(state[0, S_Y] - state[1, S_Y], state[0, S_V] - state[1, S_V],
                                    f0, f1, s0, s1, h, cs[0], cs[1], k)
        state[0, S_V] += dv0
        state[1, S_V] += dv1
        for i in range(2):
            state[i, S_Y], state[i, S_V] = _end_stops(state[i, S_Y] + h * state[i, S_V],
                                                      state[i, S_V], k.stroke)
        t += h
    return t


# ---- the Python-facing plant ---------------------------------------------------------------

@dataclass
class PlantState:
    """Physical state of both cylinders at time ``t`` (s)."""

    t: float
    position: np.ndarray        # m, [left, right]
    velocity: np.ndarray        # m/s
    p_rod: np.ndarray           # Pa, lifting chamber
    p_cap: np.ndarray           # Pa
    spool: np.ndarray           # normalised spool position [-1, 1]
    valve_flow: np.ndarray      # m³/s mean meter-in flow over the last step
    net_force: np.ndarray       # N, A_rod p_rod − A_cap p_cap


class DualCylinderPlant:
    """The two cylinders, the segment and the pump; ``step(current, dt)`` advances the physics."""

    def __init__(self, params: PlantParams | None = None,
                 disturbances: Disturbances | None = None) -> None:
        self.params = params or PlantParams()
        self.params.validate()
        self.disturbances = disturbances or Disturbances()
        check_ranges(self.disturbances, 'disturbance')
        self._state = np.zeros((2, NS))
        self._flow = np.zeros(2)
        # Commands in transit to the spools (valve_delay): one ring buffer per valve.
        self._delay_line = np.zeros((2, max(1, *self.params.delay_steps())))
        self._delay_pos = np.zeros(2, dtype=np.int64)
        self.t = 0.0
        self._pack()
        self.reset()

    def _pack(self) -> None:
        """The kernel's parameter rows (``Cylinder`` per cylinder, ``Shared``) from the
        parameters and the disturbances."""
        p, d = self.params, self.disturbances
        share = p.load_share()
        dz_extend, dz_retract, delay = (p.dead_zones('extend'), p.dead_zones('retract'),
                                        p.delay_steps())
        self._cyl = np.array([Cylinder(
            q_extend=p.rated_flow[i] * p.valve_gain_extend[i],
            q_retract=p.rated_flow[i] * p.valve_gain_retract[i],
            tau=p.spool_tau[i] * d.valve_slow_factor[i],
            dz_extend=dz_extend[i],
            dz_retract=dz_retract[i],
            delay=delay[i],
            c_int=p.internal_leakage[i] * d.leakage_factor[i],
            c_ext=p.external_leakage[i] * d.leakage_factor[i],
            mass=p.moving_mass[i],
            damping=p.viscous_damping[i],
            f_coulomb=p.coulomb_friction[i],
            f_static=max(p.static_friction[i], p.coulomb_friction[i]),
            f_load=p.load_force[i],
            f_vib=d.vibration_force[i],
            stuck=d.valve_stuck[i],
            gravity=(p.segment_mass * share[i] + p.moving_mass[i]) * G) for i in range(2)],
            dtype=float)
        # Rigid segment on two supports at ±l/2: CoM height z = w_L y_L + w_R y_R,
        # pitch θ = (y_R − y_L)/l; T = ½M ż² + ½J θ̇² gives the mass matrix below.
        length = p.cylinder_spacing
        inertia = p.segment_mass * p.segment_length ** 2 / 12.0
        w = share
        self._glob = np.array(Shared(
            i_rated=p.rated_current, comp_dp=p.comp_dp, mo_dp=p.meter_out_dp,
            a_rod=p.area_rod, a_cap=p.area_cap, stroke=p.stroke, v_hose=p.hose_volume,
            beta=p.bulk_modulus, ps=p.supply_pressure * (1.0 - d.supply_drop),
            pt=p.tank_pressure, p_relief=p.relief_pressure,
            cbv_crack=p.cbv_crack, cbv_ratio=p.cbv_pilot_ratio, cbv_span=p.cbv_span,
            cbv_tau=p.cbv_tau, cbv_k=p.cbv_flow / math.sqrt(p.cbv_dp),
            m11=p.segment_mass * w[0] ** 2 + inertia / length ** 2,
            m12=p.segment_mass * w[0] * w[1] - inertia / length ** 2,
            m22=p.segment_mass * w[1] ** 2 + inertia / length ** 2,
            k_frame=p.frame_stiffness, c_frame=p.frame_damping,
            v_strib=p.stribeck_velocity, v_smooth=p.friction_smoothing, pump=p.pump_flow,
            vib_w=2.0 * math.pi * d.vibration_frequency, dp_lin=2.0e4), dtype=float)

    def set_disturbances(self, disturbances: Disturbances) -> None:
        """Switch disturbances/faults on or off mid-run (state is kept)."""
        check_ranges(disturbances, 'disturbance')
        self.disturbances = disturbances
        self._pack()

    def holding_pressures(self, position: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Chamber pressures (Pa) that hold the load at rest with the cap chamber at tank."""
        p = self.params
        p_cap = np.full(2, p.tank_pressure)
        c = [Cylinder(*row) for row in self._cyl]
        load = np.array([c[i].gravity + c[i].f_load for i in range(2)])
        p_rod = (load + p.area_cap * p_cap) / p.area_rod
        return p_rod, p_cap

    def reset(self, position: tuple[float, float] | np.ndarray = (0.0, 0.0),
              t: float = 0.0) -> None:
        """Rest at ``position`` (m) with the load hanging on the closed balance valves."""
        y = np.clip(np.asarray(position, dtype=float), 0.0, self.params.stroke)
        p_rod, p_cap = self.holding_pressures(y)
        self._state[:] = 0.0
        self._state[:, S_Y] = y
        self._state[:, S_PROD] = p_rod
        self._state[:, S_PCAP] = p_cap
        self._flow[:] = 0.0
        self._delay_line[:] = 0.0          # closed valves commanded before t
        self._delay_pos[:] = 0
        self.t = float(t)

    def step(self, current: np.ndarray | tuple[float, float], dt: float) -> PlantState:
        """Hold valve ``current`` (A, [left, right]) for ``dt`` s and integrate; the state
        at the end."""
        self.advance(current, dt)
        return self.state

    def advance(self, current: np.ndarray | tuple[float, float], dt: float) -> None:
        """``step`` without the snapshot of the state (a loop that reads it next step)."""
        current = np.asarray(current, dtype=float)
        if current.shape != (2,) or not all(map(math.isfinite, current.tolist())) or not dt > 0:
            raise ValueError(f'step needs 2 finite currents and dt > 0, got {current}, {dt}')
        d = self.disturbances
        extra = d.translate_flow if d.translating(self.t) else 0.0
        if d.translate_vibration > 0:
            vib = d.translate_vibration if d.translating(self.t) else 0.0
            self._cyl[:, C_VIB] = np.asarray(d.vibration_force) + vib
        self.t = integrate(self._state, self._cyl, self._glob, current, self.t, float(dt),
                           self.params.dt_sub, float(extra), self._flow, self._delay_line,
                           self._delay_pos)

    def load_kernel(self) -> float:
        """Load the integration kernel now, on copies of the state (the plant is unchanged):
        the first call of a numba kernel loads it from numba's on-disk cache, 0.28 s on the
        2-core machines here (or compiles it), and a real-time plant whose first step paid
        that counted 31 missed periods in its first 0.6 s. Returns the time it took (s)."""
        started = time.perf_counter()
        integrate(self._state.copy(), self._cyl.copy(), self._glob.copy(), np.zeros(2),
                  float(self.t), float(self.params.dt_sub), self.params.dt_sub, 0.0,
                  np.zeros(2), self._delay_line.copy(), self._delay_pos.copy())
        return time.perf_counter() - started

    def readings(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(position m, p_rod Pa, p_cap Pa) of both cylinders: the rows of ``state`` a loop
        step reads, from one copy of the state, without the rest of the snapshot."""
        rows = self._state.T.copy()
        return rows[S_Y], rows[S_PROD], rows[S_PCAP]

    @property
    def state(self) -> PlantState:
        """A snapshot: its arrays are rows of one copy of the state (never the plant's own)."""
        rows = self._state.T.copy()         # (NS, 2): one copy instead of one per quantity
        p = self.params
        return PlantState(t=self.t, position=rows[S_Y], velocity=rows[S_V],
                          p_rod=rows[S_PROD], p_cap=rows[S_PCAP], spool=rows[S_SPOOL],
                          valve_flow=self._flow.copy(),
                          net_force=p.area_rod * rows[S_PROD] - p.area_cap * rows[S_PCAP])
