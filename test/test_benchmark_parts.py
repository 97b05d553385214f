"""``segment-lift bench``'s machine reference and batch parts: their figures and report."""
from __future__ import annotations

from segment_lift_ros.tools import benchmark


def test_the_batch_part_runs_the_scenario_and_reports_its_speed():
    entry = benchmark.measure_batch('bench_loaded', repeat=1)
    assert 'error' not in entry, entry
    # the whole scenario ran (32 s at 10 ms: 3201 steps), timed from wall and CPU clocks
    assert entry['steps'] == 3201 and abs(entry['sim_time'] - 32.0) < 1e-9
    assert entry['repeat'] == 1 and entry['best_wall'] > 0 and entry['first_wall'] > 0
    assert abs(entry['sim_per_wall'] - 32.0 / entry['best_wall']) < 1e-6 * entry['sim_per_wall']
    report = benchmark.format_report({'scenario': 'bench_loaded', 'batch': entry})
    assert f'{entry["sim_per_wall"]:.0f} sim s per wall s (best of 1;' in report


def test_a_failed_part_is_reported_as_failed_not_as_figures():
    report = benchmark.format_report({
        'scenario': 'x', 'batch': {'scenario': 'x', 'error': 'batch run failed (exit 2): boom'},
        'reference': {'processes': {'layout': '5 processes', 'error': 'the ring did not cycle'},
                      'composed': {'layout': 'one process', 'size': 5, 'cycles': 900,
                                   'cycles_per_s': 6000.0, 'hop_median_ms': 0.033,
                                   'cycle_p99_ms': 0.4}}})
    lines = report.splitlines()
    assert any('5 processes' in line and 'FAILED: the ring did not cycle' in line for line in lines)
    assert any('one process' in line and '6000 cycles/s' in line for line in lines)
    assert any(line.startswith('batch, x: FAILED: batch run failed') for line in lines)
    assert 'sim s per wall s' not in report


def test_an_unknown_scenario_is_a_failed_batch_part_with_its_cause():
    entry = benchmark.measure_batch('no_such_scenario', repeat=1)
    assert entry['scenario'] == 'no_such_scenario'
    assert 'no_such_scenario' in entry['error'], entry['error']      # the exception's line


def test_a_reference_part_that_raised_is_reported_as_failed():
    report = benchmark.format_report({'scenario': 'x', 'reference': {'error': 'boom\nmore'}})
    assert '  FAILED: boom' in report.splitlines()


def test_the_composed_process_writes_a_profile_when_asked(tmp_path, ros_env):
    import os
    import pstats
    import threading

    import rclpy

    from segment_lift_ros.tools import single_process
    stop = threading.Event()
    stop.set()                                    # the spin returns at once
    rclpy.init()
    try:
        node = rclpy.create_node('profiled')
        single_process._spin_profiled([node], stop, None, None, str(tmp_path / 'prof'))
        single_process._spin_profiled([node], stop, None, None, '')      # off: no file
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
    written = list(tmp_path.iterdir())
    assert [p.name for p in written] == [f'prof.{os.getpid()}']
    stats = pstats.Stats(str(written[0]))
    assert any(name == 'spin_nodes' for (_, _, name) in stats.stats)


def _rate(rate_hz: float, p99_ms: float, missing: int = 0, error: str = '') -> dict:
    entry = {'rate_hz': rate_hz, 'period_s': 1.0 / rate_hz,
             'loop_timing': {'latency': {'p99_ms': p99_ms}, 'measurements': 1000,
                             'missing_commands': missing}}
    if error:
        entry['error'] = error
    return entry


def test_the_sustained_rate_is_the_highest_with_every_lower_rate_passing():
    # 250 Hz fails (p99 1.06 ms > 1.00 ms); 300 Hz passing above it does not count
    sweep = [_rate(300, 0.73), _rate(100, 1.14), _rate(200, 0.84), _rate(250, 1.06),
             _rate(400, 0.84)]
    assert benchmark.highest_sustained_rate(sweep) == 200
    assert benchmark.highest_sustained_rate([_rate(100, 3.0), _rate(200, 0.5)]) is None
    # missing commands (1 % or more) or a failed run disqualify a rate too
    assert benchmark.highest_sustained_rate([_rate(100, 1.0), _rate(150, 1.0, missing=10),
                                             _rate(200, 0.5)]) == 100
    assert benchmark.highest_sustained_rate([_rate(100, 1.0), _rate(150, 1.0, error='x')]) == 100


def test_a_clock_monitor_that_fell_behind_is_not_taken_as_the_loop_rate():
    kept_up = benchmark.monitor_kept_up
    # two healthy composed FIFO runs (samples, expected, wall, start-up, sim, /clock rate)
    assert kept_up(3127, 3201, 2.345, 0.382, 32.0, 16.276)
    assert kept_up(3091, 3201, 1.781, 0.247, 32.0, 20.643)
    assert kept_up(3000, 3201, 11.86, 0.42, 32.0, 2.89)             # separate, off
    # the run that read 94.9x against 22.5x overall: 0.93 s of 1.42 s unexplained
    assert not kept_up(3100, 3201, 1.42, 0.15, 32.0, 94.9)
    assert not kept_up(1500, 3201, 1.781, 0.247, 32.0, 20.643)      # half the samples lost
    assert not kept_up(0, 0, 1.0, 0.0, 32.0, 20.0)
    row = benchmark.summary_rows({'lockstep': {'composed': {
        'layout': 'composed, hand-over', 'sim_per_wall': 22.5, 'ring_sim_per_wall': 94.9,
        'ring_trusted': False}}})[0]
    assert row['x_rt'] == 22.5
    row = benchmark.summary_rows({'lockstep': {'composed': {
        'layout': 'composed, hand-over', 'sim_per_wall': 17.97, 'ring_sim_per_wall': 20.6,
        'ring_trusted': True}}})[0]
    assert row['x_rt'] == 20.6
