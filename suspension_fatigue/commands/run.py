"""Run the whole pipeline as a ROS 2 node graph and record it.

Starts road_profile, vehicle_sim, mount_force, fatigue and recorder in one process (one
executor; ``--processes multi`` runs each as its own process instead), runs to the end of the
road's duration and writes DIR as a rosbag2 bag (``metadata.yaml`` + ``.mcap``) plus
``DIR/summary.json`` and ``DIR/params.yaml`` (the exact parameters used, so that
``suspension-fatigue replay DIR`` reproduces the damage). Discovery is localhost-only unless
ROS_AUTOMATIC_DISCOVERY_RANGE is set.

example:
  suspension-fatigue run --duration 30 --location corner --out runs/corner --plot
"""
from __future__ import annotations

import json
import shutil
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
                            help='mounting location of the component')
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    parser.add_argument('--plot', action='store_true', help='write PNG plots into DIR/plots')


def add_arguments(parser):
    add_common_arguments(parser)
    parser.add_argument('--out', metavar='DIR', default='run_out',
                        help='output bag directory (default run_out)')
    parser.add_argument('--overwrite', action='store_true',
                        help='replace DIR if it already holds a bag')
    parser.add_argument('--processes', choices=('one', 'multi'), default='one',
                        help='one process and executor (default), or one process per node')
    parser.add_argument('--no-progress', action='store_true', help='no progress bar on stderr')


def prepare_out_dir(out: Path, overwrite: bool) -> None:
    if out.exists():
        if not out.is_dir():
            raise ParameterError('--out', 'a directory path', str(out))
        if any(out.iterdir()):
            if not overwrite:
                raise ParameterError('--out', 'a new or empty directory (or --overwrite)',
                                     str(out))
            shutil.rmtree(out)


def format_summary(summary: dict, title: str) -> str:
    """A short human-readable summary of a fatigue summary dict."""
    lines = [title]
    probes = summary.get('probes', {})
    worst = summary.get('worst_probe')
    lines.append(f"  duration {summary.get('duration_s', 0):.6g} s, samples "
                 f"{summary.get('samples')}, gaps {summary.get('gaps', {}).get('count', 0)}")
    lines.append(f"  material {summary.get('material')}, mean stress "
                 f"{summary.get('mean_stress')}, residue {summary.get('residue')}")
    lines.append(f"  worst probe {worst}: damage {summary.get('damage', 0):.4g}, life "
                 f"{summary.get('min_life_hours', float('inf')):.4g} h = "
                 f"{summary.get('min_life_repetitions', float('inf')):.4g} repetitions = "
                 f"{summary.get('min_life_km', float('inf')):.4g} km")
    qs = summary.get('quasi_static_check') or {}
    if qs.get('warning'):
        lines.append(f"  warning: {qs['warning']}")
    ranked = sorted(probes.items(), key=lambda kv: -kv[1].get('damage', 0.0))[:5]
    if ranked:
        lines.append('  most damaged probes:')
        for name, p in ranked:
            dirlik = p.get('dirlik_damage')
            extra = f", Dirlik/rainflow {dirlik / p['damage']:.3g}" if dirlik and \
                p.get('damage') else ''
            lines.append(f"    {name:<20} damage {p.get('damage', 0):.4g}  life "
                         f"{p.get('life_hours', float('inf')):.4g} h{extra}")
    return '\n'.join(lines)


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
    from msg_tools.progress import Progress
    from suspension_fatigue.config import load_pipeline_params
    from suspension_fatigue.nodes.graph import run_multi_process, run_one_process

    params = load_pipeline_params(args.params, args.overrides, args.duration, args.location)
    duration = params['road_profile']['duration']
    if duration <= 0:
        raise ParameterError('road_profile.duration', 'a finite duration (> 0 s) for a run',
                             duration)
    out = Path(args.out)
    prepare_out_dir(out, args.overwrite)
    bar = Progress(duration, 'simulating', ' s', enabled=not args.no_progress)
    wall0 = time.monotonic()
    if args.processes == 'one':
        summary = run_one_process(params, out, progress=bar.update)
    else:
        out.parent.mkdir(parents=True, exist_ok=True)
        result = run_multi_process(params, out, progress=bar.update)
        summary = _summary_from_bag_or_damage(params, out, result)
    wall = time.monotonic() - wall0
    bar.close(f'{duration / wall:.3g}x real time')
    doc = {'summary': summary, 'parameters': params.as_tree(), 'params_source': params.source,
           'bag': str(out), 'wall_time_s': wall, 'real_time_factor_achieved': duration / wall,
           'processes': args.processes}
    (out / 'params.yaml').write_text(params.to_params_yaml())
    write_json(out / 'summary.json', doc)
    plots = []
    if args.plot:
        from suspension_fatigue.report import write_report
        plots = write_report(out, out / 'plots', params=params)
        doc['plots'] = [str(p) for p in plots]
        write_json(out / 'summary.json', doc)
    if args.json:
        print(json.dumps(doc, default=_json_default))
    else:
        print(format_summary(summary, f'run: {duration:g} s simulated in {wall:.1f} s '
                                      f'({duration / wall:.3g}x real time), location '
                                      f"{params['mount_force'].get('location')}"))
        print(f'  bag: {out}   summary: {out / "summary.json"}')
        for p in plots:
            print(f'  plot: {p}')
    return 0


def _summary_from_bag_or_damage(params, out: Path, result: dict) -> dict:
    """Multi-process run: the damage summary comes from the fatigue stage replayed offline on
    the recorded forces (identical numbers), with the live final damage attached."""
    from suspension_fatigue.replay import replay_bag
    summary = replay_bag(out, params, start='mount_forces').summary
    summary['live_final_damage'] = result['final_damage']
    return summary
