"""Building the loop's messages without the generated constructors' per-field overhead.

A rosidl-generated Python message stores each field in a slot named ``_<field>`` (plus
``_check_fields``); its ``__init__`` takes keyword arguments, imports the nested types, builds
a default for every field (a ``Header`` for a header that is then replaced, a ``Time``
inside it) and goes through one property setter per field. For a ``JointState`` that costs
about 6.5 µs on the 2-core machines here, and a composed lockstep step builds about ten
messages (``contract.make_joint_state`` took 11 µs a message in all). The builders here fill
the slots directly with what the setters store when field checks are off (``array.array('d')``
for a float64 sequence, ``int`` / ``str`` / a list as given): 1.9 µs for a loop JointState
against 10.8 µs through the generated constructor and setters, and the message
is the same (``==``, the same serialized bytes; tested).

They are used only where the slots are exactly the fields the builder knows and checks are
off: with ``ROS_PYTHON_CHECK_FIELDS=1`` (rosidl's type checks on every assignment), or with
message classes whose slots differ from these, every builder falls back to the generated
constructor, so a mistyped value still raises there.

Values must already be of the field's type: ``int`` seconds and nanoseconds, ``str`` names,
sequences of numbers for float64 sequences (``array.array('d', ...)`` converts them, as the
setter does; a non-number raises TypeError; an ``array.array('d')`` is kept as it is, as the
setter keeps it).
"""
from __future__ import annotations

import array
import os
from typing import Sequence

from builtin_interfaces.msg import Duration, Time
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Header
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

_NS_PER_S = 1_000_000_000


def _slots_are_fields(cls) -> bool:
    """Whether ``cls`` keeps exactly one ``_<field>`` slot per field, plus ``_check_fields``."""
    fields = {'_' + name for name in cls.get_fields_and_field_types()}
    return set(cls.__slots__) == fields | {'_check_fields'}


FAST = (os.environ.get('ROS_PYTHON_CHECK_FIELDS', '') != '1'
        and all(_slots_are_fields(cls) for cls in (Time, Duration, Header, JointState, Clock,
                                                   JointTrajectory, JointTrajectoryPoint)))


def _doubles(values: Sequence[float] | None, optional: bool = True) -> array.array:
    if values is None:
        if not optional:
            raise TypeError('a required float64 sequence is None')
        return array.array('d')
    if type(values) is array.array and values.typecode == 'd':
        return values                   # kept as it is, as the generated setter keeps it
    tolist = getattr(values, 'tolist', None)          # a numpy array: its floats at once
    return array.array('d', tolist() if tolist is not None else values)


def stamp(ns: int) -> Time:
    """``builtin_interfaces/Time`` of ``ns`` nanoseconds (sec = ns // 1e9, nanosec = the rest)."""
    ns = int(ns)
    if not FAST:
        return Time(sec=ns // _NS_PER_S, nanosec=ns % _NS_PER_S)
    msg = Time.__new__(Time)
    msg._check_fields = False
    msg._sec = ns // _NS_PER_S
    msg._nanosec = ns % _NS_PER_S
    return msg


def header(ns: int, frame_id: str = '') -> Header:
    """``std_msgs/Header`` stamped ``ns``."""
    if not FAST:
        return Header(stamp=stamp(ns), frame_id=frame_id)
    msg = Header.__new__(Header)
    msg._check_fields = False
    msg._stamp = stamp(ns)
    msg._frame_id = frame_id
    return msg


def clock(ns: int) -> Clock:
    """``rosgraph_msgs/Clock`` at ``ns``."""
    if not FAST:
        return Clock(clock=stamp(ns))
    msg = Clock.__new__(Clock)
    msg._check_fields = False
    msg._clock = stamp(ns)
    return msg


def joint_state(ns: int, names: Sequence[str], position: Sequence[float] | None = None,
                velocity: Sequence[float] | None = None,
                effort: Sequence[float] | None = None) -> JointState:
    """``sensor_msgs/JointState`` stamped ``ns``; an absent field stays empty."""
    if not FAST:
        return JointState(header=header(ns), name=list(names), position=_doubles(position),
                          velocity=_doubles(velocity), effort=_doubles(effort))
    msg = JointState.__new__(JointState)
    msg._check_fields = False
    msg._header = header(ns)
    msg._name = list(names)
    msg._position = _doubles(position)
    msg._velocity = _doubles(velocity)
    msg._effort = _doubles(effort)
    return msg


def _duration_zero() -> Duration:
    if not FAST:
        return Duration()
    msg = Duration.__new__(Duration)
    msg._check_fields = False
    msg._sec = 0
    msg._nanosec = 0
    return msg


def trajectory_point(positions: Sequence[float], velocities: Sequence[float],
                     accelerations: Sequence[float],
                     effort: Sequence[float] | None = None) -> JointTrajectoryPoint:
    """``trajectory_msgs/JointTrajectoryPoint`` with ``time_from_start`` zero (positions,
    velocities and accelerations required: None raises TypeError)."""
    if not FAST:
        return JointTrajectoryPoint(positions=_doubles(positions, False),
                                    velocities=_doubles(velocities, False),
                                    accelerations=_doubles(accelerations, False),
                                    effort=_doubles(effort))
    msg = JointTrajectoryPoint.__new__(JointTrajectoryPoint)
    msg._check_fields = False
    msg._positions = _doubles(positions, False)
    msg._velocities = _doubles(velocities, False)
    msg._accelerations = _doubles(accelerations, False)
    msg._effort = _doubles(effort)
    msg._time_from_start = _duration_zero()
    return msg


def joint_trajectory(ns: int, joint_names: Sequence[str],
                     points: Sequence[JointTrajectoryPoint] = ()) -> JointTrajectory:
    """``trajectory_msgs/JointTrajectory`` stamped ``ns``."""
    if not FAST:
        return JointTrajectory(header=header(ns), joint_names=list(joint_names),
                               points=list(points))
    msg = JointTrajectory.__new__(JointTrajectory)
    msg._check_fields = False
    msg._header = header(ns)
    msg._joint_names = list(joint_names)
    msg._points = list(points)
    return msg
