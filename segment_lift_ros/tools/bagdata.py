"""Load a recorded rosbag2 bag (MCAP or sqlite3, cdr) into numpy arrays, without ROS.

Reads with the ``rosbags`` library only (``AnyReader``; the bag's embedded message
definitions, else the ROS 2 Jazzy typestore), so offline analysis needs no rclpy. Joint
values are matched by joint name, never by position in the message.

The result is a :class:`RunData`: each topic as its own series (:class:`JointSeries`,
:class:`ReferenceSeries`, in stamp order, one sample per distinct header stamp — the last
logged wins), plus one common timeline joined on equal header stamps (integer ns): the
stamps of the analysed displacement signal that also have a reference message. Other
topics are left-joined onto that timeline (NaN where a stamp has no message).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from segment_lift_ros import names

DEFAULT_NAMESPACE = names.DEFAULT_NAMESPACE
JOINT_NAMES = names.JOINT_NAMES
PRESSURE_NAMES = names.PRESSURE_JOINTS
TOPICS: dict[str, str] = {
    'displacement': names.PLANT_DISPLACEMENT,
    'true_displacement': names.PLANT_TRUE_DISPLACEMENT,
    'pressures': names.PLANT_PRESSURES,
    'filtered': names.FILTERED_DISPLACEMENT,
    'reference': names.REFERENCE,
    'valve_command': names.VALVE_COMMAND,
    'command': names.COMMAND,
    'status': names.STATUS,
    'in_position': names.IN_POSITION,
}
SIGNAL_TOPICS: dict[str, str] = {'true': 'true_displacement', 'raw': 'displacement',
                                 'filtered': 'filtered'}
JOIN_MODES = ('auto', 'exact', 'previous')


class BagDataError(ValueError):
    """The bag cannot be analysed; the reason is in the text."""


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


@dataclass
class RunData:
    """A bag as arrays. Timeline arrays have N rows; per-cylinder arrays are (N, 2)
    [left, right]; NaN marks a stamp without a message on that topic. SI units."""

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


# --- helpers --------------------------------------------------------------------------

def normalize_namespace(namespace: str) -> str:
    """``lift``/``/lift/`` -> ``/lift``; ``''`` or ``/`` -> ``''`` (root)."""
    namespace = namespace.strip().strip('/')
    return f'/{namespace}' if namespace else ''


def topic_name(namespace: str, key: str) -> str:
    return f'{normalize_namespace(namespace)}/{TOPICS[key]}'


def detect_namespace(topics: Sequence[str]) -> str:
    """The namespace of the single ``.../plant/displacement`` (or ``.../reference``) topic."""
    for key in ('displacement', 'reference'):
        suffix = '/' + TOPICS[key]
        found = sorted({t[:-len(suffix)] for t in topics if t.endswith(suffix)})
        if len(found) == 1:
            return normalize_namespace(found[0])
        if len(found) > 1:
            raise BagDataError(f'several namespaces in the bag ({", ".join(found)}); '
                               'choose one with --namespace')
    raise BagDataError(f'no */{TOPICS["displacement"]} or */{TOPICS["reference"]} topic in the '
                       f'bag (topics: {", ".join(sorted(topics)) or "none"})')


def resolve_bag_path(path: str | Path) -> Path:
    """A bag directory (or a file inside it) -> the directory holding metadata.yaml."""
    path = Path(path)
    if path.is_file():
        path = path.parent
    if not path.is_dir():
        raise BagDataError(f'{path}: no such bag directory')
    if not (path / 'metadata.yaml').is_file():
        hint = (' (an .mcap file without metadata: run `segment-lift recover` first)'
                if any(path.glob('*.mcap')) else '')
        raise BagDataError(f'{path}: no metadata.yaml{hint}')
    return path


def read_custom_data(path: Path) -> dict[str, str]:
    """``custom_data`` of the bag's metadata.yaml (rosbag2 >= v6), ``{}`` when absent."""
    import yaml
    try:
        meta = yaml.safe_load((path / 'metadata.yaml').read_text()) or {}
    except (OSError, yaml.YAMLError) as err:
        raise BagDataError(f'{path}: unreadable metadata.yaml: {err}') from err
    info = meta.get('rosbag2_bagfile_information') if isinstance(meta, dict) else None
    custom = info.get('custom_data') if isinstance(info, dict) else None
    return {str(k): str(v) for k, v in custom.items()} if isinstance(custom, dict) else {}


def _stamp_ns(header) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def _dedup(stamps: np.ndarray) -> np.ndarray:
    """Indices selecting, per distinct stamp, its last occurrence, in stamp order."""
    reversed_idx = np.arange(len(stamps))[::-1]
    _, first_in_reversed = np.unique(stamps[::-1], return_index=True)
    return reversed_idx[first_in_reversed]


def _lookup(base: np.ndarray, stamps: np.ndarray, mode: str = 'exact') -> np.ndarray:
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


def _take(values: np.ndarray, idx: np.ndarray) -> np.ndarray:
    out = np.full((len(idx),) + values.shape[1:], np.nan)
    ok = idx >= 0
    out[ok] = values[idx[ok]]
    return out


class _Skips(dict):
    def add(self, topic: str, reason: str) -> None:
        key = f'{topic}: {reason}'
        self[key] = self.get(key, 0) + 1


def _joint_series(records: list, names: Sequence[str], topic: str,
                  skips: _Skips) -> JointSeries:
    """JointState messages -> JointSeries with columns ordered as ``names``.

    Messages with duplicated or missing joint names, or a field whose length differs from
    the number of joints, are skipped and counted in ``skips``.
    """
    fields = ('position', 'velocity', 'effort')
    width = len(names)
    orders: dict[tuple[str, ...], list[int] | str] = {}
    stamps, logs = [], []
    columns: dict[str, list] = {k: [] for k in fields}
    nan_row = np.full(width, np.nan)
    for log_ns, msg in records:
        key = tuple(msg.name)
        order = orders.get(key)
        if order is None:
            if len(set(key)) != len(key):
                order = 'duplicate joint names'
            elif any(n not in key for n in names):
                order = f'joint names {list(key)} lack some of {list(names)}'
            else:
                order = [key.index(n) for n in names]
            orders[key] = order
        if isinstance(order, str):
            skips.add(topic, order)
            continue
        values = [getattr(msg, f) for f in fields]
        if any(len(v) not in (0, len(key)) for v in values):
            skips.add(topic, 'field length differs from the number of joints')
            continue
        stamps.append(_stamp_ns(msg.header))
        logs.append(log_ns)
        for f, v in zip(fields, values):
            columns[f].append(np.asarray(v, dtype=float)[order] if len(v) else nan_row)
    stamps_a = np.asarray(stamps, dtype=np.int64)
    keep = _dedup(stamps_a)
    arrays = {f: (np.asarray(v, dtype=float)[keep] if v else np.zeros((0, width)))
              for f, v in columns.items()}
    return JointSeries(tuple(names), stamps_a[keep], np.asarray(logs, np.int64)[keep],
                       **arrays)


def _reference_series(records: list, topic: str, skips: _Skips) -> ReferenceSeries:
    stamps, logs, enabled, rows = [], [], [], []
    nan_row = np.full((3, 2), np.nan)
    for log_ns, msg in records:
        if len(msg.points) == 0:
            stamps.append(_stamp_ns(msg.header))
            logs.append(log_ns)
            enabled.append(False)
            rows.append(nan_row)
            continue
        names = list(msg.joint_names)
        if len(names) != 2 or sorted(names) != sorted(JOINT_NAMES):
            skips.add(topic, f'joint names {names}')
            continue
        order = [names.index(n) for n in JOINT_NAMES]
        point = msg.points[0]
        row = []
        for key in ('positions', 'velocities', 'accelerations'):
            values = np.asarray(getattr(point, key), dtype=float)
            if values.size == 0 and key != 'positions':
                values = np.zeros(2)
            if values.size != 2:
                break
            row.append(values[order])
        if len(row) != 3:
            skips.add(topic, 'point fields must hold 2 values')
            continue
        stamps.append(_stamp_ns(msg.header))
        logs.append(log_ns)
        enabled.append(True)
        rows.append(np.asarray(row))
    stamps_a = np.asarray(stamps, dtype=np.int64)
    keep = _dedup(stamps_a)
    data = np.asarray(rows, dtype=float).reshape(-1, 3, 2)[keep]
    return ReferenceSeries(stamps_a[keep], np.asarray(logs, np.int64)[keep],
                           np.asarray(enabled, bool)[keep], data[:, 0], data[:, 1], data[:, 2])


def _label(path: Path, custom: dict[str, str]) -> str:
    parts = [custom[k] for k in ('scenario', 'method') if custom.get(k)]
    return ' / '.join(parts) if parts else path.name


# --- entry point ------------------------------------------------------------------------

def collect_messages(reader, by_topic: dict[str, str], records: dict[str, list],
                     skips: '_Skips') -> None:
    """Append ``(log time ns, message)`` of every topic in ``by_topic`` (topic -> key) to
    ``records[key]`` from an open rosbags AnyReader; a message that does not deserialize is
    counted in ``skips`` and skipped (one corrupt message never stops an analysis)."""
    conns = [c for c in reader.connections if c.topic in by_topic]
    for conn, log_ns, raw in reader.messages(connections=conns):
        try:
            msg = reader.deserialize(raw, conn.msgtype)
        except Exception as err:  # noqa: BLE001 - one corrupt message, keep going
            skips.add(conn.topic, f'cannot deserialize: {err}')
            continue
        records[by_topic[conn.topic]].append((int(log_ns), msg))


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
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    if signal is not None and signal not in SIGNAL_TOPICS:
        raise BagDataError(f'signal must be one of {tuple(SIGNAL_TOPICS)}, got {signal!r}')
    if join not in JOIN_MODES:
        raise BagDataError(f'join must be one of {JOIN_MODES}, got {join!r}')
    path = resolve_bag_path(path)
    custom = read_custom_data(path)
    wanted = {'displacement', 'true_displacement', 'pressures', 'filtered', 'reference',
              'valve_command', 'command', 'in_position'}
    records: dict[str, list] = {k: [] for k in wanted}
    skips = _Skips()
    try:
        with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
            counts: dict[str, int] = {}
            for conn in reader.connections:
                counts[conn.topic] = counts.get(conn.topic, 0) + conn.msgcount
            ns = (normalize_namespace(namespace) if namespace is not None
                  else detect_namespace(list(counts)))
            collect_messages(reader, {topic_name(ns, k): k for k in wanted}, records, skips)
    except BagDataError:
        raise
    except Exception as err:  # rosbags raises its own errors for broken bags
        raise BagDataError(f'{path}: cannot read bag: {err}') from err

    if not records['reference']:
        raise BagDataError(f'{path}: no messages on {topic_name(ns, "reference")}')
    if signal is None:
        signal = 'true' if records['true_displacement'] else 'raw'
    y_key = SIGNAL_TOPICS[signal]
    if not records[y_key]:
        raise BagDataError(f'{path}: signal {signal!r} needs messages on '
                           f'{topic_name(ns, y_key)}, found none')

    series: dict[str, JointSeries | ReferenceSeries] = {}
    for key in ('displacement', 'true_displacement', 'filtered', 'valve_command'):
        if records[key]:
            series[key] = _joint_series(records[key], JOINT_NAMES, topic_name(ns, key), skips)
    if records['pressures']:
        series['pressures'] = _joint_series(records['pressures'], PRESSURE_NAMES,
                                            topic_name(ns, 'pressures'), skips)
    ref = _reference_series(records['reference'], topic_name(ns, 'reference'), skips)
    series['reference'] = ref

    base = series[y_key].stamp_ns
    ref_idx = _lookup(base, ref.stamp_ns, 'exact')
    mode = join
    if join == 'auto':
        mode = 'exact' if np.count_nonzero(ref_idx >= 0) * 2 >= len(base) else 'previous'
    if mode == 'previous':
        ref_idx = _lookup(base, ref.stamp_ns, 'previous')
    keep = ref_idx >= 0
    stamps, ref_idx = base[keep], ref_idx[keep]
    if len(stamps) == 0:
        raise BagDataError(f'{path}: no {topic_name(ns, y_key)} stamp matches a reference '
                           f'stamp (join {mode!r})')

    def joined(key: str, attr: str) -> np.ndarray | None:
        s = series.get(key)
        if s is None:
            return None
        return _take(getattr(s, attr), _lookup(stamps, s.stamp_ns, 'exact'))

    pressures = joined('pressures', 'position')
    enabled = ref.enabled[ref_idx]
    in_pos = records['in_position']
    return RunData(
        path=path, label=label or _label(path, custom), namespace=ns, custom_data=custom,
        scenario=custom.get('scenario'), method=custom.get('method'), topics=counts,
        signal=signal, join=mode, t0_ns=int(stamps[0]), stamp_ns=stamps,
        t=(stamps - stamps[0]) * 1e-9, enabled=enabled, r=ref.position[ref_idx],
        r_dot=ref.velocity[ref_idx], r_ddot=ref.acceleration[ref_idx],
        y=joined(y_key, 'position'), y_raw=joined('displacement', 'position'),
        y_true=joined('true_displacement', 'position'),
        v_true=joined('true_displacement', 'velocity'),
        y_filtered=joined('filtered', 'position'), v_filtered=joined('filtered', 'velocity'),
        force=joined('displacement', 'effort'), u=joined('valve_command', 'effort'),
        p_cap=None if pressures is None else pressures[:, [0, 2]],
        p_rod=None if pressures is None else pressures[:, [1, 3]],
        series=series,
        command_log_ns=np.asarray([t for t, _ in records['command']], np.int64),
        in_position_log_ns=np.asarray([t for t, _ in in_pos], np.int64),
        in_position=np.asarray([bool(m.data) for _, m in in_pos], bool),
        warnings=dict(skips))
