"""Studies: plans, body-motion reuse equals full re-simulation, pool = Dask, tables, plots,
Miner-consistent aggregation over seeds with intervals, duty cycles.
"""
from __future__ import annotations

import json
import math

import numpy as np
from scipy import stats

import pytest

from msg_tools.errors import InputFileError, ParameterError
from suspension_fatigue import cli, study
from suspension_fatigue.config import load_pipeline_params, params_from_tree
from suspension_fatigue.pipeline import OfflinePipeline, road_blocks


def _params(duration=1.0):
    return load_pipeline_params(None, duration=duration)


def test_reuse_of_body_motion_equals_full_pipeline_per_location():
    """The study's shortcut (one vehicle run, many locations) gives the full chain's damage."""
    p = _params(1.5)
    plan = study.plan_study(p, ('corner', 'cg'), seeds=1)
    rows = study.run_study(plan, workers=1)
    for row in rows:
        q = params_from_tree(p.raw, overrides=[f"mount_force.location={row['placement']}"],
                             duration=1.5)
        full = OfflinePipeline(q, 'road').run(road_blocks(q)).summary
        assert row['damage'] == pytest.approx(full['damage'], rel=1e-12)
        assert row['worst_probe'] == full['worst_probe']


def test_plan_expands_and_validates(tmp_path):
    p = _params()
    plan = study.plan_study(p, ('corner',), grid=(2, 3), speeds_kmh=(30, 60),
                            road_classes=('B', 'C'), seeds=2)
    assert len(plan.scenarios) == 8 and len(plan.placements) == 7
    assert plan.n_configurations == 56
    with pytest.raises(ParameterError, match='--locations'):
        study.plan_study(p, ('roof',))
    with pytest.raises(ParameterError, match='--seeds'):
        study.plan_study(p, seeds=0)
    with pytest.raises(ParameterError, match='road_class'):
        study.plan_study(p, road_classes=('Z',))
    f = tmp_path / 'm.yaml'
    f.write_text('- {name: soft, mount_stiffness: [3000, 3000, 8000]}\n'
                 '- {name: stiff, mount_stiffness: [20000, 20000, 50000]}\n')
    variants = study.load_mount_variants(f)
    assert [v.name for v in variants] == ['soft', 'stiff']
    f.write_text('- {name: a, mount_stiffness: [-1, 1, 1]}\n')
    with pytest.raises(ParameterError, match=r'mount_force\.mount_stiffness'):
        study.plan_study(p, mounts=study.load_mount_variants(f))
    f.write_text('nothing: here\n')
    with pytest.raises(InputFileError, match='list of mount variants'):
        study.load_mount_variants(f)


@pytest.mark.subprocess
def test_local_pool_and_dask_give_identical_tables():
    distributed = pytest.importorskip('distributed')
    p = _params(1.0)
    plan = study.plan_study(p, ('corner', 'center'), speeds_kmh=(40, 80), seeds=2)
    pool = study.run_study(plan, workers=2)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        dask_rows = study.run_study(plan, dask_address=cluster.scheduler_address)
    assert pool == dask_rows
    assert study.aggregate(pool, plan.tree['fatigue']) == \
        study.aggregate(dask_rows, plan.tree['fatigue'])


def test_study_cli_writes_tables_and_plots(tmp_path, capsys):
    out = tmp_path / 'st'
    rc = cli.main(['study', '--duration', '1', '--grid', '2,2', '--seeds', '2', '--out',
                   str(out), '--plot', '--json', '--workers', '1', '--no-progress'])
    assert rc == 0
    doc = json.loads(capsys.readouterr().out)
    assert {r['placement'] for r in doc['table']} >= {'corner', 'front', 'cg', 'center'}
    assert all(r['seeds'] == 2 for r in doc['table'])
    assert all(r['life_hours_min'] <= r['life_hours_mean'] <= r['life_hours_max']
               for r in doc['table'])
    assert doc['thesis_ordering'][0]['ranking_shortest_first']
    assert 'pearson_log10_life_vs_modal_displacement' in doc['modal_correlation']
    for name in ('study.csv', 'study.md', 'study.json', 'life_per_location.png',
                 'life_map.png'):
        assert (out / name).exists(), name
    assert (out / 'study.csv').read_text().splitlines()[0].startswith('road_class,')


def test_study_bad_option_is_one_line(capsys):
    assert cli.main(['study', '--grid', '3', '--no-progress']) == 2
    assert 'parameter --grid' in capsys.readouterr().err


def test_coupled_study_is_close_to_one_way_for_a_light_component():
    """Mass ratio 0.25 %: the coupled model's life is close to the one-way model's (the
    one-way vs coupled error is quantified in docs/mounts.md).
    """
    p = _params(1.5)
    one_way = study.run_study(study.plan_study(p, ('cg',)), workers=1)[0]
    coupled = study.run_study(study.plan_study(p, ('cg',), coupled=True), workers=1)[0]
    ratio = coupled['damage'] / one_way['damage']
    assert 0.5 < ratio < 2.0, ratio
    assert coupled['worst_probe'] == one_way['worst_probe']


SF, B, NE = 1240e6, -0.07, 1e7          # AISI 1040 (the default material), knee cycles


def _seed_rows(doc, r):
    return [s for s in doc['rows'] if (s['road_class'], s['speed_kmh'], s['mount'],
                                       s['placement']) ==
            (r['road_class'], r['speed_kmh'], r['mount'], r['placement'])]


def test_miner_aggregation_interval_and_duty_cycle(tmp_path, capsys):
    """3 seeds: life_hours = total time / total damage; the interval is the documented
    t-interval on the log damage rate and contains it; the duty cycle's combined life is
    1 / sum(share_i * damage_rate_i).
    """
    duty = tmp_path / 'duty.yaml'
    duty.write_text('- {road_class: C, speed_kmh: 40, share: 0.3}\n'
                    '- {road_class: D, speed_kmh: 60, share: 0.7}\n')
    rc = cli.main(['study', '--duration', '5', '--seeds', '3', '--locations', 'corner,cg',
                   '--duty-cycle', str(duty), '--out', str(tmp_path / 'o'), '--json',
                   '--workers', '1', '--no-progress'])
    assert rc == 0
    doc = json.loads(capsys.readouterr().out)
    assert len(doc['table']) == 4                # 2 scenarios x 2 placements
    t90 = stats.t.ppf(0.95, 2)
    rate = {}
    for r in doc['table']:
        seeds = _seed_rows(doc, r)
        assert len(seeds) == r['seeds'] == 3
        D = np.array([s['damage'] for s in seeds])
        T = np.array([s['duration_s'] for s in seeds])
        assert np.allclose(T, 5.0, rtol=1e-12)
        assert r['life_hours'] == pytest.approx(T.sum() / D.sum() / 3600.0, rel=1e-12)
        lo, hi = r['life_hours_ci']
        assert lo <= r['life_hours'] <= hi
        half = t90 * np.std(np.log(D / T), ddof=1) / math.sqrt(3)
        assert lo == pytest.approx(T.sum() / D.sum() / 3600.0 / math.exp(half), rel=1e-12)
        assert hi == pytest.approx(T.sum() / D.sum() / 3600.0 * math.exp(half), rel=1e-12)
        # S_eq of the aggregated rate at n_ref cycles per mean record (Basquin: 'none')
        d_ref = D.sum() / T.sum() * T.mean() / 1e6
        assert r['equivalent_amplitude_mpa'] == pytest.approx(
            SF * (d_ref / 2) ** (-B) / 1e6, rel=1e-12)
        assert r['margin'] == pytest.approx(
            SF * (2 * NE) ** B / max(s['max_amplitude_mpa'] * 1e6 for s in seeds), rel=1e-12)
        assert isinstance(r['verdict'], str) and r['verdict']
        assert set(r['validity']['sn_extrapolation']) == {'value', 'threshold', 'ok',
                                                          'advice'}
        if all('tyre_pull_fraction' in s for s in seeds):
            assert set(r['tyre_pull_fraction']) == set(seeds[0]['tyre_pull_fraction'])
        rate[(r['road_class'], r['speed_kmh'], r['placement'])] = D.sum() / T.sum()
    shares = {('C', 40.0): 0.3, ('D', 60.0): 0.7}
    assert {d['placement'] for d in doc['duty_cycle']} == {'corner', 'cg'}
    for d in doc['duty_cycle']:
        r = sum(sh * rate[(c, v, d['placement'])] for (c, v), sh in shares.items())
        assert d['life_hours'] == pytest.approx(1.0 / r / 3600.0, rel=1e-12)
        assert d['life_km'] == pytest.approx(1.0 / r / 3600.0 * (0.3 * 40 + 0.7 * 60),
                                             rel=1e-12)
        assert d['equivalent_amplitude_mpa'] == pytest.approx(
            SF * (r * 5.0 / 1e6 / 2) ** (-B) / 1e6, rel=1e-12)
        assert [s['share'] for s in d['scenarios']] == [0.3, 0.7]
    md = (tmp_path / 'o' / 'study.md').read_text()
    assert 'Duty cycle' in md and 'None' not in md


def test_one_seed_text_says_no_interval(tmp_path, capsys):
    rc = cli.main(['study', '--duration', '2', '--locations', 'cg', '--out',
                   str(tmp_path / 'o'), '--workers', '1', '--no-progress'])
    assert rc == 0
    out = capsys.readouterr().out
    assert 'n/a (one seed)' in out and 'None' not in out
    doc = json.loads((tmp_path / 'o' / 'study.json').read_text())
    assert doc['table'][0]['life_hours_ci'] is None
    assert doc['table'][0]['ci_note']


@pytest.mark.parametrize('text, match', [
    ('- {road_class: C, speed_kmh: 40, share: 0.3}\n'
     '- {road_class: D, speed_kmh: 60, share: 0.6}\n', 'share: the shares sum to'),
    ('- {road_class: Q, speed_kmh: 40, share: 1}\n', 'entry 0: road_class'),
    ('- {road_class: C, speed_kmh: -4, share: 1}\n', 'entry 0: speed_kmh'),
    ('- {road_class: C, speed_kmh: 40, share: 1.5}\n', 'entry 0: share'),
    ('- {road_class: C, speed_kmh: 40}\n', 'entry 0: share'),
    ('- {road_class: C, speed_kmh: 40, share: 1, tilt: 2}\n', "unknown field 'tilt'"),
    ('- {road_class: C, speed_kmh: 40, share: 0.5}\n'
     '- {road_class: C, speed_kmh: 40, share: 0.5}\n', 'appears twice'),
    ('duty: 1\n', 'non-empty list'),
])
def test_duty_cycle_file_errors_are_one_line(tmp_path, capsys, text, match):
    f = tmp_path / 'duty.yaml'
    f.write_text(text)
    with pytest.raises(InputFileError, match=match):
        study.load_duty_cycle(f)
    assert cli.main(['study', '--duration', '1', '--duty-cycle', str(f), '--out',
                     str(tmp_path / 'o'), '--no-progress']) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and 'Traceback' not in err


def test_duty_cycle_shares_sum_within_tolerance(tmp_path):
    f = tmp_path / 'duty.yaml'
    f.write_text('- {road_class: C, speed_kmh: 40, share: 0.1}\n'
                 '- {road_class: C, speed_kmh: 50, share: 0.2}\n'
                 '- {road_class: d, speed_kmh: 60, share: 0.7}\n')
    duty = study.load_duty_cycle(f)
    assert [e.road_class for e in duty] == ['C', 'C', 'D']
    plan = study.plan_study(_params(), ('cg',), duty_cycle=duty, seeds=2)
    assert [(s.road_class, s.speed_kmh) for s in plan.scenarios][::2] == \
        [('C', 40.0), ('C', 50.0), ('D', 60.0)]
