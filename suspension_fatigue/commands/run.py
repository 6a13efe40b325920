"""Run the whole pipeline as a ROS 2 node graph and record it.

Starts road_profile, vehicle_sim, mount_force, fatigue and recorder in one process (one
executor; ``--processes multi`` runs each as its own process instead), runs to the end of the
road's duration and writes DIR as a rosbag2 bag (``metadata.yaml`` + ``.mcap``) plus
``DIR/params.yaml`` (the exact parameters used, written before the first sample, so that
``suspension-fatigue replay DIR`` reproduces the damage, even of a recovered crashed run) and
``DIR/summary.json`` (at the end). Everything is written into DIR.partial-PID beside DIR and
moved to DIR when the run ends; a rejected or failed run leaves nothing behind, a killed one
leaves DIR.partial-PID for `suspension-fatigue recover`. Each run takes a private DDS domain
(--domain-id to choose one). Discovery is localhost-only unless ROS_AUTOMATIC_DISCOVERY_RANGE
is set.

Example
-------
  suspension-fatigue run --duration 30 --location corner --out runs/corner --plot
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from msg_tools.errors import ParameterError

NAME = 'run'
HELP = 'run the node graph (road -> vehicle -> mounts -> fatigue), record a bag, summarise'
ORDER = 10


def add_common_arguments(parser, with_location=True):
    parser.add_argument('--params', metavar='P.yaml',
                        help='ROS 2 params file (default: the thesis scenario)')
    parser.add_argument('--set', dest='overrides', action='append', default=[],
                        metavar='node.param=value', help='override one parameter (repeatable)')
    parser.add_argument('--duration', type=float, metavar='S', help='simulated duration [s]')
    if with_location:
        parser.add_argument('--location', choices=('corner', 'front', 'cg', 'center', 'custom'),
                            help="mounting location of the component (default: the params "
                                 "file's; corner in the thesis scenario, as for demo)")
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    parser.add_argument('--plot', action='store_true', help='write PNG plots into DIR/plots')


def add_arguments(parser):
    add_common_arguments(parser)
    parser.add_argument('--out', metavar='DIR', default='run_out',
                        help='output bag directory, new or empty (default run_out); written as '
                             'DIR.partial-PID and moved to DIR at the end')
    parser.add_argument('--overwrite', action='store_true',
                        help="replace DIR if it holds only a previous run's outputs (bag, "
                             'metadata.yaml, params.yaml, summary.json, plots/); anything '
                             'else in it is refused, never deleted')
    parser.add_argument('--processes', choices=('one', 'multi'), default='one',
                        help='one process and executor (default), or one process per node')
    parser.add_argument('--domain-id', type=int, metavar='N', default=None,
                        help="DDS domain 0-232 to join on purpose, e.g. a live graph's "
                             "(default: ROS_DOMAIN_ID if set, else a private domain no one else "
                             "on this host uses)")
    parser.add_argument('--no-progress', action='store_true', help='no progress bar on stderr')


def fmt_number(value, unit: str = '', digits: int = 4) -> str:
    """A number for text output: ``'1.5e+38 h'``, ``'n/a'`` for None (never ``None``)."""
    if value is None:
        return 'n/a'
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return str(value)
    if value != value:
        return 'not a number'
    if isinstance(value, int):
        return f'{value} {unit}' if unit else str(value)
    if value in (float('inf'), float('-inf')):
        return ('' if value > 0 else '-') + 'infinite'
    text = f'{value:.{digits}g}'
    return f'{text} {unit}' if unit else text


def fmt_life(value, unit: str) -> str:
    """A fatigue life: ``'3.2e+04 h'``; infinite (zero damage) reads ``no damage (infinite)``."""
    if value is not None and isinstance(value, float) and value == float('inf'):
        return 'no damage (infinite)'
    return fmt_number(value, unit)


def fmt_text(value, missing: str = 'n/a') -> str:
    """A name or setting for text output; None reads ``missing``."""
    return missing if value is None else str(value)


def format_summary(summary: dict, title: str) -> str:
    """A short human-readable summary of a fatigue summary dict (no Python ``None``)."""
    lines = [title]
    probes = summary.get('probes', {})
    worst = summary.get('worst_probe')
    lines.append(f"  duration {fmt_number(summary.get('duration_s'), 's', 6)}, samples "
                 f"{fmt_number(summary.get('samples'))}, gaps "
                 f"{(summary.get('gaps') or {}).get('count', 0)}")
    lines.append(f"  material {fmt_text(summary.get('material'))}, mean stress correction "
                 f"{fmt_text(summary.get('mean_stress'), 'none')}, residue "
                 f"{fmt_text(summary.get('residue'), 'none')}")
    hours = summary.get('min_life_hours')
    if hours is not None and hours == float('inf'):
        life = 'no damage (infinite life)'
    else:
        life = (f"{fmt_life(hours, 'h')} = "
                f"{fmt_life(summary.get('min_life_repetitions'), 'repetitions')} = "
                f"{fmt_life(summary.get('min_life_km'), 'km')}")
    lines.append(f"  worst probe {fmt_text(worst, 'none')}: damage "
                 f"{fmt_number(summary.get('damage'))}, life {life}")
    if summary.get('verdict'):
        lines.append(f"  verdict: {summary['verdict']}")
    if summary.get('equivalent_amplitude_mpa') is not None:
        lines.append(f"  S_eq {fmt_number(summary['equivalent_amplitude_mpa'], 'MPa')} at "
                     f"{fmt_number(summary.get('n_ref'))} cycles, largest amplitude "
                     f"{fmt_number(summary.get('max_amplitude_mpa'), 'MPa')}, knee "
                     f"{fmt_number(summary.get('knee_amplitude_mpa'), 'MPa')}: margin "
                     f"{fmt_number(summary.get('margin'))} (knee / largest amplitude)")
    for name, flag in (summary.get('validity') or {}).items():
        if isinstance(flag, dict) and flag.get('ok') is False:
            lines.append(f"  WARN {name}: {flag.get('advice', '')}")
    qs = summary.get('quasi_static_check') or {}
    if qs.get('warning'):
        lines.append(f"  warning: {qs['warning']}")
    ranked = sorted(probes.items(), key=lambda kv: -(kv[1].get('damage') or 0.0))[:5]
    if ranked:
        lines.append('  most damaged probes:')
        for name, p in ranked:
            dirlik = p.get('dirlik_damage')
            extra = f", Dirlik/rainflow {dirlik / p['damage']:.3g}" if dirlik and \
                p.get('damage') else ''
            lines.append(f"    {name:<20} damage {fmt_number(p.get('damage'))}  life "
                         f"{fmt_life(p.get('life_hours'), 'h')}{extra}")
    return '\n'.join(lines)


def preflight(params) -> None:
    """Build every stage offline from ``params`` (the nodes build the same objects): a
    parameter a stage rejects (an unknown material, an impossible mount layout) is rejected
    here, before an output directory or a node exists. The model caches it fills are the ones
    the nodes then reuse in this process.
    """
    from suspension_fatigue.pipeline import OfflinePipeline
    OfflinePipeline(params, start='road')


def _json_default(o):
    if isinstance(o, Path):
        return str(o)
    if hasattr(o, 'tolist'):
        return o.tolist()
    if isinstance(o, tuple):
        return list(o)
    raise TypeError(type(o).__name__)


def write_json(path: Path, doc: dict) -> None:
    path.write_text(json.dumps(doc, indent=1, default=_json_default, allow_nan=True))


def run(args) -> int:
    from msg_tools.outdir import OutputDir
    from msg_tools.progress import Progress
    from suspension_fatigue.config import load_pipeline_params
    from suspension_fatigue.nodes.graph import run_multi_process, run_one_process

    params = load_pipeline_params(args.params, args.overrides, args.duration, args.location)
    duration = params['road_profile']['duration']
    if duration <= 0:
        raise ParameterError('road_profile.duration', 'a finite duration (> 0 s) for a run',
                             duration)
    if args.domain_id is not None:
        from msg_tools.domain import validate_domain_id
        validate_domain_id(args.domain_id)
    out = OutputDir(args.out, overwrite=args.overwrite)     # refused here: nothing created
    preflight(params)
    bar = Progress(duration, 'simulating', ' s', enabled=not args.no_progress)
    with out as staging:
        print(f'run: writing {staging} (moved to {out.target} when the run ends; after a '
              f'crash: suspension-fatigue recover {staging})', file=sys.stderr)
        # Before the first sample: a crashed run's bag still says how it was made.
        (staging / 'params.yaml').write_text(params.to_params_yaml())
        wall0 = time.monotonic()
        try:
            if args.processes == 'one':
                summary = run_one_process(params, staging, progress=bar.update,
                                          domain_id=args.domain_id)
            else:
                result = run_multi_process(params, staging, progress=bar.update,
                                           domain_id=args.domain_id)
                summary = _summary_from_bag_or_damage(params, staging, result)
        except KeyboardInterrupt:
            bar.close('interrupted')
            print(f'run: interrupted; the bag so far is kept in {staging} (with its '
                  f'params.yaml)', file=sys.stderr)
            raise
        wall = time.monotonic() - wall0
        bar.close(f'{duration / wall:.3g}x real time')
        doc = {'summary': summary, 'parameters': params.as_tree(),
               'params_source': params.source, 'bag': str(out.target), 'wall_time_s': wall,
               'real_time_factor_achieved': duration / wall, 'processes': args.processes}
        write_json(staging / 'summary.json', doc)
        plots = []
        if args.plot:
            from suspension_fatigue.report import write_report
            plots = [out.target / Path(p).relative_to(staging)
                     for p in write_report(staging, staging / 'plots', params=params)]
            doc['plots'] = [str(p) for p in plots]
            write_json(staging / 'summary.json', doc)
        final = out.commit()
    if args.json:
        print(json.dumps(doc, default=_json_default))
    else:
        print(format_summary(summary, f'run: {duration:g} s simulated in {wall:.1f} s '
                                      f'({duration / wall:.3g}x real time), location '
                                      f"{fmt_text(params['mount_force'].get('location'))}"))
        print(f'  bag: {final}   summary: {final / "summary.json"}   params: '
              f'{final / "params.yaml"}')
        for p in plots:
            print(f'  plot: {p}')
    return 0


def _summary_from_bag_or_damage(params, out: Path, result: dict) -> dict:
    """Multi-process run: the summary comes from the recorded road replayed offline through
    every stage (the same numbers as the live nodes, and the vehicle's and mounts' validity
    checks that the fatigue node alone cannot see), with the live final damage attached.
    """
    from suspension_fatigue.replay import replay_bag
    summary = replay_bag(out, params, start='road').summary
    summary['live_final_damage'] = result['final_damage']
    return summary
