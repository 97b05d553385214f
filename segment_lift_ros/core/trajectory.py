"""Jerk-limited, synchronised reference trajectories for the two lift cylinders (ruckig).

The lift manager turns a goal (or a list of waypoints) into a reference ``r(t)``, ``ṙ(t)``,
``r̈(t)`` for both cylinders. The SMC law of the paper (§4.1, eq. 23) uses the reference and
its first two derivatives, so the reference must be smooth: velocity, acceleration and jerk
are bounded per cylinder (m/s, m/s², m/s³) and the acceleration is continuous.

Each motion segment is one time-optimal ruckig profile (Berscheid & Kröger, 2021) from the
current reference state ``(r, ṙ, r̈)`` of both cylinders to the segment's target, with

* phase synchronisation (ruckig ``Synchronization.Phase``): both cylinders start and arrive
  together and, where the start state allows it, move along a straight line in (y_L, y_R), so
  the synchronisation error of the reference itself stays proportional to the goal skew;
  ruckig falls back to time synchronisation (same duration) when phase is impossible;
* an optional minimum duration (a command's ``time_from_start``): the profile is stretched,
  never compressed;
* a target velocity at intermediate waypoints (zero at the last one).

A multi-waypoint command is consecutive segments, each starting from the previous one's end
state (the community ruckig has no intermediate waypoints). The stop profile uses ruckig's
velocity interface: decelerate from the current state to zero velocity and acceleration
within the limits, then hold where it stopped.

Time is in seconds on any time base the caller chooses (the node uses seconds since its
first measurement stamp); positions in m.
"""
from __future__ import annotations

import bisect
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
import ruckig

DOFS = 2


def _pair(values, name: str) -> np.ndarray:
    array = np.broadcast_to(np.asarray(values, dtype=float), (DOFS,)).copy()
    if not np.all(np.isfinite(array)):
        raise ValueError(f'{name} must be finite, got {array.tolist()}')
    return array


class PlanningError(ValueError):
    """ruckig could not compute a profile; the reason is in the text."""


@dataclass(frozen=True)
class KinematicLimits:
    """Per-cylinder bounds: |ṙ| <= max_velocity (m/s), |r̈| <= max_acceleration (m/s²),
    |r⃛| <= max_jerk (m/s³). Arrays of shape (2,), order (left, right)."""

    max_velocity: np.ndarray
    max_acceleration: np.ndarray
    max_jerk: np.ndarray

    def __post_init__(self):
        for name in ('max_velocity', 'max_acceleration', 'max_jerk'):
            array = _pair(getattr(self, name), name)
            if np.any(array <= 0.0):
                raise ValueError(f'{name} must be > 0, got {array.tolist()}')
            object.__setattr__(self, name, array)

    @classmethod
    def uniform(cls, max_velocity: float, max_acceleration: float,
                max_jerk: float) -> 'KinematicLimits':
        """The same limits for both cylinders."""
        return cls(_pair(max_velocity, 'max_velocity'),
                   _pair(max_acceleration, 'max_acceleration'), _pair(max_jerk, 'max_jerk'))

    def with_velocity(self, max_velocity: float | Sequence[float]) -> 'KinematicLimits':
        return KinematicLimits(_pair(max_velocity, 'max_velocity'), self.max_acceleration,
                               self.max_jerk)


@dataclass(frozen=True)
class MotionState:
    """Reference state of both cylinders: position (m), velocity (m/s), acceleration (m/s²)."""

    position: np.ndarray
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(DOFS))
    acceleration: np.ndarray = field(default_factory=lambda: np.zeros(DOFS))

    def __post_init__(self):
        for name in ('position', 'velocity', 'acceleration'):
            object.__setattr__(self, name, _pair(getattr(self, name), name))

    @classmethod
    def at_rest(cls, position: Sequence[float]) -> 'MotionState':
        return cls(np.asarray(position, dtype=float))

    @property
    def is_at_rest(self) -> bool:
        return bool(np.all(self.velocity == 0.0) and np.all(self.acceleration == 0.0))


@dataclass(frozen=True)
class Waypoint:
    """Target of one segment: position (m), velocity on arrival (m/s, zero at the last one),
    and the segment's minimum duration (s, 0 = time-optimal)."""

    position: np.ndarray
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(DOFS))
    min_duration: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, 'position', _pair(self.position, 'position'))
        object.__setattr__(self, 'velocity', _pair(self.velocity, 'velocity'))
        if not np.isfinite(self.min_duration) or self.min_duration < 0.0:
            raise ValueError(f'min_duration must be finite and >= 0, got {self.min_duration}')


@dataclass(frozen=True)
class _Piece:
    """One ruckig profile starting at absolute time ``t_begin``, used for ``duration`` s
    (shorter than the profile when a later plan took over)."""

    t_begin: float
    duration: float
    profile: ruckig.Trajectory

    def sample(self, tau: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        tau = min(max(tau, 0.0), self.duration)
        pos, vel, acc = self.profile.at_time(tau)
        return np.asarray(pos, dtype=float), np.asarray(vel, dtype=float), \
            np.asarray(acc, dtype=float)

    @property
    def t_end(self) -> float:
        return self.t_begin + self.duration


class ReferenceTrajectory:
    """Piecewise reference r(t) of both cylinders on an absolute time axis (s).

    Before the first piece the reference is the first piece's start state (a plan that starts
    later waits at rest there); after the last piece it holds the final position with zero
    velocity and acceleration. Immutable: replanning builds a new object with
    :meth:`spliced`, which keeps this trajectory up to the switch time.
    """

    def __init__(self, initial: MotionState, pieces: Sequence[_Piece] = ()):
        self._initial = initial
        self._pieces: tuple[_Piece, ...] = tuple(pieces)
        self._begins = [p.t_begin for p in self._pieces]
        if self._pieces:
            last = self._pieces[-1]
            self._final_position = last.sample(last.duration)[0]
        else:
            self._final_position = initial.position.copy()

    @classmethod
    def hold(cls, position: Sequence[float], time: float = 0.0) -> 'ReferenceTrajectory':
        """Hold ``position`` (m) for ever: zero velocity and acceleration."""
        del time  # a hold is the same at every time
        return cls(MotionState.at_rest(position))

    @property
    def start_time(self) -> float:
        """Time (s) the first motion piece begins; -inf for a hold."""
        return self._pieces[0].t_begin if self._pieces else -np.inf

    @property
    def end_time(self) -> float:
        """Time (s) after which the reference is at rest at :attr:`final_position`."""
        return self._pieces[-1].t_end if self._pieces else -np.inf

    @property
    def final_position(self) -> np.ndarray:
        return self._final_position.copy()

    @property
    def is_hold(self) -> bool:
        return not self._pieces

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(position m, velocity m/s, acceleration m/s²) of both cylinders at time ``t`` (s)."""
        if not self._pieces:
            return self._initial.position.copy(), np.zeros(DOFS), np.zeros(DOFS)
        if t >= self.end_time:
            return self._final_position.copy(), np.zeros(DOFS), np.zeros(DOFS)
        index = bisect.bisect_right(self._begins, t) - 1
        if index < 0:
            return self._pieces[0].sample(0.0)
        piece = self._pieces[index]
        return piece.sample(t - piece.t_begin)

    def state_at(self, t: float) -> MotionState:
        return MotionState(*self.sample(t))

    def spliced(self, t_switch: float, other: 'ReferenceTrajectory') -> 'ReferenceTrajectory':
        """This trajectory for t < t_switch, then ``other`` (planned from
        ``self.state_at(t_switch)`` starting at ``t_switch``, so the result is continuous)."""
        kept = []
        for piece in self._pieces:
            if piece.t_begin >= t_switch:
                break
            kept.append(_Piece(piece.t_begin, min(piece.duration, t_switch - piece.t_begin),
                               piece.profile))
        if not kept:
            return other
        if other.is_hold:
            # ``other`` holds at rest from t_switch: end this trajectory there.
            return ReferenceTrajectory(self._initial, kept)
        return ReferenceTrajectory(self._initial, kept + list(other._pieces))

    def trimmed(self, t: float) -> 'ReferenceTrajectory':
        """The same reference for times >= ``t``, without the pieces that ended before it
        (keeps a long-running manager's replanned trajectory from growing)."""
        kept = [p for p in self._pieces if p.t_end > t]
        if len(kept) == len(self._pieces):
            return self
        if not kept:
            return ReferenceTrajectory.hold(self._final_position)
        return ReferenceTrajectory(MotionState(*self.sample(t)), kept)

    def position_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(min, max) position (m) per cylinder over the whole trajectory, including any
        overshoot inside a ruckig profile (conservative for truncated pieces)."""
        low = self._initial.position.copy()
        high = low.copy()
        for piece in self._pieces:
            for dof, bound in enumerate(piece.profile.position_extrema):
                low[dof] = min(low[dof], bound.min)
                high[dof] = max(high[dof], bound.max)
        return low, high

    def segment_end_times(self) -> list[float]:
        """End time (s) of every motion piece: the waypoint arrival times."""
        return [p.t_end for p in self._pieces]


class TrajectoryPlanner:
    """Plans :class:`ReferenceTrajectory` objects with ruckig under :class:`KinematicLimits`.

    ``plan`` goes through waypoints (position interface, phase-synchronised); ``plan_stop``
    decelerates to rest (velocity interface). Both start from a given reference state at a
    given time, so a replan while moving is continuous in position, velocity and acceleration.
    """

    def __init__(self, limits: KinematicLimits,
                 synchronization: ruckig.Synchronization = ruckig.Synchronization.Phase):
        self.limits = limits
        self.synchronization = synchronization
        self._otg = ruckig.Ruckig(DOFS)

    def _calculate(self, inp: ruckig.InputParameter, what: str) -> ruckig.Trajectory:
        profile = ruckig.Trajectory(DOFS)
        try:
            result = self._otg.calculate(inp, profile)
        except (ruckig.RuckigError, RuntimeError, ValueError) as err:
            raise PlanningError(f'cannot plan {what}: {err}') from err
        if result not in (ruckig.Result.Working, ruckig.Result.Finished):
            raise PlanningError(f'cannot plan {what}: ruckig returned {result}')
        if not np.isfinite(profile.duration):
            raise PlanningError(f'cannot plan {what}: non-finite duration')
        return profile

    def _input(self, start: MotionState, limits: KinematicLimits) -> ruckig.InputParameter:
        inp = ruckig.InputParameter(DOFS)
        inp.current_position = start.position.tolist()
        inp.current_velocity = start.velocity.tolist()
        inp.current_acceleration = start.acceleration.tolist()
        inp.max_velocity = limits.max_velocity.tolist()
        inp.max_acceleration = limits.max_acceleration.tolist()
        inp.max_jerk = limits.max_jerk.tolist()
        inp.synchronization = self.synchronization
        return inp

    def plan(self, start: MotionState, waypoints: Sequence[Waypoint], start_time: float,
             limits: KinematicLimits | None = None) -> ReferenceTrajectory:
        """Consecutive segments from ``start`` (at ``start_time``, s) through ``waypoints``.

        Raises PlanningError when there is no waypoint, the last one has a non-zero
        velocity, or ruckig finds no profile.
        """
        limits = limits or self.limits
        if not waypoints:
            raise PlanningError('cannot plan: no waypoint')
        if np.any(waypoints[-1].velocity != 0.0):
            raise PlanningError('cannot plan: the last waypoint must have zero velocity')
        pieces = []
        state = start
        t = float(start_time)
        for index, waypoint in enumerate(waypoints):
            inp = self._input(state, limits)
            inp.control_interface = ruckig.ControlInterface.Position
            inp.target_position = waypoint.position.tolist()
            inp.target_velocity = waypoint.velocity.tolist()
            inp.target_acceleration = [0.0] * DOFS
            if waypoint.min_duration > 0.0:
                inp.minimum_duration = float(waypoint.min_duration)
            profile = self._calculate(inp, f'segment {index}')
            pieces.append(_Piece(t, float(profile.duration), profile))
            t += float(profile.duration)
            state = MotionState(waypoint.position, waypoint.velocity)
        return ReferenceTrajectory(start, pieces)

    def plan_stop(self, start: MotionState, start_time: float,
                  limits: KinematicLimits | None = None) -> ReferenceTrajectory:
        """Decelerate from ``start`` to zero velocity and acceleration within the limits
        (ruckig velocity interface), then hold where it stopped."""
        limits = limits or self.limits
        if start.is_at_rest:
            return ReferenceTrajectory.hold(start.position)
        inp = self._input(start, limits)
        inp.control_interface = ruckig.ControlInterface.Velocity
        inp.target_velocity = [0.0] * DOFS
        inp.target_acceleration = [0.0] * DOFS
        profile = self._calculate(inp, 'stop')
        return ReferenceTrajectory(start, [_Piece(float(start_time), float(profile.duration),
                                                  profile)])
