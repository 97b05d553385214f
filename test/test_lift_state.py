"""The lift manager's state machine (core.lift_state), no ROS."""
from __future__ import annotations

import pytest

from segment_lift_ros.core.lift_state import LiftState, LiftStateMachine

S = LiftState


def machine_in(state: LiftState) -> LiftStateMachine:
    """A machine driven to ``state`` through allowed transitions only."""
    machine = LiftStateMachine()
    if state is S.IDLE:
        return machine
    if state is S.ESTOP:
        assert machine.estop().accepted
        return machine
    if state is S.FAULT:
        assert machine.fault('sync error 12 mm').accepted
        return machine
    assert machine.enable(has_measurement=True).state is S.HOLDING
    if state is S.MOVING:
        assert machine.start_motion().state is S.MOVING
    return machine


def test_starts_idle_without_fault():
    machine = LiftStateMachine()
    assert machine.state is S.IDLE and machine.fault_reason == '' and not machine.enabled


def test_enable_needs_a_measurement():
    machine = LiftStateMachine()
    refused = machine.enable(has_measurement=False)
    assert not refused.accepted and 'no filtered measurement' in refused.message
    assert machine.state is S.IDLE
    accepted = machine.enable(has_measurement=True)
    assert accepted.accepted and accepted.changed and machine.state is S.HOLDING


def test_command_cycle_idle_holding_moving_holding_idle():
    machine = LiftStateMachine()
    machine.enable(True)
    assert machine.start_motion().state is S.MOVING
    assert machine.start_motion().state is S.MOVING          # replan while moving
    assert machine.motion_done().state is S.HOLDING
    assert machine.disable().state is S.IDLE


@pytest.mark.parametrize('state, accepted, expected, words', [
    (S.IDLE, True, S.HOLDING, 'enabled'),
    (S.HOLDING, True, S.HOLDING, 'already enabled'),
    (S.MOVING, True, S.MOVING, 'already enabled'),
    (S.FAULT, False, S.FAULT, 'in FAULT: reset first'),
    (S.ESTOP, False, S.ESTOP, 'in ESTOP: reset first'),
])
def test_enable_true_from_each_state(state, accepted, expected, words):
    machine = machine_in(state)
    transition = machine.enable(has_measurement=True)
    assert transition.accepted is accepted and machine.state is expected
    assert words in transition.message


@pytest.mark.parametrize('state, accepted, expected, words', [
    (S.IDLE, True, S.IDLE, 'not enabled'),
    (S.HOLDING, True, S.IDLE, 'disabled'),
    (S.MOVING, False, S.MOVING, 'moving: call stop first'),
    (S.FAULT, True, S.FAULT, 'not enabled'),
    (S.ESTOP, True, S.ESTOP, 'not enabled'),
])
def test_enable_false_from_each_state(state, accepted, expected, words):
    machine = machine_in(state)
    transition = machine.disable()
    assert transition.accepted is accepted and machine.state is expected
    assert words in transition.message


@pytest.mark.parametrize('state, reason', [
    (S.IDLE, 'not enabled'), (S.HOLDING, ''), (S.MOVING, ''),
    (S.FAULT, 'in FAULT: reset first (sync error 12 mm)'), (S.ESTOP, 'in ESTOP: reset first'),
])
def test_commands_only_while_enabled(state, reason):
    machine = machine_in(state)
    assert machine.check_command().startswith(reason)
    transition = machine.start_motion()
    assert transition.accepted is (reason == '')
    assert machine.state is (S.MOVING if reason == '' else state)


def test_stop_is_accepted_everywhere_but_only_means_something_while_moving():
    for state in S:
        machine = machine_in(state)
        transition = machine.stop()
        assert transition.accepted and not transition.changed
        assert transition.message == ('stopping' if state is S.MOVING else 'not moving')


@pytest.mark.parametrize('state', list(S))
def test_estop_from_any_state_is_latched_until_reset(state):
    machine = machine_in(state)
    assert machine.estop().state is S.ESTOP
    assert not machine.enable(True).accepted
    assert machine.check_command() == 'in ESTOP: reset first'
    assert not machine.fault('tracking').accepted          # ESTOP is stronger than FAULT
    assert machine.state is S.ESTOP
    assert machine.estop().message == 'already in ESTOP'
    reset = machine.reset()
    assert reset.accepted and reset.state is S.IDLE


def test_fault_keeps_the_first_reason_until_reset():
    machine = machine_in(S.MOVING)
    assert machine.fault('left tracking error 31 mm').state is S.FAULT
    assert not machine.fault('cylinders 11 mm apart').accepted
    assert machine.fault_reason == 'left tracking error 31 mm'
    assert machine.reset().state is S.IDLE and machine.fault_reason == ''


def test_fault_from_idle_and_reset_when_nothing_to_reset():
    machine = LiftStateMachine()
    assert machine.reset().message == 'nothing to reset'
    assert machine.fault('position -0.01 m').state is S.FAULT
    assert machine.reset().state is S.IDLE


def test_motion_done_only_from_moving():
    machine = machine_in(S.HOLDING)
    transition = machine.motion_done()
    assert not transition.accepted and machine.state is S.HOLDING
