"""displacement_filter node in-process: one output per step, same stamp; malformed messages and
refused stamps get none."""
from __future__ import annotations

import math
import time

import pytest

rclpy = pytest.importorskip('rclpy')

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from segment_lift_ros import contract  # noqa: E402
from segment_lift_ros.nodes import _runtime  # noqa: E402
from segment_lift_ros.nodes.displacement_filter import DisplacementFilterNode  # noqa: E402

pytestmark = pytest.mark.ros
NAMESPACE = '/lift_filter_test'
DT_NS = 10_000_000        # 10 ms loop


@pytest.fixture
def suite(ros_env):
    """The filter node and a probe node on one EventsExecutor, discovery done."""
    rclpy.init()
    nodes = []
    try:
        # Stamps from 0 here, the node on the wall clock: no clock check (core tests cover it).
        node = DisplacementFilterNode(namespace=NAMESPACE, parameter_overrides=[
            Parameter('stamp_clock_window', value=0.0)])
        probe = rclpy.create_node('filter_probe', namespace=NAMESPACE)
        nodes += [node, probe]
        outputs, statuses = [], []
        pub = probe.create_publisher(JointState, contract.PLANT_DISPLACEMENT, contract.LOOP_QOS)
        probe.create_subscription(JointState, contract.FILTERED_DISPLACEMENT, outputs.append,
                                  contract.LOOP_QOS)
        probe.create_subscription(DiagnosticArray, contract.FILTER_STATUS, statuses.append,
                                  contract.LATCHED_QOS)
        executor = _runtime.make_executor()
        for n in nodes:
            executor.add_node(n)

        def spin_until(condition, timeout=3.0):
            deadline = time.monotonic() + timeout
            while not condition() and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.01)
            return condition()

        assert spin_until(lambda: pub.get_subscription_count() > 0
                          and node.count_subscribers(contract.FILTERED_DISPLACEMENT) > 0,
                          timeout=5.0), 'discovery'
        yield dict(node=node, pub=pub, outputs=outputs, statuses=statuses,
                   spin_until=spin_until)
        executor.shutdown()
    finally:
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown()


def measurement(k: int, stamp_ns: int | None = None) -> JointState:
    """A 7 mm/s (left) and 5 mm/s (right) ramp sampled at 10 ms."""
    t = k * DT_NS * 1e-9
    stamp = k * DT_NS if stamp_ns is None else stamp_ns
    return contract.make_joint_state(stamp, position=[0.1 + 0.007 * t, 0.2 + 0.005 * t],
                                     effort=[1.0e4, 1.1e4])


def test_every_step_gets_exactly_one_output_with_its_stamp_and_malformed_messages_none(suite):
    n_messages = 40
    inputs = [measurement(k) for k in range(n_messages)]
    malformed = {10, 20, 25}
    inputs[10].name = ['left_cylinder', 'middle_cylinder']           # wrong joint name
    inputs[15].position = [math.nan, inputs[15].position[1]]        # left sensor dropout
    inputs[20].position = [0.1]                                      # wrong length
    inputs[25].name = []                                             # no names at all
    inputs[26].position = [math.inf, -math.inf]                      # both non-finite
    inputs[27].effort = [math.nan, 1.0]                              # bad effort, good position
    inputs[30].position = [inputs[30].position[0] + 0.02, inputs[30].position[1]]  # spike
    outputs = suite['outputs']
    for k, msg in enumerate(inputs):
        suite['pub'].publish(msg)
        if k in malformed:
            continue
        # Lockstep: the plant waits for the answer to this stamp before the next step.
        answered = k + 1 - sum(1 for m in malformed if m < k)
        assert suite['spin_until'](lambda: len(outputs) >= answered), f'no output for {k}'
    # No extra outputs trickle in afterwards.
    suite['spin_until'](lambda: len(outputs) > n_messages - len(malformed), timeout=0.3)
    kept = [(k, msg) for k, msg in enumerate(inputs) if k not in malformed]
    assert len(outputs) == len(kept)
    for (k, msg), out in zip(kept, outputs):
        assert contract.stamp_to_ns(out.header.stamp) == contract.stamp_to_ns(msg.header.stamp)
        sample = contract.read_joint_state(out, require=('position', 'velocity'))
        t = k * DT_NS * 1e-9
        # Filtered estimate on the ramp (within 0.2 mm: spike and dropouts bridged).
        assert sample.position == pytest.approx([0.1 + 0.007 * t, 0.2 + 0.005 * t], abs=2e-4)

    node = suite['node']
    counts = node.counts
    assert counts['messages'] == n_messages
    assert counts['published'] == n_messages - 3
    assert counts['invalid_messages'] == 3                 # names, length, no names: refused
    assert node.stage.per_cylinder['invalid'].tolist() == [2, 1]  # dropout + inf
    assert node.stage.per_cylinder['rejected'].tolist() == [1, 0]
    assert counts['dropped_messages'] == 0

    # The node is alive: it still answers, and reports the counts on filter/status.
    suite['pub'].publish(measurement(n_messages))
    assert suite['spin_until'](lambda: len(outputs) == n_messages - 2)
    node.publish_status()
    statuses = suite['statuses']

    def latest_counts():
        if not statuses:
            return {}
        return {kv.key: kv.value for kv in statuses[-1].status[0].values}

    assert suite['spin_until'](lambda: latest_counts().get('messages') == str(n_messages + 1))
    values = latest_counts()
    assert values['rejected'] == '1' and values['invalid'] == '3'
    assert values['invalid_messages'] == '3'


def test_repeated_stamps_answer_and_backward_extra_and_far_stamps_are_refused(suite):
    outputs = suite['outputs']
    sent = [0, DT_NS, 2 * DT_NS, 2 * DT_NS, DT_NS, 2 * DT_NS + DT_NS // 4, 10**15, 3 * DT_NS]
    for stamp in sent:
        suite['pub'].publish(measurement(stamp // DT_NS, stamp_ns=stamp))
    suite['spin_until'](lambda: len(outputs) >= 5)
    suite['spin_until'](lambda: len(outputs) > 5, timeout=0.3)
    # a resend is answered again; backward, 2.5 ms-early and +11 days stamps get nothing
    assert [contract.stamp_to_ns(o.header.stamp) for o in outputs] == [
        0, DT_NS, 2 * DT_NS, 2 * DT_NS, 3 * DT_NS]
    counts = suite['node'].counts
    assert counts['repeated_stamps'] == 1
    assert counts['refused_stamps'] == 3
    assert counts['time_resets'] == 0


def test_parameters_are_described_validated_and_applied_live(ros_env):
    rclpy.init()
    try:
        node = DisplacementFilterNode(namespace=NAMESPACE)
        descriptor = node.describe_parameter('gate_min_abs')
        assert '(m)' in descriptor.description
        assert descriptor.floating_point_range[0].to_value == pytest.approx(1.2)
        assert 'm²/s⁵' in node.describe_parameter('process_noise').description
        result = node.set_parameters([Parameter('gate_sigma', value=0.0)])[0]
        assert not result.successful                          # outside the descriptor range
        result = node.set_parameters([Parameter('model', value='kalman')])[0]
        assert not result.successful and 'model' in result.reason
        assert node.stage.config.model == 'ca'
        result = node.set_parameters([Parameter('process_noise', value=1e-5)])[0]
        assert result.successful
        assert node.stage.config.process_noise == 1e-5
        node.destroy_node()
    finally:
        rclpy.try_shutdown()


def test_sample_detection_parameter_reaches_the_filter(ros_env):
    rclpy.init()
    try:
        node = DisplacementFilterNode(namespace=NAMESPACE, parameter_overrides=[
            Parameter('sensor_period', value=0.1), Parameter('sample_detection', value='change')])
        assert node.stage.config.sensor_period == 0.1
        assert node.stage.config.sample_detection == 'change'
        assert not node.set_parameters([Parameter('sample_detection', value='x')])[0].successful
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
