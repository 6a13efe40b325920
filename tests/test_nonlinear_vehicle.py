"""The nonlinear vehicle (issue 17): small-amplitude limit, lift-off against independent
references, large angles (static equilibrium, energy), block invariance and state.

The references are written here from their own equations: the quarter car as two masses
with a one-sided tyre, the full car as a rigid body in Newton-Euler form with a rotation
matrix (no Euler angles, no bond graph), both integrated by ``scipy.integrate.solve_ivp``
(Radau, rtol 1e-10) between the road samples (the road is linear between them) and across
the located lift-off / touch-down events.
"""
from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import fsolve

from msg_tools.blocks import Block
from suspension_sim.vehicle import (GRAVITY, VehicleStage, static_tyre_loads,
                                    validate_vehicle_params)

from vehicle_runs import CH, DT
from vehicle_runs import rel_rms as _rel_rms
from vehicle_runs import road_samples as _road
from vehicle_runs import run_vehicle as _run


# -- references ----------------------------------------------------------------------------
def _piecewise_solve(rhs, y0, t, zr, events=(), rtol=1e-10, atol=1e-12, vectorized=False):
    """Integrate between the road samples (merging spans of equal slope) and across terminal
    events; returns the states at ``t`` and the event times.
    """
    out = np.empty((t.size, y0.size))
    out[0] = y0
    slope = np.diff(zr, axis=0) / DT
    y, times = y0, []
    # each event function only detects a crossing away from its current side
    direction = [-1.0 if f(t[0], y0, zr[0], slope[0]) > 0 else 1.0 for f in events]
    k = 0
    while k < t.size - 1:
        k1 = k + 1
        while k1 < t.size - 1 and np.array_equal(slope[k1], slope[k]):
            k1 += 1
        t0, z0, s = t[k], zr[k], slope[k]
        ta = t0
        teval = t[k + 1:k1 + 1]
        while True:
            evs = []
            for f, d in zip(events, direction):
                e = (lambda tt, yy, f=f: f(tt, yy, z0 + s * (tt - t0), s))
                e.terminal, e.direction = True, d
                evs.append(e)
            sol = solve_ivp(lambda tt, yy: rhs(tt, yy, z0 + s * (tt - t0), s), (ta, t[k1]),
                            y, method='Radau', rtol=rtol, atol=atol, events=evs or None,
                            dense_output=True, vectorized=vectorized)
            hit = [(float(te[0]), j) for j, te in enumerate(sol.t_events or []) if te.size]
            if sol.status == 1 and hit:
                te, j = min(hit)
                times.append(te)
                direction[j] = -direction[j]
                sel = (teval > ta) & (teval <= te)
                if sel.any():
                    out[k + 1:k1 + 1][sel] = sol.sol(teval[sel]).T
                y = sol.sol(te)
                ta = te
                continue
            sel = teval > ta
            if sel.any():
                out[k + 1:k1 + 1][sel] = sol.sol(teval[sel]).T
            y = sol.y[:, -1]
            break
        k = k1
    return out, times


def _quarter_reference(p, t, zr):
    a, b = p['corner_x'][0], -p['corner_x'][2]
    M = p['body_mass'] * b / (a + b) / 2.0
    m, k, c = p['unsprung_mass'][0], p['spring_stiffness'][0], p['damping'][0]
    kt, ct = p['tire_stiffness'][0], p['tire_damping'][0]
    Ft0 = static_tyre_loads(p)['fl']
    Fs0 = Ft0 - m * GRAVITY

    def tyre(tt, y, z, zd):
        return Ft0 + kt * (z[0] - y[2]) + ct * (zd[0] - y[3])

    def rhs(tt, y, z, zd):
        zs, vs, zu, vu = y
        Ft = max(tyre(tt, y, z, zd), 0.0)
        Fs = Fs0 + k * (zu - zs) + c * (vu - vs)
        return [vs, (Fs - M * GRAVITY) / M, vu, (Ft - Fs - m * GRAVITY) / m]

    out, times = _piecewise_solve(rhs, np.zeros(4), t, zr[:, None], [tyre])
    return out, times


def _full_reference(p, t, zr):
    """Newton-Euler full car: CG heave z, rotation matrix R (body -> world), world angular
    momentum L, four wheels; vertical suspension and tyre forces at the corners.
    """
    x, y = np.array(p['corner_x']), np.array(p['corner_y'])
    r = np.column_stack([x, y, np.zeros(4)])
    M = p['body_mass']
    J = np.diag([p['body_roll_inertia'], p['body_pitch_inertia'], p['body_yaw_inertia']])
    Jinv = np.linalg.inv(J)
    mu, k, c = np.array(p['unsprung_mass']), np.array(p['spring_stiffness']), \
        np.array(p['damping'])
    kt, ct = np.array(p['tire_stiffness']), np.array(p['tire_damping'])
    loads = static_tyre_loads(p)
    Ft0 = np.array([loads[cn] for cn in ('fl', 'fr', 'rl', 'rr')])
    Fs0 = Ft0 - mu * GRAVITY

    def rhs(tt, s, z, zd):
        """Vectorised over columns of ``s`` (22, k) (Radau's Jacobian in one call)."""
        s2 = s.reshape(22, -1)
        zb, vb = s2[0], s2[1]
        R = s2[2:11].T.reshape(-1, 3, 3)                    # (k, 3, 3)
        L = s2[11:14].T                                     # (k, 3)
        zu, vu = s2[14:18].T, s2[18:22].T                   # (k, 4)
        w = np.einsum('kij,jl,kml,km->ki', R, Jinv, R, L)  # R J^-1 R^T L
        rw = np.einsum('kij,cj->kci', R, r)                 # (k, 4, 3) corners, world
        zc = zb[:, None] + rw[:, :, 2]
        vc = vb[:, None] + (w[:, None, 0] * rw[:, :, 1] - w[:, None, 1] * rw[:, :, 0])
        Fs = Fs0 + k * (zu - zc) + c * (vu - vc)           # on the body, upward
        Ft = np.maximum(Ft0 + kt * (z - zu) + ct * (zd - vu), 0.0)
        tau = np.stack([(rw[:, :, 1] * Fs).sum(axis=1), -(rw[:, :, 0] * Fs).sum(axis=1),
                        np.zeros(zb.size)], axis=1)         # sum r x (0, 0, F)
        Wx = np.zeros((zb.size, 3, 3))
        Wx[:, 0, 1], Wx[:, 0, 2], Wx[:, 1, 2] = -w[:, 2], w[:, 1], -w[:, 0]
        Wx[:, 1, 0], Wx[:, 2, 0], Wx[:, 2, 1] = w[:, 2], -w[:, 1], w[:, 0]
        dR = np.einsum('kij,kjl->kil', Wx, R).reshape(-1, 9)
        out = np.concatenate([vb[None], ((Fs.sum(axis=1) - M * GRAVITY) / M)[None], dR.T,
                              tau.T, vu.T, ((Ft - Fs - mu * GRAVITY) / mu).T])
        return out if s.ndim == 2 else out[:, 0]

    def make_ev(i):
        def ev(tt, s, z, zd):
            return Ft0[i] + kt[i] * (z[i] - s[14 + i]) + ct[i] * (zd[i] - s[18 + i])
        return ev
    s0 = np.zeros(22)
    s0[2:11] = np.eye(3).ravel()
    out, times = _piecewise_solve(rhs, s0, t, zr, [make_ev(i) for i in range(4)],
                                  atol=1e-10, vectorized=True)
    R = out[:, 2:11].reshape(-1, 3, 3)
    pitch = -np.arcsin(R[:, 2, 0])
    roll = np.arctan2(R[:, 2, 1], R[:, 2, 2])
    return np.column_stack([out[:, 0], pitch, roll, out[:, 14:18]]), times


def _event_times(stage):
    return [t for t, _, _ in stage._sim.event_log]


# -- (a) small amplitude ---------------------------------------------------------------------
def test_small_amplitude_equals_linear_model():
    """Class A, 30 km/h, no lift-off: heave within 1e-6 of the linear model; pitch and roll
    differ only by the model's own second-order terms (the difference scales with the
    amplitude squared: at a tenth of the road, a hundredth of the difference).
    """
    road = _road({'road_class': 'A', 'speed_kmh': 30.0, 'seed': 1}, 10.0)
    rel = {}
    for scale in (1.0, 0.1):
        s = road.copy()
        s[:, 1:] *= scale
        _, lin, _ = _run(s, {'dynamics': 'linear'})
        stage, non, _ = _run(s, {'dynamics': 'nonlinear'})
        assert stage.nonlinear_report()['events'] == 0
        rel[scale] = [_rel_rms(non[:, j], lin[:, j]) for j in range(9)]
    assert rel[1.0][0] < 1e-6, rel
    assert max(rel[1.0]) < 1e-5, rel
    for j in range(9):
        assert rel[0.1][j] == pytest.approx(rel[1.0][j] / 100.0, rel=0.05, abs=2e-10), (j, rel)


# -- (b) lift-off ----------------------------------------------------------------------------
@pytest.mark.slow
def test_quarter_car_lift_off_matches_reference():
    p = validate_vehicle_params({'dynamics': 'nonlinear', 'model': 'quarter_car'})
    road = _road({'input': 'bump', 'amplitude': 0.08, 'event_length': 0.5,
                  'speed_kmh': 60.0, 'event_position': 3.0}, 0.6)
    stage, body, state = _run(road, p, cut=333)
    ref, times = _quarter_reference(p, road[:, 0], road[:, 1])
    ours = _event_times(stage)
    assert len(times) == len(ours) >= 2, (times, ours)
    assert np.max(np.abs(np.array(ours) - np.array(times))) < DT
    zu = road[:, 1] - state[:, list(stage.model.state_names).index('q_tire_fl')]
    assert _rel_rms(body[:, 0], ref[:, 0]) < 1e-4
    assert _rel_rms(zu, ref[:, 2]) < 1e-4
    assert stage.nonlinear_report()['tyre_off_road_s']['FL'] > 0.02


@pytest.mark.slow
def test_full_car_lift_off_matches_reference():
    p = validate_vehicle_params({'dynamics': 'nonlinear'})
    road = _road({'input': 'bump', 'amplitude': 0.08, 'event_length': 0.5, 'speed_kmh': 60.0,
                  'event_position': 3.0, 'event_track': 'left'}, 0.5)
    stage, body, state = _run(road, p, cut=250)
    ref, times = _full_reference(p, road[:, 0], road[:, 1:5])
    ours = _event_times(stage)
    assert len(ours) == len(times) >= 2, (ours, times)
    assert np.max(np.abs(np.sort(ours) - np.sort(times))) < DT
    names = list(stage.model.state_names)
    zu = road[:, 1:5] - state[:, [names.index(f'q_tire_{c}') for c in ('fl', 'fr', 'rl', 'rr')]]
    for j in range(3):
        assert _rel_rms(body[:, j], ref[:, j]) < 1e-4, j
    for i in range(4):
        assert _rel_rms(zu[:, i], ref[:, 3 + i]) < 1e-4, i


# -- (c) large angles --------------------------------------------------------------------
def _slope_road(deg, ramp=1.0, duration=8.0):
    t = np.arange(int(round(duration / DT)) + 1) * DT
    h = 0.5 * np.tan(np.radians(deg)) * np.clip(t / ramp, 0.0, 1.0)
    z = np.column_stack([h, -h, h, -h])
    return np.column_stack([t, z, np.zeros_like(z)])


def _slope_equilibrium(p, deg):
    """Rigid-body statics on a side slope: body (z, theta, phi) and wheels, vertical forces."""
    x, y = np.array(p['corner_x']), np.array(p['corner_y'])
    h = 0.5 * np.tan(np.radians(deg))
    zr = np.array([h, -h, h, -h])
    loads = static_tyre_loads(p)
    Ft0 = np.array([loads[c] for c in ('fl', 'fr', 'rl', 'rr')])
    mu = np.array(p['unsprung_mass'])
    Fs0 = Ft0 - mu * GRAVITY
    k, kt = np.array(p['spring_stiffness']), np.array(p['tire_stiffness'])

    def eqs(v):
        z, th, ph = v[:3]
        zu = v[3:]
        xw = x * np.cos(th) + y * np.sin(th) * np.sin(ph)     # R = Ry(th) Rx(ph)
        yw = y * np.cos(ph)
        zc = z - x * np.sin(th) + y * np.cos(th) * np.sin(ph)
        Fs = Fs0 + k * (zu - zc)
        Ft = Ft0 + kt * (zr - zu)
        return np.concatenate([[Fs.sum() - p['body_mass'] * GRAVITY, (xw * Fs).sum(),
                                (yw * Fs).sum()], Ft - Fs - mu * GRAVITY])
    return fsolve(eqs, np.zeros(7), xtol=1e-13)


def test_side_slope_settles_to_rigid_body_statics():
    p = validate_vehicle_params({'dynamics': 'nonlinear'})
    road = _slope_road(10.0)
    stage, body, _ = _run(road, p)
    eq = _slope_equilibrium(p, 10.0)
    assert np.degrees(abs(eq[2])) > 9.0
    assert abs(body[-1, 0] - eq[0]) < 1e-6
    assert abs(body[-1, 1] - eq[1]) < 1e-6
    assert abs(body[-1, 2] - eq[2]) < 1e-6
    # the linear model's roll is the small-angle answer, visibly off at 10 degrees
    _, lin, _ = _run(road, {'dynamics': 'linear'})
    assert abs(lin[-1, 2] - eq[2]) > 5e-4


def _energy(stage, X, Z):
    """Total energy [J] from the states, written out: kinetic + springs + tyres + gravity."""
    v = stage.vehicle
    p = stage.params
    names = list(stage.model.state_names)
    col = {n: X[:, i] for i, n in enumerate(names)}
    M = p['body_mass']
    E = col['p_heave'] ** 2 / (2 * M)
    for ax, I in (('roll', p['body_roll_inertia']), ('pitch', p['body_pitch_inertia']),
                  ('yaw', p['body_yaw_inertia'])):
        E = E + col[f'p_{ax}'] ** 2 / (2 * I)
    Ft0 = v.static_tyre
    Fs0 = v.static_spring
    mu = np.array(p['unsprung_mass'])
    heave = stage.vehicle.body_outputs(X, np.zeros_like(X), Z)[:, 0]
    E = E + M * GRAVITY * heave
    for i, c in enumerate(('fl', 'fr', 'rl', 'rr')):
        qt, qs = col[f'q_tire_{c}'], col[f'q_susp_{c}']
        k, kt = p['spring_stiffness'][i], p['tire_stiffness'][i]
        E = E + col[f'p_unsprung_{c}'] ** 2 / (2 * mu[i])
        E = E - Fs0[i] * qs + 0.5 * k * qs ** 2
        qc = np.maximum(qt, -Ft0[i] / kt)                   # no tension: no energy below
        E = E + Ft0[i] * qc + 0.5 * kt * qc ** 2
        E = E + mu[i] * GRAVITY * (Z[:, i] - qt)
    return E


def test_energy_conserved_without_dampers_at_large_angles():
    p = validate_vehicle_params({'dynamics': 'nonlinear', 'damping': [0.0] * 4})
    road = _slope_road(10.0, ramp=0.5, duration=10.6)
    stage, body, X = _run(road, p)
    Z = road[:, 1:5]
    E = _energy(stage, X, Z)
    after = road[:, 0] >= 0.6                      # the road is steady from 0.5 s on
    assert np.degrees(np.abs(body[after, 2]).max()) > 9.0
    # the energy of the motion: above the static equilibrium on the slope
    osc = E[after][0] - _energy_at_rest(stage, p, _slope_equilibrium(p, 10.0), Z[-1])
    assert osc > 1.0
    drift = np.abs(E[after] - E[after][0]).max()
    assert drift < 1e-6 * osc, (drift, osc)


def _energy_at_rest(stage, p, eq, z):
    """Energy of the static equilibrium ``eq`` on the slope (same terms as _energy)."""
    z_b, th, ph = eq[:3]
    zu = eq[3:]
    x, y = np.array(p['corner_x']), np.array(p['corner_y'])
    zc = z_b - x * np.sin(th) + y * np.cos(th) * np.sin(ph)
    names = list(stage.model.state_names)
    X = np.zeros((1, len(names)))
    for i, c in enumerate(('fl', 'fr', 'rl', 'rr')):
        X[0, names.index(f'q_tire_{c}')] = z[i] - zu[i]
        X[0, names.index(f'q_susp_{c}')] = zc[i] - zu[i]
    X[0, names.index('pitch')] = th
    X[0, names.index('roll')] = ph
    return float(_energy(stage, X, z[None])[0])


# -- (d) streaming --------------------------------------------------------------------------
def test_block_invariance_and_state_round_trip():
    p = {'dynamics': 'nonlinear', 'stop_stiffness': [2e5] * 4, 'bump_stop_gap': [0.03] * 4}
    road = _road({'input': 'bump', 'amplitude': 0.08, 'event_length': 0.5, 'speed_kmh': 60.0,
                  'event_position': 3.0, 'event_track': 'right'}, 1.0)
    s1, b1, _ = _run(road, p, cut=1000)
    s2, b2, _ = _run(road, p, cut=77)
    rep = s1.nonlinear_report()
    assert rep['events'] >= 2 and max(rep['stop_contact_s'].values()) > 0
    rep2 = s2.nonlinear_report()
    for key in ('tyre_off_road_s', 'stop_contact_s', 'events', 'samples'):
        assert rep[key] == rep2[key], key
    assert rep2['max_abs_roll_rad'] == pytest.approx(rep['max_abs_roll_rad'], rel=1e-9)
    assert np.allclose(_event_times(s1), _event_times(s2), rtol=0, atol=1e-9)
    scale = np.abs(b1).max(axis=0) + 1e-30
    assert (np.abs(b1 - b2).max(axis=0) / scale).max() < 1e-8
    # save after 400 samples, restore into a new stage, continue: the same bits
    a = VehicleStage(p, DT)
    first = a.process(Block(CH, road[:400])).samples
    state = json.loads(json.dumps(a.get_state()))
    b = VehicleStage(p, DT)
    b.set_state(state)
    rest_a = a.process(Block(CH, road[400:])).samples
    rest_b = b.process(Block(CH, road[400:])).samples
    assert np.array_equal(rest_a, rest_b)
    other = np.vstack([first, rest_a])[:, 1:]          # another split: to tolerance
    assert (np.abs(other - b1).max(axis=0) / scale).max() < 1e-8
    assert a.nonlinear_report() == b.nonlinear_report()


def test_dynamics_parameter_chooses_the_model():
    from suspension_sim.vehicle import NonlinearVehicleStage
    assert type(VehicleStage({}, DT)) is VehicleStage
    assert type(VehicleStage({'dynamics': 'nonlinear'}, DT)) is NonlinearVehicleStage
    from msg_tools.errors import ParameterError
    with pytest.raises(ParameterError, match='vehicle_sim.dynamics'):
        VehicleStage({'dynamics': 'rigid'}, DT)
    with pytest.raises(ParameterError, match='vehicle_sim.model'):
        VehicleStage({'dynamics': 'nonlinear', 'model': 'full_car_seat', 'seat_mass': 80.0,
                      'seat_stiffness': 2e4}, DT)


def test_node_runs_the_nonlinear_model_and_reports_it(ros_context, spin):
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64MultiArray

    from msg_tools.blocks import from_block, to_block
    from suspension_sim.nodes.vehicle_sim import VehicleSimNode

    road = _road({'input': 'bump', 'amplitude': 0.08, 'event_length': 0.5, 'speed_kmh': 60.0,
                  'event_position': 3.0}, 0.5)
    node = VehicleSimNode(context=ros_context, parameter_overrides=[
        Parameter('dynamics', value='nonlinear')])
    peer = Node('peer', context=ros_context)
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=64,
                     reliability=ReliabilityPolicy.RELIABLE)
    got = {'body': [], 'diag': []}
    peer.create_subscription(Float64MultiArray, 'vehicle/body_motion',
                             lambda m: got['body'].append(m), qos)
    peer.create_subscription(DiagnosticArray, 'diagnostics', lambda m: got['diag'].append(m),
                             50)
    pub = peer.create_publisher(Float64MultiArray, 'road/profile', qos)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(node)
    ex.add_node(peer)
    try:
        spin(ex, lambda: pub.get_subscription_count() > 0)
        pub.publish(to_block(Block(CH, road), None, dt=DT))
        spin(ex, lambda: len(got['body']) >= 1)

        def values():
            return [{kv.key: kv.value for kv in s.values} for d in got['diag']
                    for s in d.status if s.name == 'vehicle_sim']
        spin(ex, lambda: any(float(v.get('tyre_off_road_s_FL', 0)) > 0 for v in values()))
        body = from_block(got['body'][0], VehicleStage.output_channels, dt=DT)
        expected = VehicleStage({'dynamics': 'nonlinear'}, DT).process(Block(CH, road))
        assert np.array_equal(body.samples, expected.samples)
        last = [v for v in values() if 'tyre_off_road_s_FL' in v][-1]
        assert last['dynamics'] == 'nonlinear' and 'max_abs_pitch_deg' in last
    finally:
        ex.shutdown()
        peer.destroy_node()
        node.destroy_node()
