"""Every writable parameter of a loop node applies on its next step; read-only ones refuse.

In-process nodes (no spinning needed: the node's own step methods are called with contract
messages), one parameter per node set live through ``set_parameters`` as ``ros2 param set``
does, and the effect seen on the node's next output.
"""
from __future__ import annotations

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')

from rclpy.parameter import Parameter  # noqa: E402

from segment_lift_ros import contract  # noqa: E402
from segment_lift_ros.core import methods  # noqa: E402

pytestmark = pytest.mark.ros


@pytest.fixture
def ros(ros_env):
    rclpy.init(args=['test'])
    yield
    rclpy.try_shutdown()


def _filtered(stamp_ns, position, velocity=(0.0, 0.0)):
    return contract.read_joint_state(contract.make_joint_state(stamp_ns, position, velocity),
                                     require=('position', 'velocity'))


def _reference(stamp_ns, position, velocity=(0.0, 0.0)):
    return contract.read_reference(contract.make_reference(stamp_ns, position, velocity,
                                                           (0.0, 0.0)))


def _every_parameter_has_unit_and_range(node, names):
    for name in names:
        descriptor = node.describe_parameter(name)
        value = node.get_parameter(name).value
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            ranges = descriptor.floating_point_range or descriptor.integer_range
            assert ranges, f'{name} has no range'
            assert '(' in descriptor.description, f'{name} has no unit: {descriptor.description}'


def test_controller_gain_set_live_changes_the_next_demand_and_method_is_read_only(ros):
    from segment_lift_ros.nodes.smc_controller import SMCControllerNode
    node = SMCControllerNode('smc_left')
    try:
        _every_parameter_has_unit_and_range(node, methods.DEFAULTS)
        inputs = lambda k: {'filtered': _filtered(k, [0.100, 0.100]),       # noqa: E731
                            'reference': _reference(k, [0.101, 0.101])}
        import copy
        for k in range(5):
            node._compute(k * 10_000_000, inputs(k))
        unchanged = copy.deepcopy(node.stage)
        assert node.set_parameters([Parameter('c1', value=120.0)])[0].successful
        after = contract.read_effort(node._compute(5 * 10_000_000, inputs(5)), 'left')[1]
        before = unchanged.step(0.100, 0.0, (0.101, 0.0, 0.0))
        assert node.controller.gains.c1 == 120.0
        assert abs(after - before) > 0.5 * abs(before) > 0   # 4x c1: a clearly larger demand
        assert not node.set_parameters([Parameter('method', value='pid')])[0].successful
        assert not node.set_parameters([Parameter('c1', value=-1.0)])[0].successful
        assert node.controller.gains.c1 == 120.0       # a refused value changed nothing
    finally:
        node.destroy_node()


def test_synchroniser_dead_zone_set_live_changes_the_next_valve_current(ros):
    from segment_lift_ros.nodes.synchroniser import SynchroniserNode
    node = SynchroniserNode()
    try:
        _every_parameter_has_unit_and_range(node, methods.DEFAULTS)
        inputs = {'filtered': _filtered(0, [0.1, 0.1]), 'reference': _reference(0, [0.1, 0.1]),
                  'left': 0.005, 'right': 0.005}
        before = np.array(node._compute(0, inputs).effort)
        assert node.set_parameters([Parameter('dead_zone_left', value=0.006)])[0].successful
        after = np.array(node._compute(10_000_000, dict(inputs)).effort)
        assert after[0] - before[0] > 2e-3             # 3.2 -> 6 mA compensation
        assert after[1] == pytest.approx(before[1], abs=1e-6)
        assert not node.set_parameters([Parameter('rated_current', value=0.02)])[0].successful
    finally:
        node.destroy_node()


def test_lift_manager_limit_set_live_applies_to_the_next_command(ros):
    from segment_lift_ros.nodes.lift_manager import LiftManagerNode
    node = LiftManagerNode(parameter_overrides=[Parameter('stamp_clock_window', value=0.0)])
    try:
        measurement = contract.make_joint_state(0, [0.1, 0.1], [0.0, 0.0])
        node._on_measurement(measurement)
        node.supervisor.enable(True)
        skewed = [[0.105, 0.104]]                       # 1 mm apart
        empty = [[]]
        assert node.supervisor.command(contract.JOINT_NAMES, skewed, empty, empty, [0.0])
        assert node.set_parameters([Parameter('max_goal_skew', value=0.0005)])[0].successful
        assert not node.supervisor.command(contract.JOINT_NAMES, skewed, empty, empty, [0.0])
        assert 'max_goal_skew 0.5 mm' in node.supervisor.status()[2]['last_refusal']
        assert not node.set_parameters([Parameter('default_speed', value=0.5)])[0].successful
        assert not node.set_parameters([Parameter('measurement_timeout', value=2.0)])[0].successful
    finally:
        node.destroy_node()


def test_identifier_publishing_rule_set_live_applies_at_the_next_check(ros):
    from segment_lift_ros.nodes.identifier import IdentifierNode
    # the ARX estimator's publishing rule (the default 'motion' counts steady samples instead)
    node = IdentifierNode(parameter_overrides=[Parameter('method', value='improved')])
    try:
        assert node.set_parameters([Parameter('min_samples', value=7)])[0].successful
        for k in range(40):                       # an exciting input: learnt from, not gated
            node.stage.measurement(k * 10_000_000, np.array([0.001 * k, 0.001 * k]))
            node.stage.command(k * 10_000_000, np.full(2, 0.01 * (-1) ** (k // 3)))
        reasons = [v.reason for v in node.stage.check()]
        assert all('of 7 samples' not in r for r in reasons), reasons   # 7 reached
        assert node.set_parameters([Parameter('min_samples', value=500)])[0].successful
        assert all('of 500 samples learnt' in v.reason for v in node.stage.check())
        assert not node.set_parameters([Parameter('forgetting_factor', value=0.95)])[0].successful
    finally:
        node.destroy_node()
