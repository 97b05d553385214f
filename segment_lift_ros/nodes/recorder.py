"""``recorder``: record every topic of the lift namespace to a rosbag2 bag with MCAP storage.

What is recorded: every topic under the recording namespace (parameter ``namespace``; default
the node's own namespace, ``/lift`` when the node runs in the root namespace, ``/`` = every
topic) plus ``extra_topics`` (default ``/clock``, ``/rosout``, ``/parameter_events``),
narrowed by ``include_regex`` (must match somewhere in the name, when set) and
``exclude_regex`` (must not). Hidden topics (a name part starting with ``_``) are left out
unless ``include_hidden``. Topics are discovered every ``discovery_period`` seconds on a
steady (wall) timer, so discovery runs under ``use_sim_time`` before any ``/clock`` too; a
topic is subscribed once it has a publisher.

How: subscriptions are ``raw=True`` — the bytes handed over are the exact CDR wire bytes
(``serialize_message()`` would add bytes here, DESIGN §8) — with QoS adapted to the offers as
rosbag2 does: reliable if every publisher is reliable, transient-local if every publisher is
(a latched topic is recorded latched, so its last value is in the bag even when published
before the recorder started), keep-last ``queue_depth``. The callback only appends
``(topic, log time, bytes)`` to a queue; a writer thread owns the :class:`BagWriter`, parses
the header stamp and writes, so disk stalls never block the executor and no message can
crash the node (a failing write is counted and logged once per topic).

Times: log time = this node's clock when the message is received — sim time under
``use_sim_time``, as ``ros2 bag record --use-sim-time``. Before the first ``/clock`` that
clock reads 0, and such messages are logged at 0 (a lockstep run's sim time starts at 0, so
the order is kept). Publish time = the header stamp read from the CDR bytes when the type's
first field is a ``std_msgs/Header`` (int32 sec, uint32 nanosec after the 4-byte
encapsulation), else the log time.

Crash safety (see :mod:`segment_lift_ros.bagio.writer`): ``metadata.yaml`` is written at
start; a chunk reaches the disk at least every ``flush_period`` seconds; after a SIGKILL
``segment-lift recover BAG`` restores a valid bag. SIGINT/SIGTERM close the bag cleanly.

The run's configuration (``scenario``, ``scenario_file``, ``params_files`` and the YAML of
those files, plus ``custom_data`` entries ``key=value``) is stored in ``metadata.yaml``
``custom_data`` and in the MCAP Metadata record ``segment_lift_run``.
"""
from __future__ import annotations

import re
import threading
import time
from collections import deque
from pathlib import Path

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Header

from segment_lift_ros.bagio import msgdefs
from segment_lift_ros.bagio.metadata import (RUN_CONFIG_RECORD, dump_qos_profiles,
                                             ns_to_qos_time, run_config_data)
from segment_lift_ros.bagio.writer import COMPRESSIONS, BagWriter
from segment_lift_ros import names
from segment_lift_ros.contract import LATCHED_QOS
from segment_lift_ros.nodes import _runtime

_REGISTER = object()  # queue marker: register a topic with the writer
_IDLE_SLEEP_S = 0.005


def qos_to_dict(qos: QoSProfile) -> dict:
    """An rclpy QoS profile as rosbag2 v9 serialises an offered profile."""
    return {'history': qos.history.name.lower(), 'depth': int(qos.depth),
            'reliability': qos.reliability.name.lower(),
            'durability': qos.durability.name.lower(),
            'deadline': ns_to_qos_time(qos.deadline.nanoseconds),
            'lifespan': ns_to_qos_time(qos.lifespan.nanoseconds),
            'liveliness': qos.liveliness.name.lower(),
            'liveliness_lease_duration': ns_to_qos_time(
                qos.liveliness_lease_duration.nanoseconds),
            'avoid_ros_namespace_conventions': bool(qos.avoid_ros_namespace_conventions)}


def adapted_qos(offers: list[QoSProfile], depth: int) -> QoSProfile:
    """Subscription QoS compatible with every offer (rosbag2's adapt_request_to_offers)."""
    reliable = bool(offers) and all(
        q.reliability == ReliabilityPolicy.RELIABLE for q in offers)
    latched = bool(offers) and all(
        q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offers)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=(ReliabilityPolicy.RELIABLE if reliable
                                   else ReliabilityPolicy.BEST_EFFORT),
                      durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                                  else DurabilityPolicy.VOLATILE))


def default_output_dir(scenario: str) -> Path:
    stamp = time.strftime('%Y%m%d-%H%M%S')
    return Path('bags') / f'{scenario or "run"}_{stamp}'


class RecorderNode(Node):
    """Records the lift namespace to an MCAP rosbag2 bag; see the module docstring."""

    def __init__(self, **kwargs) -> None:
        super().__init__('recorder', **kwargs)
        p = _runtime.declare_many(self, [
            ('output_dir', '', 'bag directory to create (must not exist); '
             "'' = bags/<scenario>_<YYYYmmdd-HHMMSS> under the working directory"),
            ('scenario', '', 'scenario name, stored in custom_data'),
            ('scenario_file', '', 'scenario YAML path; its content is embedded in the bag'),
            ('params_files', [''], 'params YAML paths; their contents are embedded in the '
             "bag (empty strings ignored)"),
            ('custom_data', [''], "extra custom_data entries 'key=value' (e.g. method=proposed)"),
            ('namespace', '', "namespace to record; '' = this node's namespace "
             f"({names.DEFAULT_NAMESPACE} when that is '/'), '/' = every topic"),
            ('extra_topics', list(names.GLOBAL_RECORDED_TOPICS),
             'absolute topics recorded as well'),
            ('include_regex', '', "record only topics this regex finds in the name ('' = all)"),
            ('exclude_regex', '', "never record topics this regex finds ('' = none)"),
            ('include_hidden', False, 'also record hidden topics (a name part starting _)'),
            ('split_size_bytes', 0, 'start a new .mcap before it exceeds this size, bytes '
             '(0 = never)', 0, 2**62),
            ('split_duration_s', 0.0, 'start a new .mcap after this much log time, s '
             '(0 = never)', 0.0, 1e9),
            ('compression', 'zstd', 'MCAP chunk compression: zstd, lz4 or none'),
            ('chunk_size_bytes', 1 << 20, 'uncompressed chunk size, bytes', 1024, 1 << 30),
            ('flush_period', 1.0, 'a pending chunk is written at least this often, s',
             0.01, 3600.0),
            ('discovery_period', 0.5, 'topic discovery period (steady clock), s', 0.05, 60.0),
            ('queue_depth', 1000, 'keep-last depth of each recording subscription, messages',
             1, 1000000),
            ('fsync', False, 'fsync every chunk (survives power loss; slower)'),
            ('progress_topic', names.RECORDER_PROGRESS, "std_msgs/Header with the stamp of the "
             "latest progress_source message received; a lockstep plant paces itself on it "
             "so a busy recorder never loses messages ('' = off)"),
            ('progress_source', names.PLANT_DISPLACEMENT, 'topic (relative to the recording '
             'namespace) whose stamps progress_topic reports'),
        ])
        if p['compression'] not in COMPRESSIONS:
            raise ValueError(f"compression must be one of {sorted(COMPRESSIONS)}, "
                             f"got {p['compression']!r}")
        namespace = p['namespace'] or self.get_namespace()
        if namespace == '/' and not p['namespace']:
            namespace = names.DEFAULT_NAMESPACE
        self._namespace = namespace.rstrip('/') or '/'
        self._extra = {t for t in p['extra_topics'] if t}
        self._include = re.compile(p['include_regex']) if p['include_regex'] else None
        self._exclude = re.compile(p['exclude_regex']) if p['exclude_regex'] else None
        self._include_hidden = p['include_hidden']
        self._depth = p['queue_depth']

        custom = run_config_data(p['scenario'], p['scenario_file'] or None,
                                 [f for f in p['params_files'] if f])
        for item in p['custom_data']:
            if not item:
                continue
            key, sep, value = item.partition('=')
            if not sep or not key:
                raise ValueError(f"custom_data entries must be 'key=value', got {item!r}")
            custom[key.strip()] = value
        output = Path(p['output_dir']) if p['output_dir'] else default_output_dir(
            p['scenario'])
        self._writer = BagWriter(output, compression=p['compression'],
                                 chunk_size=p['chunk_size_bytes'],
                                 flush_period=p['flush_period'],
                                 split_size_bytes=p['split_size_bytes'],
                                 split_duration_s=p['split_duration_s'],
                                 custom_data=custom, fsync=p['fsync'])
        self._writer.add_metadata_record(RUN_CONFIG_RECORD, custom)
        self.output_dir = self._writer.path

        self._queue: deque = deque()
        self._subscriptions_by_topic: dict[str, object] = {}
        self._header_topics: set[str] = set()
        self._ignored: set[str] = set()
        self._write_errors: dict[str, int] = {}
        self._written = 0
        self._stopping = False
        self._closed = False
        self._queue_warned = False
        self._thread = threading.Thread(target=self._write_loop, name='bag-writer',
                                        daemon=True)
        self._thread.start()
        self._progress_pub = None
        self._progress_source = ''
        self._ready_sent = False
        if p['progress_topic']:
            # latched: a plant that matches late still gets the last acknowledgement
            self._progress_pub = self.create_publisher(Header, p['progress_topic'], LATCHED_QOS)
            self._progress_source = names.topic_name(self._namespace, p['progress_source'])
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._discover()
        self._timer = self.create_timer(p['discovery_period'], self._discover,
                                        clock=self._steady)
        self.get_logger().info(
            f'recording {self._namespace} (+{sorted(self._extra)}) to {self.output_dir}')

    # --- discovery --------------------------------------------------------------------

    @property
    def recorded_topics(self) -> list[str]:
        return sorted(self._subscriptions_by_topic)

    def wants(self, topic: str) -> bool:
        """Whether ``topic`` is in the recording scope (namespace/extra, regexes, hidden)."""
        in_scope = topic in self._extra or self._namespace == '/' or \
            topic.startswith(self._namespace + '/')
        if not in_scope:
            return False
        if not self._include_hidden and topic not in self._extra and \
                any(part.startswith('_') for part in topic.split('/')):
            return False
        if self._include is not None and not self._include.search(topic):
            return False
        if self._exclude is not None and self._exclude.search(topic):
            return False
        return True

    def _discover(self) -> None:
        if self._closed:
            return
        self._announce_ready()
        try:
            topics = self.get_topic_names_and_types()
        except Exception as exc:  # noqa: BLE001 - context shutting down
            self.get_logger().debug(f'discovery failed: {exc}')
            return
        for name, types in topics:
            if name in self._subscriptions_by_topic or name in self._ignored:
                continue
            if not self.wants(name):
                continue
            try:
                self._subscribe(name, types)
            except Exception as exc:  # noqa: BLE001 - one bad topic never stops recording
                self._ignored.add(name)
                self.get_logger().error(f'not recording {name}: {exc}')

    def _announce_ready(self) -> None:
        """Once every recording subscription has matched its publishers, publish a first
        (latched) progress message, stamp 0: a lockstep plant pacing on this topic takes its
        step 0 only then, so the bag starts at the first step of every topic."""
        if self._progress_pub is None or self._ready_sent:
            return
        subs = self._subscriptions_by_topic
        if self._progress_source not in subs or any(
                s.get_publisher_count() < 1 for s in subs.values()):
            return
        msg = Header()
        msg.frame_id = 'ready'
        self._progress_pub.publish(msg)
        self._ready_sent = True

    def _subscribe(self, name: str, types: list[str]) -> None:
        if len(types) != 1:
            raise ValueError(f'topic has several types {types}; rosbag2 records one per topic')
        type_name = msgdefs.normalize_type(types[0])
        publishers = self.get_publishers_info_by_topic(name)
        if not publishers:
            return  # only subscribers so far: wait for a publisher (its QoS matters)
        offers = [info.qos_profile for info in publishers]
        digest = str(publishers[0].topic_type_hash)
        if not digest.startswith('RIHS'):
            digest = msgdefs.type_hash(type_name)
        definition = msgdefs.message_definition(type_name)
        cls = msgdefs.message_class(type_name)
        self._queue.append((_REGISTER, name, (type_name, dump_qos_profiles(
            [qos_to_dict(q) for q in offers]), digest, definition)))
        if msgdefs.starts_with_header(type_name):
            self._header_topics.add(name)
        qos = adapted_qos(offers, self._depth)
        self._subscriptions_by_topic[name] = self.create_subscription(
            cls, name, self._make_callback(name), qos, raw=True)
        self.get_logger().info(
            f'recording {name} [{type_name}] '
            f'{qos.reliability.name.lower()}/{qos.durability.name.lower()}')

    def _make_callback(self, name: str):
        append = self._queue.append
        now = self.get_clock().now
        if name == self._progress_source and self._progress_pub is not None:
            publish, header = self._progress_pub.publish, Header
            stamp_of = msgdefs.header_stamp_ns

            def on_source_message(data: bytes) -> None:
                append((name, now().nanoseconds, data))
                stamp = stamp_of(data)
                if stamp is not None:
                    msg = header()
                    msg.stamp.sec, msg.stamp.nanosec = divmod(stamp, 1_000_000_000)
                    publish(msg)
            return on_source_message

        def on_message(data: bytes) -> None:
            append((name, now().nanoseconds, data))
        return on_message

    # --- writer thread ----------------------------------------------------------------

    def _write_loop(self) -> None:
        writer = self._writer
        queue = self._queue
        headers = self._header_topics
        stamp = msgdefs.header_stamp_ns
        while True:
            try:
                name, log_ns, data = queue.popleft()
            except IndexError:
                if self._stopping:
                    break
                self._guard('flush', writer.poll)
                time.sleep(_IDLE_SLEEP_S)
                continue
            if name is _REGISTER:
                topic, (type_name, qos, digest, definition) = log_ns, data
                self._guard(topic, lambda: writer.add_topic(
                    topic, type_name, offered_qos_profiles=qos, type_description_hash=digest,
                    message_definition=definition))
                continue
            try:
                writer.write(name, data, log_ns, stamp(data) if name in headers else None)
                self._written += 1
            except Exception as exc:  # noqa: BLE001 - never let one message stop the recorder
                self._note_error(name, exc)
            if not self._queue_warned and len(queue) > 100_000:
                self._queue_warned = True
                self._log('warn', f'writer is {len(queue)} messages behind')
        self._guard('close', writer.close)

    def _guard(self, what: str, action) -> None:
        try:
            action()
        except Exception as exc:  # noqa: BLE001
            self._note_error(what, exc)

    def _note_error(self, what: str, exc: Exception) -> None:
        count = self._write_errors.get(what, 0)
        self._write_errors[what] = count + 1
        if count == 0:
            self._log('error', f'bag write failed ({what}): {exc!r}; further errors counted')

    def _log(self, level: str, text: str) -> None:
        try:
            getattr(self.get_logger(), level)(text)
        except Exception:  # noqa: BLE001 - logging after shutdown
            print(f'[recorder] {text}', flush=True)

    # --- shutdown ---------------------------------------------------------------------

    def close(self, timeout: float = 60.0) -> None:
        """Stop recording, write the remaining queue, close the bag. Idempotent."""
        if self._closed:
            return
        self._closed = True
        try:
            self._timer.cancel()
        except Exception:  # noqa: BLE001
            pass
        drained = self._drain()
        for sub in list(self._subscriptions_by_topic.values()):
            try:
                self.destroy_subscription(sub)
            except Exception:  # noqa: BLE001
                pass
        self._stopping = True
        self._thread.join(timeout)
        if self._thread.is_alive():
            self._log('error', f'bag writer did not finish within {timeout} s; run '
                      f'`segment-lift recover {self.output_dir}`')
            return
        errors = sum(self._write_errors.values())
        self._log('info', f'closed {self.output_dir}: {self._written} messages on '
                  f'{len(self._writer.topics)} topics ({drained} taken at shutdown)'
                  + (f', {errors} write errors' if errors else ''))

    def _drain(self) -> int:
        """Take what the DDS queues still hold (delivered, not yet called back) into the bag.

        A shutdown (Ctrl-C, SIGTERM) stops the executor with messages already received and
        acknowledged but not yet handed to a callback; without this they would be lost.
        """
        count = 0
        for name, sub in self._subscriptions_by_topic.items():
            callback = sub.callback
            for _ in range(self._depth + 1):
                try:
                    with sub.handle:
                        taken = sub.handle.take_message(sub.msg_type, sub.raw)
                except Exception:  # noqa: BLE001 - handle gone or context shut down
                    break
                if taken is None:
                    break
                try:
                    callback(taken[0])
                except Exception:  # noqa: BLE001 - clock unusable after shutdown
                    self._queue.append((name, 0, taken[0]))
                count += 1
        return count

    def destroy_node(self) -> None:
        self.close()
        super().destroy_node()


def main(args=None) -> int:
    return _runtime.run_node(RecorderNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
