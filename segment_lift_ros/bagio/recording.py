"""Recording a live graph into a bag, the part without ROS: scope, run data, writer thread.

The recorder node (``nodes/recorder.py``) is the ROS adapter: it discovers topics, subscribes
to them raw and hands ``(topic, log time, CDR bytes)`` over. This module decides which topics
are in the recording (:class:`RecordingScope`, :class:`RecordingTopics`: what discovery
subscribes, when every subscription has matched), how each is described in the bag and which
QoS its subscription takes (:func:`describe_topic`, :func:`adapted_policy`), builds the run's
``custom_data`` (:func:`run_custom_data`) and owns the :class:`~.writer.BagWriter` on a thread
of its own (:class:`RecordingWriter`): a callback only appends to a queue, the thread parses
the header stamp (publish time = the stamp when the type's first field is a
``std_msgs/Header``, else the log time) and writes, so disk stalls never block the caller and
no message or failing write stops the recording (each failure is counted and reported).
"""
from __future__ import annotations

import re
import threading
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, NamedTuple

from segment_lift_ros import names

from . import msgdefs
from .metadata import (RUN_CONFIG_RECORD, QosProfileDict, dump_qos_profiles, ns_to_qos_time,
                       run_config_data)
from .writer import BagWriter

BACKLOG_WARNING = 100_000      # messages queued behind the writer before it is reported
_IDLE_SLEEP_S = 0.005
_REGISTER = object()           # queue marker: register a topic with the writer


@dataclass(frozen=True)
class RecordingScope:
    """Which topics a recording takes: every topic under ``namespace`` ('/' = every topic)
    plus the absolute ``extra`` topics, narrowed by ``include`` (must match somewhere in the
    name, when set) and ``exclude`` (must not). Hidden topics (a name part starting with
    ``_``) are left out unless ``include_hidden`` or listed in ``extra``."""

    namespace: str
    extra: frozenset[str] = frozenset()
    include: re.Pattern | None = None
    exclude: re.Pattern | None = None
    include_hidden: bool = False

    @classmethod
    def from_options(cls, namespace: str, node_namespace: str, extra: Iterable[str] = (),
                     include_regex: str = '', exclude_regex: str = '',
                     include_hidden: bool = False) -> RecordingScope:
        """The scope of the recorder's parameters: ``namespace`` '' = ``node_namespace``
        (:data:`names.DEFAULT_NAMESPACE` when that is the root); empty strings ignored."""
        chosen = namespace or node_namespace
        if chosen == '/' and not namespace:
            chosen = names.DEFAULT_NAMESPACE
        return cls(chosen.rstrip('/') or '/', frozenset(t for t in extra if t),
                   re.compile(include_regex) if include_regex else None,
                   re.compile(exclude_regex) if exclude_regex else None, include_hidden)

    def wants(self, topic: str) -> bool:
        if topic in self.extra:
            return self._filters_pass(topic)
        if self.namespace != '/' and not topic.startswith(self.namespace + '/'):
            return False
        if not self.include_hidden and any(p.startswith('_') for p in topic.split('/')):
            return False
        return self._filters_pass(topic)

    def _filters_pass(self, topic: str) -> bool:
        if self.include is not None and not self.include.search(topic):
            return False
        return self.exclude is None or not self.exclude.search(topic)


class RecordingTopics:
    """The topics of a recording as discovery finds them: ``subscribed`` (name -> the
    adapter's subscription), those refused once (never tried again), and when to announce
    that the recording is ready (``progress_source``: the topic whose stamps the progress
    topic reports, '' = no announcement; ``ready_topics``: absolute names that must be
    subscribed first, those the scope does not want left out)."""

    def __init__(self, scope: RecordingScope, progress_source: str = '',
                 ready_topics: Iterable[str] = ()) -> None:
        self.scope = scope
        self.progress_source = progress_source
        self.ready_topics = frozenset(t for t in ready_topics if t and scope.wants(t))
        self.subscribed: dict[str, Any] = {}
        self.refused: set[str] = set()
        self.announced = False
        self._ready_looks = 0

    def new(self, topics: Iterable[tuple[str, list[str]]]) -> list[tuple[str, list[str]]]:
        """The discovered ``(name, types)`` to subscribe now: wanted, not yet seen."""
        return [(name, types) for name, types in topics
                if name not in self.subscribed and name not in self.refused
                and self.scope.wants(name)]

    def missing(self, matched: Callable[[str], int], publishers: Callable[[str], int],
                ) -> list[str]:
        """What keeps the recording from being ready: the progress source or a ready topic
        not subscribed or its reader not matched to a writer (``matched(name)``, the DDS
        matched-publication count of the reader), or another subscription whose reader has
        matched none of the ``publishers(name)`` the ROS graph shows (a topic whose
        publishers left is no reason to wait)."""
        needed = self.ready_topics | {self.progress_source}
        missing = sorted(f'{name} (not subscribed)' for name in needed - self.subscribed.keys())
        for name in sorted(self.subscribed):
            if matched(name) < (1 if name in needed else min(1, publishers(name))):
                missing.append(f'{name} (no publisher matched)')
        return missing

    def announce_now(self, matched: Callable[[str], int],
                     publishers: Callable[[str], int]) -> bool:
        """True once, at the second look in a row with nothing :meth:`missing`, so a run
        paced on the progress topic that starts then misses no topic's first message. The
        look before gives the writers time to match the new readers as well (a reliable
        volatile writer drops what it publishes before it has): the recorder's reader
        matching a writer does not mean the writer has matched the reader yet."""
        if self.announced or not self.progress_source:
            return False
        self._ready_looks = 0 if self.missing(matched, publishers) else self._ready_looks + 1
        self.announced = self._ready_looks >= 2
        return self.announced

    def refuse(self, name: str) -> bool:
        """``name`` cannot be recorded (never tried again); True if it was a ready topic,
        which is then no longer waited for (a lockstep plant would wait for ever)."""
        self.refused.add(name)
        ready = name in self.ready_topics
        self.ready_topics = self.ready_topics - {name}
        return ready


class TopicEntry(NamedTuple):
    """A topic as the bag describes it (rosbag2's ``topics_with_message_count`` fields)."""

    type_name: str                # pkg/msg/Name
    offered_qos_profiles: str     # the publishers' QoS, rosbag2 v9 YAML
    type_description_hash: str    # RIHS01_...
    message_definition: str       # ros2msg text with its dependencies


def single_type(types: list[str]) -> str:
    """The one type of a topic (``pkg/msg/Name``); ValueError when it has several: rosbag2
    records one type per topic."""
    if len(types) != 1:
        raise ValueError(f'topic has several types {types}; rosbag2 records one per topic')
    return msgdefs.normalize_type(types[0])


def describe_topic(type_name: str, offers: Iterable[Any], offered_hash: str) -> TopicEntry:
    """The entry of a topic of ``type_name`` with its publishers' QoS ``offers``; their
    ``offered_hash`` when it is a RIHS hash, else the hash computed from the definition."""
    digest = offered_hash if offered_hash.startswith('RIHS') else msgdefs.type_hash(type_name)
    return TopicEntry(type_name, offered_qos_profiles(offers), digest,
                      msgdefs.message_definition(type_name))


def adapted_policy(offers: Iterable[Any]) -> tuple[bool, bool]:
    """``(reliable, transient_local)`` of a subscription compatible with every offer
    (rosbag2's adapt_request_to_offers): each only when every publisher offers it, so a
    latched topic is recorded latched. Offers are read by attribute (rclpy ``QoSProfile``)."""
    offers = list(offers)
    reliable = bool(offers) and all(q.reliability.name == 'RELIABLE' for q in offers)
    latched = bool(offers) and all(q.durability.name == 'TRANSIENT_LOCAL' for q in offers)
    return reliable, latched


def run_custom_data(scenario: str = '', scenario_file: str | None = None,
                    params_files: Iterable[str] = (),
                    entries: Iterable[str] = ()) -> dict[str, str]:
    """``custom_data`` of a run: :func:`.metadata.run_config_data` (scenario, the embedded
    YAML files) plus ``key=value`` ``entries`` (empty strings ignored; ValueError else)."""
    custom = run_config_data(scenario, scenario_file or None, [f for f in params_files if f])
    for item in entries:
        if not item:
            continue
        key, sep, value = item.partition('=')
        if not sep or not key:
            raise ValueError(f"custom_data entries must be 'key=value', got {item!r}")
        custom[key.strip()] = value
    return custom


def open_run_bag(output_dir: str = '', scenario: str = '', scenario_file: str = '',
                 params_files: Iterable[str] = (), custom_entries: Iterable[str] = (),
                 **options: Any) -> BagWriter:
    """A new bag for a run: at ``output_dir`` ('' = :func:`default_output_dir`), its
    :func:`run_custom_data` in ``custom_data`` and in the MCAP Metadata record
    :data:`~.metadata.RUN_CONFIG_RECORD`; ``options`` go to :class:`BagWriter`."""
    custom = run_custom_data(scenario, scenario_file, params_files, custom_entries)
    output = Path(output_dir) if output_dir else default_output_dir(scenario)
    bag = BagWriter(output, custom_data=custom, **options)
    bag.add_metadata_record(RUN_CONFIG_RECORD, custom)
    return bag


def default_output_dir(scenario: str) -> Path:
    """``bags/<scenario or run>_<YYYYmmdd-HHMMSS>`` under the working directory."""
    stamp = time.strftime('%Y%m%d-%H%M%S')
    return Path('bags') / f'{scenario or "run"}_{stamp}'


def offered_qos_profiles(offers: Iterable[Any]) -> str:
    """The ``offered_qos_profiles`` string of a topic's publishers' QoS profiles."""
    return dump_qos_profiles([offered_qos_dict(q) for q in offers])


def offered_qos_dict(qos: Any) -> QosProfileDict:
    """An offered QoS profile (an rclpy ``QoSProfile``, read by attribute) as rosbag2 v9
    serialises it."""
    return {'history': qos.history.name.lower(), 'depth': int(qos.depth),
            'reliability': qos.reliability.name.lower(),
            'durability': qos.durability.name.lower(),
            'deadline': ns_to_qos_time(qos.deadline.nanoseconds),
            'lifespan': ns_to_qos_time(qos.lifespan.nanoseconds),
            'liveliness': qos.liveliness.name.lower(),
            'liveliness_lease_duration': ns_to_qos_time(
                qos.liveliness_lease_duration.nanoseconds),
            'avoid_ros_namespace_conventions': bool(qos.avoid_ros_namespace_conventions)}


class RecordingWriter:
    """A :class:`BagWriter` owned by a thread of its own; :meth:`add_topic` and :meth:`write`
    only queue, from any thread. ``report(kind, text)`` hears of every failed write and of a
    backlog beyond :data:`BACKLOG_WARNING` messages; it must not block."""

    def __init__(self, writer: BagWriter,
                 report: Callable[[str, str], None] = lambda kind, text: None) -> None:
        self.bag = writer
        self.written = 0
        self.errors = 0
        self._report = report
        self._queue: deque = deque()
        self._headers: set[str] = set()
        self._stopping = False
        self._thread = threading.Thread(target=self._loop, name='bag-writer', daemon=True)
        self._thread.start()

    @property
    def path(self) -> Path:
        return self.bag.path

    @property
    def flush_period(self) -> float:
        return self.bag.flush_period

    @flush_period.setter
    def flush_period(self, seconds: float) -> None:
        self.bag.flush_period = seconds

    def add_topic(self, name: str, type_name: str, offered_qos_profiles: str,
                  type_description_hash: str, message_definition: str) -> None:
        """Register a topic; queued, so it precedes the topic's first message."""
        self._queue.append((_REGISTER, name, (type_name, offered_qos_profiles,
                                              type_description_hash, message_definition)))

    def write(self, topic: str, log_ns: int, data: bytes) -> None:
        self._queue.append((topic, log_ns, data))

    def summary(self, drained: int) -> str:
        """What the closed bag holds, for the log (``drained``: messages taken at shutdown)."""
        errors = f', {self.errors} write errors' if self.errors else ''
        return (f'closed {self.path}: {self.written} messages on {len(self.bag.topics)} topics '
                f'({drained} taken at shutdown){errors}')

    def close(self, timeout: float = 60.0) -> bool:
        """Write what is queued, close the bag; False if the thread did not finish in time."""
        self._stopping = True
        self._thread.join(timeout)
        return not self._thread.is_alive()

    def _loop(self) -> None:
        queue, behind = self._queue, False
        while True:
            try:
                topic, log_ns, data = queue.popleft()
            except IndexError:
                if self._stopping:
                    break
                self._guard('flush', self.bag.poll)
                time.sleep(_IDLE_SLEEP_S)
                continue
            if topic is _REGISTER:
                self._guard(log_ns, lambda: self._register(log_ns, *data))
            else:
                self._write(topic, log_ns, data)
            if not behind and len(queue) > BACKLOG_WARNING:
                self._tell('backlog', f'bag writer is {len(queue)} messages behind')
            behind = len(queue) > BACKLOG_WARNING // 2
        self._guard('close', self.bag.close)

    def _register(self, name: str, type_name: str, qos: str, digest: str,
                  definition: str) -> None:
        self.bag.add_topic(name, type_name, offered_qos_profiles=qos,
                           type_description_hash=digest, message_definition=definition)
        if msgdefs.starts_with_header(type_name):
            self._headers.add(name)

    def _write(self, topic: str, log_ns: int, data: bytes) -> None:
        try:
            stamp = msgdefs.header_stamp_ns(data) if topic in self._headers else None
            self.bag.write(topic, data, log_ns, stamp)
            self.written += 1
        except Exception as exc:  # noqa: BLE001 - one message never stops the recording
            self._failed(topic, exc)

    def _guard(self, what: str, action: Callable[[], Any]) -> None:
        try:
            action()
        except Exception as exc:  # noqa: BLE001 - the writer thread must reach close
            self._failed(what, exc)

    def _failed(self, what: str, exc: Exception) -> None:
        self.errors += 1
        self._tell(f'write {what}', f'bag write failed ({what}): {exc!r}')

    def _tell(self, kind: str, text: str) -> None:
        try:
            self._report(kind, text)
        except Exception:  # noqa: BLE001 - e.g. logging after the context shut down
            print(f'[bag writer] {text}', flush=True)
