"""Jerk-limited synchronised reference trajectories (core.trajectory), no ROS."""
from __future__ import annotations

import numpy as np
import pytest

from segment_lift_ros.core.trajectory import (KinematicLimits, MotionState, PlanningError,
                                              ReferenceTrajectory, TrajectoryPlanner, Waypoint)

V_MAX, A_MAX, J_MAX = 0.1, 0.05, 0.5      # m/s, m/s², m/s³ (the node's defaults)
LIMITS = KinematicLimits.uniform(V_MAX, A_MAX, J_MAX)
DT = 1e-3                                  # s, sampling step of the checks
REL = 1e-9                                 # relative slack for float round-off


def samples(trajectory: ReferenceTrajectory, t0: float, t1: float, dt: float = DT):
    times = np.arange(t0, t1 + dt, dt)
    pos, vel, acc = zip(*(trajectory.sample(t) for t in times))
    return times, np.array(pos), np.array(vel), np.array(acc)


def assert_within_limits(trajectory, limits: KinematicLimits, t0, t1):
    """|v| <= v_max, |a| <= a_max and |Δa| <= j_max·Δt between 1 ms samples (the mean value
    theorem: a jerk-bounded acceleration cannot change faster), per cylinder."""
    _, _, vel, acc = samples(trajectory, t0, t1)
    assert np.all(np.abs(vel) <= limits.max_velocity * (1 + REL) + 1e-12)
    assert np.all(np.abs(acc) <= limits.max_acceleration * (1 + REL) + 1e-12)
    jerk_steps = np.abs(np.diff(acc, axis=0))
    assert np.all(jerk_steps <= limits.max_jerk * DT * (1 + 1e-6) + 1e-12)


def arrival_time(times, pos, goal, tol=1e-7):
    """First sample time after which a cylinder stays within ``tol`` of its goal (m)."""
    away = np.abs(pos - goal) > tol
    last_away = np.nonzero(away)[0]
    return times[last_away[-1] + 1] if last_away.size else times[0]


def test_both_cylinders_arrive_together_and_move_in_phase():
    planner = TrajectoryPlanner(LIMITS)
    start = np.array([0.100, 0.105])
    goal = np.array([0.300, 0.302])            # unequal distances: 200 mm and 197 mm
    trajectory = planner.plan(MotionState.at_rest(start), [Waypoint(goal)], 2.0,
                              LIMITS.with_velocity(0.007))
    times, pos, vel, _ = samples(trajectory, 2.0, trajectory.end_time + 0.5)
    # Within 1e-10 m: the final jerk phase closes j·τ³/6 = 1e-10 m in τ ≈ 1 ms.
    arrivals = [arrival_time(times, pos[:, i], goal[i], tol=1e-10) for i in range(2)]
    assert abs(arrivals[0] - arrivals[1]) <= 3 * DT
    assert abs(arrivals[0] - trajectory.end_time) <= 3 * DT
    # Phase synchronisation: both cover the same fraction of their distance at every time,
    # so the reference's own skew y_L - y_R changes linearly from 5 mm to 2 mm.
    progress = (pos - start) / (goal - start)
    assert np.max(np.abs(progress[:, 0] - progress[:, 1])) < 1e-9
    # At 7 mm/s the longer (left) travel of 0.2 m takes at least d/v = 28.57 s, and the
    # leading cylinder cruises at exactly 7 mm/s.
    assert trajectory.end_time - 2.0 >= 0.2 / 0.007
    assert np.max(np.abs(vel[:, 0])) == pytest.approx(0.007, rel=1e-6)
    np.testing.assert_allclose(trajectory.sample(trajectory.end_time + 10)[0], goal, atol=1e-12)


@pytest.mark.parametrize('start_velocity, goal', [
    ((0.0, 0.0), (0.6, 0.6)),        # long move, cruises at v_max
    ((0.0, 0.0), (0.103, 0.104)),    # short move, never reaches v_max
    ((0.08, 0.07), (0.5, 0.5)),      # moving start
    ((0.08, 0.07), (0.05, 0.05)),    # moving start, goal behind: reverses
])
def test_limits_respected_when_sampled_at_1ms(start_velocity, goal):
    planner = TrajectoryPlanner(LIMITS)
    start = MotionState(np.array([0.1, 0.1]), np.array(start_velocity), np.array([0.01, 0.0]))
    trajectory = planner.plan(start, [Waypoint(goal)], 0.0)
    assert_within_limits(trajectory, LIMITS, 0.0, trajectory.end_time + 0.1)
    np.testing.assert_allclose(trajectory.sample(trajectory.end_time)[0], goal, atol=1e-9)
    # It starts exactly from the given state.
    pos, vel, acc = trajectory.sample(0.0)
    np.testing.assert_allclose(pos, start.position, atol=1e-12)
    np.testing.assert_allclose(vel, start.velocity, atol=1e-12)
    np.testing.assert_allclose(acc, start.acceleration, atol=1e-12)


def test_replanning_mid_move_is_continuous():
    planner = TrajectoryPlanner(LIMITS)
    first = planner.plan(MotionState.at_rest([0.1, 0.1]), [Waypoint([0.8, 0.8])], 0.0)
    t_switch = 1.0                     # still accelerating: a != 0 there
    state = first.state_at(t_switch)
    assert np.all(np.abs(state.acceleration) > 0.01)
    second = planner.plan(state, [Waypoint([0.12, 0.121])], t_switch)   # reverse
    trajectory = first.spliced(t_switch, second)
    eps = 1e-6
    before, after = trajectory.sample(t_switch - eps), trajectory.sample(t_switch + eps)
    np.testing.assert_allclose(before[0], after[0], atol=V_MAX * 2 * eps)
    np.testing.assert_allclose(before[1], after[1], atol=A_MAX * 2 * eps)
    np.testing.assert_allclose(before[2], after[2], atol=J_MAX * 2 * eps)
    # Across the whole spliced reference the acceleration never jumps.
    assert_within_limits(trajectory, LIMITS, 0.0, trajectory.end_time + 0.1)
    # Before the switch it is still the first plan.
    np.testing.assert_allclose(trajectory.sample(0.5)[0], first.sample(0.5)[0], atol=1e-12)
    np.testing.assert_allclose(trajectory.final_position, [0.12, 0.121], atol=1e-9)
    # Dropping what ended before a time changes nothing from that time on.
    trimmed = trajectory.trimmed(t_switch + 0.5)
    assert len(trimmed.segment_end_times()) == 1
    for t in np.arange(t_switch + 0.5, trajectory.end_time + 1.0, 0.37):
        for a, b in zip(trimmed.sample(t), trajectory.sample(t)):
            np.testing.assert_allclose(a, b, atol=1e-12)


def test_time_from_start_is_honoured_as_minimum_duration():
    planner = TrajectoryPlanner(LIMITS)
    start = MotionState.at_rest([0.1, 0.1])
    fastest = planner.plan(start, [Waypoint([0.4, 0.4])], 0.0)
    # Time-optimal rest-to-rest reaching v_max (d = 0.3 m >= v(v/a + a/j) = 0.21 m):
    # T = d/v + v/a + a/j = 3 + 2 + 0.1 = 5.1 s.
    assert fastest.end_time == pytest.approx(0.3 / V_MAX + V_MAX / A_MAX + A_MAX / J_MAX,
                                             abs=1e-6)
    slow = planner.plan(start, [Waypoint([0.4, 0.4], min_duration=60.0)], 0.0)
    assert slow.end_time == pytest.approx(60.0, abs=1e-6)
    # Stretched profile: mean speed 0.3 m / 60 s, so the peak speed stays near it.
    _, _, vel, _ = samples(slow, 0.0, 60.0, dt=0.01)
    assert np.max(vel) < 1.2 * 0.3 / 60.0
    assert_within_limits(slow, LIMITS, 0.0, 60.5)
    # A minimum shorter than the time-optimal duration does not compress the profile.
    short = planner.plan(start, [Waypoint([0.4, 0.4], min_duration=1.0)], 0.0)
    assert short.end_time == pytest.approx(fastest.end_time, abs=1e-6)


def test_multi_waypoint_command_is_consecutive_segments():
    planner = TrajectoryPlanner(LIMITS)
    waypoints = [Waypoint([0.2, 0.2], velocity=[0.01, 0.01], min_duration=10.0),
                 Waypoint([0.3, 0.3], min_duration=20.0)]
    trajectory = planner.plan(MotionState.at_rest([0.1, 0.1]), waypoints, 5.0)
    ends = trajectory.segment_end_times()
    assert ends == pytest.approx([15.0, 35.0], abs=1e-6)
    pos, vel, acc = trajectory.sample(ends[0])
    np.testing.assert_allclose(pos, [0.2, 0.2], atol=1e-9)
    np.testing.assert_allclose(vel, [0.01, 0.01], atol=1e-9)
    np.testing.assert_allclose(acc, [0.0, 0.0], atol=1e-9)
    assert_within_limits(trajectory, LIMITS, 5.0, 36.0)
    # Before its start time the plan waits at rest at the start.
    np.testing.assert_allclose(trajectory.sample(1.0)[0], [0.1, 0.1])
    np.testing.assert_allclose(trajectory.sample(1.0)[1], [0.0, 0.0])


def test_last_waypoint_must_come_to_rest():
    planner = TrajectoryPlanner(LIMITS)
    with pytest.raises(PlanningError, match='zero velocity'):
        planner.plan(MotionState.at_rest([0.1, 0.1]), [Waypoint([0.2, 0.2], [0.01, 0.0])],
                     0.0)
    with pytest.raises(PlanningError, match='no waypoint'):
        planner.plan(MotionState.at_rest([0.1, 0.1]), [], 0.0)


def test_stop_profile_decelerates_within_limits_and_holds():
    planner = TrajectoryPlanner(LIMITS)
    cruising = MotionState(np.array([0.4, 0.401]), np.array([V_MAX, V_MAX]), np.zeros(2))
    stop = planner.plan_stop(cruising, 10.0)
    # Jerk-limited deceleration from v at a = 0 to rest: T = v/a + a/j, distance v·T/2.
    duration = V_MAX / A_MAX + A_MAX / J_MAX
    assert stop.end_time - 10.0 == pytest.approx(duration, abs=1e-6)
    np.testing.assert_allclose(stop.final_position, cruising.position + V_MAX * duration / 2,
                               atol=1e-6)
    times, pos, vel, _ = samples(stop, 10.0, stop.end_time + 1.0)
    assert np.all(vel >= -1e-12)                       # never reverses
    assert np.all(np.diff(pos, axis=0) >= -1e-12)
    assert_within_limits(stop, LIMITS, 10.0, stop.end_time + 1.0)
    np.testing.assert_allclose(vel[-1], 0.0, atol=1e-12)
    # From an accelerating state, and already at rest: still within the limits.
    accelerating = MotionState(np.array([0.4, 0.4]), np.array([0.05, 0.04]),
                               np.array([0.05, 0.04]))
    stop2 = planner.plan_stop(accelerating, 0.0)
    assert_within_limits(stop2, LIMITS, 0.0, stop2.end_time + 0.1)
    assert stop2.sample(stop2.end_time + 1.0)[1].tolist() == [0.0, 0.0]
    rest = planner.plan_stop(MotionState.at_rest([0.3, 0.3]), 0.0)
    assert rest.is_hold and rest.final_position.tolist() == [0.3, 0.3]


def test_hold_is_constant_at_rest():
    hold = ReferenceTrajectory.hold([0.25, 0.251])
    for t in (-1e9, 0.0, 123.4):
        pos, vel, acc = hold.sample(t)
        assert pos.tolist() == [0.25, 0.251] and not vel.any() and not acc.any()


def test_limits_must_be_positive():
    with pytest.raises(ValueError):
        KinematicLimits.uniform(0.0, A_MAX, J_MAX)
    with pytest.raises(ValueError):
        Waypoint([0.1, float('nan')])
