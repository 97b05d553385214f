"""Crash safety: a killed writer leaves every flushed chunk readable; recover restores the bag."""
from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from segment_lift_ros.bagio import BagWriter, load_metadata, recover_bag
from segment_lift_ros.bagio.reader import has_summary
from segment_lift_ros.tools import recover as recover_tool
from segment_lift_ros.tools.bench_recorder import start_recorder, stop_process, wait_until

TS = get_typestore(Stores.ROS2_JAZZY)
JS = 'sensor_msgs/msg/JointState'


def joint_state(k: int) -> bytes:
    types = TS.types
    msg = types[JS](header=types['std_msgs/msg/Header'](
        stamp=types['builtin_interfaces/msg/Time'](sec=k // 100, nanosec=(k % 100) * 10**7),
        frame_id=''), name=['left_cylinder', 'right_cylinder'],
        position=np.array([1e-3 * k, -1e-3 * k]), velocity=np.array([], dtype=float),
        effort=np.array([], dtype=float))
    return bytes(TS.serialize_cdr(msg, JS))


def positions_rosbags(bag: Path, topic: str) -> list[float]:
    with AnyReader([bag], default_typestore=TS) as reader:
        return [reader.deserialize(d, c.msgtype).position[0]
                for c, _, d in reader.messages() if c.topic == topic]


def count_mcap(bag: Path, topic: str) -> int:
    total = 0
    for path in sorted(bag.glob('*.mcap')):
        with open(path, 'rb') as stream:
            reader = make_reader(stream, decoder_factories=[DecoderFactory()])
            total += sum(1 for _, c, _, _ in reader.iter_decoded_messages() if c.topic == topic)
    return total


def abandon(writer: BagWriter) -> None:
    """What a SIGKILL leaves: the file as written so far, no summary, no final metadata."""
    writer._file.raw.close()  # noqa: SLF001 - release the descriptor, write nothing more


def test_recover_keeps_every_complete_chunk_of_a_torn_file(tmp_path):
    bag = tmp_path / 'torn'
    writer = BagWriter(bag)
    writer.add_topic('/lift/plant/displacement', JS)
    for k in range(1000):
        writer.write('/lift/plant/displacement', joint_state(k), k * 10**7)
        if k % 100 == 99:
            writer.flush()  # 10 complete chunks of 100 messages
    path = bag / 'torn_0.mcap'
    complete = path.stat().st_size
    for k in range(1000, 1100):
        writer.write('/lift/plant/displacement', joint_state(k), k * 10**7)
    writer.flush()
    torn = complete + (path.stat().st_size - complete) // 2
    abandon(writer)
    os.truncate(path, torn)  # the 11th chunk was cut half way through its write
    assert not has_summary(path)
    assert load_metadata(bag).message_count == 0  # metadata of the start, as after a crash

    report = recover_bag(bag)
    assert [f.was_complete for f in report.files] == [False]
    assert report.files[0].messages == 1000 and report.files[0].truncated_bytes > 0
    assert report.files[0].backup.stat().st_size == torn
    meta = load_metadata(bag)
    assert meta.message_count == 1000 == meta.topics[0].message_count
    assert meta.duration_ns == 999 * 10**7
    np.testing.assert_array_equal(positions_rosbags(bag, '/lift/plant/displacement'),
                                  1e-3 * np.arange(1000))
    assert count_mcap(bag, '/lift/plant/displacement') == 1000
    assert has_summary(path)
    again = recover_bag(bag)  # idempotent: a whole file is left as it is
    assert [f.was_complete for f in again.files] == [True] and again.message_count == 1000


def test_recover_split_bag_with_dead_last_file_lists_all_files(tmp_path):
    bag = tmp_path / 'split'
    writer = BagWriter(bag, split_duration_s=1.0)
    writer.add_topic('/lift/plant/displacement', JS)
    for k in range(250):  # files of 100, 100, then 50 (the last one dies)
        writer.write('/lift/plant/displacement', joint_state(k), k * 10**7)
        if k == 229:
            writer.flush()
    abandon(writer)  # 20 unflushed messages of the third file are lost
    assert load_metadata(bag).relative_file_paths == [f'split_{i}.mcap' for i in range(3)]
    assert recover_tool.main([str(bag), '--no-backup']) == 0
    meta = load_metadata(bag)
    assert [f.message_count for f in meta.files] == [100, 100, 30]
    assert meta.message_count == 230
    assert not list(bag.glob('*.truncated'))
    np.testing.assert_array_equal(positions_rosbags(bag, '/lift/plant/displacement'),
                                  1e-3 * np.arange(230))


def test_recover_tool_reports_a_missing_bag(tmp_path, capsys):
    assert recover_tool.main([str(tmp_path / 'nope')]) == 1
    assert 'no bag' in capsys.readouterr().err


@pytest.mark.ros
@pytest.mark.slow
def test_sigkilled_recorder_keeps_everything_up_to_the_last_flush(tmp_path, ros_env):
    import rclpy
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from segment_lift_ros import contract
    flush_period = 0.25
    bag = tmp_path / 'killed'
    context = rclpy.Context()
    context.init()
    node = Node('publisher', namespace='/lift', context=context)
    pub = node.create_publisher(JointState, contract.PLANT_DISPLACEMENT, contract.LOOP_QOS)
    rec = start_recorder(bag, env=ros_env, log=tmp_path / 'recorder.log',
                         params={'flush_period': flush_period})
    sent: list[float] = []
    try:
        assert wait_until(lambda: pub.get_subscription_count() > 0, 20.0)
        start = time.monotonic()
        kill_at = None
        k = 0
        while time.monotonic() - start < 2.5:
            pub.publish(contract.make_joint_state(k * 10**7, position=[1e-3 * k, -1e-3 * k]))
            sent.append(time.monotonic())
            k += 1
            if kill_at is None and time.monotonic() - start >= 2.0:
                rec.send_signal(signal.SIGKILL)  # mid-run: publishing goes on
                kill_at = time.monotonic()
            time.sleep(0.005)
        assert rec.wait(10) == -signal.SIGKILL
    finally:
        stop_process(rec)
        node.destroy_node()
        context.try_shutdown()
    assert not has_summary(bag / 'killed_0.mcap')

    report = recover_bag(bag)
    recovered = report.metadata.topic('/lift/plant/displacement').message_count
    # A message is on disk once the writer wrote the chunk holding it: at most flush_period
    # after it arrived. Allow the delivery latency and a VM stall on top (0.25 s).
    boundary = kill_at - flush_period - 0.25
    must_have = sum(t < boundary for t in sent)
    assert must_have > 200
    assert must_have <= recovered <= sum(t < kill_at for t in sent)
    values = positions_rosbags(bag, '/lift/plant/displacement')
    np.testing.assert_array_equal(values, 1e-3 * np.arange(recovered))  # a gap-free prefix
    assert count_mcap(bag, '/lift/plant/displacement') == recovered
