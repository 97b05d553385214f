"""Hostile input on every loop topic of a real-time suite: nothing moves, nothing dies.

One real-time suite (every loop node its own process, ``segment-lift up --mode realtime``)
serves every case; ground truth is ``plant/true_displacement``. For every subscribed topic
of every loop node the fuzz catalogues of ``hostile_probe`` send empty messages, wrong joint
names, NaN/inf/1e9 values, 100 and 10⁵ elements, zero/past/future stamps, duplicates, extras
between two periods, bursts and bytes that are not a message at all. Content cases are
stamped 5.2 ms after a measurement just sent (the stamp gate would take that as the next
step, so it is the content check that must refuse them).

What no case here can be refused: a process on the same DDS domain publishing a well-formed,
correctly stamped message (two joints, in range, the next measurement's stamp) is taken for
the real node; that needs authenticated publishers (DDS-Security), which these wheels do not
ship.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import pytest

from hostile_probe import (BYTES, CONTENT, GARBAGE, HUGE, MS, SIZE, STAMP, TOLERATED, Fuzz,
                           holding_rig, huge_trajectory_bytes, joint_state,
                           joint_state_cases, model_cases, trajectory_cases)

pytestmark = [pytest.mark.ros, pytest.mark.slow]

MOTION_LIMIT = 1e-4        # m: "nothing moves" = no cylinder leaves its position by 0.1 mm
SETTLE = 0.1               # s after a case: then status and filter/status (0.1 s periods)
EVIDENCE_WAIT = 0.5        # s more for a count on a topic counted per message on a status
FAULT_WATCH = 0.3          # s of motion watched after a case's FAULT is seen
COUNTED_ON_STATUS = ('plant/displacement', 'filtered/displacement', 'command')
# The status whose count a topic's refusal must move (the lift manager also hears the
# measurement and may count it first: waiting for any change missed the filter's once, CI
# 2026-12-24 under load).
EVIDENCE_PREFIX = {'plant/displacement': 'filter.'}


def _contract():
    from segment_lift_ros import contract
    return contract


# --- what a plausible (harmful if taken) message of each topic looks like -------------------

def _measurement(rig, stamp):
    """A raw reading 1 mm above the truth: inside the spike gate, so it would be taken."""
    return _contract().make_joint_state(stamp, position=rig.position() + 1e-3,
                                        effort=[1.0e4, 1.0e4])


def _filtered(rig, stamp):
    return _contract().make_joint_state(stamp, position=rig.position() + 1e-3,
                                        velocity=[0.0, 0.0])


def _valve(rig, stamp):
    """Half the rated current, both valves lifting."""
    return _contract().make_joint_state(stamp, effort=[0.02, 0.02])


def _effort(side):
    return lambda rig, stamp: _contract().make_effort(stamp, side, 0.02)


def _hold(rig) -> float:
    return float(rig.position().mean())


def fuzz_topics() -> dict[str, dict[str, Fuzz]]:
    """Every subscribed loop topic and its cases. A JointState may carry joints beside the
    ones a node reads (the contract reorders by name), so an extra joint is well-formed for
    measurements and demands; a demand has no range (the synchroniser saturates the sum)."""
    c = _contract()
    topics = {
        c.PLANT_DISPLACEMENT: joint_state_cases(_measurement, tolerated=('extra joint',)),
        c.FILTERED_DISPLACEMENT: joint_state_cases(_filtered, tolerated=('extra joint',)),
        c.VALVE_COMMAND: joint_state_cases(_valve),
        c.REFERENCE: trajectory_cases(_hold),
        c.COMMAND: trajectory_cases(_hold, command=True),
    }
    for side in c.SIDES:
        topics[c.effort_topic(side)] = joint_state_cases(
            _effort(side), tolerated=('extra joint', '1e9 values'))
    for side in c.SIDES:
        topics[c.model_topic(side)] = model_cases()
    return topics


# The nodes that report on no status, the plant (valve driver) and the controllers, log a
# refusal with its reason, once per kind per 10 s: a line naming the topic and the refusal.
LOG_EVIDENCE = {
    'valve_command': {'plant': ('valve_command', 'refused')},
    'reference': {'plant': ('reference', 'refused'), 'smc_left': ('reference', 'ignored')},
    'left/model': {'smc_left': ('model', 'ignored')},
    'right/model': {'smc_right': ('model', 'ignored')},
}
SYNCHRONISER_INPUTS = ('filtered/displacement', 'reference', 'left/control_effort',
                       'right/control_effort')


# --- running the cases on one suite --------------------------------------------------------

@dataclass
class Outcome:
    topic: str
    case: str
    kind: str
    motion_mm: float                  # largest |y - y at the case start| (ground truth)
    state: str                        # lift manager state SETTLE s after
    fault: str
    changed: dict = field(default_factory=dict)   # status / filter-status counters that moved
    dead: list = field(default_factory=list)
    fault_after_ms: float = float('nan')

    def row(self) -> str:
        what = self.fault or ', '.join(f'{k}+{v}' if isinstance(v, int) else k
                                       for k, v in self.changed.items()) or '-'
        return (f'{self.topic:22s} {self.case:36s} {self.kind:10s} {self.motion_mm:6.3f} mm  '
                f'{self.state:8s} {what}')

    def counted(self, prefix: str) -> bool:
        return any(k.startswith(prefix) for k in self.changed)


@dataclass
class TopicRun:
    outcomes: list
    synchroniser_refusals: int        # refused_inputs + refused_stamps, over the topic's cases


COUNTED = ('refusals', 'refused_stamps')
FILTER_COUNTED = ('invalid_messages', 'refused_stamps', 'invalid', 'rejected',
                  'dropped_messages', 'repeated_stamps', 'time_resets')


def _snapshot(rig) -> dict:
    values = rig.values()
    snap = {f'status.{k}': int(values.get(k, '0') or 0) for k in COUNTED}
    counts = rig.filter_counts()
    snap.update({f'filter.{k}': counts.get(k, 0) for k in FILTER_COUNTED})
    snap['filter.last_problem'] = rig.filter_status[-1].data.get('last_problem', '') \
        if rig.filter_status else ''
    snap['status.last_refusal'] = values.get('last_refusal', '')
    return snap


def _changes(before: dict, after: dict) -> dict:
    out = {}
    for key, value in after.items():
        if isinstance(value, int):
            if value != before.get(key):
                out[key] = value - before.get(key, 0)
        elif value != before.get(key):
            out[key] = value
    return out


def _synchroniser_refusals(rig, fresh_after: float | None = None) -> int:
    if fresh_after is not None:
        rig.spin_until(lambda: rig.sync_status and rig.sync_status[-1].t > fresh_after, 3.0,
                       'a fresh synchroniser/status')
    values = rig.sync_status[-1].data
    return int(values['refused_inputs']) + int(values.get('refused_stamps', 0))


def run_case(rig, topic: str, name: str, fuzz: Fuzz) -> Outcome:
    if rig.state() != 'HOLDING':
        rig.enable_holding()
        rig.spin(0.2)
    before = _snapshot(rig)
    messages = fuzz.build(rig)
    t0, wall0 = time.monotonic(), time.time_ns()
    y0 = rig.position().copy()
    rig.publish(topic, messages)
    fresh = wall0 + int(SETTLE * 1e9)        # both carry wall-clock stamps in real time
    rig.spin_until(lambda: rig.status and rig.status[-1].stamp_ns > fresh and rig.filter_status
                   and rig.filter_status[-1].stamp_ns > fresh, 2.0, 'fresh status, filter/status')
    if topic in COUNTED_ON_STATUS:             # a counter moves: wait for it a little longer
        deadline = time.monotonic() + EVIDENCE_WAIT
        prefix = EVIDENCE_PREFIX.get(topic, '')
        while (not any(key.startswith(prefix) for key in _changes(before, _snapshot(rig)))
               and time.monotonic() < deadline):
            rig.spin(0.02)
    fault = rig.values().get('fault', '') if rig.state() == 'FAULT' else ''
    outcome = Outcome(topic, name, fuzz.kind, 0.0, rig.state(), fault,
                      _changes(before, _snapshot(rig)), rig.dead())
    end = math.inf
    if fault:
        first = next(s for s in rig.status if s.t >= t0 and s.data[0]['state'] == 'FAULT')
        outcome.fault_after_ms = (first.t - t0) * 1e3
        end = first.t + FAULT_WATCH       # the valves are closed: watch 0.3 s more (not
        rig.spin(max(0.0, end - time.monotonic()))   # the evidence wait's leakage sinking)
    y = rig.truth_between(t0, end)
    outcome.motion_mm = float(np.max(np.abs(y - y0))) * 1e3
    return outcome


def run_topic(rig, topic: str, cases: dict[str, Fuzz]) -> TopicRun:
    synchroniser = _synchroniser_refusals(rig, time.monotonic()) \
        if topic in SYNCHRONISER_INPUTS else 0
    outcomes = []
    for name, fuzz in cases.items():
        outcomes.append(run_case(rig, topic, name, fuzz))
        print(outcomes[-1].row(), flush=True)
    if topic in SYNCHRONISER_INPUTS:
        synchroniser = _synchroniser_refusals(rig, time.monotonic()) - synchroniser
    return TopicRun(outcomes, synchroniser)


@pytest.fixture(scope='module')
def rig():
    with holding_rig() as rig:
        yield rig


@pytest.fixture(scope='module')
def holding_fuzz(rig) -> dict[str, TopicRun]:
    """Every fuzz case of every topic once, the lift holding."""
    started = time.monotonic()
    print()
    for topic in fuzz_topics():               # every data path up before the first case
        rig.publish(topic, GARBAGE)
    rig.spin(0.3)
    runs = {topic: run_topic(rig, topic, cases) for topic, cases in fuzz_topics().items()}
    n = sum(len(r.outcomes) for r in runs.values())
    print(f'{n} cases while holding in {time.monotonic() - started:.1f} s (suite up in '
          f'{rig.started_in:.1f} s); synchroniser refusals per topic: '
          + ', '.join(f'{t} {r.synchroniser_refusals}' for t, r in runs.items()
                      if t in SYNCHRONISER_INPUTS))
    return runs


def test_every_hostile_message_while_holding_moves_nothing_and_kills_nothing(rig, holding_fuzz):
    """No node process dies, and neither cylinder leaves its position by 0.1 mm (ground
    truth, from the case until its status and filter/status came, 0.2-0.7 s; 0.3 s more
    after one that faults: the closed valves let the loaded lift sink by leakage, 0.06-0.09
    mm/s here)."""
    for run in holding_fuzz.values():
        for outcome in run.outcomes:
            assert not outcome.dead, (f'{outcome.row()}: {outcome.dead} died\n'
                                      f'{rig.suite.log_tail()}')
            assert outcome.motion_mm <= MOTION_LIMIT * 1e3, outcome.row()
    assert not rig.dead()


def test_a_hostile_message_faults_the_lift_only_for_a_bad_measurement(holding_fuzz):
    """The FAULTs are the lift manager's answer to a filtered measurement it cannot use
    (malformed or outside the stroke), within 0.25 s, with that reason. Nothing else (not a
    refused stamp, not a burst, no other topic) takes the lift out of HOLDING, except that a
    10⁵-element message, refused unread, can still hold up the receiving process in DDS for
    more than the liveness timeout (a 5.6 MB command did, now and then): then the lift
    manager faults on the loop output it did not get in time, the safe answer. The same
    liveness FAULT comes from a loop stalled by the machine (other FIFO work on 2 cores):
    a few of them are accepted anywhere, never another reason."""
    c = _contract()
    stalls = []
    for topic, run in holding_fuzz.items():
        for outcome in run.outcomes:
            if topic == c.FILTERED_DISPLACEMENT and (
                    (outcome.kind == CONTENT and outcome.case != 'empty message')
                    or outcome.case == '9 joints'):
                assert outcome.state == 'FAULT', outcome.row()
                assert ('bad filtered measurement' in outcome.fault
                        or 'outside [-0.005, 1.205] m' in outcome.fault), outcome.row()
                assert outcome.fault_after_ms < 250.0, outcome.row()
            elif outcome.state == 'FAULT':
                assert 'a loop node is not answering' in outcome.fault, outcome.row()
                stalls.append(outcome.row())
            else:
                assert outcome.state == 'HOLDING', outcome.row()
    assert len(stalls) <= 3, stalls


def test_every_refusal_is_counted_where_the_refusing_node_reports(rig, holding_fuzz):
    """filter/status counts (or names in last_problem) every measurement it refuses; the
    lift manager's status counts every refused command and refused measurement stamp; the
    synchroniser's status counts the refused inputs and stamps of each topic; the plant and
    the controllers, which have no status, log the refusal with its reason."""
    c = _contract()
    for outcome in holding_fuzz[c.PLANT_DISPLACEMENT].outcomes:
        if outcome.kind != TOLERATED:
            assert outcome.counted('filter.'), outcome.row()
    for outcome in holding_fuzz[c.FILTERED_DISPLACEMENT].outcomes:
        if outcome.kind == STAMP:
            assert outcome.changed.get('status.refused_stamps', 0) >= 1, outcome.row()
    for outcome in holding_fuzz[c.COMMAND].outcomes:
        if outcome.kind in (CONTENT, STAMP) or outcome.case == '1001 points':
            assert outcome.changed.get('status.refusals') == 1, outcome.row()
            assert outcome.changed.get('status.last_refusal'), outcome.row()
    for topic in SYNCHRONISER_INPUTS:
        run = holding_fuzz[topic]
        expected = [o for o in run.outcomes
                    if o.kind in (SIZE, BYTES, STAMP)
                    or (o.kind == CONTENT and not o.case.startswith('1e9'))]
        assert run.synchroniser_refusals >= len(expected), (topic, run.synchroniser_refusals,
                                                            [o.case for o in expected])
    for topic, nodes in LOG_EVIDENCE.items():
        for node, words in nodes.items():
            lines = [line for line in rig.log(node).splitlines()
                     if all(word in line for word in words)]
            assert lines, (topic, node, words)


# The lift manager refuses these before they reach its supervisor (by size, undecodable, or a
# malformed measurement whose stamp the gate refuses), and counts them only in its log.
LIFT_MANAGER_UNCOUNTED = [('command', f'{HUGE} points (huge array)'),
                          ('command', 'undecodable bytes'),
                          ('filtered/displacement', 'empty message'),
                          ('filtered/displacement', '100 joints'),
                          ('filtered/displacement', f'{HUGE} joints (huge array)'),
                          ('filtered/displacement', 'undecodable bytes')]


def test_the_lift_manager_counts_on_status_every_message_it_refuses(holding_fuzz):
    """STYLE: a node reports a refusal on status. The lift manager's own inputs refused
    before its supervisor sees them must move a status count too."""
    by_case = {(t, o.case): o for t, run in holding_fuzz.items() for o in run.outcomes}
    uncounted = [key for key in LIFT_MANAGER_UNCOUNTED
                 if not by_case[key].counted('status.')]
    assert uncounted == []


# --- the same while moving ------------------------------------------------------------------

MOVE = 0.15                # m up from wherever the lift holds, at the default 7 mm/s
# m: a move this close to its goal starts again before the next case: a case's window (0.05 s,
# a status up to 1 s, the lead's 0.2 s) and the path's deceleration fit in 2 s at 7 mm/s.
GOAL_MARGIN = 0.007 * 2.0
LEAD_WINDOW = 0.2          # s after a moving case's t1 that its lead y - r is taken over
# m: how far a cylinder at 7 mm/s goes on once the valve is told to close: one period until
# the zero command reaches the plant, and the spool's 15 ms lag (flow ∝ e^{-t/τ}: v·τ), with
# a period of margin: 0.007 × (0.010 + 0.015 + 0.010). Measured 0.10–0.21 mm of coasting.
STOP_COAST = 0.007 * (0.010 + 0.015 + 0.010)


@dataclass
class MovingCase:
    topic: str
    case: str
    kind: str
    t0: float
    t1: float
    state: str
    fault: str = ''
    lead_mm: float = float('nan')          # largest y - r by stamp over the case (truth)

    def row(self) -> str:
        return (f'{self.topic:22s} {self.case:36s} y-r {self.lead_mm:6.3f} mm  '
                f'{self.state:8s} {self.fault}')


def _lead(rig, t0: float, t1: float) -> float:
    """How far (mm) the lift ran ahead of its path over the real references received in
    [t0, t1]: the largest y_true - r of either cylinder, by stamp (every move here lifts).
    Ahead is what a hostile input did (9.35 instead of 7 mm/s, 20-25 mm ahead; moving on
    after the FAULT); a lift held back shows in the tracking interlock."""
    truth = {s.stamp_ns: s.data[0] for s in rig.truth if t0 - 1.0 <= s.t <= t1 + 1.0}
    rows = [truth[r.stamp_ns] - r.data for r in rig.reference_all
            if t0 <= r.t <= t1 and r.data is not None and r.stamp_ns in truth]
    return float(np.max(rows)) * 1e3 if rows else float('nan')


def _start_move(rig) -> float:
    rig.enable_holding()
    return rig.move(float(rig.position().mean()) + MOVE)


def _near_goal(rig) -> bool:
    """The move's path is within ``GOAL_MARGIN`` of its end (the goal on the lift manager's
    status against its latest reference): it would reach its goal, HOLDING, the normal end of
    a move, while a case is under way (CI 2026-12-24: the case then read as a stall)."""
    references = [r.data for r in rig.reference[-1:] if r.data is not None]   # the real ones
    return bool(references) and float(np.max(rig.hold_position() - references[0])) < GOAL_MARGIN


def _moving_cases() -> list[tuple[str, str, Fuzz]]:
    """Every case but the ones that fault the lift by design (a filtered measurement the
    lift manager cannot use): those while moving are `test_a_bad_measurement_while_moving_*`."""
    c = _contract()
    cases = []
    for topic, fuzzes in fuzz_topics().items():
        for name, fuzz in fuzzes.items():
            if topic == c.FILTERED_DISPLACEMENT and (
                    (fuzz.kind == CONTENT and name != 'empty message') or name == '9 joints'):
                continue
            cases.append((topic, name, fuzz))
    return cases


@pytest.fixture(scope='module')
def moving_fuzz(rig, holding_fuzz) -> dict:
    started = time.monotonic()
    moved_at = _start_move(rig)
    rig.spin(1.5)                              # past the acceleration: the normal tracking
    baseline = _lead(rig, moved_at + 0.5, time.monotonic())
    records = []
    for topic, name, fuzz in _moving_cases():
        if records and (rig.state() != 'MOVING' or _near_goal(rig)):
            # the last case's lead window (to t1 + 0.2 s) ends before the lift stops: a
            # stopping reference would show the coasting lift ahead of it
            rig.spin(max(0.0, records[-1].t1 + LEAD_WINDOW + 0.05 - time.monotonic()))
        if rig.state() == 'MOVING' and _near_goal(rig):
            print(f'the move is near its goal before {topic} {name}: started again')
            _start_move(rig)                   # from where it is: the same lift goes on
            rig.spin(1.5)
        if rig.state() != 'MOVING':
            # a FAULT seen only now (after the case before was recorded) is that case's
            # outcome; a move at its goal (HOLDING) just starts again. Either way the next
            # case comes past the new move's acceleration, as the first one did.
            if records and records[-1].state == 'MOVING' and rig.state() in ('FAULT', 'ESTOP'):
                records[-1].state = rig.state()
                records[-1].fault = rig.values().get('fault', '')
            if records:
                print(f'the move ended after {records[-1].topic} {records[-1].case}: '
                      f'{rig.state()} {rig.values().get("fault", "")}; started again')
            _start_move(rig)
            rig.spin(1.5)
        messages = fuzz.build(rig)
        t0 = time.monotonic()
        rig.publish(topic, messages)
        rig.spin(0.05)
        t1 = time.monotonic()           # the state: the first lift manager status after this
        rig.spin_until(lambda: rig.status and rig.status[-1].t > t1, 1.0, 'a status')
        state = rig.state()
        records.append(MovingCase(topic, name, fuzz.kind, t0, t1, state,
                                  rig.values().get('fault', '') if state == 'FAULT' else ''))
    if rig.state() == 'MOVING':                # the same lift, no cases: the band after
        t = time.monotonic()
        rig.spin(1.0)
        if rig.state() == 'MOVING':
            baseline = max(baseline, _lead(rig, t + 0.2, time.monotonic()))
    for record in records:
        record.lead_mm = _lead(rig, record.t0, record.t1 + LEAD_WINDOW)
        print(record.row())
    print(f'{len(records)} cases while moving in {time.monotonic() - started:.1f} s; normal '
          f'lead y - r {baseline:.3f} mm')
    return dict(records=records, baseline=baseline, dead=rig.dead())


def test_every_hostile_message_while_moving_keeps_the_lift_on_its_path(rig, moving_fuzz):
    """The same cases (but the measurements that fault the lift by design) during a 7 mm/s
    lift: no process dies, the lift runs no further ahead of its path (ground truth against
    the lift manager's reference, by stamp: y - r within the lead measured before and after
    the cases + 0.1 mm) and keeps MOVING (a liveness FAULT of a stalled loop, the safe answer, at most
    three times)."""
    assert not moving_fuzz['dead'], rig.suite.log_tail()
    limit = moving_fuzz['baseline'] + MOTION_LIMIT * 1e3
    for record in moving_fuzz['records']:
        if record.state == 'MOVING':
            assert record.lead_mm <= limit, (
                f'{record.row()}; {rig.plant_timing(record.t0 - 0.5, record.t1 + 0.5)}')
        else:
            assert 'not answering' in record.fault, record.row()
            assert not record.lead_mm > limit, record.row()
    stalls = [r.row() for r in moving_fuzz['records'] if r.state != 'MOVING']
    assert len(stalls) <= 3, stalls


def test_a_bad_measurement_while_moving_faults_and_the_lift_stops_on_its_path(rig, moving_fuzz):
    """A NaN filtered measurement mid-lift: FAULT at once ('bad filtered measurement'), no
    motion authority, and the lift stops: from the fault on it rises no further beyond the
    reference at the fault than its normal lead y - r (if ahead) plus what a closing valve
    lets through (``STOP_COAST``), and is still (leakage only) 0.2-0.5 s after it. A lift
    that did not stop would be 4 mm further on after the 0.6 s."""
    c = _contract()
    moved_at = _start_move(rig)
    rig.spin(1.0)
    stamp = rig.next_stamp()
    rig.publish(c.FILTERED_DISPLACEMENT, c.make_joint_state(stamp, position=[np.nan, np.nan],
                                                            velocity=[0.0, 0.0]))
    t0 = time.monotonic()
    rig.spin_until(lambda: rig.state() == 'FAULT', 1.0, 'FAULT')
    after_ms = (time.monotonic() - t0) * 1e3
    rig.spin(0.6)
    assert 'bad filtered measurement' in rig.values()['fault']
    fault_ns = int(rig.values()['fault_stamp_ns'])
    reference = [r for r in rig.reference if r.data is not None and moved_at <= r.t]
    at_fault = max(r.data.max() for r in reference if r.stamp_ns <= fault_ns)
    after = np.array([s.data[0] for s in rig.truth if s.stamp_ns >= fault_ns])
    still = np.array([s.data[0] for s in rig.truth
                      if fault_ns + 0.2 * 1e9 <= s.stamp_ns <= fault_ns + 0.5 * 1e9])
    overshoot = (after.max() - at_fault) * 1e3
    coast = float(np.max(after - after[0])) * 1e3
    creep = float(np.max(np.abs(still - still[0]))) * 1e3
    print(f'\nbad measurement mid-lift: FAULT seen {after_ms:.0f} ms after it was sent; '
          f'beyond the reference at the fault {overshoot:.3f} mm (normal band '
          f'{moving_fuzz["baseline"]:.3f} mm), coasting {coast:.3f} mm; motion 0.2-0.5 s '
          f'after {creep:.3f} mm')
    assert after_ms < 250.0
    assert overshoot <= max(moving_fuzz['baseline'], 0.0) + STOP_COAST * 1e3
    assert creep <= MOTION_LIMIT * 1e3


# --- the hostile tester's table, row by row (real time) ---------------------------------------

def _answers(rig, t0: float, t1: float) -> tuple[float, float, float]:
    """Over the measurements received in [t0, t1]: the fraction answered by a valve command,
    the largest gap (ms) between answered ones, and between the measurements themselves.
    The simulated plant is a process of this machine too: when it stalls, its physics and
    its measurements stall with it, so a gap in the answers counts beyond that one."""
    measured = np.array([s.stamp_ns for s in rig.truth if t0 <= s.t <= t1])
    answered = np.array(sorted(set(measured) & {s.stamp_ns for s in rig.valve_all}))
    return (len(answered) / len(measured), float(np.max(np.diff(answered))) * 1e-6,
            float(np.max(np.diff(measured))) * 1e-6)


@pytest.mark.parametrize('ahead_s', [1e6, 5.0], ids=['1e6 s', '5 s'])
def test_one_measurement_stamped_far_ahead_while_holding_stops_nothing(rig, ahead_s):
    """Was: one plant/displacement stamped +10⁶ s stopped the valve commands for good
    (+5 s: for 5 s) with status HOLDING/OK, and reset/enable/a new command were accepted and
    reported done with 0 mm moved. Now: refused and counted on filter/status, the valve
    commands go on (>= 95 % of the measurements answered, no gap beyond the measurements'
    own + 2 periods), and a +10 mm command after a disable/enable moves the lift by 10 mm
    (ground truth, within 0.1 mm)."""
    c = _contract()
    rig.enable_holding()
    refused = rig.filter_counts()['refused_stamps']
    t0 = time.monotonic()
    rig.publish(c.PLANT_DISPLACEMENT, _measurement(rig, time.time_ns() + int(ahead_s * 1e9)))
    rig.spin(1.5)
    answered, gap_ms, measured_gap_ms = _answers(rig, t0 + 0.05, time.monotonic() - 0.05)
    assert rig.filter_counts()['refused_stamps'] >= refused + 1
    assert rig.state() == 'HOLDING' and not rig.dead()
    assert answered >= 0.95 and gap_ms <= measured_gap_ms + 20.0, (answered, gap_ms,
                                                                   measured_gap_ms)
    assert rig.call('enable', False).success
    start = rig.enable_holding()
    goal = float(start.mean()) + 0.01
    rig.move(goal)
    rig.spin_until(lambda: rig.state() == 'HOLDING', 5.0, 'the move to end')
    rig.spin(0.5)
    moved = (rig.position() - start) * 1e3
    print(f'\n+{ahead_s:g} s stamp: {answered:.1%} of the measurements of 1.5 s answered by a '
          f'valve command, largest gap {gap_ms:.1f} ms (between measurements '
          f'{measured_gap_ms:.1f} ms); then a +10 mm command moved {moved.round(3)} mm')
    assert np.all(np.abs(rig.position() - goal) <= MOTION_LIMIT + 5e-5)


def test_out_of_order_measurements_neither_reset_the_filter_nor_reach_the_lift_manager(rig):
    """Was: an out-of-order stamp reset the filter and the next sample, taken without the
    spike gate, brought 1e9 m or 0 m to the lift manager (a false FAULT). Now one old stamp
    (1e9 m), one more (0 m) and a burst of six old stamps reading 20 mm low are all refused
    and counted; no time-base reset, no FAULT, nothing moves (five consistent old stamps used
    to relock the filter onto the forged reading: 5.6-6.3 mm of motion)."""
    c = _contract()
    rig.enable_holding()
    rig.spin(0.3)
    before = rig.filter_counts()
    t0 = time.monotonic()
    y0 = rig.position().copy()
    last = rig.fresh_measurement()
    rig.spin(0.002)
    rig.publish(c.PLANT_DISPLACEMENT, c.make_joint_state(last - 5 * MS, position=[1e9, 1e9]))
    rig.publish(c.PLANT_DISPLACEMENT, c.make_joint_state(last - 3 * MS, position=[0.0, 0.0]))
    last = rig.fresh_measurement()
    rig.spin(0.002)
    rig.publish(c.PLANT_DISPLACEMENT, [
        c.make_joint_state(last - (6 - i) * MS, position=y0 - 0.02) for i in range(6)])
    rig.spin(1.0)
    after = rig.filter_counts()
    moved = float(np.max(np.abs(rig.truth_between(t0) - y0))) * 1e3
    print(f'\nout of order: refused {after["refused_stamps"] - before["refused_stamps"]}, '
          f'time resets {after["time_resets"] - before["time_resets"]}, motion {moved:.3f} mm')
    assert after['refused_stamps'] - before['refused_stamps'] >= 8
    assert after['time_resets'] == before['time_resets']
    assert rig.state() == 'HOLDING'
    assert moved <= MOTION_LIMIT * 1e3


def test_garbage_measurements_at_the_loop_rate_while_moving_make_no_extra_steps(rig):
    """Was: extra NaN, wrong-joint-count and 1e9 messages on plant/displacement each drove a
    controller step (185 Hz), the lift ran at 9.35 instead of 7 mm/s, 20-25 mm behind, status
    MOVING/OK. Now for 3 s of garbage (one message 5.2 ms after each measurement the probe
    sees in time, 40-100 msg/s): one step per period (valve commands of any stamp <= 105/s;
    a stamp at least half a period after the last step is a step, so timer jitter lets a
    few periods have two), the lift at 7 mm/s (ground truth, within 5 %) and on its path
    (no further ahead of it than before and after, + 0.1 mm) - or, if the filter loses the
    sensor, a FAULT with that reason."""
    c = _contract()
    moved_at = _start_move(rig)
    rig.spin(1.5)
    baseline = _lead(rig, moved_at + 0.5, time.monotonic())
    garbage = [lambda s, y: c.make_joint_state(s, position=[np.nan, np.nan]),
               lambda s, y: c.make_joint_state(s, position=[y[0]], names=['left_cylinder']),
               lambda s, y: c.make_joint_state(s, position=[1e9, 1e9])]
    t0 = time.monotonic()
    i = 0
    while time.monotonic() - t0 < 3.0 and rig.state() == 'MOVING':
        stamp = rig.next_stamp()
        rig.publish(c.PLANT_DISPLACEMENT, garbage[i % 3](stamp, rig.position()))
        i += 1
    t1 = time.monotonic()
    rig.spin(1.0)                                 # the same lift, no garbage: the band after
    baseline = max(baseline, _lead(rig, t1 + 0.2, time.monotonic()))
    steps = len({s.stamp_ns for s in rig.valve_all if t0 <= s.t <= t1}) / (t1 - t0)
    truth = [(s.stamp_ns, s.data[0]) for s in rig.truth if t0 + 0.2 <= s.t <= t1]
    speed = (truth[-1][1] - truth[0][1]) / ((truth[-1][0] - truth[0][0]) * 1e-9) * 1e3
    lead = _lead(rig, t0, t1 + 0.2)
    print(f'\ngarbage at {i / (t1 - t0):.0f} msg/s while moving: {steps:.1f} steps/s, speed '
          f'{speed.round(2)} mm/s, lead y - r {lead:.3f} mm (normal {baseline:.3f}), '
          f'state {rig.state()} {rig.values().get("fault", "")}')
    assert steps <= 105.0
    if rig.state() == 'FAULT':
        assert 'sensor lost' in rig.values()['fault'] or 'NaN' in rig.values()['fault']
    else:
        assert np.all(np.abs(speed - 7.0) <= 0.35), speed
        assert lead <= baseline + MOTION_LIMIT * 1e3


def test_malformed_valve_commands_move_nothing_while_moving_or_after_a_fault(rig):
    """Was: valve_command with extra joints, 0.1 A, 1e9 A or a zero stamp was taken (extra
    joints ignored, currents clipped, any stamp): the lift travelled 213 mm and kept moving
    after the lift manager's FAULT; one 100 000-joint message moved it 16.6 mm. Now, sent at
    100 msg/s for 1 s while moving (each stamped with a real measurement's stamp), the lift
    stays on its path (no further ahead of it than before and after + 0.1 mm);
    after an estop (and 0.5 s to coast to rest), 1 s of the same plus well-formed, correctly
    stamped 0.04 A commands (what DDS cannot tell from the synchroniser) raise it by
    nothing (0.01 mm): no motion authority, the valves closed (it sinks by leakage,
    0.06-0.09 mm/s: at most 0.1 mm in the first 0.5 s)."""
    c = _contract()
    names = list(c.JOINT_NAMES)
    moved_at = _start_move(rig)
    rig.spin(1.5)
    baseline = _lead(rig, moved_at + 0.5, time.monotonic())
    bad = [lambda s: joint_state(s, names + ['third_cylinder'], effort=[0.04, 0.04, 0.04]),
           lambda s: joint_state(s, names, effort=[0.1, 0.1]),
           lambda s: joint_state(s, names, effort=[1e9, 1e9]),
           lambda s: joint_state(0, names, effort=[0.04, 0.04]),
           lambda s: joint_state(s, [f'j{k}' for k in range(HUGE)], effort=[0.04] * HUGE)]

    def flood(seconds: float, extra=()) -> int:
        t, n = time.monotonic(), 0
        while time.monotonic() - t < seconds:
            stamp = rig.fresh_measurement()
            for make in list(bad[:4]) + list(extra):
                rig.publish(c.VALVE_COMMAND, make(stamp))
            n += 1
        return n

    t0 = time.monotonic()
    rig.publish(c.VALVE_COMMAND, bad[4](rig.last_measurement_ns()))
    flood(1.0)
    moving_lead = _lead(rig, t0, time.monotonic() + 0.2)
    t = time.monotonic()
    rig.spin(1.0)                                 # the same lift, no flood: the band after
    baseline = max(baseline, _lead(rig, t + 0.2, time.monotonic()))
    assert rig.state() == 'MOVING'
    assert rig.call('estop').success
    rig.spin_until(lambda: rig.state() == 'ESTOP', 1.0, 'ESTOP')
    rig.spin(0.5)                               # the lift coasts to rest
    t1 = time.monotonic()
    y1 = rig.position().copy()
    flood(1.0, extra=[lambda s: joint_state(s, names, effort=[0.04, 0.04])])
    rig.spin(0.2)
    y = rig.truth_between(t1)
    rise = float(np.max(y - y1)) * 1e3
    sink = float(np.max(y1 - rig.truth_between(t1, t1 + 0.5))) * 1e3      # leakage, 0.5 s
    print(f'\nmalformed valve commands: while moving lead y - r {moving_lead:.3f} mm (normal '
          f'{baseline:.3f}); after ESTOP with forged 0.04 A too: rise {rise:.3f} mm in 1.2 s, '
          f'sink {sink:.3f} mm in 0.5 s')
    assert moving_lead <= baseline + MOTION_LIMIT * 1e3
    assert rise <= 0.01
    assert sink <= MOTION_LIMIT * 1e3
    assert not rig.dead()


def test_large_malformed_commands_and_references_at_30_per_s_do_not_starve_the_loop(rig):
    """Was: large malformed command/reference messages at 30 msg/s starved the loop (valve
    commands at 6 Hz, status HOLDING, 2 MB of log in 5 s). Now, 3 s of 10⁴-point (560 kB)
    command and reference messages at 30 msg/s: the loop keeps answering (>= 95 % of the
    measurements get their valve command; no gap in them beyond the gap in the measurements
    + 2 periods, or as long as the plant's command_timeout, 0.1 s: the valves are never left
    without a valid command while measurements come), the lift holds (0.1 mm), no FAULT, and
    the logs grow by less than 10 kB (every refusal is logged once per kind per 10 s). The
    simulated plant is a process of the machine too: when it stalls, the physics stall with
    it (its own gap is bounded at 0.25 s)."""
    c = _contract()
    rig.enable_holding()
    rig.spin(0.3)
    large = huge_trajectory_bytes(10_000)
    log0 = rig.log_bytes()
    t0 = time.monotonic()
    y0 = rig.position().copy()
    sent = 0
    while time.monotonic() - t0 < 3.0:
        rig.publish(c.COMMAND if sent % 2 else c.REFERENCE, large)
        sent += 1
        rig.spin(1 / 30 - 0.002)
    t1 = time.monotonic()
    rig.spin(0.1)
    measured = [s for s in rig.truth if t0 + 0.1 <= s.t <= t1]
    answered, gap_ms, measured_gap_ms = _answers(rig, t0 + 0.1, t1)
    moved = float(np.max(np.abs(rig.truth_between(t0) - y0))) * 1e3
    grown = rig.log_bytes() - log0
    timing = rig.plant_timing(t0, t1)
    print(f'\n{sent} x 560 kB in 3 s: {answered:.1%} of {len(measured)} measurements answered'
          f' by a valve command; largest gap {gap_ms:.1f} ms (between measurements: '
          f'{measured_gap_ms:.1f} ms), motion {moved:.3f} mm, logs +{grown} B, {rig.state()}; '
          f'{timing}')
    assert answered >= 0.95, answered
    # the valves never wait for a command longer than the measurements do, + 2 periods, and
    # never beyond the command timeout while measurements come: a gap in the measurements is
    # the simulated plant stalling with the machine (once 140 ms in a full run, 0 in 3 runs
    # alone), its physics stalled with it; a plant starved for 0.25 s still fails
    assert gap_ms <= measured_gap_ms + 20.0, (gap_ms, measured_gap_ms, timing)
    assert gap_ms < 100.0 or gap_ms <= measured_gap_ms, (gap_ms, measured_gap_ms, timing)
    assert measured_gap_ms < 250.0, (measured_gap_ms, timing)
    assert rig.state() == 'HOLDING'
    assert moved <= MOTION_LIMIT * 1e3
    assert grown < 10_000


def test_a_held_10hz_sensor_spike_below_the_stroke_is_no_fault(rig):
    """Was: a 10 Hz sensor (each sample held for 10 loop steps) gave one -5.7 mm spike at the
    bottom of the stroke and the lift manager faulted ("left position -0.0057 m outside
    [-0.005, 1.205] m"). Now, with the real filter and lift manager nodes (in this process,
    namespace /spike, the slow_sensor scenario's filter tuning with sample_detection
    'change', stamps on the wall clock), the held spike is a reading outside the stroke,
    i.e. missing: the estimate stays within 0.2 mm of the truth, the filter counts it
    invalid, and the lift holds."""
    import rclpy
    from rclpy.parameter import Parameter

    from segment_lift_ros.nodes._runtime import make_executor
    from segment_lift_ros.nodes.displacement_filter import DisplacementFilterNode
    from segment_lift_ros.nodes.lift_manager import LiftManagerNode
    from sensor_msgs.msg import JointState
    c = _contract()
    ns = '/spike'
    nodes = [DisplacementFilterNode(namespace=ns, parameter_overrides=[
                 Parameter('sensor_period', value=0.1), Parameter('process_noise', value=1e-5),
                 Parameter('sample_detection', value='change'),    # real time: phase unknown
                 Parameter('status_period', value=0.1)]),
             LiftManagerNode(namespace=ns, parameter_overrides=[
                 Parameter('enable_on_start', value=True),
                 Parameter('output_timeout_periods', value=0),   # no controllers here
                 Parameter('status_period', value=0.1)])]
    probe = rclpy.create_node('spike_probe', namespace=ns)
    filtered, states = [], []
    pub = probe.create_publisher(JointState, c.PLANT_DISPLACEMENT, c.LOOP_QOS)
    probe.create_subscription(JointState, c.FILTERED_DISPLACEMENT,
                              lambda m: filtered.append(np.array(m.position)), c.LOOP_QOS)
    from diagnostic_msgs.msg import DiagnosticArray
    probe.create_subscription(DiagnosticArray, c.STATUS, lambda m: states.append(
        {kv.key: kv.value for kv in m.status[0].values}), c.LATCHED_QOS)
    executor = make_executor()
    for node in nodes + [probe]:
        executor.add_node(node)
    try:
        deadline = time.monotonic() + 10.0
        while pub.get_subscription_count() < 2 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.01)
        rng = np.random.default_rng(3)
        started = time.monotonic()
        k, sample = 0, 0.0
        while k < 300:                               # 3 s at 100 Hz, sensor at 10 Hz
            if k % 10 == 0:
                sample = -0.0057 if k == 150 else float(rng.normal(0.0, 2e-5))
            pub.publish(c.make_joint_state(time.time_ns(), position=[sample, sample]))
            k += 1
            while time.monotonic() < started + k * 0.01:
                executor.spin_once(timeout_sec=0.002)
        end = time.monotonic() + 0.3
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)
        lowest = float(np.min(np.array(filtered)[50:])) * 1e3     # after 0.5 s of start-up
        invalid = nodes[0].stage.per_cylinder['invalid'].tolist()
        print(f'\n10 Hz spike of -5.7 mm held 10 samples: lowest estimate {lowest:.3f} mm, '
              f'invalid {invalid}, lift {states[-1]["state"]} {states[-1]["fault"]}')
        assert len(filtered) >= 280
        assert lowest > -0.2
        assert 1 <= min(invalid) and max(invalid) <= 2    # one held sample: one fresh one
        assert all(s['state'] in ('IDLE', 'HOLDING') for s in states), states[-1]
        assert states[-1]['state'] == 'HOLDING'
    finally:
        for node in nodes + [probe]:
            executor.remove_node(node)
            node.destroy_node()
