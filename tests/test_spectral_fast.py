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
