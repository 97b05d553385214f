"""plant node in-process: parameters are described, the machine is read-only, faults set live act
on the next lockstep step, and a bad value is refused with a reason and changes nothing."""
from __future__ import annotations

import math
import re
import time

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')

from rclpy.parameter import Parameter  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from segment_lift_ros import contract  # noqa: E402
from segment_lift_ros.core.hydraulics import Disturbances, DualCylinderPlant  # noqa: E402
from segment_lift_ros.nodes import _runtime  # noqa: E402
from segment_lift_ros.nodes.plant import PlantNode  # noqa: E402

pytestmark = pytest.mark.ros
NAMESPACE = '/lift_plant_params_test'
START = [0.3, 0.3]          # m
LIFT = [0.02, 0.02]         # A: half the rated current
TAU, PERIOD = 0.015, 0.01   # s: nominal spool lag, loop period


@pytest.fixture
def node(ros_env):
    rclpy.init()
    try:
        plant = PlantNode(namespace=NAMESPACE)
        yield plant
        plant.destroy_node()
    finally:
        rclpy.try_shutdown()


@pytest.fixture
def loop(ros_env):
    """A lockstep plant and a probe standing in for the loop: ``answer(current)`` sends the valve
    command for the latest measurement's stamp and spins until the plant sends the next one."""
    rclpy.init()
    nodes = []
    try:
        # No lift manager here: the probe's commands are applied without motion authority.
        plant = PlantNode(namespace=NAMESPACE, parameter_overrides=[
            Parameter('initial_position', value=START),
            Parameter('require_authority', value=False)])
        probe = rclpy.create_node('plant_probe', namespace=NAMESPACE)
        nodes += [plant, probe]
        measurements = []
        probe.create_subscription(JointState, contract.PLANT_DISPLACEMENT, measurements.append,
                                  contract.LOOP_QOS)
        pub = probe.create_publisher(JointState, contract.VALVE_COMMAND, contract.LOOP_QOS)
        executor = _runtime.make_executor()
        for n in nodes:
            executor.add_node(n)

        def spin_until(condition, timeout=5.0):
            deadline = time.monotonic() + timeout
            while not condition() and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.01)
            return condition()

        def stamp(k=-1):
            return contract.stamp_to_ns(measurements[k].header.stamp)

        def answer(current):
            seen = len(measurements)
            pub.publish(contract.make_joint_state(stamp(), effort=current))
            assert spin_until(lambda: len(measurements) > seen), 'no next measurement'

        assert spin_until(lambda: measurements), 'step 0 never published (discovery)'
        yield dict(plant=plant, answer=answer, stamp=stamp, spin_until=spin_until,
                   measurements=measurements, publish=pub.publish)
        executor.shutdown()
    finally:
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown()


def reference_plant() -> DualCylinderPlant:
    plant = DualCylinderPlant()
    plant.reset(START)
    return plant


def test_a_stuck_valve_set_live_freezes_its_spool_from_the_next_step_on(loop):
    plant = loop['plant']
    reference = reference_plant()
    loop['answer'](LIFT)                                   # step 0 -> 1, both valves free
    reference.step(LIFT, PERIOD)
    s1 = 0.5 * (1.0 - math.exp(-PERIOD / TAU))             # 0.2434: spool lag toward 0.5
    before = plant.plant.state.spool
    assert before == pytest.approx([s1, s1], rel=1e-9)

    result = plant.set_parameters([Parameter('disturbance.valve_stuck', value=[1.0, 0.0])])[0]
    assert result.successful, result.reason
    assert np.array_equal(plant.plant.state.spool, before)  # nothing happens before the step
    loop['answer'](LIFT)                                   # step 1 -> 2
    s2 = 0.5 - (0.5 - s1) * math.exp(-PERIOD / TAU)        # 0.3683 on the free valve
    spool = plant.plant.state.spool
    assert spool[0] == before[0]                           # frozen exactly where it was
    assert spool[1] == pytest.approx(s2, rel=1e-9)
    # the node's plant is the core plant with the fault switched at the same step
    reference.set_disturbances(Disturbances(valve_stuck=[1.0, 0.0]))
    reference.step(LIFT, PERIOD)
    assert np.array_equal(plant.plant.state.position, reference.state.position)
    assert np.array_equal(plant.plant.state.p_rod, reference.state.p_rod)


def test_a_leakage_change_set_live_enters_the_next_step_exactly(loop):
    plant = loop['plant']
    switched, unswitched = reference_plant(), reference_plant()
    for _ in range(3):
        loop['answer']([0.0, 0.0])
        switched.step([0.0, 0.0], PERIOD)
        unswitched.step([0.0, 0.0], PERIOD)
    result = plant.set_parameters([Parameter('disturbance.leakage_factor', value=[3.0, 1.0])])[0]
    assert result.successful, result.reason
    loop['answer']([0.0, 0.0])
    switched.set_disturbances(Disturbances(leakage_factor=[3.0, 1.0]))
    switched.step([0.0, 0.0], PERIOD)
    unswitched.step([0.0, 0.0], PERIOD)
    state = plant.plant.state
    assert np.array_equal(state.p_rod, switched.state.p_rod)
    assert np.array_equal(state.p_cap, switched.state.p_cap)
    # threefold leakage from the rod chamber lowers its pressure within the one step (the
    # right side only through the coupled mechanics, far less)
    drop = unswitched.state.p_rod - state.p_rod
    assert drop[0] > 0 and abs(drop[1]) < 0.1 * drop[0]


def test_end_time_raised_live_resumes_a_finished_lockstep_run(loop):
    plant = loop['plant']
    assert plant.set_parameters([Parameter('end_time', value=0.02),
                                 Parameter('resend_timeout', value=0.05)])[0].successful
    loop['answer'](LIFT)                                   # step 0 -> 1
    loop['answer'](LIFT)                                   # step 1 -> 2 = end_time
    loop['publish'](contract.make_joint_state(loop['stamp'](), effort=LIFT))
    assert loop['spin_until'](lambda: plant.pacer.finished)
    assert plant.pacer.step_index == 2
    assert plant.set_parameters([Parameter('end_time', value=0.05)])[0].successful
    seen = len(loop['measurements'])                       # step 2 is sent again ...
    assert loop['spin_until'](lambda: len(loop['measurements']) > seen, timeout=2.0)
    assert loop['stamp']() == 2 * 10_000_000
    loop['answer'](LIFT)                                   # ... and the run goes on
    assert plant.pacer.step_index == 3 and loop['stamp']() == 3 * 10_000_000


def test_the_machine_and_the_timing_mode_are_read_only(node):
    for name, value in (('hydraulics.segment_mass', 1000.0), ('hydraulics.dead_zone', [0.1, 0.1]),
                        ('hydraulics.valve_delay', [0.01, 0.01]), ('sensor.noise_std', 1e-4),
                        ('period', 0.02), ('mode', 'realtime'), ('seed', 7),
                        ('initial_position', [0.1, 0.1])):
        result = node.set_parameters([Parameter(name, value=value)])[0]
        assert not result.successful and 'read-only' in result.reason, name
    assert node.plant.params.segment_mass == 3300.0 and node.sensor.params.noise_std == 5e-5
    assert node.get_parameter('period').value == 0.01


def test_a_bad_disturbance_or_timing_value_is_refused_with_a_reason_and_changes_nothing(node):
    before = Disturbances()
    refused = [
        [Parameter('disturbance.supply_drop', value=1.5)],               # descriptor range
        [Parameter('disturbance.leakage_factor', value=[-1.0, 1.0])],    # element range
        [Parameter('disturbance.valve_slow_factor', value=[0.0, 1.0])],  # zero spool lag
        [Parameter('disturbance.valve_stuck', value=[1.0])],             # not [left, right]
        [Parameter('disturbance.leakage_factor', value=[2.0, 2.0]),      # atomic: one bad
         Parameter('disturbance.vibration_force', value=[math.nan, 0.0])],
        [Parameter('resend_timeout', value=0.0)],
    ]
    for parameters in refused:
        result = node.set_parameters_atomically(parameters)
        assert not result.successful and result.reason, parameters
    reason = node.set_parameters([Parameter('disturbance.leakage_factor',
                                            value=[-1.0, 1.0])])[0].reason
    assert 'leakage_factor' in reason and '[0.0, 50.0]' in reason
    assert node.plant.disturbances == before
    assert list(node.get_parameter('disturbance.leakage_factor').value) == [1.0, 1.0]
    assert node.pacer.resend_timeout == 0.3


def test_timing_parameters_apply_live(node):
    changes = {'resend_timeout': 1.0, 'end_time': 5.0, 'pace_lag': 3, 'command_timeout': 0.5}
    results = node.set_parameters([Parameter(k, value=v) for k, v in changes.items()])
    assert all(r.successful for r in results)
    applied = {k: getattr(node.pacer, k) for k in changes if k != 'command_timeout'}
    assert applied | {'command_timeout': node.guard.command_timeout} == changes


def test_every_parameter_is_described_with_its_unit_and_range(node):
    bulk = node.describe_parameter('hydraulics.bulk_modulus')
    assert re.search(r'\bPa\b', bulk.description) and bulk.read_only
    assert bulk.floating_point_range[0].from_value <= 0.5 * 1.7e9
    assert bulk.floating_point_range[0].to_value >= 2.0 * 1.7e9
    leakage = node.describe_parameter('disturbance.leakage_factor')
    assert 'each in [0, 50]' in leakage.description and not leakage.read_only
    assert node.describe_parameter('sensor.dropout_side').integer_range[0].to_value == 2
    for name in node._parameters:
        if name != 'use_sim_time':
            assert node.describe_parameter(name).description, name
