"""Batch runs of a scenario without ROS: the suite's per-node parameters, one process.

``simulate(node_params, script, duration)`` builds exactly the objects the nodes build from
the same parameters (plant + sensor as the ``plant`` node, the filter stage as
``displacement_filter``, the lift supervisor as ``lift_manager``, one controller stage per
side as ``smc_left``/``smc_right``, the valve stage as ``synchroniser``) and steps them in the
lockstep order (``core.closed_loop``). The script is issued to the supervisor as the
orchestrator issues it over the topics (``core.script``): moves ``LEAD`` s early, stamped with
their start time, once the lift is enabled; ``enable``, ``disable``, ``stop``, ``estop``,
``reset`` and ``commission`` call the supervisor's requests (a finished commissioning's gains
are adopted by the stages, as the lift manager sets them on the nodes). So a batch run
refuses, faults and holds as the node suite does, and with stamped moves reproduces a
lockstep ROS run of the same seed (tested).

``node_params`` maps node name -> that node's ``ros__parameters`` (nested dicts allowed, as
in a params file).
"""
from __future__ import annotations

import math
from dataclasses import fields
from typing import Any

from . import script as script_steps
from .adaptation import AdaptationGuard
from .closed_loop import ClosedLoop, RunLog
from .filtering import KalmanConfig
from ..names import JOINT_NAMES
from .hydraulics import Disturbances, PlantParams
from .sensor import SensorParams
from .stages.identifier import stage_from_parameters
from .stages.supervisor import Event, SupervisorConfig

_CONTROL_NODES = ('smc_left', 'smc_right', 'synchroniser')


def flatten(values: dict[str, Any], prefix: str = '') -> dict[str, Any]:
    """``{'a': {'b': 1}}`` -> ``{'a.b': 1}`` (ROS parameter names of a params section)."""
    out: dict[str, Any] = {}
    for key, value in (values or {}).items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            out.update(flatten(value, name + '.'))
        else:
            out[name] = value
    return out


def _section(flat: dict[str, Any], prefix: str) -> dict[str, Any]:
    return {k[len(prefix) + 1:]: v for k, v in flat.items() if k.startswith(prefix + '.')}


def _dataclass_subset(cls, values: dict[str, Any]) -> dict[str, Any]:
    names = {f.name for f in fields(cls)}
    return {k: v for k, v in values.items() if k in names}


def build_loop(node_params: dict[str, dict[str, Any]], identify: bool = False) -> ClosedLoop:
    """The closed loop of the suite configured by ``node_params`` (per node name);
    ``identify``: with the identifier node's stage (as the launcher starts it for a scenario
    with ``identifier: true`` or ``--identifier``), whose models the adaptive controllers
    take."""
    plant = flatten(node_params.get('plant', {}))
    period = float(plant.get('period', 0.01))
    filter_values = flatten(node_params.get('displacement_filter', {}))
    controls = {node: flatten(node_params.get(node, {})) for node in _CONTROL_NODES}
    shared = dict(controls['synchroniser'])
    shared['period'] = float(shared.get('period', period))
    identifier, guards = _identification(node_params, controls, shared) if identify \
        else (None, None)
    return ClosedLoop(PlantParams.from_dict(_section(plant, 'hydraulics')),
                      Disturbances.from_dict(_section(plant, 'disturbance')),
                      SensorParams.from_dict(_section(plant, 'sensor')),
                      KalmanConfig(**_dataclass_subset(KalmanConfig, filter_values)),
                      control=shared, seed=int(plant.get('seed', 0)),
                      initial_position=tuple(plant.get('initial_position', (0.0, 0.0))),
                      side_control={'left': controls['smc_left'],
                                    'right': controls['smc_right']},
                      period=period,
                      supervisor=SupervisorConfig.from_flat(
                          flatten(node_params.get('lift_manager', {}))),
                      identifier=identifier, adaptation=guards)


def _identification(node_params: dict, controls: dict, shared: dict):
    """The identifier stage and the controllers' adaptation guards when a controller adapts
    (``adaptive``, on by default, and a method with a model); (None, None) otherwise."""
    guards = {side: AdaptationGuard.from_params(controls[f'smc_{side}'])
              for side in ('left', 'right')}
    method = {**shared, **controls['smc_left']}.get('method', 'proposed_dz')
    if method == 'pid' or not any(g.adaptive for g in guards.values()):
        return None, None
    values = flatten(node_params.get('identifier', {}))
    values.setdefault('sample_period', float(shared['period']))
    return stage_from_parameters(values, values), guards


class BatchRun:
    """The suite's objects for one run; ``run()`` returns the per-step arrays."""

    def __init__(self, node_params: dict[str, dict[str, Any]],
                 script: list[dict[str, Any]], duration: float, identify: bool = False,
                 pinned: dict[str, Any] | None = None) -> None:
        """``pinned``: controller parameters (smc_left, smc_right, synchroniser) that an
        adopted commissioning overlay leaves as they are (a sweep variant's own choice)."""
        self.loop = build_loop(node_params, identify)
        self.pinned = dict(pinned or {})
        self.period = self.loop.period
        self.duration = float(duration)
        self.pending = sorted(script, key=lambda s: float(s['at']))
        self.refusals: list[str] = []
        self.events: list[Event] = []
        self.commissioning = []        # CommissioningOutcome of each finished run

    @property
    def supervisor(self):
        return self.loop.supervisor

    def _issue_due(self, now: float) -> None:
        supervisor = self.loop.supervisor
        while self.pending and script_steps.due(self.pending[0], now,
                                                supervisor.machine.enabled):
            step = self.pending.pop(0)
            action = step['action']
            if action == 'move':
                positions, times = script_steps.move_points(step)
                empty = [[] for _ in positions]
                supervisor.command(JOINT_NAMES, positions, empty, empty, times,
                                   script_steps.start_stamp_ns(step))
            elif action in ('enable', 'disable'):
                supervisor.enable(action == 'enable')
            elif action in ('stop', 'estop', 'reset', 'commission'):
                getattr(supervisor, action)()

    def run(self) -> dict[str, Any]:
        log = RunLog()
        steps = int(math.floor(self.duration / self.period + 1e-9)) + 1
        for _ in range(steps):
            self.loop.step(log)
            self._issue_due(self.loop.supervisor.latest_stamp_ns * 1e-9)
            outcome = self.loop.supervisor.commissioned
            if outcome is not None:          # adopted as the lift manager does over ROS
                self.loop.supervisor.commissioned = None
                self.loop.adopt(self._unpinned(outcome.gains))
                self.commissioning.append(outcome)
            for event in self.loop.supervisor.drain_events():
                self.events.append(event)
                if event.kind == 'refusal':
                    self.refusals.append(event.reason)
        return log.arrays()

    def _unpinned(self, gains: dict[str, dict]) -> dict[str, dict]:
        if not self.pinned:
            return gains
        return {node: ({k: v for k, v in section.items() if k not in self.pinned}
                       if node in ('smc_left', 'smc_right', 'synchroniser') else section)
                for node, section in gains.items()}

    @property
    def faults(self) -> list[Event]:
        """The FAULT events of the run (stamp = the measurement that tripped it)."""
        return [e for e in self.events if e.kind == 'fault']


def simulate(node_params: dict[str, dict[str, Any]], script: list[dict[str, Any]],
             duration: float) -> dict[str, Any]:
    """Run a scenario in one process; arrays as ``closed_loop.RunLog`` (t, y_true, r, u …)."""
    return BatchRun(node_params, script, duration).run()
