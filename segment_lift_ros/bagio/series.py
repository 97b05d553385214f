"""One topic's deserialized messages as arrays in header-stamp order (no ROS).

:func:`joint_series` turns ``sensor_msgs/JointState`` messages into a :class:`JointSeries`,
columns matched by joint name (never by position in the message); :func:`reference_series`
turns the ``trajectory_msgs/JointTrajectory`` reference into a :class:`ReferenceSeries`.
Either keeps one sample per distinct header stamp (the last logged wins), in stamp order, and
counts every message it leaves out, with the reason, in a :class:`SkipCounts`.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from segment_lift_ros import names

from .messages import SkipCounts

Records = Sequence[tuple[int, Any]]     # (log time ns, deserialized message), log order
_JOINT_FIELDS = ('position', 'velocity', 'effort')
_POINT_FIELDS = ('positions', 'velocities', 'accelerations')


@dataclass
class JointSeries:
    """One JointState topic: ``stamp_ns``/``log_ns`` (M,) int64; fields (M, J), NaN if absent."""

    names: tuple[str, ...]
    stamp_ns: np.ndarray
    log_ns: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray

    def __len__(self) -> int:
        return len(self.stamp_ns)


@dataclass
class ReferenceSeries:
    """The reference topic: ``enabled`` False for a no-point (disabled) message, whose
    position/velocity/acceleration rows are NaN. Arrays (M,) and (M, 2)."""

    stamp_ns: np.ndarray
    log_ns: np.ndarray
    enabled: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray

    def __len__(self) -> int:
        return len(self.stamp_ns)


def stamp_ns(header) -> int:
    """A ``std_msgs/Header`` stamp as integer nanoseconds."""
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def last_per_stamp(stamps: np.ndarray) -> np.ndarray:
    """Indices selecting, per distinct stamp, its last occurrence, in stamp order."""
    reversed_idx = np.arange(len(stamps))[::-1]
    _, first_in_reversed = np.unique(stamps[::-1], return_index=True)
    return reversed_idx[first_in_reversed]


def _column_order(key: tuple[str, ...], joints: Sequence[str]) -> list[int] | str:
    """Message column of each of ``joints``, or the reason the message is unusable."""
    if len(set(key)) != len(key):
        return 'duplicate joint names'
    if any(n not in key for n in joints):
        return f'joint names {list(key)} lack some of {list(joints)}'
    return [key.index(n) for n in joints]


def joint_series(records: Records, joints: Sequence[str], topic: str,
                 skips: SkipCounts) -> JointSeries:
    """JointState messages -> JointSeries with columns ordered as ``joints``.

    Messages with duplicated or missing joint names, or a field whose length differs from
    the number of joints, are skipped and counted in ``skips`` under ``topic``.
    """
    width = len(joints)
    orders: dict[tuple[str, ...], list[int] | str] = {}
    stamps, logs = [], []
    columns: dict[str, list] = {k: [] for k in _JOINT_FIELDS}
    nan_row = np.full(width, np.nan)
    for log_ns, msg in records:
        key = tuple(msg.name)
        if key not in orders:
            orders[key] = _column_order(key, joints)
        order = orders[key]
        if isinstance(order, str):
            skips.add(topic, order)
            continue
        values = [getattr(msg, f) for f in _JOINT_FIELDS]
        if any(len(v) not in (0, len(key)) for v in values):
            skips.add(topic, 'field length differs from the number of joints')
            continue
        stamps.append(stamp_ns(msg.header))
        logs.append(log_ns)
        for f, v in zip(_JOINT_FIELDS, values):
            columns[f].append(np.asarray(v, dtype=float)[order] if len(v) else nan_row)
    stamps_a = np.asarray(stamps, dtype=np.int64)
    keep = last_per_stamp(stamps_a)
    arrays = {f: (np.asarray(v, dtype=float)[keep] if v else np.zeros((0, width)))
              for f, v in columns.items()}
    return JointSeries(tuple(joints), stamps_a[keep], np.asarray(logs, np.int64)[keep],
                       **arrays)


def _point_rows(msg) -> np.ndarray | str:
    """(3, 2) [position, velocity, acceleration] x [left, right] of a reference's first
    point, or the reason the message is unusable. Empty velocities/accelerations are 0."""
    joints = list(msg.joint_names)
    if len(joints) != 2 or sorted(joints) != sorted(names.JOINT_NAMES):
        return f'joint names {joints}'
    order = [joints.index(n) for n in names.JOINT_NAMES]
    point = msg.points[0]
    rows = []
    for key in _POINT_FIELDS:
        values = np.asarray(getattr(point, key), dtype=float)
        if values.size == 0 and key != 'positions':
            values = np.zeros(2)
        if values.size != 2:
            return 'point fields must hold 2 values'
        rows.append(values[order])
    return np.asarray(rows)


def reference_series(records: Records, topic: str, skips: SkipCounts) -> ReferenceSeries:
    """JointTrajectory reference messages -> ReferenceSeries (first point of each; a
    message without points is a disabled reference). Unusable messages are counted in
    ``skips`` under ``topic``."""
    stamps, logs, enabled, rows = [], [], [], []
    nan_rows = np.full((3, 2), np.nan)
    for log_ns, msg in records:
        has_point = len(msg.points) > 0
        point_rows = _point_rows(msg) if has_point else nan_rows
        if isinstance(point_rows, str):
            skips.add(topic, point_rows)
            continue
        stamps.append(stamp_ns(msg.header))
        logs.append(log_ns)
        enabled.append(has_point)
        rows.append(point_rows)
    stamps_a = np.asarray(stamps, dtype=np.int64)
    keep = last_per_stamp(stamps_a)
    data = np.asarray(rows, dtype=float).reshape(-1, 3, 2)[keep]
    return ReferenceSeries(stamps_a[keep], np.asarray(logs, np.int64)[keep],
                           np.asarray(enabled, bool)[keep], data[:, 0], data[:, 1], data[:, 2])
