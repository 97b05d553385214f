"""The slot-filling message builders give the same messages as the generated constructors."""
import array
import os
import subprocess
import sys

import numpy as np
import pytest
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Header
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from segment_lift_ros import contract, fast_messages
from segment_lift_ros.contract import JOINT_NAMES

NS = 12_345_678_901_234


def _reference_joint_state(position, velocity, effort, names=JOINT_NAMES):
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(NS, 1_000_000_000)
    msg.name = list(names)
    msg.position = [float(v) for v in position]
    msg.velocity = [float(v) for v in velocity]
    msg.effort = [float(v) for v in effort]
    return msg


def test_the_builders_run_the_fast_path_here():
    if os.environ.get('ROS_PYTHON_CHECK_FIELDS') == '1':
        pytest.skip('rosidl field checks are on: the generated constructors are used')
    assert fast_messages.FAST          # else the rest compares the generated path to itself


@pytest.mark.parametrize('position, velocity, effort', [
    ([0.1, -0.2], [], [1500.0, 2.5e4]),
    (np.array([0.0125, 0.5]), np.array([1e-3, -1e-3]), np.array([3.0, 4.0])),
    ([1, 2], [np.float32(0.5), np.float64(0.25)], []),            # ints and numpy scalars
    ([float('nan'), 0.3], [], []),                                  # a dropout stays a NaN
])
def test_a_joint_state_equals_and_serializes_as_the_generated_one(position, velocity, effort):
    fast = contract.make_joint_state(NS, position, velocity if len(velocity) else None,
                                     effort if len(effort) else None)
    slow = _reference_joint_state(position, velocity, effort)
    assert type(fast) is JointState
    assert serialize_message(fast) == serialize_message(slow)
    if not np.isnan(np.asarray(position, dtype=float)).any():
        assert fast == slow
    assert isinstance(fast.position, array.array) and fast.position.typecode == 'd'
    assert fast.header.stamp.sec == NS // 10**9 and fast.header.stamp.nanosec == NS % 10**9
    fast.position = [9.0, 8.0]                       # the setters still work on it
    assert list(fast.position) == [9.0, 8.0]


def test_a_reference_equals_the_generated_one():
    fast = contract.make_reference(NS, [0.1, 0.2], [0.01, 0.02], [0.0, -0.1], effort=[0.5, 0.6])
    slow = JointTrajectory()
    slow.header.stamp = Header(stamp=contract.Time(sec=NS // 10**9, nanosec=NS % 10**9)).stamp
    slow.joint_names = list(JOINT_NAMES)
    slow.points = [JointTrajectoryPoint(positions=[0.1, 0.2], velocities=[0.01, 0.02],
                                        accelerations=[0.0, -0.1], effort=[0.5, 0.6])]
    assert fast == slow and serialize_message(fast) == serialize_message(slow)
    disabled = contract.make_disabled_reference(NS)
    assert disabled.points == [] and serialize_message(disabled) == serialize_message(
        JointTrajectory(header=slow.header, joint_names=list(JOINT_NAMES)))


def test_a_clock_equals_the_generated_one():
    assert fast_messages.clock(NS) == Clock(clock=contract.Time(sec=NS // 10**9,
                                                                nanosec=NS % 10**9))


def test_a_non_number_or_a_missing_reference_field_is_refused():
    with pytest.raises(TypeError):
        contract.make_joint_state(NS, ['a', 'b'])
    with pytest.raises(TypeError):
        contract.make_reference(NS, [0.1, 0.2], None, [0.0, 0.0])


def test_message_classes_with_other_slots_get_the_generated_constructors():
    """A rosidl whose classes keep other slots: the builders must not fill unknown slots."""
    code = ('from sensor_msgs.msg import JointState\n'
            'JointState.__slots__ = list(JointState.__slots__) + ["_extra"]\n'
            'from segment_lift_ros import fast_messages as f\n'
            'assert not f.FAST\n'
            'm = f.joint_state(5, ["left", "right"], [0.1, 0.2])\n'
            'assert list(m.position) == [0.1, 0.2] and m.header.stamp.nanosec == 5\n'
            'print("generated")\n')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == 'generated'


def test_with_rosidl_field_checks_on_the_generated_constructors_are_used():
    """ROS_PYTHON_CHECK_FIELDS=1: the checked path, so a mistyped name raises there."""
    code = ('from segment_lift_ros import fast_messages as f\n'
            'assert not f.FAST\n'
            'm = f.joint_state(5, ["left", "right"], [0.1, 0.2])\n'
            'assert list(m.position) == [0.1, 0.2] and m.header.stamp.nanosec == 5\n'
            'try:\n'
            '    f.joint_state(5, [1, 2], [0.1, 0.2])\n'
            'except AssertionError:\n'
            '    print("refused")\n')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         env={**os.environ, 'ROS_PYTHON_CHECK_FIELDS': '1'}, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == 'refused'
