"""The four wheels' cross-spectral matrix (suspension_sim.road_spectrum) against Welch
(``scipy.signal.csd``) of the profiles road.py synthesises, for the three two-track modes.
"""
import numpy as np
import pytest
import scipy.signal as ss

from suspension_sim.road import RoadProfileSource, band_variance
from suspension_sim.road_spectrum import WHEELS, RoadSpectrum, road_spectrum_from_params

FS = 200.0                  # 0.5 * FS = 100 Hz > n_max v = 47 Hz at 60 km/h
NPERSEG = 2048


def _profiles(mode, duration=600.0, seed=3):
    src = RoadProfileSource({'two_track': mode, 'dt': 1.0 / FS, 'duration': duration,
                             'seed': seed, 'block_size': 20000})
    blocks = []
    while True:
        b = src.next_block()
        if b is None:
            break
        blocks.append(b.columns([f'z_{w}' for w in WHEELS]))
    return src, np.vstack(blocks)


def _bands(f, lo, hi):
    edges = [lo]
    while edges[-1] * 2 <= hi:
        edges.append(edges[-1] * 2)
    return [(a, b) for a, b in zip(edges[:-1], edges[1:]) if b > 1.0]


def test_psd_integrates_to_the_band_variance_and_scales():
    rs = road_spectrum_from_params({})
    f = np.geomspace(*rs.band_hz, 20001)
    var = np.trapezoid(rs.track_psd(f), f)
    assert var == pytest.approx(band_variance(0.011, 2.83, 1024e-6), rel=1e-6)
    assert rs.variance() == pytest.approx(var, rel=1e-6)
    assert rs.track_psd(np.array([0.1, 100.0])).tolist() == [0.0, 0.0]    # outside the band
    S = rs.csd(f[::1000])
    assert np.allclose(S, np.conj(np.swapaxes(S, 1, 2)))                   # Hermitian
    assert (np.linalg.eigvalsh(S) > -1e-12 * np.abs(S).max()).all()         # PSD


@pytest.mark.slow
@pytest.mark.parametrize('mode', ['identical', 'independent', 'correlated'])
def test_cross_spectra_equal_welch_of_synthesised_profiles(mode):
    src, z = _profiles(mode)
    rs = road_spectrum_from_params(src.params)
    # (i, j) pairs: auto FL, left/right FL-FR, front/rear FL-RL (delay), diagonal FL-RR
    for i, j in ((0, 0), (0, 1), (0, 2), (0, 3), (1, 3)):
        f, c = ss.csd(z[:, j], z[:, i], fs=FS, nperseg=NPERSEG)   # E[Z_i Z_j^*] = csd(z_j, z_i)
        model = rs.csd(f)[:, i, j]
        G = rs.track_psd(f)
        for lo, hi in _bands(f, *rs.band_hz):
            sel = (f >= lo) & (f < hi)
            power = np.trapezoid(G[sel], f[sel])
            for part in (np.real, np.imag):
                w = np.trapezoid(part(c[sel]), f[sel])
                m = np.trapezoid(part(model[sel]), f[sel])
                # band scatter of a 600 s record: up to 6.5 % of the band power measured (a
                # wrong sign of the delay gives 177 %)
                assert abs(w - m) <= 0.10 * power, (mode, i, j, lo, part.__name__, w, m, power)


def test_coherence_and_delay_of_the_matrix():
    rs = RoadSpectrum(1e-3, 2.0, 0.011, 2.83, 20.0, 2.5, 1.2, 'correlated')
    f = np.array([0.5, 3.0, 20.0])
    S = rs.csd(f)
    G = rs.track_psd(f)
    rho = rs.coherence(f)
    np.testing.assert_allclose(S[:, 0, 1].real, rho * G, rtol=1e-12)
    np.testing.assert_allclose(S[:, 0, 1].imag, 0.0, atol=1e-15 * G.max())
    tau = 2.5 / 20.0
    np.testing.assert_allclose(S[:, 0, 2], G * np.exp(2j * np.pi * f * tau), rtol=1e-12)
    np.testing.assert_allclose(S[:, 2, 2], G, rtol=1e-12)
    ident = RoadSpectrum(1e-3, 2.0, 0.011, 2.83, 20.0, 2.5, 1.2, 'identical').csd(f)
    np.testing.assert_allclose(ident[:, 0, 1], G, rtol=1e-12)
    indep = RoadSpectrum(1e-3, 2.0, 0.011, 2.83, 20.0, 2.5, 1.2, 'independent').csd(f)
    np.testing.assert_allclose(indep[:, 0, 1], 0.0, atol=1e-20)


def test_spectral_road_needs_random_input_and_constant_speed():
    from msg_tools.errors import ParameterError
    with pytest.raises(ParameterError, match='road_profile.input'):
        road_spectrum_from_params({'input': 'bump'})
    with pytest.raises(ParameterError, match='road_profile.speed_profile'):
        road_spectrum_from_params({'speed_profile': [0.0, 30.0, 10.0, 60.0]})
