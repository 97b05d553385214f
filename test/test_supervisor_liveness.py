"""The lift supervisor's loop-output liveness: measurements in a row without an answer fault
the lift, a measurement the plant missed (a gap in the stamps) does not."""
from __future__ import annotations

import numpy as np

from segment_lift_ros.core.stages.supervisor import LOOP_OUTPUTS, LiftSupervisor, SupervisorConfig

P = 10_000_000   # ns, 10 ms loop
HOLD = np.array([0.3, 0.3])


def _supervisor(periods: int = 3) -> LiftSupervisor:
    return LiftSupervisor(SupervisorConfig(enable_on_start=True, output_timeout_periods=periods))


def _run(supervisor: LiftSupervisor, stamps, answered=lambda name, stamp: True) -> list[str]:
    """Each measurement stamp, then the loop outputs ``answered`` says came for it; the
    state after each step."""
    states = []
    for stamp in stamps:
        supervisor.step(stamp, HOLD, stamp)
        states.append(supervisor.state.value)
        for name in LOOP_OUTPUTS:
            if answered(name, stamp):
                supervisor.output(name, stamp)
    return states


def test_a_gap_of_missed_plant_periods_with_every_measurement_answered_is_no_fault():
    supervisor = _supervisor()
    # 20 steps, then a 120 ms stall of the plant (11 periods without a measurement), then on
    stamps = [k * P for k in range(20)] + [k * P for k in range(32, 60)]
    states = _run(supervisor, stamps)
    assert states[-1] == 'HOLDING' and 'FAULT' not in states
    # the old stamp-distance rule (more than 3 periods behind) would have faulted at the gap
    assert (32 - 19) * P > 3 * P


def test_three_unanswered_measurements_in_a_row_fault_at_the_fourth_two_do_not():
    for silent, faulted_at in ((2, None), (3, 13)):
        supervisor = _supervisor()
        states = _run(supervisor, [k * P for k in range(30)],
                      lambda name, stamp: not (name == 'valve' and 10 <= stamp // P < 10 + silent))
        first = states.index('FAULT') if 'FAULT' in states else None
        assert first == faulted_at, (silent, states)
    assert 'no valve_command for 3 measurements in a row' in supervisor.machine.fault_reason


def test_a_late_answer_counts_the_measurements_after_it_and_a_late_plant_counts_none():
    supervisor = _supervisor()
    # the left controller answers 10 only after measurement 12 arrived (an old answer), then
    # nothing: 11, 12, 13 unanswered -> FAULT at 14, not at 13
    stamps = [k * P for k in range(16)]
    states = []
    for stamp in stamps:
        supervisor.step(stamp, HOLD, stamp)
        states.append(supervisor.state.value)
        k = stamp // P
        for name in LOOP_OUTPUTS:
            if name != 'left' or k < 10:
                supervisor.output(name, stamp)
        if k == 12:
            supervisor.output('left', 10 * P)
    assert states.index('FAULT') == 14
    # stamps 3 periods apart, each answered: no fault however wide the gaps
    assert 'FAULT' not in _run(_supervisor(), [k * 3 * P for k in range(40)])


def test_output_timeout_periods_zero_switches_liveness_off():
    assert 'FAULT' not in _run(_supervisor(0), [k * P for k in range(30)], lambda n, s: False)


def test_the_lift_managers_loop_timing_counts_missed_plant_periods_from_stamp_gaps():
    from segment_lift_ros.core.stages.timing import LoopTiming
    timing = LoopTiming(clock=lambda: 0)
    for k in [0, 1, 2, 5, 6, 8, 9]:                 # slots 3, 4 and 7 without a measurement
        timing.measured(k * P + (k % 2) * 40_000)  # stamps a few tens of µs off the grid
        timing.answered(k * P + (k % 2) * 40_000)
    values = timing.summary()
    assert values['missed_periods'] == '3' and values['missed_commands'] == '0'
    assert list(values)[-5:] == ['latency_p50_ms', 'latency_p99_ms', 'latency_max_ms',
                                 'missed_commands', 'answered_commands']
    jittery = LoopTiming(clock=lambda: 0, period_ns=P)   # acquisition stamps, 4 ms jitter
    for stamp in [0, 4_000_000 + P, 2 * P, 3 * P + 3_000_000, 6 * P]:
        jittery.measured(stamp)
    assert jittery.summary()['missed_periods'] == '2'     # 3P+3 ms -> 6P: slots 4, 5 missed
