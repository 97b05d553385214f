"""The actuator path refuses, never clips, and follows the lift manager's motion authority."""
from __future__ import annotations

import math

import numpy as np
import pytest

from segment_lift_ros.core.stages.actuator import ActuatorGuard

NAMES = ['left_cylinder', 'right_cylinder']


def _guard(**kw) -> ActuatorGuard:
    guard = ActuatorGuard(rated=0.04, command_timeout=0.1, **kw)
    guard.sent(100, 0.0)
    return guard


@pytest.mark.parametrize('names, effort, reason', [
    (NAMES + ['extra'], [0.01, 0.01, 0.0], 'joints'),
    (['left_cylinder'], [0.01], 'joints'),
    (['left_cylinder', 'left_cylinder'], [0.01, 0.01], 'joints'),
    (NAMES, [math.nan, 0.0], 'non-finite'),
    (NAMES, [0.1, 0.0], 'range'),            # 100 mA: refused, not clipped to 40 mA
    (NAMES, [1e9, 0.0], 'range'),
])
def test_malformed_or_out_of_range_commands_are_refused_with_their_reason(names, effort, reason):
    guard = _guard()
    current, why = guard.check_command(names, effort, 100)
    assert current is None and why.startswith(reason)
    assert guard.refused == {reason: 1}


def test_a_command_must_answer_a_recent_measurement_and_be_newer_than_the_last():
    guard = _guard()
    assert guard.check_command(NAMES, [0.01, 0.0], 0)[1].startswith('stamp')   # zero stamp
    assert guard.check_command(NAMES, [0.01, 0.0], 100, now=0.5)[1].startswith('late')
    current, why = guard.check_command(list(reversed(NAMES)), [0.02, 0.01], 100, now=0.05)
    assert why == '' and current.tolist() == [0.01, 0.02]                  # reordered
    guard.accept(100, current, 0.05)
    assert guard.check_command(NAMES, [0.01, 0.0], 100, now=0.06)[1].startswith('stale')


def test_no_current_without_motion_authority_and_a_revocation_acts_at_once():
    guard = _guard()
    current, _ = guard.check_command(NAMES, [0.02, 0.02], 100, now=0.01)
    guard.accept(100, current, 0.01)
    assert np.all(guard.current(0.02) == 0.0)              # no reference with points yet
    guard.reference(100, True, 0.01)
    assert guard.current(0.02).tolist() == [0.02, 0.02]
    guard.reference(100, False, 0.03)                      # estop/FAULT: revoked at once
    assert np.all(guard.current(0.031) == 0.0)
    assert guard.authorised(100) is False


def test_the_held_command_and_the_authority_expire_after_the_command_timeout():
    guard = _guard()
    guard.reference(100, True, 0.0)
    current, _ = guard.check_command(NAMES, [0.02, 0.02], 100, now=0.0)
    guard.accept(100, current, 0.0)
    assert guard.current(0.09).tolist() == [0.02, 0.02]
    assert np.all(guard.current(0.11) == 0.0)              # synchroniser or lift manager dead


def test_a_reference_answering_no_measurement_sent_neither_grants_nor_revokes():
    guard = _guard()
    guard.reference(100, True, 0.0)
    current, _ = guard.check_command(NAMES, [0.02, 0.02], 100, now=0.0)
    guard.accept(100, current, 0.0)
    assert guard.reference(10**18, False, 0.01).startswith('reference stamp')  # forged
    assert guard.current(0.02).tolist() == [0.02, 0.02]
    assert guard.refused == {'reference stamp': 1}
    guard.sent(110, 0.02)
    guard.reference(110, False, 0.02)                     # a real one still revokes at once
    assert np.all(guard.current(0.021) == 0.0)


def test_lockstep_authority_is_per_stamp_and_unknown_until_the_reference_comes():
    guard = _guard()
    assert guard.authorised(100) is None
    guard.reference(100, False, 0.0)
    assert guard.authorised(100) is False
    assert ActuatorGuard(require_authority=False).authorised(5) is True
