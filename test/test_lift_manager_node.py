"""lift_manager node in-process (EventsExecutor), driven by a fake lockstep loop, no plant.

The probe publishes ``/clock`` and ``filtered/displacement`` for sim-like stamps
100 s + k·10 ms and waits for the ``reference`` of each stamp before the next one, as the
controllers would. The "plant" is an ideal follower: the next measured position is the last
reference position (one step of lag), so tracking errors stay ≤ v·Δt.
"""
from __future__ import annotations

import math
import time

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile,  # noqa: E402
                       ReliabilityPolicy)
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Bool  # noqa: E402
from std_srvs.srv import SetBool, Trigger  # noqa: E402
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint  # noqa: E402

from segment_lift_ros import contract  # noqa: E402
from segment_lift_ros.nodes import _runtime  # noqa: E402
from segment_lift_ros.nodes.lift_manager import LiftManagerNode  # noqa: E402

pytestmark = pytest.mark.ros

NS = '/lift'
T0_NS = 100_000_000_000          # first stamp: 100 s of sim time
DT_NS = 10_000_000               # 10 ms control period
START = [0.200, 0.201]           # m, initial measured position
RECORD_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)


def status_values(msg: DiagnosticArray) -> dict[str, str]:
    return {kv.key: kv.value for kv in msg.status[0].values}


class Loop:
    """Fake lockstep loop around one LiftManagerNode in the same process."""

    def __init__(self):
        # No controllers or synchroniser here: their liveness is not watched; the first
        # measurement may beat the first /clock: no clock check (core tests cover both).
        self.manager = LiftManagerNode(
            namespace=NS, parameter_overrides=[Parameter('use_sim_time', value=True),
                                               Parameter('output_timeout_periods', value=0),
                                               Parameter('stamp_clock_window', value=0.0)])
        self.probe = Node('lift_manager_probe', namespace=NS)
        self.clock_pub = self.probe.create_publisher(Clock, '/clock', 10)
        self.measurement_pub = self.probe.create_publisher(
            JointState, contract.FILTERED_DISPLACEMENT, contract.LOOP_QOS)
        self.command_pub = self.probe.create_publisher(JointTrajectory, contract.COMMAND,
                                                       contract.LOOP_QOS)
        self.references: list[JointTrajectory] = []
        self.states: list[JointState] = []
        self.statuses: list[DiagnosticArray] = []
        self.in_position: list[bool] = []
        self.probe.create_subscription(JointTrajectory, contract.REFERENCE,
                                       self.references.append, contract.LOOP_QOS)
        self.probe.create_subscription(JointState, contract.STATE, self.states.append,
                                       contract.LOOP_QOS)
        self.probe.create_subscription(DiagnosticArray, contract.STATUS, self.statuses.append,
                                       RECORD_QOS)
        self.probe.create_subscription(Bool, contract.IN_POSITION,
                                       lambda m: self.in_position.append(m.data), RECORD_QOS)
        self.clients = {name: self.probe.create_client(kind, name) for name, kind in (
            (contract.SRV_ENABLE, SetBool), (contract.SRV_STOP, Trigger),
            (contract.SRV_ESTOP, Trigger), (contract.SRV_RESET, Trigger))}
        self.executor = _runtime.make_executor()
        self.executor.add_node(self.manager)
        self.executor.add_node(self.probe)
        self.k = 0
        self.position = np.array(START)
        self.sent_stamps: list[int] = []
        self.wait_for(self.discovered, 10.0, 'discovery')

    def discovered(self) -> bool:
        return (self.measurement_pub.get_subscription_count() >= 1
                and self.command_pub.get_subscription_count() >= 1
                and self.clock_pub.get_subscription_count() >= 1
                and all(c.service_is_ready() for c in self.clients.values())
                and bool(self.statuses) and bool(self.in_position))

    def close(self):
        self.executor.remove_node(self.manager)
        self.executor.remove_node(self.probe)
        self.executor.shutdown()
        self.probe.destroy_node()
        self.manager.destroy_node()

    def wait_for(self, condition, timeout: float = 3.0, what: str = 'condition'):
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline:
                raise AssertionError(f'timed out waiting for {what}')
            self.executor.spin_once(timeout_sec=0.01)

    def spin_for(self, seconds: float):
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.01)

    @property
    def stamp_ns(self) -> int:
        return T0_NS + self.k * DT_NS

    def step(self, count: int = 1) -> JointTrajectory:
        """Publish clock + measurement for the next stamp(s), wait for their references."""
        for _ in range(count):
            stamp = self.stamp_ns
            clock = Clock()
            clock.clock = contract.ns_to_stamp(stamp)
            self.clock_pub.publish(clock)
            self.measurement_pub.publish(contract.make_joint_state(
                stamp, position=self.position, velocity=[0.0, 0.0]))
            self.sent_stamps.append(stamp)
            self.wait_for(lambda: any(contract.stamp_to_ns(r.header.stamp) == stamp
                                      for r in self.references[-3:]), 3.0, f'reference {stamp}')
            reference = self.references[-1]
            if reference.points:                       # the ideal follower
                self.position = np.array(contract.read_reference(reference).position)
            self.k += 1
        return self.references[-1]

    def step_until(self, condition, max_steps: int, what: str):
        for _ in range(max_steps):
            if condition():
                return
            self.step()
        raise AssertionError(f'{what} not reached in {max_steps} steps')

    def call(self, name: str, data: bool | None = None):
        kind = SetBool if name == contract.SRV_ENABLE else Trigger
        request = kind.Request()
        if data is not None:
            request.data = data
        future = self.clients[name].call_async(request)
        self.wait_for(future.done, 3.0, f'{name} response')
        return future.result()

    def send(self, points, names=contract.JOINT_NAMES, stamp_ns: int = 0):
        """Publish a command: ``points`` is a list of (positions, time_from_start[, vel])."""
        msg = JointTrajectory()
        msg.header.stamp = contract.ns_to_stamp(stamp_ns)
        msg.joint_names = list(names)
        for point in points:
            p = JointTrajectoryPoint()
            p.positions = [float(v) for v in point[0]]
            p.time_from_start = contract.sec_to_duration(point[1])
            if len(point) > 2:
                p.velocities = [float(v) for v in point[2]]
            msg.points.append(p)
        self.command_pub.publish(msg)

    def latest_status(self) -> dict[str, str]:
        return status_values(self.statuses[-1])

    def wait_status(self, predicate, what: str, since: int | None = None) -> DiagnosticArray:
        """The first status from index ``since`` (default: from now on; nothing spins
        between publishing a command and this call) that satisfies ``predicate``."""
        seen = len(self.statuses) if since is None else since

        def found():
            return any(predicate(s) for s in self.statuses[seen:])
        self.wait_for(found, 3.0, what)
        return next(s for s in self.statuses[seen:] if predicate(s))


@pytest.fixture
def loop(ros_env):
    rclpy.init()
    harness = Loop()
    try:
        yield harness
    finally:
        harness.close()
        rclpy.shutdown()


def state_is(name):
    return lambda s: status_values(s)['state'] == name


def test_one_reference_per_measurement_disabled_while_idle(loop):
    loop.step(20)
    loop.spin_for(0.2)            # anything extra would arrive now
    stamps = [contract.stamp_to_ns(r.header.stamp) for r in loop.references]
    assert stamps == loop.sent_stamps
    assert all(len(r.points) == 0 for r in loop.references)          # disabled in IDLE
    assert [contract.stamp_to_ns(s.header.stamp) for s in loop.states] == loop.sent_stamps
    np.testing.assert_allclose(loop.states[-1].position, START)
    assert loop.latest_status()['state'] == 'IDLE'
    assert loop.in_position == [False]
    assert loop.statuses[0].status[0].name == 'lift_manager'
    assert loop.statuses[0].status[0].hardware_id == 'segment_lift'


def test_enable_holds_then_a_command_moves_and_ends_in_position(loop):
    refused = loop.call(contract.SRV_ENABLE, True)
    assert not refused.success and 'no filtered measurement' in refused.message
    loop.step(5)
    response = loop.call(contract.SRV_ENABLE, True)
    assert response.success, response.message
    reference = contract.read_reference(loop.step())
    np.testing.assert_allclose(reference.position, START)
    np.testing.assert_allclose(reference.velocity, [0.0, 0.0])
    assert loop.latest_status()['state'] == 'HOLDING'

    goal = [0.205, 0.205]
    loop.send([(goal, 0.0)])      # at the default speed of 7 mm/s: about 0.85 s
    loop.wait_status(lambda s: status_values(s)['goal_id'] == 'goal-1', 'goal-1')
    assert loop.latest_status()['state'] == 'MOVING'
    assert loop.call(contract.SRV_ENABLE, False).message == 'moving: call stop first'
    first = len(loop.references)
    loop.step_until(lambda: loop.manager.state.value == 'HOLDING', 300, 'HOLDING')
    moving = [contract.read_reference(r) for r in loop.references[first:]]
    speeds = np.array([np.abs(r.velocity) for r in moving])
    assert speeds.max() == pytest.approx(0.007, rel=1e-3)           # default speed
    np.testing.assert_allclose(moving[-1].position, goal, atol=1e-9)
    # in_position after in_position_time = 0.2 s = 20 steps within tolerance.
    loop.step(25)
    loop.spin_for(0.05)
    assert loop.in_position[-1] is True
    assert loop.latest_status()['in_position'] == 'true'
    stamps = [contract.stamp_to_ns(r.header.stamp) for r in loop.references]
    assert stamps == loop.sent_stamps
    assert loop.call(contract.SRV_ENABLE, False).success
    assert len(loop.step().points) == 0
    assert loop.in_position[-1] is False


BAD = [
    ('wrong names', dict(points=[([0.3, 0.3], 0.0)], names=['left_cylinder', 'middle']),
     'joint names must be exactly'),
    ('NaN', dict(points=[([math.nan, 0.3], 0.0)]), 'NaN or inf'),
    ('outside stroke', dict(points=[([1.3, 1.3], 0.0)]), 'outside the stroke'),
    ('too fast', dict(points=[([0.5, 0.5], 1.0)]), 'faster than the speed limit'),
    ('time backwards', dict(points=[([0.25, 0.25], 10.0), ([0.3, 0.3], 5.0)]),
     'time going backwards'),
    ('skew', dict(points=[([0.3, 0.32], 0.0)]), 'max_goal_skew'),
    ('last velocity', dict(points=[([0.3, 0.3], 10.0, [0.01, 0.01])]), 'must be 0'),
    ('no points', dict(points=[]), 'no points'),
]


def test_bad_commands_are_refused_and_change_nothing(loop):
    loop.step()
    assert loop.call(contract.SRV_ENABLE, True).success
    loop.step(3)
    hold = contract.read_reference(loop.references[-1]).position
    for count, (case, kwargs, reason) in enumerate(BAD, start=1):
        loop.send(**kwargs)
        status = loop.wait_status(lambda s: s.status[0].level == b'\x01', f'WARN for {case}')
        assert reason in status.status[0].message, (case, status.status[0].message)
        assert status.status[0].message.startswith('HOLDING: ')
        values = status_values(status)
        assert reason in values['last_refusal'] and values['refusals'] == str(count)
        reference = contract.read_reference(loop.step())
        np.testing.assert_allclose(reference.position, hold, atol=0.0)
        np.testing.assert_allclose(reference.velocity, [0.0, 0.0], atol=0.0)
        assert loop.manager.state.value == 'HOLDING'
        assert values['goal_id'] == ''


def test_estop_disables_at_once_and_commands_are_refused_until_reset(loop):
    loop.step()
    assert loop.call(contract.SRV_ENABLE, True).success
    loop.send([([0.25, 0.25], 0.0)])
    loop.wait_status(state_is('MOVING'), 'MOVING')
    loop.step(10)
    assert contract.read_reference(loop.references[-1]).velocity.max() > 0.0
    last_stamp = loop.sent_stamps[-1]
    count, mark = len(loop.references), len(loop.statuses)
    response = loop.call(contract.SRV_ESTOP)
    assert response.success
    # The disabled reference comes at once, before any new measurement, at the last stamp.
    loop.wait_for(lambda: len(loop.references) > count, 3.0, 'immediate disabled reference')
    immediate = loop.references[count]
    assert len(immediate.points) == 0
    assert contract.stamp_to_ns(immediate.header.stamp) == last_stamp
    status = loop.wait_status(state_is('ESTOP'), 'ESTOP status', since=mark)
    assert status.status[0].level == b'\x02'
    assert all(len(loop.step().points) == 0 for _ in range(5))
    loop.send([([0.3, 0.3], 0.0)])
    # In a latched state the status stays ERROR; the refusal is in last_refusal.
    refused = loop.wait_status(
        lambda s: status_values(s)['last_refusal'] == 'in ESTOP: reset first',
        'refusal in ESTOP')
    assert status_values(refused)['state'] == 'ESTOP'
    assert refused.status[0].level == b'\x02'
    assert not loop.call(contract.SRV_ENABLE, True).success
    assert len(loop.step().points) == 0
    assert loop.call(contract.SRV_RESET).success
    assert loop.latest_status()['state'] == 'IDLE'
    assert loop.call(contract.SRV_ENABLE, True).success
    # Holds where the lift is now (the ideal follower stopped with the last reference).
    held = contract.read_reference(loop.step())
    np.testing.assert_allclose(held.position, loop.states[-1].position)


def test_stop_decelerates_then_holds_where_it_stopped(loop):
    loop.step()
    assert loop.call(contract.SRV_ENABLE, True).success
    loop.send([([0.6, 0.6], 8.0)])                 # 0.4 m in 8 s: cruises near 0.05 m/s
    loop.wait_status(state_is('MOVING'), 'MOVING')
    loop.step(200)
    v0 = contract.read_reference(loop.references[-1]).velocity
    assert v0.min() > 0.03
    assert loop.call(contract.SRV_STOP).success
    first = len(loop.references)
    loop.step_until(lambda: loop.manager.state.value == 'HOLDING', 500, 'HOLDING after stop')
    stopping = [contract.read_reference(r) for r in loop.references[first:]]
    accelerations = np.array([r.acceleration for r in stopping])
    assert np.abs(accelerations).max() <= 0.05 + 1e-9
    assert min(r.velocity.min() for r in stopping) >= -1e-12          # no reversal
    # Stopping distance from v0 at a = 0: v0·(v0/a + a/j)/2 (jerk-limited, within 1 mm).
    distance = stopping[-1].position - loop.references[first - 1].points[0].positions
    expected = v0 * (v0 / 0.05 + 0.05 / 0.5) / 2
    np.testing.assert_allclose(distance, expected, atol=1e-3)
    assert loop.call(contract.SRV_STOP).message == 'not moving'


def test_interlocks_fault_on_sync_error_and_on_stale_measurement(loop):
    loop.step()
    assert loop.call(contract.SRV_ENABLE, True).success
    loop.step()
    loop.position = loop.position + np.array([0.0, 0.012])   # 1 + 12 mm skew > 10 mm
    assert len(loop.step().points) == 0
    status = loop.wait_status(state_is('FAULT'), 'FAULT')
    assert 'sync_fault_limit' in status.status[0].message
    assert status.status[0].level == b'\x02'
    assert 'apart' in status_values(status)['fault']
    loop.send([([0.3, 0.3], 0.0)])
    loop.wait_status(lambda s: status_values(s)['last_refusal'].startswith(
        'in FAULT: reset first (cylinders 13.0 mm apart'), 'FAULT refusal')
    assert loop.call(contract.SRV_RESET).success
    loop.position = np.array(START)
    loop.step()
    assert loop.call(contract.SRV_ENABLE, True).success
    loop.step()
    # Sim time runs on (clock only) without measurements: the node-clock timeout trips
    # between measurement_timeout (0.5 s) and one check period (0.1 s) plus a step later.
    last_stamp, mark, count = loop.sent_stamps[-1], len(loop.statuses), len(loop.references)
    tripped_at = None
    for k in range(1, 100):
        clock = Clock()
        now_ns = last_stamp + k * DT_NS
        clock.clock = contract.ns_to_stamp(now_ns)
        loop.clock_pub.publish(clock)
        # the manager's clock at this step before the next one (a slow delivery would
        # otherwise let the trip show a step or two late), then its timer's turn
        loop.wait_for(lambda: loop.manager.get_clock().now().nanoseconds >= now_ns, 1.0,
                      'the clock step')
        loop.spin_for(0.003)
        if loop.manager.state.value == 'FAULT':
            tripped_at = k * DT_NS * 1e-9
            break
    assert tripped_at is not None and 0.5 < tripped_at <= 0.5 + 0.1 + 0.02, tripped_at
    status = loop.wait_status(state_is('FAULT'), 'timeout FAULT', since=mark)
    assert 'no filtered measurement' in status_values(status)['fault']
    # ... and the valves get a disabled reference at once, stamped with the last measurement.
    loop.wait_for(lambda: len(loop.references) > count, 3.0, 'disabled reference')
    assert len(loop.references[count].points) == 0
    assert contract.stamp_to_ns(loop.references[count].header.stamp) == last_stamp


@pytest.mark.parametrize('offset, words', [
    ([0.035, 0.035], 'tracking_fault_limit'),          # both 35 mm off the hold: > 30 mm
    ([-0.207, -0.208], 'outside [-0.005, 1.205] m'),   # below the bottom end stop
])
def test_tracking_and_position_interlocks_fault(loop, offset, words):
    loop.step()
    assert loop.call(contract.SRV_ENABLE, True).success
    loop.step()
    mark = len(loop.statuses)
    loop.position = loop.position + np.array(offset)
    assert len(loop.step().points) == 0                 # that very stamp is disabled
    status = loop.wait_status(state_is('FAULT'), 'FAULT', since=mark)
    assert words in status_values(status)['fault'], status_values(status)['fault']
    assert loop.in_position[-1] is False


def test_wall_clock_watchdog_only_flags_a_paused_loop(loop):
    loop.step()
    assert loop.call(contract.SRV_ENABLE, True).success
    loop.step()
    mark = len(loop.statuses)
    loop.spin_for(0.8)        # lockstep paused for 0.8 s of wall time; sim time stands still
    status = loop.wait_status(lambda s: status_values(s)['measurement_stalled_wall'] == 'true',
                              'wall watchdog flag', since=mark)
    assert status_values(status)['state'] == 'HOLDING'
    assert loop.manager.state.value == 'HOLDING'
    assert len(loop.step().points) == 1                 # and the loop simply carries on
    loop.spin_for(0.05)
    assert loop.latest_status()['measurement_stalled_wall'] == 'false'
