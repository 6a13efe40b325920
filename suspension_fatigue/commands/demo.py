"""The main job on its defaults: the thesis scenario (what `make demo` runs).

A rough road (ISO 8608 class D) at 60 km/h under the thesis' vehicle (Table 3-2), the thesis'
thin steel plate on four rubber mounts. The node graph runs live once (one process, recorded
to a bag) with the component at the thesis' ``corner`` location; the recorded body motion is
then re-analysed offline for the four mounting locations of thesis section 5.2 (exact: the
one-way mount model needs only the body motion). Prints a life table like the thesis'
Table 5-2 and says where the bag and plots are.
"""
from __future__ import annotations

import json
import time
from pathlib import Path

NAME = 'demo'
HELP = 'run the thesis scenario on the embedded defaults (what `make demo` runs)'
ORDER = 0

LOCATIONS = ('corner', 'front', 'cg', 'center')


def add_arguments(parser):
    parser.add_argument('--out', default='demo_out', help='output directory (default demo_out)')
    parser.add_argument('--duration', type=float, default=60.0,
                        help='simulated duration [s] (default 60)')
    parser.add_argument('--params', metavar='P.yaml', help='params file (default: the thesis)')
    parser.add_argument('--no-progress', action='store_true', help='no progress bar on stderr')


def run(args) -> int:
    import shutil

    from msg_tools.progress import Progress
    from suspension_fatigue.config import load_pipeline_params
    from suspension_fatigue.nodes.graph import run_one_process
    from suspension_fatigue.replay import replay_bag
    from suspension_fatigue.report import write_report
    from suspension_fatigue.study import THESIS_TABLE_5_2_HOURS
    from suspension_fatigue.study_plots import _plt

    from .run import write_json

    out = Path(args.out)
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    bag = out / 'bag_corner'
    params = load_pipeline_params(args.params, duration=args.duration, location='corner')
    road = params['road_profile']
    print(f"thesis scenario: ISO 8608 class {road['road_class']} road at "
          f"{road['speed_kmh']:g} km/h, {road['two_track']} tracks, {args.duration:g} s "
          f"simulated, vehicle {params['vehicle_sim']['model']} (thesis Table 3-2), "
          f"{params['mount_force']['component_footprint'][0]:g} x "
          f"{params['mount_force']['component_footprint'][1]:g} x "
          f"{params['mount_force']['component_thickness']:g} m steel plate on 4 mounts")
    bar = Progress(args.duration, 'live graph', ' s', enabled=not args.no_progress)
    wall0 = time.monotonic()
    summary = run_one_process(params, bag, progress=bar.update)
    wall = time.monotonic() - wall0
    bar.close(f'{args.duration / wall:.0f}x real time')
    (bag / 'params.yaml').write_text(params.to_params_yaml())
    write_json(bag / 'summary.json', {'summary': summary, 'parameters': params.as_tree(),
                                      'wall_time_s': wall})
    plots = write_report(bag, out / 'plots', params=params, summary=summary)
    results = {}
    for loc in LOCATIONS:
        p = load_pipeline_params(args.params, [f'mount_force.location={loc}'],
                                 duration=args.duration)
        results[loc] = replay_bag(bag, p, start='body_motion').summary
    same = all(results['corner']['probes'][k]['damage'] == v['damage']
               for k, v in summary['probes'].items())
    lines = ['', 'Estimated fatigue life for the mounting locations (cf. thesis Table 5-2)', '',
             f"| location | life [h] | life [km] | worst probe | thesis [h] |",
             '|---|---|---|---|---|']
    for loc in LOCATIONS:
        s = results[loc]
        lines.append(f"| {loc} | {s['min_life_hours']:.4g} | {s['min_life_km']:.4g} | "
                     f"{s['worst_probe']} | {THESIS_TABLE_5_2_HOURS[loc]:.4g} |")
    ranking = sorted(LOCATIONS, key=lambda loc: results[loc]['min_life_hours'])
    lines += ['', f"shortest life first: {' < '.join(ranking)} (thesis: corner < front < cg < "
              f"center: {'same order' if ranking == list(LOCATIONS) else 'a different order'})",
              f'live run at corner reproduced exactly by offline replay: {same}']
    table = '\n'.join(lines)
    print(table)
    (out / 'life_table.md').write_text(table.strip() + '\n')
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.bar(LOCATIONS, [results[loc]['min_life_hours'] for loc in LOCATIONS])
    ax.set_yscale('log')
    ax.set(ylabel='fatigue life [h]', title=f"Life per mounting location, class "
                                            f"{road['road_class']} at {road['speed_kmh']:g} km/h")
    fig.tight_layout()
    bar_png = out / 'plots' / 'life_per_location.png'
    fig.savefig(bar_png, dpi=110)
    plt.close(fig)
    write_json(out / 'demo.json', {loc: results[loc] for loc in LOCATIONS})
    print(f'\nbag (rosbag2/MCAP): {bag}')
    print(f'plots: {out / "plots"} ({", ".join(p.name for p in plots + [bar_png])})')
    print(f'tables: {out / "life_table.md"}, {out / "demo.json"}')
    return 0
