"""identifier node in-process: a fake plant publishes known ARX data through the topics."""
from __future__ import annotations

import time

import numpy as np
import pytest
from scipy.signal import lfilter

rclpy = pytest.importorskip('rclpy')

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

from segment_lift_ros import contract, names  # noqa: E402
from segment_lift_ros.nodes import _runtime  # noqa: E402
from segment_lift_ros.nodes.identifier import IdentifierNode  # noqa: E402

pytestmark = pytest.mark.ros
NAMESPACE = '/lift_identifier_test'
DT_NS = 10_000_000
# Left: poles 0.9, 0.6 ± 0.3j, b1 = 2 m/A per sample. Right: same poles, b1 of the wrong sign
# (valve wired backwards): identified correctly but never published.
A_TRUE = np.array([-2.1, 1.58, -0.45])
B_LEFT, B_RIGHT = 2.0, -2.0


@pytest.fixture
def suite(ros_env, request):
    extra = getattr(request, 'param', {})
    rclpy.init()
    nodes = []
    try:
        node = IdentifierNode(namespace=NAMESPACE, parameter_overrides=[
            Parameter('method', value='improved'),       # the ARX fit of eq. 7 (known ARX data)
            Parameter('min_samples', value=300), Parameter('publish_period', value=0.5)]
            + [Parameter(k, value=v) for k, v in extra.items()])
        probe = rclpy.create_node('identifier_probe', namespace=NAMESPACE)
        nodes += [node, probe]
        models = {side: [] for side in contract.SIDES}
        statuses = []
        for side in contract.SIDES:
            probe.create_subscription(Float64MultiArray, contract.model_topic(side),
                                      models[side].append, contract.LATCHED_QOS)
        probe.create_subscription(DiagnosticArray, contract.IDENTIFICATION_STATUS,
                                  statuses.append, contract.LATCHED_QOS)
        pubs = dict(
            y=probe.create_publisher(JointState, contract.FILTERED_DISPLACEMENT,
                                     contract.LOOP_QOS),
            u=probe.create_publisher(JointState, contract.VALVE_COMMAND, contract.LOOP_QOS))
        executor = _runtime.make_executor()
        for n in nodes:
            executor.add_node(n)

        def spin_until(condition, timeout=3.0):
            deadline = time.monotonic() + timeout
            while not condition() and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.005)
            return condition()

        assert spin_until(lambda: pubs['y'].get_subscription_count() > 0
                          and pubs['u'].get_subscription_count() > 0
                          and node.count_subscribers(contract.model_topic('left')) > 0
                          and node.count_subscribers(contract.IDENTIFICATION_STATUS) > 0,
                          timeout=5.0), 'discovery'
        yield dict(node=node, probe=probe, pubs=pubs, models=models, statuses=statuses,
                   spin_until=spin_until, executor=executor)
        executor.shutdown()
    finally:
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown()


def plant_data(n: int, seed: int = 1, dead_zone: float = 0.0):
    """PRBS valve currents (±10 mA, held 5 samples) through the two ARX systems (behind a
    valve dead zone, A), output offset 0.3 m and 0.1 mm white measurement noise."""
    rng = np.random.default_rng(seed)
    u = np.repeat(rng.choice([-0.01, 0.01], size=(n // 5 + 1, 2)), 5, axis=0)[:n]
    effective = np.sign(u) * np.maximum(np.abs(u) - dead_zone, 0.0)
    y = np.column_stack([lfilter([0.0, b], np.r_[1.0, A_TRUE], effective[:, i])
                         for i, b in enumerate((B_LEFT, B_RIGHT))])
    return u, 0.3 + y + 1e-4 * rng.standard_normal((n, 2))


def feed(suite, u, y, start: int = 0, command_first: bool = False):
    """Lockstep-like: measurement k, then the valve command answering it (stamp t_k)."""
    node = suite['node']
    for k in range(len(u)):
        stamp = (start + k) * DT_NS
        msgs = [(suite['pubs']['y'], contract.make_joint_state(stamp, position=y[k])),
                (suite['pubs']['u'], contract.make_joint_state(stamp, effort=u[k]))]
        before = node.counts
        for pub, msg in msgs:
            pub.publish(msg)
        assert suite['spin_until'](lambda: node.counts['learnt'] > before['learnt']
                                   and node.counts['commands'] > before['commands']), k


def latest_values(statuses, side):
    for status in statuses[-1].status:
        if status.name.endswith('/' + side):
            return {kv.key: kv.value for kv in status.values}
    raise KeyError(side)


def test_publishes_a_model_within_5_percent_of_the_truth_and_never_a_bad_one(suite):
    n = 2_500
    u, y = plant_data(n)
    # Defaults include d (the 0.3 m offset appears as d = 0.3·A(1) per sample).
    feed(suite, u, y)
    models, statuses = suite['models'], suite['statuses']
    assert suite['spin_until'](lambda: len(models['left']) > 0)
    model = contract.read_model(models['left'][-1])
    truth = np.r_[A_TRUE, B_LEFT]
    print('\nidentified left:', np.round(model, 5), ' truth:', truth)
    assert np.all(np.abs(model[:4] - truth) < 0.05 * np.abs(truth))
    assert model[4] == pytest.approx(0.3 * (1 + A_TRUE.sum()), abs=0.05 * 0.3 * 0.03 + 1e-4)
    # The right side learnt too, but its negative b1 never reaches the controllers.
    assert suite['node'].estimator('right').theta[3] < 0
    assert models['right'] == []
    assert suite['spin_until'](lambda: len(statuses) > 0)
    right = latest_values(statuses, 'right')
    assert right['valid'] == 'false' and 'b1' in right['reason']
    left = latest_values(statuses, 'left')
    assert left['valid'] == 'true' and float(left['fit']) > 0.9
    for key in ('innovation_rms', 'sigma2', 'trace_p', 'excitation'):
        assert np.isfinite(float(left[key])), key
    # 0.1 mm measurement noise: σ̂² ≈ 1e-8 m² (within a factor 2 for this record).
    assert 0.5e-8 < float(left['sigma2']) < 2e-8
    # At most one model per publish_period (0.5 s of measurement time = 50 samples).
    assert len(models['left']) <= n // 50 + 1


def test_no_model_before_min_samples_and_late_subscriber_gets_the_latched_one(suite):
    u, y = plant_data(600, seed=2)
    feed(suite, u[:250], y[:250])
    suite['spin_until'](lambda: False, timeout=0.2)
    assert suite['models']['left'] == []
    feed(suite, u[250:], y[250:], start=250)
    assert suite['spin_until'](lambda: len(suite['models']['left']) > 0)
    late = []
    suite['probe'].create_subscription(Float64MultiArray, contract.model_topic('left'),
                                       late.append, contract.LATCHED_QOS)
    assert suite['spin_until'](lambda: len(late) == 1)
    assert list(late[0].data) == list(suite['models']['left'][-1].data)


def test_malformed_messages_and_gaps_do_not_crash_the_node(suite):
    node = suite['node']
    bad = contract.make_joint_state(0, position=[0.1, 0.2])
    bad.name = ['left_cylinder', 'middle_cylinder']
    suite['pubs']['y'].publish(bad)
    no_effort = contract.make_joint_state(0, position=[0.1, 0.2])
    suite['pubs']['u'].publish(no_effort)
    assert suite['spin_until'](lambda: node.counts['invalid_messages'] == 2)
    u, y = plant_data(100, seed=3)
    feed(suite, u[:50], y[:50])
    feed(suite, u[50:], y[50:], start=80)         # 0.3 s gap
    assert node.counts['gaps'] == 1
    assert node.counts['learnt'] == 100


@pytest.mark.parametrize('suite', [{'dead_zone_left': 0.004, 'dead_zone_right': 0.004}],
                         indirect=True)
def test_dead_zone_is_removed_so_b1_is_per_effective_ampere(suite):
    u, y = plant_data(1_200, seed=4, dead_zone=0.004)
    feed(suite, u, y)
    assert suite['spin_until'](lambda: len(suite['models']['left']) > 0)
    model = contract.read_model(suite['models']['left'][-1])
    # Identified on the raw ±10 mA command, b1 would come out 0.6x (6 of 10 mA act).
    assert model[3] == pytest.approx(B_LEFT, rel=0.05)


def test_progress_announces_ready_once_matched_then_echoes_each_measurement(suite):
    """``identification/progress``: what a lockstep plant paces on (latched 'ready' once the
    loop inputs have publishers, then the stamp of every measurement taken in: a malformed
    one too, so that a run of refused estimates cannot hold the plant)."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Header
    progress: list = []
    deep = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)     # no echo overwritten
    suite['probe'].create_subscription(Header, names.IDENTIFIER_PROGRESS, progress.append,
                                       deep)
    assert suite['spin_until'](lambda: len(progress) == 1)      # the latched first message
    assert progress[0].frame_id == names.PROGRESS_READY
    assert contract.stamp_to_ns(progress[0].stamp) == 0
    bad = contract.make_joint_state(DT_NS, position=[0.1, 0.2])
    bad.name = ['left_cylinder', 'middle_cylinder']
    suite['pubs']['y'].publish(bad)
    u, y = plant_data(5, seed=5)
    feed(suite, u, y, start=3)
    assert suite['spin_until'](lambda: len(progress) == 7)
    assert [contract.stamp_to_ns(m.stamp) for m in progress[1:]] == [
        DT_NS] + [k * DT_NS for k in range(3, 8)]
    assert suite['node'].counts['invalid_messages'] == 1


def test_progress_waits_for_the_loop_inputs_to_match(ros_env):
    """Without a publisher of its inputs the identifier never says ready: a plant pacing on
    it would run pace_lag steps that a late-matching identifier could not echo."""
    from std_msgs.msg import Header
    rclpy.init()
    nodes = []
    try:
        node = IdentifierNode(namespace=NAMESPACE + '_unmatched')
        probe = rclpy.create_node('progress_probe', namespace=NAMESPACE + '_unmatched')
        nodes += [node, probe]
        progress: list = []
        probe.create_subscription(Header, names.IDENTIFIER_PROGRESS, progress.append,
                                  contract.LATCHED_QOS)
        executor = _runtime.make_executor()
        for n in nodes:
            executor.add_node(n)
        deadline = time.monotonic() + 1.0
        while time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.01)
        assert progress == [] and node.count_subscribers(names.IDENTIFIER_PROGRESS) > 0
        pubs = [probe.create_publisher(JointState, topic, contract.LOOP_QOS)
                for topic in (contract.FILTERED_DISPLACEMENT, contract.VALVE_COMMAND)]
        deadline = time.monotonic() + 5.0
        while not progress and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.01)
        assert [m.frame_id for m in progress] == [names.PROGRESS_READY], pubs
        executor.shutdown()
    finally:
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown()
