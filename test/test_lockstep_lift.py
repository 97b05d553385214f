"""The plant node's logic without ROS (core/lockstep.py): mode, live parameters, commands
through the guard, the lockstep step, the start service and the real-time status."""
from __future__ import annotations

import numpy as np
import pytest

from segment_lift_ros.core.lockstep import (PLANT_PARAMETERS, LockstepPacer, RealtimePacer,
                                            SimulatedLift, plant_mode)
from segment_lift_ros.names import JOINT_NAMES

T_NS = 10_000_000


def _values(**changes) -> dict:
    return dict({p.name: p.default for p in PLANT_PARAMETERS}, **changes)


def test_plant_mode_refuses_an_unknown_mode():
    assert plant_mode(_values(mode='realtime')) == 'realtime'
    with pytest.raises(ValueError, match="mode must be lockstep or realtime, got 'fast'"):
        plant_mode(_values(mode='fast'))


def test_live_parameters_reach_the_guard_the_disturbances_and_only_a_lockstep_pacer():
    lift = SimulatedLift(_values())
    pacer = LockstepPacer(0.01, end_time=0.01)
    pacer.finished = True
    lift.apply_live({'command_timeout': 0.7, 'end_time': 5.0, 'pace_lag': 3}, pacer)
    assert lift.guard.command_timeout == 0.7
    assert (pacer.end_time, pacer.pace_lag, pacer.finished) == (5.0, 3, False)
    lift.apply_live({'pace_lag': 9}, None)                        # real time: no pacer
    assert pacer.pace_lag == 3
    name = next(n for n in _values() if n.startswith('disturbance.')
                and isinstance(_values()[n], float))
    field = name.split('.', 1)[1]
    before = getattr(lift.plant.disturbances, field)
    lift.apply_live({name: before + 1.0}, pacer)
    assert getattr(lift.plant.disturbances, field) == before + 1.0


def test_a_command_is_refused_with_a_reason_and_held_only_in_real_time():
    lift = SimulatedLift(_values(command_timeout=0.5, require_authority=False))
    current, reason = lift.command(['a', 'b'], [0.1, 0.1], 0, None)
    assert current is None and reason
    lift.guard.sent(0, 10.0)
    current, reason = lift.command(list(JOINT_NAMES), [0.01, 0.02], 0, 10.1)
    assert np.allclose(current, [0.01, 0.02]) and not reason
    assert np.allclose(lift.guard.current(10.2), [0.01, 0.02])   # held from the command


def test_step_lift_integrates_on_the_command_and_says_when_the_run_ends():
    lift = SimulatedLift(_values(require_authority=False))
    pacer = LockstepPacer(0.01, end_time=0.01)
    assert pacer.may_start(True)
    start = lift.plant.state.position.copy()
    assert pacer.step_lift(lift) == (False, False)               # no command yet
    pacer.command(0, np.full(2, 0.05))
    assert pacer.step_lift(lift) == (True, False) and pacer.stamp_ns == T_NS
    assert not np.array_equal(lift.plant.state.position, start)
    pacer.command(T_NS, np.zeros(2))
    assert pacer.step_lift(lift) == (False, True)                # end_time reached here
    assert pacer.step_lift(lift) == (False, False)               # said once


def test_release_and_the_realtime_status():
    pacer = LockstepPacer(0.01, start_paused=True)
    assert pacer.release() == 'simulation released' and pacer.released
    assert pacer.release() == 'already running'
    clock = [0]
    rt = RealtimePacer(T_NS, lambda: clock[0])
    rt.start()
    clock[0] = T_NS
    rt.tick()
    assert rt.status()[:2] == (0, '0 late steps, 0 missed periods')
    clock[0] = 3 * T_NS + T_NS // 2                            # 2 slots late, half a period
    rt.tick()
    level, message, values = rt.status()
    assert (level, message) == (1, '1 late steps, 1 missed periods')
    assert values['missed_periods'] == '1'


def test_the_start_condition_awaits_the_recorder_on_both_plant_outputs_and_a_commander():
    matched = LockstepPacer.matched
    assert matched(1, 0, 1, 1) and not matched(1, 0, 0, 1)      # no valve command publisher
    assert not matched(1, 1, 1, 2) and not matched(2, 0, 1, 2)  # the recorder not on both
    assert matched(2, 1, 1, 2)
