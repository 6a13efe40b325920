"""Plate FE benchmarks against closed-form references (issue 6 acceptance: within 2 %).

References: Navier double series for the simply supported plate (Timoshenko & Woinowsky-
Krieger, *Theory of Plates and Shells*, 2nd ed., sec. 30, table 8: w = 0.00406 q a^4 / D,
M = 0.0479 q a^2 at the centre for nu = 0.3); Euler-Bernoulli beam theory; F/A; rigid-body
dynamics of a free beam; Leissa, *Vibration of Plates*, NASA SP-160 (1969), completely free
square plate, nu = 0.3: omega a^2 sqrt(rho t / D) = 13.468; Kirsch (Kt = 3 for a small hole).
"""
from __future__ import annotations

import numpy as np
import pytest

from fatigue_node import plate_fe
from fatigue_node.plate_fe import (PlateModel, bolt_hole_kt, graded_grid,
                                   natural_frequency_warning, plate_stress_model)
from msg_tools.errors import ModelError, ParameterError

E, NU, RHO = 200e9, 0.3, 7850.0


def _edge_load(plate, x_edge, total, per_node, comp):
    """Total force on the nodes of the edge x = x_edge with trapezoidal (consistent) weights."""
    x = plate.nodes_xy[:, 0]
    nodes = np.flatnonzero(np.abs(x - x_edge) < 1e-12)
    w = np.ones(len(nodes))
    w[[0, -1]] = 0.5
    f = np.zeros(per_node * plate.n_nodes)
    f[per_node * nodes + comp] = total * w / w.sum()
    return f, nodes


def navier(a, b, q, D, nu, terms=199):
    """Centre deflection and moment M_x of a simply supported a x b plate under pressure q."""
    m = np.arange(1, terms + 1, 2)[:, None]
    n = np.arange(1, terms + 1, 2)[None, :]
    s = np.sin(m * np.pi / 2) * np.sin(n * np.pi / 2)
    W = 16 * q / (np.pi ** 6 * D * m * n * (m ** 2 / a ** 2 + n ** 2 / b ** 2) ** 2)
    w = np.sum(W * s)
    Mx = np.sum(D * W * np.pi ** 2 * (m ** 2 / a ** 2 + nu * n ** 2 / b ** 2) * s)
    return w, Mx


def test_navier_reference_matches_textbook_coefficients():
    D = 1.0
    w, M = navier(1.0, 1.0, 1.0, D, 0.3)
    assert w == pytest.approx(0.00406, rel=1e-3)
    assert M == pytest.approx(0.0479, rel=1e-3)


def test_simply_supported_plate_vs_navier():
    a, t, q = 1.0, 0.01, 1e3
    D = E * t ** 3 / (12 * (1 - NU ** 2))
    plate = PlateModel(a, a, t, E, NU, RHO, nx=16, ny=16, origin=(0.0, 0.0))
    x, y = plate.nodes_xy.T
    fixed = []
    for k in range(plate.n_nodes):     # hard simple support: w = 0, tangential rotation = 0
        if np.isclose(x[k], 0) or np.isclose(x[k], a):
            fixed += [3 * k, 3 * k + 2]
        if np.isclose(y[k], 0) or np.isclose(y[k], a):
            fixed += [3 * k, 3 * k + 1]
    sol = plate.solve(None, plate.pressure_load(q), (), fixed)
    w_ref, M_ref = navier(a, a, q, D, NU)
    w = sol.u_bending[3 * plate.node_at(a / 2, a / 2), 0]
    M = plate.moments([[a / 2, a / 2]], sol.u_bending)[0, :, 0]
    assert abs(w / w_ref - 1) < 0.02            # measured -0.07 %
    assert abs(M[0] / M_ref - 1) < 0.02         # measured +0.006 %
    assert M[1] == pytest.approx(M[0], rel=1e-9)   # square: Mx = My
    # surface stress: top in tension (plate bulges towards +z), 6 M / t^2
    s = plate.surface_stress([[a / 2, a / 2]], sol)[0, :, 0, 0]
    np.testing.assert_allclose(s, [6 * M[0] / t ** 2, -6 * M[0] / t ** 2], rtol=1e-12)


@pytest.mark.parametrize('nu', [0.0, 0.3])
def test_cantilever_strip_vs_beam_theory(nu):
    L, b, t, P = 0.3, 0.03, 0.003, 10.0
    plate = PlateModel(L, b, t, E, nu, RHO, nx=40, ny=4, origin=(0.0, -b / 2))
    root = np.flatnonzero(np.isclose(plate.nodes_xy[:, 0], 0.0))
    fixed = [3 * k + d for k in root for d in range(3)]
    f, tip = _edge_load(plate, L, P, 3, 0)
    sol = plate.solve(None, f, (), fixed)
    second_moment = b * t ** 3 / 12
    delta = sol.u_bending[3 * tip, 0].mean()
    # measured -1.0 % (nu 0.3)
    assert abs(delta / (P * L ** 3 / (3 * E * second_moment)) - 1) < 0.02
    # bending stress at mid-span, top surface in compression (hogging under an upward load)
    s_top = plate.surface_stress([[L / 2, 0.0]], sol)[0, 0, 0, 0]
    assert abs(s_top / (-P * (L / 2) * (t / 2) / second_moment) - 1) < 0.02


def test_in_plane_tension_free_plate_equals_F_over_A():
    L, b, t, F = 0.3, 0.03, 0.003, 1000.0
    plate = PlateModel(L, b, t, E, NU, RHO, nx=30, ny=6, origin=(0.0, -b / 2))
    f1, _ = _edge_load(plate, L, F, 2, 0)
    f0, _ = _edge_load(plate, 0.0, -F, 2, 0)
    sol = plate.solve_inertia_relief(f0 + f1, None)
    s = plate.surface_stress([[L / 2, 0.0], [L / 3, b / 4]], sol)[..., 0]
    np.testing.assert_allclose(s[..., 0], F / (b * t), rtol=1e-9)
    np.testing.assert_allclose(s[..., 1:], 0.0, atol=1e-9 * F / (b * t))
    np.testing.assert_allclose(sol.acc_membrane[:, 0], 0.0, atol=1e-9)


def test_inertia_relief_free_bar_axial_load():
    # force F at x = L on a free bar: rigid acceleration F/m, sigma(x) = F/A * x/L
    L, b, t, F = 0.3, 0.03, 0.003, 1000.0
    plate = PlateModel(L, b, t, E, NU, RHO, nx=30, ny=3, origin=(0.0, -b / 2))
    f, _ = _edge_load(plate, L, F, 2, 0)
    sol = plate.solve_inertia_relief(f, None)
    assert sol.acc_membrane[0, 0] == pytest.approx(F / (RHO * L * b * t), rel=1e-9)
    xs = np.array([0.05, 0.1, 0.2, 0.25])
    s = plate.surface_stress(np.column_stack([xs, 0 * xs]), sol)[:, 0, 0, 0]
    np.testing.assert_allclose(s, F / (b * t) * xs / L, rtol=1e-3)


def test_inertia_relief_free_beam_transverse_tip_load():
    # free beam, tip force P: inertial load balances it; |M(x)| = P x^2 (L - x) / L^2
    L, b, t, P = 0.3, 0.03, 0.003, 10.0
    plate = PlateModel(L, b, t, E, NU, RHO, nx=60, ny=4, origin=(0.0, -b / 2))
    f, _ = _edge_load(plate, L, P, 3, 0)
    sol = plate.solve_inertia_relief(None, f)
    xs = np.array([0.1, 0.2, 0.25])
    M = plate.moments(np.column_stack([xs, 0 * xs]), sol.u_bending)[:, 0, 0] * b
    np.testing.assert_allclose(-M, P * xs ** 2 * (L - xs) / L ** 2, rtol=0.02)


@pytest.fixture(scope='module')
def component():
    """The default component plate (0.4 x 0.3 x 0.003 m) with unit loads on its 4 mounts."""
    grid = dict(x_nodes=graded_grid(-0.2, 0.2, 0.02, (-0.175, 0.175)),
                y_nodes=graded_grid(-0.15, 0.15, 0.02, (-0.125, 0.125)))
    plate = PlateModel(0.4, 0.3, 0.003, E, NU, RHO, **grid)
    mounts = plate_fe.default_mount_positions((0.4, 0.3))
    fm, fb = [], []
    for m in mounts:
        for axis in range(3):
            force = np.zeros(3)
            force[axis] = 1.0
            a, c = plate.annulus_load(m[:2], force)
            fm.append(a)
            fb.append(c)
    return plate, mounts, np.column_stack(fm), np.column_stack(fb)


def test_annulus_load_resultant_and_moment_exact(component):
    plate, mounts, fm, fb = component
    Pm, Pb = plate.rigid_modes()
    # column 3k+2 = unit fz at mount k: resultant 1, moments y, -x about the CG
    for k, (x, y, _) in enumerate(mounts):
        np.testing.assert_allclose(Pb.T @ fb[:, 3 * k + 2], [1.0, y, -x], atol=1e-14)
        np.testing.assert_allclose(Pm.T @ fm[:, 3 * k], [1.0, 0.0, -y], atol=1e-14)
        np.testing.assert_allclose(Pm.T @ fm[:, 3 * k + 1], [0.0, 1.0, x], atol=1e-14)


def test_inertia_relief_equilibrium_and_support_independence(component):
    plate, mounts, fm, fb = component
    Pm, Pb = plate.rigid_modes()
    sol = plate.solve_inertia_relief(fm, fb)
    # applied + inertial loads in equilibrium (relative to the applied resultants)
    assert np.abs(Pm.T @ sol.f_membrane).max() < 1e-9 * np.abs(Pm.T @ fm).max()
    assert np.abs(Pb.T @ sol.f_bending).max() < 1e-9 * np.abs(Pb.T @ fb).max()
    # the reference supports carry nothing (round-off of K u against 1 N loads)
    sm, sb = plate.default_supports()
    assert np.abs((plate.K_bending @ sol.u_bending - sol.f_bending)[list(sb)]).max() < 1e-7
    assert np.abs((plate.K_membrane @ sol.u_membrane - sol.f_membrane)[list(sm)]).max() < 1e-7
    # other supports (interior nodes, different dofs): the same displacements and stresses
    n1, n2, n3 = (plate.node_at(0.05, -0.02), plate.node_at(-0.1, 0.1),
                  plate.node_at(0.15, 0.12))
    alt = plate.solve_inertia_relief(fm, fb, supports_membrane=(2 * n1 + 1, 2 * n2,
                                                                2 * n2 + 1),
                                     supports_bending=(3 * n1, 3 * n2, 3 * n3))
    pts = np.concatenate([plate_fe.probe_points(m[:2]) for m in mounts])
    s0, s1 = plate.surface_stress(pts, sol), plate.surface_stress(pts, alt)
    assert np.abs(s1 - s0).max() < 1e-9 * np.abs(s0).max()
    np.testing.assert_allclose(alt.u_bending, sol.u_bending, atol=1e-9 * np.abs(
        sol.u_bending).max())
    collinear = [3 * plate.node_at(x, 0.0) for x in (-0.1, 0.0, 0.1)]     # w on one line
    with pytest.raises(ModelError, match='reference supports'):
        plate.solve_inertia_relief(fm, fb, supports_bending=collinear)


def test_free_square_plate_first_frequency_vs_leissa():
    a, t = 0.3, 0.003
    plate = PlateModel(a, a, t, E, NU, RHO, nx=24, ny=24)
    D = E * t ** 3 / (12 * (1 - NU ** 2))
    f = plate.natural_frequencies(3)
    lam = 2 * np.pi * f * a ** 2 * np.sqrt(RHO * t / D)
    np.testing.assert_allclose(lam, [13.468, 19.596, 24.270], rtol=0.02)


def test_component_model_layout_symmetry_and_cache():
    m = plate_stress_model(mesh_size=0.02)
    assert m.probe_names[:3] == ('fl_p0_top', 'fl_p0_bot', 'fl_p1_top')
    assert m.H.shape == (32, 3, 12)
    np.testing.assert_allclose(m.probe_xy[0], [0.175 + 0.015, 0.125])
    # bending only from fz: bottom = -top; membrane only from fx, fy: bottom = top
    top, bot = m.H[0::2], m.H[1::2]
    np.testing.assert_allclose(bot[:, :, 2::3], -top[:, :, 2::3], atol=1e-9)
    np.testing.assert_allclose(bot[:, :, 0::3], top[:, :, 0::3], atol=1e-9)
    # mirror y -> -y maps fl <-> fr, probe p1 (+y) <-> p3 (-y), sxy -> -sxy
    fl_fz = top[0:4, :, 2]                        # fl probes under fz_fl
    fr_fz = top[4:8, :, 5]                        # fr probes under fz_fr
    np.testing.assert_allclose(fr_fz[[0, 3, 2, 1]] * [1, 1, -1], fl_fz,
                               rtol=1e-8, atol=1e-6 * np.abs(fl_fz).max())
    assert plate_stress_model(mesh_size=0.02) is m            # cached per parameter set
    other = plate_stress_model(footprint=(0.5, 0.3), mesh_size=0.02)
    assert not np.allclose(other.H, m.H)
    np.testing.assert_allclose(other.probe_xy[0], [0.225 + 0.015, 0.125])


def test_component_frequency_warning():
    m = plate_stress_model(mesh_size=0.02)
    assert 60.0 < m.natural_frequency_hz < 110.0       # free 0.4 x 0.3 x 3 mm steel: ~81 Hz
    assert natural_frequency_warning(m.natural_frequency_hz, 20.0) is None
    msg = natural_frequency_warning(m.natural_frequency_hz, 50.0)
    assert 'below 3 x the upper frequency' in msg
    assert 'unknown' in natural_frequency_warning(None, 20.0)


def test_bolt_hole_kt():
    assert bolt_hole_kt(1e-6, 1.0) == pytest.approx(3.0, rel=1e-5)    # Kirsch, infinite plate
    assert bolt_hole_kt(0.01, 0.05) == pytest.approx((2 + 0.8 ** 3) / 0.8)
    with pytest.raises(ParameterError, match='hole_diameter'):
        bolt_hole_kt(0.05, 0.05)


def test_component_model_rejects_bad_geometry():
    with pytest.raises(ParameterError, match='mount_force.mount_positions'):
        plate_stress_model(mount_positions=(0.199, 0.1, 0, 0.1, -0.1, 0, -0.1, 0.1, 0,
                                            -0.1, -0.1, 0), mesh_size=0.02)
    with pytest.raises(ParameterError, match='mount_force.mount_positions'):
        plate_stress_model(mount_positions=(0.1, 0.1, 0.0), mesh_size=0.02)
    with pytest.raises(ParameterError, match='fatigue.plate_mesh_size'):
        plate_stress_model(mesh_size=0.0)
    with pytest.raises(ParameterError, match='fatigue.extra_probes'):
        plate_stress_model(extra_probes=(0.3, 0.0), mesh_size=0.02)
    with pytest.raises(ParameterError, match='fatigue.extra_probes'):
        plate_stress_model(extra_probes=(0.1,), mesh_size=0.02)
    with pytest.raises(ParameterError, match='mount_force.component_thickness'):
        plate_stress_model(thickness=0.1, mesh_size=0.02)
    with pytest.raises(ParameterError, match='point'):
        PlateModel(0.4, 0.3, 0.003).interpolation([[0.5, 0.0]])
