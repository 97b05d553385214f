"""BagWriter: rosbag2 (metadata v9) + MCAP bags that rosbags and the mcap library both read.

No DDS here: messages are serialized with rosbags' typestore, an implementation independent
of the writer under test, and every bag is read back by two independent readers.
"""
from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from segment_lift_ros.bagio import BagWriter, load_metadata, read_messages, read_run_config
from segment_lift_ros.bagio import msgdefs
from segment_lift_ros.bagio.metadata import (RUN_CONFIG_RECORD, dump_qos_profiles,
                                             is_transient_local, qos_profile, run_config_data)
from segment_lift_ros.bagio.reader import ScanReport, iter_records_tolerant

TS = get_typestore(Stores.ROS2_JAZZY)
T = TS.types
JS, JT, JTP = 'sensor_msgs/msg/JointState', 'trajectory_msgs/msg/JointTrajectory', \
    'trajectory_msgs/msg/JointTrajectoryPoint'
DA, DS, KV = 'diagnostic_msgs/msg/DiagnosticArray', 'diagnostic_msgs/msg/DiagnosticStatus', \
    'diagnostic_msgs/msg/KeyValue'
BOOL, CLOCK = 'std_msgs/msg/Bool', 'rosgraph_msgs/msg/Clock'
NS = '/lift'
EMPTY = np.array([], dtype=np.float64)
LOOP = dump_qos_profiles([qos_profile()])
LATCHED = dump_qos_profiles([qos_profile(depth=1, durability='transient_local')])


def stamp(ns: int):
    return T['builtin_interfaces/msg/Time'](sec=ns // 10**9, nanosec=ns % 10**9)


def header(ns: int):
    return T['std_msgs/msg/Header'](stamp=stamp(ns), frame_id='')


def joint_state(ns: int, k: int) -> bytes:
    msg = T[JS](header=header(ns), name=['left_cylinder', 'right_cylinder'],
                position=np.array([1e-3 * k, 2e-3 * k]), velocity=np.array([0.5, -0.5]),
                effort=EMPTY)
    return bytes(TS.serialize_cdr(msg, JS))


def trajectory(ns: int, k: int) -> bytes:
    point = T[JTP](positions=np.array([0.01 * k, 0.01 * k + 1e-4]),
                   velocities=np.array([0.013, 0.013]), accelerations=np.array([0.0, 0.0]),
                   effort=EMPTY,
                   time_from_start=T['builtin_interfaces/msg/Duration'](sec=k, nanosec=0))
    msg = T[JT](header=header(ns), joint_names=['left_cylinder', 'right_cylinder'],
                points=[point])
    return bytes(TS.serialize_cdr(msg, JT))


def diagnostics(ns: int, k: int) -> bytes:
    status = T[DS](level=bytes([k % 3])[0], name='lift_manager', message=f'state {k}',
                   hardware_id='erector',
                   values=[T[KV](key='sync_error_m', value=f'{k * 1e-4:.6f}')])
    return bytes(TS.serialize_cdr(T[DA](header=header(ns), status=[status]), DA))


def boolean(value: bool) -> bytes:
    return bytes(TS.serialize_cdr(T[BOOL](data=value), BOOL))


def clock(ns: int) -> bytes:
    return bytes(TS.serialize_cdr(T[CLOCK](clock=stamp(ns)), CLOCK))


COUNTS = {f'{NS}/plant/displacement': 120, f'{NS}/reference': 30, f'{NS}/status': 10,
          f'{NS}/in_position': 5, '/clock': 120}


def write_known_bag(path: Path, **kwargs) -> dict[str, list[int]]:
    """The reference bag: 1.2 s of a 100 Hz loop; returns the log times per topic."""
    times: dict[str, list[int]] = {t: [] for t in COUNTS}
    with BagWriter(path, **kwargs) as writer:
        writer.add_topic(f'{NS}/plant/displacement', JS, offered_qos_profiles=LOOP)
        writer.add_topic(f'{NS}/reference', JT, offered_qos_profiles=LOOP)
        writer.add_topic(f'{NS}/status', DA, offered_qos_profiles=LATCHED)
        writer.add_topic(f'{NS}/in_position', BOOL, offered_qos_profiles=LATCHED)
        writer.add_topic('/clock', CLOCK, offered_qos_profiles=LOOP)
        for k in range(120):
            ns = 1_000_000_000 + k * 10_000_000
            log = ns + 250_000  # received 0.25 ms after the measurement
            writer.write('/clock', clock(ns), log)
            writer.write(f'{NS}/plant/displacement', joint_state(ns, k), log,
                         publish_time_ns=ns)
            times['/clock'].append(log)
            times[f'{NS}/plant/displacement'].append(log)
            if k % 4 == 0:
                writer.write(f'{NS}/reference', trajectory(ns, k // 4), log, ns)
                times[f'{NS}/reference'].append(log)
            if k % 12 == 0:
                writer.write(f'{NS}/status', diagnostics(ns, k // 12), log, ns)
                times[f'{NS}/status'].append(log)
            if k % 24 == 0:
                writer.write(f'{NS}/in_position', boolean(k % 48 == 0), log)
                times[f'{NS}/in_position'].append(log)
    return times


def test_bag_roundtrip_counts_and_values_agree_in_rosbags_mcap_and_metadata(tmp_path):
    bag = tmp_path / 'run'
    times = write_known_bag(bag)
    assert {t: len(v) for t, v in times.items()} == COUNTS

    meta = load_metadata(bag)
    raw = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert raw['version'] == 9 and raw['storage_identifier'] == 'mcap'
    assert raw['ros_distro'] == 'jazzy' and raw['relative_file_paths'] == ['run_0.mcap']
    assert isinstance(raw['topics_with_message_count'][0]['topic_metadata'][
        'offered_qos_profiles'], str)
    assert {t.name: t.message_count for t in meta.topics} == COUNTS
    assert meta.message_count == sum(COUNTS.values()) == meta.files[0].message_count
    assert meta.starting_time_ns == times['/clock'][0]
    assert meta.duration_ns == times['/clock'][-1] - times['/clock'][0]
    assert meta.topic(f'{NS}/plant/displacement').type_description_hash == \
        'RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e'

    # reader 1: rosbags
    got: dict[str, list] = {t: [] for t in COUNTS}
    with AnyReader([bag], default_typestore=TS) as reader:
        assert reader.message_count == sum(COUNTS.values())
        for conn, log, data in reader.messages():
            got[conn.topic].append((log, reader.deserialize(data, conn.msgtype)))
        latched = [c for c in reader.connections if c.topic == f'{NS}/in_position'][0]
        assert latched.ext.offered_qos_profiles[0].durability.name == 'TRANSIENT_LOCAL'
    assert {t: len(v) for t, v in got.items()} == COUNTS
    for k, (log, msg) in enumerate(got[f'{NS}/plant/displacement']):
        assert log == times[f'{NS}/plant/displacement'][k]
        assert list(msg.name) == ['left_cylinder', 'right_cylinder']
        np.testing.assert_array_equal(msg.position, [1e-3 * k, 2e-3 * k])
        np.testing.assert_array_equal(msg.velocity, [0.5, -0.5])
    for k, (_, msg) in enumerate(got[f'{NS}/reference']):
        np.testing.assert_array_equal(msg.points[0].positions, [0.01 * k, 0.01 * k + 1e-4])
        assert msg.points[0].time_from_start.sec == k
    for k, (_, msg) in enumerate(got[f'{NS}/status']):
        assert msg.status[0].message == f'state {k}' and msg.status[0].level == k % 3
        assert msg.status[0].values[0].value == f'{k * 1e-4:.6f}'
    assert [m.data for _, m in got[f'{NS}/in_position']] == [True, False, True, False, True]
    assert [m.clock.nanosec + m.clock.sec * 10**9 for _, m in got['/clock']] == \
        [t - 250_000 for t in times['/clock']]

    # reader 2: mcap + mcap_ros2 (its own ros2msg parser and CDR decoder)
    counts = {t: 0 for t in COUNTS}
    with open(bag / 'run_0.mcap', 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        assert summary.statistics.message_count == sum(COUNTS.values())
        assert all(s.encoding == 'ros2msg' for s in summary.schemas.values())
        assert all(c.message_encoding == 'cdr' for c in summary.channels.values())
        assert {ci.compression for ci in summary.chunk_indexes} == {'zstd'}
        for channel in summary.channels.values():
            assert channel.metadata['offered_qos_profiles'] == meta.topic(
                channel.topic).offered_qos_profiles
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            k = counts[channel.topic]
            counts[channel.topic] += 1
            if channel.topic == f'{NS}/plant/displacement':
                assert list(decoded.position) == [1e-3 * k, 2e-3 * k]
                assert message.publish_time == \
                    decoded.header.stamp.sec * 10**9 + decoded.header.stamp.nanosec
                assert message.log_time == message.publish_time + 250_000
            elif channel.topic == f'{NS}/status':
                assert decoded.status[0].values[0].key == 'sync_error_m'
            elif channel.topic == f'{NS}/in_position':
                assert decoded.data == (k % 2 == 0)
    assert counts == COUNTS


def test_lz4_and_uncompressed_bags_read_the_same(tmp_path):
    for compression in ('lz4', 'none'):
        bag = tmp_path / compression
        write_known_bag(bag, compression=compression)
        with AnyReader([bag], default_typestore=TS) as reader:
            assert reader.message_count == sum(COUNTS.values())
        with open(bag / f'{compression}_0.mcap', 'rb') as stream:
            summary = make_reader(stream).get_summary()
        assert {ci.compression for ci in summary.chunk_indexes} == \
            {'lz4' if compression == 'lz4' else ''}


def test_split_by_size_produces_several_files_all_listed(tmp_path):
    bag = tmp_path / 'split'
    limit = 16_384
    n = 3000
    with BagWriter(bag, split_size_bytes=limit, chunk_size=4096) as writer:
        writer.add_topic('/lift/plant/displacement', JS, offered_qos_profiles=LOOP)
        for k in range(n):
            writer.write('/lift/plant/displacement', joint_state(k * 10**7, k), k * 10**7)
    meta = load_metadata(bag)
    files = sorted(bag.glob('*.mcap'))
    # ~100 B/message uncompressed: 3000 messages need well over 300 kB before compression
    assert len(files) >= 4
    assert sorted(meta.relative_file_paths) == sorted(f.name for f in files)
    assert sum(f.message_count for f in meta.files) == n == meta.message_count
    previous_end = -1
    for entry in meta.files:
        with open(bag / entry.path, 'rb') as stream:
            summary = make_reader(stream).get_summary()
        assert summary.statistics.message_count == entry.message_count > 0
        # data section kept below the limit; the summary written at close comes on top
        data_end = summary.chunk_indexes[-1].chunk_start_offset + \
            summary.chunk_indexes[-1].chunk_length
        assert data_end <= limit
        assert entry.starting_time_ns > previous_end  # files follow each other in time
        previous_end = entry.starting_time_ns + entry.duration_ns
    with AnyReader([bag], default_typestore=TS) as reader:
        positions = [reader.deserialize(d, c.msgtype).position[0]
                     for c, _, d in reader.messages()]
    np.testing.assert_array_equal(positions, 1e-3 * np.arange(n))
    assert [m.log_time_ns for m in read_messages(bag)] == [k * 10**7 for k in range(n)]


def test_split_by_duration_starts_a_file_per_period(tmp_path):
    bag = tmp_path / 'dur'
    with BagWriter(bag, split_duration_s=2.0) as writer:
        writer.add_topic('/clock', CLOCK)
        for k in range(1000):  # 10 s at 100 Hz
            writer.write('/clock', clock(k * 10**7), k * 10**7)
    meta = load_metadata(bag)
    assert len(meta.files) == 5
    assert [f.message_count for f in meta.files] == [200] * 5
    assert all(f.duration_ns < 2 * 10**9 for f in meta.files)


def test_pending_chunk_reaches_disk_within_flush_period_without_close(tmp_path):
    now = [0.0]
    bag = tmp_path / 'live'
    writer = BagWriter(bag, flush_period=1.0, clock=lambda: now[0])
    assert load_metadata(bag).relative_file_paths == ['live_0.mcap']  # recognisable at once
    writer.add_topic('/clock', CLOCK)
    for k in range(3):
        writer.write('/clock', clock(k), k)

    def on_disk() -> int:
        report = ScanReport()
        for _ in iter_records_tolerant(bag / 'live_0.mcap', report):
            pass
        assert not report.complete
        return report.messages

    assert on_disk() == 0          # still in the in-memory chunk
    now[0] = 0.9
    assert not writer.poll() and on_disk() == 0
    now[0] = 1.0
    assert writer.poll() and on_disk() == 3
    now[0] = 1.5
    writer.write('/clock', clock(3), 3)
    assert on_disk() == 3
    now[0] = 2.6  # the next write after the period flushes by itself
    writer.write('/clock', clock(4), 4)
    assert on_disk() == 5
    writer.close()


def test_existing_bag_directory_is_refused(tmp_path):
    (tmp_path / 'exists').mkdir()
    with pytest.raises(FileExistsError):
        BagWriter(tmp_path / 'exists')
    with pytest.raises(ValueError):
        BagWriter(tmp_path / 'bad', compression='gzip')
    assert not (tmp_path / 'bad').exists()


def test_topic_type_conflict_and_unknown_topic_are_errors(tmp_path):
    with BagWriter(tmp_path / 'b') as writer:
        writer.add_topic('/x', BOOL)
        assert writer.add_topic('/x', 'std_msgs/Bool') is writer.topics['/x']
        with pytest.raises(ValueError):
            writer.add_topic('/x', CLOCK)
        with pytest.raises(KeyError):
            writer.write('/y', boolean(True), 1)
        with pytest.raises(msgdefs.UnknownTypeError):
            writer.add_topic('/z', 'no_such_pkg/msg/Nothing')


def test_message_definition_is_complete_and_hash_matches_ros():
    text = msgdefs.message_definition('sensor_msgs/msg/JointState')
    assert text.splitlines()[0] == 'std_msgs/Header header'
    assert '=' * 80 + '\nMSG: std_msgs/Header' in text
    assert 'MSG: builtin_interfaces/Time' in text and 'uint32 nanosec' in text
    traj = msgdefs.message_definition('trajectory_msgs/JointTrajectory')
    assert 'MSG: trajectory_msgs/JointTrajectoryPoint' in traj
    assert 'MSG: builtin_interfaces/Duration' in traj
    # the hash rclpy reports for a JointState publisher (rosidl-generated type description)
    assert msgdefs.type_hash('sensor_msgs/msg/JointState') == \
        'RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e'
    assert msgdefs.starts_with_header(JS) and msgdefs.starts_with_header(DA)
    assert not msgdefs.starts_with_header(BOOL) and not msgdefs.starts_with_header(CLOCK)


def test_header_stamp_read_from_cdr_bytes_both_endiannesses():
    ns = 1_234 * 10**9 + 567_890_123
    assert msgdefs.header_stamp_ns(joint_state(ns, 1)) == ns
    big = b'\x00\x00\x00\x00' + struct.pack('>iI', 1_234, 567_890_123) + b'\x00' * 8
    assert msgdefs.header_stamp_ns(big) == ns
    assert msgdefs.header_stamp_ns(b'\x00\x01\x00\x00') is None


def test_run_configuration_is_embedded_in_custom_data_and_mcap_metadata(tmp_path):
    params = tmp_path / 'params.yaml'
    params.write_text('lift:\n  smc_controller:\n    ros__parameters:\n      k0: 2.4\n')
    params2 = tmp_path / 'filter.yaml'
    params2.write_text('lift:\n  displacement_filter:\n    ros__parameters:\n      q: 1.0e-6\n')
    scenario = tmp_path / 'bench_loaded.yaml'
    scenario.write_text('name: bench_loaded\nload_kg: 3300\nspeed_m_s: 0.007\n')
    custom = run_config_data('bench_loaded', scenario, [params, params2])
    with BagWriter(tmp_path / 'cfg', custom_data=custom) as writer:
        writer.add_metadata_record(RUN_CONFIG_RECORD, custom)
        writer.add_topic('/clock', CLOCK)
        writer.write('/clock', clock(1), 1)
    config = read_run_config(tmp_path / 'cfg')
    assert config['scenario'] == 'bench_loaded'
    assert config['scenario_config'] == {'name': 'bench_loaded', 'load_kg': 3300,
                                         'speed_m_s': 0.007}
    assert config['params'][0]['lift']['smc_controller']['ros__parameters']['k0'] == 2.4
    assert config['params'][1]['lift']['displacement_filter']['ros__parameters']['q'] == 1e-6
    assert config['params_files'] == [str(params.resolve()), str(params2.resolve())]
    with open(tmp_path / 'cfg' / 'cfg_0.mcap', 'rb') as stream:
        records = {m.name: m.metadata for m in make_reader(stream).iter_metadata()}
    assert records[RUN_CONFIG_RECORD]['params_yaml'] == custom['params_yaml']
    assert 'rosbag2' in records  # as rosbag2's MCAP plugin leaves it
    with pytest.raises(FileNotFoundError):
        run_config_data('x', tmp_path / 'missing.yaml')


def test_qos_profile_string_round_trips_and_marks_latched_topics():
    assert is_transient_local(LATCHED) and not is_transient_local(LOOP)
    assert not is_transient_local('')
