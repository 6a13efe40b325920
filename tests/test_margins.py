"""Margins, damage-equivalent amplitude, verdicts: against the rainflow package and the
documented formulas (docs/fatigue.md, "Margins and equivalent stress") written out here.
"""
import json
import math

import numpy as np
import pytest
import rainflow

from fatigue_node import margins
from fatigue_node.materials import load_material
from fatigue_node.pipeline import FatigueStage
from fatigue_node.rainflow import extract_cycles
from fatigue_node.sn import SNCurve
from fatigue_node.stress import StressModel
from msg_tools.blocks import Block
from msg_tools.errors import ParameterError

# AISI 1040 (fatigue_node/data/materials.yaml): S_u, sigma'_f, b
SU, SF, B = 931e6, 1240e6, -0.07
K = -1.0 / B
NE = 1e7
SE = SF * (2 * NE) ** B          # knee amplitude, about 382 MPa
DT = 0.001


def history(n=4000, seed=3, scale=1.0):
    """Cycles straddling the knee: amplitudes ~ 250..520 MPa, a tensile mean."""
    rng = np.random.default_rng(seed)
    return scale * (rng.uniform(-1.0, 1.0, n) * 450e6 + 60e6)


def ref_N(sar, ext):
    """Cycles to failure of the documented curve (sn.py), written out."""
    if sar == 0.0:
        return math.inf
    n_basquin = 0.5 * (sar / SF) ** (-K)
    if ext == 'none' or sar >= SE:
        return n_basquin
    if ext == 'endurance_limit':
        return math.inf
    return NE * (sar / SE) ** (-(2 * K - 1))


def ref_margins(x, ext, n_ref):
    D, smax = 0.0, 0.0
    for rng_, mean, count, _, _ in rainflow.extract_cycles(list(x)):
        sar = (rng_ / 2) / (1 - max(mean, 0.0) / SU)          # Goodman, no compressive credit
        smax = max(smax, sar)
        D += count / ref_N(sar, ext)
    d = D / n_ref
    if D == 0.0:
        seq = 0.0
    elif ext == 'haibach' and d < 1 / NE:
        seq = SE * (d * NE) ** (1 / (2 * K - 1))
    else:
        seq = SF * (d / 2) ** (1 / K)
    return {'damage': D, 'equivalent_amplitude': seq, 'max_amplitude': smax,
            'knee_amplitude': SE, 'margin': SE / smax if smax else math.inf}


def curve(ext):
    return SNCurve(load_material('AISI1040'), 'goodman', ext, NE)


@pytest.mark.parametrize('ext', ['none', 'endurance_limit', 'haibach'])
@pytest.mark.parametrize('kt', [1.0, 1.3])
@pytest.mark.parametrize('n_ref', [1e6, 1e9])
def test_cycle_margins_equal_independent_computation(ext, kt, n_ref):
    x = history(scale=kt)
    ref = ref_margins(x, ext, n_ref)
    # the cycles straddle the knee
    amps = [r / 2 for r, _, _, _, _ in rainflow.extract_cycles(list(x))]
    assert min(amps) < SE < max(amps)
    got = margins.cycle_margins(extract_cycles(x), curve(ext), n_ref, duration_s=len(x) * DT)
    for key in ('damage', 'equivalent_amplitude', 'max_amplitude', 'knee_amplitude', 'margin'):
        assert got[key] == pytest.approx(ref[key], rel=1e-9, abs=0), key
    assert got['n_ref'] == n_ref
    assert got['verdict'].startswith('finite life')
    # the definition itself: n_ref / N(S_eq) = D (no jump of the curve at this damage here)
    sn = curve(ext)
    if ext != 'endurance_limit' or ref['damage'] / n_ref >= 1 / NE:
        assert n_ref * float(sn.inverse_life(got['equivalent_amplitude'])) == \
            pytest.approx(ref['damage'], rel=1e-9)


@pytest.mark.parametrize('ext', ['none', 'endurance_limit', 'haibach'])
def test_all_cycles_below_knee_verdicts(ext):
    x = history(scale=0.4)                                  # every amplitude below the knee
    ref = ref_margins(x, ext, 1e6)
    assert ref['margin'] > 1
    got = margins.cycle_margins(extract_cycles(x), curve(ext), 1e6, duration_s=len(x) * DT)
    for key in ('damage', 'equivalent_amplitude', 'max_amplitude', 'margin'):
        assert got[key] == pytest.approx(ref[key], rel=1e-9, abs=0), key
    if ext == 'endurance_limit':
        assert got['damage'] == 0.0 and got['equivalent_amplitude'] == 0.0
        assert got['verdict'].startswith('every cycle below the endurance limit')
        assert not got['sn_extrapolated']
    elif ext == 'none':
        decades = K * math.log10(SE / ref['max_amplitude'])
        assert got['verdict'].startswith(f'extrapolated {decades:.1f} decades below the knee')
        assert got['sn_extrapolated']
    else:
        assert got['verdict'].startswith('finite life') and got['sn_extrapolated']


def test_equivalent_amplitude_edges():
    sn = curve('endurance_limit')
    assert margins.equivalent_amplitude_of_damage(sn, 0.0) == 0.0
    assert margins.equivalent_amplitude_of_damage(sn, math.inf) == math.inf
    # below the jump of the endurance limit: the Basquin line continued (documented)
    d = 0.01
    assert margins.equivalent_amplitude_of_damage(sn, d, 1e6) == \
        pytest.approx(SF * (d / 1e6 / 2) ** (1 / K), rel=1e-12)
    with pytest.raises(ParameterError, match='n_ref'):
        margins.equivalent_amplitude_of_damage(sn, 1.0, 0.0)
    assert margins.margin_of(SE, 0.0) == math.inf
    assert margins.margin_of(SE, math.inf) == 0.0
    assert 'static failure' in margins.verdict(sn, math.inf, math.inf, 0.0)
    text = margins.verdict(curve('none'), 1e-3, 500e6, 12.0, (8.0, 20.0))
    assert text.startswith('finite life 12 h (90 % interval 8 to 20 h)')
    assert 'None' not in margins.verdict(curve('none'), 1e-3, 500e6, 12.0, (None, None))


def stage_for(ext, n_ref=1e6):
    # one probe whose signed von Mises stress is the first force channel (1 Pa/N)
    H = np.zeros((1, 3, 3))
    H[0, 0, 0] = 1.0
    sm = StressModel.from_matrix(H, ('p',), ('fx_a', 'fy_a', 'fz_a'))
    return FatigueStage({'sn_extension': ext, 'n_ref': n_ref, 'spectral_nperseg': 0}, sm)


def feed(stage, x, cuts):
    F = np.zeros((len(x), 3))
    F[:, 0] = x
    edges = [0] + sorted(cuts) + [len(x)]
    for a, b in zip(edges[:-1], edges[1:]):
        stage.process(Block.from_columns(np.arange(a, b) * DT, F[a:b],
                                         ('t', 'fx_a', 'fy_a', 'fz_a')))
        state = json.loads(json.dumps(stage.get_state()))
        stage.set_state(state)


@pytest.mark.parametrize('ext', ['none', 'endurance_limit', 'haibach'])
def test_fatigue_stage_summary_margins_any_split(ext):
    x = history(n=3000, seed=5)
    ref = ref_margins(x, ext, 1e6)
    rng = np.random.default_rng(2)
    results = []
    for cuts in ([], sorted(set(rng.integers(1, len(x), 40).tolist()))):
        stage = stage_for(ext)
        feed(stage, x, cuts)
        before = stage.summary()            # not finished: residue as half cycles
        s = stage.finish('half')
        assert before['max_amplitude_mpa'] == s['max_amplitude_mpa']
        p = s['probes']['p']
        assert p['damage'] == pytest.approx(ref['damage'], rel=1e-9)
        assert p['equivalent_amplitude_mpa'] == pytest.approx(ref['equivalent_amplitude'] / 1e6,
                                                              rel=1e-9)
        assert p['max_amplitude_mpa'] == pytest.approx(ref['max_amplitude'] / 1e6, rel=1e-12)
        assert p['knee_amplitude_mpa'] == pytest.approx(SE / 1e6, rel=1e-12)
        assert p['margin'] == pytest.approx(ref['margin'], rel=1e-12)
        assert p['n_ref'] == 1e6
        for key in ('equivalent_amplitude_mpa', 'max_amplitude_mpa', 'knee_amplitude_mpa',
                    'margin', 'verdict', 'sn_extrapolated', 'n_ref'):
            assert s[key] == p[key]
        flag = s['validity']['sn_extrapolation']
        assert set(flag) == {'value', 'threshold', 'ok', 'advice'} and flag['ok']
        results.append((p['max_amplitude_mpa'], p['margin'], p['verdict']))
    assert results[0] == results[1]          # the maximum: the same for any split


def test_fatigue_stage_flags_extrapolation():
    stage = stage_for('none')
    feed(stage, history(n=2000, scale=0.3), [700])
    s = stage.finish()
    flag = s['validity']['sn_extrapolation']
    assert not flag['ok'] and flag['value'] > 1 and flag['threshold'] == 1.0
    assert 'sn_extension' in flag['advice']
    assert s['sn_extrapolated'] and 'decades below the knee' in s['verdict']


def test_fatigue_node_diagnostics_carry_margins_and_warn(ros_context):
    """/diagnostics: the component's margins and the S-N extrapolation flag (~20 MPa cycles,
    Basquin 'none': every cycle far below the knee, so the node WARNs and says what to do).
    """
    from diagnostic_msgs.msg import DiagnosticStatus

    from conftest import spin_until
    from fatigue_node.nodes.fatigue import FatigueNode
    from test_fatigue_node import Harness, make_blocks, model

    sm = model()
    blocks = make_blocks(3)
    h = Harness(ros_context, FatigueNode(context=ros_context, stress_model=sm))
    for b in blocks:
        h.send(b)
    ref = FatigueStage({}, sm)
    for b in blocks:
        ref.process(b)
    expected = ref.current_margins()

    def margins_published():
        for d in h.diags:
            for s in d.status:
                kv = {v.key: v.value for v in s.values}
                if s.name == 'fatigue' and kv.get('blocks') == '3':
                    return s, kv
        return None
    spin_until(h.ex, lambda: margins_published() is not None, 5.0)
    status, kv = margins_published()
    h.close()
    for key in ('equivalent_amplitude_mpa', 'max_amplitude_mpa', 'knee_amplitude_mpa',
                'margin', 'n_ref'):
        assert float(kv[key]) == pytest.approx(expected[key], rel=1e-12), key
    assert kv['verdict'] == expected['verdict'] and 'decades below the knee' in kv['verdict']
    assert kv['sn_extrapolated'] == 'True'
    assert kv['validity_sn_extrapolation'].startswith('WARN: ')
    assert status.level == DiagnosticStatus.WARN and 'S-N extrapolation' in status.message
