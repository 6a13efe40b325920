"""Plots of a recorded run: road and its PSD against the ISO 8608 classes, body motion, mount
forces, stress at the worst probe, damage over time and the rainflow matrix (PNG).

example:
  suspension-fatigue report run_out --out run_out/plots
"""
from __future__ import annotations

from pathlib import Path

NAME = 'report'
HELP = 'write the PNG report of a recorded bag'
ORDER = 25


def add_arguments(parser):
    parser.add_argument('bag', metavar='BAG', help='bag directory written by `run`')
    parser.add_argument('--out', metavar='DIR', help='output directory (default BAG/plots)')


def run(args) -> int:
    from suspension_fatigue.report import write_report
    out = Path(args.out) if args.out else Path(args.bag) / 'plots'
    for p in write_report(args.bag, out):
        print(p)
    return 0
