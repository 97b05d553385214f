"""How late the machine wakes a real-time thread, ROS or not: the floor under every loop
figure (a ``cyclictest`` in miniature, for ``segment-lift bench``).

A SCHED_FIFO thread (priority above the loop's) sleeps to absolute deadlines every
``--interval`` s and records how late each wake-up is. A late wake-up here is the kernel, the
hypervisor or the hardware (DESIGN §8: this VM stalls for tens of ms now and then); the
loop cannot do better than this floor.

    python -m segment_lift_ros.tools.stall_witness --duration 20 [--interval 0.001]
        [--priority 85] [--json FILE]
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np


def witness(duration: float, interval: float = 0.001, priority: int = 85) -> dict:
    scheduler = 'SCHED_OTHER'
    if priority:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            scheduler = f'SCHED_FIFO {priority}'
        except OSError as err:
            scheduler = f'SCHED_FIFO refused ({err.strerror})'
    step = int(interval * 1e9)
    late = np.zeros(int(duration / interval) + 2, dtype=np.int64)
    n = 0
    next_ns = time.monotonic_ns() + step
    end_ns = next_ns + int(duration * 1e9)
    while next_ns < end_ns and n < late.size:
        delay = next_ns - time.monotonic_ns()
        if delay > 0:
            time.sleep(delay * 1e-9)
        late[n] = time.monotonic_ns() - next_ns
        n += 1
        next_ns += step
    values = late[:n] * 1e-6
    return {'scheduler': scheduler, 'interval_ms': interval * 1e3, 'wakeups': int(n),
            'p50_ms': float(np.median(values)), 'p99_ms': float(np.percentile(values, 99)),
            'p9999_ms': float(np.percentile(values, 99.99)), 'max_ms': float(values.max()),
            'over_1ms': int(np.sum(values > 1.0)), 'over_5ms': int(np.sum(values > 5.0)),
            'over_20ms': int(np.sum(values > 20.0))}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--duration', type=float, default=20.0)
    parser.add_argument('--interval', type=float, default=0.001)
    parser.add_argument('--priority', type=int, default=85)
    parser.add_argument('--json', type=str, default=None)
    args = parser.parse_args(argv)
    result = witness(args.duration, args.interval, args.priority)
    text = json.dumps(result)
    if args.json:
        with open(args.json, 'w') as out:
            out.write(text)
    else:
        print(text)
    return 0


if __name__ == '__main__':
    sys.exit(main())
