"""A loop node killed (SIGKILL) while the lift holds or moves, in real time: it never takes
control away silently.

One real-time suite (every node its own process, a recorder too) serves every case; after
each kill the node is started again as the launcher does, the lift reset and enabled. Ground
truth is ``plant/true_displacement``. What each kill must give:

* filter, either controller, synchroniser: a FAULT on ``status`` naming what stopped (a
  controller's ``<side>/control_effort`` or the ``valve_command`` more than
  ``output_timeout_periods`` behind the measurement; no filtered measurement for
  ``measurement_timeout``), within the stated bound of the kill;
* lift manager: nothing publishes ``status`` any more, so the test can only watch the lift:
  without a fresh reference granting motion authority the valve driver closes the valves
  after its ``command_timeout`` (0.1 s), and the lift stops (ground truth);
* every one: no motion beyond the hold (0.1 mm) or beyond the commanded path (the planned
  trajectory, continued from the last reference, plus the normal tracking band and 0.1 mm),
  measured up to 0.5 s after the kill. With the valves closed the loaded lift sinks by
  leakage, about 0.06-0.09 mm/s here: up to 0.045 mm in that window.

The liveness interlock runs at ``hostile_probe.LIVENESS_PERIODS`` = 10 periods (100 ms), not
the shipped 3, and Fast DDS without its shared-memory transport (a node started again after
a SIGKILL was not always heard through it): see ``hostile_probe`` why. Not prevented (needs
DDS-Security): a process on the same domain that publishes well-formed, correctly stamped
loop outputs in place of a dead node.
"""
from __future__ import annotations

import time

import numpy as np
import pytest

from hostile_probe import LIVENESS_PERIODS, MS, holding_rig, joint_state

pytestmark = [pytest.mark.ros, pytest.mark.slow]

MOTION_LIMIT = 1e-4          # m
WATCH = 0.5                  # s after the kill: the motion window
PERIOD = 0.01                # s
COMMAND_TIMEOUT = 0.1        # s, the plant's (valve driver's) default
MEASUREMENT_TIMEOUT = 0.5    # s, the lift manager's default
STILL = 0.06e-3              # m: "still" = moving no more than this in the rest of WATCH
PREEMPTED_RUNS = 2           # runs more of a kill case a FAULT before the kill pre-empted
RESTART_SETTLE = 4.0         # s from a restarted node up to a case (design §8: heard 0.95-3.8 s late)

# What the lift manager must say when a node dies, and by when (ms after the kill): a dead
# controller or synchroniser, at the measurement stamp it notices it on, liveness 10 periods
# + one period + 50 ms of margin (seen by the probe 100 ms later at most); a dead filter
# leaves no measurement to step on, so its stale-measurement timer (checked every 0.1 s)
# trips after measurement_timeout + 0.1 s, + 100 ms of margin, as seen by the probe.
EXPECTED = {
    'smc_left': ('no left/control_effort', (LIVENESS_PERIODS + 1) * PERIOD * 1e3 + 50.0),
    'smc_right': ('no right/control_effort', (LIVENESS_PERIODS + 1) * PERIOD * 1e3 + 50.0),
    'synchroniser': ('no valve_command', (LIVENESS_PERIODS + 1) * PERIOD * 1e3 + 50.0),
    'displacement_filter': ('no filtered measurement',
                            (MEASUREMENT_TIMEOUT + 0.1) * 1e3 + 100.0),
}


@pytest.fixture(scope='module')
def rig(tmp_path_factory):
    with holding_rig(udp_only=True, record=True,
                     bag_dir=tmp_path_factory.mktemp('kills') / 'bag') as rig:
        yield rig


def _deviation_band(rig, t0: float, t1: float) -> float:
    """Largest |y - r| (m) by stamp over the real references received in [t0, t1]."""
    truth = {s.stamp_ns: s.data[0] for s in rig.truth if t0 - 1.0 <= s.t <= t1 + 1.0}
    rows = [np.abs(truth[r.stamp_ns] - r.data) for r in rig.reference_all
            if t0 <= r.t <= t1 and r.data is not None and r.stamp_ns in truth]
    return float(np.max(rows))


def _beyond_path(rig, wall_kill: int, band: float, speed: float) -> float:
    """How far (m) the lift went beyond the commanded path after the kill: the planned
    trajectory continued at ``speed`` from the last reference the lift manager published,
    plus the normal tracking band."""
    last = max((r for r in rig.reference if r.data is not None), key=lambda r: r.stamp_ns)
    worst = -np.inf
    for s in rig.truth:
        if wall_kill <= s.stamp_ns <= wall_kill + WATCH * 1e9:
            planned = last.data + speed * max(0.0, (s.stamp_ns - last.stamp_ns) * 1e-9)
            worst = max(worst, float(np.max(s.data[0] - planned)) - band)
    return worst


def _stop_time_ms(rig, wall_kill: int) -> float:
    """Ground truth: ms from the kill until the lift is still, i.e. neither cylinder moves
    by more than STILL for the rest of the watch window (the leakage sink is below that)."""
    samples = [(s.stamp_ns, s.data[0]) for s in rig.truth
               if wall_kill <= s.stamp_ns <= wall_kill + WATCH * 1e9]
    y = np.array([p for _, p in samples])
    low = np.minimum.accumulate(y[::-1])[::-1]        # min / max of everything from i on
    high = np.maximum.accumulate(y[::-1])[::-1]
    still = np.all(high - low <= STILL, axis=1)
    first = int(np.argmax(still)) if still.any() else len(samples) - 1
    return (samples[first][0] - wall_kill) * 1e-6


def _loop_answers(rig) -> bool:
    """Valve commands (0 A without motion authority) answer fresh measurements again: the
    whole chain filter -> lift manager -> controllers -> synchroniser works."""
    now = time.monotonic()
    return len({s.stamp_ns for s in rig.valve if s.t > now - 0.3}) >= 25


def _recover(rig, name: str) -> None:
    """Start the node again, wait for the loop to answer (its stamp gates follow the new
    time base after 5 messages), reset and enable until the lift holds for 1 s. The lift
    manager may hear a restarted node's output only some time after the synchroniser does
    (DDS discovery of the new writer): enabled before, it faults on the missing output (the
    safe answer) and is reset and enabled again, three times at most."""
    restarted = time.monotonic()
    rig.restart(name)
    up = time.monotonic()                   # the new process has built its node
    # every peer discovers the restarted process anew: in one CI run that took over 15 s for
    # a restarted lift manager (its status came through, its reference and services not)
    rig.spin_until(lambda: _loop_answers(rig), 40.0, 'the loop answering again')
    rig.spin_until(rig.services_ready, 40.0, "the lift manager's services")
    # a state read before the restarted lift manager's first status is the dead one's
    rig.spin_until(lambda: any(s.t > restarted for s in rig.status), 40.0,
                   'a status after the restart')
    faults = []
    for attempt in range(3):
        try:
            rig.enable_holding(timeout=10.0)
        except AssertionError:          # it faulted before HOLDING showed: reset, enable again
            if attempt == 2:
                raise
        # held 1 s, and until RESTART_SETTLE after the restart: a restarted node's peers
        # match it late and may lose its messages as they do (docs/design.md §8)
        rig.spin(max(1.0, up + RESTART_SETTLE - time.monotonic()))
        if rig.state() == 'HOLDING':
            break
        faults.append(rig.values().get('fault', ''))
    if faults:
        print(f'  (after restarting {name}: {len(faults)} FAULT(s) on enabling: {faults})')
    dead = [n for n in rig.dead() if n != 'recorder']       # killed on purpose, not restarted
    assert rig.state() == 'HOLDING' and not dead, (
        f'after restarting {name}: {rig.state()} {faults}; dead {dead}')


@pytest.mark.parametrize('phase', ['holding', 'moving'])
@pytest.mark.parametrize('name', ['displacement_filter', 'smc_left', 'smc_right', 'synchroniser',
                                  'lift_manager'])
def test_a_killed_loop_node_faults_the_lift_or_closes_the_valves(rig, name, phase):
    """SIGKILL ``name`` while the lift holds, or 1 s into a 7 mm/s lift: the FAULT with its
    reason within the bound of EXPECTED (the lift manager: no status any more), no motion
    beyond the hold or the commanded path, and, moving, the lift still within the command
    timeout (or the FAULT) + 150 ms (the spool and the load coasting, 0.05-0.2 mm).

    A case whose FAULT is stamped before the kill (a liveness FAULT of a loop that stalled
    on its own just before it, the safe answer; a clean-clone run of 2026-12-24: a restarted
    synchroniser went unheard 2.8 s after its start, its FAULT stamped 134 ms before the
    kill; 2 seen in about 100 kill cases) says nothing about the kill: it runs again,
    at most ``PREEMPTED_RUNS`` times, and each run's motion is checked all the same."""
    dead, figures = _kill_case(rig, name, phase)
    for _ in range(PREEMPTED_RUNS):
        if not _preempted(figures):
            break
        print(f'  (the FAULT came {figures["last_measurement_ms"] - figures["fault_stamp_ms"]:.0f}'
              f' ms before the last measurement before the kill: the case runs again)')
        _assert_safe(dead, figures, name, phase)     # whatever faulted it, nothing moved
        dead, figures = _kill_case(rig, name, phase)
    assert not _preempted(figures), (
        f'pre-empted {PREEMPTED_RUNS + 1} times by a FAULT before the kill: {figures}')

    _assert_safe(dead, figures, name, phase)
    if name in EXPECTED:
        text, bound_ms = EXPECTED[name]
        assert figures['state'] == 'FAULT', figures
        assert text in figures['fault'], figures
        if name == 'displacement_filter':       # a timer fault: stamped with the last one
            assert figures['fault_seen_ms'] <= bound_ms, figures
        else:                                   # stamped with the measurement it saw it at
            assert 0.0 < figures['fault_stamp_ms'] <= bound_ms, figures
            assert figures['fault_seen_ms'] <= bound_ms + 100.0, figures
    else:
        assert figures['statuses_after_kill'] == 0


def _assert_safe(dead: list[str], figures: dict, name: str, phase: str) -> None:
    """Only the killed node died; no motion beyond the hold or the path; stopped in time."""
    assert dead == [name], dead
    if phase == 'holding':
        assert figures['motion_mm'] <= MOTION_LIMIT * 1e3, figures
    else:
        assert figures['beyond_path_mm'] <= MOTION_LIMIT * 1e3, figures
        limit_ms = min(COMMAND_TIMEOUT * 1e3, EXPECTED.get(name, ('', 1e9))[1]) + 150.0
        if name == 'displacement_filter':
            limit_ms = COMMAND_TIMEOUT * 1e3 + 150.0
        assert figures['stopped_after_ms'] <= limit_ms, figures


def _preempted(figures: dict) -> bool:
    """The FAULT is stamped more than two periods before the last measurement the probe had
    before the kill: no node's kill can have caused it (a dead filter's FAULT carries the
    last measurement the lift manager had, which is that one or a later one)."""
    if 'fault_stamp_ms' not in figures:
        return False
    return figures['fault_stamp_ms'] < figures['last_measurement_ms'] - 2 * PERIOD * 1e3


def _kill_case(rig, name: str, phase: str) -> tuple[list[str], dict]:
    """One kill of ``name`` while ``phase``, the node started again after it: (the dead
    processes seen after the kill, the case's figures)."""
    hold = rig.enable_holding()
    speed = 0.0
    if phase == 'moving':
        moved_at = rig.move(float(hold.mean()) + 0.1)
        rig.spin(1.0)
        band = _deviation_band(rig, moved_at + 0.5, time.monotonic())
        speed = 0.007
    else:
        rig.spin(0.3)
        band = 0.0
    y0 = rig.position().copy()
    t_kill, wall_kill = rig.kill(name)
    rig.spin(max(WATCH, EXPECTED.get(name, ('', 0.0))[1] * 1e-3) + 0.2)
    dead = rig.dead()
    figures = {}
    if phase == 'holding':
        y = np.array([s.data[0] for s in rig.truth
                      if wall_kill <= s.stamp_ns <= wall_kill + WATCH * 1e9])
        figures['motion_mm'] = float(np.max(np.abs(y - y0))) * 1e3
    else:
        figures['beyond_path_mm'] = _beyond_path(rig, wall_kill, band, speed) * 1e3
        figures['travel_mm'] = float(np.max(rig.truth_between(t_kill) - y0)) * 1e3
        figures['stopped_after_ms'] = _stop_time_ms(rig, wall_kill)
    if name in EXPECTED:
        values = rig.values()
        figures['state'] = values.get('state')
        figures['fault'] = values.get('fault', '')
        seen = [s.t for s in rig.status if s.t > t_kill and s.data[0].get('state') == 'FAULT']
        figures['fault_seen_ms'] = (seen[0] - t_kill) * 1e3 if seen else float('inf')
        if values.get('fault_stamp_ns'):        # the measurement it faulted at
            figures['fault_stamp_ms'] = (int(values['fault_stamp_ns']) - wall_kill) * 1e-6
            before = [s.stamp_ns for s in rig.truth if s.t <= t_kill]
            figures['last_measurement_ms'] = ((max(before) - wall_kill) * 1e-6 if before
                                              else 0.0)
    else:
        # by stamp (the dead lift manager's clock), not receipt: one sent just before the
        # kill may be taken late, the probe not spinning while it kills
        statuses = [s for s in rig.status if s.stamp_ns > wall_kill + 20 * MS]
        figures['statuses_after_kill'] = len(statuses)
    print(f'\nkill {name} while {phase}: ' + ', '.join(
        f'{k} {v:.3f}' if isinstance(v, float) else f'{k} {v!r}' for k, v in figures.items()))
    _recover(rig, name)                 # before any assertion: the next case needs the node
    return dead, figures


def test_a_killed_recorder_leaves_the_loop_alone(rig):
    """The recorder is no loop node: killed, the loop answers every measurement (95 %) and
    the lift holds."""
    rig.enable_holding()
    y0 = rig.position().copy()
    t_kill, _ = rig.kill('recorder')
    rig.spin(1.5)
    now = time.monotonic()
    rate = rig.valve_rate(t_kill + 0.1, now)
    # the loop's answer to each measurement of the window (a plant that missed a period on
    # a busy machine lowers the rate, not this)
    measured = {s.stamp_ns for s in rig.truth if t_kill + 0.1 <= s.t <= now}
    answered = len(measured & {s.stamp_ns for s in rig.valve}) / max(len(measured), 1)
    moved = float(np.max(np.abs(rig.truth_between(t_kill) - y0))) * 1e3
    print(f'\nkill recorder: valve commands {rate:.1f}/s, {answered:.1%} of {len(measured)} '
          f'measurements answered, motion {moved:.3f} mm, state {rig.state()}')
    assert rig.dead() == ['recorder']
    assert len(measured) >= 100 and answered >= 0.95, (len(measured), answered)
    assert rig.state() == 'HOLDING' and moved <= MOTION_LIMIT * 1e3


def test_a_malformed_valve_command_does_not_stand_in_for_a_dead_synchroniser(rig):
    """With the synchroniser dead, only well-formed valve commands may count as its answer:
    a hostile echo of NaN currents, stamped with each measurement, must not keep the lift
    manager from the liveness FAULT (the valve driver refuses them: the valves are closed)."""
    from segment_lift_ros import contract
    rig.enable_holding()
    t_kill, wall_kill = rig.kill('synchroniser')
    try:
        while time.monotonic() - t_kill < 1.5 and rig.state() != 'FAULT':
            count = len(rig.truth)
            rig.spin_until(lambda: len(rig.truth) > count, 1.0, 'a measurement')
            # the previous measurement's stamp: one the lift manager has surely seen
            rig.publish(contract.VALVE_COMMAND, joint_state(
                rig.truth[-2].stamp_ns, contract.JOINT_NAMES, effort=[np.nan, np.nan]))
        print(f'\nsynchroniser dead, NaN valve commands echoed: state {rig.state()} '
              f'{rig.values().get("fault", "")}')
        assert rig.state() == 'FAULT'
        assert 'no valve_command' in rig.values()['fault']
        fault_ms = (int(rig.values()['fault_stamp_ns']) - wall_kill) * 1e-6
        assert fault_ms <= EXPECTED['synchroniser'][1] + 10 * MS * 1e-6
    finally:
        _recover(rig, 'synchroniser')
