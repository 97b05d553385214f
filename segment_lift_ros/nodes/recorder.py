"""``recorder``: record the lift namespace to a rosbag2 bag with MCAP storage (docs/design.md §7).

What: the :class:`~segment_lift_ros.bagio.recording.RecordingScope` of the parameters —
every topic under ``namespace`` (default the node's own, ``/lift`` in the root namespace;
``/`` = every topic) plus ``extra_topics``, narrowed by ``include_regex``/``exclude_regex``,
hidden topics only with ``include_hidden``. Topics are discovered every ``discovery_period``
s on a steady (wall) timer, so discovery runs under ``use_sim_time`` before any ``/clock``;
a topic is subscribed once it has a publisher.

How: ``raw=True`` subscriptions — the exact CDR wire bytes (``serialize_message()`` would add
bytes, docs/design.md §8) — with QoS adapted to the offers as rosbag2 does: reliable if every
publisher is, transient-local if every publisher is (a latched topic is recorded latched, its
last value in the bag even when published before the recorder started), keep-last
``queue_depth``. A callback only hands ``(topic, log time, bytes)`` to a
:class:`~segment_lift_ros.bagio.recording.RecordingWriter` (its own thread writes the bag).
Log time = this node's clock at reception: sim time under ``use_sim_time``, as ``ros2 bag
record --use-sim-time``, 0 before the first ``/clock`` (a lockstep run starts at 0).

Crash safety: ``metadata.yaml`` is written at start; a chunk reaches the disk at least every
``flush_period`` s (the one parameter that can be set live); after a SIGKILL ``segment-lift
recover BAG`` restores a valid bag; SIGINT/SIGTERM close it cleanly, with what DDS still held.
The run's configuration (scenario, params files and their YAML, ``custom_data`` entries) is
stored in ``custom_data`` and in the MCAP Metadata record ``segment_lift_run``.
"""
from __future__ import annotations

from contextlib import suppress

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Header

from segment_lift_ros import names
from segment_lift_ros.bagio import msgdefs
from segment_lift_ros.bagio.recording import (RecordingScope, RecordingWriter,
                                              offered_qos_profiles, open_run_bag)
from segment_lift_ros.contract import LATCHED_QOS
from segment_lift_ros.nodes._runtime import Param, ProblemLog, declare_table, run_node


def _fixed(*args, **kwargs) -> Param:
    """A parameter read once at start (``ros2 param set`` refuses it)."""
    return Param(*args, **kwargs, read_only=True)


# Every parameter but flush_period is fixed at start: the bag, its options and the topic
# scope exist from the first message on.
PARAMETERS = (
    _fixed('output_dir', '', "bag directory to create (must not exist); '' = "
           'bags/<scenario>_<YYYYmmdd-HHMMSS> under the working directory'),
    _fixed('scenario', '', 'scenario name, stored in custom_data'),
    _fixed('scenario_file', '', 'scenario YAML path; its content is embedded in the bag'),
    _fixed('params_files', [''], 'params YAML paths; their contents are embedded in the bag '
           '(empty strings ignored)'),
    _fixed('custom_data', [''], "extra custom_data entries 'key=value' (e.g. method=proposed)"),
    _fixed('namespace', '', "namespace to record; '' = this node's namespace "
           f"({names.DEFAULT_NAMESPACE} when that is '/'), '/' = every topic"),
    _fixed('extra_topics', list(names.GLOBAL_RECORDED_TOPICS), 'absolute topics recorded too'),
    _fixed('include_regex', '', "record only topics this regex finds in the name ('' = all)"),
    _fixed('exclude_regex', '', "never record topics this regex finds ('' = none)"),
    _fixed('include_hidden', False, 'also record hidden topics (a name part starting _)'),
    _fixed('split_size_bytes', 0, 'start a new .mcap before it exceeds this size (0 = never)',
           'B', 0, 2**62),
    _fixed('split_duration_s', 0.0, 'start a new .mcap after this much log time (0 = never)',
           's', 0.0, 1e9),
    _fixed('compression', 'zstd', 'MCAP chunk compression: zstd, lz4 or none'),
    _fixed('chunk_size_bytes', 1 << 20, 'uncompressed chunk size', 'B', 1024, 1 << 30),
    Param('flush_period', 1.0, 'a pending chunk is written at least this often (set live: '
          'from the next check on)', 's', 0.01, 3600.0),
    _fixed('discovery_period', 0.5, 'topic discovery period (steady clock)', 's', 0.05, 60.0),
    _fixed('queue_depth', 1000, 'keep-last depth of each recording subscription, messages',
           '-', 1, 1000000),
    _fixed('fsync', False, 'fsync every chunk (survives power loss; slower)'),
    _fixed('progress_topic', names.RECORDER_PROGRESS, 'std_msgs/Header with the stamp of the '
           'latest progress_source message received; a lockstep plant paces itself on it so '
           "a busy recorder never loses messages ('' = off)"),
    _fixed('progress_source', names.PLANT_DISPLACEMENT, 'topic (relative to the recording '
           'namespace) whose stamps progress_topic reports'),
)


def adapted_qos(offers: list[QoSProfile], depth: int) -> QoSProfile:
    """Subscription QoS compatible with every offer (rosbag2's adapt_request_to_offers)."""
    reliable = bool(offers) and all(q.reliability == ReliabilityPolicy.RELIABLE for q in offers)
    latched = bool(offers) and all(
        q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offers)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=(ReliabilityPolicy.RELIABLE if reliable
                                   else ReliabilityPolicy.BEST_EFFORT),
                      durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                                  else DurabilityPolicy.VOLATILE))


class RecorderNode(Node):
    """Records the lift namespace to an MCAP rosbag2 bag; see the module docstring."""

    def __init__(self, **kwargs) -> None:
        super().__init__('recorder', **kwargs)
        p = declare_table(self, PARAMETERS)
        self.scope = RecordingScope.from_options(
            p['namespace'], self.get_namespace(), p['extra_topics'], p['include_regex'],
            p['exclude_regex'], p['include_hidden'])
        self._depth = p['queue_depth']
        bag = open_run_bag(p['output_dir'], p['scenario'], p['scenario_file'],
                           p['params_files'], p['custom_data'], compression=p['compression'],
                           chunk_size=p['chunk_size_bytes'], flush_period=p['flush_period'],
                           split_size_bytes=p['split_size_bytes'],
                           split_duration_s=p['split_duration_s'], fsync=p['fsync'])
        self._writer = RecordingWriter(bag, ProblemLog(self).report)
        self.output_dir = self._writer.path
        self._subscriptions_by_topic: dict[str, object] = {}
        self._ignored: set[str] = set()
        self._closed = False
        self._ready_sent = False
        self._progress_pub = None
        self._progress_source = names.topic_name(self.scope.namespace, p['progress_source'])
        if p['progress_topic']:   # latched: a plant that matches late gets the last value
            self._progress_pub = self.create_publisher(Header, p['progress_topic'], LATCHED_QOS)
        self.add_post_set_parameters_callback(self._on_parameters_set)
        self._discover()
        self._timer = self.create_timer(p['discovery_period'], self._discover,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f'recording {self.scope.namespace} '
                               f'(+{sorted(self.scope.extra)}) to {self.output_dir}')

    def _on_parameters_set(self, parameters) -> None:
        for parameter in parameters:
            if parameter.name == 'flush_period':
                self._writer.flush_period = parameter.value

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
            if name in self._subscriptions_by_topic or name in self._ignored \
                    or not self.scope.wants(name):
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
        subs = self._subscriptions_by_topic
        if self._progress_pub is None or self._ready_sent or self._progress_source not in subs \
                or any(s.get_publisher_count() < 1 for s in subs.values()):
            return
        self._progress_pub.publish(Header(frame_id='ready'))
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
        definition, cls = msgdefs.message_definition(type_name), msgdefs.message_class(type_name)
        self._writer.add_topic(name, type_name, offered_qos_profiles(offers), digest, definition)
        qos = adapted_qos(offers, self._depth)
        self._subscriptions_by_topic[name] = self.create_subscription(
            cls, name, self._callback(name), qos, raw=True)
        self.get_logger().info(f'recording {name} [{type_name}] '
                               f'{qos.reliability.name.lower()}/{qos.durability.name.lower()}')

    def _callback(self, name: str):
        write, now = self._writer.write, self.get_clock().now
        if name != self._progress_source or self._progress_pub is None:
            return lambda data: write(name, now().nanoseconds, data)
        publish, stamp_of = self._progress_pub.publish, msgdefs.header_stamp_ns

        def on_progress_source(data: bytes) -> None:
            write(name, now().nanoseconds, data)
            stamp = stamp_of(data)
            if stamp is not None:
                msg = Header()
                msg.stamp.sec, msg.stamp.nanosec = divmod(stamp, 1_000_000_000)
                publish(msg)
        return on_progress_source

    def close(self, timeout: float = 60.0) -> None:
        """Stop recording, write the remaining queue, close the bag. Idempotent."""
        if self._closed:
            return
        self._closed = True
        with suppress(Exception):
            self._timer.cancel()
        drained = self._drain()
        for sub in list(self._subscriptions_by_topic.values()):
            with suppress(Exception):
                self.destroy_subscription(sub)
        if not self._writer.close(timeout):
            self._log('error', f'bag writer did not finish within {timeout} s; run '
                      f'`segment-lift recover {self.output_dir}`')
            return
        errors = self._writer.errors
        self._log('info', f'closed {self.output_dir}: {self._writer.written} messages on '
                  f'{len(self._writer.bag.topics)} topics ({drained} taken at shutdown)'
                  + (f', {errors} write errors' if errors else ''))

    def _drain(self) -> int:
        """Take what the DDS queues still hold (delivered, not yet called back) into the bag:
        a shutdown stops the executor with such messages already acknowledged."""
        count = 0
        for name, sub in self._subscriptions_by_topic.items():
            for _ in range(self._depth + 1):
                try:
                    with sub.handle:
                        taken = sub.handle.take_message(sub.msg_type, sub.raw)
                except Exception:  # noqa: BLE001 - handle gone or context shut down
                    break
                if taken is None:
                    break
                try:
                    sub.callback(taken[0])
                except Exception:  # noqa: BLE001 - clock unusable after shutdown
                    self._writer.write(name, 0, taken[0])
                count += 1
        return count

    def _log(self, level: str, text: str) -> None:
        try:
            getattr(self.get_logger(), level)(text)
        except Exception:  # noqa: BLE001 - logging after the context shut down
            print(f'[recorder] {text}', flush=True)

    def destroy_node(self) -> None:
        self.close()
        super().destroy_node()


def main(args=None) -> int:
    return run_node(RecorderNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
