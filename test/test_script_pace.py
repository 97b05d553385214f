"""The orchestrator's lease on a lockstep plant (core/script.lease_ns, LockstepPacer.grant):
however late the orchestrator runs, it issues every script step after the same step as the
batch loop does, and the plant never waits for ever."""
from __future__ import annotations

import random

import numpy as np
import pytest

from segment_lift_ros.core import script as script_steps
from segment_lift_ros.core.lockstep import LockstepPacer

T = 0.01
T_NS = 10_000_000
SCRIPT = [{'at': 0.3, 'action': 'enable'}, {'at': 0.305, 'action': 'stop'},
          {'at': 1.0, 'action': 'move', 'positions': [0.1, 0.1]},
          {'at': 1.234, 'action': 'estop'}, {'at': 2.0, 'action': 'reset'}]
STEPS = 260


def batch_issue_steps(script, enabled_from: int) -> list[int]:
    """The step index after which core.batch issues each script step (now = t_k)."""
    pending, issued = list(script), []
    for k in range(STEPS):
        while pending and script_steps.due(pending[0], k * T_NS * 1e-9, k >= enabled_from):
            pending.pop(0)
            issued.append(k)
    return issued


def lockstep_issue_steps(script, enabled_from: int, chance: float, seed: int) -> tuple[list, int]:
    """The same script run by an orchestrator that gets the processor only with ``chance`` per
    loop step (and always when the plant holds for it), on a plant paced by its lease; the
    orchestrator sees ``/clock`` and takes a step as done at /clock − T. Returns the step
    after which each script step was issued and the number of holds."""
    rng = random.Random(seed)
    pacer = LockstepPacer(T, script_paced=True)
    pending, issued, holds = list(script), [], 0
    clock = 0                                   # newest /clock the orchestrator can see (ns)

    def orchestrate() -> None:
        done = clock - T_NS
        while pending and script_steps.due(pending[0], done * 1e-9, done // T_NS >= enabled_from):
            pending.pop(0)
            issued.append(done // T_NS)
        lease = script_steps.lease_ns(pending, clock)
        pacer.grant(lease if lease is not None else 2**62)

    orchestrate()                                # its first lease starts the plant
    assert pacer.may_start(True)
    while pacer.step_index < STEPS:
        pacer.command(pacer.stamp_ns, np.zeros(2))
        assert pacer.advance(lambda _stamp: True) is not None
        published = pacer.stepped()
        if published:
            clock = pacer.stamp_ns
            if rng.random() < chance:
                orchestrate()
            continue
        assert pacer.script_held                  # only the script holds this plant
        clock = pacer.stamp_ns                    # a held step's /clock goes out at once
        holds += 1
        for _ in range(1000):                     # the orchestrator acts, the lease releases
            orchestrate()
            if not pacer.held:
                break
        assert not pacer.held, f'the plant waits for ever at step {pacer.step_index}'
    return issued, holds


@pytest.mark.parametrize('enabled_from', [0, 80])
@pytest.mark.parametrize('chance', [1.0, 0.3, 0.0])
def test_a_slow_orchestrator_issues_every_step_after_the_same_step_as_the_batch_loop(
        chance, enabled_from):
    want = batch_issue_steps(SCRIPT, enabled_from)
    # enable at 30, stop at 31 (0.305 is between two steps), the move 1 s early once enabled
    # (at 31 right after the stop, or at step 80 when the lift only then is enabled)
    assert want == [30, 31, 31 if enabled_from == 0 else 80, 124, 200]
    for seed in range(5):
        got, holds = lockstep_issue_steps(SCRIPT, enabled_from, chance, seed)
        assert got == want, (seed, got)
        # one hold per issue time at most, plus one per step while a move waits for the
        # lift to be enabled within its lead
        assert holds <= 5 + (80 - 31 if enabled_from else 0) + 2


def test_the_lease_holds_the_plant_after_the_step_an_action_is_due_after():
    pacer = LockstepPacer(T, script_paced=True)
    assert not pacer.may_start(True)              # no lease yet
    lease = script_steps.lease_ns([{'at': 0.03, 'action': 'stop'}], 0)
    assert lease == 30_000_000 - 1
    assert not pacer.grant(lease) and pacer.may_start(True)
    for k in range(1, 4):                        # steps 1..3 go out: t_(k-1) < lease
        pacer.command(pacer.stamp_ns, np.zeros(2))
        pacer.advance(lambda _s: True)
        assert pacer.stepped(), k
    pacer.command(pacer.stamp_ns, np.zeros(2))
    pacer.advance(lambda _s: True)
    assert not pacer.stepped() and pacer.script_held      # step 4 waits: t_3 = 0.03 done
    assert not pacer.grant(lease - 5)                     # an older lease releases nothing
    assert pacer.grant(40_000_000) and not pacer.held     # the next lease lets step 4 go


def test_a_move_waiting_for_enable_advances_one_step_a_lease_and_nothing_pending_runs_free():
    move = [{'at': 1.0, 'action': 'move', 'positions': [0.1, 0.1]}]
    assert script_steps.lease_ns(move, 0) == 0           # its lead starts at t = 0
    assert script_steps.lease_ns(move, 500_000_000) == 500_000_000     # within the lead
    assert script_steps.lease_ns(move[:0], 500_000_000) is None
    assert script_steps.lease_ns([{'at': 5.0, 'action': 'move'}], 0) == 4 * 10**9 - 1
