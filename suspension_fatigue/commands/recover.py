"""Rewrite a valid bag from a truncated one (after a crash or SIGKILL of the recorder).

The MCAP file is read as a stream, without seeking or indexes; every complete record is kept
(schemas, channels, messages of every intact chunk) and the torn tail is dropped. The result is
a complete MCAP with summary and footer plus a fresh metadata.yaml, readable by ros2 bag, the
mcap tools and rosbags, and the run's params.yaml and summary.json when the bag has them.

The result is a NEW bag: BAG.recovered beside BAG (for a crashed run's staging directory
NAME.partial-PID: NAME.recovered), or --out DIR (a new or empty directory). The source is
never deleted. --in-place repairs the bag in its own directory instead and keeps the original
file as <file>.mcap.orig (and metadata.yaml as metadata.yaml.orig).

Examples
--------
  suspension-fatigue recover runs/corner.partial-4242      # -> runs/corner.recovered
  suspension-fatigue recover crashed_bag --out fixed_bag
  suspension-fatigue recover crashed_bag --in-place        # keeps crashed_bag_0.mcap.orig
"""
from __future__ import annotations

import json
from pathlib import Path

from msg_tools.bag_recover import recover_bag

NAME = 'recover'
HELP = 'rewrite a valid bag from a truncated one (after a crash of the recorder)'
ORDER = 60


def add_arguments(parser) -> None:
    parser.add_argument('bag', metavar='BAG', help='bag directory (or its .mcap file)')
    parser.add_argument('--out', metavar='DIR', default=None,
                        help='new (or empty) directory for the recovered bag '
                             '(default BAG.recovered beside BAG)')
    parser.add_argument('--in-place', action='store_true',
                        help='repair BAG in its own directory, keeping the original file as '
                             '<file>.mcap.orig')
    parser.add_argument('--json', action='store_true', help='print the report as JSON')


def run(args) -> int:
    report = recover_bag(args.bag, out=args.out, in_place=args.in_place)
    if args.json:
        print(json.dumps(report.as_dict()))
        return 0
    state = 'was complete' if report.complete else \
        f'was truncated ({report.dropped_bytes} byte(s) of torn tail dropped)'
    print(f'{report.source}: {state}')
    if report.corrupt_chunks:
        print(f'  {report.corrupt_chunks} chunk(s) failed their CRC and were dropped')
    span = ''
    if report.start_ns is not None:
        span = f', {(report.end_ns - report.start_ns) * 1e-9:.3f} s'
    print(f'recovered {report.message_count} message(s){span} -> {report.output}')
    if args.in_place:
        print(f'  original kept as {report.source}.orig')
    else:
        carried = [n for n in ('params.yaml', 'summary.json')
                   if (Path(report.output) / n).is_file()]
        if carried:
            print(f"  carried from the source: {', '.join(carried)}")
        if 'params.yaml' not in carried:
            print('  the source has no params.yaml: replay it with --params P.yaml')
    for topic, count in sorted(report.topics.items()):
        print(f'  {topic}: {count}')
    return 0
