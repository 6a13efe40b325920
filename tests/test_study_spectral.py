"""study --method spectral|both: spectral rows in the study's tables and plots, the
comparison with the time domain, the pool and Dask serving both methods, and (slow) the
spectral path against long time-domain records on the thesis scenario.
"""
from __future__ import annotations

import json
import math

import pytest

from suspension_fatigue import cli, study
from suspension_fatigue.config import load_pipeline_params, params_from_tree


def _params(duration=1.0, overrides=()):
    return load_pipeline_params(None, overrides, duration=duration)


@pytest.mark.slow
def test_spectral_evaluator_equals_evaluate_spectral_on_the_full_params():
    """The study's spectral evaluator (params validated once per mount variant, the
    placement set in a copy) gives what evaluate_spectral gives on params_from_tree.
    """
    from suspension_fatigue.spectral import evaluate_spectral
    p = _params(5.0)
    plan = study.plan_study(p, ('corner',), grid=(2, 1), method='spectral')
    ev = study.scenario_evaluator('spectral', plan.tree, plan.scenarios[0])
    for pl in plan.placements:
        row = ev(pl, plan.mounts[0])
        q = params_from_tree(study._config_tree(plan.tree, plan.scenarios[0], pl,
                                                plan.mounts[0]))
        ref = evaluate_spectral(q, pl, plan.mounts[0])
        assert row['method'] == 'spectral'
        assert row['damage'] == pytest.approx(ref['damage'], rel=1e-12)
        assert row['worst_probe'] == ref['worst_probe']
        assert row['component_rms_acceleration_m_s2'] == \
            ref['rms_component_acceleration_m_s2']


def test_plan_counts_and_tasks_per_method():
    p = _params()
    plan = study.plan_study(p, ('corner', 'cg'), speeds_kmh=(40, 60), seeds=3, method='both')
    # time: 2 speeds x 3 seeds x 2 placements; spectral: once per speed (no seeds)
    assert plan.n_configurations == 12 + 4
    tasks = plan.tasks()
    assert len(tasks) == 6 + 2                    # time per scenario, spectral per speed
    assert [t[5] for t in tasks].count(('spectral',)) == 2
    spec = study.plan_study(p, speeds_kmh=(40, 60), road_classes=('C', 'D'), seeds=2,
                            method='spectral').tasks()
    # one task per speed with its road classes (their spectra differ by a factor)
    assert [(t[5], sorted(s.road_class for s in t[1])) for t in spec] == \
        [(('spectral',), ['C', 'D'])] * 2
    with pytest.raises(study.ParameterError, match='--method'):
        study.plan_study(p, method='fast')


@pytest.mark.slow
def test_study_cli_both_methods_side_by_side(tmp_path, capsys):
    out = tmp_path / 'st'
    rc = cli.main(['study', '--method', 'both', '--duration', '2', '--seeds', '2',
                   '--locations', 'corner,cg', '--grid', '2,2', '--out', str(out), '--plot',
                   '--json', '--workers', '1', '--no-progress'])
    assert rc == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc['method'] == 'both'
    by = {(r['placement'], r['method']): r for r in doc['table']}
    assert len(by) == 12                          # 6 placements x 2 methods
    for name in ('corner', 'cg'):
        t, s = by[(name, 'time')], by[(name, 'spectral')]
        assert t['seeds'] == 2 and s['seeds'] == 1
        assert t['life_hours_ci'] is not None and s['life_hours_ci'] is None
        assert s['ci_note'] == study.SPECTRAL_CI_NOTE
        for k in study.CONSTRAINT_KEYS:
            assert t[k] > 0 and s[k] > 0
    assert len([r for r in doc['rows'] if r['method'] == 'spectral']) == 6
    comp = {c['placement']: c for c in doc['method_comparison']}
    assert set(comp) == {'corner', 'cg', 'grid_0_0', 'grid_0_1', 'grid_1_0', 'grid_1_1'}
    c = comp['corner']
    assert c['damage_ratio'] == pytest.approx(
        by[('corner', 'spectral')]['damage_rate_per_s'] /
        by[('corner', 'time')]['damage_rate_per_s'], rel=1e-12)
    assert c['s_eq_ratio'] == pytest.approx(
        by[('corner', 'spectral')]['equivalent_amplitude_mpa'] /
        by[('corner', 'time')]['equivalent_amplitude_mpa'], rel=1e-12)
    assert set(c['damage_ratio_by_method']) == {'dirlik', 'tovo_benasciutti', 'zhao_baker',
                                                'narrow_band'}
    assert {o['method'] for o in doc['thesis_ordering']} == {'time', 'spectral'}
    assert {e['method'] for e in doc['best_and_worst']} == {'time', 'spectral'}
    md = (out / 'study.md').read_text()
    assert 'Spectral beside time domain' in md and '| spectral |' in md
    assert 'n/a (closed form)' in md
    assert {p.name for p in out.iterdir()} >= {'life_per_location.png', 'life_map.png'}
    # the time rows of `both` are the time-only study's
    plan = study.plan_study(_params(2.0), ('corner',), seeds=2)
    time_rows = study.run_study(plan, workers=1)
    both_rows = [r for r in doc['rows'] if r['method'] == 'time' and r['placement'] == 'corner']
    assert [r['damage'] for r in time_rows] == [r['damage'] for r in both_rows]


@pytest.mark.slow
def test_spectral_study_with_a_duty_cycle(tmp_path, capsys):
    f = tmp_path / 'duty.yaml'
    f.write_text('- {road_class: C, speed_kmh: 40, share: 0.3}\n'
                 '- {road_class: D, speed_kmh: 60, share: 0.7}\n')
    rc = cli.main(['study', '--method', 'spectral', '--duration', '10', '--seeds', '3',
                   '--locations', 'corner', '--duty-cycle', str(f), '--out',
                   str(tmp_path / 'o'), '--json', '--workers', '1', '--no-progress'])
    assert rc == 0
    doc = json.loads(capsys.readouterr().out)
    assert len(doc['rows']) == 2 and {r['method'] for r in doc['rows']} == {'spectral'}
    d = doc['duty_cycle'][0]
    rates = {(r['road_class'], r['speed_kmh']): r['damage'] / r['duration_s']
             for r in doc['rows']}
    r = 0.3 * rates[('C', 40.0)] + 0.7 * rates[('D', 60.0)]
    assert d['method'] == 'spectral'
    assert d['life_hours'] == pytest.approx(1.0 / r / 3600.0, rel=1e-12)


@pytest.mark.subprocess
def test_pool_and_dask_serve_the_spectral_method():
    distributed = pytest.importorskip('distributed')
    p = _params(5.0)
    plan = study.plan_study(p, ('corner', 'center'), speeds_kmh=(40, 80), seeds=2,
                            method='both')
    local = study.run_study(plan, workers=1)
    pool = study.run_study(plan, workers=2)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        dask_rows = study.run_study(plan, dask_address=cluster.scheduler_address)
    assert pool == dask_rows
    assert sum(r['method'] == 'spectral' for r in pool) == 4
    # this process may hold a plate model built outside one_blas_thread by another test:
    # equal to rounding (fresh processes, as the pool's and Dask's, are identical)
    assert [(r['placement'], r['method'], r['seed']) for r in local] == \
        [(r['placement'], r['method'], r['seed']) for r in pool]
    for a, b in zip(local, pool):
        assert a['damage'] == pytest.approx(b['damage'], rel=1e-9)


def _lives(rows, method):
    return {r['placement']: r for r in rows if r['method'] == method}


@pytest.mark.slow
@pytest.mark.parametrize('material, duration', [('AISI1040', 300.0), ('WELD_FAT71', 120.0)])
def test_spectral_against_time_domain_on_the_thesis_scenario(material, duration):
    """Issue 16 acceptance, lean: 4 locations, same ranking; S_eq within 5 % (AISI 1040,
    k = 14.3; over one 300 s record the time domain's S_eq scatters by 2 to 5 % (one sigma),
    so on its fixed seed this is a regression guard); damage within 25 % for the slope-3
    welded detail (pure Basquin; 120 s: 2 to 3 % scatter in damage). The full measurement
    (5 seeds x 600 s: S_eq within 1.4 %, damage within 8 %) is in docs/study.md.
    """
    over = [] if material == 'AISI1040' else [
        'fatigue.material=WELD_FAT71', 'fatigue.mean_stress=none', 'fatigue.sn_extension=none']
    p = _params(duration, over)
    plan = study.plan_study(p, study.THESIS_LOCATIONS, seeds=1, method='both')
    table = study.aggregate(study.run_study(plan, workers=1), plan.tree['fatigue'])
    t, s = _lives(table, 'time'), _lives(table, 'spectral')

    def rank(rows):
        return sorted(rows, key=lambda k: rows[k]['life_hours'])
    if material == 'AISI1040':
        assert rank(t)[:2] == rank(s)[:2] == ['corner', 'front']   # cg ~ center: 5 % apart
        for loc in study.THESIS_LOCATIONS:
            ratio = s[loc]['equivalent_amplitude_mpa'] / t[loc]['equivalent_amplitude_mpa']
            assert abs(ratio - 1.0) <= 0.05, (loc, ratio)
    else:
        assert rank(t) == rank(s)
        for loc in study.THESIS_LOCATIONS:
            ratio = s[loc]['damage'] / t[loc]['damage']
            assert abs(math.log(ratio)) <= math.log(1.25), (loc, ratio)
