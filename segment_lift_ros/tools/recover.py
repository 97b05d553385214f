"""``segment-lift recover BAG``: make a bag whose recorder was killed readable again.

Rewrites every ``.mcap`` of the bag that has no summary/footer (a writer killed mid-run),
keeping every complete message, and regenerates ``metadata.yaml`` with the true counts.
Cleanly closed files are left untouched; the originals of rewritten files are kept as
``<file>.truncated`` unless ``--no-backup``. See :mod:`segment_lift_ros.bagio.recover`.
"""
from __future__ import annotations

import argparse
import sys

from segment_lift_ros.bagio.recover import recover_bag
from segment_lift_ros.bagio.writer import COMPRESSIONS


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='segment-lift recover', description=__doc__.split(
        '\n')[0])
    parser.add_argument('bags', nargs='+', metavar='BAG',
                        help='bag directory (or a single .mcap file)')
    parser.add_argument('--no-backup', action='store_true',
                        help='do not keep the original truncated files')
    parser.add_argument('--compression', default='zstd',
                        choices=sorted(c for c in COMPRESSIONS if c),
                        help='chunk compression of the rewritten files (default zstd)')
    args = parser.parse_args(argv)
    status = 0
    for bag in args.bags:
        try:
            report = recover_bag(bag, backup=not args.no_backup, compression=args.compression)
        except (FileNotFoundError, ValueError, OSError) as exc:
            print(f'segment-lift recover: {bag}: {exc}', file=sys.stderr)
            status = 1
            continue
        print(report.summary())
    return status


if __name__ == '__main__':
    sys.exit(main())
