"""Scenario script steps: when each is due and what a ``move`` commands (no ROS).

A script is a list of ``{at: s, action: enable|disable|move|stop|estop|reset|commission|end,
...}``
steps at absolute times (simulated time in lockstep). A ``move`` carries ``positions: [l, r]``
(and optionally ``time_from_start``) or ``points: [{positions, time_from_start}, ...]``; it
is sent ``lead`` seconds before ``at`` with its start stamped ``at``, so the motion starts at
``at`` whenever the command arrives. The orchestrator (over topics) and the batch loop (direct
calls on the supervisor) both schedule through these functions.

In lockstep the orchestrator also tells the plant how far it may run without it
(:func:`lease_ns`, docs/contract.md §6.1): the batch loop issues a step after the step of
the first stamp t_k with ``due(step, t_k)``, so the plant must not publish step k + 1 before
the orchestrator has seen t_k completed and acted.
"""
from __future__ import annotations

import math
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


def threshold(step: dict[str, Any], lead: float = LEAD) -> float:
    """The earliest time (s) ``step`` can be due: ``at``, a move ``at - lead``."""
    at = float(step['at'])
    return at - lead if step['action'] == 'move' else at


def lease_ns(pending: list[dict[str, Any]], clock_ns: int, lead: float = LEAD) -> int | None:
    """How far (ns) a lockstep plant may run without the orchestrator: it publishes step k only
    while t_(k-1) < the lease, so it holds after completing the first step t_k ≥ the lease.

    The lease lies 1 ns before the head step's :func:`threshold` (the plant then holds on the
    step of that time even when float rounding puts the threshold a little after the grid
    point; a hold on which nothing is due only costs one step), and at least at ``clock_ns``
    (the newest ``/clock``, ns): every call lets the plant take one more step, so an
    orchestrator waiting for the lift to be enabled during a move's lead still advances, one
    step a call. None when nothing is pending (the plant runs free)."""
    if not pending:
        return None
    return max(int(math.floor(threshold(pending[0], lead) * 1e9)) - 1, int(clock_ns))


def move_points(step: dict[str, Any]) -> tuple[list[list[float]], list[float]]:
    """(positions per point (m), time_from_start per point (s)) of a ``move`` step."""
    points = step.get('points') or [{'positions': step['positions'],
                                     'time_from_start': step.get('time_from_start', 0.0)}]
    return ([[float(v) for v in p['positions']] for p in points],
            [float(p.get('time_from_start', 0.0)) for p in points])


def start_stamp_ns(step: dict[str, Any]) -> int:
    """The header stamp (ns) of a move: its start time ``at``."""
    return int(round(float(step['at']) * 1e9))
