"""Batch runs of a scenario without ROS: the suite's per-node parameters, one process.

``simulate(node_params, script, duration)`` builds exactly the objects the nodes build from
the same parameters (plant + sensor as the ``plant`` node, the Kalman filter as
``displacement_filter``, the command validation and ruckig planner as ``lift_manager``, one
controller per side as ``smc_left``/``smc_right``, the mixer as ``synchroniser``) and steps
them in the lockstep order. With ``enable_on_start`` and stamped moves (the shipped
scenarios) a batch run reproduces a lockstep ROS run of the same seed; the test suite checks
that. It is the fast path for sweeps and tuning (tens of simulated seconds per wall second).

``node_params`` maps node name -> that node's ``ros__parameters`` (nested dicts allowed, as
in a params file). Script steps: ``{at: s, action: move, positions: [l, r]
(, time_from_start)}`` or ``{..., points: [{positions, time_from_start}, ...]}``; ``enable``,
``end`` and other actions are accepted and have no effect beyond what enable_on_start does.
"""
from __future__ import annotations

import math
from dataclasses import fields
from typing import Any

import numpy as np

from .closed_loop import ClosedLoop, RunLog
from .command_validation import CommandRequest, ValidationConfig, validate_command
from .filtering import KalmanConfig
from .hydraulics import Disturbances, PlantParams
from .sensor import SensorParams
from .trajectory import ReferenceTrajectory, TrajectoryPlanner

_CONTROL_NODES = ('smc_left', 'smc_right', 'synchroniser')
LEAD = 1.0  # s, as tools/orchestrator.py


def _flatten(values: dict[str, Any], prefix: str = '') -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in (values or {}).items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            out.update(_flatten(value, name + '.'))
        else:
            out[name] = value
    return out


def _section(flat: dict[str, Any], prefix: str) -> dict[str, Any]:
    return {k[len(prefix) + 1:]: v for k, v in flat.items() if k.startswith(prefix + '.')}


def _dataclass_subset(cls, values: dict[str, Any]) -> dict[str, Any]:
    names = {f.name for f in fields(cls)}
    return {k: v for k, v in values.items() if k in names}


class BatchRun:
    """The suite's objects for one run; ``run()`` returns the per-step arrays."""

    def __init__(self, node_params: dict[str, dict[str, Any]],
                 script: list[dict[str, Any]], duration: float) -> None:
        plant = _flatten(node_params.get('plant', {}))
        self.period = float(plant.get('period', 0.01))
        self.duration = float(duration)
        self.seed = int(plant.get('seed', 0))
        plant_params = PlantParams.from_dict(_section(plant, 'hydraulics'))
        disturbances = Disturbances.from_dict(_section(plant, 'disturbance'))
        sensor = SensorParams.from_dict(_section(plant, 'sensor'))
        filter_values = _flatten(node_params.get('displacement_filter', {}))
        filter_config = KalmanConfig(**_dataclass_subset(KalmanConfig, filter_values))
        controls = {node: _flatten(node_params.get(node, {})) for node in _CONTROL_NODES}
        shared = dict(controls['synchroniser'])
        shared['period'] = float(shared.get('period', self.period))
        self.loop = ClosedLoop(plant_params, disturbances, sensor, filter_config, control=shared,
                               seed=self.seed,
                               initial_position=tuple(plant.get('initial_position', (0.0, 0.0))),
                               side_control={'left': controls['smc_left'],
                                             'right': controls['smc_right']},
                               period=self.period)
        manager = _flatten(node_params.get('lift_manager', {}))
        self.config = ValidationConfig(**_dataclass_subset(ValidationConfig, manager))
        self.planner = TrajectoryPlanner(self.config.limits())
        self.enable_on_start = bool(manager.get('enable_on_start', False))
        self.moves = sorted((s for s in script if s.get('action') == 'move'),
                            key=lambda s: float(s['at']))
        self.trajectory: ReferenceTrajectory | None = None
        self.refusals: list[str] = []

    def _command(self, step: dict[str, Any], now: float) -> None:
        points = step.get('points') or [{'positions': step['positions'],
                                         'time_from_start': step.get('time_from_start', 0.0)}]
        request = CommandRequest(
            joint_names=['left_cylinder', 'right_cylinder'],
            positions=[list(map(float, p['positions'])) for p in points],
            velocities=[[] for _ in points], accelerations=[[] for _ in points],
            time_from_start=[float(p.get('time_from_start', 0.0)) for p in points],
            start_time=float(step['at']))
        result = validate_command(request, self.trajectory, now, self.config, self.planner)
        if not result.accepted:
            self.refusals.append(result.reason)
            return
        self.trajectory = result.trajectory.trimmed(now - self.config.control_period)

    def _reference(self, t: float, position: np.ndarray):
        if self.trajectory is None:
            if not self.enable_on_start:
                return None
            self.trajectory = ReferenceTrajectory.hold(position)
        # Like the orchestrator: a stamped move goes out LEAD s before its start time.
        while self.moves and float(self.moves[0]['at']) - LEAD <= t:
            self._command(self.moves.pop(0), t)
        return self.trajectory.sample(t)

    def run(self) -> dict[str, np.ndarray]:
        log = RunLog()
        steps = int(math.floor(self.duration / self.period + 1e-9)) + 1
        for _ in range(steps):
            self.loop.step(self._reference, log)
        return log.arrays()


def simulate(node_params: dict[str, dict[str, Any]], script: list[dict[str, Any]],
             duration: float) -> dict[str, np.ndarray]:
    """Run a scenario in one process; arrays as ``closed_loop.RunLog`` (t, y_true, r, u …)."""
    return BatchRun(node_params, script, duration).run()
