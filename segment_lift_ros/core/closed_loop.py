"""The closed loop without ROS: plant → sensor → the loop nodes' step objects → plant.

Each control step k does exactly what the node suite does in lockstep for the measurement
stamped t_k, with the same objects (``core.stages``): the sensor reads the plant; the filter
stage estimates position and velocity; the lift supervisor applies its interlocks and samples
the reference (None = no motion authority: FAULT, ESTOP, IDLE); each side's controller stage
computes its demand; the valve stage mixes the demands with the deviation coupling (and
dead-zone compensation); the plant integrates t_k → t_k+1 with that valve current held.

With an identifier stage (``identifier``, and one ``core.adaptation.AdaptationGuard`` per
side in ``adaptation``) the loop also does what the identifier node and the adaptive
controllers do: each step the identifier gets the reference, the filtered position and the
valve current of that stamp; when its check is due, every valid model is offered to the
side's controller through the guard (the outcomes are kept in ``adaptation_log``). Without
one, nothing of this runs.

Used for batch runs, sweeps and tests (``core.batch`` drives the supervisor from a script).
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np

from .filtering import KalmanConfig
from .hydraulics import Disturbances, DualCylinderPlant, PlantParams
from .methods import merged
from .sensor import DisplacementSensor, SensorParams
from .stages import ControllerStage, FilterStage, LiftSupervisor, SupervisorConfig, ValveStage

Reference = tuple[np.ndarray, np.ndarray, np.ndarray]
ReferenceFn = Callable[[float, np.ndarray], Reference | None]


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


_NAN_PAIR = np.full(2, np.nan)


class ClosedLoop:
    """A batch closed loop of the suite's stages; ``step()`` is one control period."""

    def __init__(self, plant_params: PlantParams | None = None,
                 disturbances: Disturbances | None = None,
                 sensor_params: SensorParams | None = None,
                 filter_config: KalmanConfig | None = None,
                 control: dict | None = None, seed: int = 0,
                 initial_position: tuple[float, float] = (0.0, 0.0),
                 side_control: dict[str, dict] | None = None,
                 period: float | None = None,
                 supervisor: SupervisorConfig | None = None,
                 identifier=None, adaptation: dict | None = None) -> None:
        """``control`` configures both controllers and the synchroniser (core/methods.py keys);
        ``side_control`` adds per-side keys on top (as the smc_left / smc_right nodes read
        their own params sections); ``supervisor`` configures the lift supervisor;
        ``identifier`` (a ``stages.IdentifierStage``) and ``adaptation`` ({side:
        ``adaptation.AdaptationGuard``}) close the online identification loop."""
        self.control = merged(control)
        self.period = float(period if period is not None else self.control['period'])
        self.period_ns = int(round(self.period * 1e9))
        self.plant = DualCylinderPlant(plant_params, disturbances)
        self.plant.reset(initial_position)
        self.sensor = DisplacementSensor(sensor_params, seed=seed)
        self.filter = FilterStage(filter_config)
        self.supervisor = LiftSupervisor(supervisor)
        side_control = side_control or {}
        self.sides = [ControllerStage({**self.control, **side_control.get(side, {})}, side)
                      for side in ('left', 'right')]
        self.valve = ValveStage(self.control)
        self.k = 0
        self.identifier = identifier
        self.adaptation = adaptation or {}
        self.adaptation_log: list[tuple[int, str, str, str]] = []   # (stamp, side, outcome, text)

    @property
    def controllers(self) -> list:
        """The two control laws (left, right)."""
        return [stage.controller for stage in self.sides]

    @property
    def mixer(self):
        """The synchroniser's valve mixer."""
        return self.valve.mixer

    @property
    def stamp_ns(self) -> int:
        """Stamp of the next step's measurement (ns)."""
        return self.k * self.period_ns

    def step(self, log: RunLog | None = None, reference: ReferenceFn | None = None
             ) -> np.ndarray:
        """One control period; returns the valve currents (A). The reference comes from the
        lift supervisor, or from ``reference(t, filtered position)`` when given (a control
        test without the lift manager's logic)."""
        stamp_ns = self.stamp_ns
        t = stamp_ns * 1e-9                  # exactly as the nodes convert their stamps
        state = self.plant.readings()          # (position, p_rod, p_cap)
        y_meas = self.sensor.read(t, state[0])
        position, velocity = self.filter.step(stamp_ns, y_meas, np.isfinite(y_meas), stamp_ns)
        ref = (self.supervisor.step(stamp_ns, position, stamp_ns, y_meas) if reference is None
               else reference(t, position))
        open_loop = None if ref is None or len(ref) < 4 else ref[3]
        # Python floats for the controllers (each converts its inputs with float() anyway)
        rows = None if ref is None else [np.asarray(row).tolist() for row in ref[:3]]
        y, dy = position.tolist(), velocity.tolist()
        demand = np.array([stage.step(y[i], dy[i],
                                      None if rows is None else (rows[0][i], rows[1][i], rows[2][i]),
                                      open_loop is not None,
                                      None if ref is None else (position, ref[0]))
                           for i, stage in enumerate(self.sides)])
        current = self.valve.step(stamp_ns, position, None if ref is None else ref[0], demand,
                                  rows is not None and not (any(rows[1]) or any(rows[2])),
                                  open_loop)
        for name in ('left', 'right', 'valve'):     # the outputs the lift manager watches
            self.supervisor.output(name, stamp_ns)
        if self.identifier is not None:
            self._identify(stamp_ns, position, ref, open_loop is not None, current)
        if log is not None:
            self._record(log, t, state, y_meas, position, velocity, ref, current)
        self.plant.advance(current, self.period)
        self.k += 1
        return current

    def _identify(self, stamp_ns: int, position, ref, open_loop: bool, current) -> None:
        """The identifier node's and the adaptive controllers' part of step k."""
        identifier = self.identifier
        if ref is None or open_loop:
            identifier.reference(stamp_ns, None)
        else:
            identifier.reference(stamp_ns, ref[1], ref[2])
        identifier.measurement(stamp_ns, position)
        identifier.command(stamp_ns, current)
        identifier.drain_problems()
        if identifier.take_due() is None:
            return
        for verdict, stage in zip(identifier.check(), self.sides):
            guard = self.adaptation.get(stage.side)
            if verdict.valid and guard is not None:
                outcome, text = guard.offer(stage, verdict.model)
                self.adaptation_log.append((stamp_ns, stage.side, outcome, text))

    def adopt(self, gains: dict[str, dict]) -> None:
        """Take the params sections of a commissioning overlay (per node name) live, as the
        nodes do when the lift manager sets them: controllers, synchroniser, filter."""
        for side, stage in zip(('left', 'right'), self.sides):
            law = {k: v for k, v in gains.get(f'smc_{side}', {}).items() if k in self.control}
            if law:
                stage.configure(law)
        valve = {k: v for k, v in gains.get('synchroniser', {}).items() if k in self.control}
        if valve:
            self.valve.configure(valve)
        tuning = {k: v for k, v in gains.get('displacement_filter', {}).items()
                  if k in vars(self.filter.config)}
        if tuning:
            self.filter.configure(replace(self.filter.config, **tuning))
        if self.identifier is not None:
            self.identifier.set_dead_zones(gains.get('identifier', {}),
                                           gains.get('synchroniser', {}))

    def _record(self, log: RunLog, t, state, y_meas, position, velocity, ref, current) -> None:
        nan = _NAN_PAIR                     # stacked (copied) by RunLog.arrays, never written
        true_position, p_rod, p_cap = state
        log.t.append(t)
        log.y_true.append(true_position)
        log.y_meas.append(y_meas)
        log.y_filt.append(position.copy())
        log.v_filt.append(velocity.copy())
        log.r.append(nan if ref is None else np.asarray(ref[0], dtype=float))
        log.dr.append(nan if ref is None else np.asarray(ref[1], dtype=float))
        log.u.append(current)
        log.u_sync.append(self.valve.last_sync.copy())
        log.p_rod.append(p_rod)
        log.p_cap.append(p_cap)

    def run(self, reference: Callable[[float], Reference | None], duration: float
            ) -> dict[str, np.ndarray]:
        """Follow ``reference(t)`` for ``duration`` s (no supervisor); the per-step arrays."""
        log = RunLog()
        for _ in range(int(round(duration / self.period))):
            self.step(log, lambda t, y: reference(t))
        return log.arrays()
