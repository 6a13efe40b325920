"""Cost of a study, and the speed-up of reusing the body motion (issue 8 item 5).

A 4-location x 3-speed x 5-seed study of the thesis set-up (60 configurations). The study
simulates road + vehicle once per (speed, seed) and re-runs only mounts + fatigue per location;
the peer is re-simulating everything (road + vehicle + mounts + fatigue) for every
configuration, as a naive sweep would. Both run in this process, one after the other, on the
same configurations, and must give the same damage. Last line: one JSON object.
Usage: python bench/study.py [--duration S]
"""
from __future__ import annotations

import argparse
import json
import time


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--duration', type=float, default=20.0, help='simulated s per config')
    args = ap.parse_args(argv)

    from suspension_fatigue import study
    from suspension_fatigue.config import load_pipeline_params, params_from_tree
    from suspension_fatigue.pipeline import OfflinePipeline, road_blocks

    params = load_pipeline_params(None, duration=args.duration)
    plan = study.plan_study(params, study.THESIS_LOCATIONS, speeds_kmh=(30, 60, 90), seeds=5)
    # warm-up: the plate FE influence matrix is built once per process and cached
    OfflinePipeline(params, 'road')

    t0 = time.perf_counter()
    rows = study.run_study(plan, workers=1)
    t_reuse = time.perf_counter() - t0

    t0 = time.perf_counter()
    naive = []
    for sc in plan.scenarios:
        for pl in plan.placements:
            tree = study._config_tree(plan.tree, sc, pl, plan.mounts[0])
            p = params_from_tree(tree)
            s = OfflinePipeline(p, 'road').run(road_blocks(p)).summary
            naive.append((sc.speed_kmh, sc.seed, pl.name, s['damage']))
    t_naive = time.perf_counter() - t0

    by_key = {(r['speed_kmh'], r['seed'], r['placement']): r['damage'] for r in rows}
    max_rel = max(abs(by_key[(v, s, n)] - d) / d for v, s, n, d in naive)
    n = plan.n_configurations
    t0 = time.perf_counter()
    study.run_study(plan, workers=2)
    t_pool = time.perf_counter() - t0
    result = {
        'configurations': n, 'scenarios': len(plan.scenarios), 'duration_s': args.duration,
        'reuse_wall_s': t_reuse, 'resimulate_wall_s': t_naive, 'pool2_wall_s': t_pool,
        'cost_per_configuration_s': t_reuse / n,
        'cost_per_configuration_resimulated_s': t_naive / n,
        'speedup_body_motion_reuse': t_naive / t_reuse,
        'speedup_pool2_vs_serial': t_reuse / t_pool,
        'max_rel_damage_difference': max_rel,
    }
    print(f'{n} configurations x {args.duration:g} s: reuse {t_reuse:.1f} s '
          f'({t_reuse / n:.3f} s/config), re-simulate everything {t_naive:.1f} s '
          f'({t_naive / n:.3f} s/config) -> {t_naive / t_reuse:.2f}x; 2 processes '
          f'{t_pool:.1f} s; max damage difference {max_rel:.1e}')
    print(json.dumps(result))
    return result


if __name__ == '__main__':
    from _cli import run
    run(main)
