"""Plots of a recorded run: road and its PSD against the ISO 8608 classes, body motion, mount
forces, stress at the worst probe, damage over time and the rainflow matrix (PNG).

Example
-------
  suspension-fatigue report run_out --out run_out/plots
"""
from __future__ import annotations

from pathlib import Path

NAME = 'report'
HELP = 'write the PNG report of a recorded bag'
ORDER = 25


def add_arguments(parser):
    parser.add_argument('bag', metavar='BAG', help='bag directory written by `run`')
    parser.add_argument('--out', metavar='DIR',
                        help='output directory (default BAG/plots): new, empty or earlier '
                             'plots (PNG files only, replaced); anything else is refused')


def run(args) -> int:
    from msg_tools.outdir import PLOT_OUTPUTS, OutputDir
    from suspension_fatigue.report import write_report
    bag = Path(args.bag)
    if not bag.exists():
        from msg_tools.errors import InputFileError
        raise InputFileError(bag, 'no such bag (a directory written by `run`, or an .mcap file)')
    bag_dir = bag if bag.is_dir() else bag.parent
    # Written beside the target and moved into place; earlier plots (PNG only) are replaced.
    out = OutputDir(Path(args.out) if args.out else bag_dir / 'plots', overwrite=True,
                    outputs=PLOT_OUTPUTS)
    with out as staging:
        paths = write_report(args.bag, staging)
        final = out.commit()
    for p in paths:
        print(final / Path(p).relative_to(staging))
    return 0
