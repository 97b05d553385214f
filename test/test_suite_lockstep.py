"""The whole suite in lockstep: separate processes vs one process, and refused commands."""
from __future__ import annotations

import math
import time

import numpy as np
import pytest

pytestmark = [pytest.mark.ros]


@pytest.fixture
def rclpy_context(ros_env):
    import rclpy
    rclpy.init(args=['test'])
    yield
    rclpy.try_shutdown()


@pytest.mark.slow
def test_loaded_scenario_meets_requirement_and_single_process_gives_same_numbers(ros_env, tmp_path):
    from segment_lift_ros.tools.analyze import analyze_bags
    from segment_lift_ros.bagio import load_run
    from segment_lift_ros.tools.launcher import RunConfig, run
    from segment_lift_ros.tools.scenario import load_scenario

    results, runs, logs = {}, {}, {}
    for single in (False, True):
        bag = tmp_path / ('single' if single else 'multi')
        config = RunConfig(scenario=load_scenario('bench_loaded'), single_process=single,
                           record=True, bag_dir=bag, seed=7)
        suite, orchestrator = run(config)
        assert not orchestrator.refusals
        logs[single] = [' '.join(line.split()) for line in orchestrator.log]
        results[single] = analyze_bags([str(bag)])[0]
        runs[single] = load_run(str(bag))

    multi = results[False]
    assert len(multi['motions']) == 1
    motion = multi['motions'][0]
    # paper requirement (docs/design.md §6): steady-state error < 4 mm, synchronisation < 2 mm
    assert max(motion['steady_state_error']) < 4e-3
    assert motion['sync_max'] < 2e-3
    assert max(motion['final_error']) < 0.5e-3
    assert motion['r_end'] == pytest.approx([0.14, 0.14], abs=1e-9)
    assert motion['t_start'] == pytest.approx(1.0, abs=0.011)   # the scripted start time

    # the script ran on time in both: nothing issued after the step batch issues it after
    assert logs[False] == logs[True] == ['0.30 s enable', '0.30 s move', '32.00 s end']

    # same seed, same code, one process: the same numbers
    single = results[True]['motions'][0]
    a, b = runs[False], runs[True]
    common, ia, ib = np.intersect1d(a.stamp_ns, b.stamp_ns, return_indices=True)
    assert a.stamp_ns[0] == b.stamp_ns[0] == 0
    assert common.size >= 3195                      # 32 s at 100 Hz, recorded from t = 0
    for name in ('y_true', 'u', 'r', 'y_filtered'):
        x, y = getattr(a, name)[ia], getattr(b, name)[ib]
        both = np.all(np.isfinite(x) & np.isfinite(y), axis=1)
        assert both.sum() >= 3190, name             # a first/last message may race start/stop
        differs = np.flatnonzero(np.any(x[both] != y[both], axis=1))
        assert differs.size == 0, f'{name} differs from t = {common[both][differs[0]] * 1e-9:.2f} s'
    for key in ('steady_state_error', 'sync_max', 'settling_time'):
        assert np.allclose(np.asarray(single[key], float), np.asarray(motion[key], float),
                           atol=1e-12, equal_nan=True), key
    # a mean over the last 0.5 s: a bag may miss its very last sample to the shutdown
    assert np.allclose(single['final_error'], motion['final_error'], atol=1e-6)


BAD_COMMANDS = {
    'wrong joint names': dict(names=['left', 'right'], points=[([0.06, 0.06], 0.0)]),
    'missing joint': dict(names=['left_cylinder'], points=[([0.06], 0.0)]),
    'duplicate joint': dict(names=['left_cylinder', 'left_cylinder'], points=[([0.06, 0.06], 0.0)]),
    'NaN': dict(points=[([math.nan, 0.06], 0.0)]),
    'inf': dict(points=[([0.06, math.inf], 0.0)]),
    'outside the stroke (above)': dict(points=[([1.5, 1.5], 0.0)]),
    'outside the stroke (below)': dict(points=[([-0.1, -0.1], 0.0)]),
    'faster than the speed limit': dict(points=[([0.5, 0.5], 0.1)]),
    'empty': dict(points=[]),
    'time going backwards': dict(points=[([0.07, 0.07], 10.0), ([0.08, 0.08], 5.0)]),
    'wrong number of positions': dict(points=[([0.06, 0.06, 0.06], 0.0)]),
}


def _command(spec):
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from segment_lift_ros import contract
    msg = JointTrajectory()
    msg.joint_names = spec.get('names', list(contract.JOINT_NAMES))
    for positions, t in spec['points']:
        point = JointTrajectoryPoint(positions=positions)
        point.time_from_start = contract.sec_to_duration(t)
        msg.points.append(point)
    return msg


@pytest.mark.slow
def test_every_malformed_command_is_refused_reported_and_moves_nothing(ros_env, rclpy_context):
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory

    from segment_lift_ros import contract
    from segment_lift_ros.nodes._runtime import make_executor
    from segment_lift_ros.tools.launcher import RunConfig, Suite
    from segment_lift_ros.tools.scenario import load_scenario

    # Unpaced, the composed loop runs the 600 s hold in 20-30 s of wall time on a fast
    # machine; a test process slowed by its 2,000-4,000 messages a second (a clean-clone run
    # once took 25 s for four refusals) then saw the plant end mid-test. So the plant never
    # ends here: the test stops it.
    suite = Suite(RunConfig(scenario=load_scenario('hold'), single_process=True, record=False,
                            overrides={'plant': {'start_paused': False, 'end_time': 1e6}}))
    node = rclpy.create_node('bad_orchestrator', namespace='/lift')
    statuses, positions, references = [], [], []
    node.create_subscription(DiagnosticArray, contract.STATUS,
                             lambda m: statuses.append({kv.key: kv.value for s in m.status
                                                        for kv in s.values} | {'_level': m.status[0].level}),
                             contract.LATCHED_QOS)
    node.create_subscription(JointState, 'plant/true_displacement',
                             lambda m: positions.append(list(m.position)), contract.LOOP_QOS)
    node.create_subscription(JointTrajectory, contract.REFERENCE,
                             lambda m: references.append(list(m.points[0].positions)
                                                         if m.points else None), contract.LOOP_QOS)
    pub = node.create_publisher(JointTrajectory, contract.COMMAND, contract.LOOP_QOS)
    executor = make_executor()
    executor.add_node(node)

    def spin_until(predicate, timeout=15.0):
        deadline = time.monotonic() + timeout
        while not predicate():
            assert time.monotonic() < deadline, 'timed out'
            assert not suite.check_alive(), suite.log_tail()
            executor.spin_once(timeout_sec=0.05)

    try:
        suite.start()
        suite.wait_for_nodes()
        spin_until(lambda: pub.get_subscription_count() > 0 and len(positions) > 100
                   and statuses and statuses[-1].get('state') == 'HOLDING')
        n0, r0 = len(positions) - 1, len(references) - 1
        hold = np.array(references[r0])
        reasons = {}
        for case, spec in BAD_COMMANDS.items():
            count = int(statuses[-1].get('refusals', '0'))
            pub.publish(_command(spec))
            spin_until(lambda: int(statuses[-1].get('refusals', '0')) > count)
            reasons[case] = statuses[-1]['last_refusal']
            assert statuses[-1]['state'] == 'HOLDING', case
        # let the loop run on for a while: nothing may start moving later either
        n = len(positions)
        spin_until(lambda: len(positions) > n + 300)
        # the reference never left the hold position, and neither cylinder left it by 0.1 mm
        assert all(r is not None and np.array_equal(r, hold) for r in references[r0:])
        moved = np.max(np.abs(np.array(positions[n0:]) - hold))
        assert moved < 1e-4, f'a cylinder moved {moved * 1e3:.3f} mm from the hold position'
        assert all(reasons.values()), reasons
        assert len(set(reasons.values())) >= 8      # distinct, specific reasons
    finally:
        executor.remove_node(node)
        node.destroy_node()
        suite.stop()


@pytest.mark.slow
def test_batch_run_reproduces_the_lockstep_ros_run(ros_env, tmp_path):
    """core.batch builds the nodes' objects from the same params: bit-identical for a seed."""
    from segment_lift_ros.core.batch import simulate
    from segment_lift_ros.bagio import load_run
    from segment_lift_ros.tools.launcher import RunConfig, run
    from segment_lift_ros.tools.scenario import load_scenario, run_params

    scenario = load_scenario('bench_loaded')
    bag = tmp_path / 'ros'
    run(RunConfig(scenario=scenario, single_process=True, bag_dir=bag, seed=11))
    ros = load_run(str(bag))
    content = run_params(scenario, {'plant': {'seed': 11}})
    batch = simulate({k[4:]: v['ros__parameters'] for k, v in content.items()},
                     scenario.script, scenario.duration)
    stamps = np.round(batch['t'] * 1e9).astype(np.int64)
    common, ia, ib = np.intersect1d(ros.stamp_ns, stamps, return_indices=True)
    assert common.size >= 3190
    for ros_name, batch_name in (('y_true', 'y_true'), ('u', 'u'), ('r', 'r')):
        x, y = getattr(ros, ros_name)[ia], batch[batch_name][ib]
        ok = np.all(np.isfinite(x) & np.isfinite(y), axis=1)
        assert ok.sum() >= 3190
        assert np.max(np.abs(x[ok] - y[ok])) <= 1e-12, ros_name


def _status_faults(bag) -> list[tuple[int, str]]:
    """(fault stamp ns, reason) of every FAULT status in the bag, read with rosbags."""
    from rosbags.highlevel import AnyReader

    from segment_lift_ros import names
    faults = []
    with AnyReader([bag]) as reader:
        topic = names.topic_name(names.DEFAULT_NAMESPACE, names.STATUS)
        connections = [c for c in reader.connections if c.topic == topic]
        for connection, _, raw in reader.messages(connections=connections):
            msg = reader.deserialize(raw, connection.msgtype)
            for status in msg.status:
                values = {kv.key: kv.value for kv in status.values}
                if values.get('state') == 'FAULT':
                    faults.append((int(values['fault_stamp_ns']), values['fault']))
    return faults


@pytest.mark.slow
def test_batch_and_lockstep_fault_at_the_same_sample_on_a_sync_overrun(ros_env, tmp_path):
    """The batch loop runs the lift manager's interlocks: a synchronisation limit (0.1 mm)
    that the loaded lift overruns trips FAULT at the same measurement in both, and both then
    close the valves at once and identically."""
    from segment_lift_ros.core.batch import BatchRun
    from segment_lift_ros.tools.launcher import RunConfig, run
    from segment_lift_ros.tools.scenario import load_scenario, run_params

    scenario = load_scenario('bench_loaded')
    overrides = {'lift_manager': {'sync_fault_limit': 1e-4}}
    content = run_params(scenario, {**overrides, 'plant': {'seed': 5}})
    batch = BatchRun({k[4:]: v['ros__parameters'] for k, v in content.items()},
                     scenario.script, scenario.duration)
    arrays = batch.run()
    assert len(batch.faults) == 1
    fault = batch.faults[0]
    assert 'apart, more than sync_fault_limit 0.1 mm' in fault.reason
    k = int(np.flatnonzero(np.round(arrays['t'] * 1e9).astype(np.int64) == fault.stamp_ns)[0])
    assert 1.0 < arrays['t'][k] < 30.0                   # during the lift, not at start
    assert np.all(arrays['u'][:k] != 0.0, axis=1).any()  # the valves worked before it ...
    assert np.all(arrays['u'][k:] == 0.0)                # ... and are closed from it on

    bag = tmp_path / 'ros'
    run(RunConfig(scenario=scenario, single_process=True, bag_dir=bag, seed=5,
                  overrides=overrides))
    faults = _status_faults(bag)
    assert faults, 'the lockstep run never reported FAULT'
    assert {stamp for stamp, _ in faults} == {fault.stamp_ns}
    assert faults[0][1] == fault.reason


@pytest.mark.slow
def test_an_estop_between_two_steps_acts_after_the_same_step_in_batch_separate_and_composed(
        ros_env, tmp_path):
    """The orchestrator's lease (docs/contract.md §6.1): however fast the composed loop runs
    with the in-process hand-over, the plant holds until the orchestrator has issued each
    script step, so an estop at 2.505 s (between two steps) closes the valves after the step
    of 2.51 s in every mode, and the runs are bit-identical to batch throughout."""
    import dataclasses

    from segment_lift_ros.bagio import load_run
    from segment_lift_ros.core.batch import BatchRun
    from segment_lift_ros.tools.launcher import RunConfig, run
    from segment_lift_ros.tools.scenario import load_scenario, run_params

    script = [{'at': 0.3, 'action': 'enable'},
              {'at': 1.0, 'action': 'move', 'positions': [0.14, 0.14]},
              {'at': 2.505, 'action': 'estop'}, {'at': 3.5, 'action': 'end'}]
    scenario = dataclasses.replace(load_scenario('bench_loaded'), name='estop_between_steps',
                                   script=script, duration=3.5, path=None)
    content = run_params(scenario, {'plant': {'seed': 3}})
    batch = BatchRun({k[4:]: v['ros__parameters'] for k, v in content.items()}, script, 3.5)
    arrays = batch.run()
    stamps = np.round(arrays['t'] * 1e9).astype(np.int64)
    k = int(np.flatnonzero(stamps == 2_510_000_000)[0])
    assert np.all(arrays['u'][k - 100:k + 1] != 0.0)     # moving up to the step of 2.51 s
    assert np.all(arrays['u'][k + 1:] == 0.0)            # closed from the next one on
    for single in (False, True):
        bag = tmp_path / ('single' if single else 'multi')
        suite, orchestrator = run(RunConfig(scenario=scenario, single_process=single,
                                            bag_dir=bag, seed=3))
        assert [' '.join(line.split()) for line in orchestrator.log] == [
            '0.30 s enable', '0.30 s move', '2.51 s estop', '3.50 s end']
        ros = load_run(str(bag))
        common, ia, ib = np.intersect1d(ros.stamp_ns, stamps, return_indices=True)
        assert common.size >= 345 and common[0] == 0
        # r: none (NaN) from the estop on; the bag's r at 2.51 s is the no-point reference
        # the lift manager sends at once on estop, stamped with that step
        keep = common != 2_510_000_000
        for name in ('y_true', 'u', 'r'):
            x, y = getattr(ros, name)[ia][keep], arrays[name][ib][keep]
            assert np.array_equal(np.isnan(x[1:-1]), np.isnan(y[1:-1])), name
            both = np.all(np.isfinite(x) & np.isfinite(y), axis=1)
            assert both.sum() >= (340 if name != 'r' else 245), name
            differs = np.flatnonzero(np.any(x[both] != y[both], axis=1))
            assert differs.size == 0, (
                f'{"composed" if single else "separate"}: {name} differs from batch from '
                f't = {common[keep][both][differs[0]] * 1e-9:.2f} s')
