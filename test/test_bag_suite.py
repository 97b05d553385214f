"""A recorded lockstep run read back by two independent readers, and replayed into a filter."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

pytestmark = [pytest.mark.ros, pytest.mark.slow]

CONTRACT_TOPICS = ('plant/displacement', 'filtered/displacement', 'reference',
                   'left/control_effort', 'right/control_effort', 'valve_command', 'state',
                   'status', 'in_position')


@pytest.fixture(scope='module')
def recorded_run(tmp_path_factory):
    import os
    from conftest import fresh_domain_id
    os.environ['ROS_DOMAIN_ID'] = str(fresh_domain_id())
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    from segment_lift_ros.tools.launcher import RunConfig, run
    from segment_lift_ros.tools.scenario import load_scenario
    bag = tmp_path_factory.mktemp('bags') / 'short_lift'
    run(RunConfig(scenario=load_scenario('short_lift'), single_process=True, bag_dir=bag, seed=5))
    return bag


def _rosbags_messages(bag: Path):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore
    out: dict[str, list] = {}
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        for connection, _, raw in reader.messages():
            out.setdefault(connection.topic, []).append(reader.deserialize(raw, connection.msgtype))
    return out


def _mcap_messages(bag: Path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    out: dict[str, list] = {}
    for path in sorted(bag.glob('*.mcap')):
        with open(path, 'rb') as stream:
            reader = make_reader(stream, decoder_factories=[DecoderFactory()])
            header = reader.get_header()
            assert header.profile == 'ros2'
            for schema, channel, _, decoded in reader.iter_decoded_messages():
                assert schema.encoding == 'ros2msg' and channel.message_encoding == 'cdr'
                out.setdefault(channel.topic, []).append(decoded)
    return out


def test_every_contract_topic_reads_back_identically_with_rosbags_and_mcap(recorded_run):
    meta = yaml.safe_load((recorded_run / 'metadata.yaml').read_text())[
        'rosbag2_bagfile_information']
    counts = {t['topic_metadata']['name']: t['message_count']
              for t in meta['topics_with_message_count']}
    assert meta['storage_identifier'] == 'mcap'
    by_rosbags, by_mcap = _rosbags_messages(recorded_run), _mcap_messages(recorded_run)
    for topic in CONTRACT_TOPICS + ('plant/true_displacement',):
        name = f'/lift/{topic}'
        assert name in counts, name
        assert len(by_rosbags[name]) == len(by_mcap[name]) == counts[name] > 0, name
    assert counts['/clock'] > 0
    # 6 s at 100 Hz, recorded from t = 0: every step of the loop is in the bag
    assert counts['/lift/plant/displacement'] == 601
    assert counts['/lift/valve_command'] in (600, 601)      # the last may race the shutdown
    # the values are the published ones: both readers agree field by field
    for a, b in zip(by_rosbags['/lift/valve_command'], by_mcap['/lift/valve_command']):
        assert list(a.name) == list(b.name) == ['left_cylinder', 'right_cylinder']
        assert np.array_equal(a.effort, b.effort)
        assert (a.header.stamp.sec, a.header.stamp.nanosec) == (b.header.stamp.sec,
                                                                b.header.stamp.nanosec)
    final = by_rosbags['/lift/plant/true_displacement'][-1]
    assert np.allclose(final.position, [0.02, 0.02], atol=1e-3)   # the lift happened
    reference = by_mcap['/lift/reference'][-1]
    assert list(reference.points[0].positions) == pytest.approx([0.02, 0.02], abs=1e-9)
    assert [m.data for m in by_rosbags['/lift/in_position']] == \
        [m.data for m in by_mcap['/lift/in_position']]
    levels = {s.level for m in by_mcap['/lift/status'] for s in m.status}
    assert levels <= {0, 1}                      # OK/WARN only: no fault during the run


def test_run_configuration_is_stored_in_the_bag(recorded_run):
    meta = yaml.safe_load((recorded_run / 'metadata.yaml').read_text())[
        'rosbag2_bagfile_information']
    custom = meta.get('custom_data') or {}
    assert custom.get('scenario') == 'short_lift'
    assert custom.get('method') == 'proposed_dz'
    assert any('segment_mass' in str(v) for v in custom.values())


def test_replaying_plant_data_into_a_fresh_filter_reproduces_its_output(recorded_run, ros_env):
    import rclpy
    from sensor_msgs.msg import JointState

    from segment_lift_ros import contract
    from segment_lift_ros.nodes.displacement_filter import DisplacementFilterNode
    from segment_lift_ros.tools.replay import replay_bag
    from segment_lift_ros.tools.scenario import load_scenario, node_params, run_params

    recorded = {(m.header.stamp.sec, m.header.stamp.nanosec): np.array(m.position)
                for m in _rosbags_messages(recorded_run)['/lift/filtered/displacement']}
    params = node_params(run_params(load_scenario('short_lift')), 'displacement_filter')
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        from rclpy.parameter import Parameter
        overrides = [Parameter(k, value=v) for k, v in params.items()]
        overrides.append(Parameter('use_sim_time', value=True))
        node = DisplacementFilterNode(namespace='/lift', context=context,
                                      parameter_overrides=overrides)
        probe = rclpy.create_node('probe', namespace='/lift', context=context)
        outputs = {}
        probe.create_subscription(
            JointState, contract.FILTERED_DISPLACEMENT,
            lambda m: outputs.__setitem__((m.header.stamp.sec, m.header.stamp.nanosec),
                                          np.array(m.position)), contract.LOOP_QOS)
        stats = replay_bag(recorded_run, topics=['plant/displacement'], clock=True,
                           wait_for='/lift/filtered/displacement', spin_with=[node, probe],
                           context=context)
        assert stats.wait_timeouts == 0
        common = sorted(set(outputs) & set(recorded))
        assert len(common) == len(recorded) == 601
        worst = max(np.max(np.abs(outputs[k] - recorded[k])) for k in common)
        assert worst <= 1e-9
        probe.destroy_node()
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
