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


def test_rcl_reading_of_the_localhost_switches_and_static_peers_are_kept():
    # the deprecated switch wins over any range in rcl: localhost-only, so the profile
    assert dds_transport.child_env({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET',
                                    'ROS_LOCALHOST_ONLY': '1'})
    # static peers the profile would confine to 127.0.0.1: left as they are
    assert dds_transport.child_env({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
                                    'ROS_STATIC_PEERS': '192.168.1.7'}) == {}


def test_without_the_shipped_profile_nothing_changes(monkeypatch, tmp_path):
    """An older install without the file: SUBNET alone would be multicast on every
    interface, so the environment is left as it is."""
    monkeypatch.setattr(dds_transport, 'profile_path', lambda: tmp_path / 'missing.xml')
    assert dds_transport.child_env({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}) == {}


def test_an_unknown_choice_is_refused():
    with pytest.raises(ValueError, match='loopback-udp'):
        dds_transport.child_env({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}, 'shm')


def test_a_process_for_another_host_loses_only_the_loopback_profile():
    env = dds_transport.apply({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'})
    assert PROFILE_VARIABLE not in dds_transport.drop_loopback(dict(env))
    mine = {PROFILE_VARIABLE: '/etc/mine.xml'}
    assert dds_transport.drop_loopback(dict(mine)) == mine


def test_the_launcher_gives_every_child_the_transport_it_is_configured_with(ros_env, tmp_path,
                                                                             monkeypatch):
    for name in dds_transport.PROFILE_VARIABLES:     # the shell's own profile would win
        monkeypatch.delenv(name, raising=False)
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
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Header
index, count, seconds, topic = int(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3]), sys.argv[4]
rclpy.init()
node = rclpy.create_node(f'member_{index}')
# transient local: a reader that matches this writer late still gets its last message
qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                 durability=DurabilityPolicy.TRANSIENT_LOCAL)
pub = node.create_publisher(Header, topic, qos)
heard, done = set(), set()          # members heard / members that have heard everyone


def on_message(msg):
    member, finished = msg.frame_id.split(':')
    heard.add(member)
    if finished == '1':
        done.add(member)


node.create_subscription(Header, topic, on_message, qos)
end = time.monotonic() + seconds
linger = None                        # once every member has heard everyone: 1 s more
while time.monotonic() < end and (linger is None or time.monotonic() < linger):
    pub.publish(Header(frame_id=f'{index}:{int(len(heard) == count)}'))
    rclpy.spin_once(node, timeout_sec=0.05)
    if linger is None and len(done) == count:
        linger = time.monotonic() + 1.0
maps = sorted({line.split()[-1] for line in open('/proc/self/maps') if '/dev/shm/fastrtps' in line})
print(json.dumps({'index': index, 'heard': sorted(heard, key=int), 'shm': maps}), flush=True)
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
    """Eight processes (participant ids 0-7, past Fast DDS's default initial-peer range of 4):
    six under the profile and SUBNET, one on rmw's LOCALHOST with both the profile and
    ``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``, and one on plain SUBNET. Every one hears every
    other, and only the last two map Fast DDS shared-memory segments: under LOCALHOST neither
    the variable nor the profile removes them."""
    plain = {k: v for k, v in ros_env.items() if k not in dds_transport.PROFILE_VARIABLES}
    loopback = dds_transport.apply(dict(plain))
    localhost_udp = dict(plain, FASTDDS_BUILTIN_TRANSPORTS='UDPv4',
                         FASTRTPS_DEFAULT_PROFILES_FILE=str(dds_transport.profile_path()))
    subnet = dict(plain, ROS_AUTOMATIC_DISCOVERY_RANGE='SUBNET')
    envs = [loopback] * 6 + [localhost_udp, subnet]
    results = _members(envs)
    everyone = [str(i) for i in range(len(envs))]
    for result in results:
        assert result['heard'] == everyone, result
    assert all(not r['shm'] for r in results[:6]), [r['shm'] for r in results[:6]]
    assert results[6]['shm'], 'LOCALHOST + UDPv4 + profile maps no shared memory: honoured now?'
    assert results[7]['shm'], 'the plain SUBNET member maps no shared memory: the check is blind'


# --- the lift beside a participant that comes and goes ------------------------------------

@pytest.mark.slow
def test_an_operator_tool_coming_and_going_does_not_stall_the_real_time_plant(ros_env):
    """The composed suite holding in real time while a bare rclpy node of the shell's own
    (LOCALHOST) configuration starts every 3 s. Over shared memory the plant's timer lost a
    330 ms gap (95 periods) in such a window, and the separate-process lift FAULTed; over the
    launcher's loopback UDP the plant keeps its period (a gap under 150 ms, against the
    VM's own stalls of 20-80 ms and the 320-330 ms of the shared-memory sleep) and the lift
    stays HOLDING. The loop runs with the launcher's real-time set-up, as in the product."""
    from segment_lift_ros.tools import benchmark
    from segment_lift_ros.tools.launcher import LOOP_RT
    saved = dict(benchmark.JOINERS), dict(benchmark.DDS)
    benchmark.JOINERS.update(every_s=3.0, env=dict(ros_env))
    benchmark.DDS['transport'] = dds_transport.LOOPBACK_UDP
    try:
        result = benchmark.measure_realtime('bench_loaded', 12.0, None, True, None,
                                            record=False, rt=LOOP_RT)
    finally:
        benchmark.JOINERS.update(saved[0])
        benchmark.DDS.update(saved[1])
    assert 'error' not in result, result.get('error')
    assert result['joiners'] >= 3, result['joiners']
    states = [s['state'] for s in result['states']]
    assert 'FAULT' not in states and states[-1] == 'HOLDING', result['states']
    timing = result['loop_timing']
    assert timing['worst_gap_ms'] < 150.0, timing
