"""Road profiles (suspension_sim.road) against ISO 8608's numbers, closed forms and scipy."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy import integrate, signal

from msg_tools.blocks import Block
from msg_tools.errors import ParameterError, StateError
from msg_tools.params import load_params_file
from suspension_sim import road
from suspension_sim.road import (ISO8608_CLASSES, ROAD_PROFILE_SCHEMA, RandomRoadField,
                                 RoadProfileSource, SpeedProfile, band_variance,
                                 csp_to_gd_n0, displacement_psd, displacement_psd_omega,
                                 isotropic_coherence, iso8608_class_limits, octave_band_edges,
                                 road_geometry_from_vehicle, thesis_psd)

CONFIG = Path(__file__).resolve().parents[1] / 'config' / 'thesis_vehicle.yaml'


def run_all(src, n=None):
    return Block.concatenate(iter(lambda: src.next_block(n), None))


# ----------------------------------------------------------------------------- ISO 8608 numbers

# ISO 8608:2016 Table 1 (geometric means): Gd(n0) [1e-6 m^3] at n0 = 0.1 cycles/m and
# Gd(Omega0) [1e-6 m^3] at Omega0 = 1 rad/m, w = 2. Typed from the standard, not computed.
ISO_TABLE = {
    'A': (16, 1), 'B': (64, 4), 'C': (256, 16), 'D': (1024, 64),
    'E': (4096, 256), 'F': (16384, 1024), 'G': (65536, 4096), 'H': (262144, 16384),
}
# Class limits Gd(n0) [1e-6 m^3] (lower, upper).
ISO_LIMITS = {'A': (0, 32), 'B': (32, 128), 'C': (128, 512), 'D': (512, 2048),
              'E': (2048, 8192), 'F': (8192, 32768), 'G': (32768, 131072),
              'H': (131072, 524288)}


@pytest.mark.parametrize('cls', sorted(ISO_TABLE))
def test_iso8608_class_means_in_cycles_and_radians(cls):
    gd_n0, gd_omega0 = ISO_TABLE[cls]
    assert ISO8608_CLASSES[cls] == pytest.approx(gd_n0 * 1e-6, rel=1e-12)
    assert displacement_psd(0.1, ISO8608_CLASSES[cls]) == pytest.approx(gd_n0 * 1e-6)
    # The standard rounds the angular values: 16e-6 * (0.2 pi)^2 / (2 pi) = 1.005e-6.
    assert displacement_psd_omega(1.0, ISO8608_CLASSES[cls]) == pytest.approx(
        gd_omega0 * 1e-6, rel=0.01)
    lo, hi = iso8608_class_limits(cls)
    if cls != 'A':
        assert lo == pytest.approx(ISO_LIMITS[cls][0] * 1e-6)
    assert hi == pytest.approx(ISO_LIMITS[cls][1] * 1e-6)


def test_class_lines_fall_with_waviness_2():
    # ISO 8608 Fig. 1: the class line drops 6 dB per octave (w = 2): Gd(2 n) = Gd(n) / 4.
    g = ISO8608_CLASSES['C']
    assert displacement_psd(0.2, g) == pytest.approx(displacement_psd(0.1, g) / 4)
    assert displacement_psd(1.0, g) == pytest.approx(256e-8)


def test_thesis_form_and_rough_road_class():
    csp, N = road.THESIS_CSP_GRAVEL_HIGHWAY
    # Inamdar's / the thesis' Appendix C temporal PSD: GU(f) = Csp / (v (f/v)^N), v = 17 m/s.
    v, f = 17.0, np.array([0.5, 2.0, 10.0])
    np.testing.assert_allclose(thesis_psd(f / v, csp, N) / v, csp / (v * (f / v) ** N))
    gd = csp_to_gd_n0(csp, N)
    assert gd == pytest.approx(4.4e-6 * 10 ** 2.1)
    lo, hi = iso8608_class_limits(road.THESIS_ROAD_CLASS)
    assert lo <= gd < hi                     # the gravel highway is an ISO class D road
    assert ROAD_PROFILE_SCHEMA['road_class'].default == 'D'
    assert ROAD_PROFILE_SCHEMA['speed_kmh'].default == 60.0


def test_band_variance_against_quadrature():
    for w in (1.0, 2.0, 2.5):
        ref, _ = integrate.quad(lambda n: 1e-3 * (n / 0.1) ** -w, 0.011, 2.83, limit=200)
        assert band_variance(0.011, 2.83, 1e-3, w) == pytest.approx(ref, rel=1e-9)


@pytest.mark.parametrize('w', [2.0, 2.5, 1.6])
def test_isotropic_coherence_against_2d_integral(w):
    # Independent derivation: isotropic 2-D spectrum Phi(kappa) ~ kappa^-(w+1); the track PSD
    # and the cross-spectrum of tracks b apart are its line integrals (Dodds & Robson 1973).
    b = 1.0

    def cross(n, lag):
        def f(m):
            return (n * n + m * m) ** (-(w + 1) / 2)
        if lag == 0:
            return integrate.quad(f, 0, np.inf)[0]
        return integrate.quad(f, 0, np.inf, weight='cos', wvar=2 * math.pi * lag)[0]

    for n in (0.03, 0.1, 0.3, 0.8):
        ref = cross(n, b) / cross(n, 0)
        assert isotropic_coherence(n, b, w) == pytest.approx(ref, abs=1e-6)
    assert isotropic_coherence(0.0, b, w) == 1.0


def test_octave_band_edges():
    e = octave_band_edges(0.011, 2.83)
    assert e[0] == 0.011 and len(e) == 9
    np.testing.assert_allclose(e[1:] / e[:-1], 2.0)


# ----------------------------------------------------------------------------- spectra

V = 60 / 3.6
FS = 200.0


def _gen(**kw):
    p = {'duration': 600.0, 'dt': 1 / FS, 'seed': 7, **kw}
    src = RoadProfileSource(p)
    return src, run_all(src, 10_000)


@pytest.mark.parametrize('cls', sorted(ISO8608_CLASSES))
def test_psd_per_octave_and_rms_for_every_class(cls):
    src, b = _gen(road_class=cls)
    target_rms = math.sqrt(band_variance(0.011, 2.83, ISO8608_CLASSES[cls]))
    edges = octave_band_edges(0.011, 2.83)
    for ch in ('z_fl', 'z_fr', 'z_rl', 'z_rr'):
        z = b.column(ch)
        assert z.std() == pytest.approx(target_rms, rel=0.05)
        # Welch in time, converted to space: Gd(n) = v G(f), n = f / v.
        f, G = signal.welch(z, fs=FS, nperseg=int(16 / (0.011 * V) * FS), detrend=False)
        n, gd = f / V, G * V
        for lo, hi in zip(edges[:-1], edges[1:]):
            sel = (n >= lo) & (n < hi)
            target = ISO8608_CLASSES[cls] * (n[sel] / 0.1) ** -2
            db = 10 * math.log10(gd[sel].sum() / target.sum())
            assert abs(db) < 1.0, (ch, lo, hi, db)


def test_custom_psd_and_waviness():
    src, b = _gen(road_class='custom', gd_n0=3e-4, waviness=2.5, n_min=0.05, n_max=2.0)
    assert b.column('z_fl').std() == pytest.approx(
        math.sqrt(band_variance(0.05, 2.0, 3e-4, 2.5)), rel=0.05)
    f, G = signal.welch(b.column('z_fl'), fs=FS, nperseg=int(16 / (0.05 * V) * FS))
    n, gd = f / V, G * V
    edges = octave_band_edges(0.05, 2.0)
    for lo, hi in zip(edges[:-1], edges[1:]):
        sel = (n >= lo) & (n < hi)
        assert abs(10 * math.log10(gd[sel].sum() / (3e-4 * (n[sel] / 0.1) ** -2.5).sum())) < 1


def test_correlated_coherence_matches_isotropic_model():
    src, b = _gen(duration=1200.0, two_track='correlated', track_width=1.0)
    for front, rear in (('z_fl', 'z_fr'), ('z_rl', 'z_rr')):
        f, C = signal.coherence(b.column(front), b.column(rear), fs=FS, nperseg=1024)
        n = f / V
        sel = (n >= 0.011) & (n <= 2.83)
        model = isotropic_coherence(n[sel], 1.0) ** 2
        assert np.abs(C[sel] - model).max() < 0.1


def test_identical_and_independent_tracks():
    _, b = _gen(duration=300.0, two_track='identical')
    assert np.array_equal(b.column('z_fl'), b.column('z_fr'))
    assert np.array_equal(b.column('zd_rl'), b.column('zd_rr'))
    _, b = _gen(duration=1200.0, two_track='independent')
    f, C = signal.coherence(b.column('z_fl'), b.column('z_fr'), fs=FS, nperseg=1024)
    n = f / V
    assert C[(n >= 0.011) & (n <= 2.83)].max() < 0.1


def test_rates_are_the_derivative_of_the_elevations():
    # Variable speed: zd = dz/dxi * v(t); compare with a central difference of z.
    src = RoadProfileSource({'duration': 20.0, 'dt': 0.0005, 'seed': 2,
                             'speed_profile': [0.0, 30.0, 10.0, 90.0, 15.0, 50.0]})
    b = run_all(src)
    for c in ('fl', 'rr'):
        z, zd = b.column('z_' + c), b.column('zd_' + c)
        # Fourth-order central difference (truncation (w h)^4 / 30 ~ 1e-5 at 70 Hz).
        fd = (z[:-4] - 8 * z[1:-3] + 8 * z[3:-1] - z[4:]) / (12 * 0.0005)
        err = np.abs(fd - zd[2:-2]).max() / np.abs(zd).max()
        assert err < 1e-3


# ----------------------------------------------------------------------------- geometry, delay


def test_rear_is_front_delayed_by_wheelbase_integer_lag():
    # 72 km/h = 20 m/s, L = 2.8 m -> L/v = 0.14 s = 28 samples at 200 Hz.
    src = RoadProfileSource({'duration': 30.0, 'dt': 0.005, 'speed_kmh': 72.0,
                             'wheelbase': 2.8, 'seed': 5})
    b = run_all(src)
    for f, r in (('z_fl', 'z_rl'), ('z_fr', 'z_rr'), ('zd_fl', 'zd_rl')):
        assert np.abs(b.column(r)[28:] - b.column(f)[:-28]).max() < 1e-9


def test_rear_is_front_delayed_non_integer_lag():
    # L/v = 2.77 / 16.667 = 0.1662 s: not a multiple of dt. The front's value at t - L/v is
    # the same field at the same road coordinate; rear and front also agree with a closed form.
    p = {'duration': 10.0, 'dt': 0.001, 'wheelbase': 2.77, 'seed': 9}
    src = RoadProfileSource(p)
    b = run_all(src, 333)
    field = RandomRoadField(ISO8608_CLASSES['D'], 2.0, 0.011, 2.83, 9, 'correlated', 1.0)
    t = b.t
    zl, zr, _, _ = field.evaluate(V * (t - 2.77 / V))
    assert np.abs(b.column('z_rl') - zl).max() < 1e-9
    assert np.abs(b.column('z_rr') - zr).max() < 1e-9
    # Closed form: a sweep delayed by exactly L/v.
    sw = {'input': 'sweep', 'duration': 12.0, 'dt': 0.001, 'wheelbase': 2.77,
          'event_position': 5.0, 'sweep_duration': 10.0, 'amplitude': 0.05}
    b = run_all(RoadProfileSource(sw))

    def chirp(tt):
        u = tt - 5.0 / V
        inside = (u >= 0) & (u <= 10.0)
        return np.where(inside, 0.05 * np.sin(2 * np.pi * (0.5 * u + 0.5 * 24.5 / 10 * u * u)),
                        0.0)
    assert np.abs(b.column('z_fl') - chirp(b.t)).max() < 1e-9
    assert np.abs(b.column('z_rl') - chirp(b.t - 2.77 / V)).max() < 1e-9


def test_wheelbase_does_not_change_the_front_track():
    a = run_all(RoadProfileSource({'duration': 5.0, 'wheelbase': 2.8}))
    b = run_all(RoadProfileSource({'duration': 5.0, 'wheelbase': 3.6}))
    assert np.array_equal(a.column('z_fl'), b.column('z_fl'))


def test_speed_profile_distance_is_exact_integral():
    sp = SpeedProfile.from_flat([1.0, 36.0, 5.0, 72.0, 9.0, 0.0])
    t = np.linspace(0, 12, 1201)
    ref = integrate.cumulative_trapezoid(sp.speed(t), t, initial=0.0)   # exact at knots
    knots = np.isin(np.round(t, 9), [0.0, 1.0, 5.0, 9.0, 12.0])
    np.testing.assert_allclose(sp.distance(t)[knots], ref[knots], rtol=1e-12, atol=1e-12)
    assert sp.distance(12.0) == pytest.approx(10 * 1 + 15 * 4 + 10 * 4)   # 110 m, stopped
    assert sp.speed_range(None) == (0.0, 20.0)


def test_road_geometry_from_the_thesis_vehicle():
    veh = load_params_file(CONFIG)['vehicle_sim']
    geo = road_geometry_from_vehicle(veh)
    assert geo['wheelbase'] == pytest.approx(2.8)          # thesis eq. 4.6: L = 2.8 m
    assert geo['track_width'] == pytest.approx(1.0)
    assert geo['wheelbase'] == ROAD_PROFILE_SCHEMA['wheelbase'].default
    assert geo['track_width'] == ROAD_PROFILE_SCHEMA['track_width'].default
    with pytest.raises(ParameterError, match='vehicle_sim.corner_y'):
        road_geometry_from_vehicle({'corner_x': [1, 1, -1, -1]})


# ----------------------------------------------------------------------------- streaming


CASES = [
    {'two_track': 'correlated'}, {'two_track': 'independent'}, {'two_track': 'identical'},
    {'speed_profile': [0.0, 20.0, 1.0, 120.0]},
    {'input': 'step'}, {'input': 'ramp'}, {'input': 'bump', 'event_track': 'left'},
    {'input': 'pothole'}, {'input': 'sweep', 'sweep_duration': 1.0}, {'input': 'thesis_steps'},
]


@pytest.mark.parametrize('case', CASES, ids=lambda c: '-'.join(str(v) for v in c.values()))
def test_bit_identical_for_any_block_split(case):
    p = {'duration': 1.5, 'event_position': 0.5, **case}
    ref = run_all(RoadProfileSource(p), 10 ** 6).samples
    assert ref.shape == (1500, 9)
    assert np.array_equal(ref[:, 0], np.arange(1500) * 0.001)
    for n in (1, 7):
        assert ref.tobytes() == run_all(RoadProfileSource(p), n).samples.tobytes()
    rng = np.random.default_rng(0)
    src = RoadProfileSource(p)
    parts = []
    while (blk := src.next_block(int(rng.integers(1, 200)))) is not None:
        parts.append(blk)
    assert ref.tobytes() == Block.concatenate(parts).samples.tobytes()


def test_bit_identical_across_a_segment_cross_fade_and_resume():
    # Jump (set_state) to just before a grid chunk boundary at 200 km/h, then compare splits.
    p = {'duration': 0.0, 'speed_kmh': 200.0, 'dt': 0.001}
    src = RoadProfileSource(p)
    f = src.field
    k_cross = int(f.H * f.ds / (200 / 3.6) / 0.001) - 500     # front crosses the chunk edge
    state = src.get_state()
    state['next_index'] = k_cross
    json.dumps(state)
    a, b = RoadProfileSource(p), RoadProfileSource(p)
    a.set_state(state)
    b.set_state(state)
    whole = a.next_block(2000).samples
    pieces = np.vstack([b.next_block(n).samples for n in [1, 7, 992, 1000]])
    assert whole.tobytes() == pieces.tobytes()
    # Resuming from a saved state continues the stream exactly.
    c = RoadProfileSource(p)
    c.set_state(a.get_state())
    assert c.next_block(10).samples.tobytes() == a.next_block(10).samples.tobytes()
    # Stationary through the cross-fade: the grid variance stays at the target.
    z = np.concatenate([f._chunk(c)[0] for c in range(4)])
    assert z.var() == pytest.approx(f.variance, rel=0.1)


def test_duration_end_and_state_errors():
    src = RoadProfileSource({'duration': 1.0, 'block_size': 300})
    sizes = [b.n for b in iter(src.next_block, None)]
    assert sizes == [300, 300, 300, 100] and src.finished
    assert src.next_block() is None
    with pytest.raises(StateError, match='different road parameters'):
        RoadProfileSource({'seed': 2}).set_state(RoadProfileSource({'seed': 3}).get_state())
    with pytest.raises(StateError, match='next_index'):
        RoadProfileSource().set_state({'kind': 'road_profile'})


def test_endless_run_memory_is_bounded():
    src = RoadProfileSource({'duration': 0.0, 'speed_kmh': 400.0, 'dt': 0.001, 'n_max': 1.0})
    for _ in range(60):                      # 60 s at 111 m/s = 6.7 km: crosses segments
        src.next_block(1000)
    assert len(src.field._segments) <= 3 and len(src.field._chunks) <= 3
    assert src.excited_band_hz == pytest.approx((0.011 * 400 / 3.6, 400 / 3.6))


# ----------------------------------------------------------------------------- events


def test_deterministic_events_closed_form():
    base = {'duration': 3.0, 'speed_kmh': 36.0, 'event_position': 10.0, 'event_length': 0.5,
            'amplitude': 0.08, 'wheelbase': 2.5}
    t = np.arange(3000) * 0.001
    s_front, s_rear = 10 * t - 10.0, 10 * t - 12.5         # distance past the event start
    b = run_all(RoadProfileSource({**base, 'input': 'bump'}))
    for ch, u in (('fl', s_front), ('rr', s_rear)):
        inside = (u >= 0) & (u <= 0.5)
        np.testing.assert_allclose(b.column('z_' + ch),
                                   np.where(inside, 0.08 * np.sin(np.pi * u / 0.5), 0), atol=1e-12)
        np.testing.assert_allclose(b.column('zd_' + ch),
                                   np.where(inside, 0.08 * np.pi / 0.5 * 10 * np.cos(np.pi * u /
                                                                                     0.5), 0),
                                   atol=1e-9)
    b = run_all(RoadProfileSource({**base, 'input': 'step'}))
    np.testing.assert_array_equal(b.column('z_fr'), np.where(s_front >= 0, 0.08, 0.0))
    b = run_all(RoadProfileSource({**base, 'input': 'ramp'}))
    np.testing.assert_allclose(b.column('z_rl'), 0.08 * np.clip(s_rear / 0.5, 0, 1), atol=1e-12)
    assert b.column('zd_rl').max() == pytest.approx(0.08 / 0.5 * 10)
    b = run_all(RoadProfileSource({**base, 'input': 'pothole', 'event_track': 'right'}))
    np.testing.assert_array_equal(b.column('z_fr'),
                                  np.where((s_front >= 0) & (s_front < 0.5), -0.08, 0.0))
    assert not b.column('z_fl').any()


def test_thesis_validation_steps():
    # Appendix A: u = -0.15 m for 1 <= t <= 3 s at the front wheels, 7 <= t <= 9 s at the rear.
    b = run_all(RoadProfileSource({'input': 'thesis_steps', 'duration': 10.0, 'dt': 0.01}))
    t = np.arange(1000) * 0.01
    front = -0.15 * ((t >= 1) & (t <= 3))
    rear = -0.15 * ((t >= 7) & (t <= 9))
    for c, ref in (('fl', front), ('fr', front), ('rl', rear), ('rr', rear)):
        np.testing.assert_array_equal(b.column('z_' + c), ref)


# ----------------------------------------------------------------------------- bad input


@pytest.mark.parametrize('params, match', [
    ({'road_class': 'Z'}, 'road_profile.road_class'),
    ({'speed_kmh': -10.0}, 'road_profile.speed_kmh'),
    ({'dt': 0.0}, 'road_profile.dt'),
    ({'dt': -0.001}, 'road_profile.dt'),
    ({'two_track': 'mirrored'}, 'road_profile.two_track'),
    ({'input': 'square'}, 'road_profile.input'),
    ({'block_size': 0}, 'road_profile.block_size'),
    ({'duration': -1.0}, 'road_profile.duration'),
    ({'gd_n0': 0.0, 'road_class': 'custom'}, 'road_profile.gd_n0'),
    ({'speed_profile': [0.0, 50.0, 1.0]}, 'road_profile.speed_profile'),
    ({'speed_profile': [0.0, 50.0, 1.0, -5.0]}, 'road_profile.speed_profile'),
    ({'speed_profile': [2.0, 50.0, 1.0, 60.0]}, 'road_profile.speed_profile'),
    ({'n_min': 3.0}, 'road_profile.n_max'),
    ({'dt': 0.02}, 'road_profile.n_max'),                  # 2.83 * 16.7 Hz > 25 Hz: aliasing
    ({'input': 'sweep', 'sweep_f_end_hz': 0.1}, 'road_profile.sweep_f_end_hz'),
    ({'wheelbase': 0.0}, 'road_profile.wheelbase'),
    ({'speed': 60}, 'road_profile.speed'),
])
def test_bad_parameters_name_the_parameter(params, match):
    with pytest.raises(ParameterError, match=match):
        RoadProfileSource(params)


def test_bad_block_length():
    with pytest.raises(ParameterError, match='block length'):
        RoadProfileSource().next_block(0)
