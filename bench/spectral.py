"""Cost of the spectral path against the time-domain path, and a 10,000-configuration study.

Part 1: the same configurations (the four thesis locations, the thesis scenario, records of
``--duration`` s, 600 by default) evaluated by the study's time-domain evaluator and by its
spectral evaluator (closed-form stress spectra and Dirlik, Tovo-Benasciutti, Zhao-Baker and
narrow band at the worst probe), side by side in this process with one BLAS thread; prints
the cost per configuration of each and their ratio (issue 16's target: >= 1000).

What each side's timed part pays. Outside it, for both: the imports, the plate FE influence
matrix (a per-process cache both paths read), FLife, one short warm-up evaluation of each
path. Inside it, for both, one new evaluator for the scenario (its parameter validation),
then the 4 configurations:

* time domain (one run): the road and the vehicle simulated once for the scenario (the
  study's reuse, amortised over the 4 configurations: its per-scenario shared work), then per
  configuration the mounts, the stress model, rainflow and Miner;
* spectral, ``scenario`` (the ratio's figure, ``spectral_s_per_configuration``): the 4
  configurations as the study's task evaluates them (``evaluate_many``) after
  ``SpectralCache.clear_scenarios``, which forgets everything that depends on the scenario:
  the timed part pays the road spectrum and its factor, the frequency grid, the vehicle's
  response to the road on that grid, the component's modal resolvent on it, the stress
  spectra and damages of the 4 configurations (the spectral path's per-scenario shared work,
  amortised over the 4 configurations as the time domain's is). What does not depend on the
  scenario is kept from the previous run, as a study keeps it for all its scenarios: the
  vehicle's model and modal decomposition (per vehicle), the component, its modal
  decomposition, static preload and stress model (per mount set);
* spectral, ``cold`` (``spectral_cold_s_per_configuration``, ``ratio_time_over_spectral_cold``):
  the process's spectral cache emptied first (``study.reset_spectral_cache``): the timed part
  also pays those per-vehicle and per-mount-set models (the vehicle's bond graph alone is
  about 6 ms, 1.5 ms per configuration here): what a one-scenario, 4-configuration study
  costs in a fresh process.

Each spectral figure is the median of ``--repeats`` runs, half of them before the time
domain's run and half after (the spread and, cold, the first run are reported too); every
run's rows equal the first's (``spectral_cold_rows_equal_scenario_rows``).
``spectral_new_placement_s_per_configuration``: 20 further placements of the
scenario (the marginal cost of a configuration once its scenario's shared work is done; the
mount set's quadratic forms are built after 4 placements, their cost included).

Part 2: one ``study --method spectral`` call (``run_study``) of a 25 x 20 grid x 5 speeds x 4
road classes (10,000 configurations; ``--grid``, ``--speeds-kmh``, ``--road-classes`` to
change it) on ``--workers`` local processes; prints its wall time.
Last line: one JSON object (``time_s_per_configuration``, ``spectral_s_per_configuration``
(scenario), ``ratio_time_over_spectral``; ``spectral_repeats``,
``spectral_scenario_min_s_per_configuration``, ``spectral_scenario_max_s_per_configuration``,
``spectral_cold_s_per_configuration``, ``spectral_cold_first_s_per_configuration``,
``spectral_cold_min_s_per_configuration``, ``spectral_cold_max_s_per_configuration``,
``ratio_time_over_spectral_cold``, ``spectral_new_placement_s_per_configuration``,
``spectral_cold_rows_equal_scenario_rows``, ``load_average`` (1, 5, 15 min, at the start),
the study's figures ...).
Usage: python bench/spectral.py [--duration S] [--grid NX,NY] [--workers N] [--skip-study]
       [--repeats N] [--json]
"""
from __future__ import annotations

import argparse
import json
import time


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--duration', type=float, default=600.0, help='record length [s]')
    ap.add_argument('--grid', default='25,20', help='NX,NY of the large study')
    ap.add_argument('--speeds-kmh', default='30,45,60,75,90', help='speeds of the study')
    ap.add_argument('--road-classes', default='B,C,D,E', help='ISO 8608 classes of the study')
    ap.add_argument('--workers', type=int, default=2, help='processes of the large study')
    ap.add_argument('--skip-study', action='store_true', help='part 1 only')
    ap.add_argument('--repeats', type=int, default=30,
                    help='runs of each spectral figure (scenario, cold); their median is used')
    args = ap.parse_args(argv)

    import os
    import statistics

    from msg_tools.blas import one_blas_thread
    from suspension_fatigue import study
    from suspension_fatigue.config import load_pipeline_params

    params = load_pipeline_params(None, duration=args.duration)
    plan = study.plan_study(params, study.THESIS_LOCATIONS, method='both')
    scenario = plan.scenarios[0]
    mount = plan.mounts[0]
    result = {'duration_s': args.duration, 'configurations_side_by_side': 4,
              'load_average': list(os.getloadavg())}

    def spectral_run(sc, placements):
        t0 = time.perf_counter()
        ev = study.scenario_evaluator('spectral', plan.tree, sc)
        out = ev.evaluate_many(placements, mount)        # as the study's task calls it
        return (time.perf_counter() - t0) / len(placements), out

    with one_blas_thread():
        # warm-up outside the timing: imports, the plate FE influence matrix (cached per
        # process), FLife; the spectral cache is emptied before each timed spectral run
        short = study.plan_study(load_pipeline_params(None, duration=1.0), ('corner',))
        study.scenario_evaluator('time', short.tree, short.scenarios[0])(
            short.placements[0], short.mounts[0])
        study.scenario_evaluator('spectral', short.tree, short.scenarios[0])(
            short.placements[0], short.mounts[0])
        cold, scen, runs = [], [], []

        def spectral_runs(n):
            for _ in range(n):
                study.reset_spectral_cache()
                t, out = spectral_run(scenario, plan.placements)
                cold.append(t)
                runs.append(out)
            for _ in range(n):
                study.clear_spectral_scenarios()
                t, out = spectral_run(scenario, plan.placements)
                scen.append(t)
                runs.append(out)
        # half of the spectral runs before the time domain's, half after: a passing load
        # peak on the shared machine weighs on both sides alike
        half = max(1, args.repeats // 2)
        spectral_runs(half)
        t0 = time.perf_counter()
        ev = study.scenario_evaluator('time', plan.tree, scenario)
        rows = {'time': [ev(p, mount) for p in plan.placements]}
        t_time = (time.perf_counter() - t0) / len(plan.placements)
        spectral_runs(max(1, args.repeats - half))
        rows['spectral'] = runs[0]
        extra = [study.Placement(f'p{i}', 'custom', (0.5 - 0.05 * i, 0.02 * (i - 10), 0.45))
                 for i in range(20)]
        t_placement, _ = spectral_run(scenario, extra)
    t_cold, t_scen = statistics.median(cold), statistics.median(scen)
    same = all(a['damage'] == b['damage'] and a['worst_probe'] == b['worst_probe']
               for run in runs for a, b in zip(runs[0], run))
    result.update({'time_s_per_configuration': t_time,
                   'spectral_s_per_configuration': t_scen,
                   'ratio_time_over_spectral': t_time / t_scen, 'target_ratio': 1000,
                   'spectral_repeats': len(cold),
                   'spectral_scenario_min_s_per_configuration': min(scen),
                   'spectral_scenario_max_s_per_configuration': max(scen),
                   'spectral_cold_s_per_configuration': t_cold,
                   'spectral_cold_first_s_per_configuration': cold[0],
                   'spectral_cold_min_s_per_configuration': min(cold),
                   'spectral_cold_max_s_per_configuration': max(cold),
                   'ratio_time_over_spectral_cold': t_time / t_cold,
                   'spectral_new_placement_s_per_configuration': t_placement,
                   'spectral_cold_rows_equal_scenario_rows': same,
                   'life_hours_time': {r['placement']: r['life_hours'] for r in rows['time']},
                   'life_hours_spectral': {r['placement']: r['life_hours']
                                           for r in rows['spectral']}})
    load = ', '.join(f'{v:.2f}' for v in result['load_average'])
    print(f"4 configurations x {args.duration:g} s: time domain {t_time:.3f} s per "
          f"configuration; spectral, the scenario's work paid, {t_scen * 1e3:.2f} ms per "
          f"configuration (median of {len(scen)} runs, {min(scen) * 1e3:.2f}-"
          f"{max(scen) * 1e3:.2f} ms): ratio {t_time / t_scen:.0f} (target >= 1000); cold "
          f"(empty cache) {t_cold * 1e3:.2f} ms ({min(cold) * 1e3:.2f}-{max(cold) * 1e3:.2f}, "
          f"first {cold[0] * 1e3:.2f} ms): ratio {t_time / t_cold:.0f}; a further placement "
          f"{t_placement * 1e3:.2f} ms; load average {load}")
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
    from _cli import run
    run(main)
