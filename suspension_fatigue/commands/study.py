"""Mounting-location and parameter sweeps: where and how to mount the component.

Simulates the vehicle once per (road class, speed, seed) and re-runs mounts + fatigue for
every location, grid point and mount variant on that body motion (``--coupled``: the fully
coupled vehicle + component model per configuration instead). Writes DIR/study.csv,
DIR/study.json, DIR/study.md (life per configuration with its scatter over seeds) and, with
--plot, the bar chart, the life map and the modal-displacement map.

examples:
  suspension-fatigue study --seeds 3 --duration 60 --plot
  suspension-fatigue study --grid 9,5 --speeds-kmh 30,60,90 --road-classes C,D --out sweep
  suspension-fatigue study --mounts mounts.yaml --dask tcp://scheduler:8786
"""
from __future__ import annotations

import json
import time
from pathlib import Path

from msg_tools.errors import ParameterError

from .run import _json_default

NAME = 'study'
HELP = 'sweep mounting locations, grid, speeds, road classes, mounts, seeds; life tables/maps'
ORDER = 30


def _csv_list(kind, conv):
    def parse(text):
        try:
            return [conv(v.strip()) for v in text.split(',') if v.strip()]
        except ValueError:
            raise ParameterError(kind, 'a comma-separated list', text) from None
    return parse


def add_arguments(parser):
    parser.add_argument('--params', metavar='P.yaml',
                        help='ROS 2 params file (default: the thesis scenario)')
    parser.add_argument('--set', dest='overrides', action='append', default=[],
                        metavar='node.param=value', help='override one parameter (repeatable)')
    parser.add_argument('--locations', default='corner,front,cg,center',
                        help='preset locations, comma-separated ("" for none)')
    parser.add_argument('--grid', metavar='NX,NY', help='also a NX x NY grid over the body')
    parser.add_argument('--speeds-kmh', metavar='V1,V2', help='speeds (default: the params)')
    parser.add_argument('--road-classes', metavar='C1,C2', help='ISO 8608 classes')
    parser.add_argument('--mounts', metavar='FILE', help='YAML list of mount variants')
    parser.add_argument('--seeds', type=int, default=1, help='road seeds per scenario')
    parser.add_argument('--duration', type=float, metavar='S', help='simulated duration [s]')
    parser.add_argument('--coupled', action='store_true',
                        help='fully coupled vehicle + component model per configuration')
    parser.add_argument('--out', metavar='DIR', default='study_out', help='output directory')
    parser.add_argument('--workers', type=int, default=0,
                        help='local processes (default: one per core; 1 = in this process)')
    parser.add_argument('--dask', metavar='tcp://HOST:8786',
                        help='run the tasks on a Dask distributed scheduler')
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    parser.add_argument('--plot', action='store_true', help='write PNG plots into DIR')
    parser.add_argument('--no-progress', action='store_true', help='no progress bar on stderr')


def run(args) -> int:
    from msg_tools.progress import Progress
    from suspension_fatigue import study
    from suspension_fatigue.config import load_pipeline_params

    params = load_pipeline_params(args.params, args.overrides, args.duration)
    if params['road_profile']['duration'] <= 0:
        raise ParameterError('road_profile.duration', 'a finite duration (> 0 s)',
                             params['road_profile']['duration'])
    grid = None
    if args.grid:
        g = _csv_list('--grid', int)(args.grid)
        if len(g) != 2:
            raise ParameterError('--grid', 'NX,NY', args.grid)
        grid = (g[0], g[1])
    locations = [v for v in args.locations.split(',') if v.strip()] if args.locations else []
    speeds = _csv_list('--speeds-kmh', float)(args.speeds_kmh) if args.speeds_kmh else []
    classes = [c.strip().upper() for c in args.road_classes.split(',') if c.strip()] \
        if args.road_classes else []
    mounts = study.load_mount_variants(args.mounts) if args.mounts else []
    plan = study.plan_study(params, locations, grid, speeds, classes, mounts, args.seeds,
                            args.coupled)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    bar = Progress(len(plan.scenarios), f'study ({plan.n_configurations} configurations)',
                   ' scenarios', enabled=not args.no_progress)
    wall0 = time.monotonic()
    rows = study.run_study(plan, workers=args.workers, dask_address=args.dask,
                           progress=bar.update)
    wall = time.monotonic() - wall0
    bar.close(f'{wall / max(plan.n_configurations, 1):.2f} s per configuration')
    table = study.aggregate(rows)
    ordering = study.thesis_ordering(table)
    doc = {'table': table, 'rows': rows, 'thesis_ordering': ordering,
           'thesis_table_5_2_hours': study.THESIS_TABLE_5_2_HOURS,
           'configurations': plan.n_configurations, 'scenarios': len(plan.scenarios),
           'wall_time_s': wall, 'coupled': plan.coupled, 'parameters': params.as_tree(),
           'executor': 'dask' if args.dask else f'processes({args.workers or "auto"})'}
    if plan.grid:
        doc['grid'] = {'nx': plan.grid[0], 'ny': plan.grid[1], 'x': plan.grid_x,
                       'y': plan.grid_y}
    if args.plot:
        from suspension_fatigue.study_plots import write_study_plots
        paths, info = write_study_plots(table, plan, params, out)
        doc['plots'] = [str(p) for p in paths]
        doc.update(info)
    (out / 'study.csv').write_text(study.table_csv(table))
    (out / 'study.json').write_text(json.dumps(doc, indent=1, default=_json_default))
    md = [study.table_markdown(table), '']
    for o in ordering:
        md.append(f"- {o['road_class']} at {o['speed_kmh']:g} km/h, mounts {o['mount']}: "
                  f"shortest life first {' < '.join(o['ranking_shortest_first'])}; thesis "
                  f"order corner < front < cg < center "
                  f"{'holds' if o['thesis_order_holds'] else 'does not hold'}")
    (out / 'study.md').write_text('\n'.join(md) + '\n')
    if args.json:
        print(json.dumps(doc, default=_json_default))
    else:
        print(study.table_markdown(table))
        for line in md[2:]:
            print(line)
        print(f'{plan.n_configurations} configurations in {wall:.1f} s; tables: '
              f'{out / "study.csv"}, {out / "study.md"}, {out / "study.json"}')
        for p in doc.get('plots', []):
            print(f'  plot: {p}')
    return 0
