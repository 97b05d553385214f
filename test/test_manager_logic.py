"""core.stages.manager without ROS: what the lift_manager node decides around its supervisor
(answer or not, raw readings, the wall watchdog, event routing, status content)."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from segment_lift_ros.core.stages.manager import (RAW_KEEP, ManagerLogic,
                                                  commissioning_report)
from segment_lift_ros.core.stages.supervisor import LiftSupervisor, SupervisorConfig

P = 10_000_000                  # ns, 10 ms loop
HOLD = np.array([0.3, 0.3])     # m


class Clock:
    """A wall clock the test moves (s)."""

    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


def make(enable: bool = True, **config):
    """A logic around a real supervisor; its problem reports and log lines are recorded."""
    reports, logs, clock = [], [], Clock()
    supervisor = LiftSupervisor(SupervisorConfig(enable_on_start=enable, output_timeout_periods=0,
                                                 **config))
    logic = ManagerLogic(supervisor, lambda kind, text: reports.append((kind, text)),
                         lambda level, text: logs.append((level, text)), clock)
    return logic, reports, logs, clock


def test_each_measurement_is_answered_with_the_hold_and_timed_to_its_valve_command():
    logic, _, _, _ = make()
    for k in range(5):
        answered, reference = logic.measurement(k * P, HOLD, k * P)
        assert answered and np.allclose(reference.position, HOLD)
        if k < 3:                                   # 3 answered, 2 still open (< miss_after)
            logic.output('valve', k * P)
        logic.output('left', k * P)                 # a demand is no valve command: not timed
    values = logic.status({})[2]
    assert values['answered_commands'] == '3' and values['missed_commands'] == '0'
    assert float(values['latency_max_ms']) >= 0.0
    logic.measurement(5 * P, HOLD, 5 * P)           # measurement 2 of 3 open ones is now late
    assert logic.status({})[2]['missed_commands'] == '0'
    logic.measurement(6 * P, HOLD, 6 * P)
    assert logic.status({})[2]['missed_commands'] == '1'


def test_a_refused_stamp_is_not_answered_and_not_timed():
    logic, _, _, _ = make()
    assert logic.measurement(0, HOLD, 0)[0]
    answered, reference = logic.measurement(P // 4, HOLD, P // 4)   # an extra within a period
    assert not answered and reference is None
    assert logic.supervisor.last_verdict.refused
    assert [e.kind for e in logic.supervisor.drain_events()].count('stamp') == 1
    logic.output('valve', 0)
    assert logic.status({})[2]['answered_commands'] == '1'


def test_an_internal_error_of_the_step_faults_with_no_authority_and_never_raises(monkeypatch):
    logic, _, _, _ = make()
    logic.measurement(0, HOLD, 0)

    def broken(*args, **kwargs):
        raise ZeroDivisionError('boom')
    monkeypatch.setattr(logic.supervisor, 'step', broken)
    answered, reference = logic.measurement(P, HOLD, P)
    assert answered and reference is None
    assert logic.supervisor.state.value == 'FAULT'
    assert "internal error: ZeroDivisionError('boom')" in logic.supervisor.machine.fault_reason
    assert logic.revoke_stamp() == 0                # latched: revoke at the latest stamp


def test_a_malformed_measurement_in_the_window_faults_an_off_window_one_is_only_counted():
    logic, reports, _, _ = make()
    logic.measurement(0, HOLD, 0)
    assert not logic.malformed(10**15, P, 'position has 1 value')    # far future: counted
    assert reports == [('stamp', 'refused a malformed measurement with a stamp outside the '
                                 'window (1000000000000000 ns): position has 1 value')]
    assert logic.supervisor.state.value == 'HOLDING'
    assert logic.malformed(P, P, 'position has 1 value')
    assert logic.supervisor.state.value == 'FAULT'
    assert 'bad filtered measurement: position has 1 value' in (
        logic.supervisor.machine.fault_reason)


def test_raw_readings_reach_the_step_of_their_stamp_and_only_the_latest_are_kept(monkeypatch):
    logic, _, _, _ = make()
    seen = []
    step = logic.supervisor.step
    monkeypatch.setattr(logic.supervisor, 'step', lambda stamp, y, now, raw: (
        seen.append(raw), step(stamp, y, now, raw))[1])
    for k in range(RAW_KEEP + 8):
        logic.raw(k * P, np.array([k, k], dtype=float))
    logic.measurement(7 * P, HOLD, 7 * P)           # older than the 32 latest: dropped
    logic.measurement(8 * P, HOLD, 8 * P)
    logic.measurement(39 * P, HOLD, 39 * P)
    assert seen[0] is None and list(seen[1]) == [8.0, 8.0] and list(seen[2]) == [39.0, 39.0]


def test_the_wall_watchdog_flags_a_stall_once_while_enabled_and_clears_on_the_next_one():
    logic, _, logs, clock = make()
    assert not logic.check_wall()                   # nothing received yet
    logic.measurement(0, HOLD, 0)
    logic.received(0)
    clock.t += 0.5                                  # = measurement_timeout: not beyond
    assert not logic.check_wall()
    clock.t += 0.1
    assert logic.check_wall() and not logic.check_wall()      # flagged once
    assert logs == [('warn', 'no filtered measurement for 0.60 s of wall time (flag only; '
                             'the node-clock interlock decides)')]
    assert logic.status({})[2]['measurement_stalled_wall'] == 'true'
    assert logic.supervisor.state.value == 'HOLDING'          # a flag, not an interlock
    logic.received(P)
    assert logs[-1] == ('info', 'filtered measurements flow again (wall clock)')
    assert logic.supervisor.status_changed
    assert logic.status({})[2]['measurement_stalled_wall'] == 'false'


def test_the_wall_watchdog_is_silent_while_not_enabled():
    logic, _, logs, clock = make(enable=False)
    logic.measurement(0, HOLD, 0)
    logic.received(0)
    clock.t += 10.0
    assert not logic.check_wall() and logs == []


def test_the_node_clock_age_check_faults_only_an_enabled_lift():
    logic, _, _, _ = make(measurement_timeout=0.2)
    assert logic.check_period == pytest.approx(0.04)
    logic.measurement(0, HOLD, 0)
    logic.received(0)
    assert logic.check_age(200_000_000) and logic.supervisor.state.value == 'HOLDING'
    assert logic.check_age(210_000_000) and logic.supervisor.state.value == 'FAULT'
    assert not logic.check_age(10**10)              # FAULT is not enabled: nothing to revoke
    idle, _, _, _ = make(enable=False)
    assert idle.check_period == pytest.approx(0.1)  # at least 10 Hz
    idle.measurement(0, HOLD, 0)
    idle.received(0)
    assert not idle.check_age(10**10) and idle.supervisor.state.value == 'IDLE'


def test_flush_sends_refusals_to_the_problem_log_the_rest_to_the_log_and_hands_over_once():
    logic, reports, logs, _ = make()
    logic.measurement(0, HOLD, 0)
    logic.supervisor.command(['a'], [[0.1]], [[]], [[]], [0.0], 0)
    out = logic.flush()
    assert logs == [('info', 'IDLE -> HOLDING: enabled: holding')]
    assert [kind for kind, _ in reports] == ['refusal'] and 'joint names' in reports[0][1]
    assert out.commissioned is None and out.in_position is None
    outcome = SimpleNamespace(duration=12.34, result=SimpleNamespace(describe=lambda: 'K 1'))
    logic.supervisor.commissioned = outcome
    logic.supervisor.in_position = True
    out = logic.flush()
    assert out.commissioned is outcome and out.in_position is True
    out = logic.flush()
    assert out.commissioned is None and out.in_position is None     # changes only, once
    assert commissioning_report(outcome, '/tmp/x.yaml') == 'done in 12.3 s; overlay /tmp/x.yaml\nK 1'


def test_status_counts_messages_refused_before_the_supervisor_but_not_its_own_refusals():
    logic, _, _, _ = make()
    logic.measurement(0, HOLD, 0)
    logic.supervisor.status_changed = False
    logic.counted('refusal')
    assert not logic.supervisor.status_changed      # the supervisor reports its own
    logic.counted('oversize')
    assert logic.supervisor.status_changed
    logic.commissioning = 'aborted: stop'
    level, message, values = logic.status({'oversize': 2, 'refusal': 5, 'stamp': 1})
    assert (level, message) == (0, 'HOLDING')
    assert values['refused_messages'] == '3' and values['refusals'] == '3'
    assert values['commissioning'] == 'aborted: stop'
    assert list(values)[-5:] == ['latency_p50_ms', 'latency_p99_ms', 'latency_max_ms',
                                 'missed_commands', 'answered_commands']


def test_configure_applies_a_live_set_from_the_next_step_or_refuses_it_whole():
    logic, _, _, _ = make()
    logic.configure({'sync_fault_limit': 0.02, 'in_position_time': 0.5})
    assert logic.supervisor.config.sync_fault_limit == 0.02
    assert logic.supervisor.config.in_position_time == 0.5
    with pytest.raises(ValueError):
        logic.configure({'sync_fault_limit': 0.03, 'in_position_tolerance': -1.0})
    assert logic.supervisor.config.sync_fault_limit == 0.02      # nothing of the refused set
