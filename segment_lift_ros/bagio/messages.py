"""Deserialized messages of chosen topics of a bag directory, without ROS.

Reads with the ``rosbags`` library (``AnyReader``; the bag's embedded message definitions,
else the ROS 2 Jazzy typestore). :func:`read_topic_messages` finds the lift namespace (or
takes it), and returns every message of the requested topics as ``(log time ns, message)``
in log order; a message that does not deserialize is counted in :class:`SkipCounts` and left
out, so one corrupt message never stops an analysis.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

from segment_lift_ros import names

# Topics whose ``<namespace>/<topic>`` name tells the namespace of a run, tried in order.
NAMESPACE_ANCHORS: tuple[str, ...] = (names.PLANT_DISPLACEMENT, names.REFERENCE)


class BagDataError(ValueError):
    """The bag cannot be analysed; the reason is in the text."""


class SkipCounts(dict):
    """``'<topic>: <reason>'`` -> number of messages left out for that reason."""

    def add(self, topic: str, reason: str) -> None:
        key = f'{topic}: {reason}'
        self[key] = self.get(key, 0) + 1


@dataclass
class TopicMessages:
    """Messages of some topics of one bag; ``records`` keyed by the topic relative to
    ``namespace`` as requested, each a list of ``(log time ns, message)`` in log order."""

    path: Path
    namespace: str
    counts: dict[str, int]                 # absolute topic -> message count in the bag
    records: dict[str, list[tuple[int, Any]]]
    skips: SkipCounts = field(default_factory=SkipCounts)

    def topic(self, relative: str) -> str:
        """Absolute name of ``relative`` in this bag's namespace."""
        return names.topic_name(self.namespace, relative)


def normalize_namespace(namespace: str) -> str:
    """``lift``/``/lift/`` -> ``/lift``; ``''`` or ``/`` -> ``''`` (root)."""
    namespace = namespace.strip().strip('/')
    return f'/{namespace}' if namespace else ''


def detect_namespace(topics: Sequence[str],
                     anchors: Sequence[str] = NAMESPACE_ANCHORS) -> str:
    """The namespace of the single ``<ns>/<anchor>`` topic, for the first anchor present."""
    for anchor in anchors:
        suffix = '/' + anchor
        found = sorted({t[:-len(suffix)] for t in topics if t.endswith(suffix)})
        if len(found) == 1:
            return normalize_namespace(found[0])
        if len(found) > 1:
            raise BagDataError(f'several namespaces in the bag ({", ".join(found)}); '
                               'choose one with --namespace')
    wanted = ' or '.join(f'*/{a}' for a in anchors)
    raise BagDataError(f'no {wanted} topic in the bag '
                       f'(topics: {", ".join(sorted(topics)) or "none"})')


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


def read_topic_messages(path: str | Path, topics: Sequence[str], *,
                        namespace: str | None = None,
                        anchors: Sequence[str] = NAMESPACE_ANCHORS) -> TopicMessages:
    """Every message of ``topics`` (relative to the namespace) in the bag at ``path``.

    ``namespace``: default detected from the ``anchors`` topics (:func:`detect_namespace`).
    Raises BagDataError when the bag cannot be read.
    """
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    path = resolve_bag_path(path)
    records: dict[str, list] = {t: [] for t in topics}
    skips = SkipCounts()
    try:
        with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
            counts: dict[str, int] = {}
            for conn in reader.connections:
                counts[conn.topic] = counts.get(conn.topic, 0) + conn.msgcount
            ns = (normalize_namespace(namespace) if namespace is not None
                  else detect_namespace(list(counts), anchors))
            bag = TopicMessages(path, ns, counts, records, skips)
            _collect(reader, {bag.topic(t): t for t in topics}, records, skips)
    except BagDataError:
        raise
    except Exception as err:  # rosbags raises its own errors for broken bags
        raise BagDataError(f'{path}: cannot read bag: {err}') from err
    return bag


def _collect(reader, by_topic: dict[str, str], records: dict[str, list],
             skips: SkipCounts) -> None:
    """Append ``(log time ns, message)`` of every topic in ``by_topic`` (absolute ->
    relative) to ``records[relative]`` from an open AnyReader."""
    conns = [c for c in reader.connections if c.topic in by_topic]
    for conn, log_ns, raw in reader.messages(connections=conns):
        try:
            msg = reader.deserialize(raw, conn.msgtype)
        except Exception as err:  # noqa: BLE001 - one corrupt message, keep going
            skips.add(conn.topic, f'cannot deserialize: {err}')
            continue
        records[by_topic[conn.topic]].append((int(log_ns), msg))
