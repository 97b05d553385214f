"""The machine's speed for plain Python right now: the time of a fixed piece of interpreter
work, printed beside each benchmark figure.

Why: on the 2-core VMs this project runs on, the same process ran the batch loop at 157 µs a
step and, a minute later, at 95 µs (its CPU time moved alike, so it was not waiting: the
virtual CPU itself ran slower), and such phases come and go within one benchmark. The rclpy
ring (``ring_reference``) is measured once at the start, so it cannot say which of two
figures of the same run was taken on the slower machine; this reference, taken just before
and just after each measurement, shows the machine each figure started and ended on. The
phases change within seconds and on both CPUs alike, so a pair that differs says the part
straddled a change, and a pair that agrees does not prove the speed throughout (measured:
docs/design.md §8).

The work: ``CHUNK_ITERATIONS`` rounds of float arithmetic, attribute reads and writes, a
list index and a dict lookup (the kind of bookkeeping a control step does in Python), timed
per chunk with ``time.perf_counter``; the median over ``chunks`` (the best is reported too).
No numpy, no allocation beyond the interpreter's own, nothing of the suite.

    python -m segment_lift_ros.tools.cpu_reference [--chunks 30]
"""
from __future__ import annotations

import argparse
import json
import statistics
import time

CHUNK_ITERATIONS = 5_000
DEFAULT_CHUNKS = 30


class _State:
    __slots__ = ('position', 'velocity', 'gain')

    def __init__(self) -> None:
        self.position = 0.0
        self.velocity = 0.0
        self.gain = 0.5


def _chunk(state: _State, table: dict, values: list) -> float:
    """One chunk of fixed work; returns its wall time (s)."""
    started = time.perf_counter()
    for i in range(CHUNK_ITERATIONS):
        error = values[i & 7] - state.position
        state.velocity += state.gain * error - table['damping'] * state.velocity
        state.position += 0.01 * state.velocity
    return time.perf_counter() - started


def measure(chunks: int = DEFAULT_CHUNKS) -> dict:
    """Time ``chunks`` chunks in this process: ``median_us`` and ``best_us`` of a chunk
    (lower is a faster machine), and how many chunks were timed."""
    if chunks < 1:
        raise ValueError(f'chunks must be >= 1, got {chunks}')
    state, table = _State(), {'damping': 0.1}
    values = [0.001 * k for k in range(8)]
    times = [_chunk(state, table, values) for _ in range(chunks)]
    return {'median_us': statistics.median(times) * 1e6, 'best_us': min(times) * 1e6,
            'chunks': chunks}


def bracket(run):
    """``run()``'s result with the reference taken just before and just after it under
    ``cpu_ref`` (``{'before': {...}, 'after': {...}}``), when the result is a dict."""
    before = measure()
    result = run()
    if isinstance(result, dict):
        result['cpu_ref'] = {'before': before, 'after': measure()}
    return result


def describe(ref: dict | None) -> str:
    """``'512/988'``: the median chunk µs before / after a measurement ('-' without one)."""
    if not ref or 'before' not in ref or 'after' not in ref:
        return '-'
    return f'{ref["before"]["median_us"]:.0f}/{ref["after"]["median_us"]:.0f}'


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='cpu_reference', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--chunks', type=int, default=DEFAULT_CHUNKS)
    args = parser.parse_args(argv)
    if args.chunks < 1:
        parser.error('--chunks must be >= 1')
    print(json.dumps(measure(args.chunks)))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
