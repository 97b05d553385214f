"""A recorded lift run (rosbag2, MCAP or sqlite3, cdr) as numpy arrays, without ROS.

:func:`load_run` reads a bag into a :class:`RunData`: each topic as its own series (see
:mod:`.series`), plus one common timeline joined on equal header stamps (integer ns): the
stamps of the analysed displacement signal that also have a reference message. Other
topics are left-joined onto that timeline (NaN where a stamp has no message).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from segment_lift_ros import names

from .messages import (BagDataError, TopicMessages, read_custom_data, read_topic_messages,
                       resolve_bag_path)
from .series import JointSeries, ReferenceSeries, joint_series, reference_series

# The displacement analysed as ``y``, by signal name.
SIGNAL_TOPICS: dict[str, str] = {'true': names.PLANT_TRUE_DISPLACEMENT,
                                 'raw': names.PLANT_DISPLACEMENT,
                                 'filtered': names.FILTERED_DISPLACEMENT}
JOIN_MODES = ('auto', 'exact', 'previous')
# JointState topics of a run and the joints of each.
JOINT_TOPICS: dict[str, tuple[str, ...]] = {
    names.PLANT_DISPLACEMENT: names.JOINT_NAMES,
    names.PLANT_TRUE_DISPLACEMENT: names.JOINT_NAMES,
    names.FILTERED_DISPLACEMENT: names.JOINT_NAMES,
    names.VALVE_COMMAND: names.JOINT_NAMES,
    names.PLANT_PRESSURES: names.PRESSURE_JOINTS,
}
RUN_TOPICS: tuple[str, ...] = (*JOINT_TOPICS, names.REFERENCE, names.COMMAND,
                               names.IN_POSITION)


@dataclass
class RunData:
    """A bag as arrays. Timeline arrays have N rows; per-cylinder arrays are (N, 2)
    [left, right]; NaN marks a stamp without a message on that topic. SI units.
    ``series`` holds each recorded topic's own series, keyed by its name relative to the
    namespace (``names.VALVE_COMMAND``, ...)."""

    path: Path
    label: str
    namespace: str
    custom_data: dict[str, str]
    scenario: str | None
    method: str | None
    topics: dict[str, int]              # absolute topic name -> message count in the bag
    signal: str                         # 'true' | 'raw' | 'filtered': which y
    join: str                           # 'exact' | 'previous': how the reference was joined
    t0_ns: int                          # stamp of the first timeline sample
    stamp_ns: np.ndarray                # (N,) int64 header stamps of the timeline
    t: np.ndarray                       # (N,) s since t0_ns
    enabled: np.ndarray                 # (N,) bool, reference has a point
    r: np.ndarray                       # m, reference position
    r_dot: np.ndarray                   # m/s
    r_ddot: np.ndarray                  # m/s^2
    y: np.ndarray                       # m, the analysed displacement (``signal``)
    y_raw: np.ndarray | None = None     # m, plant/displacement position
    y_true: np.ndarray | None = None    # m, plant/true_displacement position
    v_true: np.ndarray | None = None    # m/s
    y_filtered: np.ndarray | None = None  # m
    v_filtered: np.ndarray | None = None  # m/s
    force: np.ndarray | None = None     # N, plant/displacement effort
    u: np.ndarray | None = None         # A, valve_command effort
    p_cap: np.ndarray | None = None     # Pa, cap-side chamber pressure
    p_rod: np.ndarray | None = None     # Pa, rod-side chamber pressure
    series: dict[str, JointSeries | ReferenceSeries] = field(default_factory=dict)
    command_log_ns: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    in_position_log_ns: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    in_position: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    warnings: dict[str, int] = field(default_factory=dict)   # reason -> skipped messages

    def __len__(self) -> int:
        return len(self.stamp_ns)

    @property
    def duration(self) -> float:
        return float(self.t[-1]) if len(self.t) else 0.0


def load_run(path: str | Path, *, signal: str | None = None, namespace: str | None = None,
             label: str | None = None, join: str = 'auto') -> RunData:
    """Read one bag directory into a :class:`RunData`.

    ``signal``: which displacement is ``y`` — ``'true'`` (ground truth), ``'raw'`` or
    ``'filtered'``; default ``'true'`` when the bag has true_displacement messages, else
    ``'raw'``. ``namespace``: default detected from the bag. ``join``: how the reference
    is matched to the displacement stamps — ``'exact'`` (equal header stamps), ``'previous'``
    (latest reference stamped at or before; for real-time bags whose reference is stamped
    by a timer), ``'auto'`` (exact unless fewer than half the displacement stamps match).
    Raises BagDataError when the bag cannot be analysed.
    """
    if signal is not None and signal not in SIGNAL_TOPICS:
        raise BagDataError(f'signal must be one of {tuple(SIGNAL_TOPICS)}, got {signal!r}')
    if join not in JOIN_MODES:
        raise BagDataError(f'join must be one of {JOIN_MODES}, got {join!r}')
    path = resolve_bag_path(path)
    custom = read_custom_data(path)
    bag = read_topic_messages(path, RUN_TOPICS, namespace=namespace)
    signal = _signal(bag, signal)
    series = _series(bag)
    ref = series[names.REFERENCE]
    base = series[SIGNAL_TOPICS[signal]].stamp_ns
    ref_idx, mode = _join_reference(base, ref.stamp_ns, join)
    keep = ref_idx >= 0
    stamps, ref_idx = base[keep], ref_idx[keep]
    if len(stamps) == 0:
        raise BagDataError(f'{bag.path}: no {bag.topic(SIGNAL_TOPICS[signal])} stamp matches '
                           f'a reference stamp (join {mode!r})')
    in_pos = bag.records[names.IN_POSITION]
    return RunData(
        path=bag.path, label=label or _label(bag.path, custom), namespace=bag.namespace,
        custom_data=custom, scenario=custom.get('scenario'), method=custom.get('method'),
        topics=bag.counts, signal=signal, join=mode, t0_ns=int(stamps[0]), stamp_ns=stamps,
        t=(stamps - stamps[0]) * 1e-9, enabled=ref.enabled[ref_idx], r=ref.position[ref_idx],
        r_dot=ref.velocity[ref_idx], r_ddot=ref.acceleration[ref_idx],
        **_timeline_signals(series, stamps, signal), series=series,
        command_log_ns=np.asarray([t for t, _ in bag.records[names.COMMAND]], np.int64),
        in_position_log_ns=np.asarray([t for t, _ in in_pos], np.int64),
        in_position=np.asarray([bool(m.data) for _, m in in_pos], bool),
        warnings=dict(bag.skips))


def _signal(bag: TopicMessages, signal: str | None) -> str:
    """The analysed signal (default: 'true' when recorded, else 'raw'), checked present."""
    if not bag.records[names.REFERENCE]:
        raise BagDataError(f'{bag.path}: no messages on {bag.topic(names.REFERENCE)}')
    if signal is None:
        signal = 'true' if bag.records[names.PLANT_TRUE_DISPLACEMENT] else 'raw'
    topic = SIGNAL_TOPICS[signal]
    if not bag.records[topic]:
        raise BagDataError(f'{bag.path}: signal {signal!r} needs messages on '
                           f'{bag.topic(topic)}, found none')
    return signal


def _series(bag: TopicMessages) -> dict[str, JointSeries | ReferenceSeries]:
    """The series of every recorded JointState topic, and of the reference."""
    series: dict[str, JointSeries | ReferenceSeries] = {
        topic: joint_series(bag.records[topic], joints, bag.topic(topic), bag.skips)
        for topic, joints in JOINT_TOPICS.items() if bag.records[topic]}
    series[names.REFERENCE] = reference_series(bag.records[names.REFERENCE],
                                               bag.topic(names.REFERENCE), bag.skips)
    return series


def _join_reference(base: np.ndarray, ref_stamps: np.ndarray,
                    join: str) -> tuple[np.ndarray, str]:
    """Reference index per base stamp (-1: none) and the join mode used ('auto' resolved)."""
    ref_idx = match_stamps(base, ref_stamps, 'exact')
    mode = join
    if join == 'auto':
        mode = 'exact' if np.count_nonzero(ref_idx >= 0) * 2 >= len(base) else 'previous'
    if mode == 'previous':
        ref_idx = match_stamps(base, ref_stamps, 'previous')
    return ref_idx, mode


def _timeline_signals(series: dict, stamps: np.ndarray, signal: str) -> dict:
    """The RunData arrays of the JointState topics on the timeline ``stamps``."""
    def joined(topic: str, attr: str) -> np.ndarray | None:
        s = series.get(topic)
        if s is None:
            return None
        return take(getattr(s, attr), match_stamps(stamps, s.stamp_ns, 'exact'))

    pressures = joined(names.PLANT_PRESSURES, 'position')   # PRESSURE_JOINTS order
    return dict(
        y=joined(SIGNAL_TOPICS[signal], 'position'),
        y_raw=joined(names.PLANT_DISPLACEMENT, 'position'),
        y_true=joined(names.PLANT_TRUE_DISPLACEMENT, 'position'),
        v_true=joined(names.PLANT_TRUE_DISPLACEMENT, 'velocity'),
        y_filtered=joined(names.FILTERED_DISPLACEMENT, 'position'),
        v_filtered=joined(names.FILTERED_DISPLACEMENT, 'velocity'),
        force=joined(names.PLANT_DISPLACEMENT, 'effort'),
        u=joined(names.VALVE_COMMAND, 'effort'),
        p_cap=None if pressures is None else pressures[:, [0, 2]],
        p_rod=None if pressures is None else pressures[:, [1, 3]])


def match_stamps(base: np.ndarray, stamps: np.ndarray, mode: str = 'exact') -> np.ndarray:
    """For each base stamp the index into sorted unique ``stamps``; -1 where none.

    ``exact``: equal stamp; ``previous``: latest stamp at or before the base stamp.
    """
    if len(stamps) == 0:
        return np.full(len(base), -1)
    if mode == 'exact':
        idx = np.searchsorted(stamps, base)
        idx_c = np.minimum(idx, len(stamps) - 1)
        return np.where(stamps[idx_c] == base, idx_c, -1)
    idx = np.searchsorted(stamps, base, side='right') - 1
    return np.where(idx >= 0, idx, -1)


def take(values: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """Rows ``values[idx]``, NaN where ``idx`` is -1."""
    out = np.full((len(idx),) + values.shape[1:], np.nan)
    ok = idx >= 0
    out[ok] = values[idx[ok]]
    return out


def _label(path: Path, custom: dict[str, str]) -> str:
    parts = [custom[k] for k in ('scenario', 'method') if custom.get(k)]
    return ' / '.join(parts) if parts else path.name
