"""Modal (transient) stress of the flexible plate (issue 17, item 3; acceptance point 4).

References not written here: Leissa, "The free vibration of rectangular plates", J. Sound
Vib. 31(3) (1973) 257-293, completely free plate (F-F-F-F), nu = 0.3, a/b = 1.5 (the same
values as a/b = 2/3 times 1.5^2): omega a^2 sqrt(rho t / D) = 20.13, 21.60, 46.65, 50.29,
58.20 (36-term Ritz, upper bounds); scipy.signal.cont2discrete(method='foh') for the exact
discrete oscillator; the single-degree-of-freedom steady state at resonance, |q| = p /
(2 zeta omega^2) in quadrature with the force; the eigen-decomposition of the dense FE
matrices (scipy.linalg.eigh) for the inertia-relief flexibility.
"""
from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.linalg
import scipy.signal

from fatigue_node import plate_fe
from fatigue_node.influence_io import write_influence
from fatigue_node.modal_stress import ModalStressModel, foh_modal_filter
from fatigue_node.modes_io import read_modes, write_modes
from fatigue_node.pipeline import FATIGUE_SCHEMA
from fatigue_node.plate_fe import PlateModel, StaticSolution
from fatigue_node.stress_sources import stress_model_from_params
from msg_tools.errors import InputFileError, ParameterError, StateError

E, NU, RHO = 200e9, 0.3, 7850.0


#: A 20 mm mesh (probe stresses within ~5 % of the default 10 mm one): the checks below
#: compare the models on one mesh, and its FE builds in a fraction of a second.
MESH = 0.02


def _fatigue(**kw):
    return FATIGUE_SCHEMA.validate({'stress_dynamics': 'modal', 'plate_mesh_size': MESH, **kw})


def _modal(qs, basis, damping_ratio=0.02, dt=1e-3):
    """A modal model on the quasi-static one's H with this basis."""
    return ModalStressModel(qs.H / qs.kt[:, None, None], qs.probe_names, qs.force_channels,
                            basis, damping_ratio=damping_ratio, dt=dt, kt=qs.kt,
                            natural_frequency_hz=qs.natural_frequency_hz)


@pytest.fixture(scope='module')
def models():
    """The default component: quasi-static and modal (both surfaces), one FE build."""
    qs = stress_model_from_params(FATIGUE_SCHEMA.validate({'plate_mesh_size': MESH}), {})
    modal = stress_model_from_params(_fatigue(), {})
    return qs, modal


def test_foh_filter_is_scipy_cont2discrete():
    f0, zeta, dt = 81.4, 0.02, 1e-3
    w = 2 * np.pi * f0
    sys = (np.array([[0.0, 1.0], [-w * w, -2 * zeta * w]]), np.array([[0.0], [1.0]]),
           np.array([[1.0, 0.0]]), np.array([[0.0]]))
    num, den = scipy.signal.ss2tf(*scipy.signal.cont2discrete(sys, dt, method='foh')[:4])
    b, a = foh_modal_filter(f0, zeta, dt)
    np.testing.assert_allclose(a, den, rtol=1e-12)
    np.testing.assert_allclose(b + a / w ** 2, num[0], rtol=1e-9, atol=1e-9 * abs(num).max())


def test_free_plate_frequencies_vs_leissa():
    a, b, t = 0.45, 0.3, 0.003                     # a/b = 1.5
    plate = PlateModel(a, b, t, E, NU, RHO, nx=30, ny=20)
    f, _, _ = plate.elastic_modes(5, 1e4)
    D = E * t ** 3 / (12 * (1 - NU ** 2))
    lam = 2 * np.pi * f * a ** 2 * np.sqrt(RHO * t / D)
    # measured: 20.093 21.445 46.401 50.088 57.951 (-0.2 ... -0.7 %, below the Ritz bounds)
    np.testing.assert_allclose(lam, [20.13, 21.60, 46.65, 50.29, 58.20], rtol=0.02)


def test_inertia_relief_is_the_elastic_modal_flexibility():
    """u_IR = sum over every elastic mode of phi phi^T f / omega^2 (the static correction's
    basis): stresses of the inertia-relief solve equal the full modal sum (dense eigh).
    """
    plate = PlateModel(0.4, 0.3, 0.003, E, NU, RHO, nx=8, ny=6)
    fm, fb = plate.annulus_load((0.12, 0.08), (30.0, -20.0, 50.0), 0.005, 0.0075)
    ref = plate.surface_stress([[0.1, 0.05], [-0.1, 0.0]],
                               plate.solve_inertia_relief(fm, fb))[..., 0]
    u = []
    for K, M, f in ((plate.K_membrane, plate.M_membrane, fm),
                    (plate.K_bending, plate.M_bending, fb)):
        w2, phi = scipy.linalg.eigh(K.toarray(), M.toarray())
        el = w2 > 1e-8 * w2[-1]
        u.append(phi[:, el] @ ((phi[:, el].T @ f) / w2[el]))
    modal = plate.surface_stress([[0.1, 0.05], [-0.1, 0.0]],
                                 StaticSolution(u[0], u[1], fm, fb))[..., 0]
    np.testing.assert_allclose(modal, ref, rtol=1e-7, atol=1e-7 * abs(ref).max())


def test_elastic_modes_mass_normalised_and_free_of_rigid_motion(models):
    plate = PlateModel(0.4, 0.3, 0.003, E, NU, RHO, nx=16, ny=12)
    f, phi_m, phi_b = plate.elastic_modes(6, 2000.0)
    _, Pb = plate.rigid_modes()
    np.testing.assert_allclose(phi_b.T @ (plate.M_bending @ phi_b), np.eye(6), atol=1e-9)
    assert abs(Pb.T @ (plate.M_bending @ phi_b)).max() < 1e-12
    assert not phi_m.any() and np.all(np.diff(f) >= 0)
    _, modal = models
    assert modal.frequencies_hz[0] == pytest.approx(modal.natural_frequency_hz, rel=1e-9)
    assert modal.frequencies_hz[-1] <= 500.0 and modal.n_modes <= 20


def _steady_harmonic(model, f_hz, n, dt, channel=2, amplitude=1.0):
    t = np.arange(n) * dt
    F = np.zeros((n, len(model.force_channels)))
    F[:, channel] = amplitude * np.sin(2 * np.pi * f_hz * t)
    return t, F


def test_far_below_first_mode_equals_quasi_static(models):
    qs, modal = models
    rng = np.random.default_rng(3)
    n, dt = 3000, 1e-3
    t = np.arange(n) * dt
    F = (200.0 + rng.normal(scale=100.0, size=12) * np.sin(2 * np.pi * 2.0 * t)[:, None]
         + rng.normal(scale=50.0, size=12) * np.sin(2 * np.pi * 3.1 * t + 1.0)[:, None])
    # the tensor (linear in the forces); the signed von Mises flips sign where the trace
    # crosses 0, which turns tiny differences into large ones at a few samples
    s_qs = qs.tensor(F)
    s_m = modal.fresh().tensor(F)
    err = np.sqrt(np.mean((s_m - s_qs) ** 2)) / np.sqrt(np.mean(s_qs ** 2))
    assert err < 0.01            # measured 0.05 % (mode 1 at 81 Hz: (3.1/81)^2 = 0.15 %)


def test_resonance_equals_single_mode_closed_form(models):
    qs, modal = models
    zeta, dt = 0.02, 1e-4
    one = _modal(qs, modal.basis.truncated(1, 500.0), damping_ratio=zeta, dt=dt)
    w1 = 2 * np.pi * one.frequencies_hz[0]
    t, F = _steady_harmonic(one, one.frequencies_hz[0], 15000, dt)      # fz at mount fl
    s = one.tensor(F)[:, :, 0]                                            # sxx (n, P)
    late = t > 1.0                 # 16 time constants 1 / (zeta w1) after the start
    X = np.column_stack([np.sin(w1 * t[late]), np.cos(w1 * t[late])])
    c = np.linalg.lstsq(X, s[late], rcond=None)[0]
    amp = np.hypot(c[0], c[1])
    # closed form: static remainder in phase with the force, mode 1 amplified 1/(2 zeta) in
    # quadrature: |(H - S1 G1^T / w1^2) + S1 G1^T / w1^2 / (2 i zeta)|
    s1 = one.kt * one.basis.stress_shapes[:, 0, 0] * one.basis.mount_shapes[2, 0] / w1 ** 2
    ref = np.hypot(qs.H[:, 0, 2] - s1, s1 / (2 * zeta))
    big = ref > 0.1 * ref.max()
    np.testing.assert_allclose(amp[big], ref[big], rtol=0.02)     # measured 2e-4
    # the spectral form (frequency_response) gives the same steady state
    G = one.frequency_response([0.0, one.frequencies_hz[0]])
    np.testing.assert_allclose(G[0].real, qs.H, rtol=1e-12, atol=1e-12 * abs(qs.H).max())
    np.testing.assert_allclose(abs(G[1][big, 0, 2]), amp[big], rtol=0.02)
    assert (ref / abs(qs.H[:, 0, 2])).max() > 10                   # a real resonance


def test_block_split_invariance_and_state(models):
    _, modal = models
    rng = np.random.default_rng(7)
    F = rng.normal(scale=80.0, size=(2500, 12)) + 30.0
    whole = modal.fresh().equivalent(F)
    m = modal.fresh()
    parts, a = [], 0
    for n in (1, 2, 997, 3, 700, 797):
        if n == 700:                            # checkpoint through JSON mid-stream
            state = json.loads(json.dumps(m.get_state()))
            m = modal.fresh()
            m.set_state(state)
        parts.append(m.equivalent(F[a:a + n]))
        a += n
    split = np.vstack(parts)
    np.testing.assert_allclose(split, whole, rtol=1e-12, atol=1e-12 * abs(whole).max())
    m.reset()
    np.testing.assert_array_equal(m.equivalent(F[:10]), whole[:10])
    with pytest.raises(StateError):
        m.set_state({'kind': 'other'})
    other = stress_model_from_params(_fatigue(modal_damping_ratio=0.05), {})
    with pytest.raises(StateError, match='other modes, damping'):
        other.set_state(m.get_state())
    with pytest.raises(ParameterError, match='fatigue.dt'):
        m.check_dt(2e-3)
    assert m.stateful and m.dt_s == 1e-3 and not getattr(models[0], 'stateful', False)


def test_static_preload_starts_at_rest(models):
    qs, modal = models
    F = np.tile(np.linspace(10.0, 200.0, 12), (50, 1))          # constant forces
    np.testing.assert_allclose(modal.fresh().equivalent(F), qs.equivalent(F), rtol=1e-9,
                               atol=1e-9 * abs(qs.equivalent(F)).max())


def test_dynamics_check_replaces_the_quasi_static_warning(models):
    _, modal = models
    chk = modal.dynamics_check(28.3)              # the thesis scenario's stress band
    assert chk['warning'] is None and chk['stress_dynamics'] == 'modal'
    assert plate_fe.natural_frequency_warning(modal.natural_frequency_hz, 28.3) is not None
    low = _modal(modal, modal.basis.truncated(20, 90.0))
    assert low.n_modes == 1 and 'modal_cutoff_hz' in low.dynamics_check(40.0)['warning']


@pytest.mark.parametrize('suffix', ['.csv', '.npz'])
def test_modes_file_round_trip_and_imported_model(tmp_path, models, suffix):
    qs, modal = models
    b = modal.basis
    mass = np.linspace(0.5, 2.0, b.n_modes)            # shapes scaled to modal mass m_i
    path = write_modes(tmp_path / f'modes{suffix}', b.frequencies_hz, mass,
                       b.mount_shapes * np.sqrt(mass), b.force_channels,
                       b.stress_shapes * np.sqrt(mass), b.probe_names)
    back = read_modes(path)
    np.testing.assert_allclose(back.frequencies_hz, b.frequencies_hz, rtol=1e-15)
    np.testing.assert_allclose(back.mount_shapes, b.mount_shapes, rtol=1e-14)
    np.testing.assert_allclose(back.stress_shapes, b.stress_shapes, rtol=1e-14)
    h = write_influence(tmp_path / f'h{suffix}', qs.H, qs.probe_names, qs.force_channels,
                        qs.probe_xy)
    imported = stress_model_from_params(_fatigue(stress_source='influence_file',
                                                 influence_file=str(h), modes_file=str(path)),
                                        {})
    F = np.random.default_rng(2).normal(scale=100.0, size=(400, 12))
    ref = modal.fresh().equivalent(F)
    np.testing.assert_allclose(imported.equivalent(F), ref, rtol=1e-9,
                               atol=1e-9 * abs(ref).max())


_GOOD = ('kind,name,component,m1\nfrequency_hz,,,80\nmodal_mass_kg,,,1\nmount,fz_fl,,0.5\n'
         'stress,A,sxx,1e6\nstress,A,syy,1e6\nstress,A,sxy,0\n')


@pytest.mark.parametrize('text, match', [
    ('', 'no header line'),
    ('probe,component,m1\n', 'header must start with kind,name,component'),
    ('kind,name,component\n', 'no mode columns'),
    (_GOOD.replace('frequency_hz,,,80', 'frequency_hz,,,-1'), 'frequency_hz: expected positive'),
    (_GOOD.replace('modal_mass_kg,,,1', 'modal_mass_kg,,,0'), 'modal_mass_kg: expected positive'),
    (_GOOD.replace('modal_mass_kg,,,1\n', ''), 'no modal_mass_kg row'),
    (_GOOD.replace('mount,fz_fl,,0.5', 'mount,fz_fl,,x'), 'line 4 column m1: expected a number'),
    (_GOOD.replace('mount,fz_fl,,0.5\n', ''), 'no mount rows'),
    (_GOOD.replace('stress,A,sxy,0\n', ''), r"probe 'A': missing stress rows for \['sxy'\]"),
    (_GOOD.replace('stress,A,sxy', 'stress,A,szz'), 'component must be sxx, syy or sxy'),
    (_GOOD.replace('stress,A,sxy', 'stress,A,syy'), 'given twice'),
    (_GOOD.replace('mount,', 'mode,'), 'kind must be one of'),
    (_GOOD + 'stress,B,sxx,1,2\n', 'line 8: expected 4 fields'),
    (_GOOD.replace('stress,A,sxx,1e6', 'stress,A,sxx,inf'), 'stress: expected finite'),
])
def test_modes_file_bad_csv(tmp_path, text, match):
    path = tmp_path / 'bad.csv'
    path.write_text(text)
    with pytest.raises(InputFileError, match=match):
        read_modes(path)


def test_modes_file_bad_npz_paths_and_params(tmp_path, models):
    path = tmp_path / 'bad.npz'
    np.savez(path, frequencies_hz=np.array([80.0]))
    with pytest.raises(InputFileError, match="missing array 'modal_masses_kg'"):
        read_modes(path)
    with pytest.raises(InputFileError, match='no such modes file'):
        read_modes(tmp_path / 'none.npz')
    (tmp_path / 'm.txt').write_text('x')
    with pytest.raises(InputFileError, match='expected a .csv or .npz'):
        read_modes(tmp_path / 'm.txt')
    ok = tmp_path / 'ok.csv'
    ok.write_text(_GOOD)
    with pytest.raises(ParameterError, match='fatigue.modes_file'):
        stress_model_from_params(_fatigue(modes_file=str(ok)), {})        # with plate_fe
    qs, _ = models
    h = write_influence(tmp_path / 'h.csv', qs.H, qs.probe_names, qs.force_channels)
    with pytest.raises(ParameterError, match='fatigue.modes_file'):       # none given
        stress_model_from_params(_fatigue(stress_source='influence_file',
                                          influence_file=str(h)), {})
    with pytest.raises(ParameterError, match='fatigue.modes_file.*missing probes'):
        stress_model_from_params(_fatigue(stress_source='influence_file',
                                          influence_file=str(h), modes_file=str(ok)), {})


def test_fatigue_stage_and_study_flag_with_the_modal_model(models):
    from fatigue_node.pipeline import FatigueStage
    from msg_tools.blocks import Block
    from suspension_fatigue.study import quasi_static_flag
    _, modal = models
    # one linear component: the signed von Mises' sign flips would widen the stress band
    fp = _fatigue(spectral_nperseg=256, equivalent_stress='component', stress_component='sxx')
    rng = np.random.default_rng(4)
    t = np.arange(2000) * 1e-3
    # starts smoothly (zero slope, as from rest): no start-up ringing widens the band
    F = 100.0 + 30.0 * np.cos(2 * np.pi * 5.0 * t)[:, None] * rng.normal(size=12)
    stages = [FatigueStage(fp, modal) for _ in range(2)]      # one model shared, as studies do
    for stage in stages:
        for a in range(0, 2000, 500):
            stage.process(Block(('t',) + modal.force_channels,
                                np.column_stack([t[a:a + 500], F[a:a + 500]])))
    np.testing.assert_array_equal(stages[0].current_damage(), stages[1].current_damage())
    chk = stages[0].summary()['quasi_static_check']
    assert chk['stress_dynamics'] == 'modal' and chk['warning'] is None
    flag = quasi_static_flag(chk)
    assert flag['ok'] and flag['advice'].startswith('modal stress model')
