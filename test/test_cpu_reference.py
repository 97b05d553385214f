"""``tools.cpu_reference``: the machine-speed reference taken beside each benchmark figure."""
from __future__ import annotations

import pytest

from segment_lift_ros.tools import benchmark, cpu_reference


def test_the_reference_times_its_chunks_and_grows_with_the_work(monkeypatch):
    base = cpu_reference.measure(chunks=15)
    assert base['chunks'] == 15
    assert 0 < base['best_us'] <= base['median_us']
    monkeypatch.setattr(cpu_reference, 'CHUNK_ITERATIONS', 8 * cpu_reference.CHUNK_ITERATIONS)
    heavier = cpu_reference.measure(chunks=15)
    # 8x the work: the best chunk takes several times longer (the VM's speed phases moved
    # such a figure by up to 2.3x, so the bound is loose): the figure is the work's
    assert heavier['best_us'] > 3.0 * base['best_us'], (base, heavier)


def test_a_reference_of_no_chunks_is_refused():
    with pytest.raises(ValueError, match='chunks'):
        cpu_reference.measure(chunks=0)
    assert cpu_reference.main(['--chunks', '2']) == 0
    with pytest.raises(SystemExit):
        cpu_reference.main(['--chunks', '0'])


def test_a_bracketed_part_carries_the_reference_before_and_after_it(monkeypatch):
    order = []
    measure = cpu_reference.measure

    def logged(chunks: int = cpu_reference.DEFAULT_CHUNKS) -> dict:
        order.append('reference')
        return measure(chunks)

    def part():
        order.append('part')
        return {'layout': 'x'}

    monkeypatch.setattr(cpu_reference, 'measure', logged)
    entry = cpu_reference.bracket(part)
    assert order == ['reference', 'part', 'reference'] and entry['layout'] == 'x'
    assert set(entry['cpu_ref']) == {'before', 'after'}
    assert entry['cpu_ref']['before']['chunks'] == cpu_reference.DEFAULT_CHUNKS
    assert cpu_reference.bracket(lambda: [1, 2]) == [1, 2]        # not a dict: unchanged
    assert cpu_reference.describe(None) == '-'


def test_the_report_prints_the_reference_beside_each_row():
    ref = {'before': {'median_us': 512.4, 'best_us': 500.0, 'chunks': 30},
           'after': {'median_us': 987.6, 'best_us': 900.0, 'chunks': 30}}
    results = {
        'scenario': 'bench_loaded',
        'reference': {'composed': {'layout': 'one process', 'size': 5, 'cycles': 900,
                                   'cycles_per_s': 6000.0, 'hop_median_ms': 0.03,
                                   'cycle_p99_ms': 0.4}, 'cpu_ref': ref},
        'batch': {'scenario': 'bench_loaded', 'sim_per_wall': 100.0, 'repeat': 3,
                  'median_sim_per_wall': 99.0, 'us_per_step': 100.0, 'sim_per_cpu': 101.0,
                  'cpu_ref': ref},
        'lockstep': {'separate': {'layout': 'separate processes', 'rt': 'off',
                                  'sim_per_wall': 2.5, 'wall_s': 12.8, 'steps_per_s': 250,
                                  'sim_s': 32.0, 'period_s': 0.01, 'cpu_ref': ref}},
        'rates': [{'rate_hz': 100.0, 'period_s': 0.01, 'cpu_ref': ref,
                   'loop_timing': {'latency': {'p50_ms': 1.3, 'p99_ms': 1.8, 'max_ms': 2.0},
                                   'measurements': 1000, 'missing_commands': 0,
                                   'missed_periods': 0, 'late_steps': 0}}],
    }
    lines = benchmark.format_report(results).splitlines()
    row = next(line for line in lines if line.startswith('  lockstep  separate'))
    assert row.rstrip().endswith('512/988'), row
    assert any('6000 cycles/s' in line for line in lines)
    assert any(line.startswith('  cpu ref') and '512/988' in line for line in lines)
    assert any('sim s per CPU s; cpu ref 512/988 µs' in line for line in lines)
    assert any(line.strip().startswith('100 Hz') and line.endswith('cpu ref 512/988 µs')
               for line in lines)
