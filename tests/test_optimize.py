"""optimize: --vary/--constraint validation, the optimiser against brute force, the command's
JSON, and (slow) the thesis scenario on the spectral path confirmed in the time domain.
"""
from __future__ import annotations

import json
import math

import numpy as np

import pytest

from msg_tools.errors import ParameterError
from suspension_fatigue import cli, optimize as opt, study
from suspension_fatigue.config import load_pipeline_params


def _params(duration=1.0, overrides=()):
    return load_pipeline_params(None, overrides, duration=duration)


@pytest.mark.parametrize('text, match', [
    ('mount_force.nope=1:2', r'--vary.*a parameter of mount_force'),
    ('car.mass=1:2', r'--vary.*a node among'),
    ('mount_force.mount_stiffness=1:2', r'mount_stiffness.*an element \[i\]'),
    ('mount_force.mount_stiffness[3]=1:2', r'an index 0 <= i < 3, got 3'),
    ('mount_force.component_mass[0]=1:2', r'no index \(a scalar parameter\)'),
    ('mount_force.mount_stiffness[2]=3:2', r'LO < HI'),
    ('mount_force.mount_stiffness[2]=2:2', r'LO < HI'),
    ('mount_force.mount_stiffness[2]=-3:2', r'mount_stiffness\[2\].*>= 0'),
    ('mount_force.location=1:2', r'a number parameter'),
    ('mount_force.location_xyz[0]=-1:1', r'location custom'),
    ('mount_force.mount_stiffness[2]=a:2', r'LO as a number'),
    ('mount_stiffness=1:2', r'node.param=LO:HI'),
])
def test_vary_errors_name_the_problem(text, match):
    tree = _params().as_tree()
    with pytest.raises(ParameterError, match=match):
        opt.parse_vary(text, tree)


def test_vary_and_constraint_parse():
    tree = _params().as_tree()
    v = opt.parse_vary('mount_force.mount_stiffness[2]=5000:60000', tree)
    assert (v.node, v.param, v.index, v.lo, v.hi) == ('mount_force', 'mount_stiffness', 2,
                                                      5000.0, 60000.0)
    assert v.name == 'mount_force.mount_stiffness[2]'
    s = opt.parse_vary('vehicle_sim.body_mass=900:1400', tree)
    assert s.index is None and s.value(0.5) == pytest.approx(1150.0)
    t = opt.apply_values(tree, [v, s], [8000.0, 1000.0])
    assert t['mount_force']['mount_stiffness'] == [7000.0, 7000.0, 8000.0]
    assert tree['mount_force']['mount_stiffness'] == [7000.0, 7000.0, 17500.0]   # untouched
    assert t['vehicle_sim']['body_mass'] == 1000.0
    c = opt.parse_constraint('mount_deflection_3sigma_m<=0.002')
    assert (c.name, c.limit) == ('mount_deflection_3sigma_m', 0.002)
    for bad, match in [('foo<=1', 'a name among'), ('mount_deflection_3sigma_m<1', 'NAME<=V'),
                       ('mount_deflection_3sigma_m<=-1', 'a limit > 0'),
                       ('mount_deflection_3sigma_m<=x', 'as a number')]:
        with pytest.raises(ParameterError, match=match):
            opt.parse_constraint(bad)
    with pytest.raises(ParameterError, match='each parameter once'):
        opt.check_variables([v, v])


def test_cli_bad_vary_is_one_line(capsys):
    assert cli.main(['optimize', '--vary', 'mount_force.mount_stiffness[7]=1:2',
                     '--no-progress']) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and 'Traceback' not in err
    assert 'mount_force.mount_stiffness' in err and '0 <= i < 3' in err


def _bowl(u):
    """An analytic objective with its minimum at (0.3, 0.7) and a constraint u0 >= 0.45."""
    return float((u[0] - 0.3) ** 2 + 2.0 * (u[1] - 0.7) ** 2 + 0.3 * u[0] * u[1])


def test_box_optimize_matches_brute_force_with_an_active_constraint():
    def g(u):
        return np.array([0.45 - u[0]])
    res = opt.box_optimize(_bowl, g, 2, 1, seed=3, popsize=10, maxiter=40)
    grid = opt.grid_search(_bowl, g, 2, 1, points=41)
    assert res['feasible']
    assert np.all(np.abs(np.array(res['u']) - np.array(grid['u'])) <= grid['step'])
    assert res['f'] <= grid['f'] + 1e-9
    assert res['u'][0] == pytest.approx(0.45, abs=1e-4)          # on the constraint
    again = opt.box_optimize(_bowl, g, 2, 1, seed=3, popsize=10, maxiter=40)
    assert again['u'] == res['u']                                 # fixed seed


def _fake_spectral(tree, scenario, coupled):
    """A stand-in spectral evaluator: damage rate a bowl in log mount stiffness and damping
    (z), the mount deflection falling with the stiffness.
    """
    def evaluate(placement, mount):
        mp = dict(tree['mount_force'])
        mp.update({k: list(v) if isinstance(v, tuple) else v for k, v in mount.overrides})
        k, c = mp['mount_stiffness'][2], mp['mount_damping'][2]
        rate = 1e-9 * (1.0 + math.log10(k / 9000.0) ** 2 + math.log10(c / 40.0) ** 2)
        T = float(tree['road_profile']['duration'])
        return {'damage': rate * T, 'duration_s': T, 'life_hours': 1 / rate / 3600,
                'max_amplitude_mpa': 1.0, 'equivalent_amplitude_mpa': 1.0,
                'worst_probe': 'p0', 'mount_deflection_3sigma_m': 1e-3 * (17500.0 / k) ** 0.5,
                'component_rms_acceleration_m_s2': 1.0, 'suspension_travel_3sigma_m': 0.01}
    return evaluate


@pytest.mark.slow
def test_optimize_json_with_a_stand_in_evaluator(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(study.EVALUATORS, 'spectral_dirlik', _fake_spectral)
    out = tmp_path / 'plots'
    rc = cli.main(['optimize', '--duration', '1', '--vary',
                   'mount_force.mount_stiffness[2]=5000:40000', '--vary',
                   'mount_force.mount_damping[2]=5:200', '--constraint',
                   'mount_deflection_3sigma_m<=0.0012', '--no-time', '--json',
                   '--no-progress', '--plot', str(out), '--maxiter', '20', '--popsize', '6'])
    assert rc == 0
    doc = json.loads(capsys.readouterr().out)
    assert set(doc) >= {'baseline', 'best', 'constraints', 'evaluations'}
    best = doc['best']['params']
    # the deflection limit (less the 2 % margin) binds; the damping's optimum is free (40)
    k_limit = 17500 / (1.2 * 0.98) ** 2
    assert best['mount_force.mount_stiffness[2]'] == pytest.approx(k_limit, rel=1e-3)
    assert best['mount_force.mount_damping[2]'] == pytest.approx(40.0, rel=1e-2)
    c = doc['constraints']['mount_deflection_3sigma_m']
    assert c['holds_spectral'] and c['best_spectral'] <= 0.0012 * 0.98 * (1 + 1e-9)
    assert doc['evaluations'] > 30 and len(doc['convergence']) >= doc['evaluations']
    assert doc['best']['spectral']['life_hours'] > doc['baseline']['spectral']['life_hours']
    assert sorted(p.name for p in out.iterdir()) == ['convergence.png', 'objective_sweeps.png']


@pytest.mark.slow
def test_thesis_mounts_optimum_matches_brute_force_and_the_time_domain_confirms():
    """Issue 16 acceptance, lean: mount stiffness and damping (z) on the thesis scenario with
    a 3-sigma deflection limit; the spectral optimum is within one grid step of the best
    point of a brute-force spectral grid over the same bounds, and the time domain (same
    roads and seeds) gives the optimum a longer life than the baseline, the limit holding.
    The full measurement (600 s records, 5 seeds, a 21 x 21 grid) is in docs/study.md.
    """
    p = _params(60.0)
    tree = p.as_tree()
    variables = [opt.parse_vary('mount_force.mount_stiffness[2]=2000:20000', tree),
                 opt.parse_vary('mount_force.mount_damping[2]=5:300', tree)]
    limit = 0.0025
    problem = opt.Problem(p, variables, 'life',
                          [opt.parse_constraint(f'mount_deflection_3sigma_m<={limit}')])
    doc = opt.run_optimize(problem, seed=1, popsize=5, maxiter=8, time_seeds=2)
    grid = opt.grid_search(problem.f, problem.g, 2, 1, points=7)
    best = list(doc['best']['params'].values())
    for v, b, g in zip(variables, best, problem.values_of(grid['u'])):
        assert abs(b - g) <= (v.hi - v.lo) * grid['step'] * (1 + 1e-9), (v.name, b, g)
    assert doc['best']['spectral']['life_hours'] >= \
        problem.spectral(problem.values_of(grid['u']))['life_hours']
    c = doc['constraints']['mount_deflection_3sigma_m']
    assert c['holds_spectral'] and c['holds_time'], c
    assert doc['best']['time']['life_hours'] > doc['baseline']['time']['life_hours']
    assert doc['evaluations'] > 20
