r"""Mounting-location and parameter sweeps: where and how to mount the component.

Simulates the vehicle once per (road class, speed, seed) and re-runs mounts + fatigue for
every location, grid point and mount variant on that body motion (``--coupled``: the fully
coupled vehicle + component model per configuration instead). Writes DIR/study.csv,
DIR/study.json, DIR/study.md (life per configuration with its scatter over seeds) and, with
--plot, the bar chart, the life map and the modal-displacement map; prints the table and the
best and worst placement of each scenario. DIR is written as DIR.partial-PID beside it and
moved into place at the end.
--method spectral evaluates each configuration in closed form instead (stress spectra from
the road spectrum and the chain's frequency response, spectral damage; no seeds), --method
both runs the two and prints them side by side with their ratios (docs/study.md).

Examples
--------
  suspension-fatigue study --seeds 3 --duration 60 --plot
  suspension-fatigue study --grid 9,5 --speeds-kmh 30,60,90 --road-classes C,D --out sweep
  suspension-fatigue study --mounts mounts.yaml --dask tcp://scheduler:8786
  suspension-fatigue study --seeds 5 --duty-cycle duty.yaml   # [{road_class, speed_kmh, share}]
  suspension-fatigue study --method spectral --grid 25,20 --speeds-kmh 30,45,60,75,90 \
      --road-classes B,C,D,E --duration 600          # 10,000 configurations, closed form
  suspension-fatigue study --method both --seeds 5   # spectral beside time domain, ratios
"""
from __future__ import annotations

import json
import time
from pathlib import Path

from msg_tools.errors import ParameterError
from msg_tools.outdir import STUDY_OUTPUTS, OutputDir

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
    parser.add_argument('--duty-cycle', metavar='FILE.yaml',
                        help='YAML list of {road_class, speed_kmh, share} (shares of driving '
                             'time summing to 1): the combined life and S_eq per placement')
    parser.add_argument('--duration', type=float, metavar='S', help='simulated duration [s]')
    parser.add_argument('--method', choices=('time', 'spectral', 'both'), default='time',
                        help='time: simulate, rainflow, Miner (default); spectral: closed-form '
                             'stress spectra and spectral damage (no seeds); both: side by '
                             'side with their ratio (docs/study.md)')
    parser.add_argument('--coupled', action='store_true',
                        help='fully coupled vehicle + component model per configuration')
    parser.add_argument('--out', metavar='DIR', default='study_out',
                        help='output directory (default study_out): new, empty, or the output '
                             'of an earlier study (replaced); a directory holding anything '
                             'else is refused, never deleted')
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
    duty = study.load_duty_cycle(args.duty_cycle) if args.duty_cycle else None
    plan = study.plan_study(params, locations, grid, speeds, classes, mounts, args.seeds,
                            args.coupled, duty_cycle=duty, method=args.method)
    tasks = len(plan.tasks())
    # Refused before anything is created; an earlier study's output (only STUDY_OUTPUTS) is
    # replaced at the end, anything else is never touched.
    outdir = OutputDir(args.out, overwrite=True, outputs=STUDY_OUTPUTS)
    bar = Progress(tasks, f'study ({plan.n_configurations} configurations)',
                   ' scenarios', enabled=not args.no_progress)
    wall0 = time.monotonic()
    rows = study.run_study(plan, workers=args.workers, dask_address=args.dask,
                           progress=bar.update)
    wall = time.monotonic() - wall0
    bar.close(f'{wall / max(plan.n_configurations, 1):.2f} s per configuration')
    with outdir as out:
        doc, md, table = _write_outputs(args, study, plan, params, rows, wall, out,
                                        outdir.target)
        final = outdir.commit()
    _print(args, study, plan, wall, final, doc, md, table)
    return 0


def best_and_worst(table):
    """Per (road class, speed, mounts): the placements with the longest and the shortest
    life (the Miner-consistent ``life_hours`` over seeds), over the grid points (when there
    is a grid) and over every placement.
    """
    groups = {}
    for r in table:
        groups.setdefault((r['road_class'], r['speed_kmh'], r['mount'],
                           r.get('method', 'time')), []).append(r)
    out = []
    for (road_class, speed, mount, method), rs in sorted(groups.items()):
        entry = {'road_class': road_class, 'speed_kmh': speed, 'mount': mount,
                 'method': method}
        sets = [('all', rs)]
        grid = [r for r in rs if r.get('grid_i') is not None]
        if grid:
            sets.insert(0, ('grid', grid))
        for name, sel in sets:
            ranked = sorted(sel, key=lambda r: r['life_hours'])
            entry[name] = {'best': _placement(ranked[-1]), 'worst': _placement(ranked[0]),
                           'placements': len(sel)}
        out.append(entry)
    return out


def _placement(r):
    return {k: r.get(k) for k in ('placement', 'location', 'x', 'y', 'grid_i', 'grid_j',
                                  'life_hours', 'life_hours_ci', 'ci_note', 'life_hours_mean',
                                  'life_hours_min', 'life_hours_max', 'equivalent_amplitude_mpa',
                                  'worst_probe', 'seeds')}


def format_best_and_worst(entries):
    """Text lines: the best and worst placement of each scenario (no Python None)."""
    from suspension_fatigue.study import CI_LEVEL, format_ci, readable, readable_life

    from .run import fmt_number, fmt_text

    def one(p):
        where = f"x {fmt_number(p['x'], 'm', 3)}, y {fmt_number(p['y'], 'm', 3)}" \
            if p.get('x') is not None else 'preset location'
        spread = '' if p.get('seeds', 1) <= 1 else \
            (f" ({CI_LEVEL * 100:g} % interval {format_ci(p['life_hours_ci'], p['ci_note'])}"
             f"{' h' if p['life_hours_ci'] else ''})")
        return (f"{fmt_text(p['placement'])} ({where}): life "
                f"{readable_life(p['life_hours'], 'h')}{spread}, S_eq "
                f"{readable(p['equivalent_amplitude_mpa'])} MPa, worst probe "
                f"{fmt_text(p['worst_probe'], 'none')}")
    lines = []
    for e in entries:
        how = '' if e.get('method', 'time') == 'time' else f" ({e['method']})"
        head = (f"{e['road_class']} at {e['speed_kmh']:g} km/h, mounts "
                f"{fmt_text(e['mount'])}{how}")
        for name in ('grid', 'all'):
            if name not in e:
                continue
            what = f"grid ({e[name]['placements']} points)" if name == 'grid' else \
                f"all {e[name]['placements']} placements"
            lines.append(f"{head}, {what}: best {one(e[name]['best'])}; worst "
                         f"{one(e[name]['worst'])}")
    return lines


def _write_outputs(args, study, plan, params, rows, wall, out, final):
    table = study.aggregate(rows, plan.tree['fatigue'])
    ordering = study.thesis_ordering(table)
    duty_rows = study.duty_cycle_table(table, plan.duty_cycle, plan.tree['fatigue']) \
        if plan.duty_cycle else None
    extremes = best_and_worst(table)
    doc = {'table': table, 'rows': rows, 'thesis_ordering': ordering,
           'thesis_table_5_2_hours': study.THESIS_TABLE_5_2_HOURS,
           'configurations': plan.n_configurations, 'scenarios': len(plan.scenarios),
           'wall_time_s': wall, 'coupled': plan.coupled, 'method': plan.method,
           'parameters': params.as_tree(),
           'executor': 'dask' if args.dask else f'processes({args.workers or "auto"})',
           'best_and_worst': extremes}
    comparison = study.method_comparison(table) if plan.method == 'both' else None
    if comparison is not None:
        doc['method_comparison'] = comparison
    if duty_rows is not None:
        doc['duty_cycle'] = duty_rows
        doc['duty_cycle_definition'] = [{'road_class': e.road_class,
                                         'speed_kmh': e.speed_kmh, 'share': e.share}
                                        for e in plan.duty_cycle]
    if plan.grid:
        doc['grid'] = {'nx': plan.grid[0], 'ny': plan.grid[1], 'x': plan.grid_x,
                       'y': plan.grid_y}
    if args.plot:
        from suspension_fatigue.study_plots import write_study_plots
        paths, info = write_study_plots(table, plan, params, out)
        doc['plots'] = [str(final / Path(p).relative_to(out)) for p in paths]
        doc.update(info)
    (out / 'study.csv').write_text(study.table_csv(table))
    (out / 'study.json').write_text(json.dumps(doc, indent=1, default=_json_default))
    md = [study.table_markdown(table), '']
    for o in ordering:
        md.append(study.ordering_line(o))
    if comparison:
        md += ['', 'Spectral beside time domain:', '', study.comparison_markdown(comparison)]
    md += ['', 'Verdicts:', ''] + study.verdict_lines(table)
    if duty_rows is not None:
        md += ['', 'Duty cycle:', '', study.duty_cycle_markdown(duty_rows)]
    md += ['', 'Best and worst placements:', '']
    md += ['- ' + line for line in format_best_and_worst(extremes)]
    (out / 'study.md').write_text('\n'.join(md) + '\n')
    return doc, md, table


def _print(args, study, plan, wall, final, doc, md, table) -> None:
    if args.json:
        print(json.dumps(doc, default=_json_default))
        return
    print(study.table_markdown(table))
    for line in md[2:]:
        print(line)
    print(f'{plan.n_configurations} configurations in {wall:.1f} s; tables: '
          f'{final / "study.csv"}, {final / "study.md"}, {final / "study.json"}')
    for p in doc.get('plots', []):
        print(f'  plot: {p}')
