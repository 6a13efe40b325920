"""``road classify``: ISO 8608 fit and class, IRI (ASTM E1926) of measured profiles.

References: profiles synthesised for every class A-H by ``suspension_sim.road``'s generator
and by an independent sum of cosines written here; the IRI of a sinusoid against the
closed-form steady-state response of the reference quarter car derived here.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from suspension_fatigue import cli
from suspension_sim.road import ISO8608_CLASSES, RandomRoadField
from suspension_sim.road_classify import classify_profile, iri, iso8608_class

DX = 0.1
LENGTH = 4000.0


def _cosine_sum(gd_n0, w, seed, dx=DX, length=LENGTH, lines=600):
    """Independent generator: log-spaced cosines with random phases, A_k^2/2 = Gd(n_k) dn_k."""
    rng = np.random.default_rng(seed)
    edges = np.geomspace(0.004, 4.5, lines + 1)
    n = np.sqrt(edges[1:] * edges[:-1])
    amp = np.sqrt(2.0 * gd_n0 * (n / 0.1) ** (-w) * np.diff(edges))
    phase = rng.uniform(0.0, 2.0 * math.pi, lines)
    x = np.arange(0.0, length, dx)
    # cos(2 pi n_k x + phi_k) = Re(exp(i 2 pi n_k (x - x_c)) exp(i (2 pi n_k x_c + phi_k))) per
    # chunk of 1000 points starting at x_c: one complex matrix for all chunks, exact.
    chunk = 1000
    w = np.exp(2j * math.pi * np.outer(dx * np.arange(chunk), n))
    z = np.empty_like(x)
    for start in range(0, x.size, chunk):
        m = min(chunk, x.size - start)
        e0 = amp * np.exp(1j * (2.0 * math.pi * n * x[start] + phase))
        z[start:start + m] = (w[:m] @ e0).real
    return x, z


@pytest.mark.slow
@pytest.mark.parametrize('road_class', list(ISO8608_CLASSES))
def test_every_class_from_both_generators(road_class):
    g = ISO8608_CLASSES[road_class]
    field = RandomRoadField(g, 2.0, 0.011, 2.83, seed=11 + ord(road_class),
                            two_track='correlated', track_width=1.0)
    d = np.arange(0.0, LENGTH, DX)
    zl, zr, _, _ = field.evaluate(d)
    res = classify_profile(d, zl, zr)
    assert res['class'] == road_class
    for track in res['tracks'].values():
        assert track['class'] == road_class and track['class_w2'] == road_class
        assert track['gd_n0_m3'] == pytest.approx(g, rel=0.10)
        assert track['waviness'] == pytest.approx(2.0, abs=0.1)
    x, z = _cosine_sum(g, 2.0, seed=ord(road_class))
    ind = classify_profile(x, z)
    assert ind['class'] == road_class
    assert ind['tracks']['left']['gd_n0_m3'] == pytest.approx(g, rel=0.10)
    lo, hi = ind['fit_band_cycles_per_m']
    assert lo < 0.05 and hi == pytest.approx(0.25 / DX)


def test_waviness_other_than_2_and_uneven_spacing():
    x, z = _cosine_sum(300e-6, 2.6, seed=5)
    res = classify_profile(x, z)
    t = res['tracks']['left']
    assert t['waviness'] == pytest.approx(2.6, abs=0.1)
    assert t['gd_n0_m3'] == pytest.approx(300e-6, rel=0.10) and t['class'] == 'C'
    # uneven rows: resampled onto the median spacing, same result within a few per cent
    rng = np.random.default_rng(2)
    keep = np.sort(np.concatenate([[0, x.size - 1],
                                   rng.choice(np.arange(1, x.size - 1), x.size // 2,
                                              replace=False)]))
    uneven = classify_profile(x[keep], z[keep], band=res['fit_band_cycles_per_m'])
    assert uneven['resampled'] is True
    assert uneven['tracks']['left']['class'] == 'C'


def test_class_limits():
    assert iso8608_class(16e-6) == 'A' and iso8608_class(1e-9) == 'A'
    assert iso8608_class(31.9e-6) == 'A' and iso8608_class(32.1e-6) == 'B'
    assert iso8608_class(1024e-6) == 'D' and iso8608_class(1.0) == 'H'


def _golden_car_closed_form(wavelength, amplitude, v=80 / 3.6, base=0.25):
    """IRI [m/km] of z = a sin(2 pi x / lambda) from the quarter car's steady state.

    Per unit sprung mass: zs'' + c (zs' - zu') + k2 (zs - zu) = 0,
    mu zu'' - c (zs' - zu') - k2 (zs - zu) + k1 zu = k1 y. With y = Y e^{i omega t}:
    [[s^2 + c s + k2, -(c s + k2)], [-(c s + k2), mu s^2 + c s + k2 + k1]] [Zs, Zu] = [0, k1 Y].
    The 250 mm moving average has the gain sin(kB/2) / (kB/2) (k = 2 pi / lambda), so the
    smoothed slope's amplitude is a k |sinc|; the car driven by the slope gives Z1 - Z3 =
    (zs' - zu') / v of amplitude |Hs - Hu| a k |sinc| (H per unit input), whose mean absolute
    value is 2/pi of it.
    """
    k1, k2, c, mu = 653.0, 63.3, 6.0, 0.15
    k = 2.0 * math.pi / wavelength
    s = 1j * k * v
    M = np.array([[s * s + c * s + k2, -(c * s + k2)],
                  [-(c * s + k2), mu * s * s + c * s + k2 + k1]])
    hs, hu = np.linalg.solve(M, np.array([0.0, k1]))
    half = k * base / 2.0
    slope_amp = amplitude * k * abs(math.sin(half) / half)
    return 2.0 / math.pi * abs(hs - hu) * slope_amp * 1000.0


@pytest.mark.parametrize('wavelength', [0.7, 2.0, 5.0, 15.0])
def test_iri_of_a_sinusoid_is_the_quarter_car_steady_state(wavelength):
    dx = 0.025
    x = np.arange(0.0, 2500.0, dx)
    z = 0.004 * np.sin(2 * math.pi * x / wavelength)
    ref = _golden_car_closed_form(wavelength, 0.004)
    assert iri(z, dx) == pytest.approx(ref, rel=0.01)


def test_iri_of_a_straight_grade_is_zero_and_scales_linearly():
    x = np.arange(0.0, 500.0, 0.25)
    assert iri(5.0 + 0.04 * x, 0.25) == pytest.approx(0.0, abs=1e-9)
    z = 0.003 * np.sin(2 * math.pi * x / 3.0)
    assert iri(2 * z, 0.25) == pytest.approx(2 * iri(z, 0.25), rel=1e-12)


@pytest.mark.slow
def test_cli_classify_json_plot_and_errors(tmp_path, capsys):
    x, z = _cosine_sum(1024e-6, 2.0, seed=3, dx=0.2, length=2000.0, lines=300)
    _, z2 = _cosine_sum(1024e-6, 2.0, seed=4, dx=0.2, length=2000.0, lines=300)
    f = tmp_path / 'p.csv'
    np.savetxt(f, np.column_stack([x, z, z2]), delimiter=',', fmt='%.9g',
               header='distance_m,left_m,right_m', comments='')
    png = tmp_path / 'psd.png'
    assert cli.main(['road', 'classify', str(f), '--json', '--plot', str(png)]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc['class'] == 'D' and set(doc['tracks']) == {'left', 'right'}
    assert doc['tracks']['right']['gd_n0_m3'] == pytest.approx(1024e-6, rel=0.1)
    assert doc['tracks']['left']['iri_m_per_km'] > 0 and png.stat().st_size > 20_000
    assert cli.main(['road', 'classify', str(f)]) == 0
    assert 'class D' in capsys.readouterr().out
    for argv, match in ((['road', 'classify', str(tmp_path / 'none.csv')], 'none.csv'),
                        (['road', 'classify', str(f), '--band', '1,0.1'], '--band')):
        assert cli.main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and match in err[0]
