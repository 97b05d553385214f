"""The topic and service contract (docs/contract.md): rclpy QoS and message <-> numpy helpers.

Names and QoS choices live in the ROS-free ``names`` module; message layouts live here.
Every node and tool converts messages here, at the edge, so the core only ever sees numpy arrays in SI
units with joint order (left, right).

Contract details beyond the base contract (docs/contract.md):

* ``reference`` with **no points** means "no motion authority": controllers output zero
  current and reset their integrators, the synchroniser sends zero valve current. The lift
  manager publishes it in IDLE, FAULT and ESTOP.
* In lockstep simulation every loop message carries the stamp of the measurement it derives
  from, compared as integer nanoseconds; the plant integrates step k only when it has the
  ``valve_command`` stamped with step k's time.
* A ``command`` whose header stamp is non-zero starts at that (sim or wall) time, as in
  ``trajectory_msgs``; stamp zero starts at once.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from builtin_interfaces.msg import Duration, Time
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension
from trajectory_msgs.msg import JointTrajectory

from .names import (CLOCK, COMMAND, DEFAULT_NAMESPACE, FILTER_STATUS,  # noqa: F401
                    FILTERED_DISPLACEMENT, IDENTIFICATION_STATUS, IN_POSITION, JOINT_NAMES,
                    MAX_COMMAND_BYTES, MAX_JOINTS, MAX_LOOP_MESSAGE_BYTES,
                    MODEL_FIELDS, PLANT_DISPLACEMENT, PLANT_PRESSURES, PLANT_TRUE_DISPLACEMENT,
                    PRESSURE_JOINTS, RECORDER_PROGRESS, REFERENCE, SIDES, SRV_ENABLE,
                    SRV_COMMISSION, SRV_ESTOP, SRV_PLANT_START, SRV_RESET, SRV_STOP, STATE, STATUS,
                    SYNCHRONISER_STATUS, VALVE_COMMAND, QosSpec, effort_topic, model_topic,
                    side_index)
from . import fast_messages, names


def qos_profile(spec: QosSpec) -> QoSProfile:
    """The rclpy QoS profile of a :class:`names.QosSpec`."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=spec.depth,
                      reliability=(ReliabilityPolicy.RELIABLE if spec.reliable
                                   else ReliabilityPolicy.BEST_EFFORT),
                      durability=(DurabilityPolicy.TRANSIENT_LOCAL if spec.transient_local
                                  else DurabilityPolicy.VOLATILE))


LOOP_QOS = qos_profile(names.LOOP_QOS)
LATCHED_QOS = qos_profile(names.LATCHED_QOS)
CLOCK_QOS = qos_profile(names.CLOCK_QOS)


class ContractError(ValueError):
    """A message does not follow the topic contract; the reason is in the text."""


def check_side(side: str) -> str:
    """``side`` if it is 'left' or 'right', else ContractError."""
    try:
        return names.check_side(side)
    except ValueError as err:
        raise ContractError(str(err)) from None


# --- time -----------------------------------------------------------------------------

def stamp_to_ns(stamp: Time) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_stamp(ns: int) -> Time:
    return fast_messages.stamp(ns)


def sec_to_ns(seconds: float) -> int:
    return int(round(seconds * 1e9))


def duration_to_sec(duration: Duration) -> float:
    return int(duration.sec) + int(duration.nanosec) * 1e-9


def sec_to_duration(seconds: float) -> Duration:
    ns = sec_to_ns(seconds)
    return Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


# --- JointState -----------------------------------------------------------------------

def make_joint_state(stamp_ns: int, position: Sequence[float] | None = None,
                     velocity: Sequence[float] | None = None,
                     effort: Sequence[float] | None = None,
                     names: Sequence[str] = JOINT_NAMES) -> JointState:
    """Build a JointState with the contract's joint names; absent fields stay empty
    (``fast_messages``: the slots filled directly, the generated constructor's overhead
    skipped)."""
    return fast_messages.joint_state(stamp_ns, names, position, velocity, effort)


def plant_messages(stamp_ns: int, reading: Sequence[float], state,
                   pressures: Sequence[float]) -> tuple[JointState, JointState, JointState]:
    """The plant's messages of one step: ``plant/displacement`` (sensor ``reading`` m, effort
    = net force N), ``plant/true_displacement`` (``state``'s position m, velocity m/s, net
    force N) and ``plant/pressures`` (Pa, PRESSURE_JOINTS order)."""
    return (make_joint_state(stamp_ns, reading, effort=state.net_force),
            make_joint_state(stamp_ns, state.position, state.velocity, state.net_force),
            make_joint_state(stamp_ns, pressures, names=PRESSURE_JOINTS))


@dataclass(frozen=True)
class JointSample:
    """One JointState as arrays in contract joint order; a field is None when absent."""

    stamp_ns: int
    position: np.ndarray | None
    velocity: np.ndarray | None
    effort: np.ndarray | None


def read_joint_state(msg: JointState, names: Sequence[str] = JOINT_NAMES,
                     require: Sequence[str] = ('position',),
                     allow_nonfinite: Sequence[str] = ()) -> JointSample:
    """Validate a JointState and return its fields reordered to ``names``.

    Raises ContractError for missing or duplicated joint names, wrong field lengths,
    missing required fields or non-finite values. Fields named in ``allow_nonfinite`` are
    returned with their NaN/inf entries (a sensor dropout of one cylinder) instead.
    """
    msg_names = msg.name
    values = position, velocity, effort = msg.position, msg.velocity, msg.effort
    largest = max(len(msg_names), len(position), len(velocity), len(effort))
    if largest > MAX_JOINTS:
        raise ContractError(f'message too large: {largest} elements (at most '
                            f'{MAX_JOINTS} joints)')
    order = _joint_order(tuple(msg_names), tuple(names))
    fields = [_joint_field(field, v, len(msg_names), order, field in require,
                           field not in allow_nonfinite)
              for field, v in zip(('position', 'velocity', 'effort'), values)]
    return JointSample(stamp_to_ns(msg.header.stamp), *fields)


@functools.lru_cache(maxsize=64)
def _joint_order(msg_names: tuple[str, ...], names: tuple[str, ...]) -> list[int] | None:
    """Indices of ``names`` in ``msg_names`` (None: the same order), ContractError for a
    duplicate or missing name. Cached: a topic's messages carry the same names."""
    if len(set(msg_names)) != len(msg_names):
        raise ContractError(f'duplicate joint names {list(msg_names)}')
    missing = [n for n in names if n not in msg_names]
    if missing:
        raise ContractError(f'joint names {missing} missing (got {list(msg_names)})')
    order = [msg_names.index(n) for n in names]
    return None if order == list(range(len(msg_names))) else order


def _joint_field(field: str, values, joints: int, order: list[int] | None, required: bool,
                 finite: bool) -> np.ndarray | None:
    """One JointState field as an array in ``names`` order (None when empty)."""
    if len(values) == 0:
        if required:
            raise ContractError(f'{field} is required but empty')
        return None
    if len(values) != joints:
        raise ContractError(f'{field} has {len(values)} values for {joints} joints')
    array = np.array(values, dtype=float)
    if order is not None:
        array = array[order]
    if finite and not all(map(math.isfinite, values)):
        raise ContractError(f'{field} contains NaN or inf: {array.tolist()}')
    return array


# --- reference ------------------------------------------------------------------------

@dataclass(frozen=True)
class Reference:
    """Reference of both cylinders at ``stamp_ns``: position (m), velocity (m/s), accel (m/s²)."""

    stamp_ns: int
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    effort: np.ndarray | None = None   # A: an open-loop valve current (commissioning stimulus)


def make_reference(stamp_ns: int, position: Sequence[float], velocity: Sequence[float],
                   acceleration: Sequence[float],
                   effort: Sequence[float] | None = None) -> JointTrajectory:
    """One-point reference; ``effort`` (A) = an open-loop valve current the synchroniser sends
    as it is while the controllers stand aside (commissioning stimulus)."""
    point = fast_messages.trajectory_point(position, velocity, acceleration, effort)
    return fast_messages.joint_trajectory(stamp_ns, JOINT_NAMES, [point])


def make_disabled_reference(stamp_ns: int) -> JointTrajectory:
    """A reference with no points: no motion authority, valves to zero."""
    return fast_messages.joint_trajectory(stamp_ns, JOINT_NAMES)


def read_reference(msg: JointTrajectory) -> Reference | None:
    """Return the reference, or None for a disabled (no-point) reference."""
    stamp_ns = stamp_to_ns(msg.header.stamp)
    if len(msg.points) > 1 or len(msg.joint_names) > MAX_JOINTS:
        raise ContractError(f'reference must have at most one point and {MAX_JOINTS} '
                            f'joint names, got {len(msg.points)} and {len(msg.joint_names)}')
    if len(msg.points) == 0:
        return None
    joints = tuple(msg.joint_names)
    order = _reference_order(joints)
    point = msg.points[0]
    arrays = []
    for field in ('positions', 'velocities', 'accelerations', 'effort'):
        values = getattr(point, field)
        if len(values) == 0 and field != 'positions':
            arrays.append(None if field == 'effort' else np.zeros(2))
            continue
        if len(values) != 2:
            raise ContractError(f'reference {field} must have 2 values, got {len(values)}')
        array = np.array(values, dtype=float)
        if order is not None:
            array = array[order]
        if not all(map(math.isfinite, values)):
            raise ContractError(f'reference {field} contains NaN or inf')
        arrays.append(array)
    return Reference(stamp_ns, *arrays)


@functools.lru_cache(maxsize=16)
def _reference_order(joints: tuple[str, ...]) -> list[int] | None:
    """Indices of JOINT_NAMES in a reference's ``joints`` (None: the same order)."""
    if sorted(joints) != sorted(JOINT_NAMES) or len(joints) != 2:
        raise ContractError(f'reference joint names must be {JOINT_NAMES}, got {list(joints)}')
    order = [joints.index(n) for n in JOINT_NAMES]
    return None if order == [0, 1] else order


# --- model and control effort -----------------------------------------------------------

def make_model(theta: Sequence[float]) -> Float64MultiArray:
    """``<side>/model``: [a1, a2, a3, b1, d] of the discrete model y(k)+a1 y(k-1)+... (eq. 7)."""
    values = [float(v) for v in theta]
    if len(values) != len(MODEL_FIELDS):
        raise ContractError(f'model needs {len(MODEL_FIELDS)} values, got {len(values)}')
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label='a1,a2,a3,b1,d', size=len(values),
                                          stride=len(values))]
    msg.data = values
    return msg


def read_model(msg: Float64MultiArray) -> np.ndarray:
    if len(msg.data) != len(MODEL_FIELDS):
        raise ContractError(f'model must hold {MODEL_FIELDS}, got {len(msg.data)} values')
    data = np.asarray(msg.data, dtype=float)
    if data.shape != (len(MODEL_FIELDS),):
        raise ContractError(f'model must hold {MODEL_FIELDS}, got {data.size} values')
    if not np.all(np.isfinite(data)):
        raise ContractError('model contains NaN or inf')
    return data


def make_effort(stamp_ns: int, side: str, current: float) -> JointState:
    """``<side>/control_effort``: one joint, effort = valve current (A)."""
    return make_joint_state(stamp_ns, effort=[current], names=[JOINT_NAMES[side_index(side)]])


def read_effort(msg: JointState, side: str) -> tuple[int, float]:
    sample = read_joint_state(msg, names=[JOINT_NAMES[side_index(side)]], require=('effort',))
    return sample.stamp_ns, float(sample.effort[0])
