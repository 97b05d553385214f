"""The plant's time keeping (core/lockstep.py) on its own, and the real-time plant node's tick:
one period per elapsed slot, stamps on the slot grid, late steps and missed periods counted on
plant/status, the measurement published first."""
from __future__ import annotations

import time

import numpy as np
import pytest

from segment_lift_ros.core.hydraulics import DualCylinderPlant
from segment_lift_ros.core.lockstep import LockstepPacer, RealtimePacer, pace_topics

T_NS = 10_000_000      # 10 ms


class FakeClock:
    def __init__(self, t: int = 5_000_000_000) -> None:
        self.t = t

    def __call__(self) -> int:
        return self.t


def test_realtime_ticks_on_time_integrate_one_period_each_and_stamp_their_slot():
    clock = FakeClock()
    pacer = RealtimePacer(T_NS, clock)
    pacer.start()
    t0 = clock.t
    for k in range(1, 6):
        clock.t = t0 + k * T_NS + 300_000           # 0.3 ms wake-up lateness
        tick = pacer.tick()
        assert (tick.steps, tick.slot, tick.slot_ns, tick.lateness_ns) == (
            1, k, t0 + k * T_NS, 300_000)
    assert (pacer.late_steps, pacer.missed_periods, pacer.max_lateness_ns) == (0, 0, 300_000)


def test_a_late_tick_keeps_the_grid_and_is_counted_a_tick_past_the_next_slot_misses_a_period():
    clock = FakeClock()
    pacer = RealtimePacer(T_NS, clock)
    pacer.start()
    t0 = clock.t
    clock.t = t0 + T_NS + 6_000_000                # 6 ms late: a late step, same slot
    late = pacer.tick()
    assert (late.steps, late.slot_ns) == (1, t0 + T_NS)
    clock.t = t0 + 2 * T_NS + 100_000              # the next tick on time: 10 ms after the
    on_time = pacer.tick()                         # late one's stamp, not 4 ms
    assert on_time.slot_ns - late.slot_ns == T_NS and on_time.steps == 1
    clock.t = t0 + 4 * T_NS + 2_000_000            # slot 3's tick ran after slot 4 began
    skipped = pacer.tick()
    assert (skipped.steps, skipped.slot, skipped.slot_ns) == (2, 4, t0 + 4 * T_NS)
    assert (pacer.late_steps, pacer.missed_periods) == (1, 1)
    assert pacer.max_lateness_ns == 6_000_000
    clock.t += 1_000                               # a second tick in the same slot: nothing
    assert pacer.tick().steps == 0 and pacer.idle_ticks == 1 and pacer.slot == 4
    assert pacer.summary()['missed_periods'] == '1' and pacer.summary()['late_steps'] == '1'


def test_the_next_slot_is_the_first_one_not_integrated_and_a_tick_there_steps_once():
    """What the spin loop's lead waits for: a tick exactly at ``next_slot_ns`` integrates
    one period with lateness 0; after a late tick skipped a slot it is the slot after."""
    clock = FakeClock()
    pacer = RealtimePacer(T_NS, clock)
    pacer.start()
    t0 = clock.t
    assert pacer.next_slot_ns() == t0 + T_NS
    clock.t = pacer.next_slot_ns()
    tick = pacer.tick()
    assert (tick.steps, tick.lateness_ns, pacer.next_slot_ns()) == (1, 0, t0 + 2 * T_NS)
    clock.t = t0 + 3 * T_NS + 500_000                 # slot 2's tick came in slot 3
    assert pacer.tick().steps == 2 and pacer.next_slot_ns() == t0 + 4 * T_NS


def test_the_upcoming_slot_is_the_first_after_now_even_when_slots_were_missed():
    """Where a re-armed timer must start (the plant's hand-back): the first slot after now,
    not the first one not integrated, which lies in the past once ticks were missed."""
    clock = FakeClock()
    pacer = RealtimePacer(T_NS, clock)
    pacer.start()
    t0 = clock.t
    clock.t = t0 + T_NS + 100_000
    pacer.tick()                                      # slot 1 integrated
    clock.t = t0 + 3 * T_NS + 3_000_000               # slots 2 and 3 went by without a tick
    assert pacer.next_slot_ns() == t0 + 2 * T_NS       # in the past
    assert pacer.upcoming_slot_ns() == t0 + 4 * T_NS   # the grid's next slot
    clock.t = t0 + 4 * T_NS
    assert pacer.upcoming_slot_ns() == t0 + 5 * T_NS   # exactly on a slot: the one after
    tick = pacer.tick()
    assert (tick.steps, tick.lateness_ns) == (3, 0) and pacer.missed_periods == 2


def test_lockstep_pacer_steps_only_on_the_command_of_the_current_step_and_its_authority():
    pacer = LockstepPacer(0.01, paced=True, pace_lag=2)
    assert not pacer.may_start(True)                 # the pace observer has not spoken
    assert not pacer.acknowledge(0)
    assert not pacer.may_start(False) and pacer.may_start(True) and not pacer.may_start(True)
    lift = np.array([0.02, 0.02])
    assert not pacer.command(T_NS, lift)             # early: step 1 is not out
    assert pacer.command(0, lift)
    authority: dict[int, bool] = {}
    assert pacer.advance(authority.get) is None      # the reference of step 0 is not in yet
    authority[0] = False
    assert np.array_equal(pacer.advance(authority.get), [0.0, 0.0])   # no authority: 0 A
    assert pacer.stepped() and pacer.stamp_ns == T_NS
    released = []
    for k in (1, 2):
        authority[k * T_NS] = True
        pacer.command(k * T_NS, lift)
        assert np.array_equal(pacer.advance(authority.get), lift)
        released.append(pacer.stepped())
    assert released == [True, False] and pacer.held   # step 3 waits: the observer is at 0
    assert not pacer.resend_due(1e9)                 # a held step is never resent
    assert pacer.acknowledge(T_NS) and not pacer.held


def test_lockstep_pacer_waits_for_the_slowest_of_its_pace_observers():
    assert pace_topics({'pace_topic': 'recorder/progress',
                        'extra_pace_topics': ['', 'identification/progress',
                                              'recorder/progress']}) == [
        'recorder/progress', 'identification/progress']
    assert pace_topics({'pace_topic': '', 'extra_pace_topics': ['']}) == []
    pacer = LockstepPacer(0.01, observers=2, pace_lag=1)
    assert pacer.paced and pacer.acknowledged == -1
    assert not pacer.acknowledge(0, 0) and not pacer.may_start(True)   # the second is silent
    assert not pacer.acknowledge(0, 1) and pacer.may_start(True)
    lift = np.array([0.02, 0.02])
    released = []
    for k in (0, 1):
        pacer.command(k * T_NS, lift)
        assert pacer.advance(lambda stamp: True) is not None
        released.append(pacer.stepped())
    assert released == [True, False] and pacer.held    # step 2 waits for step 1's echo
    assert not pacer.acknowledge(5 * T_NS, 0)          # one observer far ahead: not enough
    assert pacer.held and pacer.acknowledged == 0
    assert pacer.acknowledge(T_NS, 1) and not pacer.held
    assert pacer.acknowledged == T_NS                  # the slowest one counts
    assert not LockstepPacer(0.01, observers=0).paced
    assert LockstepPacer(0.01, paced=True).paced       # one observer, as before


def test_lockstep_pacer_stops_at_end_time_and_resends_a_late_step():
    pacer = LockstepPacer(0.01, end_time=0.01, resend_timeout=0.3)
    assert pacer.may_start(True)
    pacer.last_send = 100.0
    assert not pacer.resend_due(100.2) and pacer.resend_due(100.31)
    pacer.command(0, np.zeros(2))
    assert pacer.advance(lambda stamp: True) is not None and pacer.stepped()
    pacer.command(T_NS, np.zeros(2))
    assert pacer.advance(lambda stamp: True) is None and pacer.finished
    assert not pacer.resend_due(1e9) and pacer.step_index == 1


# --- the node ------------------------------------------------------------------------------

rclpy = pytest.importorskip('rclpy')


@pytest.fixture
def realtime_plant(ros_env):
    from rclpy.parameter import Parameter

    from segment_lift_ros.nodes.plant import PlantNode
    rclpy.init()
    try:
        node = PlantNode(namespace='/lift_plant_pacing_test', parameter_overrides=[
            Parameter('mode', value='realtime'), Parameter('require_authority', value=False),
            Parameter('initial_position', value=[0.3, 0.3])])
        yield node
        node.destroy_node()
    finally:
        rclpy.try_shutdown()


class Recorder:
    def __init__(self, name: str, log: list) -> None:
        self.name, self.log = name, log

    def publish(self, msg) -> None:
        self.log.append((self.name, msg))


@pytest.mark.ros
def test_realtime_plant_stamps_the_slot_grid_counts_a_late_tick_and_publishes_the_measurement_first(
        realtime_plant):
    from segment_lift_ros import contract
    node = realtime_plant
    log: list = []
    node.pub_meas, node.pub_true, node.pub_pressure, node.timing.pub_status = (
        Recorder(n, log) for n in ('meas', 'true', 'pressure', 'status'))
    clock = FakeClock()
    node.pacer.clock = clock
    node.pacer.start()
    t0 = clock.t
    reference = DualCylinderPlant(node.plant.params, node.plant.disturbances)
    reference.reset(np.array([0.3, 0.3]))
    for lateness in (200_000, 7_000_000, 100_000, 23_000_000, 100_000):   # ns after slot k
        clock.t = t0 + (node.pacer.slot + 1) * T_NS + lateness
        node.timing.tick()
    stamps = [contract.stamp_to_ns(m.header.stamp) for name, m in log if name == 'meas']
    gaps = np.diff(stamps)
    # slots 1, 2, 3, then 6 (the tick of slot 4 ran 23 ms late: 4, 5, 6 integrated), 7
    np.testing.assert_allclose(gaps, [T_NS, T_NS, 3 * T_NS, T_NS], atol=50_000)
    assert node.pacer.slot == 7 and [name for name, _ in log[:3]] == ['meas', 'true', 'pressure']
    assert (node.pacer.late_steps, node.pacer.missed_periods) == (2, 2)
    node.timing.publish_status()
    status = log[-1][1].status[0]
    values = {kv.key: kv.value for kv in status.values}
    assert values['late_steps'] == '2' and values['missed_periods'] == '2'
    assert status.level == status.WARN
    for _ in range(7):                        # one period per slot, 0 A (no command held)
        reference.step(np.zeros(2), 0.01)
    assert np.array_equal(node.plant.state.position, reference.state.position)
    assert np.array_equal(node.plant.state.velocity, reference.state.velocity)


@pytest.mark.ros
def test_realtime_plant_on_its_own_timer_keeps_the_grid_through_a_stall_and_counts_the_slots(
        realtime_plant):
    """The real rcl timer: a 35 ms stall of the executor skips slots; every stamp stays on the
    grid and the skipped slots are the missed periods."""
    from sensor_msgs.msg import JointState

    from segment_lift_ros import contract
    from segment_lift_ros.nodes import _runtime
    node = realtime_plant
    stamps: list[int] = []
    missed: list[int] = []                             # the plant's count as each arrived

    def on_measurement(msg) -> None:
        stamps.append(contract.stamp_to_ns(msg.header.stamp))
        missed.append(node.pacer.missed_periods)
    node.create_subscription(JointState, contract.PLANT_DISPLACEMENT, on_measurement,
                             contract.LOOP_QOS)
    executor = _runtime.make_executor()
    executor.add_node(node)
    try:
        deadline = time.monotonic() + 0.6
        stalled = False
        while time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.005)
            if not stalled and len(stamps) >= 20:
                time.sleep(0.035)                      # the executor (and the timer) stall
                stalled = True
    finally:
        executor.remove_node(node)
        executor.shutdown()
    assert stalled and len(stamps) >= 30
    slots = np.diff(stamps) / T_NS
    assert np.all(np.abs(slots - np.round(slots)) < 0.01), slots   # on the grid, to 0.1 ms
    skipped = int(np.sum(np.round(slots) - 1))
    assert skipped >= 2                                # the stall: at least 3 slots in one tick
    assert skipped == missed[-1] - missed[0]           # what the plant counted meanwhile


@pytest.mark.ros
def test_lockstep_plant_subscribes_every_pace_observer_and_a_restarted_one_joins_at_the_present(
        ros_env):
    from rclpy.parameter import Parameter
    from std_msgs.msg import Header

    from segment_lift_ros import fast_messages, names
    from segment_lift_ros.nodes.plant import PlantNode
    rclpy.init()
    try:
        node = PlantNode(namespace='/lift_plant_observers_test', parameter_overrides=[
            Parameter('pace_topic', value=names.RECORDER_PROGRESS), Parameter('pace_lag', value=1),
            Parameter('extra_pace_topics', value=[names.IDENTIFIER_PROGRESS])])
        try:
            topics = {s.topic_name for s in node.subscriptions}
            assert {'/lift_plant_observers_test/recorder/progress',
                    '/lift_plant_observers_test/identification/progress'} <= topics
            timing, pacer = node.timing, node.timing.pacer
            assert pacer.paced and len(pacer._acks) == 2
            for observer in (0, 1):
                timing._on_progress(observer, Header(frame_id=names.PROGRESS_READY))
            assert pacer.acknowledged == 0 and pacer.may_start(True)
            sent: list = []
            node.publish_step = sent.append
            pacer.step_index, pacer.held = 50, True        # step 50 waits for step 49's echo
            timing._on_progress(0, fast_messages.header(49 * T_NS))
            assert pacer.held and sent == []                # the identifier is still at 0
            timing._on_progress(1, Header(frame_id=names.PROGRESS_READY))  # it restarted
            assert not pacer.held and sent == [50 * T_NS]
            assert pacer.acknowledged == 49 * T_NS
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown()
