"""`suspension-fatigue damage` on stress CSVs (MPa) against the rainflow package + formulas."""
import json
import math

import numpy as np
import pytest
import rainflow

from suspension_fatigue.cli import main

ASTM = [-2.0, 1.0, -3.0, 5.0, -1.0, 3.0, -4.0, 4.0, -2.0]


def write(tmp_path, cols, name='s.csv'):
    p = tmp_path / name
    keys = list(cols)
    n = len(cols[keys[0]])
    lines = [','.join(keys)] + [','.join(repr(float(cols[k][i])) for k in keys)
                                for i in range(n)]
    p.write_text('\n'.join(lines) + '\n')
    return p


def ref_damage(x_mpa):
    d = 0.0
    for r, m, c, _, _ in rainflow.extract_cycles(list(np.asarray(x_mpa) * 1e6)):
        sar = (r / 2) / (1 - max(m, 0) / 931e6)
        d += c * 2 * (sar / 1240e6) ** (1 / 0.07)
    return d


def test_json_output_matches_reference(tmp_path, capsys):
    x = np.random.default_rng(0).standard_normal(5000) * 120 + 40
    t = np.arange(x.size) * 0.002
    p = write(tmp_path, {'t': t, 'sigma': x})
    assert main(['damage', str(p), '--json', '--block-size', '333']) == 0
    out = json.loads(capsys.readouterr().out)
    D = ref_damage(x)
    assert out['damage'] == pytest.approx(D, rel=1e-12)
    assert out['life_repetitions'] == pytest.approx(1 / D, rel=1e-12)
    assert out['life_hours'] == pytest.approx(x.size * 0.002 / 3600 / D, rel=1e-12)
    assert out['dt'] == pytest.approx(0.002)
    ref = sorted((r / 1e6, m / 1e6, c) for r, m, c, _, _ in
                 rainflow.extract_cycles(list(x * 1e6)))
    got = sorted(tuple(c) for c in out['cycles'])
    assert len(got) == len(ref)
    np.testing.assert_allclose(np.array(got), np.array(ref), rtol=1e-12, atol=1e-9)
    assert out['dirlik_damage'] > 0


def test_astm_example_cycles(tmp_path, capsys):
    p = write(tmp_path, {'s': ASTM})
    assert main(['damage', str(p), '--dt', '0.01', '--mean-stress', 'none', '--json']) == 0
    out = json.loads(capsys.readouterr().out)
    counts = {}
    for r, _, c in out['cycles']:
        counts[r] = counts.get(r, 0) + c
    assert counts == {3.0: 0.5, 4.0: 1.5, 6.0: 0.5, 8.0: 1.0, 9.0: 0.5}


def test_repeat_residue_and_block_size_invariance(tmp_path, capsys):
    x = np.random.default_rng(1).standard_normal(800) * 100
    p = write(tmp_path, {'a': x, 'b': -x})
    results = []
    for bs in ('1', '57', '100000'):
        assert main(['damage', str(p), '--column', 'a', '--dt', '0.001', '--residue',
                     'repeat', '--block-size', bs, '--json']) == 0
        results.append(json.loads(capsys.readouterr().out)['damage'])
    assert results[0] == pytest.approx(results[1], rel=1e-12) == pytest.approx(results[2])
    per_rep = ref_damage(np.tile(x, 3)) - ref_damage(np.tile(x, 2))
    assert results[0] == pytest.approx(per_rep, rel=1e-9)


def test_errors(tmp_path, capsys):
    p = write(tmp_path, {'t': [0, 1, 2], 'a': [1, 2, 3], 'b': [1, 2, 3]})
    assert main(['damage', str(p), '--column', 'zz', '--json']) == 2
    assert "--column: expected one of the CSV columns t, a, b, got 'zz'" in \
        capsys.readouterr().err
    assert main(['damage', str(p), '--json']) == 2
    assert 'the stress column to use' in capsys.readouterr().err
    q = tmp_path / 'nan.csv'
    q.write_text('s\n1\nnan\n2\n')
    assert main(['damage', str(q), '--dt', '0.1']) == 2
    assert "row 3, column 's': expected a finite number" in capsys.readouterr().err
    assert main(['damage', str(r := write(tmp_path, {'s': ASTM}, 'nodt.csv'))]) == 2
    assert '--dt: expected a time step' in capsys.readouterr().err
    assert main(['damage', str(tmp_path / 'none.csv'), '--dt', '1']) == 2
    assert 'no such CSV file' in capsys.readouterr().err
    m = tmp_path / 'mat.yaml'
    m.write_text('ultimate_strength: 1.0e+9\nfatigue_strength_exponent: -0.1\n')
    r = write(tmp_path, {'s': ASTM}, 'r.csv')
    assert main(['damage', str(r), '--dt', '1', '--material', str(m)]) == 2
    assert 'missing constant fatigue_strength_coefficient' in capsys.readouterr().err


def test_zero_damage_gives_null_life(tmp_path, capsys):
    p = write(tmp_path, {'s': [5.0, 5.0, 5.0, 5.0]})
    assert main(['damage', str(p), '--dt', '1', '--json']) == 0
    out = json.loads(capsys.readouterr().out)
    assert out['damage'] == 0.0 and out['life_repetitions'] is None
    assert not math.isnan(out['duration_s'])
