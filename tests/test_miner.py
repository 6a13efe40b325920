"""Streaming Miner damage against the `rainflow` package plus the S-N formulas (independent)."""
import json
import math

import numpy as np
import pytest
import rainflow

from fatigue_node.materials import load_material
from fatigue_node.miner import MinerDamage, life_from_damage
from fatigue_node.sn import SNCurve
from msg_tools.errors import BlockError

SU, SF, B = 931e6, 1240e6, -0.07


def ref_damage(x, method='goodman'):
    """Reference: rainflow package cycles + Goodman + Basquin written out here."""
    d = 0.0
    for rng, mean, count, _, _ in rainflow.extract_cycles(list(x)):
        sa = rng / 2
        sm = max(mean, 0.0)
        sar = sa / (1 - sm / SU) if method == 'goodman' else sa
        N = 0.5 * (sar / SF) ** (1 / B) if sar > 0 else math.inf
        d += count / N
    return d


def stress(n, P, seed):
    rng = np.random.default_rng(seed)
    return rng.standard_normal((n, P)) * 150e6 + np.array([0.0, 80e6, -50e6])[:P]


def run(x, sn, cuts, roundtrip=False):
    m = MinerDamage([f'p{i}' for i in range(x.shape[1])], sn, 10e6)
    edges = [0] + sorted(cuts) + [len(x)]
    for a, b in zip(edges[:-1], edges[1:]):
        m.process(x[a:b])
        if roundtrip:
            state = json.loads(json.dumps(m.get_state()))
            m = MinerDamage(m.probe_names, sn, 10e6)
            m.set_state(state)
    return m


@pytest.mark.parametrize('method', ['goodman', 'none'])
def test_damage_equals_reference_any_split(method):
    x = stress(8000, 3, 1)
    sn = SNCurve(load_material(), method)
    rng = np.random.default_rng(2)
    cuts = sorted(set(rng.integers(1, len(x), 100).tolist()))
    m = run(x, sn, cuts, roundtrip=True)
    final = m.finish('half')
    for p in range(3):
        assert final[p] == pytest.approx(ref_damage(x[:, p], method), rel=1e-12)


def test_provisional_is_closed_plus_half_residue():
    x = stress(3000, 2, 4)
    sn = SNCurve(load_material())
    m = run(x[:1700], sn, [500, 900])
    prov = m.provisional('half')
    for p in range(2):
        assert prov[p] == pytest.approx(ref_damage(x[:1700, p]), rel=1e-12)
        assert m.closed[p] <= prov[p]


def test_repeat_rule_damage_per_repetition():
    # B_f sum(n/N) = 1 (thesis eq. 5.3): the damage of one more repetition in a long repeated
    # history, from the package: D(x x x) - D(x x).
    x = stress(2000, 1, 6)
    sn = SNCurve(load_material())
    m = run(x, sn, [700])
    D = m.finish('repeat')[0]
    per_rep = ref_damage(np.tile(x[:, 0], 3)) - ref_damage(np.tile(x[:, 0], 2))
    assert D == pytest.approx(per_rep, rel=1e-9)
    life = life_from_damage(D, duration_s=2.0, speed_kmh=60.0)
    assert life['life_repetitions'] == pytest.approx(1 / D)
    assert life['life_hours'] == pytest.approx(2.0 / 3600 / D)
    assert life['life_km'] == pytest.approx(60.0 * 2.0 / 3600 / D)


def test_rainflow_matrix_counts_match_package():
    x = stress(5000, 1, 8)[:, 0]
    m = run(x[:, None], SNCurve(load_material()), [1234])
    m.finish('half')
    cells = m.matrix(0).cells()
    ref = list(rainflow.extract_cycles(list(x)))
    assert sum(c for _, _, c in cells) == pytest.approx(sum(c[2] for c in ref))
    w = 10e6
    big = sum(c[2] for c in ref if c[0] >= 200e6)
    assert sum(c for r, _, c in cells if r >= 200e6 - w / 2) == pytest.approx(big)
    re, me, counts = m.matrix(0).dense()
    assert counts.sum() == pytest.approx(sum(c[2] for c in ref))


def test_life_limits():
    assert life_from_damage(0.0, 10.0)['life_hours'] == math.inf
    assert life_from_damage(math.inf, 10.0)['life_hours'] == 0.0
    assert life_from_damage(1e-3, 10.0)['life_km'] is None


def test_bad_stress():
    m = MinerDamage(['a', 'b'], SNCurve(load_material()))
    with pytest.raises(BlockError, match="finite values.*probe 'b'"):
        m.process(np.array([[1.0, np.nan]]))
    with pytest.raises(BlockError, match='one column per probe'):
        m.process(np.zeros((3, 3)))
    assert m.samples == 0


@pytest.mark.parametrize('method', ['goodman', 'none'])
def test_block_accounting_provisional_is_the_package_damage_of_the_prefix(method):
    """After every block, the stage's one-call accounting (closed + residue as ASTM half
    cycles) is the damage the rainflow package gives the samples so far (1e-12 relative);
    closed alone never decreases.
    """
    x = stress(6000, 3, 21)
    sn = SNCurve(load_material(), method)
    m = MinerDamage(['a', 'b', 'c'], sn)
    end, last = 0, np.zeros(3)
    for part in np.array_split(x, 13):
        closed, prov = m.process_checked_provisional(part)
        end += part.shape[0]
        for p in range(3):
            assert prov[p] == pytest.approx(ref_damage(x[:end, p], method), rel=1e-12)
        assert np.all(closed >= last)
        last = closed.copy()


@pytest.mark.parametrize('residue', ['half', 'repeat'])
def test_max_corrected_amplitude_any_split_and_rule(residue):
    """The largest Goodman-corrected amplitude over the counted cycles: the rainflow package
    ('half') or the project's one-shot repeated-history count ('repeat'), any block split, a
    checkpoint in between; provisional (before finish) = final.
    """
    from fatigue_node.rainflow import extract_cycles
    x = stress(3000, 3, 7)
    sn = SNCurve(load_material('AISI1040'))
    for p in range(3):
        if residue == 'half':
            cyc = [(r, m) for r, m, _, _, _ in rainflow.extract_cycles(list(x[:, p]))]
        else:
            cyc = [(r, m) for r, m, *_ in extract_cycles(x[:, p], 'repeat')]
        ref = max((r / 2) / (1 - max(m, 0.0) / SU) for r, m in cyc)
        for cuts in ([], [1, 2, 500, 1777, 2999]):
            m = run(x, sn, cuts, roundtrip=True)
            before = m.max_amplitude(residue)[p]
            m.finish(residue)
            assert m.max_amplitude()[p] == pytest.approx(ref, rel=1e-12)
            assert before == m.max_amplitude()[p]
