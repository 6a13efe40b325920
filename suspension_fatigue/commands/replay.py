"""Re-run the downstream pipeline offline from a recorded bag (no DDS, the same stage code).

With the parameters the bag was recorded with (``BAG/params.yaml``, the default) the damage
equals the live run's exactly; change them (``--params``, ``--set``, ``--location``) to
re-analyse the recorded stream, e.g. another mounting location or other mounts on the
recorded body motion.

examples:
  suspension-fatigue replay run_out                       # reproduce the live damage
  suspension-fatigue replay run_out --location center     # another location, same road
  suspension-fatigue replay run_out --from mount_forces --set fatigue.mean_stress=gerber
"""
from __future__ import annotations

import json
import time
from pathlib import Path

from .run import _json_default, format_summary

NAME = 'replay'
HELP = 'replay a recorded bag offline through the downstream stages (same numbers)'
ORDER = 20


def add_arguments(parser):
    parser.add_argument('bag', metavar='BAG', help='bag directory written by `run`')
    parser.add_argument('--from', dest='start', default='body_motion',
                        choices=('road', 'body_motion', 'mount_forces'),
                        help='recorded stream to start from (default body_motion)')
    parser.add_argument('--params', metavar='P.yaml',
                        help='params file (default: the one recorded with the bag)')
    parser.add_argument('--set', dest='overrides', action='append', default=[],
                        metavar='node.param=value', help='override one parameter (repeatable)')
    parser.add_argument('--location', choices=('corner', 'front', 'cg', 'center', 'custom'),
                        help='mounting location of the component')
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    parser.add_argument('--plot', metavar='DIR', nargs='?', const='', default=None,
                        help='write PNG plots (default BAG/replay_plots)')
    parser.add_argument('--no-progress', action='store_true', help='no progress bar on stderr')


def run(args) -> int:
    from msg_tools.progress import Progress
    from suspension_fatigue.replay import recorded_params, replay_bag

    overrides = list(args.overrides)
    if args.location:
        overrides.append(f'mount_force.location={args.location}')
    params = recorded_params(args.bag, overrides, args.params)
    duration = params['road_profile']['duration']
    bar = Progress(duration, 'replaying', ' s', enabled=not args.no_progress)
    wall0 = time.monotonic()
    keep = ('road', 'body_motion', 'mount_forces', 'stress', 'damage') if args.plot is not None \
        else ()
    result = replay_bag(args.bag, params, start=args.start, keep=keep, progress=bar.update)
    wall = time.monotonic() - wall0
    summary = result.summary
    sim = summary.get('duration_s', 0.0)
    bar.close(f'{sim / wall:.0f}x real time' if wall > 0 else '')
    doc = {'summary': summary, 'from': args.start, 'bag': str(args.bag),
           'parameters': params.as_tree(), 'wall_time_s': wall,
           'real_time_factor_achieved': sim / wall if wall > 0 else None}
    live = Path(args.bag) / 'summary.json'
    if live.exists() and not args.overrides and not args.location and args.params is None:
        live_summary = json.loads(live.read_text())['summary']
        doc['matches_live_run'] = _same_damage(live_summary, summary)
    if args.plot is not None:
        from suspension_fatigue.report import write_report_from_blocks
        out = Path(args.plot) if args.plot else Path(args.bag) / 'replay_plots'
        doc['plots'] = [str(p) for p in write_report_from_blocks(result.blocks, summary, out,
                                                                 params)]
    if args.json:
        print(json.dumps(doc, default=_json_default))
    else:
        print(format_summary(summary, f'replay from {args.start}: {sim:g} s in {wall:.2f} s'))
        if 'matches_live_run' in doc:
            print(f"  identical to the live run: {doc['matches_live_run']}")
        for p in doc.get('plots', []):
            print(f'  plot: {p}')
    return 0


def _same_damage(a: dict, b: dict) -> bool:
    pa, pb = a.get('probes', {}), b.get('probes', {})
    return set(pa) == set(pb) and all(pa[k]['damage'] == pb[k]['damage'] for k in pa)
