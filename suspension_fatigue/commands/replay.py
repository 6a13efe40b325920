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
  suspension-fatigue replay robot_bag --imu-topic /imu/data \
      --set imu_motion.imu_position=[1.2,0.3,0.1]           # a real vehicle's IMU (docs/imu.md)
  suspension-fatigue replay --imu-csv logger.csv --location front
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
    parser.add_argument('bag', metavar='BAG', nargs='?', default=None,
                        help='bag directory written by `run`; with --imu-topic any rosbag2 '
                             '(MCAP, SQLite3) or ROS 1 bag')
    parser.add_argument('--imu-topic', metavar='TOPIC',
                        help='start from the sensor_msgs/Imu TOPIC of BAG (docs/imu.md); the '
                             'imu_motion section of the params gives the IMU pose')
    parser.add_argument('--imu-csv', metavar='FILE',
                        help='start from an IMU logger CSV (columns t, ax, ay, az, wx, wy, wz: '
                             's, m/s^2 sensor frame with gravity, rad/s; docs/imu.md)')
    parser.add_argument('--from', dest='start', default='body_motion',
                        choices=('road', 'body_motion', 'mount_forces'),
                        help='recorded stream to start from (default body_motion)')
    parser.add_argument('--params', metavar='P.yaml',
                        help='params file (default: the one recorded with the bag; for IMU '
                             'input the bag\'s params.yaml if any, else the packaged one)')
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
    imu = args.imu_topic is not None or args.imu_csv is not None
    if imu:
        return _run_imu(args, overrides)
    if args.bag is None:
        from msg_tools.errors import ParameterError
        raise ParameterError('BAG', 'a bag directory (or --imu-csv FILE)', None)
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
    lines = [f"  location {params['mount_force'].get('location')}, parameters from "
             f"{args.params or 'the bag (params.yaml)'}"
             f"{', with ' + ' '.join(overrides) if overrides else ''}"]
    if 'matches_live_run' in doc:
        lines.append(f"  identical to the live run: {'yes' if doc['matches_live_run'] else 'no'}")
    return _emit(args, doc, result, params, plot_dir,
                 f'replay from {args.start}: {sim:g} s in {wall:.2f} s', lines)


def _emit(args, doc: dict, result, params, plot_dir, headline: str, lines) -> int:
    """The outputs every replay shares: the report plots (``--plot``), then ``--json`` or the
    summary text with ``headline`` and the replay's own ``lines``; returns the exit code 0.
    """
    summary = result.summary
    if args.plot is not None:
        from suspension_fatigue.report import write_report_from_blocks
        with plot_dir as staging:
            paths = write_report_from_blocks(result.blocks, summary, staging, params)
            final = plot_dir.commit()
        doc['plots'] = [str(final / Path(p).relative_to(staging)) for p in paths]
    if args.json:
        print(json.dumps(doc, default=_json_default))
    else:
        print(format_summary(summary, headline))
        for line in lines:
            print(line)
        for p in doc.get('plots', []):
            print(f'  plot: {p}')
    return 0


def _run_imu(args, overrides) -> int:
    """``replay BAG --imu-topic T`` / ``replay --imu-csv FILE``: IMU -> body motion ->
    mounts -> fatigue (suspension_fatigue.replay.replay_imu), the outputs of any replay.
    """
    from msg_tools.errors import ParameterError
    from msg_tools.progress import Progress
    from suspension_fatigue.replay import imu_params, replay_imu

    if args.imu_topic is not None and args.imu_csv is not None:
        raise ParameterError('--imu-csv', 'either --imu-topic (with BAG) or --imu-csv',
                             f'both (--imu-topic {args.imu_topic})')
    if args.imu_topic is not None and args.bag is None:
        raise ParameterError('BAG', 'the bag that holds --imu-topic', None)
    if args.imu_csv is not None and args.bag is not None:
        raise ParameterError('BAG', 'no bag with --imu-csv', args.bag)
    if args.start != 'body_motion':
        raise ParameterError('--from', 'body_motion (IMU input gives the body motion)',
                             args.start)
    source = Path(args.bag if args.bag is not None else args.imu_csv)
    params_path = args.params
    if params_path is None and source.is_dir() and (source / 'params.yaml').exists():
        params_path = str(source / 'params.yaml')
    params = imu_params(params_path, overrides)
    plot_dir = None
    if args.plot is not None:
        from msg_tools.outdir import PLOT_OUTPUTS, OutputDir
        base = source if source.is_dir() else source.parent
        plot_dir = OutputDir(Path(args.plot) if args.plot else base / 'replay_plots',
                             option='--plot', overwrite=True, outputs=PLOT_OUTPUTS)
    keep = ('body_motion', 'mount_forces', 'stress', 'damage') if args.plot is not None else ()
    bar = Progress(0.0, 'replaying', ' s', enabled=not args.no_progress)
    wall0 = time.monotonic()
    result, report = replay_imu(params, bag=args.bag, topic=args.imu_topic, csv=args.imu_csv,
                                keep=keep, progress=bar.update)
    wall = time.monotonic() - wall0
    summary = result.summary
    sim = summary.get('duration_s', 0.0)
    bar.close(f'{sim / wall:.0f}x real time' if wall > 0 else '')
    start = f'imu_topic {args.imu_topic}' if args.imu_topic else f'imu_csv {args.imu_csv}'
    doc = {'summary': summary, 'from': 'imu', 'bag': str(source),
           'parameters': params.as_tree(), 'wall_time_s': wall,
           'real_time_factor_achieved': sim / wall if wall > 0 else None, 'imu': report}
    lines = [f"  location {params['mount_force'].get('location')}, IMU at "
             f"{list(params['imu_motion']['imu_position'])} m, parameters from "
             f"{params_path or 'the packaged params file'}"
             f"{', with ' + ' '.join(overrides) if overrides else ''}",
             f"  IMU: {report['samples_in']} samples at {report['imu_rate_hz']:.6g} Hz, "
             f"{report['gaps']} gap(s), {report['dropped_nonfinite']} non-finite and "
             f"{report['dropped_out_of_order']} out-of-order sample(s) dropped, gravity "
             f"reference {report['gravity_reference']}, bias {report['bias_m_s2']} m/s^2"
             f"{'' if report['at_rest'] else ' (WARN: not at rest in the bias window)'}"]
    return _emit(args, doc, result, params, plot_dir,
                 f'replay from {start}: {sim:g} s in {wall:.2f} s', lines)


def _same_damage(a: dict, b: dict) -> bool:
    pa, pb = a.get('probes', {}), b.get('probes', {})
    return set(pa) == set(pb) and all(pa[k]['damage'] == pb[k]['damage'] for k in pa)
