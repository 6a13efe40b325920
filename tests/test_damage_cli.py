"""`suspension-fatigue damage` on stress CSVs (MPa) against the rainflow package + formulas."""
import json
import math
import re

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
    assert main(['damage', str(p), '--json', '--cycles', '--block-size', '333']) == 0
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
    assert main(['damage', str(p), '--dt', '0.01', '--mean-stress', 'none', '--json',
                 '--cycles']) == 0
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
    assert results[0] == results[1] == results[2]             # bit for bit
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
    assert "line 3: column 's': expected a finite number" in capsys.readouterr().err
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


def test_cycles_only_on_request(tmp_path, capsys):
    p = write(tmp_path, {'s': ASTM})
    assert main(['damage', str(p), '--dt', '0.01', '--json']) == 0
    out = json.loads(capsys.readouterr().out)
    assert 'cycles' not in out
    for key in ('damage', 'life_repetitions', 'life_hours', 'dirlik_damage',
                'narrow_band_damage', 'samples', 'dt', 'duration_s', 'material',
                'static_failure', 'static_failure_reason', 'cycle_count', 'column'):
        assert key in out, key
    assert out['cycle_count'] == 7 and out['full_cycles'] == 1 and out['half_cycles'] == 6


def test_static_failure_beyond_ultimate_strength(tmp_path, capsys):
    """+-5000 MPa on AISI 1040 (S_u 931 MPa): static failure, with the reason and value."""
    x = 5000.0 * np.sin(np.linspace(0, 20 * np.pi, 2001))
    p = write(tmp_path, {'s': x})
    assert main(['damage', str(p), '--dt', '0.001', '--json']) == 0
    out = json.loads(capsys.readouterr().out)
    assert out['static_failure'] is True
    assert out['peak_stress_mpa'] == pytest.approx(5000.0, rel=1e-9)
    assert out['ultimate_strength_mpa'] == pytest.approx(931.0)
    assert 'peak |stress| 5000 MPa' in out['static_failure_reason']
    assert '>= ultimate strength 931 MPa' in out['static_failure_reason']
    assert out['life_repetitions'] == 0.0 and out['life_hours'] == 0.0
    assert out['yield_exceeded'] is None                 # AISI1040 bundled without S_y
    assert main(['damage', str(p), '--dt', '0.001']) == 0
    assert 'STATIC FAILURE: peak |stress| 5000 MPa at line' in capsys.readouterr().out
    # a tensile mean at S_u: the Goodman-corrected amplitude is infinite
    q = write(tmp_path, {'s': 931.0 + 1.0 * np.sin(np.linspace(0, 20 * np.pi, 2001))}, 'm.csv')
    assert main(['damage', str(q), '--dt', '0.001', '--json']) == 0
    out = json.loads(capsys.readouterr().out)
    assert out['static_failure'] is True and out['max_equivalent_amplitude_mpa'] is None
    assert "corrected amplitude (goodman) infinite: a cycle's mean reaches the ultimate " \
        'strength 931 MPa' in out['static_failure_reason']
    # below the limits: no static failure
    r = write(tmp_path, {'s': 300.0 * np.sin(np.linspace(0, 20 * np.pi, 2001))}, 'ok.csv')
    assert main(['damage', str(r), '--dt', '0.001', '--json']) == 0
    out = json.loads(capsys.readouterr().out)
    assert out['static_failure'] is False and out['static_failure_reason'] is None


def test_yield_reported_when_the_material_has_it(tmp_path, capsys):
    m = tmp_path / 'steel.yaml'
    m.write_text('name: S\nultimate_strength: 931.0e+6\nyield_strength: 600.0e+6\n'
                 'fatigue_strength_coefficient: 1240.0e+6\nfatigue_strength_exponent: -0.07\n')
    p = write(tmp_path, {'s': 700.0 * np.sin(np.linspace(0, 20 * np.pi, 2001))})
    assert main(['damage', str(p), '--dt', '0.001', '--json', '--material', str(m)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out['yield_exceeded'] is True and out['static_failure'] is False
    assert out['yield_strength_mpa'] == pytest.approx(600.0)


@pytest.mark.parametrize('residue', ['half', 'repeat'])
def test_block_size_bit_identical(tmp_path, capsys, residue):
    """Everything in the JSON (damage, lives, Dirlik, cycles) is the same bits for any
    --block-size (7, 1000, 65536), with dt from a time column.
    """
    rng = np.random.default_rng(7)
    x = np.cumsum(rng.standard_normal(20000)) * 3 + rng.standard_normal(20000) * 80
    p = write(tmp_path, {'time': np.arange(x.size) * 0.001, 'sigma': x})
    outs = []
    for bs in ('7', '1000', '65536'):
        assert main(['damage', str(p), '--json', '--cycles', '--residue', residue,
                     '--block-size', bs]) == 0
        outs.append(capsys.readouterr().out)
    assert outs[0] == outs[1] == outs[2]
    out = json.loads(outs[0])
    assert out['damage'] > 0 and out['dirlik_damage'] > 0
    if residue == 'half':
        assert out['damage'] == pytest.approx(ref_damage(x), rel=1e-12)


def test_exact_sum_is_fsum_for_any_split():
    from suspension_fatigue.commands.damage import ExactSum
    rng = np.random.default_rng(3)
    v = np.exp(rng.uniform(-700, 5, 20000)) * rng.choice([1.0, 1e-300, 1e300], 20000)
    v = v[np.isfinite(v)]
    ref = math.fsum(v.tolist())
    for parts in (1, 7, 1000, v.size):
        acc = ExactSum()
        for chunk in np.array_split(rng.permutation(v), parts):
            acc.add(chunk)
        assert acc.value() == ref
    acc = ExactSum()
    acc.add([5e-324, 5e-324, 1.0, -1.0])
    assert acc.value() == 1e-323
    acc.add([math.inf])
    assert acc.value() == math.inf


def test_dt_from_time_column_checked_with_line(tmp_path, capsys):
    t = np.arange(3000) * 0.001
    t[2000] += 0.0005
    p = write(tmp_path, {'t': t, 's': np.sin(t * 50)})
    assert main(['damage', str(p)]) == 2
    err = capsys.readouterr().err
    assert 'line 2002: time step' in err and 'not uniformly increasing' in err


def test_constant_stress_spectral_not_applicable(tmp_path, capsys):
    p = write(tmp_path, {'s': np.full(5000, 120.0)})
    assert main(['damage', str(p), '--dt', '0.001', '--json']) == 0
    out = json.loads(capsys.readouterr().out)
    assert out['damage'] == 0.0 and out['dirlik_damage'] == 0.0
    assert out['spectral_note'].startswith('not applicable: constant stress')
    assert out['static_failure'] is False


@pytest.mark.parametrize('bs', ['1', '2', '100'])
def test_trailing_blank_lines_allowed_blank_line_inside_refused(tmp_path, capsys, bs):
    p = tmp_path / 'trail.csv'
    p.write_text('t,s\n0,1\n0.001,2\n0.002,-1\n0.003,3\n\n  \n\n')
    assert main(['damage', str(p), '--json', '--block-size', bs]) == 0
    assert json.loads(capsys.readouterr().out)['samples'] == 4
    q = tmp_path / 'mid.csv'
    q.write_text('t,s\n0,1\n0.001,2\n\n\n0.002,-1\n')
    assert main(['damage', str(q), '--block-size', bs]) == 2
    assert 'mid.csv: line 4: blank line between data rows' in capsys.readouterr().err


# --------------------------------------------------------------------------------------------
# Parity with the fatigue node: S-N extension, knee, stress concentration, n_ref, margins
# --------------------------------------------------------------------------------------------

# AISI 1040 (thesis Table 5-1, fatigue_node/data/materials.yaml), written out here.
SU, SF, B = 931e6, 1240e6, -0.07                  # S_u, sigma'_f [Pa], b [-]


def knee_history(n=20000, seed=11):
    """Stress [MPa]: a small random background plus 200 large reversals whose local (x1.5)
    amplitudes (300 to 870 MPa) straddle the knee amplitude (382 MPa at 1e7 cycles), the
    peak kept below S_u.
    """
    rng = np.random.default_rng(seed)
    x = 10.0 + 20.0 * rng.standard_normal(n)
    amps = rng.uniform(200.0, 580.0, 200)
    for j, a in enumerate(amps):
        i = 40 + j * (n - 100) // amps.size
        x[i], x[i + 30] = 10.0 + a, 10.0 - a
    return x


def reference(x_mpa, kt, extension, knee_cycles, n_ref):
    """Damage, S_eq, S_max, knee amplitude [Pa] and margin from the `rainflow` package and
    docs/fatigue.md's formulas: Goodman with compressive means as 0 (the CLI default),
    Basquin sigma_a = sigma'_f (2N)^b, the knee sigma_e = sigma'_f (2 N_e)^b, below it no
    damage (endurance_limit) or N = N_e (S/sigma_e)^-(2k-1) (haibach).
    """
    k = -1.0 / B
    se = SF * (2.0 * knee_cycles) ** B

    def cycles_to_failure(s):
        if extension == 'endurance_limit' and s < se:
            return math.inf
        if extension == 'haibach' and s < se:
            return knee_cycles * (s / se) ** -(2.0 * k - 1.0)
        return 0.5 * (s / SF) ** (1.0 / B)

    local = [kt * v * 1e6 for v in x_mpa]
    sars, D = [], 0.0
    for r, m, c, _, _ in rainflow.extract_cycles(local):
        sar = (r / 2.0) / (1.0 - max(m, 0.0) / SU)
        sars.append(sar)
        D += c / cycles_to_failure(sar)
    # S_eq: n_ref / N(S_eq) = D, the curve inverted piecewise (docs: Margins and equivalent
    # stress), d* = D / n_ref
    d = D / n_ref
    if extension == 'haibach' and d < 1.0 / knee_cycles:
        seq = se * (d * knee_cycles) ** (1.0 / (2.0 * k - 1.0))
    else:
        seq = SF * (d / 2.0) ** (1.0 / k)
    smax = max(sars)
    return {'damage': D, 'equivalent_amplitude': seq, 'max_amplitude': smax,
            'knee_amplitude': se, 'margin': se / smax, 'sars': np.array(sars),
            'n_of': cycles_to_failure}


@pytest.mark.parametrize('extension', ['none', 'endurance_limit', 'haibach'])
def test_sn_options_and_margins_match_independent_reference(tmp_path, capsys, extension):
    """Acceptance (issue 14, item 2): damage, S_eq, S_max, knee amplitude and margin equal the
    rainflow package + the documented formulas to 1e-9, with K = 1.5 and n_ref 1e6 and 1e8,
    on a history whose cycles straddle the knee.
    """
    x = knee_history()
    p = write(tmp_path, {'t': np.arange(x.size) * 0.001, 'sigma': x})
    kt, knee_cycles = 1.5, 1e7
    for n_ref in (1e6, 1e8):
        assert main(['damage', str(p), '--json', '--sn-extension', extension,
                     '--knee-cycles', '1e7', '--stress-concentration', '1.5',
                     '--n-ref', repr(n_ref), '--block-size', '4096']) == 0
        out = json.loads(capsys.readouterr().out)
        ref = reference(x, kt, extension, knee_cycles, n_ref)
        sars = ref['sars']
        se = ref['knee_amplitude']
        assert (sars < se).sum() > 1000 and (sars > se).sum() > 50          # straddles
        assert out['static_failure'] is False
        assert out['sn_extension'] == extension and out['n_ref'] == n_ref
        assert out['stress_concentration'] == kt and out['knee_cycles'] == knee_cycles
        for key in ('damage', 'equivalent_amplitude', 'max_amplitude', 'knee_amplitude',
                    'margin'):
            want = ref[key] / (1e6 if key in ('equivalent_amplitude', 'max_amplitude',
                                              'knee_amplitude') else 1.0)
            err = abs(out[key] - want) / abs(want)
            assert err <= 1e-9, (key, n_ref, out[key], want)
        # S_eq applied n_ref times does the damage (round trip through the test's curve;
        # endurance_limit below the knee: on the Basquin line continued, as documented)
        n_of = ref['n_of'] if extension != 'endurance_limit' else \
            (lambda s: 0.5 * (s / SF) ** (1.0 / B))
        assert n_ref / n_of(out['equivalent_amplitude'] * 1e6) == \
            pytest.approx(ref['damage'], rel=1e-9)
        assert out['max_equivalent_amplitude_mpa'] == out['max_amplitude']
        assert out['margin'] < 1.0 and out['verdict'].startswith('finite life')
        if extension == 'haibach':      # both branches of the inversion are exercised
            below = ref['damage'] / n_ref < 1.0 / knee_cycles
            assert below == (n_ref == 1e8)


def test_sn_options_text_output_is_readable(tmp_path, capsys):
    x = knee_history(4000)
    p = write(tmp_path, {'sigma': x})
    assert main(['damage', str(p), '--dt', '0.001', '--sn-extension', 'haibach',
                 '--stress-concentration', '1.5', '--n-ref', '1e8']) == 0
    text = capsys.readouterr().out
    assert "knee 382.3 MPa at 1e+07 cycles, Haibach's slope 2k-1 below it" in text
    assert 'at n_ref 1e+08 cycles' in text and 'verdict: finite life' in text
    assert not re.search(r'\bNone\b|\binf\b|\bnan\b', text), text
    # below the endurance limit: no damage, in words
    q = write(tmp_path, {'sigma': 50.0 * np.sin(np.linspace(0, 40 * np.pi, 4001))}, 'low.csv')
    assert main(['damage', str(q), '--dt', '0.001', '--sn-extension', 'endurance_limit']) == 0
    text = capsys.readouterr().out
    assert 'life no damage (infinite)' in text and 'S_eq 0 MPa (no damage)' in text
    assert 'verdict: every cycle below the endurance limit 382 MPa' in text
    assert not re.search(r'\bNone\b|\binf\b|\bnan\b', text), text
    assert main(['damage', str(q), '--dt', '0.001', '--json',
                 '--sn-extension', 'endurance_limit']) == 0
    out = json.loads(capsys.readouterr().out)
    assert out['damage'] == 0.0 and out['equivalent_amplitude'] == 0.0
    assert out['margin'] == pytest.approx(382.2518407612755 / 50.0, rel=1e-6)
    # no cycle amplitude: margin infinite (JSON null), in words in the text
    r = write(tmp_path, {'sigma': [5.0] * 10}, 'const.csv')
    assert main(['damage', str(r), '--dt', '0.001']) == 0
    text = capsys.readouterr().out
    assert 'margin (knee / largest) infinite (no cycle amplitude)' in text
    assert not re.search(r'\bNone\b|\binf\b|\bnan\b', text), text


@pytest.mark.parametrize('option, value, expected', [
    ('--knee-cycles', '0.5', 'parameter --knee-cycles: expected a number >= 1 in cycles'),
    ('--knee-cycles', 'inf', 'parameter --knee-cycles: expected a number >= 1 in cycles'),
    ('--stress-concentration', '0.9', 'parameter --stress-concentration: expected a number '
     '>= 1 <= 20'),
    ('--stress-concentration', '21', 'parameter --stress-concentration: expected a number '
     '>= 1 <= 20'),
    ('--n-ref', '0', 'parameter --n-ref: expected a number > 0 <= 1e+30 in cycles'),
    ('--n-ref', 'nan', 'parameter --n-ref: expected a number > 0 <= 1e+30 in cycles'),
    ('--n-ref', 'many', "argument --n-ref: invalid float value: 'many'"),
    ('--sn-extension', 'knee', "argument --sn-extension: invalid choice: 'knee'"),
])
def test_sn_option_errors_one_line(tmp_path, capsys, option, value, expected):
    p = write(tmp_path, {'s': ASTM})
    try:
        code = main(['damage', str(p), '--dt', '1', option, value])
    except SystemExit as exc:           # argparse's own checks (type, choices)
        code = exc.code
    assert code == 2
    err = capsys.readouterr().err
    assert expected in err and err.count('\n') == 1, err


@pytest.mark.parametrize('extension', ['none', 'endurance_limit', 'haibach'])
def test_block_size_bit_identical_with_margins(tmp_path, capsys, extension):
    """Block sizes 1000 and 65536 give the same JSON, margins included (S_eq from the exact
    damage sum, the largest amplitude a running maximum), on 70000 rows (two 65536 blocks).
    """
    x = knee_history(70000, seed=5)
    p = write(tmp_path, {'t': np.arange(x.size) * 0.001, 'sigma': x})
    outs = []
    for bs in ('1000', '65536'):
        assert main(['damage', str(p), '--json', '--sn-extension', extension,
                     '--stress-concentration', '1.5', '--n-ref', '1e8',
                     '--block-size', bs]) == 0
        outs.append(capsys.readouterr().out)
    assert outs[0] == outs[1]
    out = json.loads(outs[0])
    for key in ('equivalent_amplitude', 'n_ref', 'max_amplitude', 'knee_amplitude', 'margin',
                'verdict'):
        assert out[key] is not None, key
