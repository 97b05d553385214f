"""bagio.recording, the recorder's ROS-free half: topic scope, run data, the writer thread."""
from __future__ import annotations

import time

import pytest
from rosbags.typesys import Stores, get_typestore

from segment_lift_ros import names
from segment_lift_ros.bagio import BagWriter, load_metadata, read_messages
from segment_lift_ros.bagio.reader import ScanReport, iter_records_tolerant
from segment_lift_ros.bagio.recording import (RecordingScope, RecordingWriter,
                                              run_custom_data)

TS = get_typestore(Stores.ROS2_JAZZY)
CLOCK_TYPE = 'rosgraph_msgs/msg/Clock'
JS = 'sensor_msgs/msg/JointState'


def clock(ns: int) -> bytes:
    msg = TS.types[CLOCK_TYPE](clock=TS.types['builtin_interfaces/msg/Time'](
        sec=ns // 10**9, nanosec=ns % 10**9))
    return bytes(TS.serialize_cdr(msg, CLOCK_TYPE))


def joint_state(stamp_ns: int) -> bytes:
    import numpy as np
    header = TS.types['std_msgs/msg/Header'](stamp=TS.types['builtin_interfaces/msg/Time'](
        sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9), frame_id='')
    msg = TS.types[JS](header=header, name=list(names.JOINT_NAMES),
                       position=np.array([0.1, 0.2]), velocity=np.zeros(0),
                       effort=np.zeros(0))
    return bytes(TS.serialize_cdr(msg, JS))


def wait_until(predicate, timeout: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.01)
    return True


def messages_on_disk(path) -> int:
    report = ScanReport()
    for _ in iter_records_tolerant(path, report):
        pass
    return report.messages


def test_scope_is_the_namespace_and_the_extra_topics_narrowed_by_the_regexes():
    lift = RecordingScope.from_options('', '/', names.GLOBAL_RECORDED_TOPICS)
    displacement = names.topic_name(names.DEFAULT_NAMESPACE, names.PLANT_DISPLACEMENT)
    assert lift.namespace == names.DEFAULT_NAMESPACE      # root node: the default namespace
    assert lift.wants(displacement) and lift.wants(names.CLOCK)
    assert not lift.wants('/crane/plant/displacement') and not lift.wants('/liftx/a')
    assert not lift.wants('/lift/_hidden/topic')
    assert RecordingScope.from_options('', '/', include_hidden=True).wants('/lift/_hidden/t')
    narrowed = RecordingScope.from_options('/lift/', '/other', [names.CLOCK, ''],
                                           exclude_regex='filtered|^/clock$')
    assert narrowed.namespace == '/lift' and narrowed.extra == {names.CLOCK}
    assert not narrowed.wants(names.CLOCK) and not narrowed.wants('/lift/filtered/x')
    every = RecordingScope.from_options('/', '/lift', include_regex='displacement')
    assert every.wants('/crane/plant/displacement') and not every.wants('/crane/reference')


def test_run_custom_data_takes_key_value_entries_and_refuses_others():
    custom = run_custom_data('bench', entries=['method=proposed', '', 'note=a=b'])
    assert custom['scenario'] == 'bench' and custom['method'] == 'proposed'
    assert custom['note'] == 'a=b'
    with pytest.raises(ValueError, match='key=value'):
        run_custom_data(entries=['method'])


def test_writer_thread_writes_with_the_header_stamp_as_publish_time(tmp_path):
    writer = RecordingWriter(BagWriter(tmp_path / 'bag'))
    topic = names.topic_name(names.DEFAULT_NAMESPACE, names.PLANT_DISPLACEMENT)
    writer.add_topic(topic, JS, '', '', '')
    writer.add_topic(names.CLOCK, CLOCK_TYPE, '', '', '')
    writer.write(topic, 5_000, joint_state(2_000))
    writer.write(names.CLOCK, 6_000, clock(3_000))
    assert writer.close(10.0) and writer.written == 2 and writer.errors == 0
    got = [(m.topic, m.log_time_ns, m.publish_time_ns) for m in read_messages(tmp_path / 'bag')]
    assert got == [(topic, 5_000, 2_000), (names.CLOCK, 6_000, 6_000)]


def test_a_failed_write_is_counted_and_reported_and_the_bag_still_closes(tmp_path):
    reports = []
    writer = RecordingWriter(BagWriter(tmp_path / 'bag'),
                             lambda kind, text: reports.append(kind))
    writer.add_topic(names.CLOCK, CLOCK_TYPE, '', '', '')
    writer.write('/never/added', 1, b'\x00')
    writer.write(names.CLOCK, 2, clock(2))
    assert writer.close(10.0)
    assert writer.errors == 1 and writer.written == 1 and reports == ['write /never/added']
    assert load_metadata(tmp_path / 'bag').message_count == 1


def test_a_new_flush_period_applies_from_the_writers_next_check(tmp_path):
    now = [0.0]
    writer = RecordingWriter(BagWriter(tmp_path / 'bag', flush_period=10.0,
                                       clock=lambda: now[0]))
    writer.add_topic(names.CLOCK, CLOCK_TYPE, '', '', '')
    writer.write(names.CLOCK, 1, clock(1))
    file = tmp_path / 'bag' / 'bag_0.mcap'
    now[0] = 1.0
    assert wait_until(lambda: writer.written == 1)
    time.sleep(0.05)                       # several idle polls: 1 s < 10 s, nothing flushed
    assert messages_on_disk(file) == 0
    writer.flush_period = 0.5              # what the recorder's flush_period parameter sets
    assert writer.bag.flush_period == 0.5
    assert wait_until(lambda: messages_on_disk(file) == 1)
    assert writer.close(10.0)
    other = BagWriter(tmp_path / 'other')
    with pytest.raises(ValueError):
        other.flush_period = 0.0
    other.close()
