"""Bond-graph engine on textbook graphs with known state equations, and causality errors."""
from __future__ import annotations

import numpy as np
import pytest

from msg_tools.errors import ModelError
from suspension_sim.bondgraph import (C, GY, I, IField, R, Se, Sf, TF, BondGraph, One, Zero,
                                      assign_causality)


def _close(a, b):
    np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-12, atol=1e-12)


def test_series_rlc_circuit():
    """L di/dt = V - R i - q/Cc: x = (flux L i, charge q) (Karnopp et al. ex. 5.x)."""
    L, Rv, Cv = 0.5, 3.0, 0.02
    g = BondGraph('rlc')
    g.add(Se('V', unit='V'))
    g.add(One('i'))
    g.add(I('L', L))
    g.add(R('R', Rv))
    g.add(C('C', Cv))
    for el in ('L', 'R', 'C'):
        if el == 'L':
            g.bond('V', 'i')
        g.bond('i', el)
    g.output('current', 'L', 'f', unit='A')
    g.output('capacitor_voltage', 'C', 'e', unit='V')
    m = g.state_space()
    assert m.state_names == ('p_L', 'q_C')
    _close(m.A, [[-Rv / L, -1 / Cv], [1 / L, 0]])
    _close(m.B, [[1], [0]])
    _close(m.C, [[1 / L, 0], [0, 1 / Cv]])
    assert m.input_names == ('V',) and m.output_units == ('A', 'V')


def test_mass_spring_damper_natural_frequency():
    mass, k, c = 2.0, 800.0, 8.0
    g = BondGraph('msd')
    g.add(Se('F', unit='N'))
    g.add(One('v'))
    g.add(I('m', mass))
    g.add(C('k', 1 / k))
    g.add(R('c', c))
    for el in ('F',):
        g.bond(el, 'v')
    for el in ('m', 'k', 'c'):
        g.bond('v', el)
    m = g.state_space()
    lam = np.linalg.eigvals(m.A)
    wn = np.sqrt(k / mass)
    zeta = c / (2 * np.sqrt(k * mass))
    assert np.abs(lam).max() == pytest.approx(wn, rel=1e-12)
    assert -lam.real.max() / wn == pytest.approx(zeta, rel=1e-12)
    # static compliance: x = F / k  <=>  q_k steady state
    xss = -np.linalg.solve(m.A, m.B)
    assert xss[1, 0] == pytest.approx(1 / k, rel=1e-12)


def test_two_masses_coupled_by_a_spring():
    """F on m1; m1 -k- m2: x = (p1, q, p2), q = x1 - x2."""
    m1, m2, k = 1.0, 3.0, 50.0
    g = BondGraph('two masses')
    g.add(Se('F'))
    g.add(One('v1'))
    g.add(One('v2'))
    g.add(Zero('spring'))
    g.add(I('m1', m1))
    g.add(I('m2', m2))
    g.add(C('k', 1 / k))
    g.bond('F', 'v1')
    g.bond('v1', 'm1')
    g.bond('v1', 'spring')
    g.bond('spring', 'k')
    g.bond('spring', 'v2')
    g.bond('v2', 'm2')
    m = g.state_space()
    assert m.state_names == ('p_m1', 'p_m2', 'q_k')
    # p1' = F - k q ; p2' = k q ; q' = p1/m1 - p2/m2
    _close(m.A, [[0, 0, -k], [0, 0, k], [1 / m1, -1 / m2, 0]])
    _close(m.B, [[1], [0], [0]])
    lam = np.sort(np.abs(np.linalg.eigvals(m.A)))
    assert lam[-1] == pytest.approx(np.sqrt(k * (1 / m1 + 1 / m2)), rel=1e-12)


def test_transformer_and_gyrator_dc_motor():
    """DC motor: L i' = V - R i - K w, J w' = K i - b w (gyrator K); then a lever TF."""
    L, Ra, K, J, b = 0.01, 1.2, 0.05, 2e-3, 1e-4
    g = BondGraph('dc motor')
    g.add(Se('V'))
    g.add(One('i'))
    g.add(I('L', L))
    g.add(R('Ra', Ra))
    g.add(GY('K', K))
    g.add(One('w'))
    g.add(I('J', J))
    g.add(R('b', b))
    g.bond('V', 'i')
    g.bond('i', 'L')
    g.bond('i', 'Ra')
    g.bond('i', 'K')
    g.bond('K', 'w')
    g.bond('w', 'J')
    g.bond('w', 'b')
    m = g.state_space()
    _close(m.A, [[-Ra / L, -K / J], [K / L, -b / J]])
    # a lever (TF, modulus r): a force F on the short side drives mass M on the long side
    r, M, k = 0.25, 4.0, 100.0
    h = BondGraph('lever')
    h.add(Se('F'))
    h.add(One('v0'))
    h.add(TF('lever', r))
    h.add(One('v1'))
    h.add(I('M', M))
    h.add(C('k', 1 / k))
    h.bond('F', 'v0')
    h.bond('v0', 'lever')
    h.bond('lever', 'v1')
    h.bond('v1', 'M')
    h.bond('v1', 'k')
    m = h.state_space()
    # e0 = r e1  ->  force at the mass F / r;  p' = F / r - k q, q' = p / M
    _close(m.A, [[0, -k], [1 / M, 0]])
    _close(m.B, [[1 / r], [0]])


def test_inertia_field_matches_inverse_matrix():
    J = np.array([[2.0, 0.3, 0.0], [0.3, 1.0, 0.1], [0.0, 0.1, 3.0]])
    g = BondGraph('field')
    for a in 'xyz':
        g.add(Se(f'T{a}'))
        g.add(One(f'w{a}'))
    g.add(IField('J', J))
    for a in 'xyz':
        g.bond(f'T{a}', f'w{a}')
    for a in 'xyz':
        g.bond(f'w{a}', 'J')
        g.output(f'omega_{a}', 'J', 'f', port='xyz'.index(a))
    m = g.state_space()
    _close(m.A, np.zeros((3, 3)))
    _close(m.B, np.eye(3))
    _close(m.C, np.linalg.inv(J))


def test_algebraic_loop_resolved_and_reported():
    """Sf -> 0a{R1} -> 1b{R2} -> 0c{R3, C}: the resistors form an algebraic loop (arbitrary
    causality); hand result q' = (R1 f - q/C) / (R1 + R2) - q / (C R3).
    """
    R1, R2, R3, Cv = 2.0, 3.0, 5.0, 0.1
    g = BondGraph('loop')
    g.add(Sf('f'))
    g.add(Zero('a'))
    g.add(One('b'))
    g.add(Zero('c'))
    g.add(R('R1', R1))
    g.add(R('R2', R2))
    g.add(R('R3', R3))
    g.add(C('C', Cv))
    g.bond('f', 'a')
    g.bond('a', 'R1')
    g.bond('a', 'b')
    g.bond('b', 'R2')
    g.bond('b', 'c')
    g.bond('c', 'R3')
    g.bond('c', 'C')
    report = assign_causality(g)
    assert report.algebraic_loop_resistors
    m = g.state_space()
    _close(m.A, [[-1 / (Cv * (R1 + R2)) - 1 / (Cv * R3)]])
    _close(m.B, [[R1 / (R1 + R2)]])


def test_derivative_causality_names_the_elements():
    g = BondGraph('rigid pair')
    g.add(Se('F'))
    g.add(One('v'))
    g.add(I('m1', 1.0))
    g.add(I('m2', 2.0))
    g.bond('F', 'v')
    g.bond('v', 'm1')
    g.bond('v', 'm2')
    with pytest.raises(ModelError, match=r'derivative causality at I:m2'):
        g.state_space()


def test_inertia_driven_by_flow_source_is_derivative():
    g = BondGraph('velocity-driven mass')
    g.add(Sf('v1'))
    g.add(One('j'))
    g.add(C('k', 1e-3))         # a spring on a velocity source: integral, fine
    g.bond('v1', 'j')
    g.bond('j', 'k')
    g.add(Sf('v2'))
    g.add(One('j2'))
    g.bond('v2', 'j2')
    g.add(I('m', 1.0))
    g.bond('j2', 'm')
    with pytest.raises(ModelError, match=r'derivative causality at I:m:'):
        g.state_space()


def test_source_conflict_names_the_junction():
    g = BondGraph('two efforts')
    g.add(Se('e1'))
    g.add(Se('e2'))
    g.add(Zero('node'))
    g.add(R('r', 1.0))
    g.bond('e1', 'node')
    g.bond('e2', 'node')
    g.bond('node', 'r')
    with pytest.raises(ModelError, match=r"causality conflict .* source Se:e1: Se:e2 .*"
                                         r"\(e2 -> node\)"):
        g.state_space()


def test_construction_errors():
    g = BondGraph('bad')
    g.add(Se('F'))
    with pytest.raises(ModelError, match='duplicate element name'):
        g.add(Se('F'))
    g.add(I('m', 1.0))
    with pytest.raises(ModelError, match='must be at the head'):
        g.bond('m', 'F')
    with pytest.raises(ModelError, match='no element named'):
        g.bond('F', 'nothing')
    with pytest.raises(ModelError, match='parameter must be positive'):
        I('m0', 0.0)
    with pytest.raises(ModelError, match='resistance must be >= 0'):
        R('r', -1.0)
    g2 = BondGraph('dangling')
    g2.add(Se('F'))
    g2.add(One('v'))
    g2.add(I('m', 1.0))
    g2.bond('F', 'v')
    with pytest.raises(ModelError, match=r'I:m has 0 bond'):
        g2.state_space()
