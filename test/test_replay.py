"""Replay: a recorded stream comes back with identical values and order, timing and /clock."""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from segment_lift_ros.bagio import BagWriter
from segment_lift_ros.bagio.metadata import dump_qos_profiles, qos_profile
from segment_lift_ros.tools import replay as replay_tool
from segment_lift_ros.tools.replay import replay_bag, select_topics

pytestmark = pytest.mark.ros
TS = get_typestore(Stores.ROS2_JAZZY)
T = TS.types
STEP_NS = 10_000_000
T0_NS = 5 * 10**9  # sim time of the first message
EMPTY = np.array([], dtype=float)


def cdr(type_name: str, msg) -> bytes:
    return bytes(TS.serialize_cdr(msg, type_name))


def header(ns: int):
    return T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](
        sec=ns // 10**9, nanosec=ns % 10**9), frame_id='')


def position(k: int) -> list[float]:
    """A distinctive, non-monotonic signal so a reordering or a loss shows."""
    return [0.1 + 0.05 * np.sin(0.3 * k), 0.1 + 0.05 * np.cos(0.7 * k)]


def write_stream(path: Path, steps: int) -> Path:
    """A lockstep-like bag: /clock, plant/displacement each step; reference every 4th."""
    loop = dump_qos_profiles([qos_profile()])
    latched = dump_qos_profiles([qos_profile(depth=1, durability='transient_local')])
    js, jt = 'sensor_msgs/msg/JointState', 'trajectory_msgs/msg/JointTrajectory'
    with BagWriter(path) as writer:
        writer.add_topic('/clock', 'rosgraph_msgs/msg/Clock', offered_qos_profiles=loop)
        writer.add_topic('/lift/plant/displacement', js, offered_qos_profiles=loop)
        writer.add_topic('/lift/reference', jt, offered_qos_profiles=loop)
        writer.add_topic('/lift/in_position', 'std_msgs/msg/Bool', offered_qos_profiles=latched)
        writer.add_topic('/rosout', 'rcl_interfaces/msg/Log', offered_qos_profiles=latched)
        writer.write('/lift/in_position', cdr('std_msgs/msg/Bool', T['std_msgs/msg/Bool'](
            data=True)), T0_NS)
        for k in range(steps):
            ns = T0_NS + k * STEP_NS
            writer.write('/clock', cdr('rosgraph_msgs/msg/Clock', T['rosgraph_msgs/msg/Clock'](
                clock=header(ns).stamp)), ns)
            writer.write('/lift/plant/displacement', cdr(js, T[js](
                header=header(ns), name=['left_cylinder', 'right_cylinder'],
                position=np.array(position(k)), velocity=EMPTY, effort=EMPTY)), ns, ns)
            if k % 4 == 0:
                point = T['trajectory_msgs/msg/JointTrajectoryPoint'](
                    positions=np.array([0.01 * k] * 2), velocities=np.array([0.02] * 2),
                    accelerations=np.zeros(2), effort=EMPTY,
                    time_from_start=T['builtin_interfaces/msg/Duration'](sec=0, nanosec=0))
                writer.write('/lift/reference', cdr(jt, T[jt](
                    header=header(ns), joint_names=['left_cylinder', 'right_cylinder'],
                    points=[point])), ns, ns)
    return path


class Receiver:
    """In-process subscribers (decoded messages) in a context of their own."""

    def __init__(self, topics: dict[str, type], latched: tuple[str, ...] = ()) -> None:
        import rclpy
        from rclpy.node import Node

        from segment_lift_ros import contract
        self.context = rclpy.Context()
        self.context.init()
        self.node = Node('receiver', context=self.context)
        self.got: dict[str, list] = {name: [] for name in topics}
        self.arrival: dict[str, list[float]] = {name: [] for name in topics}
        for name, cls in topics.items():
            qos = contract.LATCHED_QOS if name in latched else contract.LOOP_QOS
            if name != '/clock':
                qos = type(qos)(history=qos.history, depth=1000, reliability=qos.reliability,
                                durability=qos.durability)
            self.node.create_subscription(cls, name, self._callback(name), qos)

    def _callback(self, name: str):
        def store(msg) -> None:
            self.got[name].append(msg)
            self.arrival[name].append(time.monotonic())
        return store

    def spin_until(self, predicate, timeout: float) -> None:
        from rclpy.experimental import EventsExecutor
        executor = EventsExecutor(context=self.context)
        executor.add_node(self.node)
        deadline = time.monotonic() + timeout
        while not predicate() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.02)
        executor.remove_node(self.node)
        executor.shutdown()

    def close(self) -> None:
        self.node.destroy_node()
        self.context.try_shutdown()


def test_default_selection_skips_logs_and_recorded_clock():
    available = {'/clock': '', '/rosout': '', '/parameter_events': '',
                 '/lift/plant/displacement': ''}
    assert select_topics(available, None, clock=True) == ['/lift/plant/displacement']
    assert select_topics(available, None, clock=False) == ['/clock', '/lift/plant/displacement']
    assert select_topics(available, ['plant/displacement'], clock=True) == \
        ['/lift/plant/displacement']
    with pytest.raises(ValueError):
        select_topics(available, ['reference'], clock=True)
    with pytest.raises(ValueError):
        replay_tool.parse_remaps(['/a:/b'])


@pytest.mark.slow
def test_replay_republishes_values_in_order_with_timing_and_clock(tmp_path, ros_env):
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Bool
    from trajectory_msgs.msg import JointTrajectory
    steps = 300  # 3 s of bag time
    bag = write_stream(tmp_path / 'stream', steps)
    rx = Receiver({'/other/displacement': JointState, '/lift/reference': JointTrajectory,
                   '/lift/in_position': Bool, '/clock': Clock}, latched=('/lift/in_position',))
    try:
        rate = 2.0
        stats = replay_bag(bag, rate=rate, remap=['/lift/plant/displacement:=/other/displacement'],
                           spin_with=[rx.node], subscriber_timeout=10.0)
        # delivered (acknowledged) but perhaps not yet called back: process the rest
        rx.spin_until(lambda: len(rx.got['/other/displacement']) >= steps, 5.0)
    finally:
        rx.close()
    assert stats.missing_subscribers == []
    assert stats.published == {'/other/displacement': steps, '/lift/reference': steps // 4,
                               '/lift/in_position': 1}
    disp = rx.got['/other/displacement']
    assert len(disp) == steps
    np.testing.assert_array_equal([list(m.position) for m in disp],
                                  [position(k) for k in range(steps)])
    stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in disp]
    assert stamps == [T0_NS + k * STEP_NS for k in range(steps)]
    assert [m.points[0].positions[0] for m in rx.got['/lift/reference']] == \
        [0.01 * k for k in range(0, steps, 4)]
    assert [m.data for m in rx.got['/lift/in_position']] == [True]
    # original timing, scaled: 2.99 s of bag time at rate 2 takes 1.495 s of wall time
    span = rx.arrival['/other/displacement'][-1] - rx.arrival['/other/displacement'][0]
    bag_span = (steps - 1) * STEP_NS / 1e9
    assert bag_span / rate - 0.05 <= span <= bag_span / rate + 0.3
    # /clock from the bag's log times: monotonic, within the bag, reaching its end
    clock = [m.clock.sec * 10**9 + m.clock.nanosec for m in rx.got['/clock']]
    assert len(clock) >= steps
    assert clock == sorted(set(clock))
    assert clock[0] >= T0_NS and clock[-1] == T0_NS + (steps - 1) * STEP_NS


@pytest.mark.slow
def test_deterministic_replay_waits_for_the_node_under_test(tmp_path, ros_env):
    """A slow relay (5 ms per message, longer than the 10 ms step at rate x10) still sees
    every message once, in order, and the run takes the pipeline's time, not the bag's."""
    import rclpy
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import JointState

    from segment_lift_ros import contract
    steps = 400  # 4 s of bag time
    bag = write_stream(tmp_path / 'stream', steps)
    context = rclpy.Context()
    context.init()
    relay = Node('relay', namespace='/lift', context=context,  # a sim-time node under test
                 parameter_overrides=[Parameter('use_sim_time', value=True)])
    out = relay.create_publisher(JointState, contract.FILTERED_DISPLACEMENT, contract.LOOP_QOS)
    seen: list[list[float]] = []

    def on_input(msg: JointState) -> None:
        time.sleep(0.005)  # a slow node under test
        seen.append(list(msg.position))
        out.publish(msg)
    relay.create_subscription(JointState, contract.PLANT_DISPLACEMENT, on_input,
                              contract.LOOP_QOS)
    try:
        start = time.monotonic()
        stats = replay_bag(bag, topics=['plant/displacement'], start_offset=1.0,
                           wait_for='/lift/filtered/displacement', match='stamp',
                           spin_with=[relay], subscriber_timeout=10.0)
        wall = time.monotonic() - start
    finally:
        relay.destroy_node()
        context.try_shutdown()
    assert stats.wait_timeouts == 0 and stats.missing_subscribers == []
    assert stats.published == {'/lift/plant/displacement': steps - 100}  # 1 s skipped
    assert stats.outputs_received == steps - 100
    np.testing.assert_array_equal(seen, [position(k) for k in range(100, steps)])
    assert stats.clock_messages == steps - 100
    assert wall < 3.0 * 0.9  # not paced by the 3 s of bag time


def test_replay_tool_rejects_unknown_topics(tmp_path, ros_env, capsys):
    bag = write_stream(tmp_path / 'stream', 5)
    assert replay_tool.main([str(bag), '--topics', 'nope', '--subscriber-timeout', '0']) == 2
    assert 'not in the bag' in capsys.readouterr().err
