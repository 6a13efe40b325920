"""The fast spectral path (issue 16, bench floor): the same numbers as the definitions.

* the vectorised closed forms (``spectral_damage_vectors``) equal FLife's estimators one PSD at
  a time (``spectral_damage``) to 1e-10, with the same 0 / nan / inf cases;
* the one-way spectra from the component's modal decomposition per mount set (``V^-1 B`` per
  placement, no frequency response formed) equal the frequency-response route (the factors
  ``H H_F L``) to rounding;
* the placement-dependent input matrix equals the component model's.
"""
import numpy as np
import pytest

from fatigue_node.materials import load_material
from fatigue_node.sn import SNCurve
from fatigue_node.spectral import (SPECTRAL_METHODS, spectral_damage, spectral_damage_vectors,
                                   spectral_moments)


def _psds():
    rng = np.random.default_rng(7)
    f = np.geomspace(0.2, 50.0, 400)
    G = np.zeros((f.size, 24))
    for p in range(G.shape[1]):
        for _ in range(rng.integers(1, 4)):
            fc, z, a = rng.uniform(1, 20), rng.uniform(0.02, 0.3), rng.uniform(1e12, 1e14)
            G[:, p] += a / ((1 - (f / fc) ** 2) ** 2 + (2 * z * f / fc) ** 2)
    G[:, 0] = 0.0                                   # constant stress: 0
    M = spectral_moments(f, G)
    # Dirlik undefined (power in one bin: D1 = 0): nan
    line = spectral_moments(np.array([1.0, 2.0, 3.0]), np.array([0.0, 1e14, 0.0]))
    for j in M:
        M[j][1] = line[j]
    mean = rng.uniform(-1e8, 3e8, G.shape[1])
    mean[2] = 5e9                                   # above S_u: static failure, inf
    return M, mean


@pytest.mark.filterwarnings('ignore::RuntimeWarning')        # FLife's own, on the line PSD
@pytest.mark.parametrize('rule,benefit', [('goodman', False), ('goodman', True),
                                          ('gerber', False), ('morrow', True), ('none', False)])
def test_vectorised_closed_forms_equal_flife_per_psd(rule, benefit):
    M, mean = _psds()
    sn = SNCurve(load_material(), rule, 'none', compressive_mean_benefit=benefit)
    vec = spectral_damage_vectors(M, 600.0, sn, mean, SPECTRAL_METHODS)
    for method in SPECTRAL_METHODS:
        ref = np.array([spectral_damage(None, None, 600.0, sn, float(mean[i]), method,
                                        moments={j: float(M[j][i]) for j in M})
                        for i in range(mean.size)])
        v = vec[method]
        assert np.array_equal(np.isnan(v), np.isnan(ref)), method
        assert np.array_equal(np.isinf(v), np.isinf(ref)), method
        assert np.array_equal(v == 0, ref == 0), method
        ok = np.isfinite(ref) & (ref > 0)
        assert ok.sum() >= 18
        np.testing.assert_allclose(v[ok], ref[ok], rtol=1e-10, atol=0, err_msg=method)
    assert vec['narrow_band'][0] == 0.0 and np.isnan(vec['dirlik'][1])
    if rule != 'none':
        assert np.isinf(vec['dirlik'][2])


def test_vectorised_closed_forms_refuse_knee_and_swt():
    from msg_tools.errors import ParameterError
    M, mean = _psds()
    for sn in (SNCurve(load_material(), 'goodman', 'haibach'),
               SNCurve(load_material(), 'swt', 'none')):
        with pytest.raises(ParameterError, match='sn_extension'):
            spectral_damage_vectors(M, 1.0, sn, mean)


def test_component_input_matrix_is_the_models():
    from suspension_sim.component import component_model, component_params_from_dict
    from suspension_sim.frf import component_input_matrix
    for mp in ({}, {'location': 'custom', 'location_xyz': [0.3, -0.2, 0.4]},
               {'location': 'cg', 'gravity': 0.0}):
        cp = component_params_from_dict(mp)
        assert np.array_equal(component_input_matrix(cp),
                              component_model(cp, gravity_tilt=True).B)


def test_equivalent_psd_from_force_factor_equals_the_factor_form():
    from fatigue_node.spectral_stress import (equivalent_psd_from_factor,
                                              equivalent_psd_from_force_factor,
                                              stress_factor_from_force_factor)
    rng = np.random.default_rng(3)
    H = rng.normal(size=(5, 3, 12)) * 1e4
    FL = rng.normal(size=(12, 40, 2)) + 1j * rng.normal(size=(12, 40, 2))
    K = stress_factor_from_force_factor(H, FL)
    np.testing.assert_allclose(K, np.einsum('pcj,jfr->fpcr', H, FL), rtol=1e-13)
    for method, comp in (('signed_von_mises', None), ('component', 'sxy')):
        np.testing.assert_allclose(equivalent_psd_from_force_factor(H, FL, method, comp),
                                   equivalent_psd_from_factor(K, method, comp), rtol=1e-12)


@pytest.mark.slow
@pytest.mark.parametrize('location', ['corner', 'custom'])
def test_modal_one_way_spectra_equal_the_frequency_response_route(location):
    """The fast route (mount-set modal data, the CG placed on a cached component) against
    the frequency responses formed per configuration on a fresh component (the route used
    when the component's eigenvectors are ill-conditioned).
    """
    from fatigue_node.spectral_stress import equivalent_psd_from_factor, stress_factor
    from suspension_fatigue.config import params_from_tree
    from suspension_fatigue.spectral import SpectralCache, stress_spectra
    mp = {'location': location}
    if location == 'custom':
        mp['location_xyz'] = [0.4, 0.1, 0.45]
    p = params_from_tree({'road_profile': {'two_track': 'correlated'}, 'mount_force': mp})
    fast_cache = SpectralCache()
    other = params_from_tree({'mount_force': {'location': 'cg'}})
    stress_spectra(other, False, fast_cache)        # the mount set's component resolved first
    fast = stress_spectra(p, False, fast_cache, factors=True)

    slow_cache = SpectralCache()
    slow_cache.component_modal = lambda cp, f: (None, None)      # not modal: formed FRFs
    slow = stress_spectra(p, False, slow_cache, factors=True)
    K = stress_factor(fast['stress_model'].H, fast['force_frf'], fast['input_factor'])
    np.testing.assert_allclose(fast['stress_factor'], K, rtol=1e-9,
                               atol=1e-12 * np.abs(K).max())
    np.testing.assert_allclose(fast['G_eq'], equivalent_psd_from_factor(K), rtol=1e-10)
    for key in ('G_eq', 'mean', 'var_deflection', 'static_deflection', 'var_component_acc',
                'var_point_acc', 'var_point_disp', 'var_travel', 'var_tyre'):
        np.testing.assert_allclose(fast[key], slow[key], rtol=1e-10, err_msg=key)
    for j in fast['moments']:
        np.testing.assert_allclose(fast['moments'][j], spectral_moments(
            fast['f'], slow['G_eq'])[j], rtol=1e-10)
    assert fast['band_upper_hz'] == pytest.approx(slow['band_upper_hz'], rel=1e-12)
    np.testing.assert_array_equal(fast['component'].cg, slow['component'].cg)


@pytest.mark.slow
def test_placement_quadratic_forms_equal_the_direct_route():
    """A mount set's PSDs and variances as quadratic forms of the CG (built after
    ``FORMS_AFTER`` placements) against each placement evaluated directly, on placements
    spread over the body (the forms' terms could cancel: 1e-10 holds).
    """
    from suspension_fatigue.config import params_from_tree
    from suspension_fatigue.spectral import SpectralCache, stress_spectra
    forms, direct = SpectralCache(), SpectralCache()
    forms.FORMS_AFTER, direct.FORMS_AFTER = 0, 10 ** 9
    for xyz in ([1.2, 0.5, 0.45], [-1.0, -0.6, 0.5], [0.05, 0.0, 0.45]):
        p = params_from_tree({'road_profile': {'road_class': 'C'},
                              'mount_force': {'location': 'custom', 'location_xyz': xyz}})
        a = stress_spectra(p, False, forms, factors=False)
        b = stress_spectra(p, False, direct, factors=False)
        for key in ('G_eq', 'mean', 'var_deflection', 'var_component_acc', 'var_point_acc'):
            np.testing.assert_allclose(a[key], b[key], rtol=1e-10, err_msg=key)
        for j in a['moments']:
            np.testing.assert_allclose(a['moments'][j], b['moments'][j], rtol=1e-10)
    assert any(not isinstance(v, int) for v in forms.forms.values())
    assert all(isinstance(v, int) for v in direct.forms.values())


def test_equivalent_psd_from_force_weights_equals_the_factor_form():
    """The cross-spectral route (weights once per stress model, the forces' cross-spectra
    per configuration) against the stress factors ``H F L`` squared: equal to rounding of the
    force terms, on random forces and on near-cancelling ones (a probe whose stress is the
    difference of two large, nearly equal force terms).
    """
    from fatigue_node.spectral_stress import (equivalent_psd_from_factor,
                                              equivalent_psd_from_force_weights,
                                              force_psd_weights,
                                              stress_factor_from_force_factor)
    rng = np.random.default_rng(11)
    P, F, nf, r = 7, 12, 50, 2
    H = rng.normal(size=(P, 3, F)) * 1e4
    H[0, :, 1] = -H[0, :, 0] * (1 + 1e-6)           # probe 0: forces 0 and 1 nearly cancel
    H[0, :, 2:] = 0.0
    FL = rng.normal(size=(F, nf, r)) + 1j * rng.normal(size=(F, nf, r))
    FL[1] = FL[0]
    K = stress_factor_from_force_factor(H, FL)
    for method, comp in (('signed_von_mises', None), ('component', 'sxy')):
        ref = equivalent_psd_from_factor(K, method, comp)                 # (nf, P)
        G = equivalent_psd_from_force_weights(force_psd_weights(H, method, comp), FL)
        assert G.shape == (P, nf)
        # scale of each probe's force terms: sum over forces of |H_pj FL_j|^2
        terms = np.einsum('pcj,jfr->pf', H ** 2, np.abs(FL) ** 2)
        np.testing.assert_allclose(G, ref.T, rtol=0, atol=1e-13 * terms.max())
        np.testing.assert_allclose(G[1:], ref.T[1:], rtol=1e-11)
        np.testing.assert_allclose(G[0], ref.T[0], rtol=1e-3)  # 1e-6 cancellation: 1e-16/1e-12


def test_factor_response_equals_the_formed_response():
    """``ModalFRF.factor_response`` (the modal sum applied to a factor) equals ``H(f) L``
    for the vehicle (rate inputs folded in, feedthrough terms) and a non-modal fallback.
    """
    from suspension_fatigue.config import params_from_tree
    from suspension_sim.frf import ModalFRF
    from suspension_sim.vehicle import build_vehicle_model, model_corners
    p = params_from_tree({})
    veh = dict(p['vehicle_sim'])
    corners = model_corners(veh['model'])
    frf = ModalFRF(build_vehicle_model(veh), ([f'z_{c}' for c in corners],
                                              [f'zd_{c}' for c in corners]),
                   ['body_heave_acc', 'body_pitch', 'tire_force_fl', 'susp_deflection_rr'])
    rng = np.random.default_rng(3)
    f = np.geomspace(0.2, 40.0, 60)
    shape = (f.size, len(corners), 2)
    L = rng.normal(size=shape) + 1j * rng.normal(size=shape)
    ref = np.transpose(frf(f) @ L, (1, 0, 2))
    got = frf.factor_response(f, L)
    for i in range(ref.shape[0]):
        np.testing.assert_allclose(got[i], ref[i], rtol=1e-9, atol=1e-12 * np.abs(ref[i]).max())
    frf.modal = False                                           # the per-frequency solve
    np.testing.assert_allclose(frf.factor_response(f, L), ref, rtol=1e-9,
                               atol=1e-12 * np.abs(ref).max())


def test_section_keys_and_scenario_reset_keep_the_numbers():
    """Precomputed section keys (the study evaluator's) give the same spectra as keys
    computed per call; two placements of a mount set share one component but not their
    spectra; ``clear_scenarios`` forgets the scenario's tables and recomputes the same row.
    """
    from suspension_fatigue.config import params_from_tree
    from suspension_fatigue.spectral import SpectralCache, evaluate_spectral, section_keys
    a = params_from_tree({'mount_force': {'location': 'corner'}})
    xyz = [0.2, 0.1, 0.45]
    b = params_from_tree({'mount_force': {'location': 'custom', 'location_xyz': xyz}})
    keys = section_keys(a)
    assert keys == section_keys(b)                 # the placement is not in the keys
    cache, fresh = SpectralCache(), SpectralCache()
    ra, rb = (evaluate_spectral(p, cache=cache, keys=keys) for p in (a, b))
    assert len(cache.spectra) == 2 and ra['damage'] != rb['damage']
    for p, row in ((a, ra), (b, rb)):
        ref = evaluate_spectral(p, cache=fresh)
        assert row['damage'] == pytest.approx(ref['damage'], rel=1e-12)
        assert row['mount_deflection_3sigma_m'] == pytest.approx(
            ref['mount_deflection_3sigma_m'], rel=1e-12)
    cache.clear_scenarios()
    assert not cache.spectra and not cache.vehicle_roads and cache.vehicle_models
    again = evaluate_spectral(b, cache=cache, keys=keys)
    assert again['damage'] == rb['damage'] and again['worst_probe'] == rb['worst_probe']


def test_evaluate_many_equals_one_configuration_at_a_time():
    """The study evaluator's batch (``evaluate_many``: the placements' modal factors, PSDs
    and closed-form damages computed together) gives the rows of one call per placement, on
    preset and custom placements (the knee curve's screened search included).
    """
    from suspension_fatigue import study
    from suspension_fatigue.config import params_from_tree
    placements = [study.Placement(n, n) for n in study.THESIS_LOCATIONS] + [
        study.Placement('p', 'custom', (0.3, -0.1, 0.45))]
    for fatigue in ({}, {'sn_extension': 'haibach'}):
        tree = params_from_tree({'fatigue': fatigue}).as_tree()
        sc = study.Scenario('C', 45.0, 1)
        mount = study.MountVariant('default')
        many = study.scenario_evaluator('spectral', tree, sc).evaluate_many(placements, mount)
        study.reset_spectral_cache()
        one = [study.scenario_evaluator('spectral', tree, sc)(p, mount) for p in placements]
        study.reset_spectral_cache()
        for a, b in zip(many, one):
            assert a['worst_probe'] == b['worst_probe'] and a['placement'] == b['placement']
            for key in ('damage', 'life_hours', 'equivalent_amplitude_mpa',
                        'mount_deflection_3sigma_m', 'rms_component_acceleration_m_s2',
                        'rms_point_acceleration_m_s2', 'rms_stress_mpa'):
                assert a[key] == pytest.approx(b[key], rel=1e-12), key
            assert a['damage_by_method'].keys() == b['damage_by_method'].keys()
            assert a['validity']['quasi_static'] == b['validity']['quasi_static']
