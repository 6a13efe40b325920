"""Damper tables with separate bump and rebound sides as regimes (issue 17 follow-up).

The side of a tabled damper is a regime switched at zero velocity and located like lift-off:
checked against references written here from their own equations (a two-mass quarter car
with a one-sided tyre and a damper of slope ``c_bump`` / ``c_rebound`` by the sign of its
velocity, ``solve_ivp`` Radau rtol 1e-10 with the sign changes as located events), against
a Radau run of the full car's own ``x' = f(x, s)`` (:meth:`NonlinearModel.derivatives`), and
for block invariance with supplier-style tables, progressive springs and bump stops.
"""
from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from msg_tools.blocks import Block
from suspension_sim.bondgraph.nonlinear import DamperLaw, SpringLaw, _interp, table_slope
from suspension_sim.vehicle import (GRAVITY, VehicleStage, static_tyre_loads,
                                    validate_vehicle_params)

from vehicle_runs import CH, DT
from vehicle_runs import rel_rms as _rel_rms
from vehicle_runs import road_samples as _road
from vehicle_runs import run_vehicle as _run
#: bump and rebound slopes as multiples of the linear damping (rebound 2.3x bump)
BUMP, REBOUND = 0.6, 1.38


def _bilinear(p=None):
    """Two-point tables (no breakpoint inside): slopes BUMP and REBOUND x ``damping``."""
    c = (3924.0, 2943.0)
    out = {'dynamics': 'nonlinear', 'damper_table_speed': [0.0, 2.0],
           'damper_front_bump_force': [0.0, 2.0 * BUMP * c[0]],
           'damper_front_rebound_force': [0.0, 2.0 * REBOUND * c[0]],
           'damper_rear_bump_force': [0.0, 2.0 * BUMP * c[1]],
           'damper_rear_rebound_force': [0.0, 2.0 * REBOUND * c[1]]}
    out.update(p or {})
    return out


# -- laws ----------------------------------------------------------------------------------
def test_table_slope_is_the_least_squares_line_and_sides_are_regimes():
    v = (0.0, 0.05, 0.1, 0.3, 0.6, 1.0)
    F = tuple(1000.0 * x * (1.0 if x <= 0.1 else 0.6 + 0.04 / x) for x in v)
    grid = np.linspace(0.0, 0.6, 600001)
    y = _interp(grid, np.array(v), np.array(F))
    assert table_slope(v, F, 0.6) == pytest.approx((grid @ y) / (grid @ grid), rel=1e-5)
    assert table_slope(v, F, 0.04) == pytest.approx(1000.0, rel=1e-12)   # the tangent
    law = DamperLaw(3000.0, bump=(v, F), rebound=(v, tuple(2.3 * f for f in F)))
    assert law.switching and law.regime(None, np.array([-0.1, 0.0, 0.1])).tolist() == [0, 0, 1]
    cb, cr = law.side_slopes()
    assert law.affine(0) == (0.0, cb, 0.0) and law.affine(1) == (0.0, cr, 0.0)
    assert cr == pytest.approx(2.3 * cb)
    f = np.linspace(-3.0, 3.0, 2001)
    old = np.where(f > 0, _interp(f, np.array(v), 2.3 * np.array(F)), 0.0)
    old = np.where(f < 0, -_interp(-f, np.array(v), np.array(F)), old)
    assert np.abs(law.effort(None, f) - old).max() < 1e-9
    assert not DamperLaw(3000.0).switching
    # sides within 1 % of each other: not regimes (the small kink stays in the remainder)
    assert not DamperLaw(3000.0, rebound=((0.0, 1.0), (0.0, 3010.0))).switching
    assert DamperLaw(3000.0, rebound=((0.0, 1.0), (0.0, 3100.0))).switching
    # a progressive spring's regimes use the table's slope at 0
    q = (-0.1, -0.05, 0.0, 0.05, 0.1)
    spring = SpringLaw(2e4, 0.0, q, tuple(2e4 * x * (1 + 4 * abs(x)) for x in q))
    assert spring.regime_stiffness == pytest.approx(1.2 * 2e4)


# -- quarter car against its own equations -------------------------------------------------
def _quarter_reference(p, t, zr):
    """Two masses, one-sided tyre, damper slope by the sign of the extension rate
    ``vs - vu``; Radau between samples, tyre contact and damper sign changes as events.
    Returns states at ``t`` and ``(time, kind)`` of the events (kind 'tyre' or 'damper').
    """
    a, b = p['corner_x'][0], -p['corner_x'][2]
    M = p['body_mass'] * b / (a + b) / 2.0
    m, k = p['unsprung_mass'][0], p['spring_stiffness'][0]
    cb, cr = BUMP * p['damping'][0], REBOUND * p['damping'][0]
    kt = p['tire_stiffness'][0]
    Ft0 = static_tyre_loads(p)['fl']
    Fs0 = Ft0 - m * GRAVITY
    funcs = {'tyre': lambda y, z: Ft0 + kt * (z - y[2]),
             'damper': lambda y, z: y[1] - y[3]}
    slope = np.diff(zr) / DT
    out = np.empty((t.size, 4))
    y = np.zeros(4)
    out[0] = y
    side = {'tyre': 1, 'damper': 0}            # in contact; damper at rest: bump side
    events = []
    for j in range(t.size - 1):
        t0, z0, s = t[j], zr[j], slope[j]
        ta = t0
        while True:
            def rhs(tt, yy):
                zs, vs, zu, vu = yy
                z = z0 + s * (tt - t0)
                Ft = Ft0 + kt * (z - zu) if side['tyre'] else 0.0
                c = cr if side['damper'] else cb
                Fs = Fs0 + k * (zu - zs) + c * (vu - vs)
                return [vs, (Fs - M * GRAVITY) / M, vu, (Ft - Fs - m * GRAVITY) / m]
            evs = []
            for name in ('tyre', 'damper'):
                def ev(tt, yy, name=name):
                    return funcs[name](yy, z0 + s * (tt - t0))
                ev.terminal = True
                ev.direction = -1.0 if side[name] else 1.0
                evs.append(ev)
            sol = solve_ivp(rhs, (ta, t[j + 1]), y, method='Radau', rtol=1e-10, atol=1e-13,
                            events=evs, dense_output=True)
            hit = [(float(te[0]), n) for te, n in zip(sol.t_events, ('tyre', 'damper'))
                   if te.size and te[0] > ta]
            if sol.status == 1 and hit:
                te, name = min(hit)
                events.append((te, name))
                side[name] = 1 - side[name]
                y, ta = sol.sol(te), te
                continue
            y = sol.y[:, -1]
            break
        out[j + 1] = y
    return out, events


@pytest.mark.slow
def test_quarter_car_damper_sides_match_reference_and_switches_are_located():
    """Bump road: lift-off and the damper side switches. The model is exactly
    piecewise affine (no remainder): motion within 1e-4 relative rms (measured 1e-11),
    switching times within 1e-9 s of the reference's sign changes of the damper velocity
    (measured 6e-11 s).
    """
    p = validate_vehicle_params(_bilinear({'model': 'quarter_car'}))
    road = _road({'input': 'bump', 'amplitude': 0.05, 'event_length': 0.5,
                  'speed_kmh': 60.0, 'event_position': 3.0}, 0.8)
    stage, body, state = _run(road, p, cut=333)
    ref, events = _quarter_reference(p, road[:, 0], road[:, 1])
    names = list(stage.model.state_names)
    zu = road[:, 1] - state[:, names.index('q_tire_fl')]
    assert _rel_rms(body[:, 0], ref[:, 0]) < 1e-4
    assert _rel_rms(zu, ref[:, 2]) < 1e-4
    sim = stage._sim
    ours = np.array([t for t, _, _ in sim.side_log])
    theirs = np.array([t for t, kind in events if kind == 'damper'])
    assert sim.side_switches == len(ours) == len(theirs) >= 3
    assert np.abs(ours - theirs).max() < 1e-9
    lift = [t for t, kind in events if kind == 'tyre']
    assert len(lift) == len(sim.event_log) >= 2
    assert np.abs(np.array([t for t, _, _ in sim.event_log]) - lift).max() < 1e-9


# -- full car against a Radau run of its own equations -------------------------------------
@pytest.mark.slow
def test_full_car_damper_sides_match_radau_of_the_model():
    """Class D, 60 km/h, 0.3 s: the states against ``solve_ivp(Radau, rtol 1e-10)`` of
    ``NonlinearModel.derivatives`` between the samples (1e-4 relative rms, per state over
    the rms of its unit's largest), the side switches against the reference's sign changes
    of each damper velocity (measured: 2.4e-6 relative rms, the switches within 2.4e-9 s:
    the event step's remainder, here the large-angle part of the velocity, is linear in
    time over the step, not exact).
    """
    road = _road({'road_class': 'D', 'speed_kmh': 60.0, 'seed': 1}, 0.3)
    stage, _, X = _run(road, _bilinear(), cut=128)
    model, sim = stage.model, stage._sim
    S = np.diff(road[:, 1:5], axis=0) / DT
    sc = np.array([1e-3 if u in ('m', 'rad') else 1.0 for u in model.state_units])
    rows = sim._drows
    ref = np.empty_like(X)
    ref[0] = X[0]
    x = X[0]
    crossings = []
    for k in range(S.shape[0]):
        u = S[k][None]

        def f(tt, y, u=u):
            return model.derivatives(y.T, np.repeat(u, y.shape[1], axis=0)).T

        sol = solve_ivp(f, (0.0, DT), x, method='Radau', rtol=1e-10, atol=1e-10 * sc,
                        vectorized=True, dense_output=True)
        # sign changes of the damper velocities (the rates of q_susp) inside the step
        tt = np.linspace(0.0, DT, 65)
        v = f(0.0, sol.sol(tt), u)[rows]
        for c in range(4):
            for i in np.flatnonzero(np.diff(np.sign(v[c])) != 0):
                lo, hi = tt[i], tt[i + 1]
                for _ in range(60):
                    mid = 0.5 * (lo + hi)
                    vm = f(0.0, sol.sol(mid)[:, None], u)[rows[c], 0]
                    lo, hi = (mid, hi) if np.sign(vm) == np.sign(v[c, i]) else (lo, mid)
                crossings.append((k * DT + 0.5 * (lo + hi), c))
        x = sol.y[:, -1]
        ref[k + 1] = x
    units = np.array(model.state_units)
    rms = np.sqrt(np.mean(ref ** 2, axis=0))
    scale = np.array([rms[units == un].max() for un in units])
    err = np.sqrt(np.mean((X - ref) ** 2, axis=0)) / scale
    assert err.max() < 1e-4, dict(zip(model.state_names, err))
    # (the first step starts at rest, velocity 0: no side there)
    ours = sorted((t, sim._dcols.tolist().index(j)) for t, j, _ in sim.side_log if t > DT)
    theirs = sorted((t, c) for t, c in crossings if t > DT)
    assert len(ours) == len(theirs) >= 8
    assert [c for _, c in ours] == [c for _, c in theirs]
    off = np.abs(np.array([t for t, _ in ours]) - [t for t, _ in theirs]).max()
    assert off < 2e-8           # measured 2.4e-9 s


# -- block invariance with supplier tables, progressive springs, bump stops -----------------
@pytest.mark.slow
def test_tables_block_invariance_and_state_round_trip():
    v = [0.0, 0.05, 0.1, 0.3, 0.6, 1.0]

    def side(c, f):
        return [f * c * x * (1.0 if x <= 0.1 else 0.6 + 0.04 / x) for x in v]
    q = [-0.1, -0.05, 0.0, 0.05, 0.1]
    p = {'dynamics': 'nonlinear', 'damper_table_speed': v,
         'damper_front_bump_force': side(3924.0, BUMP),
         'damper_front_rebound_force': side(3924.0, REBOUND),
         'damper_rear_bump_force': side(2943.0, BUMP),
         'damper_rear_rebound_force': side(2943.0, REBOUND),
         'spring_table_deflection': q,
         'spring_front_table_force': [36297.0 * x * (1 + 4 * abs(x)) for x in q],
         'spring_rear_table_force': [19620.0 * x * (1 + 4 * abs(x)) for x in q],
         'stop_stiffness': [2e5] * 4, 'bump_stop_gap': [0.03] * 4}
    road = _road({'road_class': 'D', 'speed_kmh': 60.0, 'seed': 1}, 0.8)
    s1, b1, _ = _run(road, p, cut=1000)
    s2, b2, _ = _run(road, p, cut=77)
    assert s1._sim.side_switches == s2._sim.side_switches >= 20
    assert s1.nonlinear_report()['events'] == s2.nonlinear_report()['events']
    t1 = np.array([t for t, _, _ in s1._sim.side_log])
    assert np.allclose(t1, [t for t, _, _ in s2._sim.side_log], rtol=0, atol=1e-9)
    scale = np.abs(b1).max(axis=0) + 1e-30
    assert (np.abs(b1 - b2).max(axis=0) / scale).max() < 1e-8
    a = VehicleStage(p, DT)
    a.process(Block(CH, road[:300]))
    state = json.loads(json.dumps(a.get_state()))
    assert state['simulator']['side_switches'] > 0
    b = VehicleStage(p, DT)
    b.set_state(state)
    assert np.array_equal(a.process(Block(CH, road[300:])).samples,
                          b.process(Block(CH, road[300:])).samples)
