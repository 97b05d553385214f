"""The recorder node as a process: every contract topic recorded with exact counts.

A publisher node in this process (its own rclpy context) publishes the contract topics under
/lift plus /clock; the recorder runs as ``python -m segment_lift_ros.nodes.recorder``. Counts
are the publisher's own counts; after every publisher's messages are acknowledged the
recorder is stopped with SIGINT, which must close the bag with nothing lost.
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from segment_lift_ros.bagio import load_metadata, read_run_config
from segment_lift_ros.bagio.metadata import is_transient_local
from segment_lift_ros.tools.bench_recorder import start_recorder, stop_process, wait_until

pytestmark = pytest.mark.ros
TS = get_typestore(Stores.ROS2_JAZZY)
STEP_NS = 10_000_000  # 100 Hz loop


class ContractPublisher:
    """Publishes the contract topics of one lift namespace from its own context."""

    def __init__(self, namespace: str = '/lift') -> None:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.node import Node
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Bool
        from trajectory_msgs.msg import JointTrajectory

        from segment_lift_ros import contract
        self.contract = contract
        self.context = rclpy.Context()
        self.context.init()
        self.node = Node('contract_publisher', namespace=namespace, context=self.context)
        loop, latched = contract.LOOP_QOS, contract.LATCHED_QOS
        self.pubs = {
            contract.PLANT_DISPLACEMENT: self.node.create_publisher(
                JointState, contract.PLANT_DISPLACEMENT, loop),
            contract.FILTERED_DISPLACEMENT: self.node.create_publisher(
                JointState, contract.FILTERED_DISPLACEMENT, loop),
            contract.REFERENCE: self.node.create_publisher(
                JointTrajectory, contract.REFERENCE, loop),
            contract.STATUS: self.node.create_publisher(
                DiagnosticArray, contract.STATUS, latched),
            contract.IN_POSITION: self.node.create_publisher(
                Bool, contract.IN_POSITION, latched),
            contract.CLOCK: self.node.create_publisher(Clock, contract.CLOCK, loop),
        }
        self.counts = {name: 0 for name in self.pubs}
        self._msgs = {'Bool': Bool, 'Clock': Clock, 'DiagnosticArray': DiagnosticArray}

    def absolute(self, name: str) -> str:
        return name if name.startswith('/') else f'{self.node.get_namespace()}/{name}'

    def publish(self, name: str, msg) -> None:
        self.pubs[name].publish(msg)
        self.counts[name] += 1

    def in_position(self, value: bool) -> None:
        self.publish(self.contract.IN_POSITION, self._msgs['Bool'](data=value))

    def step(self, k: int) -> None:
        """One 100 Hz loop step: /clock, raw and filtered displacement; reference at 25 Hz."""
        c = self.contract
        ns = k * STEP_NS
        self.publish(c.CLOCK, self._msgs['Clock'](clock=c.ns_to_stamp(ns)))
        self.publish(c.PLANT_DISPLACEMENT, c.make_joint_state(
            ns, position=[1e-4 * k, 1e-4 * k + 1e-5], effort=[2.0e4, 2.1e4]))
        self.publish(c.FILTERED_DISPLACEMENT, c.make_joint_state(
            ns, position=[1e-4 * k, 1e-4 * k], velocity=[0.01, 0.01]))
        if k % 4 == 0:
            self.publish(c.REFERENCE, c.make_reference(ns, [1e-4 * k] * 2, [0.01] * 2,
                                                       [0.0] * 2))
        if k % 50 == 0:
            msg = self._msgs['DiagnosticArray']()
            msg.header.stamp = c.ns_to_stamp(ns)
            self.publish(c.STATUS, msg)

    def connected(self, skip: tuple[str, ...] = (), clock_subscribers: int = 1) -> bool:
        return all(p.get_subscription_count() >= (clock_subscribers if name == '/clock' else 1)
                   for name, p in self.pubs.items() if name not in skip)

    def wait_acked(self, timeout: float = 10.0) -> bool:
        from rclpy.duration import Duration
        return all(p.wait_for_all_acked(Duration(seconds=timeout)) for p in self.pubs.values())

    def close(self) -> None:
        self.node.destroy_node()
        self.context.try_shutdown()


def run_recording(tmp_path: Path, env: dict, steps: int, params: dict | None = None,
                  unrecorded: tuple[str, ...] = (), clock_subscribers: int = 1,
                  ) -> tuple[Path, dict[str, int]]:
    """Latched in_position before the recorder starts, ``steps`` loop steps, clean stop."""
    bag = tmp_path / 'bag'
    pub = ContractPublisher()
    try:
        pub.in_position(True)  # before the recorder exists: must arrive via transient-local
        rec = start_recorder(bag, params=params, env=env, log=tmp_path / 'recorder.log')
        try:
            assert wait_until(lambda: pub.connected(unrecorded, clock_subscribers), 20.0), \
                (tmp_path / 'recorder.log').read_text()
            for k in range(steps):
                pub.step(k)
                time.sleep(0.002)
            pub.in_position(False)
            assert pub.wait_acked()
        finally:
            assert stop_process(rec) == 0, (tmp_path / 'recorder.log').read_text()
        counts = {pub.absolute(name): n for name, n in pub.counts.items()}
    finally:
        pub.close()
    return bag, counts


def read_both(bag: Path, topics) -> tuple[dict, dict]:
    """Per-topic [(log_ns, message)] from rosbags, and per-topic [(log, publish, msg)] from mcap."""
    by_rosbags: dict[str, list] = {t: [] for t in topics}
    with AnyReader([bag], default_typestore=TS) as reader:
        for conn, log, data in reader.messages():
            if conn.topic in by_rosbags:
                by_rosbags[conn.topic].append((log, reader.deserialize(data, conn.msgtype)))
    by_mcap: dict[str, list] = {t: [] for t in topics}
    for path in sorted(bag.glob('*.mcap')):
        with open(path, 'rb') as stream:
            reader = make_reader(stream, decoder_factories=[DecoderFactory()])
            for _, channel, message, decoded in reader.iter_decoded_messages():
                if channel.topic in by_mcap:
                    by_mcap[channel.topic].append(
                        (message.log_time, message.publish_time, decoded))
    return by_rosbags, by_mcap


@pytest.mark.slow
def test_recorder_process_records_every_contract_topic_with_exact_counts(tmp_path, ros_env):
    params_file = tmp_path / 'segment_lift.yaml'
    params_file.write_text('lift:\n  displacement_filter:\n    ros__parameters:\n'
                           '      spike_threshold: 0.005\n')
    scenario_file = tmp_path / 'sim_20mm_s.yaml'
    scenario_file.write_text('name: sim_20mm_s\nspeed_m_s: 0.02\n')
    steps = 300
    bag, counts = run_recording(tmp_path, ros_env, steps, params={
        'scenario': 'sim_20mm_s', 'scenario_file': str(scenario_file),
        'params_files': [str(params_file)], 'custom_data': ['method=proposed']})
    assert counts['/lift/plant/displacement'] == steps and counts['/lift/in_position'] == 2

    meta = load_metadata(bag)
    recorded = {t.name: t.message_count for t in meta.topics}
    for topic, n in counts.items():
        assert recorded.get(topic) == n, (topic, recorded)
    assert '/rosout' in recorded and '/parameter_events' in recorded
    assert all(t.startswith('/lift/') or t in ('/clock', '/rosout', '/parameter_events')
               for t in recorded)
    assert is_transient_local(meta.topic('/lift/in_position').offered_qos_profiles)
    assert not is_transient_local(meta.topic('/lift/plant/displacement').offered_qos_profiles)
    assert meta.topic('/lift/plant/displacement').type_description_hash.startswith('RIHS01_')

    config = read_run_config(bag)
    assert config['scenario'] == 'sim_20mm_s'
    assert config['scenario_config'] == {'name': 'sim_20mm_s', 'speed_m_s': 0.02}
    assert config['params'] == [yaml.safe_load(params_file.read_text())]
    assert meta.custom_data['params_yaml'] == params_file.read_text()
    assert meta.custom_data['method'] == 'proposed'

    by_rosbags, by_mcap = read_both(bag, counts)
    for topic, n in counts.items():
        assert len(by_rosbags[topic]) == n == len(by_mcap[topic]), topic
    disp = by_rosbags['/lift/plant/displacement']
    positions = np.array([m.position for _, m in disp])
    k = np.arange(steps)
    np.testing.assert_array_equal(positions, np.column_stack([1e-4 * k, 1e-4 * k + 1e-5]))
    assert [list(m.name) for _, m in disp[:1]] == [['left_cylinder', 'right_cylinder']]
    # wall-clock log times, in receive order; publish time = the header stamp
    logs = [log for log, _, _ in by_mcap['/lift/plant/displacement']]
    assert logs == sorted(logs) and logs[0] > 1_600_000_000 * 10**9
    for _, publish, msg in by_mcap['/lift/plant/displacement']:
        assert publish == msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
    assert [m.data for _, m in by_rosbags['/lift/in_position']] == [True, False]
    clock = [m.clock.sec * 10**9 + m.clock.nanosec for _, m in by_rosbags['/clock']]
    assert clock == [j * STEP_NS for j in range(steps)]


@pytest.mark.slow
def test_recorder_with_sim_time_logs_the_last_clock_and_filters_topics(tmp_path, ros_env):
    steps = 200
    bag, counts = run_recording(tmp_path, ros_env, steps, params={
        'use_sim_time': True, 'exclude_regex': 'filtered|^/rosout$|^/parameter_events$'},
        unrecorded=('filtered/displacement',),
        clock_subscribers=2)  # the raw recording one and the recorder's sim-time clock
    meta = load_metadata(bag)
    recorded = {t.name: t.message_count for t in meta.topics}
    assert '/lift/filtered/displacement' not in recorded and '/rosout' not in recorded
    assert recorded['/lift/plant/displacement'] == steps
    assert recorded['/clock'] == steps
    _, by_mcap = read_both(bag, ['/lift/plant/displacement'])
    # /clock(k) is published just before displacement(k), on another topic: the log time is
    # the last /clock the recorder's time source processed when the message arrived — the
    # stamp of step k, unless the two topics' callbacks ran out of order or a sample needed a
    # DDS retransmission; 0 (documented) until its first /clock.
    records = by_mcap['/lift/plant/displacement']
    logs = [log for log, _, _ in records]
    assert logs == sorted(logs)                   # receive order, a sim clock never going back
    assert set(logs) <= {j * STEP_NS for j in range(steps)}  # always a published /clock value
    for _, publish, msg in records:
        assert publish == msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
    # mostly the /clock of the same step: the 2 ms between steps leaves time to process it
    exact = sum(log == publish for log, publish, _ in records)
    assert exact >= 0.8 * steps
    assert meta.starting_time_ns < 10**9  # sim time, not the wall clock


@pytest.fixture
def recorder_node(tmp_path, ros_env):
    """A recorder node in this process (own context, never spun): its parameters only."""
    import rclpy
    from rclpy.parameter import Parameter

    from segment_lift_ros.nodes.recorder import RecorderNode
    context = rclpy.Context()
    context.init()
    node = RecorderNode(context=context, namespace='/lift', parameter_overrides=[
        Parameter('output_dir', value=str(tmp_path / 'bag'))])
    try:
        yield node
    finally:
        node.destroy_node()
        context.try_shutdown()


def test_every_recorder_parameter_has_a_unit_a_range_and_all_but_flush_period_are_fixed():
    from segment_lift_ros.nodes.recorder import PARAMETERS
    for p in PARAMETERS:
        numeric = isinstance(p.default, (int, float)) and not isinstance(p.default, bool)
        assert isinstance(p.unit, str) and (p.unit != '') == numeric, p.name
        assert (p.low is not None and p.high is not None) == numeric, p.name
        assert p.read_only == (p.name != 'flush_period'), p.name


def test_setting_a_fixed_recorder_parameter_is_refused(recorder_node, tmp_path):
    from rclpy.parameter import Parameter
    for name, value in (('output_dir', str(tmp_path / 'elsewhere')), ('queue_depth', 5),
                        ('exclude_regex', 'clock'), ('compression', 'lz4')):
        before = recorder_node.get_parameter(name).value
        (result,) = recorder_node.set_parameters([Parameter(name, value=value)])
        assert not result.successful and 'read-only' in result.reason, (name, result.reason)
        assert recorder_node.get_parameter(name).value == before
    assert recorder_node.describe_parameter('output_dir').read_only
    assert not (tmp_path / 'elsewhere').exists()


def test_flush_period_set_live_reaches_the_bag_writer(recorder_node):
    from rclpy.parameter import Parameter
    (result,) = recorder_node.set_parameters([Parameter('flush_period', value=0.25)])
    assert result.successful
    assert recorder_node._writer.flush_period == 0.25 == recorder_node._writer.bag.flush_period
    (result,) = recorder_node.set_parameters([Parameter('flush_period', value=0.0)])
    assert not result.successful                   # below the range [0.01, 3600] s
    assert recorder_node._writer.bag.flush_period == 0.25
    from segment_lift_ros.nodes.recorder import PARAMETERS
    row = next(p for p in PARAMETERS if p.name == 'flush_period')
    description = recorder_node.describe_parameter('flush_period')
    assert description.description == row.text and not description.read_only
