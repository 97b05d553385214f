"""``metadata.yaml`` of a rosbag2 bag directory (metadata version 9, as ROS 2 Jazzy writes it).

Layout (key ``rosbag2_bagfile_information``): ``version: 9``, ``storage_identifier: mcap``,
``duration.nanoseconds``, ``starting_time.nanoseconds_since_epoch``, ``message_count``,
``topics_with_message_count`` (each ``topic_metadata`` = name, type, serialization_format
``cdr``, offered_qos_profiles, type_description_hash; plus ``message_count``),
``compression_format``, ``compression_mode``, ``relative_file_paths``, ``files`` (path,
starting_time, duration, message_count per file), ``custom_data`` (string -> string) and
``ros_distro``.

``offered_qos_profiles`` is a *string* holding a YAML list, one entry per publisher the
recorder saw, with version-9 enum spellings (``keep_last``, ``reliable``, ``transient_local``,
``automatic``, ``unknown``) and ``{sec, nsec}`` durations (infinite = 9223372036 s
854775807 ns). The same string goes into each MCAP channel's ``offered_qos_profiles``.

Compression is MCAP chunk compression, internal to the storage file, so ``compression_format``
and ``compression_mode`` stay empty (rosbag2's own file/message compression would make
``ros2 bag play`` decompress the files a second time).

The run configuration lives in ``custom_data``: ``scenario``, ``scenario_file``,
``scenario_yaml``, ``params_files`` (newline-separated paths) and ``params_yaml`` (the
files' contents as one multi-document YAML, in ``params_files`` order). The same keys are
written to the MCAP Metadata record :data:`RUN_CONFIG_RECORD`, so a lone ``.mcap`` says how
the run was configured too.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypedDict

import yaml

METADATA_FILE = 'metadata.yaml'
METADATA_VERSION = 9
ROS_DISTRO = 'jazzy'
RUN_CONFIG_RECORD = 'segment_lift_run'
ROSBAG2_RECORD = 'rosbag2'

# custom_data keys (strings only, as rosbag2 requires)
KEY_SCENARIO = 'scenario'
KEY_SCENARIO_FILE = 'scenario_file'
KEY_SCENARIO_YAML = 'scenario_yaml'
KEY_PARAMS_FILES = 'params_files'
KEY_PARAMS_YAML = 'params_yaml'

INFINITE_SEC = 9223372036
INFINITE_NSEC = 854775807
_INT_HISTORY = {0: 'system_default', 1: 'keep_last', 2: 'keep_all', 3: 'unknown'}
_INT_RELIABILITY = {0: 'system_default', 1: 'reliable', 2: 'best_effort', 3: 'unknown',
                    4: 'best_available'}
_INT_DURABILITY = {0: 'system_default', 1: 'transient_local', 2: 'volatile', 3: 'unknown',
                   4: 'best_available'}
_INT_LIVELINESS = {0: 'system_default', 1: 'automatic', 3: 'manual_by_topic', 4: 'unknown',
                   5: 'best_available'}


class QosTimeDict(TypedDict):
    sec: int
    nsec: int


class QosProfileDict(TypedDict):
    """One offered QoS profile as rosbag2 v9 serialises it."""

    history: str
    depth: int
    reliability: str
    durability: str
    deadline: QosTimeDict
    lifespan: QosTimeDict
    liveliness: str
    liveliness_lease_duration: QosTimeDict
    avoid_ros_namespace_conventions: bool


def infinite_time() -> QosTimeDict:
    return {'sec': INFINITE_SEC, 'nsec': INFINITE_NSEC}


def ns_to_qos_time(ns: int) -> QosTimeDict:
    """rmw time from nanoseconds; rclpy's 'infinite' (>= 2**63 - 1 ns) maps to rmw infinite."""
    if ns >= 2**63 - 1 or ns < 0:
        return infinite_time()
    return {'sec': ns // 1_000_000_000, 'nsec': ns % 1_000_000_000}


def qos_profile(history: str = 'keep_last', depth: int = 10, reliability: str = 'reliable',
                durability: str = 'volatile', liveliness: str = 'automatic') -> QosProfileDict:
    """A profile with infinite deadline/lifespan/lease (what rclpy publishers offer by default)."""
    return {'history': history, 'depth': int(depth), 'reliability': reliability,
            'durability': durability, 'deadline': infinite_time(), 'lifespan': infinite_time(),
            'liveliness': liveliness, 'liveliness_lease_duration': infinite_time(),
            'avoid_ros_namespace_conventions': False}


def dump_qos_profiles(profiles: list[QosProfileDict]) -> str:
    """The ``offered_qos_profiles`` string: a block-style YAML list ('' for no profiles)."""
    if not profiles:
        return ''
    return yaml.safe_dump([dict(p) for p in profiles], sort_keys=False,
                          default_flow_style=False).strip()


def _enum(value: Any, table: dict[int, str]) -> str:
    if isinstance(value, int):
        return table.get(value, 'unknown')
    return str(value).lower()


def parse_qos_profiles(text: str | list | None) -> list[QosProfileDict]:
    """Parse an ``offered_qos_profiles`` string (or a parsed list; v8 integer enums too)."""
    if not text:
        return []
    items = yaml.safe_load(text) if isinstance(text, str) else text
    if not isinstance(items, list):
        raise ValueError(f'offered_qos_profiles is not a YAML list: {text!r}')
    out: list[QosProfileDict] = []
    for item in items:
        out.append({
            'history': _enum(item.get('history', 'unknown'), _INT_HISTORY),
            'depth': int(item.get('depth', 0)),
            'reliability': _enum(item.get('reliability', 'unknown'), _INT_RELIABILITY),
            'durability': _enum(item.get('durability', 'unknown'), _INT_DURABILITY),
            'deadline': item.get('deadline', infinite_time()),
            'lifespan': item.get('lifespan', infinite_time()),
            'liveliness': _enum(item.get('liveliness', 'unknown'), _INT_LIVELINESS),
            'liveliness_lease_duration': item.get('liveliness_lease_duration', infinite_time()),
            'avoid_ros_namespace_conventions': bool(
                item.get('avoid_ros_namespace_conventions', False)),
        })
    return out


def is_transient_local(offered_qos_profiles: str) -> bool:
    """True when every recorded publisher offered transient-local durability (latched topic)."""
    profiles = parse_qos_profiles(offered_qos_profiles)
    return bool(profiles) and all(p['durability'] == 'transient_local' for p in profiles)


@dataclass
class TopicEntry:
    """One entry of ``topics_with_message_count``."""

    name: str
    type: str
    message_count: int = 0
    serialization_format: str = 'cdr'
    offered_qos_profiles: str = ''
    type_description_hash: str = ''


@dataclass
class FileEntry:
    """One entry of ``files``: a storage file's path (relative), time span and count."""

    path: str
    starting_time_ns: int = 0
    duration_ns: int = 0
    message_count: int = 0


@dataclass
class BagMetadata:
    """The contents of ``metadata.yaml``; times in integer nanoseconds."""

    relative_file_paths: list[str] = field(default_factory=list)
    files: list[FileEntry] = field(default_factory=list)
    topics: list[TopicEntry] = field(default_factory=list)
    starting_time_ns: int = 0
    duration_ns: int = 0
    message_count: int = 0
    custom_data: dict[str, str] = field(default_factory=dict)
    compression_format: str = ''
    compression_mode: str = ''
    storage_identifier: str = 'mcap'
    ros_distro: str = ROS_DISTRO
    version: int = METADATA_VERSION

    def info_dict(self) -> dict[str, Any]:
        """The ``rosbag2_bagfile_information`` mapping (also the MCAP ``rosbag2`` record)."""
        return {
            'version': self.version,
            'storage_identifier': self.storage_identifier,
            'duration': {'nanoseconds': int(self.duration_ns)},
            'starting_time': {'nanoseconds_since_epoch': int(self.starting_time_ns)},
            'message_count': int(self.message_count),
            'topics_with_message_count': [
                {'topic_metadata': {'name': t.name, 'type': t.type,
                                    'serialization_format': t.serialization_format,
                                    'offered_qos_profiles': t.offered_qos_profiles,
                                    'type_description_hash': t.type_description_hash},
                 'message_count': int(t.message_count)}
                for t in self.topics],
            'compression_format': self.compression_format,
            'compression_mode': self.compression_mode,
            'relative_file_paths': list(self.relative_file_paths),
            'files': [{'path': f.path,
                       'starting_time': {'nanoseconds_since_epoch': int(f.starting_time_ns)},
                       'duration': {'nanoseconds': int(f.duration_ns)},
                       'message_count': int(f.message_count)} for f in self.files],
            'custom_data': {str(k): str(v) for k, v in self.custom_data.items()},
            'ros_distro': self.ros_distro,
        }

    def dumps(self) -> str:
        return yaml.safe_dump({'rosbag2_bagfile_information': self.info_dict()},
                              sort_keys=False, default_flow_style=False, width=100000)

    def write(self, bag_dir: str | Path) -> Path:
        """Write ``metadata.yaml`` atomically (temp file + rename): never half a file."""
        path = Path(bag_dir) / METADATA_FILE
        tmp = path.with_name(METADATA_FILE + '.tmp')
        with open(tmp, 'w', encoding='utf8') as stream:
            stream.write(self.dumps())
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(tmp, path)
        return path

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> BagMetadata:
        info = data.get('rosbag2_bagfile_information', data)
        topics = []
        for item in info.get('topics_with_message_count') or []:
            meta = item['topic_metadata']
            qos = meta.get('offered_qos_profiles', '')
            if not isinstance(qos, str):  # a writer that stored the list itself
                qos = dump_qos_profiles(parse_qos_profiles(qos))
            topics.append(TopicEntry(name=meta['name'], type=meta['type'],
                                     message_count=int(item.get('message_count', 0)),
                                     serialization_format=meta.get('serialization_format', 'cdr'),
                                     offered_qos_profiles=qos,
                                     type_description_hash=meta.get('type_description_hash', '')))
        files = [FileEntry(path=f['path'],
                           starting_time_ns=int(f['starting_time']['nanoseconds_since_epoch']),
                           duration_ns=int(f['duration']['nanoseconds']),
                           message_count=int(f['message_count']))
                 for f in info.get('files') or []]
        return cls(relative_file_paths=list(info.get('relative_file_paths') or []),
                   files=files, topics=topics,
                   starting_time_ns=int(info['starting_time']['nanoseconds_since_epoch']),
                   duration_ns=int(info['duration']['nanoseconds']),
                   message_count=int(info.get('message_count', 0)),
                   custom_data={str(k): str(v) for k, v in (info.get('custom_data') or {}).items()},
                   compression_format=info.get('compression_format', '') or '',
                   compression_mode=info.get('compression_mode', '') or '',
                   storage_identifier=info.get('storage_identifier', 'mcap'),
                   ros_distro=info.get('ros_distro', ''),
                   version=int(info.get('version', METADATA_VERSION)))

    def topic(self, name: str) -> TopicEntry:
        for entry in self.topics:
            if entry.name == name:
                return entry
        raise KeyError(f'topic {name!r} not in bag (topics: {[t.name for t in self.topics]})')


def load_metadata(bag_dir: str | Path) -> BagMetadata:
    """Read ``<bag_dir>/metadata.yaml``; FileNotFoundError / ValueError with the reason."""
    path = Path(bag_dir) / METADATA_FILE
    if not path.is_file():
        raise FileNotFoundError(f'{bag_dir} is not a bag directory: no {METADATA_FILE}')
    try:
        data = yaml.safe_load(path.read_text(encoding='utf8'))
        return BagMetadata.from_dict(data)
    except (yaml.YAMLError, KeyError, TypeError) as exc:
        raise ValueError(f'{path}: not rosbag2 metadata ({exc})') from exc


def run_config_data(scenario: str = '', scenario_file: str | Path | None = None,
                    params_files: list[str | Path] | tuple = ()) -> dict[str, str]:
    """custom_data entries describing a run: names, paths and the YAML files' contents.

    Raises FileNotFoundError for a path that does not exist and ValueError for a file that
    is not YAML, so a misconfigured recorder fails at start, not after the run.
    """
    data: dict[str, str] = {KEY_SCENARIO: scenario or ''}
    if scenario_file:
        text = _read_yaml_text(scenario_file)
        data[KEY_SCENARIO_FILE] = str(Path(scenario_file).resolve())
        data[KEY_SCENARIO_YAML] = text
    files = [str(p) for p in params_files if str(p)]
    if files:
        texts = [_read_yaml_text(p) for p in files]
        data[KEY_PARAMS_FILES] = '\n'.join(str(Path(p).resolve()) for p in files)
        data[KEY_PARAMS_YAML] = '\n---\n'.join(t.rstrip('\n') for t in texts) + '\n'
    return data


def _read_yaml_text(path: str | Path) -> str:
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f'configuration file {path} does not exist')
    text = path.read_text(encoding='utf8')
    try:
        list(yaml.safe_load_all(text))
    except yaml.YAMLError as exc:
        raise ValueError(f'{path} is not valid YAML: {exc}') from exc
    return text


def read_run_config(bag_dir: str | Path) -> dict[str, Any]:
    """How a run was configured, parsed from a bag's custom_data.

    Returns ``{'scenario': str, 'scenario_file': str, 'scenario_config': dict | None,
    'params_files': [str], 'params': [dict]}`` (params in ``params_files`` order).
    """
    custom = load_metadata(bag_dir).custom_data
    params_text = custom.get(KEY_PARAMS_YAML, '')
    params = [doc for doc in yaml.safe_load_all(params_text)] if params_text else []
    scenario_text = custom.get(KEY_SCENARIO_YAML, '')
    return {
        'scenario': custom.get(KEY_SCENARIO, ''),
        'scenario_file': custom.get(KEY_SCENARIO_FILE, ''),
        'scenario_config': yaml.safe_load(scenario_text) if scenario_text else None,
        'params_files': [p for p in custom.get(KEY_PARAMS_FILES, '').split('\n') if p],
        'params': params,
    }
