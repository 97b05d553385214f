"""Command validation and planning (core.command_validation), no ROS."""
from __future__ import annotations

import math

import numpy as np
import pytest

from segment_lift_ros.core.command_validation import (CommandRequest, ValidationConfig,
                                                      validate_command)
from segment_lift_ros.core.trajectory import (MotionState, ReferenceTrajectory,
                                              TrajectoryPlanner, Waypoint)

CONFIG = ValidationConfig()          # stroke 1.2 m, margin 2 mm, 0.1 m/s, default 7 mm/s
NAMES = ['left_cylinder', 'right_cylinder']
HOLD = [0.2, 0.2]
NOW = 10.0                           # s, time of the latest measurement


def request(positions, times=None, velocities=None, accelerations=None, names=NAMES,
            start_time=None) -> CommandRequest:
    count = len(positions)
    return CommandRequest(
        joint_names=names, positions=positions,
        velocities=velocities if velocities is not None else [[] for _ in range(count)],
        accelerations=accelerations if accelerations is not None else [[]] * count,
        time_from_start=times if times is not None else [0.0] * count,
        start_time=start_time)


def validate(req, current=None, now=NOW):
    return validate_command(req, current or ReferenceTrajectory.hold(HOLD), now, CONFIG)


def test_single_point_goes_at_the_default_speed():
    result = validate(request([[0.3, 0.301]]))
    assert result.accepted, result.reason
    assert result.default_speed
    np.testing.assert_allclose(result.goal, [0.3, 0.301])
    assert result.start_time == NOW
    # 0.101 m at 7 mm/s: at least d/v = 14.4 s, and never faster than 7 mm/s.
    duration = result.end_time - NOW
    assert 0.101 / 0.007 <= duration < 0.101 / 0.007 + 1.0
    peak = max(np.max(np.abs(result.trajectory.sample(t)[1]))
               for t in np.arange(NOW, result.end_time, 0.01))
    assert peak == pytest.approx(0.007, rel=1e-6)
    np.testing.assert_allclose(result.trajectory.sample(result.end_time)[0], [0.3, 0.301])


def test_zero_velocities_still_mean_default_speed():
    result = validate(request([[0.3, 0.3]], velocities=[[0.0, 0.0]],
                              accelerations=[[0.0, 0.0]]))
    assert result.accepted and result.default_speed


def test_joint_order_is_reordered():
    result = validate(request([[0.31, 0.30]], names=['right_cylinder', 'left_cylinder']))
    assert result.accepted, result.reason
    np.testing.assert_allclose(result.goal, [0.30, 0.31])


def test_timed_points_are_minimum_segment_durations():
    result = validate(request([[0.25, 0.25], [0.3, 0.3]], times=[10.0, 30.0]))
    assert result.accepted, result.reason
    assert not result.default_speed
    ends = result.trajectory.segment_end_times()
    assert ends == pytest.approx([NOW + 10.0, NOW + 30.0], abs=1e-6)


def test_future_start_waits_and_past_start_begins_at_once():
    future = validate(request([[0.25, 0.25]], times=[5.0], start_time=NOW + 2.0))
    assert future.accepted and future.start_time == NOW + 2.0
    np.testing.assert_allclose(future.trajectory.sample(NOW + 1.9)[0], HOLD)
    assert future.end_time == pytest.approx(NOW + 7.0, abs=1e-6)
    late = validate(request([[0.25, 0.25]], times=[5.0], start_time=NOW - 1.0))
    assert late.accepted and late.start_time == NOW
    within_a_period = validate(request([[0.25, 0.25]], times=[5.0],
                                       start_time=NOW - 0.5 * CONFIG.control_period))
    assert within_a_period.start_time == pytest.approx(NOW - 0.005)


def test_replan_while_moving_starts_from_the_current_reference_state():
    planner = TrajectoryPlanner(CONFIG.limits())
    moving = planner.plan(MotionState.at_rest(HOLD), [Waypoint([0.6, 0.6])], 0.0)
    state = moving.state_at(NOW - 8.0)
    result = validate(request([[0.5, 0.5]]), current=moving, now=NOW - 8.0)
    assert result.accepted, result.reason
    after = result.trajectory.sample(NOW - 8.0)
    np.testing.assert_allclose(after[0], state.position, atol=1e-12)
    np.testing.assert_allclose(after[1], state.velocity, atol=1e-12)
    np.testing.assert_allclose(after[2], state.acceleration, atol=1e-12)


BAD_COMMANDS = [
    ('wrong joint name', request([[0.3, 0.3]], names=['left_cylinder', 'middle']),
     'joint names must be exactly'),
    ('duplicate joints', request([[0.3, 0.3]], names=['left_cylinder', 'left_cylinder']),
     'duplicate joint names'),
    ('three joints', request([[0.3, 0.3]], names=NAMES + ['third']),
     'joint names must be exactly'),
    ('no points', request([]), 'no points'),
    ('one position', request([[0.3]]), 'positions must have 2 values'),
    ('three positions', request([[0.3, 0.3, 0.3]]), 'positions must have 2 values'),
    ('NaN position', request([[math.nan, 0.3]]), 'NaN or inf'),
    ('inf position', request([[0.3, math.inf]]), 'NaN or inf'),
    ('one velocity', request([[0.3, 0.3]], velocities=[[0.0]]),
     'velocities must have none or 2 values'),
    ('NaN acceleration', request([[0.3, 0.3]], accelerations=[[0.0, math.nan]]),
     'NaN or inf'),
    ('below the soft stroke', request([[0.001, 0.001]]), 'outside the stroke'),
    ('above the stroke', request([[1.199, 1.199]]), 'outside the stroke'),
    ('negative time', request([[0.3, 0.3]], times=[-1.0]), 'negative'),
    ('time standing still', request([[0.25, 0.25], [0.3, 0.3]], times=[10.0, 10.0]),
     'time going backwards'),
    ('time going backwards', request([[0.25, 0.25], [0.3, 0.3]], times=[10.0, 5.0]),
     'time going backwards'),
    ('non-finite time', request([[0.3, 0.3]], times=[math.inf]), 'not finite'),
    ('too fast', request([[0.5, 0.5]], times=[2.0]),              # 0.3 m in 2 s
     'faster than the speed limit'),
    ('too fast in the second segment', request([[0.21, 0.21], [0.6, 0.6]], times=[1.0, 2.0]),
     'faster than the speed limit'),
    ('multi-point jump at t = 0', request([[0.3, 0.3], [0.4, 0.4]], times=[0.0, 10.0]),
     'infinite, faster than the speed limit'),
    ('goal skew', request([[0.3, 0.315]]), 'max_goal_skew'),
    ('last velocity not zero', request([[0.3, 0.3]], times=[10.0], velocities=[[0.01, 0.01]]),
     'must be 0'),
    ('last acceleration not zero', request([[0.3, 0.3]], times=[10.0],
                                           accelerations=[[0.01, 0.0]]), 'must be 0'),
    ('waypoint velocity too fast',
     request([[0.25, 0.25], [0.3, 0.3]], times=[10.0, 20.0], velocities=[[0.2, 0.2], []]),
     'faster than the speed limit'),
    ('start from the wrong clock', request([[0.3, 0.3]], start_time=NOW + 1.7e9),
     'wrong clock'),
]


@pytest.mark.parametrize('case, req, reason', BAD_COMMANDS, ids=[c[0] for c in BAD_COMMANDS])
def test_bad_command_is_refused_with_a_reason(case, req, reason):
    result = validate(req)
    assert not result.accepted, case
    assert reason in result.reason, result.reason


def test_speed_exactly_at_the_limit_is_accepted():
    result = validate(request([[0.3, 0.3]], times=[1.0]))   # 0.1 m in 1 s = 0.1 m/s
    assert result.accepted, result.reason


def test_replan_that_would_overshoot_the_stroke_is_refused():
    planner = TrajectoryPlanner(CONFIG.limits())
    # Cruising up at 0.1 m/s 5 mm below the soft top: braking needs 0.105 m.
    state = MotionState(np.array([1.193, 1.193]), np.array([0.1, 0.1]), np.zeros(2))
    moving = planner.plan(state, [Waypoint([1.198, 1.198])], NOW)
    result = validate(request([[1.0, 1.0]]), current=moving, now=NOW)
    assert not result.accepted
    assert 'overshoot' in result.reason


def test_start_outside_the_soft_stroke_may_move_back_inside():
    # Enabled at 1 mm (inside the 2 mm margin): a command upwards must not be refused for
    # the start position itself.
    result = validate(request([[0.05, 0.05]]), current=ReferenceTrajectory.hold([0.001, 0.001]))
    assert result.accepted, result.reason


def test_config_rejects_inconsistent_limits():
    with pytest.raises(ValueError, match='default_speed'):
        ValidationConfig(default_speed=0.2, speed_limit=0.1)
    with pytest.raises(ValueError, match='soft_margin'):
        ValidationConfig(stroke=0.1, soft_margin=0.05)
