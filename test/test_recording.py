"""bagio.recording, the recorder's ROS-free half: topic scope, run data, the writer thread."""
from __future__ import annotations

import time
from types import SimpleNamespace

import pytest
from rosbags.typesys import Stores, get_typestore

from segment_lift_ros import names
from segment_lift_ros.bagio import BagWriter, load_metadata, read_messages
from segment_lift_ros.bagio.reader import ScanReport, iter_records_tolerant
from segment_lift_ros.bagio.recorder_params import PARAMETERS, open_bag, scope_of, topics_of
from segment_lift_ros.bagio.recording import (RecordingScope, RecordingTopics, RecordingWriter,
                                              adapted_policy, describe_topic, run_custom_data,
                                              single_type)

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
    assert writer.summary(0).endswith(': 1 messages on 1 topics (0 taken at shutdown), '
                                      '1 write errors')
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


def offer(reliability: str, durability: str) -> SimpleNamespace:
    """A publisher's offered QoS as rclpy gives it: policies read by their enum name."""
    return SimpleNamespace(reliability=SimpleNamespace(name=reliability),
                           durability=SimpleNamespace(name=durability))


def test_subscription_policy_is_reliable_or_latched_only_when_every_publisher_is():
    reliable_latched = offer('RELIABLE', 'TRANSIENT_LOCAL')
    assert adapted_policy([reliable_latched, reliable_latched]) == (True, True)
    assert adapted_policy([reliable_latched, offer('BEST_EFFORT', 'TRANSIENT_LOCAL')]) == (
        False, True)
    assert adapted_policy([reliable_latched, offer('RELIABLE', 'VOLATILE')]) == (True, False)
    assert adapted_policy([]) == (False, False)


def test_subscription_policy_reads_rclpy_profiles_by_their_enum_names():
    qos = pytest.importorskip('rclpy.qos')
    latched = qos.QoSProfile(depth=1, reliability=qos.ReliabilityPolicy.RELIABLE,
                             durability=qos.DurabilityPolicy.TRANSIENT_LOCAL)
    volatile = qos.QoSProfile(depth=1, reliability=qos.ReliabilityPolicy.BEST_EFFORT,
                              durability=qos.DurabilityPolicy.VOLATILE)
    assert adapted_policy([latched]) == (True, True)
    assert adapted_policy([volatile]) == (False, False)


def test_a_topic_has_one_type_and_keeps_a_rihs_hash_its_publisher_offers():
    assert single_type(['sensor_msgs/JointState']) == JS
    with pytest.raises(ValueError, match='several types'):
        single_type([JS, CLOCK_TYPE])
    computed = describe_topic(JS, [], '')
    assert computed.type_name == JS and computed.type_description_hash.startswith('RIHS01_')
    assert computed.message_definition.startswith('std_msgs/Header header')
    assert describe_topic(JS, [], 'RIHS01_' + 'ab' * 32).type_description_hash == (
        'RIHS01_' + 'ab' * 32)
    assert describe_topic(JS, [], 'unknown').type_description_hash == (
        computed.type_description_hash)


def test_discovery_subscribes_each_wanted_topic_once_and_never_retries_a_refused_one():
    topics = RecordingTopics(RecordingScope.from_options('', '/lift'))
    found = [('/lift/a', [JS]), ('/other/b', [JS]), ('/lift/c', [JS]), ('/lift/_h', [JS])]
    assert topics.new(found) == [('/lift/a', [JS]), ('/lift/c', [JS])]
    topics.subscribed['/lift/a'] = 'sub a'
    topics.refused.add('/lift/c')
    assert topics.new(found) == []
    assert not topics.announce_now(lambda name: 1, lambda name: 1)   # no progress source
    assert not topics.announce_now(lambda name: 1, lambda name: 1)   # ... never


def test_ready_waits_for_every_ready_topic_matched_at_two_looks_in_a_row():
    """The recording is announced ready only when the progress source and the ready topics
    are subscribed and matched, twice running (the writers' side matches the new reader a
    little later than the reader side): before, a valve_command discovered after the
    announcement lost the first steps of a lockstep run (14 to 91 of 600 in CI)."""
    topics = RecordingTopics(RecordingScope.from_options('', '/lift'), '/lift/d',
                             ready_topics=['/lift/v', '/elsewhere/x', ''])
    assert topics.ready_topics == {'/lift/v'}                 # the scope does not want x
    matched = {'/lift/a': 1, '/lift/d': 0, '/lift/v': 1}
    publishers = {'/lift/a': 1, '/lift/d': 1, '/lift/v': 1}

    def look() -> bool:
        return topics.announce_now(matched.get, publishers.get)

    topics.subscribed['/lift/a'] = 'sub a'
    assert not look()                                         # the source not yet in
    topics.subscribed['/lift/d'] = 'sub d'
    assert topics.missing(matched.get, publishers.get) == [
        '/lift/v (not subscribed)', '/lift/d (no publisher matched)']
    assert not look()
    topics.subscribed['/lift/v'] = 'sub v'
    matched['/lift/d'] = 2
    assert topics.missing(matched.get, publishers.get) == []
    assert not look()                                         # first look: settle
    matched['/lift/v'] = 0                                    # lost its writer again
    assert not look()
    matched['/lift/v'] = 1
    assert not look()
    assert look()                                             # second look in a row
    assert not look()                                         # once
    # a ready topic that cannot be recorded is no longer waited for
    waiting = RecordingTopics(RecordingScope.from_options('', '/lift'), '/lift/d',
                              ready_topics=['/lift/v', '/lift/w'])
    waiting.subscribed['/lift/d'] = 'sub d'
    assert waiting.refuse('/lift/w') and not waiting.refuse('/lift/other')
    assert waiting.missing(matched.get, publishers.get) == ['/lift/v (not subscribed)']
    assert waiting.refused == {'/lift/w', '/lift/other'}
    # a topic outside the ready set whose publishers left is no reason to wait
    other = RecordingTopics(RecordingScope.from_options('', '/lift'), '/lift/d')
    other.subscribed.update({'/lift/d': 'sub d', '/lift/gone': 'sub g'})
    counts = {'/lift/d': 1, '/lift/gone': 0}
    assert other.missing(counts.get, counts.get) == []
    assert other.missing(counts.get, {'/lift/d': 1, '/lift/gone': 1}.get) == [
        '/lift/gone (no publisher matched)']


def test_the_recorder_parameters_build_its_scope_and_bag(tmp_path):
    values = {p.name: p.default for p in PARAMETERS}
    scope = scope_of(values, '/')
    assert scope.namespace == names.DEFAULT_NAMESPACE and scope.extra == set(
        names.GLOBAL_RECORDED_TOPICS)
    values.update(output_dir=str(tmp_path / 'bag'), scenario='bench', compression='none',
                  custom_data=['method=proposed'], flush_period=0.25, exclude_regex='clock')
    assert not scope_of(values, '/lift').wants(names.CLOCK)
    assert topics_of(values, '/crane').progress_source == '/crane/plant/displacement'
    assert topics_of({**values, 'progress_topic': ''}, '/crane').progress_source == ''
    ready = topics_of(values, '/crane').ready_topics
    assert {'/crane/valve_command', '/crane/state'} <= ready
    assert '/clock' not in ready                                   # the scope excludes it
    assert '/clock' in topics_of({**values, 'exclude_regex': ''}, '/crane').ready_topics
    every = topics_of({**values, 'namespace': '/'}, '/crane')     # '/': the node's namespace
    assert every.progress_source == '/crane/plant/displacement'
    assert '/crane/valve_command' in every.ready_topics
    writer = RecordingWriter(open_bag(values))
    assert writer.path == tmp_path / 'bag' and writer.flush_period == 0.25
    assert writer.close(10.0)
    assert writer.summary(3) == f'closed {tmp_path / "bag"}: 0 messages on 0 topics (3 taken at shutdown)'
    custom = load_metadata(tmp_path / 'bag').custom_data
    assert custom['scenario'] == 'bench' and custom['method'] == 'proposed'
