"""Rewrite a valid bag from a truncated one (after a crash or SIGKILL of the recorder).

The MCAP file is read as a stream, without seeking or indexes; every complete record is kept
(schemas, channels, messages of every intact chunk) and the torn tail is dropped. The result is
a complete MCAP with summary and footer plus a fresh metadata.yaml, readable by ros2 bag, the
mcap tools and rosbags. Without --out the bag is repaired in place (the new file replaces the
old one only once it is completely written).
"""
from __future__ import annotations

import json

from msg_tools.bag import recover_bag

NAME = 'recover'
HELP = 'rewrite a valid bag from a truncated one (after a crash of the recorder)'
ORDER = 60


def add_arguments(parser) -> None:
    parser.add_argument('bag', metavar='BAG', help='bag directory (or its .mcap file)')
    parser.add_argument('--out', metavar='DIR', default=None,
                        help='write the recovered bag to a new directory instead of in place')
    parser.add_argument('--json', action='store_true', help='print the report as JSON')


def run(args) -> int:
    report = recover_bag(args.bag, out=args.out)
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
    for topic, count in sorted(report.topics.items()):
        print(f'  {topic}: {count}')
    return 0
