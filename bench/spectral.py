"""Cost of the spectral path against the time-domain path, and a 10,000-configuration study.

Part 1: the same configurations (the four thesis locations, the thesis scenario, records of
``--duration`` s, 600 by default) evaluated by the study's time-domain evaluator (road and
vehicle simulated once, mounts + rainflow + Miner per location: the study's own reuse) and by
its spectral evaluator (closed-form stress spectra and Dirlik, Tovo-Benasciutti, Zhao-Baker
and narrow band at the worst probe), side by side in this process with one BLAS thread;
prints the cost per configuration of each and their ratio (issue 16's target: >= 1000).
Part 2: one ``study --method spectral`` call (``run_study``) of a 25 x 20 grid x 5 speeds x 4
road classes (10,000 configurations; ``--grid``, ``--speeds-kmh``, ``--road-classes`` to
change it) on ``--workers`` local processes; prints its wall time.
Last line: one JSON object.
Usage: python bench/spectral.py [--duration S] [--grid NX,NY] [--workers N] [--skip-study]
       [--json]
"""
from __future__ import annotations

import argparse
import contextlib
import json
import sys
import time


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--duration', type=float, default=600.0, help='record length [s]')
    ap.add_argument('--grid', default='25,20', help='NX,NY of the large study')
    ap.add_argument('--speeds-kmh', default='30,45,60,75,90', help='speeds of the study')
    ap.add_argument('--road-classes', default='B,C,D,E', help='ISO 8608 classes of the study')
    ap.add_argument('--workers', type=int, default=2, help='processes of the large study')
    ap.add_argument('--skip-study', action='store_true', help='part 1 only')
    args = ap.parse_args(argv)

    from msg_tools.blas import one_blas_thread
    from suspension_fatigue import study
    from suspension_fatigue.config import load_pipeline_params

    params = load_pipeline_params(None, duration=args.duration)
    plan = study.plan_study(params, study.THESIS_LOCATIONS, method='both')
    scenario = plan.scenarios[0]
    result = {'duration_s': args.duration, 'configurations_side_by_side': 4}
    with one_blas_thread():
        # warm-up outside the timing: imports, the plate FE influence matrix (cached per
        # process), FLife
        short = study.plan_study(load_pipeline_params(None, duration=1.0), ('corner',))
        study.scenario_evaluator('time', short.tree, short.scenarios[0])(
            short.placements[0], short.mounts[0])
        study.scenario_evaluator('spectral', short.tree, short.scenarios[0])(
            short.placements[0], short.mounts[0])
        timings = {}
        rows = {}
        for method in ('time', 'spectral'):
            t0 = time.perf_counter()
            ev = study.scenario_evaluator(method, plan.tree, scenario)
            rows[method] = [ev(p, plan.mounts[0]) for p in plan.placements]
            timings[method] = (time.perf_counter() - t0) / len(plan.placements)
    ratio = timings['time'] / timings['spectral']
    result.update({'time_s_per_configuration': timings['time'],
                   'spectral_s_per_configuration': timings['spectral'],
                   'ratio_time_over_spectral': ratio, 'target_ratio': 1000,
                   'life_hours_time': {r['placement']: r['life_hours'] for r in rows['time']},
                   'life_hours_spectral': {r['placement']: r['life_hours']
                                           for r in rows['spectral']}})
    print(f"4 configurations x {args.duration:g} s: time domain {timings['time']:.3f} s per "
          f"configuration, spectral {timings['spectral'] * 1e3:.2f} ms per configuration: "
          f"ratio {ratio:.0f} (target >= 1000)")
    if not args.skip_study:
        nx, ny = (int(v) for v in args.grid.split(','))
        speeds = [float(v) for v in args.speeds_kmh.split(',')]
        classes = [c.strip().upper() for c in args.road_classes.split(',')]
        t0 = time.perf_counter()
        big = study.plan_study(params, (), grid=(nx, ny), speeds_kmh=speeds,
                               road_classes=classes, method='spectral')
        t_plan = time.perf_counter() - t0
        t0 = time.perf_counter()
        big_rows = study.run_study(big, workers=args.workers)
        t_run = time.perf_counter() - t0
        t0 = time.perf_counter()
        table = study.aggregate(big_rows, big.tree['fatigue'])
        t_agg = time.perf_counter() - t0
        n = big.n_configurations
        result.update({'study_configurations': n, 'study_workers': args.workers,
                       'study_plan_s': t_plan, 'study_run_s': t_run,
                       'study_aggregate_s': t_agg, 'study_wall_s': t_plan + t_run + t_agg,
                       'study_s_per_configuration': (t_plan + t_run + t_agg) / n,
                       'study_configurations_per_minute': 60.0 * n / (t_plan + t_run + t_agg),
                       'study_table_rows': len(table)})
        print(f'spectral study of {n} configurations ({nx} x {ny} grid x {len(speeds)} speeds '
              f'x {len(classes)} road classes, {args.duration:g} s each) in one call on '
              f'{args.workers} processes: {t_plan + t_run + t_agg:.1f} s wall (plan '
              f'{t_plan:.1f} s, run {t_run:.1f} s, aggregate {t_agg:.1f} s)')
    print(json.dumps(result))
    return result


if __name__ == '__main__':
    # --json: only the JSON object on stdout (the human-readable lines go to stderr).
    json_only = '--json' in sys.argv[1:]
    argv = [a for a in sys.argv[1:] if a != '--json']
    with contextlib.redirect_stdout(sys.stderr if json_only else sys.stdout):
        result = main(argv)
    if json_only:
        print(json.dumps(result))
