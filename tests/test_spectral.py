"""Spectral cross-check: streaming Welch vs scipy, Dirlik vs numerical integration and rainflow."""
import numpy as np
import pytest
import scipy.signal as ss
from scipy.integrate import quad

from fatigue_node.materials import Material, load_material
from fatigue_node.rainflow import extract_cycles
from fatigue_node.sn import SNCurve
from fatigue_node.spectral import (StreamingWelch, dirlik_damage, dirlik_pdf, goodman_factor,
                                   narrow_band_damage, spectral_moments)


def _feed(w, x, sizes):
    i = 0
    for m in sizes:
        w.process(x[i:i + m])
        i += m
    w.process(x[i:])


@pytest.mark.parametrize('nperseg', [8, 255, 256, 1000, 4096])
@pytest.mark.parametrize('P', [1, 32])
def test_streaming_welch_equals_scipy_welch_any_split(nperseg, P):
    """scipy.signal.welch (Hann, 50 % overlap, constant detrend, density) on the whole record,
    for one call, one-sample calls and random calls (empty ones included).
    """
    rng = np.random.default_rng(nperseg + P)
    n = 6 * nperseg + 3 if P == 32 else 40 * nperseg + 5
    x = rng.standard_normal((n, P)) * 1e8 + 5e7
    f, G = ss.welch(x, fs=500.0, window='hann', nperseg=nperseg, noverlap=nperseg // 2,
                    detrend='constant', scaling='density', axis=0)
    splits = [[n], [1] * 50 + [nperseg // 2 + 1] * 3, list(rng.integers(0, 3 * nperseg, 30))]
    for sizes in splits:
        w = StreamingWelch(P, 500.0, nperseg)
        _feed(w, x, sizes)
        np.testing.assert_allclose(w.frequencies, f)
        np.testing.assert_allclose(w.psd(), G, rtol=1e-12, atol=1e-12 * G.max())
        np.testing.assert_allclose(w.mean(), x.mean(axis=0), rtol=1e-12)
        assert w.n == n and w.segments == (n - nperseg) // (nperseg - nperseg // 2) + 1


def test_streaming_welch_independent_of_flush_batching():
    """The periodograms of each process() call are summed as one group: the PSD's bits do not
    depend on when the batches are computed (a state read flushes early).
    """
    x = np.random.default_rng(4).standard_normal((20000, 3)) * 1e6

    def run(flush_every):
        w = StreamingWelch(3, 1000.0, 1024)
        for j in range(20):
            w.process(x[1000 * j:1000 * (j + 1)])
            if flush_every and j % flush_every == 0:
                w.get_state()
        return w.psd()

    np.testing.assert_array_equal(run(0), run(3))


def test_streaming_welch_state_round_trip_and_bad_state():
    import json
    from msg_tools.errors import StateError
    x = np.random.default_rng(3).standard_normal((30000, 4)) * 1e6
    ref = StreamingWelch(4, 1000.0, 1024)
    _feed(ref, x, [700] * 40)
    a = StreamingWelch(4, 1000.0, 1024)
    _feed(a, x[:13000], [700] * 18)
    state = json.loads(json.dumps(a.get_state()))
    b = StreamingWelch(4, 1000.0, 1024)
    b.set_state(state)
    _feed(b, x[13000:], [])
    np.testing.assert_allclose(b.psd(), ref.psd(), rtol=1e-12)
    np.testing.assert_allclose(b.mean(), x.mean(axis=0), rtol=1e-12)
    assert b.n == ref.n and b.segments == ref.segments
    assert b.get_state()['buf'] == ref.get_state()['buf']
    with pytest.raises(StateError, match='another PSD'):
        StreamingWelch(3, 1000.0, 1024).set_state(state)
    with pytest.raises(StateError, match='psd_sum of shape'):
        b.set_state(dict(state, psd_sum=[[0.0] * 4] * 3))


def test_streaming_welch_bad_arguments_named():
    from msg_tools.errors import ParameterError
    with pytest.raises(ParameterError, match='spectral_nperseg'):
        StreamingWelch(2, 100.0, 4)
    with pytest.raises(ParameterError, match='fs'):
        StreamingWelch(2, 0.0, 64)


def test_streaming_welch_copies_and_pickles_with_pending_batches():
    import copy
    import pickle
    x = np.random.default_rng(6).standard_normal((40000, 2))
    w = StreamingWelch(2, 1000.0, 256)
    w.process(x[:30000])
    for other in (copy.deepcopy(w), pickle.loads(pickle.dumps(w))):
        other.process(x[30000:])
        ref = StreamingWelch(2, 1000.0, 256)
        ref.process(x)
        np.testing.assert_allclose(other.psd(), ref.psd(), rtol=1e-12)


def _process(n, band, fs, seed, scale=100e6, mean=0.0):
    b, a = ss.butter(4, band, btype='band', fs=fs)
    y = ss.lfilter(b, a, np.random.default_rng(seed).standard_normal(n))
    return y / y.std() * scale + mean


def test_dirlik_closed_form_equals_numerical_integral():
    y = _process(100000, [1, 40], 200.0, 1)
    f, G = ss.welch(y, fs=200.0, nperseg=1024)
    m = spectral_moments(f, G)
    mat = load_material()
    k = 1 / 0.07
    s0 = np.sqrt(m[0])
    assert quad(lambda S: dirlik_pdf(S, m), 0, 60 * s0, limit=400)[0] == pytest.approx(1, 1e-8)
    ESk = quad(lambda S: S ** k * dirlik_pdf(S, m), 0, 80 * s0, limit=400)[0]
    nu_p = np.sqrt(m[4] / m[2])
    expected = nu_p * 10.0 * 2 * (1 / (2 * mat.fatigue_strength_coefficient)) ** k * ESk
    assert dirlik_damage(f, G, 10.0, mat) == pytest.approx(expected, rel=1e-6)


def test_narrow_band_process_dirlik_close_to_narrow_band():
    y = _process(200000, [9, 10], 200.0, 2)
    f, G = ss.welch(y, fs=200.0, nperseg=2048)
    mat = load_material()
    dd, nb = dirlik_damage(f, G, 1000.0, mat), narrow_band_damage(f, G, 1000.0, mat)
    assert dd == pytest.approx(nb, rel=0.05)
    assert dd <= nb * 1.001      # narrow band is conservative


def test_dirlik_vs_rainflow_wide_band_low_slope():
    # k = 3 (b = -1/3): the damage is not dominated by a few extreme cycles, so a long record
    # gives a tight rainflow estimate. Dirlik is typically within ~10 % (Bishop & Sherratt).
    mat = Material('k3', 1e12, 1e9, -1.0 / 3.0)
    fs, n = 200.0, 400000
    y = _process(n, [1, 40], fs, 3)
    f, G = ss.welch(y, fs=fs, nperseg=1024)
    D_rf = SNCurve(mat, 'none').damage(extract_cycles(y))
    assert dirlik_damage(f, G, n / fs, mat) == pytest.approx(D_rf, rel=0.10)
    assert narrow_band_damage(f, G, n / fs, mat) > D_rf      # conservative on wide band


def test_goodman_on_static_mean():
    mat = load_material()
    y = _process(50000, [1, 40], 200.0, 4)
    f, G = ss.welch(y, fs=200.0, nperseg=1024)
    k = 1 / 0.07
    d0 = dirlik_damage(f, G, 100.0, mat, mean=0.0)
    assert dirlik_damage(f, G, 100.0, mat, mean=465.5e6) == pytest.approx(d0 * 2 ** k)
    assert dirlik_damage(f, G, 100.0, mat, mean=-300e6) == pytest.approx(d0)
    assert goodman_factor(931e6, mat) == np.inf


def test_moments_for_many_psds_match_one_by_one():
    f = np.linspace(0.0, 50.0, 101)
    G = np.abs(np.random.default_rng(8).standard_normal((101, 4))) * 1e12
    many = spectral_moments(f, G)
    mat = load_material()
    for i in range(4):
        one = spectral_moments(f, G[:, i])
        for j in one:
            assert many[j][i] == pytest.approx(one[j], rel=1e-13)
        m = {j: float(many[j][i]) for j in many}
        assert dirlik_damage(f, G[:, i], 10.0, mat, 1e6, moments=m) == pytest.approx(
            dirlik_damage(f, G[:, i], 10.0, mat, 1e6), rel=1e-12)
        assert narrow_band_damage(f, G[:, i], 10.0, mat, moments=m) == pytest.approx(
            narrow_band_damage(f, G[:, i], 10.0, mat), rel=1e-12)
