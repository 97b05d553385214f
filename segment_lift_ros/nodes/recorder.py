"""``recorder``: record the lift namespace to a rosbag2 bag with MCAP storage (docs/design.md §7).

What: every topic under ``namespace`` (default the node's own; ``/`` = every topic) plus
``extra_topics``, narrowed by ``include_regex`` / ``exclude_regex``, hidden topics only with
``include_hidden`` (``bagio.recording.RecordingScope``), discovered every ``discovery_period``
s on a steady timer (so under ``use_sim_time`` before any ``/clock``) and subscribed once it
has a publisher.

How: ``raw=True`` subscriptions (the exact CDR wire bytes, docs/design.md §8), keep-last
``queue_depth``, reliable and transient-local only when every publisher is
(``bagio.recording.adapted_policy``). A callback hands ``(topic, log time, bytes)`` to a
``bagio.recording.RecordingWriter`` (its own thread writes the bag); log time = this node's
clock at reception (sim time under ``use_sim_time``, 0 before the first ``/clock``).

Ready: with ``progress_topic`` set, a first progress message (stamp 0) goes out once
``progress_source`` and every ``ready_topics`` entry (the loop's per-step topics) are
subscribed and every reader has matched its writers, at two discovery looks in a row; a
lockstep plant pacing on ``progress_topic`` starts only then (docs/contract.md §6.1).

Crash safety: ``metadata.yaml`` is written at start; a chunk reaches the disk at least every
``flush_period`` s (the one live parameter); after a SIGKILL ``segment-lift recover BAG``
restores the bag; SIGINT/SIGTERM close it cleanly. The run's configuration is stored in
``custom_data`` and in the MCAP Metadata record ``segment_lift_run``.
"""
from __future__ import annotations

from contextlib import suppress

from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks, UnsupportedEventTypeError
from rclpy.node import Node
from std_msgs.msg import Header

from segment_lift_ros.bagio import msgdefs
from segment_lift_ros.bagio.recorder_params import PARAMETERS, open_bag, topics_of
from segment_lift_ros.bagio.recording import (RecordingWriter, adapted_policy, describe_topic,
                                              single_type)
from segment_lift_ros.contract import LATCHED_QOS, qos_profile
from segment_lift_ros.names import PROGRESS_READY, QosSpec
from segment_lift_ros.nodes._recording_io import drain, log, recording_callback
from segment_lift_ros.nodes._runtime import ProblemLog, declare_table, run_node

__all__ = ['PARAMETERS', 'RecorderNode', 'main']


class RecorderNode(Node):
    """Records the lift namespace to an MCAP rosbag2 bag; see the module docstring."""

    def __init__(self, **kwargs) -> None:
        super().__init__('recorder', **kwargs)
        p = declare_table(self, PARAMETERS)
        self.topics = topics_of(p, self.get_namespace())
        self.scope = self.topics.scope
        self._depth = p['queue_depth']
        self._writer = RecordingWriter(open_bag(p), ProblemLog(self).report)
        self.output_dir = self._writer.path
        self._closed = False
        self._progress_pub = None
        self._matched: dict[str, int | None] = {}   # topic -> writers its reader matched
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
        try:
            topics = self.get_topic_names_and_types()
        except Exception as exc:  # noqa: BLE001 - context shutting down
            self.get_logger().debug(f'discovery failed: {exc}')
            return
        for name, types in self.topics.new(topics):
            try:
                self._subscribe(name, types)
            except Exception as exc:  # noqa: BLE001 - one bad topic never stops recording
                ready = self.topics.refuse(name)
                self.get_logger().error(f'not recording {name}: {exc}' + (
                    ' (no longer waited for before the ready announcement)' if ready else ''))
        self._announce_ready()

    def _announce_ready(self) -> None:
        """Once the ready topics are subscribed and every subscription has matched its
        publishers, at two discovery looks in a row (``RecordingTopics.announce_now``),
        publish a first (latched) progress message, stamp 0: a lockstep plant pacing on this
        topic takes its step 0 only then, so the bag starts at the first step of every topic
        (a topic subscribed after the loop started lost its first steps)."""
        if self.topics.announce_now(self._matched_count, self.count_publishers):
            self._progress_pub.publish(Header(frame_id=PROGRESS_READY))

    def _subscribe(self, name: str, types: list[str]) -> None:
        type_name = single_type(types)
        publishers = self.get_publishers_info_by_topic(name)
        if not publishers:
            return  # only subscribers so far: wait for a publisher (its QoS matters)
        offers = [info.qos_profile for info in publishers]
        entry = describe_topic(type_name, offers, str(publishers[0].topic_type_hash))
        message_class = msgdefs.message_class(type_name)     # before the bag lists the topic
        self._writer.add_topic(name, *entry)
        qos = qos_profile(QosSpec(self._depth, *adapted_policy(offers)))
        try:
            subscription = self.create_subscription(
                message_class, name, self._callback(name), qos, raw=True,
                event_callbacks=SubscriptionEventCallbacks(matched=self._on_matched(name)))
        except UnsupportedEventTypeError:     # an RMW without the matched event
            subscription = self.create_subscription(message_class, name, self._callback(name),
                                                    qos, raw=True)
            self._matched[name] = None        # its reader's own matched count is asked
        self.topics.subscribed[name] = subscription
        self.get_logger().info(f'recording {name} [{type_name}] '
                               f'{qos.reliability.name.lower()}/{qos.durability.name.lower()}')

    def _matched_count(self, name: str) -> int:
        """Writers the reader of ``name`` has matched: the matched event's count, or the
        reader's matched count where the RMW has no such event."""
        count = self._matched.get(name, 0)
        return self.topics.subscribed[name].get_publisher_count() if count is None else count

    def _on_matched(self, name: str):
        def on_matched(status) -> None:         # the DDS reader's matched writers
            self._matched[name] = status.current_count
        return on_matched

    def _callback(self, name: str):
        progress = (self._progress_pub.publish if name == self.topics.progress_source
                    else None)
        return recording_callback(name, self._writer.write, self.get_clock().now, progress)

    def close(self, timeout: float = 60.0) -> None:
        """Stop recording, write the remaining queue, close the bag. Idempotent."""
        if self._closed:
            return
        self._closed = True
        with suppress(Exception):
            self._timer.cancel()
        drained = drain(self.topics.subscribed, self._depth, self._writer.write)
        for sub in list(self.topics.subscribed.values()):
            with suppress(Exception):
                self.destroy_subscription(sub)
        if self._writer.close(timeout):
            log(self, 'info', self._writer.summary(drained))
        else:
            log(self, 'error', f'bag writer did not finish within {timeout} s; run '
                f'`segment-lift recover {self.output_dir}`')

    def destroy_node(self) -> None:
        self.close()
        super().destroy_node()


def main(args=None) -> int:
    return run_node(RecorderNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
