"""The one-host DDS transport (tools.dds_transport, config/fastdds_loopback_udp.xml): which
environment gets it, that the profile really leaves shared memory out, and that a suite's
worth of participants under it (and beside LOCALHOST ones) all hear each other."""
from __future__ import annotations

import json
import subprocess
import sys
import time
import xml.etree.ElementTree as ET

import pytest

from segment_lift_ros.tools import dds_transport
from segment_lift_ros.tools.launcher import RunConfig, Suite
from segment_lift_ros.tools.scenario import load_scenario

PROFILE_VARIABLE = 'FASTRTPS_DEFAULT_PROFILES_FILE'


# --- which environment gets it ------------------------------------------------------------

def test_a_localhost_environment_gets_the_loopback_profile_under_the_subnet_range():
    changes = dds_transport.child_env({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'})
    assert changes == {PROFILE_VARIABLE: str(dds_transport.profile_path()),
                       'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'}
    assert dds_transport.profile_path().is_file()
    # the deprecated switch alone asks for the same, and is dropped (rcl warns beside a range)
    env = dds_transport.apply({'ROS_LOCALHOST_ONLY': '1'})
    assert env[PROFILE_VARIABLE] == str(dds_transport.profile_path())
    assert 'ROS_LOCALHOST_ONLY' not in env


@pytest.mark.parametrize('environ', [
    {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'},                         # two hosts, a LAN
    {},                                                                 # rmw's default: SUBNET
    {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', PROFILE_VARIABLE: '/etc/mine.xml'},
    {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'FASTDDS_DEFAULT_PROFILES_FILE': '/x.xml'},
    {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'ROS_LOCALHOST_ONLY': '1', '_choice': 1},
])
def test_any_other_environment_or_choice_is_left_as_it_is(environ):
    environ = dict(environ)
    choice = dds_transport.AS_CONFIGURED if environ.pop('_choice', 0) else dds_transport.LOOPBACK_UDP
    before = dict(environ)
    assert dds_transport.child_env(environ, choice) == {}
    assert dds_transport.apply(environ, choice) == before


def test_an_unknown_choice_is_refused():
    with pytest.raises(ValueError, match='loopback-udp'):
        dds_transport.child_env({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}, 'shm')


def test_a_process_for_another_host_loses_only_the_loopback_profile():
    env = dds_transport.apply({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'})
    assert PROFILE_VARIABLE not in dds_transport.drop_loopback(dict(env))
    mine = {PROFILE_VARIABLE: '/etc/mine.xml'}
    assert dds_transport.drop_loopback(dict(mine)) == mine


def test_the_launcher_gives_every_child_the_transport_it_is_configured_with(ros_env, tmp_path):
    for choice, profile in ((dds_transport.LOOPBACK_UDP, str(dds_transport.profile_path())),
                            (dds_transport.AS_CONFIGURED, None)):
        suite = Suite(RunConfig(scenario=load_scenario('short_lift'), record=False,
                                log_dir=tmp_path, dds=choice))
        suite._spawn('probe', [sys.executable, '-c', 'pass'])
        suite.processes[0][1].wait(timeout=30)
        env = suite._argv['probe'][1]
        assert env.get(PROFILE_VARIABLE) == profile, choice
        assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == ('SUBNET' if profile else 'LOCALHOST')


def test_the_profile_is_udp_on_loopback_only_and_tries_enough_participant_ids():
    ns = {'d': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}
    root = ET.parse(dds_transport.profile_path()).getroot()
    transports = root.findall('.//d:transport_descriptor', ns)
    assert [t.findtext('d:type', namespaces=ns) for t in transports] == ['UDPv4']
    assert [a.text for a in transports[0].findall('.//d:address', ns)] == ['127.0.0.1']
    # a suite and its tools are 7-12 processes: Fast DDS's default range (4) left two
    # participants above id 3 deaf to each other (the lockstep suite never started)
    assert int(transports[0].findtext('d:maxInitialPeersRange', namespaces=ns)) >= 16
    participant = root.find('.//d:participant', ns)
    assert participant.get('is_default_profile') == 'true'
    assert participant.findtext('.//d:useBuiltinTransports', namespaces=ns) == 'false'
    peers = participant.findall('.//d:initialPeersList//d:address', ns)
    assert [p.text for p in peers] == ['127.0.0.1']


# --- what the processes get ---------------------------------------------------------------

MEMBER = r'''
import json, sys, time, rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Header
index, count, seconds, topic = int(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3]), sys.argv[4]
rclpy.init()
node = rclpy.create_node(f'member_{index}')
qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
pub = node.create_publisher(Header, topic, qos)
heard = set()
node.create_subscription(Header, topic, lambda m: heard.add(m.frame_id), qos)
end = time.monotonic() + seconds
while time.monotonic() < end and len(heard) < count:
    pub.publish(Header(frame_id=str(index)))
    rclpy.spin_once(node, timeout_sec=0.05)
for _ in range(20):                      # the last ones to start hear this one too
    pub.publish(Header(frame_id=str(index)))
    rclpy.spin_once(node, timeout_sec=0.05)
maps = sorted({line.split()[-1] for line in open('/proc/self/maps') if '/dev/shm/fastrtps' in line})
print(json.dumps({'index': index, 'heard': sorted(heard), 'shm': maps}), flush=True)
'''


def _members(envs: list[dict[str, str]], seconds: float = 40.0) -> list[dict]:
    topic = f'dds_transport_test_{time.monotonic_ns()}'
    procs = [subprocess.Popen([sys.executable, '-c', MEMBER, str(i), str(len(envs)),
                               str(seconds), topic], env=env, text=True,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE)
             for i, env in enumerate(envs)]
    results = []
    for proc in procs:
        out, err = proc.communicate(timeout=seconds + 60)
        lines = [line for line in out.splitlines() if line.startswith('{')]
        assert lines, f'member failed: {err[-2000:]}'
        results.append(json.loads(lines[-1]))
    return results


def test_profile_processes_use_no_shared_memory_and_all_hear_each_other(ros_env):
    """Eight processes (participant ids 0-7, past Fast DDS's default initial-peer range of 4),
    one of them left on rmw's LOCALHOST (shared memory and UDP): every one hears every
    other, and only the LOCALHOST one maps Fast DDS shared-memory segments."""
    loopback = dds_transport.apply(dict(ros_env))
    envs = [loopback] * 7 + [dict(ros_env)]
    results = _members(envs)
    everyone = [str(i) for i in range(len(envs))]
    for result in results:
        assert result['heard'] == everyone, result
    assert all(not r['shm'] for r in results[:7]), [r['shm'] for r in results[:7]]
    assert results[7]['shm'], 'the LOCALHOST member maps no shared memory: the check is blind'


# --- the lift beside a participant that comes and goes ------------------------------------

@pytest.mark.slow
def test_an_operator_tool_coming_and_going_does_not_stall_the_real_time_plant(ros_env):
    """The composed suite holding in real time while a bare rclpy node of the shell's own
    (LOCALHOST) configuration starts every 3 s. Over shared memory the plant's timer lost a
    330 ms gap (95 periods) in such a window, and the separate-process lift FAULTed; over the
    launcher's loopback UDP the plant keeps its period (a gap under 100 ms: ten periods,
    above the VM's own 20-80 ms stalls) and the lift stays HOLDING."""
    from segment_lift_ros.tools import benchmark
    saved = dict(benchmark.JOINERS), dict(benchmark.DDS)
    benchmark.JOINERS.update(every_s=3.0, env=dict(ros_env))
    benchmark.DDS['transport'] = dds_transport.LOOPBACK_UDP
    try:
        result = benchmark.measure_realtime('bench_loaded', 12.0, None, True, None,
                                            record=False)
    finally:
        benchmark.JOINERS.update(saved[0])
        benchmark.DDS.update(saved[1])
    assert 'error' not in result, result.get('error')
    assert result['joiners'] >= 3, result['joiners']
    states = [s['state'] for s in result['states']]
    assert 'FAULT' not in states and states[-1] == 'HOLDING', result['states']
    timing = result['loop_timing']
    assert timing['worst_gap_ms'] < 100.0, timing
    assert timing['missed_periods'] <= 5, timing
