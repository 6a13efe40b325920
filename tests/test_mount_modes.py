"""Mount modes against an independent derivation of the 6x6 mass and stiffness matrices.

The reference matrices come from the energies, with point kinematics by ``np.cross``:
``V = 1/2 sum_i delta_i^T K_i delta_i`` with ``delta_i = u + theta x p_i`` and
``T = 1/2 sum_k m_k |v + omega x r_k|^2`` for a cloud of point masses, read off by
polarization (exact for quadratic forms), not from the code's G-matrix assembly.
"""
import numpy as np
import pytest
import scipy.linalg

from msg_tools.errors import ParameterError
from suspension_sim.component import (ComponentParams, component_modes,
                                      component_params_from_dict, damping_matrix, mass_matrix,
                                      mount_modes, stiffness_matrix)


def _polarize(energy):
    """Matrix Q of a quadratic form energy(q) = 1/2 q^T Q q."""
    E = np.eye(6)
    Q = np.empty((6, 6))
    for i in range(6):
        for j in range(6):
            Q[i, j] = energy(E[i] + E[j]) - energy(E[i]) - energy(E[j])
    return Q


def _reference_K(offsets, k):
    def V(q):
        u, th = q[:3], q[3:]
        d = u + np.cross(th, offsets)
        return 0.5 * np.sum(k * d * d)
    return _polarize(V)


def _reference_M(r, m):
    def T(qd):
        v, w = qd[:3], qd[3:]
        vel = v + np.cross(w, r)
        return 0.5 * np.sum(m[:, None] * vel * vel)
    return _polarize(T)


def _random_component(rng, n_mounts):
    # a rigid cloud of point masses: its CG and inertia tensor define the component
    r = rng.normal(size=(8, 3)) * [0.2, 0.15, 0.03]
    m = rng.uniform(0.2, 2.0, size=8)
    r = r - (m[:, None] * r).sum(axis=0) / m.sum()
    J = sum(mk * (rk @ rk * np.eye(3) - np.outer(rk, rk)) for mk, rk in zip(m, r))
    offsets = np.column_stack([rng.uniform(-0.25, 0.25, n_mounts),
                               rng.uniform(-0.2, 0.2, n_mounts),
                               rng.uniform(-0.06, 0.02, n_mounts)])
    k = rng.uniform(3e3, 3e4, size=(n_mounts, 3))
    c = rng.uniform(5.0, 60.0, size=(n_mounts, 3))
    cp = ComponentParams(mass=float(m.sum()), inertia=J, cg=np.array([0.3, -0.2, 0.4]),
                         mount_names=tuple(f'm{i}' for i in range(n_mounts)),
                         mount_offsets=offsets, mount_stiffness=k, mount_damping=c)
    return cp, r, m


@pytest.mark.parametrize('seed,n_mounts', [(0, 3), (1, 4), (2, 5), (3, 7)])
def test_mount_modes_against_energy_derivation(seed, n_mounts):
    rng = np.random.default_rng(seed)
    cp, r, m = _random_component(rng, n_mounts)
    K_ref = _reference_K(cp.mount_offsets, cp.mount_stiffness)
    M_ref = _reference_M(r, m)
    np.testing.assert_allclose(stiffness_matrix(cp), K_ref, rtol=0,
                               atol=1e-9 * np.abs(K_ref).max())
    np.testing.assert_allclose(mass_matrix(cp), M_ref, rtol=0, atol=1e-9 * np.abs(M_ref).max())
    C_ref = _reference_K(cp.mount_offsets, cp.mount_damping)     # same form as stiffness
    np.testing.assert_allclose(damping_matrix(cp), C_ref, rtol=0,
                               atol=1e-9 * np.abs(C_ref).max())
    f_ref = np.sqrt(scipy.linalg.eigvalsh(K_ref, M_ref)) / (2 * np.pi)
    f = np.array([md['frequency_hz'] for md in mount_modes(cp)])
    np.testing.assert_allclose(f, np.sort(f_ref), rtol=1e-9)
    # damping: the damped eigenvalues of the reference second-order system
    A = np.block([[np.zeros((6, 6)), np.eye(6)],
                  [-np.linalg.solve(M_ref, K_ref), -np.linalg.solve(M_ref, C_ref)]])
    lam = np.linalg.eigvals(A)
    lam = lam[lam.imag > 0]
    ours = np.array([complex(*md['eigenvalue']) for md in mount_modes(cp)])
    np.testing.assert_allclose(np.sort_complex(ours), np.sort_complex(lam), rtol=1e-9)


def test_symmetric_layout_closed_form():
    """Four equal mounts at (+-a, +-b, -h): heave and yaw decouple; x-pitch and y-roll pairs
    solve 2x2 eigenproblems in closed form.
    """
    a, b, h = 0.175, 0.125, 0.08
    kx, ky, kz = 6e3, 8e3, 1.75e4
    cz = 22.0
    cp = component_params_from_dict({
        'mount_positions': [a, b, -h, a, -b, -h, -a, b, -h, -a, -b, -h],
        'mount_stiffness': [kx, ky, kz], 'mount_damping': [14.0, 14.0, cz]})
    m, Ixx, Iyy, Izz = cp.mass, cp.inertia[0, 0], cp.inertia[1, 1], cp.inertia[2, 2]
    w2 = [4 * kz / m, 4 * (kx * b * b + ky * a * a) / Izz]

    def pair(k_t, k_r, k_c, inertia):
        # [k_t, k_c; k_c, k_r] v = w^2 [m, 0; 0, inertia] v
        A, B, C = m * inertia, -(k_t * inertia + k_r * m), k_t * k_r - k_c ** 2
        disc = np.sqrt(B * B - 4 * A * C)
        return [(-B - disc) / (2 * A), (-B + disc) / (2 * A)]
    w2 += pair(4 * kx, 4 * kx * h * h + 4 * kz * a * a, -4 * kx * h, Iyy)   # x-pitch
    w2 += pair(4 * ky, 4 * ky * h * h + 4 * kz * b * b, 4 * ky * h, Ixx)    # y-roll
    f_ref = np.sort(np.sqrt(w2)) / (2 * np.pi)
    modes = mount_modes(cp)
    np.testing.assert_allclose([md['frequency_hz'] for md in modes], f_ref, rtol=1e-9)
    heave = [md for md in modes if md['label'] == 'mount z']
    assert len(heave) == 1
    assert heave[0]['damping_ratio'] == pytest.approx(4 * cz / (2 * np.sqrt(4 * kz * m)),
                                                      rel=1e-9)
    assert heave[0]['decoupling']['z'] == pytest.approx(1.0, abs=1e-12)
    # the rocking pairs couple translation and rotation because h != 0
    fore_aft = [md for md in modes if md['label'].startswith('mount x')][0]
    assert 1e-3 < fore_aft['decoupling']['pitch'] < 0.5
    assert fore_aft['decoupling']['x'] + fore_aft['decoupling']['pitch'] == pytest.approx(1.0)


def test_default_modes_labels_and_params_tree():
    modes = component_modes({'mount_force': {}, 'vehicle_sim': {'corner_x': [1.15] * 2 +
                                                                [-1.65] * 2}})
    assert len(modes) == 6
    assert {md['label'] for md in modes} == {'mount x', 'mount y', 'mount z', 'mount roll',
                                             'mount pitch', 'mount yaw'}
    for md in modes:
        assert 10 < md['frequency_hz'] < 60
        assert 0.05 < md['damping_ratio'] < 0.3
        assert sum(md['decoupling'].values()) == pytest.approx(1.0)
        assert set(md['mount_displacement']) == {'fl', 'fr', 'rl', 'rr'}
        assert md['source'] == 'mount'
    with pytest.raises(ParameterError, match='mount_force'):
        component_modes({'vehicle_sim': {}})


def test_modes_command_includes_the_mount_modes(capsys):
    import json
    from suspension_fatigue.cli import main
    assert main(['modes', '--json']) == 0
    doc = json.loads(capsys.readouterr().out)
    assert [m['label'] for m in doc['component_modes']][3] == 'mount z'
    assert doc['component_modes'][3]['frequency_hz'] == pytest.approx(25.05, abs=0.01)
    assert main(['modes', '--set', 'mount_force.location=corner',
                 '--set', 'mount_force.body_width=0.2']) == 2
    assert 'mount_force.location' in capsys.readouterr().err
