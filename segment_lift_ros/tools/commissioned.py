"""One commissioning per scenario machine, shared by every method (``compare --commissioned``).

A scenario's plant is commissioned once, as a user would on that machine: the same plant,
load and sensor held at mid-stroke (0.25 m, where the stimulus has ±30 mm of room), the lift
manager's ``commission`` at 1 s, in a batch run of the suite (``core.batch``: the supervisor's
bounded stimulus, ``core.commissioning`` analysis and design rule). The derived params
sections (controllers, synchroniser, filter, identifier) are then one overlay that every
method's run takes on top of its own tuned file, exactly as ``--params-file overlay.yaml``
would give it to the nodes: the same identified model for all, each law using the keys it has
(the design rule gives the SMC family its surface, reaching law, observer and model, the PID
its kp/ki, ``core/commissioning/design.py``).
"""
from __future__ import annotations

import copy
from typing import Any

from segment_lift_ros.tools.scenario import Scenario, merge_overlays, method_overlay

HOLD_POSITION = (0.25, 0.25)       # m
DURATION = 60.0                    # s: the stimulus is bounded below 54 s


def commissioning_scenario(scenario: Scenario) -> Scenario:
    """The scenario's machine holding at :data:`HOLD_POSITION`, commissioned at 1 s."""
    params = copy.deepcopy(scenario.params)
    params.setdefault('plant', {})['initial_position'] = list(HOLD_POSITION)
    params.setdefault('lift_manager', {})['enable_on_start'] = True
    return Scenario(name=f'{scenario.name}_commissioning',
                    description=f'commissioning of the {scenario.name} machine',
                    duration=DURATION, params=params,
                    script=[{'at': 1.0, 'action': 'commission'},
                            {'at': DURATION, 'action': 'end'}])


def commission_overlay(scenario: Scenario, seed: int | None = None,
                       config_dir=None) -> dict[str, Any]:
    """The derived params sections ``{node: {key: value}}`` of one commissioning of
    ``scenario``'s machine; ValueError if it did not finish."""
    from segment_lift_ros.core.batch import BatchRun
    from segment_lift_ros.tools.batch import node_params_of
    sc = commissioning_scenario(scenario)
    layers = [method_overlay('proposed_dz', config_dir)]
    if seed is not None:
        layers.append({'plant': {'seed': int(seed)}})
    runner = BatchRun(node_params_of(sc, merge_overlays(*layers)), sc.script, sc.duration)
    runner.run()
    if not runner.commissioning:
        reasons = [e.reason for e in runner.events if e.kind in ('fault', 'refusal')]
        raise ValueError(f'commissioning of {scenario.name} did not finish: '
                         f'{"; ".join(reasons) or "no result"}')
    return copy.deepcopy(runner.commissioning[-1].gains)
