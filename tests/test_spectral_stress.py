"""Stress cross-spectra, equivalent stress PSD and spectral damage (issue 16, items 1 and 2).

References not written here: FLife 2.3 (its own SpectralData moments and estimators, its
Preumont-Piefort EVMS criterion), the narrow-band closed form written out below,
``scipy.integrate.quad``, and Welch (``scipy.signal.csd``) of long time-domain runs of the
chain (acceptance point 1, shortened).
"""
import math

import numpy as np
import pytest
import scipy.signal as ss
from scipy.integrate import quad
from scipy.special import gamma

from fatigue_node.materials import Material, load_material
from fatigue_node.sn import SNCurve
from fatigue_node.spectral import SPECTRAL_METHODS, expected_max_amplitude, spectral_damage
from fatigue_node.spectral_stress import (VON_MISES_Q, equivalent_psd,
                                          equivalent_psd_from_factor,
                                          linearised_von_mises_psd, max_normal_plane,
                                          normal_stress_psd_from_factor, static_equivalent,
                                          stress_csd, stress_factor, stress_transfer)
from fatigue_node.stress import equivalent_stress

WELDED = Material('welded_k3', 500e6, 300e6, -1.0 / 3.0)


def _bimodal(f):
    """A wide-band stress PSD [Pa^2/Hz] with two modes (like the mount and wheel-hop peaks)."""
    return 1e12 * (np.exp(-0.5 * ((f - 9.0) / 1.5) ** 2) +
                   0.5 * np.exp(-0.5 * ((f - 25.0) / 3.0) ** 2))


def test_narrow_band_equals_its_closed_form():
    f = np.linspace(0.0, 60.0, 3001)
    G = _bimodal(f)
    m0, m2 = np.trapezoid(G, f), np.trapezoid(f ** 2 * G, f)
    nu0, sigma, T = math.sqrt(m2 / m0), math.sqrt(m0), 3600.0
    for mat in (load_material(), WELDED):
        k = -1.0 / mat.fatigue_strength_exponent
        C = 0.5 * mat.fatigue_strength_coefficient ** k       # N = C s^-k, s the amplitude
        ref = nu0 * T * (math.sqrt(2.0) * sigma) ** k * gamma(1.0 + k / 2.0) / C
        got = spectral_damage(f, G, T, SNCurve(mat, 'goodman'), 0.0, 'narrow_band')
        assert got == pytest.approx(ref, rel=1e-10)


def test_methods_equal_flife_on_the_same_psd():
    import FLife
    f = np.linspace(0.0, 60.0, 3001)
    G = _bimodal(f)
    T = 1000.0
    sd = FLife.SpectralData(input={'PSD': G * 1e-12, 'f': f})     # MPa^2/Hz
    for mat in (load_material(), WELDED):
        k = -1.0 / mat.fatigue_strength_exponent
        C = 0.5 * (mat.fatigue_strength_coefficient * 1e-6) ** k
        ref = {'dirlik': FLife.Dirlik(sd).get_life(C, k),
               'tovo_benasciutti': FLife.TovoBenasciutti(sd).get_life(C, k, method='method 2'),
               'zhao_baker': FLife.ZhaoBaker(sd).get_life(C, k, method='method 1'),
               'narrow_band': FLife.Narrowband(sd).get_life(C, k)}
        for m in SPECTRAL_METHODS:
            D = spectral_damage(f, G, T, SNCurve(mat, 'none'), 0.0, m)
            assert D == pytest.approx(T / ref[m], rel=1e-9), m
    # Goodman on a static mean: the amplitude factor g^k
    mat = load_material()
    g = 1.0 / (1.0 - 200e6 / mat.ultimate_strength)
    for m in SPECTRAL_METHODS:
        d0 = spectral_damage(f, G, T, SNCurve(mat, 'goodman'), 0.0, m)
        assert spectral_damage(f, G, T, SNCurve(mat, 'goodman'), 200e6, m) == pytest.approx(
            d0 * g ** (-1.0 / mat.fatigue_strength_exponent), rel=1e-9)


@pytest.mark.parametrize('extension', ['endurance_limit', 'haibach'])
def test_knee_curves_integrate_the_amplitude_density(extension):
    """With a knee FLife's closed forms do not apply: D = nu T int p(s) / N(s) ds; checked
    against scipy's quad over FLife's densities, and bracketed by the Basquin line.
    """
    import FLife
    f = np.linspace(0.0, 60.0, 3001)
    G = _bimodal(f) * 400.0                         # rms 28 MPa: cycles on both sides
    T = 1000.0
    mat = WELDED
    sd = FLife.SpectralData(input={'PSD': G * 1e-12, 'f': f})
    for knee in (1e5, 1e6, 1e7):
        sn = SNCurve(mat, 'none', extension, knee)
        base = SNCurve(mat, 'none', 'none', knee)
        se = sn.knee_amplitude * 1e-6                # MPa

        def inv_life(s):
            return float(sn.inverse_life(s * 1e6))
        for m, est, rate in (('dirlik', FLife.Dirlik(sd), sd.m_p),
                             ('zhao_baker', FLife.ZhaoBaker(sd), sd.m_p),
                             ('narrow_band', FLife.Narrowband(sd), sd.nu)):
            ref = rate * T * sum(quad(lambda s: est.get_PDF(s) * inv_life(s), a, b,
                                      limit=400)[0]
                                 for a, b in ((0.0, se), (se, 60.0 * math.sqrt(sd.moments[0]))))
            got = spectral_damage(f, G, T, sn, 0.0, m)
            assert got == pytest.approx(ref, rel=1e-5), (m, knee)
            assert got <= spectral_damage(f, G, T, base, 0.0, m) * (1 + 1e-9)
    # Tovo-Benasciutti: its closed form's two parts (narrow band + range counting), which for
    # a knee below every cycle reduce to FLife's closed form
    sn = SNCurve(mat, 'none', extension, 1e15)
    base = SNCurve(mat, 'none', 'none', 1e15)
    for m in SPECTRAL_METHODS:
        assert spectral_damage(f, G, T, sn, 0.0, m) == pytest.approx(
            spectral_damage(f, G, T, base, 0.0, m), rel=1e-6), m
    # and no damage when every amplitude lies far below an endurance limit
    if extension == 'endurance_limit':
        low = SNCurve(mat, 'none', extension, 10.0)
        assert spectral_damage(f, G * 1e-6, T, low, 0.0, 'dirlik') == 0.0


def test_swt_mean_stress_integrates_the_density():
    import FLife
    f = np.linspace(0.0, 60.0, 3001)
    G = _bimodal(f) * 100.0
    sn = SNCurve(WELDED, 'swt')
    mean = 50e6
    sd = FLife.SpectralData(input={'PSD': G * 1e-12, 'f': f})
    est = FLife.Dirlik(sd)

    def integrand(s):
        return est.get_PDF(s) * float(sn.inverse_life(sn.equivalent_amplitude(s * 1e6, mean)))
    ref = sd.m_p * 100.0 * quad(integrand, 0.0, 60.0 * math.sqrt(sd.moments[0]), limit=400)[0]
    assert spectral_damage(f, G, 100.0, sn, mean, 'dirlik') == pytest.approx(ref, rel=1e-5)


def test_von_mises_psd_equals_flife_evms_and_the_factor_form():
    import FLife
    rng = np.random.default_rng(4)
    nf, P, m = 64, 3, 4
    f = np.linspace(1.0, 64.0, nf)
    H = rng.standard_normal((P, 3, 6)) * 1e4
    HF = rng.standard_normal((nf, 6, m)) + 1j * rng.standard_normal((nf, 6, m))
    L = rng.standard_normal((nf, m, 2)) + 1j * rng.standard_normal((nf, m, 2))
    K = stress_factor(H, HF, L)
    np.testing.assert_allclose(K, stress_transfer(H, HF) @ L[:, None], rtol=1e-12)
    S = stress_csd(K)
    G = equivalent_psd(S)
    np.testing.assert_allclose(equivalent_psd_from_factor(K), G, rtol=1e-12)
    for p in range(P):
        eq = FLife.EquivalentStress(input={'PSD': S[:, p], 'f': f})
        eq.EVMS()
        np.testing.assert_allclose(eq.psd[:, 1], G[:, p], rtol=1e-12)
    for c, name in enumerate(('sxx', 'syy', 'sxy')):
        np.testing.assert_allclose(equivalent_psd_from_factor(K, 'component', name),
                                   np.real(S[:, :, c, c]), rtol=1e-12)
    # a frequency-dependent stress response (a dynamic stress model) constant in f: the same
    np.testing.assert_allclose(stress_factor(np.broadcast_to(H, (nf,) + H.shape), HF, L), K,
                               rtol=1e-12)
    # linearised about a static state proportional to the dynamic one: equal to tr(Q S)
    s0 = np.array([[3.0, 1.0, 0.5]]) * 1e6
    K1 = np.outer(np.ones(nf) + 0.5j, [3.0, 1.0, 0.5])[:, None, :, None] * 1e5
    S1 = stress_csd(K1)
    np.testing.assert_allclose(linearised_von_mises_psd(S1, s0), equivalent_psd(S1),
                               rtol=1e-12)
    # static mean: the time domain's signed von Mises of H F0
    F0 = rng.standard_normal(6) * 10.0
    np.testing.assert_allclose(static_equivalent(H, F0),
                               equivalent_stress(np.einsum('pcf,f->pc', H, F0)), rtol=1e-12)
    assert VON_MISES_Q[2, 2] == 3.0


def test_max_normal_plane_equals_flife_global_search_and_the_principal_stress():
    """``max_abs_principal``: the critical plane of maximum normal-stress variance, against
    FLife's ``max_normal`` (global search, 3-D planes) on the same tensor spectra; for a
    proportional load the plane's normal stress is the principal stress, exactly.
    """
    import FLife
    rng = np.random.default_rng(4)
    nf = 64
    f = np.linspace(1.0, 64.0, nf)
    H = rng.standard_normal((3, 3, 6)) * 1e4
    HF = rng.standard_normal((nf, 6, 4)) + 1j * rng.standard_normal((nf, 6, 4))
    L = rng.standard_normal((nf, 4, 2)) + 1j * rng.standard_normal((nf, 4, 2))
    K = stress_factor(H, HF, L)
    S = stress_csd(K)
    G = normal_stress_psd_from_factor(K, max_normal_plane(K, f))
    for p in range(3):
        eq = FLife.EquivalentStress(input={'PSD': S[:, p], 'f': f})
        eq.max_normal(search_method='global')
        theirs = np.trapezoid(np.real(eq.psd[:, 1]), f)
        assert np.trapezoid(G[:, p], f) == pytest.approx(theirs, rel=1e-4)
        assert np.trapezoid(G[:, p], f) >= theirs * (1 - 1e-9)     # the maximum, resolved
    # proportional loading: s(t) = s_dir x(t): the principal of s_dir times x
    s_dir = np.array([3.0, -1.0, 2.0]) * 1e6
    Kp = (np.ones(nf) * (1 + 0.3j))[:, None, None, None] * s_dir[None, None, :, None]
    a = max_normal_plane(Kp, f)
    s1 = equivalent_stress(s_dir, 'max_abs_principal')
    assert float(a[0] @ s_dir) == pytest.approx(s1, rel=1e-6)
    np.testing.assert_allclose(normal_stress_psd_from_factor(Kp, a)[:, 0],
                               s1 ** 2 * abs(1 + 0.3j) ** 2, rtol=1e-6)


def test_expected_max_amplitude_is_davenport():
    m = {0: 4.0, 2: 4.0 * 100.0}                     # sigma 2, nu0 10 Hz
    x = math.sqrt(2.0 * math.log(10.0 * 3600.0))
    assert expected_max_amplitude(m, 3600.0) == pytest.approx(2.0 * (x + 0.5772156649 / x))
    assert expected_max_amplitude({0: 0.0, 2: 0.0}, 10.0) == 0.0


# ---------------------------------------------------------------- acceptance point 1 (short)

def _run_chain(p, coupled):
    from suspension_sim.coupled import CoupledStage
    from suspension_sim.mounts_stage import MountForceStage
    from suspension_sim.road import RoadProfileSource
    from suspension_sim.vehicle import VehicleStage
    src = RoadProfileSource(dict(p['road_profile'], block_size=20000))
    if coupled:
        stage = CoupledStage(p['vehicle_sim'], p['mount_force'], p.dt)
    else:
        veh = VehicleStage(p['vehicle_sim'], p.dt)
        stage = MountForceStage(p['mount_force'], p.dt, p['vehicle_sim'])
    out = []
    while True:
        b = src.next_block()
        if b is None:
            return np.vstack(out)
        out.append((stage.process(b) if coupled else stage.process(veh.process(b))).values)


@pytest.mark.slow
@pytest.mark.parametrize('coupled,mode', [(False, 'correlated'), (True, 'independent')])
def test_closed_form_stress_spectra_equal_welch_of_the_time_domain(coupled, mode):
    """180 s of the chain at 1 kHz; the Preumont-Piefort tr(Q S) of the Welch tensor spectra
    per octave band against the closed form (times the two or one first-order holds of the
    exact simulation: docs/spectral.md), within 4 standard errors of a band power estimated
    from a Gaussian record of length T, ``sqrt(int G^2 df / T)`` (Bendat & Piersol; the
    sub-records of one road segment share its lines and underestimate the scatter). The
    30-minute measurement of all six cases is in docs/spectral.md.
    """
    from suspension_fatigue.config import params_from_tree
    from suspension_fatigue.spectral import SpectralCache, stress_spectra
    from suspension_sim.frf import foh_response_factor
    T = 180.0
    p = params_from_tree({'road_profile': {'duration': T, 'two_track': mode, 'seed': 5}})
    F = _run_chain(p, coupled)
    cache = SpectralCache()
    model = stress_spectra(p, coupled, cache)['stress_model']
    probe = model.probe_names.index('fl_p2_top')
    s = np.einsum('cf,nf->nc', model.H[probe], F)
    s -= s.mean(axis=0)
    nper = 8192
    S = np.zeros((nper // 2 + 1, 3, 3), dtype=complex)
    for a in range(3):
        for b in range(3):
            fw, S[:, a, b] = ss.csd(s[:, b], s[:, a], fs=1000.0, nperseg=nper)
    Gw = np.real(np.einsum('ab,fba->f', VON_MISES_Q, S))
    band = stress_spectra(p, coupled, cache)['road'].band_hz
    sel = (fw >= band[0]) & (fw <= band[1])
    f, Gw = fw[sel], Gw[sel]
    sp = stress_spectra(p, coupled, cache, f_hz=f)
    Gc = sp['G_eq'][:, probe] * foh_response_factor(f, p.dt) ** (2 if coupled else 4)
    lo = band[0] * 4.0                     # the two lowest octaves hold < 1 % of the power
    errors = []
    while lo * 2.0 <= band[1]:
        b = (f >= lo) & (f < 2.0 * lo)
        w, c = np.trapezoid(Gw[b], f[b]), np.trapezoid(Gc[b], f[b])
        se = math.sqrt(np.trapezoid(Gc[b] ** 2, f[b]) / T)
        errors.append((lo, c / w - 1.0, se / c))
        assert abs(c - w) <= 4.0 * se + 0.01 * w, errors
        lo *= 2.0
    total_w, total_c = np.trapezoid(Gw, f), np.trapezoid(Gc, f)
    se = math.sqrt(np.trapezoid(Gc ** 2, f) / T)
    assert abs(total_c - total_w) <= 4.0 * se + 0.01 * total_w


@pytest.mark.slow
def test_evaluate_spectral_row_scaling_and_errors():
    """One study row: the time-domain row's keys, life and S_eq from the damage, the damage
    scaling of a power-law S-N curve with the road class (every PSD scales with Gd(n0), so
    D ~ Gd(n0)^(k/2) with the static mean unchanged), bad input named (the coupled path:
    the acceptance test above).
    """
    from msg_tools.errors import ParameterError
    from suspension_fatigue.config import params_from_tree
    from suspension_fatigue.spectral import SpectralCache, evaluate_spectral
    cache = SpectralCache()
    p = params_from_tree({'road_profile': {'duration': 600.0}})
    row = evaluate_spectral(p, cache=cache)
    time_keys = {'road_class', 'speed_kmh', 'seed', 'placement', 'location', 'x', 'y',
                 'grid_i', 'grid_j', 'mount', 'worst_probe', 'damage', 'duration_s',
                 'life_hours', 'life_km', 'life_repetitions', 'equivalent_amplitude_mpa',
                 'n_ref', 'max_amplitude_mpa', 'knee_amplitude_mpa', 'margin', 'verdict',
                 'sn_extrapolated', 'validity', 'gaps', 'rms_point_acceleration_m_s2',
                 'rms_point_displacement_m', 'tyre_pull_fraction'}
    assert time_keys <= set(row) and row['method'] == 'spectral'
    assert row['placement'] == 'corner' and row['duration_s'] == 600.0
    assert row['life_hours'] == pytest.approx(600.0 / row['damage'] / 3600.0, rel=1e-12)
    k = 1.0 / 0.07
    assert row['equivalent_amplitude_mpa'] * 1e6 == pytest.approx(
        load_material().fatigue_strength_coefficient * (row['damage'] / 1e6 / 2) ** (1 / k),
        rel=1e-9)
    assert set(row['damage_by_method']) == set(SPECTRAL_METHODS)
    assert row['damage'] == row['damage_by_method']['dirlik']
    c = evaluate_spectral(params_from_tree({'road_profile': {'duration': 600.0,
                                                             'road_class': 'C'}}),
                          cache=cache)
    assert c['worst_probe'] == row['worst_probe']
    assert c['damage'] / row['damage'] == pytest.approx(0.25 ** (k / 2), rel=1e-9)
    for tree, name in (({'road_profile': {'input': 'bump'}}, 'road_profile.input'),
                       ({'road_profile': {'speed_profile': [0.0, 30.0, 9.0, 60.0]}},
                        'road_profile.speed_profile')):
        with pytest.raises(ParameterError, match=name):
            evaluate_spectral(params_from_tree(tree), cache=cache)
    with pytest.raises(ParameterError, match='spectral_method'):
        evaluate_spectral(p, method='rainflow', cache=cache)
