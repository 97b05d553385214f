"""Scenario script steps: when each is due and what a ``move`` commands (no ROS).

A script is a list of ``{at: s, action: enable|disable|move|stop|estop|reset|commission|end,
...}``
steps at absolute times (simulated time in lockstep). A ``move`` carries ``positions: [l, r]``
(and optionally ``time_from_start``) or ``points: [{positions, time_from_start}, ...]``; it
is sent ``lead`` seconds before ``at`` with its start stamped ``at``, so the motion starts at
``at`` whenever the command arrives. The orchestrator (over topics) and the batch loop (direct
calls on the supervisor) both schedule through these functions.
"""
from __future__ import annotations

from typing import Any

ACTIONS = ('enable', 'disable', 'move', 'stop', 'estop', 'reset', 'commission', 'end')
LEAD = 1.0  # s: a move goes out this long before its start time


def due(step: dict[str, Any], now: float, enabled: bool, lead: float = LEAD) -> bool:
    """Whether ``step`` is to be issued at ``now`` (s). A move goes ``lead`` s early, but only
    once the lift is enabled (a goal to a disabled lift is refused) — or at ``at`` anyway."""
    at = float(step['at'])
    if step['action'] != 'move':
        return now >= at
    if now < at - lead:
        return False
    return enabled or now >= at


def move_points(step: dict[str, Any]) -> tuple[list[list[float]], list[float]]:
    """(positions per point (m), time_from_start per point (s)) of a ``move`` step."""
    points = step.get('points') or [{'positions': step['positions'],
                                     'time_from_start': step.get('time_from_start', 0.0)}]
    return ([[float(v) for v in p['positions']] for p in points],
            [float(p.get('time_from_start', 0.0)) for p in points])


def start_stamp_ns(step: dict[str, Any]) -> int:
    """The header stamp (ns) of a move: its start time ``at``."""
    return int(round(float(step['at']) * 1e9))
