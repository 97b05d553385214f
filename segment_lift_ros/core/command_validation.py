"""Validation of a lift ``command`` and its conversion to a reference plan (pure, no ROS).

A command (trajectory_msgs/JointTrajectory on ``command``, docs/design.md §3) arrives here as
arrays: joint names, per-point positions / velocities / accelerations (m, m/s, m/s²),
``time_from_start`` (s) and the header start time (s on the planner time base, ``None`` for
stamp zero). :func:`validate_command` returns either an :class:`AcceptedCommand` holding the
complete reference trajectory to follow, or a :class:`RefusedCommand` with a human reason.
A refused command changes nothing: the caller keeps its current reference.

Rules, each refused with its own reason:

* joint names exactly {left_cylinder, right_cylinder} in any order (reordered here), no
  duplicates; at least one point;
* every point: 2 positions; velocities and accelerations empty or 2 values; all finite;
* positions within [soft_margin, stroke − soft_margin]; the two cylinders' positions of a
  point at most ``max_goal_skew`` apart;
* ``time_from_start`` non-negative and strictly increasing across points;
* implied speed |Δy|/Δt of every segment (the first one from the reference position at the
  start time) at most ``speed_limit``; Δt = 0 with a non-zero move is infinitely fast;
* velocities are a waypoint's arrival velocity: 0 at the last point, at most
  ``speed_limit`` elsewhere; accelerations must be 0 at the last point and are otherwise
  ignored (every segment ends with zero acceleration);
* start time (header stamp): more than one control period in the past → start at once; more
  than ``max_start_delay`` in the future → refused (a stamp from the wrong clock);
* the planned profile must stay within the soft stroke (an overshoot while replanning a
  moving lift is refused).

A single point with ``time_from_start`` 0 and no (or all-zero) velocities/accelerations
means "go there at ``default_speed``" (time-optimal under the default speed). Every other
command is timed: segment i lasts at least t_i − t_(i−1) (t_(−1) = 0) under ``speed_limit``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..names import JOINT_NAMES
from ..names import SIDES as SIDE_NAMES
from .trajectory import (KinematicLimits, PlanningError, ReferenceTrajectory,
                         TrajectoryPlanner, Waypoint)

# Numerical slack on geometric checks (m): well below any sensor resolution.
_EPS = 1e-9


def require_finite(config, positive: Sequence[str], non_negative: Sequence[str] = ()) -> None:
    """ValueError unless each named field of ``config`` is finite and > 0 (``positive``) or
    >= 0 (``non_negative``)."""
    for names, bound, strict in ((positive, '> 0', True), (non_negative, '>= 0', False)):
        for name in names:
            value = getattr(config, name)
            if not (math.isfinite(value) and (value > 0.0 if strict else value >= 0.0)):
                raise ValueError(f'{name} must be finite and {bound}, got {value}')


@dataclass(frozen=True)
class ValidationConfig:
    """Limits a command is checked against (SI units)."""

    stroke: float = 1.2              # m, cylinder stroke; y in [0, stroke]
    soft_margin: float = 0.002       # m, goals keep this far from both end stops
    speed_limit: float = 0.1         # m/s, fastest allowed reference speed
    default_speed: float = 0.007     # m/s, speed of a "go there" command
    max_acceleration: float = 0.05   # m/s²
    max_jerk: float = 0.5            # m/s³
    control_period: float = 0.01     # s
    max_goal_skew: float = 0.01      # m, |y_L − y_R| allowed in any commanded point
    max_start_delay: float = 3600.0  # s, a later start time is refused as a wrong clock

    def __post_init__(self):
        require_finite(self, ('stroke', 'speed_limit', 'default_speed', 'max_acceleration',
                              'max_jerk', 'control_period', 'max_start_delay'),
                       ('soft_margin', 'max_goal_skew'))
        if 2.0 * self.soft_margin >= self.stroke:
            raise ValueError(f'soft_margin {self.soft_margin} m leaves no stroke of '
                             f'{self.stroke} m')
        if self.default_speed > self.speed_limit:
            raise ValueError(f'default_speed {self.default_speed} m/s exceeds speed_limit '
                             f'{self.speed_limit} m/s')

    @property
    def low(self) -> float:
        """Lowest commandable position (m)."""
        return self.soft_margin

    @property
    def high(self) -> float:
        """Highest commandable position (m)."""
        return self.stroke - self.soft_margin

    def limits(self, max_velocity: float | None = None) -> KinematicLimits:
        """Kinematic limits with ``max_velocity`` (default ``speed_limit``)."""
        speed = self.speed_limit if max_velocity is None else max_velocity
        return KinematicLimits.uniform(speed, self.max_acceleration, self.max_jerk)


@dataclass(frozen=True)
class CommandRequest:
    """A command as arrays, in the message's own joint order (not yet reordered)."""

    joint_names: Sequence[str]
    positions: Sequence[Sequence[float]]
    velocities: Sequence[Sequence[float]]
    accelerations: Sequence[Sequence[float]]
    time_from_start: Sequence[float]    # s, one per point
    start_time: float | None = None     # s on the planner time base; None = at once


@dataclass(frozen=True)
class AcceptedCommand:
    """A valid command: ``trajectory`` is the complete reference to follow from now on (the
    current reference up to ``start_time``, then the new motion)."""

    trajectory: ReferenceTrajectory
    start_time: float                # s, when the new motion begins
    goal: np.ndarray                 # m, final position (left, right)
    waypoints: tuple[Waypoint, ...]
    default_speed: bool              # True for a "go there at the default speed" command
    accepted: bool = True
    reason: str = ''

    @property
    def end_time(self) -> float:
        return max(self.trajectory.end_time, self.start_time)

    def describe(self) -> str:
        mode = 'at the default speed' if self.default_speed else 'timed'
        return (f'to [{self.goal[0]:.4f}, {self.goal[1]:.4f}] m through '
                f'{len(self.waypoints)} point(s) {mode}, '
                f'{self.end_time - self.start_time:.2f} s from t = {self.start_time:.3f} s')


@dataclass(frozen=True)
class RefusedCommand:
    reason: str
    accepted: bool = False


def _refuse(reason: str) -> RefusedCommand:
    return RefusedCommand(reason)


def _mm(value: float) -> str:
    return f'{value * 1e3:.1f} mm'


def _point_field(values: Sequence[float], order: list[int], index: int, field: str,
                 required: bool) -> tuple[np.ndarray | None, str]:
    """The field of one point reordered to (left, right), or a refusal reason."""
    if len(values) == 0 and not required:
        return None, ''
    if len(values) != 2:
        need = '2 values' if required else 'none or 2 values'
        return None, f'point {index}: {field} must have {need}, got {len(values)}'
    try:
        array = np.asarray([float(v) for v in values], dtype=float)[order]
    except (TypeError, ValueError):
        return None, f'point {index}: {field} are not numbers: {list(values)!r}'
    if not np.all(np.isfinite(array)):
        return None, f'point {index}: {field} contain NaN or inf: {array.tolist()}'
    return array, ''


class _Refusal(Exception):
    """Internal: a rule refused the command; the text is the reason."""


def _reordered_points(request: CommandRequest) -> tuple[list, list, list, list[float]]:
    """Joint names and per-point fields checked and reordered to (left, right)."""
    names = [str(n) for n in request.joint_names]
    if len(set(names)) != len(names):
        raise _Refusal(f'duplicate joint names {names}')
    if sorted(names) != sorted(JOINT_NAMES):
        raise _Refusal(f'joint names must be exactly {list(JOINT_NAMES)} (any order), '
                       f'got {names}')
    order = [names.index(n) for n in JOINT_NAMES]
    count = len(request.positions)
    if count == 0:
        raise _Refusal('command has no points')
    if not (len(request.velocities) == len(request.accelerations)
            == len(request.time_from_start) == count):
        raise _Refusal('command arrays have inconsistent lengths')
    fields = ([], [], [])
    for i in range(count):
        for out, values, field, required in (
                (fields[0], request.positions[i], 'positions', True),
                (fields[1], request.velocities[i], 'velocities', False),
                (fields[2], request.accelerations[i], 'accelerations', False)):
            array, reason = _point_field(values, order, i, field, required)
            if reason:
                raise _Refusal(reason)
            out.append(array)
    times = [float(t) for t in request.time_from_start]
    for i, t in enumerate(times):
        if not math.isfinite(t):
            raise _Refusal(f'point {i}: time_from_start is not finite ({t})')
        if t < 0.0:
            raise _Refusal(f'point {i}: time_from_start {t:.3f} s is negative')
        if i > 0 and t <= times[i - 1]:
            raise _Refusal(f'point {i}: time_from_start {t:.3f} s is not after point {i - 1} '
                           f'({times[i - 1]:.3f} s): time going backwards or standing still')
    return (*fields, times)


def _check_geometry(positions: list, config: ValidationConfig) -> None:
    for i, pos in enumerate(positions):
        for side, value in zip(SIDE_NAMES, pos):
            if value < config.low - _EPS or value > config.high + _EPS:
                raise _Refusal(f'point {i}: {side} position {value:.4f} m outside the stroke '
                               f'[{config.low:.4f}, {config.high:.4f}] m')
        skew = abs(pos[0] - pos[1])
        if skew > config.max_goal_skew + _EPS:
            raise _Refusal(f'point {i}: cylinders {_mm(skew)} apart, more than max_goal_skew '
                           f'{_mm(config.max_goal_skew)}')


def _check_waypoint_motion(velocities: list, accelerations: list,
                           config: ValidationConfig) -> None:
    last = len(velocities) - 1
    if velocities[last] is not None and np.any(velocities[last] != 0.0):
        raise _Refusal(f'last point velocities {velocities[last].tolist()} m/s must be 0 '
                       '(the lift comes to rest at the goal)')
    if accelerations[last] is not None and np.any(accelerations[last] != 0.0):
        raise _Refusal(f'last point accelerations {accelerations[last].tolist()} m/s² must '
                       'be 0 (the lift comes to rest at the goal)')
    for i, vel in enumerate(velocities[:last]):
        if vel is not None and np.max(np.abs(vel)) > config.speed_limit + _EPS:
            raise _Refusal(f'point {i}: velocity {np.max(np.abs(vel)) * 1e3:.1f} mm/s is '
                           f'faster than the speed limit {config.speed_limit * 1e3:.1f} mm/s')


def _start_time(request: CommandRequest, now: float, config: ValidationConfig) -> float:
    if request.start_time is None:
        return now
    if not math.isfinite(request.start_time):
        raise _Refusal(f'start time {request.start_time} is not finite')
    if request.start_time - now > config.max_start_delay:
        raise _Refusal(f'start time {request.start_time - now:.1f} s in the future, more '
                       f'than max_start_delay {config.max_start_delay:.0f} s '
                       '(stamp from the wrong clock?)')
    return float(request.start_time) if request.start_time >= now - config.control_period \
        else now


def _check_implied_speed(start_position: np.ndarray, positions: list, times: list[float],
                         config: ValidationConfig) -> None:
    previous_pos, previous_t = start_position, 0.0
    for i, (pos, t) in enumerate(zip(positions, times)):
        dt = t - previous_t
        for side, distance in zip(SIDE_NAMES, np.abs(pos - previous_pos)):
            if distance <= _EPS:
                continue
            speed = math.inf if dt <= 0.0 else distance / dt
            if speed > config.speed_limit + _EPS:
                shown = 'infinite' if math.isinf(speed) else f'{speed * 1e3:.1f} mm/s'
                raise _Refusal(f'point {i}: {side} cylinder {_mm(distance)} in {dt:.3f} s '
                               f'= {shown}, faster than the speed limit '
                               f'{config.speed_limit * 1e3:.1f} mm/s')
        previous_pos, previous_t = pos, t


def _check_overshoot(motion: ReferenceTrajectory, start_position: np.ndarray,
                     config: ValidationConfig) -> None:
    low, high = motion.position_bounds()
    allowed_low = np.minimum(config.low, start_position) - _EPS
    allowed_high = np.maximum(config.high, start_position) + _EPS
    for dof, side in enumerate(SIDE_NAMES):
        if low[dof] < allowed_low[dof] or high[dof] > allowed_high[dof]:
            raise _Refusal(f'{side} reference would overshoot to '
                           f'[{low[dof]:.4f}, {high[dof]:.4f}] m, outside the stroke '
                           f'[{config.low:.4f}, {config.high:.4f}] m (moving too fast to '
                           'replan there: stop first)')


def validate_command(request: CommandRequest, current: ReferenceTrajectory, now: float,
                     config: ValidationConfig,
                     planner: TrajectoryPlanner | None = None) -> AcceptedCommand | RefusedCommand:
    """Check ``request`` and plan it from the ``current`` reference.

    ``now`` is the time (s, planner time base) of the latest measurement: a command starting
    at once starts there, from ``current.state_at(now)``, so the reference stays continuous.
    """
    try:
        positions, velocities, accelerations, times = _reordered_points(request)
        _check_geometry(positions, config)
        _check_waypoint_motion(velocities, accelerations, config)
        start = _start_time(request, now, config)
        start_state = current.state_at(start)
        default_speed = (len(positions) == 1 and times[0] == 0.0
                         and (velocities[0] is None or not np.any(velocities[0]))
                         and (accelerations[0] is None or not np.any(accelerations[0])))
        if default_speed:
            waypoints = (Waypoint(positions[0]),)
            limits = config.limits(config.default_speed)
        else:
            _check_implied_speed(start_state.position, positions, times, config)
            waypoints = tuple(
                Waypoint(pos, np.zeros(2) if vel is None else vel,
                         t - (times[i - 1] if i else 0.0))
                for i, (pos, vel, t) in enumerate(zip(positions, velocities, times)))
            limits = config.limits(config.speed_limit)
        try:
            motion = (planner or TrajectoryPlanner(limits)).plan(start_state, waypoints, start,
                                                                 limits)
        except PlanningError as err:
            raise _Refusal(str(err)) from None
        _check_overshoot(motion, start_state.position, config)
    except _Refusal as refusal:
        return _refuse(str(refusal))
    return AcceptedCommand(current.spliced(start, motion), start, positions[-1].copy(),
                           waypoints, bool(default_speed))
