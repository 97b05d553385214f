"""The closed loop without ROS: plant → sensor → filter → reference → controllers → mixer.

Each control step k does exactly what the node suite does in lockstep for the measurement
stamped t_k: the sensor reads the plant, the displacement filter estimates position and
velocity, the reference is sampled at t_k, each side's controller computes its demand from
the filtered state, the reference and the effective current applied over the previous
period, the synchroniser mixes the demands with the deviation coupling (and dead-zone
compensation), and the plant integrates t_k → t_k+1 with that valve current held.

Used for batch runs, sweeps and tests; the nodes wrap the same objects.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .filtering import DisplacementKalman, KalmanConfig
from .hydraulics import Disturbances, DualCylinderPlant, PlantParams
from .methods import build_controller, build_mixer, merged
from .sensor import DisplacementSensor, SensorParams

ReferenceFn = Callable[[float], tuple[np.ndarray, np.ndarray, np.ndarray] | None]


@dataclass
class RunLog:
    """Per-step arrays of a batch run (SI), joint order (left, right) in the columns."""

    t: list = field(default_factory=list)
    y_true: list = field(default_factory=list)
    y_meas: list = field(default_factory=list)
    y_filt: list = field(default_factory=list)
    v_filt: list = field(default_factory=list)
    r: list = field(default_factory=list)
    dr: list = field(default_factory=list)
    u: list = field(default_factory=list)
    u_sync: list = field(default_factory=list)
    p_rod: list = field(default_factory=list)
    p_cap: list = field(default_factory=list)

    def arrays(self) -> dict[str, np.ndarray]:
        return {name: np.asarray(values) for name, values in self.__dict__.items()}


class ClosedLoop:
    """A batch closed loop; ``run(reference, duration)`` returns the arrays."""

    def __init__(self, plant_params: PlantParams | None = None,
                 disturbances: Disturbances | None = None,
                 sensor_params: SensorParams | None = None,
                 filter_config: KalmanConfig | None = None,
                 control: dict | None = None, seed: int = 0,
                 initial_position: tuple[float, float] = (0.0, 0.0),
                 side_control: dict[str, dict] | None = None,
                 period: float | None = None) -> None:
        """``control`` configures both controllers and the synchroniser (core/methods.py keys);
        ``side_control`` adds per-side keys on top (as the smc_left / smc_right nodes read
        their own params sections)."""
        self.control = merged(control)
        self.period = float(period if period is not None else self.control['period'])
        self.plant = DualCylinderPlant(plant_params, disturbances)
        self.plant.reset(initial_position)
        self.sensor = DisplacementSensor(sensor_params, seed=seed)
        self.filter = DisplacementKalman(filter_config)
        side_control = side_control or {}
        self.controllers = [build_controller({**self.control, **side_control.get(side, {})}, side)
                            for side in ('left', 'right')]
        self.mixer = build_mixer(self.control)
        self.applied = np.zeros(2)
        self.k = 0

    def step(self, reference, log: RunLog | None = None) -> np.ndarray:
        """One control period. ``reference`` is (r, ṙ, r̈) arrays, None (no motion authority)
        or a callable ``(t, filtered position) -> (r, ṙ, r̈) | None`` evaluated after the
        filter, as the lift manager does with each filtered measurement."""
        stamp_ns = self.k * int(round(self.period * 1e9))
        t = stamp_ns * 1e-9                  # exactly as the nodes convert their stamps
        state = self.plant.state
        y_meas = self.sensor.read(t, state.position)
        position, velocity, _ = self.filter.step(t, y_meas, np.isfinite(y_meas))
        if callable(reference):
            reference = reference(t, position)
        if reference is None:           # no motion authority: valves closed, loop reset
            for controller in self.controllers:
                controller.reset()
            self.mixer.reset()
            current = np.zeros(2)
            sync = np.zeros(2)
            r = dr = np.full(2, np.nan)
        else:
            r, dr, ddr = reference
            demand = np.array([c.update(position[i], velocity[i], r[i], dr[i], ddr[i],
                                        self.applied[i])
                               for i, c in enumerate(self.controllers)])
            current, sync = self.mixer.mix(demand, r - position, t)
            # Each observer is told its own demand only: the synchronising part, the dead-zone
            # remainder and saturation are disturbances for it (telling it the total made the
            # SMC cancel the coupling and the two loops oscillate against each other).
            self.applied = demand
        if reference is None:
            self.applied = np.zeros(2)
        if log is not None:
            log.t.append(t)
            log.y_true.append(state.position)
            log.y_meas.append(y_meas)
            log.y_filt.append(position.copy())
            log.v_filt.append(velocity.copy())
            log.r.append(np.asarray(r, dtype=float))
            log.dr.append(np.asarray(dr, dtype=float))
            log.u.append(current)
            log.u_sync.append(sync)
            log.p_rod.append(state.p_rod)
            log.p_cap.append(state.p_cap)
        self.plant.step(current, self.period)
        self.k += 1
        return current

    def run(self, reference: ReferenceFn, duration: float) -> dict[str, np.ndarray]:
        log = RunLog()
        steps = int(round(duration / self.period))
        for _ in range(steps):
            self.step(lambda t, y: reference(t), log)
        return log.arrays()
