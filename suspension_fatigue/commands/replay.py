"""Re-run the downstream pipeline offline from a recorded bag (no DDS, the same stage code).

With the parameters the bag was recorded with (``BAG/params.yaml``, the default; `run`
writes it before the first sample, `recover` carries it) the damage equals the live run's
exactly; a bag without params.yaml is refused unless --params is given. Change them
(``--params``, ``--set``, ``--location``) to re-analyse the recorded stream, e.g. another
mounting location or other mounts on the recorded body motion.

Examples
--------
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
                        help='write PNG plots into DIR (default BAG/replay_plots): new, empty '
                             'or earlier plots (PNG only, replaced); anything else refused')
    parser.add_argument('--no-progress', action='store_true', help='no progress bar on stderr')


def run(args) -> int:
    from msg_tools.progress import Progress
    from suspension_fatigue.replay import recorded_params, replay_bag

    overrides = list(args.overrides)
    if args.location:
        overrides.append(f'mount_force.location={args.location}')
    params = recorded_params(args.bag, overrides, args.params)
    plot_dir = None
    if args.plot is not None:
        from msg_tools.outdir import PLOT_OUTPUTS, OutputDir
        bag_dir = Path(args.bag) if Path(args.bag).is_dir() else Path(args.bag).parent
        # Refused before the replay; earlier plots (PNG files only) are replaced.
        plot_dir = OutputDir(Path(args.plot) if args.plot else bag_dir / 'replay_plots',
                             option='--plot', overwrite=True, outputs=PLOT_OUTPUTS)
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
        with plot_dir as staging:
            paths = write_report_from_blocks(result.blocks, summary, staging, params)
            final = plot_dir.commit()
        doc['plots'] = [str(final / Path(p).relative_to(staging)) for p in paths]
    if args.json:
        print(json.dumps(doc, default=_json_default))
    else:
        print(format_summary(summary, f'replay from {args.start}: {sim:g} s in {wall:.2f} s'))
        print(f"  location {params['mount_force'].get('location')}, parameters from "
              f"{args.params or 'the bag (params.yaml)'}"
              f"{', with ' + ' '.join(overrides) if overrides else ''}")
        if 'matches_live_run' in doc:
            print(f"  identical to the live run: {'yes' if doc['matches_live_run'] else 'no'}")
        for p in doc.get('plots', []):
            print(f'  plot: {p}')
    return 0


def _same_damage(a: dict, b: dict) -> bool:
    pa, pb = a.get('probes', {}), b.get('probes', {})
    return set(pa) == set(pb) and all(pa[k]['damage'] == pb[k]['damage'] for k in pa)
