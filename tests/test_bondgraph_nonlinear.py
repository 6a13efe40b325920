"""Nonlinear bond-graph elements (issue 17): modulated transformer (a pendulum against its
closed-form period), one-sided contact, stops and tables against their definitions, the
small-angle limit of the nonlinear full car against the linear model, algebraic loops.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.special import ellipk

from msg_tools.errors import ModelError
from suspension_sim.bondgraph import C, I, One, R, Se, Sf, Zero
from suspension_sim.bondgraph.graph import BondGraph
from suspension_sim.bondgraph.nonlinear import (MTF, DamperLaw, OneSidedLaw, SpringLaw,
                                                nonlinear_model)


@dataclass(frozen=True)
class _SinArm:
    """Modulus ``L sin(theta)``: angular velocity -> vertical velocity of the bob."""

    length: float
    value0: float = 0.0

    def value(self, ctx):
        return self.length * np.sin(ctx.col('theta'))


@dataclass(frozen=True)
class _One:
    value0: float = 1.0

    def value(self, ctx):
        return 1.0


def _pendulum(m=2.0, L=0.7, g=9.81):
    gr = BondGraph('pendulum')
    gr.add(One('w'))
    gr.add(I('J', m * L ** 2, state_name='p'))
    gr.bond('w', 'J')
    gr.add(MTF('arm', _SinArm(L)))
    gr.add(One('v'))
    gr.bond('w', 'arm')
    gr.bond('arm', 'v')
    gr.add(Se('weight'))
    gr.bond('weight', 'v')      # the weight: effort -m g on the bob's upward velocity
    return nonlinear_model(gr, integrals=[('theta', 'rad', [('J', 0, _One())])],
                           constants={'weight': -m * g})


def test_modulated_transformer_pendulum_period():
    """Bob height z = -L cos(theta): z' = L sin(theta) theta' (the MTF); the weight is the
    effort -m g on z'; the period of large swings is the closed form
    4 sqrt(L/g) K(sin^2(theta0/2)).
    """
    m, L, g = 2.0, 0.7, 9.81
    model = _pendulum(m, L, g)
    ip, it = model.index['p'], model.index['theta']
    X = np.zeros((3, 2))
    X[:, it] = [0.3, 1.2, 2.5]
    X[:, ip] = [0.1, -0.4, 0.0]
    D = model.derivatives(X, np.zeros((3, 0)))
    assert np.allclose(D[:, ip], -m * g * L * np.sin(X[:, it]), rtol=1e-12)
    assert np.allclose(D[:, it], X[:, ip] / (m * L ** 2), rtol=1e-12)
    th0 = 2.0
    x0 = np.zeros(2)
    x0[it] = th0
    sol = solve_ivp(lambda t, x: model.derivatives(x[None], np.zeros((1, 0)))[0],
                    (0.0, 4.6), x0, rtol=1e-10, atol=1e-12, events=lambda t, x: x[ip])
    crossings = sol.t_events[0]
    period = 2 * np.mean(np.diff(crossings))
    assert period == pytest.approx(4 * np.sqrt(L / g) * ellipk(np.sin(th0 / 2) ** 2),
                                   rel=1e-7)
    # the linear limit (modulus value0 = 0): no restoring torque
    A, B, c = model.affine(())
    assert np.all(A[ip] == 0.0)


def test_one_sided_contact_and_stops_follow_their_definitions():
    law = OneSidedLaw(2e5, 300.0, 3000.0)
    q = np.linspace(-0.03, 0.01, 9)
    f = np.linspace(-1.0, 1.0, 9)
    assert np.array_equal(law.effort(q, f), np.maximum(3000.0 + 2e5 * q + 300.0 * f, 0.0))
    for reg in (0, 1):
        dq, df, e0 = law.affine(reg)
        sel = law.regime(q, f) == reg
        assert np.allclose((dq * q + df * f + e0)[sel], law.effort(q, f)[sel])
    spring = SpringLaw(3e4, 2500.0, bump_gap=0.05, rebound_gap=0.08, stop_stiffness=5e5)
    q = np.linspace(-0.12, 0.12, 49)
    expect = -2500.0 + 3e4 * q + 5e5 * (np.minimum(q + 0.05, 0) + np.maximum(q - 0.08, 0))
    assert np.allclose(spring.effort(q), expect, rtol=1e-14, atol=1e-9)
    for reg in (0, 1, 2):
        dq, _, e0 = spring.affine(reg)
        sel = spring.regime(q) == reg
        assert sel.any() and np.allclose((dq * q + e0)[sel], spring.effort(q)[sel])
    table = SpringLaw(3e4, 0.0, table_q=(-0.1, 0.0, 0.05, 0.1),
                      table_e=(-2000.0, 0.0, 1500.0, 4500.0))
    assert table.effort(np.array([0.025, 0.075, 0.2]))[:2] == pytest.approx([750.0, 3000.0])
    assert table.effort(np.array([0.2]))[0] == pytest.approx(4500.0 + 0.1 * 60000.0)


def test_damper_tables_bump_and_rebound():
    v = (0.0, 0.1, 0.5, 1.0)
    law = DamperLaw(3000.0, bump=(v, (0.0, 150.0, 450.0, 700.0)),
                    rebound=(v, (0.0, 400.0, 1400.0, 2200.0)))
    f = np.array([-2.0, -0.3, -0.1, 0.0, 0.05, 0.3, 1.5])
    e = law.effort(None, f)
    assert e == pytest.approx([-(700.0 + 500.0), -300.0, -150.0, 0.0, 200.0, 900.0,
                               2200.0 + 0.5 * 1600.0])
    with pytest.raises(ModelError, match='DamperLaw'):
        DamperLaw(1.0, bump=((0.1, 0.5), (10.0, 20.0)))


def test_small_angle_limit_is_the_linear_full_car():
    from suspension_sim.vehicle import build_nonlinear_vehicle
    from suspension_sim.vehicle import build_vehicle_model
    p = {'dynamics': 'nonlinear', 'tire_damping': [150.0] * 4}
    nl = build_nonlinear_vehicle(p).model
    lin = build_vehicle_model(p)
    A, B, c = nl.affine((1, 1, 1, 1))
    idx = [nl.index[s] for s in lin.state_names]
    zd = [lin.input_names.index(f'zd_{k}') for k in ('fl', 'fr', 'rl', 'rr')]
    scale = np.abs(lin.A).max()
    assert np.abs(A[np.ix_(idx, idx)] - lin.A).max() < 1e-13 * scale
    assert np.abs(B[idx] - lin.B[:, zd]).max() < 1e-13 * np.abs(lin.B).max()
    # gravity and the static preloads balance: the rest state is an equilibrium
    assert np.abs(c).max() < 1e-9
    # the extra states (yaw momentum, Euler angles) do not feed the small-angle dynamics
    extra = [i for i in range(nl.n_states) if i not in idx]
    assert np.all(A[np.ix_(idx, extra)] == 0.0)


def test_algebraic_loop_through_nonlinear_resistors_is_rejected():
    g = BondGraph('loop')
    g.add(Sf('v', input_name='v'))
    g.add(Zero('j0'))
    g.add(One('j1'))
    g.add(R('R1', 1.0, law=DamperLaw(1.0)))
    g.add(R('R2', 1.0, law=DamperLaw(2.0)))
    g.add(C('k', 1e-3))
    g.bond('v', 'j1')
    g.bond('j1', 'R1')
    g.bond('j1', 'j0')
    g.bond('j0', 'R2')
    g.bond('j0', 'k')
    with pytest.raises(ModelError, match='algebraic loop|derivative|causality'):
        nonlinear_model(g)
