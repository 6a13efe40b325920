"""Studies: plans, body-motion reuse equals full re-simulation, pool = Dask, tables, plots."""
from __future__ import annotations

import json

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


def test_local_pool_and_dask_give_identical_tables():
    distributed = pytest.importorskip('distributed')
    p = _params(1.0)
    plan = study.plan_study(p, ('corner', 'center'), speeds_kmh=(40, 80), seeds=2)
    pool = study.run_study(plan, workers=2)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        dask_rows = study.run_study(plan, dask_address=cluster.scheduler_address)
    assert pool == dask_rows
    assert study.aggregate(pool) == study.aggregate(dask_rows)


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
    one-way vs coupled error is quantified in docs/mounts.md)."""
    p = _params(1.5)
    one_way = study.run_study(study.plan_study(p, ('cg',)), workers=1)[0]
    coupled = study.run_study(study.plan_study(p, ('cg',), coupled=True), workers=1)[0]
    ratio = coupled['damage'] / one_way['damage']
    assert 0.5 < ratio < 2.0, ratio
    assert coupled['worst_probe'] == one_way['worst_probe']
