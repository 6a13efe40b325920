"""Road profiles: ISO 8608 random roads on two tracks, deterministic events, streamed in blocks.

The road is a *spatial* field ``z(xi)`` [m] along the road coordinate ``xi`` [m]; each wheel
samples it at its own position. The front axle is at ``xi = s(t)``, the rear axle at
``xi = s(t) - L`` (``L`` = wheelbase), where ``s(t)`` [m] is the distance travelled, integrated
exactly (piecewise quadratic) from a piecewise-linear speed profile. The rear wheels therefore
see the front track delayed by exactly ``L`` in space (``L / v`` in time at constant speed), with
no rounding of the delay to a sample step.

Random road (ISO 8608:2016)
---------------------------
One-sided displacement PSD in spatial frequency ``n`` [cycles/m]:

    Gd(n) = Gd(n0) * (n / n0) ** -w,     n0 = 0.1 cycles/m,  w = 2 (waviness),

with ``Gd(n0)`` [m^3] the geometric mean of the class (A 16e-6 ... H 262144e-6 m^3, a factor 4
per class; class limits are the geometric means of neighbouring classes). In angular spatial
frequency ``Omega = 2 pi n`` [rad/m] the same PSD is ``Gd(Omega) = Gd(n) / (2 pi)``
[m^2/(rad/m)] with reference ``Omega0 = 1 rad/m``. The thesis (eq. 4.1, after Wong) writes
``G(Omega) = Csp * Omega ** -N`` with ``Omega`` in cycles/m and ``G`` in m^2/(cycles/m), so
``Gd(n0) = Csp * n0 ** -N`` and ``w = N`` (``Csp`` in m^(3-N)).

Synthesis (streaming, bit-identical for any block split)
-------------------------------------------------------
The field is built on a spatial grid of step ``ds = 1 / (8 n_max)`` from *segments* of ``P``
grid points, each a sum of cosines computed by one inverse real FFT (random phases, amplitudes
fixed by the target: ``A_k**2 / 2 = integral of Gd over the line's cell``, so each segment
carries exactly the target variance). Segment ``j`` depends only on ``(seed, j)``. Consecutive
segments overlap by ``X = P / 4`` points and are joined by a power-complementary cross-fade
(``cos``/``sin`` weights), so the road never repeats and stays stationary in variance. Between
grid points the field is a cubic Hermite interpolant of the exact grid values and exact slopes
(the slopes come from the same FFT), which gives the elevation and its slope at any ``xi``;
the rate is ``zd = dz/dxi * v(t)``. Every output sample is a pure function of its sample index,
so any block split gives bit-identical output, and memory is bounded (two segments).

Two tracks (left = +y, right = -y) share the amplitudes; their phases are identical
(``'identical'``, the thesis' ergodic road), independent, or ``'correlated'``: the right phase
is the left phase plus ``+-arccos(rho(n))`` (random sign) so that the left/right coherence is
``rho(n)`` of the isotropic road model (Dodds & Robson 1973; Kamash & Robson 1978):

    rho(n) = 2**(1 - nu) / Gamma(nu) * x**nu * K_nu(x),   x = 2 pi n b,  nu = w / 2,

for track width ``b`` [m] (``rho = x K_1(x)`` for w = 2). The magnitude-squared coherence that
:func:`scipy.signal.coherence` estimates is ``rho**2``.

Measured profiles (``input: file``)
-----------------------------------
:class:`MeasuredProfile` reads a CSV ``distance_m,left_m[,right_m]`` (:func:`read_profile_csv`;
errors name the row) and is linear between its rows. The wheels sample it through the same
road coordinate ``xi`` as the synthetic road, at profile distance ``xi + d_0 + L``: the rear
axle starts on the first row ``d_0``, the front axle ``L`` further on, and the run must end
before the front axle leaves the last row (checked when the source is built).
:mod:`suspension_sim.road_classify` classifies such a profile (ISO 8608 fit, IRI).
"""
from __future__ import annotations

import hashlib
import json
import math
from typing import Dict, Optional, Sequence, Tuple

import numpy as np

from msg_tools.blocks import Block
from msg_tools.errors import ParameterError, StateError
from msg_tools.params import Param, ParamSchema

__all__ = [
    'ISO8608_N0', 'ISO8608_OMEGA0', 'ISO8608_WAVINESS', 'ISO8608_CLASSES', 'ISO8608_BAND',
    'THESIS_CSP_GRAVEL_HIGHWAY', 'THESIS_ROAD_CLASS', 'CHANNELS', 'ROAD_PROFILE_SCHEMA',
    'iso8608_gd_n0', 'iso8608_class_limits', 'displacement_psd', 'displacement_psd_omega',
    'csp_to_gd_n0', 'thesis_psd', 'band_variance', 'isotropic_coherence',
    'octave_band_edges', 'road_geometry_from_vehicle', 'SpeedProfile', 'RandomRoadField',
    'RoadProfileSource', 'MeasuredProfile', 'read_profile_csv', 'PROFILE_HEADER',
]

#: ISO 8608 reference spatial frequency n0 [cycles/m].
ISO8608_N0 = 0.1
#: ISO 8608 reference angular spatial frequency Omega0 [rad/m].
ISO8608_OMEGA0 = 1.0
#: ISO 8608 waviness w of the class lines [-].
ISO8608_WAVINESS = 2.0
#: Geometric mean Gd(n0) [m^3] of each ISO 8608 class (Table 1 of the standard).
ISO8608_CLASSES: Dict[str, float] = {
    'A': 16e-6, 'B': 64e-6, 'C': 256e-6, 'D': 1024e-6,
    'E': 4096e-6, 'F': 16384e-6, 'G': 65536e-6, 'H': 262144e-6,
}
#: ISO 8608 spatial frequency band of the classification [cycles/m] (wavelengths 90.9 .. 0.35 m).
ISO8608_BAND = (0.011, 2.83)
#: The thesis' Appendix C "highway with gravel" (Wong): Csp [m^0.9] with N = 2.1 (cycles/m).
THESIS_CSP_GRAVEL_HIGHWAY = (4.4e-6, 2.1)
#: The ISO class the thesis' "rough road" maps to (docs/road.md explains why).
THESIS_ROAD_CLASS = 'D'

#: Output channels of the road stage.
CHANNELS = ('t', 'z_fl', 'z_fr', 'z_rl', 'z_rr', 'zd_fl', 'zd_fr', 'zd_rl', 'zd_rr')

#: Road coordinate of the field's first grid point relative to the front axle's start [m]:
#: the rear axle starts at -wheelbase, so the field starts this far behind and the front track
#: does not depend on the wheelbase.
_FIELD_ORIGIN_M = -50.0
_STATE_VERSION = 1

INPUTS = ('random', 'step', 'ramp', 'bump', 'pothole', 'sweep', 'thesis_steps', 'file')
#: Header of a measured longitudinal profile CSV (``input: file``; the right track optional).
PROFILE_HEADER = 'distance_m,left_m,right_m'
TWO_TRACK_MODES = ('identical', 'independent', 'correlated')

ROAD_PROFILE_SCHEMA = ParamSchema('road_profile', (
    Param('road_class', THESIS_ROAD_CLASS, 'ISO 8608 class A..H, or custom (gd_n0, waviness)',
          choices=tuple(ISO8608_CLASSES) + ('custom',)),
    Param('gd_n0', 1024e-6, 'Gd(n0) at n0 = 0.1 cycles/m when road_class is custom', 'm^3',
          min=0.0, min_exclusive=True, max=1.0),
    Param('waviness', ISO8608_WAVINESS, 'waviness w of Gd(n) = Gd(n0) (n/n0)^-w (custom only; '
          'ISO classes use 2)', '', min=0.5, max=4.0),
    Param('n_min', ISO8608_BAND[0], 'lowest spatial frequency synthesised', 'cycles/m',
          min=1e-4, max=10.0),
    Param('n_max', ISO8608_BAND[1], 'highest spatial frequency synthesised', 'cycles/m',
          min=1e-3, max=100.0),
    Param('speed_kmh', 60.0, 'constant vehicle speed (used when speed_profile is empty)',
          'km/h', min=0.0, min_exclusive=True, max=400.0),
    Param('speed_profile', (), 'piecewise-linear speed: flattened [t0, v0, t1, v1, ...] '
          '(s, km/h), times increasing, constant outside; empty = speed_kmh', 's, km/h',
          element=float),
    Param('seed', 1, 'random seed of the road', '', min=0, max=2 ** 63 - 1),
    Param('dt', 0.001, 'sample time', 's', min=0.0, min_exclusive=True, max=1.0),
    # 1000: rclpy costs ~200 us per message whatever its size, so bigger blocks mean a faster
    # graph; 1 s of data per block is still prompt for live life-consumed monitoring.
    Param('block_size', 1000, 'samples per block', 'samples', min=1, max=1_000_000),
    Param('duration', 60.0, 'simulated duration; 0 = endless', 's', min=0.0),
    Param('two_track', 'correlated', 'left/right tracks: identical (thesis, ergodic), '
          'independent, or correlated (isotropic coherence for track_width)',
          choices=TWO_TRACK_MODES),
    Param('input', 'random', 'road input: ISO random road, a deterministic validation input, '
          'or file (a measured longitudinal profile, profile_file)', choices=INPUTS),
    Param('profile_file', '', 'input file: CSV of a measured longitudinal profile, header '
          'distance_m,left_m[,right_m] (m; distances strictly increasing; one track = both), '
          'relative to the working directory; the rear axle starts on its first row'),
    Param('profile_detrend', 'linear', 'input file: removed from each track before driving: '
          'linear (least-squares line: datum and grade), mean, or none',
          choices=('linear', 'mean', 'none')),
    Param('amplitude', 0.1, 'height of step/ramp/bump, depth of pothole, amplitude of sweep',
          'm', min=0.0, max=1.0),
    Param('event_position', 10.0, 'distance the front axle travels before the event starts',
          'm', min=0.0),
    Param('event_length', 0.5, 'length of ramp, bump or pothole', 'm', min=0.0,
          min_exclusive=True, max=100.0),
    Param('event_track', 'both', 'track(s) carrying the event', choices=('both', 'left', 'right')),
    Param('sweep_f_start_hz', 0.5, 'sweep start frequency at speed_kmh', 'Hz', min=0.0),
    Param('sweep_f_end_hz', 25.0, 'sweep end frequency at speed_kmh', 'Hz', min=0.0),
    Param('sweep_duration', 30.0, 'sweep duration at speed_kmh', 's', min=0.0,
          min_exclusive=True),
    Param('real_time_factor', 0.0, 'pacing: 0 = as fast as possible, 1 = wall clock', '',
          min=0.0, max=1000.0),
    Param('wheelbase', 2.8, 'front to rear axle distance (vehicle_sim corner_x)', 'm',
          min=0.0, min_exclusive=True, max=-_FIELD_ORIGIN_M),
    Param('track_width', 1.0, 'left to right wheel distance (vehicle_sim corner_y)', 'm',
          min=0.0, min_exclusive=True, max=10.0),
    Param('max_blocks_in_flight', 8, 'flow-control window beyond the slowest consumer',
          'blocks', min=1, max=60),
    Param('flow_consumers', ('fatigue', 'recorder'), 'consumers that must ack on pipeline/ack '
          '(empty = no flow control)', element=str),
    Param('autostart', True, 'node: start streaming as soon as subscribers are there; false = '
          'wait for the ~/start service (std_srvs/Trigger), used by multi-process runs that '
          'first check the whole graph is matched'),
    Param('min_subscribers', 1, 'node: subscribers road/profile needs before streaming starts '
          '(blocks sent before discovery are lost and would stall the flow window)', '',
          min=0, max=100),
    Param('wait_for', ('vehicle_sim', 'mount_force', 'fatigue', 'recorder'), 'node: start '
          'gate: stream only once each of these nodes reports on /diagnostics that its '
          'pipeline writers have matched their readers (and road/profile has matched theirs); '
          'empty = only min_subscribers', element=str),
    Param('exit_when_done', True, 'node process: exit (code 0) at the end of duration, once '
          'every flow consumer has acknowledged the last block (ros2 run use)'),
))


# --------------------------------------------------------------------------- ISO 8608 PSD


def iso8608_gd_n0(road_class: str) -> float:
    """Geometric-mean displacement PSD ``Gd(n0)`` [m^3] of an ISO 8608 class ``'A'..'H'``."""
    try:
        return ISO8608_CLASSES[road_class]
    except (KeyError, TypeError):
        raise ParameterError('road_class', 'one of ' + ', '.join(ISO8608_CLASSES),
                             road_class) from None


def iso8608_class_limits(road_class: str) -> Tuple[float, float]:
    """Lower and upper limits of ``Gd(n0)`` [m^3] of a class (half and twice the mean)."""
    g = iso8608_gd_n0(road_class)
    return g / 2.0, g * 2.0


def displacement_psd(n, gd_n0: float, waviness: float = ISO8608_WAVINESS) -> np.ndarray:
    """One-sided displacement PSD ``Gd(n) = Gd(n0) (n/n0)^-w`` [m^3 = m^2/(cycles/m)].

    Parameters
    ----------
    n : array_like
        Spatial frequency [cycles/m], > 0.
    gd_n0 : float
        ``Gd(n0)`` at ``n0 = 0.1`` cycles/m [m^3].
    waviness : float
        Exponent ``w`` [-].
    """
    n = np.asarray(n, dtype=float)
    return gd_n0 * (n / ISO8608_N0) ** (-waviness)


def displacement_psd_omega(omega, gd_n0: float, waviness: float = ISO8608_WAVINESS):
    """The same PSD in angular spatial frequency: ``Gd(Omega)`` [m^2/(rad/m)], Omega [rad/m]."""
    omega = np.asarray(omega, dtype=float)
    return displacement_psd(omega / (2.0 * math.pi), gd_n0, waviness) / (2.0 * math.pi)


def csp_to_gd_n0(csp: float, N: float) -> float:
    """ISO ``Gd(n0)`` [m^3] of the thesis' ``G(Omega) = Csp Omega^-N`` (Omega in cycles/m)."""
    return csp * ISO8608_N0 ** (-N)


def thesis_psd(n, csp: float, N: float) -> np.ndarray:
    """Thesis eq. (4.1): ``G = Csp * n^-N`` [m^2/(cycles/m)], ``n`` [cycles/m] (after Wong)."""
    return csp * np.asarray(n, dtype=float) ** (-N)


def _psd_integral(a, b, gd_n0: float, w: float):
    """Closed-form integral of Gd(n) from a to b [m^2] (a, b arrays, 0 < a <= b)."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    c = gd_n0 * ISO8608_N0 ** w
    if abs(w - 1.0) < 1e-12:
        return c * np.log(b / a)
    return c * (b ** (1.0 - w) - a ** (1.0 - w)) / (1.0 - w)


def band_variance(n_lo: float, n_hi: float, gd_n0: float,
                  waviness: float = ISO8608_WAVINESS) -> float:
    """Variance [m^2] of a road with PSD Gd over ``[n_lo, n_hi]`` cycles/m (the rms squared)."""
    return float(_psd_integral(n_lo, n_hi, gd_n0, waviness))


def isotropic_coherence(n, track_width: float, waviness: float = ISO8608_WAVINESS):
    """Left/right coherence ``rho(n)`` of an isotropic road (Dodds & Robson 1973).

    ``rho = 2^(1-nu)/Gamma(nu) x^nu K_nu(x)``, ``x = 2 pi n b``, ``nu = w/2``: the ratio of the
    cross-spectrum of two parallel tracks ``b`` apart to the track PSD, for an isotropic
    surface whose profile PSD is ``n^-w``. Real-valued; magnitude-squared coherence is rho**2.

    Parameters
    ----------
    n : array_like
        Spatial frequency [cycles/m], >= 0.
    track_width : float
        Distance between the tracks ``b`` [m].
    waviness : float
        ``w`` [-], > 0.
    """
    from scipy.special import gamma, kv

    n = np.asarray(n, dtype=float)
    nu = waviness / 2.0
    x = 2.0 * math.pi * n * track_width
    out = np.ones_like(x)
    pos = x > 0
    with np.errstate(over='ignore', invalid='ignore', under='ignore'):
        xp = x[pos]
        val = 2.0 ** (1.0 - nu) / gamma(nu) * xp ** nu * kv(nu, xp)
    out[pos] = np.nan_to_num(val, nan=0.0)
    return np.clip(out, 0.0, 1.0)


def octave_band_edges(n_min: float, n_max: float) -> np.ndarray:
    """Octave band edges ``n_min * 2^k`` [cycles/m] covering ``[n_min, n_max]``.

    The last band is kept only if at least half an octave wide (ends at ``n_max``).
    """
    edges = [n_min]
    while edges[-1] * 2.0 <= n_max * (1.0 + 1e-9):
        edges.append(edges[-1] * 2.0)
    if n_max / edges[-1] >= math.sqrt(2.0):
        edges.append(n_max)
    return np.asarray(edges)


def road_geometry_from_vehicle(vehicle_params: dict) -> dict:
    """Wheelbase and track width [m] from a ``vehicle_sim`` section's ``corner_x``/``corner_y``.

    ``corner_x``/``corner_y`` are ordered FL, FR, RL, RR [m] from the body CG (ISO 8855).
    Returns ``{'wheelbase': mean front x - mean rear x, 'track_width': mean left y - mean
    right y}``.
    """
    for key in ('corner_x', 'corner_y'):
        if key not in vehicle_params:
            raise ParameterError(f'vehicle_sim.{key}', 'four corner coordinates in m (FL, FR, '
                                 'RL, RR)', 'missing')
    x = np.asarray(vehicle_params['corner_x'], dtype=float)
    y = np.asarray(vehicle_params['corner_y'], dtype=float)
    if x.shape != (4,) or y.shape != (4,):
        raise ParameterError('vehicle_sim.corner_x/corner_y', 'four values each (FL, FR, RL, RR)',
                             (list(x), list(y)))
    wheelbase = float((x[0] + x[1]) / 2.0 - (x[2] + x[3]) / 2.0)
    track = float((y[0] + y[2]) / 2.0 - (y[1] + y[3]) / 2.0)
    if not wheelbase > 0:
        raise ParameterError('vehicle_sim.corner_x', 'front corners ahead of rear corners',
                             list(x))
    if not track > 0:
        raise ParameterError('vehicle_sim.corner_y', 'left corners (+y) left of right corners',
                             list(y))
    return {'wheelbase': wheelbase, 'track_width': track}


# --------------------------------------------------------------------------- speed profile


class SpeedProfile:
    """Piecewise-linear speed ``v(t)`` [m/s] and its exact integral ``s(t)`` [m].

    Parameters
    ----------
    times : sequence of float
        Knot times [s], strictly increasing, >= 0.
    speeds : sequence of float
        Speeds at the knots [m/s], >= 0. Constant before the first and after the last knot.
    """

    def __init__(self, times: Sequence[float], speeds: Sequence[float]):
        self.times = np.asarray(times, dtype=float)
        self.speeds = np.asarray(speeds, dtype=float)
        tk, vk = self.times, self.speeds
        # Distance at each knot: v0 * t0 before the first knot, trapezoids after.
        seg = 0.5 * (vk[1:] + vk[:-1]) * np.diff(tk)
        self._s_knots = vk[0] * tk[0] + np.concatenate([[0.0], np.cumsum(seg)])
        dtk = np.diff(tk)
        self._acc = np.concatenate([np.diff(vk) / dtk, [0.0]]) if len(tk) > 1 else np.zeros(1)

    @classmethod
    def from_flat(cls, flat: Sequence[float], name: str = 'road_profile.speed_profile'):
        """Build from ``[t0, v0_kmh, t1, v1_kmh, ...]`` (s, km/h), validating it."""
        flat = list(flat)
        if len(flat) < 2 or len(flat) % 2:
            raise ParameterError(name, 'pairs [t0, v0_kmh, t1, v1_kmh, ...] (an even number '
                                 '>= 2 of values)', flat)
        t = np.asarray(flat[0::2], dtype=float)
        v = np.asarray(flat[1::2], dtype=float)
        if not (np.isfinite(t).all() and np.isfinite(v).all()):
            raise ParameterError(name, 'finite times and speeds', flat)
        if t[0] < 0 or (len(t) > 1 and not (np.diff(t) > 0).all()):
            raise ParameterError(name, 'times >= 0 and strictly increasing', list(t))
        if (v < 0).any():
            raise ParameterError(name, 'speeds >= 0 km/h', list(v))
        if not (v > 0).any():
            raise ParameterError(name, 'at least one speed > 0 km/h', list(v))
        return cls(t, v / 3.6)

    @classmethod
    def constant(cls, v_ms: float) -> 'SpeedProfile':
        return cls([0.0], [v_ms])

    @property
    def is_constant(self) -> bool:
        return len(self.times) == 1

    def speed(self, t) -> np.ndarray:
        """Speed [m/s] at times ``t`` [s]."""
        t = np.asarray(t, dtype=float)
        if self.is_constant:
            return np.full_like(t, self.speeds[0])
        return np.interp(t, self.times, self.speeds)

    def distance(self, t) -> np.ndarray:
        """Distance travelled [m] at times ``t`` [s] (exact integral of :meth:`speed`)."""
        t = np.asarray(t, dtype=float)
        v0 = self.speeds[0]
        if self.is_constant:
            return v0 * t
        i = np.searchsorted(self.times, t, side='right') - 1
        before = i < 0
        i = np.clip(i, 0, len(self.times) - 1)
        tau = t - self.times[i]
        s = self._s_knots[i] + self.speeds[i] * tau + 0.5 * self._acc[i] * tau * tau
        return np.where(before, v0 * t, s)

    def speed_range(self, t_end: Optional[float]) -> Tuple[float, float]:
        """Minimum and maximum speed [m/s] over ``[0, t_end]`` (whole profile if None)."""
        v = [self.speed(0.0)]
        v += [vk for tk, vk in zip(self.times, self.speeds) if t_end is None or tk <= t_end]
        if t_end is not None:
            v.append(self.speed(t_end))
        v = np.asarray(v, dtype=float)
        return float(v.min()), float(v.max())


# --------------------------------------------------------------------------- random field


class RandomRoadField:
    """Two-track ISO 8608 random road as a function of the road coordinate (pure, seeded).

    Parameters
    ----------
    gd_n0 : float
        ``Gd(n0)`` [m^3].
    waviness : float
        ``w`` [-].
    n_min, n_max : float
        Synthesised band [cycles/m].
    seed : int
        Random seed; the field is a pure function of ``(parameters, seed)``.
    two_track : {'identical', 'independent', 'correlated'}
    track_width : float
        Track width [m] (coherence of the correlated mode).

    Attributes
    ----------
    ds : float
        Grid step [m], ``1 / (8 n_max)``.
    P, X, H : int
        Segment length, cross-fade length and hop [grid points].
    """

    def __init__(self, gd_n0: float, waviness: float, n_min: float, n_max: float, seed: int,
                 two_track: str = 'correlated', track_width: float = 1.0):
        if not n_max > n_min:
            raise ParameterError('road_profile.n_max', f'> n_min = {n_min} cycles/m', n_max)
        if two_track not in TWO_TRACK_MODES:
            raise ParameterError('road_profile.two_track', ', '.join(TWO_TRACK_MODES), two_track)
        self.gd_n0, self.waviness = float(gd_n0), float(waviness)
        self.n_min, self.n_max = float(n_min), float(n_max)
        self.seed, self.two_track, self.track_width = int(seed), two_track, float(track_width)
        self.ds = 1.0 / (8.0 * self.n_max)
        # >= 32 spectral lines in the lowest octave (line spacing 1/(P ds) <= n_min/32).
        need = 32.0 / (self.n_min * self.ds)
        self.P = int(2 ** max(12, math.ceil(math.log2(need))))
        if self.P > 2 ** 23:
            raise ParameterError('road_profile.n_min', f'n_max/n_min <= {2 ** 23 / 256:g} '
                                 '(segment length)', self.n_min)
        self.X = self.P // 4
        self.H = self.P - self.X
        k = np.arange(self.P // 2 + 1)
        dn = 1.0 / (self.P * self.ds)
        self.n_lines = k * dn
        lo = np.clip((k - 0.5) * dn, self.n_min, self.n_max)
        hi = np.clip((k + 0.5) * dn, self.n_min, self.n_max)
        var = np.zeros_like(lo)
        inside = hi > lo
        var[inside] = _psd_integral(lo[inside], hi[inside], self.gd_n0, self.waviness)
        var[0] = 0.0
        self._amp = np.sqrt(2.0 * var)          # cosine amplitude per line [m]
        self._lines = np.nonzero(self._amp > 0)[0]
        if two_track == 'correlated':
            rho = isotropic_coherence(self.n_lines[self._lines], self.track_width,
                                      self.waviness)
            self._dphi = np.arccos(np.clip(rho, -1.0, 1.0))
        # Cross-fade weights over X points (power complementary, cos^2 + sin^2 = 1).
        theta = 0.5 * math.pi * (np.arange(self.X) + 0.5) / self.X
        self._wc, self._ws = np.cos(theta), np.sin(theta)
        self._dtheta = 0.5 * math.pi / (self.X * self.ds)   # d theta / d xi [rad/m]
        self._segments: Dict[int, np.ndarray] = {}
        self._chunks: Dict[int, np.ndarray] = {}

    @property
    def variance(self) -> float:
        """Target variance [m^2] (integral of Gd over [n_min, n_max]); each segment has it."""
        return band_variance(self.n_min, self.n_max, self.gd_n0, self.waviness)

    def _segment(self, j: int) -> np.ndarray:
        """Segment j: array (4, P) of [z_left, dz_left, z_right, dz_right] on the grid."""
        seg = self._segments.get(j)
        if seg is not None:
            return seg
        m = len(self._lines)
        # One stream per segment: (seed, j) only, so the field is the same whatever the order
        # in which segments are requested.
        rng = np.random.default_rng(np.random.SeedSequence([self.seed, 0x52D0, j + 1]))
        phi_l = rng.uniform(0.0, 2.0 * math.pi, m)
        phi_r_indep = rng.uniform(0.0, 2.0 * math.pi, m)
        sign = np.where(rng.random(m) < 0.5, -1.0, 1.0)
        if self.two_track == 'identical':
            phi_r = phi_l
        elif self.two_track == 'independent':
            phi_r = phi_r_indep
        else:
            phi_r = phi_l + sign * self._dphi
        out = np.empty((4, self.P))
        k = self._lines
        amp = self._amp[k]
        wave = 2.0 * math.pi * self.n_lines[k]       # rad/m
        for row, phi in ((0, phi_l), (2, phi_r)):
            spec = np.zeros(self.P // 2 + 1, dtype=complex)
            spec[k] = 0.5 * self.P * amp * np.exp(1j * phi)
            out[row] = np.fft.irfft(spec, n=self.P)
            spec[k] *= 1j * wave
            out[row + 1] = np.fft.irfft(spec, n=self.P)
        self._segments[j] = out
        for old in [i for i in self._segments if i < j - 1]:
            del self._segments[old]
        return out

    def _chunk(self, c: int) -> np.ndarray:
        """Grid chunk c (grid points [c H, (c+1) H)): (4, H), segments c-1 and c cross-faded."""
        ch = self._chunks.get(c)
        if ch is not None:
            return ch
        prev, cur = self._segment(c - 1), self._segment(c)
        X = self.X
        out = cur[:, :self.H].copy()
        wc, ws = self._wc, self._ws
        for z, d in ((0, 1), (2, 3)):
            a, b = prev[z, self.H:], cur[z, :X]
            da, db = prev[d, self.H:], cur[d, :X]
            out[z, :X] = wc * a + ws * b
            out[d, :X] = wc * da + ws * db + self._dtheta * (wc * b - ws * a)
        self._chunks[c] = out
        return out

    def _release_below(self, grid_index: int) -> None:
        c_lo = grid_index // self.H
        for c in [c for c in self._chunks if c < c_lo]:
            del self._chunks[c]

    def _gather(self, idx: np.ndarray) -> np.ndarray:
        """Grid values (4, len(idx)) at grid indices ``idx`` (>= 0)."""
        c = idx // self.H
        c_lo, c_hi = int(c.min()), int(c.max())
        if c_lo == c_hi:
            return self._chunk(c_lo)[:, idx - c_lo * self.H]
        out = np.empty((4, idx.size))
        for ci in range(c_lo, c_hi + 1):
            sel = c == ci
            if sel.any():
                out[:, sel] = self._chunk(ci)[:, idx[sel] - ci * self.H]
        return out

    def evaluate(self, xi, release: bool = False):
        """Elevations and slopes of both tracks at road coordinates ``xi`` [m].

        Parameters
        ----------
        xi : array_like, shape (m,)
            Road coordinate [m], >= -50 m (the field's origin).
        release : bool
            Drop cached grid chunks below ``min(xi)`` (streaming use, positions increase).

        Returns
        -------
        z_left, z_right, dz_left, dz_right : ndarray, shape (m,)
            Elevations [m] and slopes dz/dxi [m/m].
        """
        q = (np.asarray(xi, dtype=float) - _FIELD_ORIGIN_M) / self.ds
        if q.size and q.min() < 0:
            raise ParameterError('xi', f'road coordinates >= {_FIELD_ORIGIN_M} m',
                                 float(q.min() * self.ds + _FIELD_ORIGIN_M))
        i0 = np.floor(q).astype(np.int64)
        tau = q - i0
        g0 = self._gather(i0)
        g1 = self._gather(i0 + 1)
        if release and i0.size:
            self._release_below(int(i0.min()))
        # Cubic Hermite basis (values and slopes at both ends of the grid interval).
        t2 = tau * tau
        omt = 1.0 - tau
        h00 = (1.0 + 2.0 * tau) * omt * omt
        h10 = tau * omt * omt
        h01 = t2 * (3.0 - 2.0 * tau)
        h11 = t2 * (tau - 1.0)
        d00 = 6.0 * t2 - 6.0 * tau
        d10 = 3.0 * t2 - 4.0 * tau + 1.0
        d11 = 3.0 * t2 - 2.0 * tau
        ds = self.ds
        res = []
        for z, d in ((0, 1), (2, 3)):
            zz = h00 * g0[z] + h10 * ds * g0[d] + h01 * g1[z] + h11 * ds * g1[d]
            dd = d00 * (g0[z] - g1[z]) / ds + d10 * g0[d] + d11 * g1[d]
            res.append((zz, dd))
        return res[0][0], res[1][0], res[0][1], res[1][1]


# --------------------------------------------------------------------------- measured profile


def read_profile_csv(path) -> Tuple[np.ndarray, np.ndarray, Optional[np.ndarray], np.ndarray]:
    """Read a measured longitudinal profile CSV (``input: file``).

    Format: lines starting with ``#`` and blank lines are skipped; the first other line is the
    header, two or three column names (documented as :data:`PROFILE_HEADER`,
    ``distance_m,left_m[,right_m]``); then one row per point: distance along the road [m]
    (strictly increasing), left-track elevation [m], optionally right-track elevation [m].

    Parameters
    ----------
    path : str or Path
        The CSV file.

    Returns
    -------
    distance, left : ndarray, shape (n,)
        Distances [m] and left elevations [m].
    right : ndarray or None
        Right elevations [m] (None: a one-track file).
    lines : ndarray of int, shape (n,)
        The file line number (1-based) of each row, for error messages.

    Raises
    ------
    InputFileError
        A missing or unreadable file, a missing header, a row with the wrong number of fields,
        a field that is not a number, NaN or infinity, or a distance not greater than the
        previous row's: one line naming the row (``row N (line L)``).
    """
    from msg_tools.errors import InputFileError

    try:
        with open(path, 'r', encoding='utf-8') as fh:
            text = fh.read()
    except (OSError, UnicodeDecodeError) as exc:
        raise InputFileError(path, f'cannot read the profile ({exc.__class__.__name__}: '
                             f'{exc})') from None
    header = None
    rows, lines = [], []
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith('#'):
            continue
        fields = [f.strip() for f in line.split(',')]
        if header is None:
            try:
                [float(f) for f in fields]
            except ValueError:
                header = fields
                if len(header) not in (2, 3):
                    raise InputFileError(path, f'line {number}: header {line!r}: expected 2 or '
                                         f'3 columns ({PROFILE_HEADER})') from None
                continue
            raise InputFileError(path, f'line {number}: expected the header '
                                 f'{PROFILE_HEADER!r} (right_m optional), got numbers')
        row = len(rows) + 1
        if len(fields) != len(header):
            raise InputFileError(path, f'row {row} (line {number}): expected {len(header)} '
                                 f'fields ({",".join(header)}), got {len(fields)}')
        try:
            values = [float(f) for f in fields]
        except ValueError:
            raise InputFileError(path, f'row {row} (line {number}): expected numbers, got '
                                 f'{line!r}') from None
        rows.append(values)
        lines.append(number)
    if header is None or len(rows) < 2:
        raise InputFileError(path, f'expected a header {PROFILE_HEADER!r} and at least 2 rows, '
                             f'got {len(rows)} row(s)')
    data = np.asarray(rows, dtype=float)
    lines = np.asarray(lines, dtype=np.int64)
    bad = np.nonzero(~np.isfinite(data).all(axis=1))[0]
    if bad.size:
        i = int(bad[0])
        col = header[int(np.nonzero(~np.isfinite(data[i]))[0][0])]
        raise InputFileError(path, f'row {i + 1} (line {lines[i]}): {col} is not finite '
                             f'({data[i].tolist()}); expected finite numbers in m')
    step = np.diff(data[:, 0])
    bad = np.nonzero(~(step > 0))[0]
    if bad.size:
        i = int(bad[0]) + 1
        raise InputFileError(path, f'row {i + 1} (line {lines[i]}): distance '
                             f'{float(data[i, 0])!r} m is not greater than the previous '
                             f'row\'s {float(data[i - 1, 0])!r} m (distances must increase '
                             'strictly)')
    right = data[:, 2].copy() if data.shape[1] == 3 else None
    return data[:, 0].copy(), data[:, 1].copy(), right, lines


def _detrend(d: np.ndarray, z: np.ndarray, how: str) -> np.ndarray:
    if how == 'none':
        return z
    if how == 'mean':
        return z - z.mean()
    dc = d - d.mean()
    slope = float(np.dot(dc, z - z.mean()) / np.dot(dc, dc))
    return z - z.mean() - slope * dc


class MeasuredProfile:
    """A measured two-track profile as a function of distance: linear between the rows (pure).

    Parameters
    ----------
    path : str or Path
        The CSV (:func:`read_profile_csv`); a one-track file drives both tracks.
    detrend : {'linear', 'mean', 'none'}
        Removed from each track (least-squares line, mean, nothing).

    Attributes
    ----------
    distance, left, right : ndarray
        Distances [m] and the (detrended) elevations [m] of both tracks.
    lines : ndarray of int
        File line of each row.
    two_tracks : bool
        True if the file has a right column.
    digest : str
        SHA-256 of the file's bytes (part of the source's state fingerprint).
    """

    def __init__(self, path, detrend: str = 'linear'):
        self.path = str(path)
        d, left, right, lines = read_profile_csv(path)
        self.two_tracks = right is not None
        self.distance, self.lines = d, lines
        self.left = _detrend(d, left, detrend)
        self.right = _detrend(d, right, detrend) if right is not None else self.left
        self._slope_l = np.diff(self.left) / np.diff(d)
        self._slope_r = np.diff(self.right) / np.diff(d) if right is not None else self._slope_l
        with open(path, 'rb') as fh:
            self.digest = hashlib.sha256(fh.read()).hexdigest()[:16]

    @property
    def start(self) -> float:
        return float(self.distance[0])

    @property
    def end(self) -> float:
        return float(self.distance[-1])

    @property
    def spacing_range(self) -> Tuple[float, float]:
        """Smallest and largest row spacing [m]."""
        step = np.diff(self.distance)
        return float(step.min()), float(step.max())

    def evaluate(self, u, release: bool = False):
        """Elevations and slopes of both tracks at profile distances ``u`` [m].

        Linear interpolation between rows; the slope is that of the row interval holding
        ``u`` (at a row, the interval after it). A pure function of ``u`` (``release`` is
        accepted for the :class:`RandomRoadField` interface and ignored).

        Returns
        -------
        z_left, z_right, dz_left, dz_right : ndarray
            Elevations [m] and slopes dz/du [-].
        """
        u = np.asarray(u, dtype=float)
        d = self.distance
        i = np.clip(np.searchsorted(d, u, side='right') - 1, 0, d.size - 2)
        tau = u - d[i]
        dl, dr = self._slope_l[i], self._slope_r[i]
        return self.left[i] + dl * tau, self.right[i] + dr * tau, dl, dr


# --------------------------------------------------------------------------- events


def _event_field(p: dict, xi: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """Deterministic spatial input at road coordinates ``xi`` [m]: (z [m], dz/dxi [-])."""
    kind, A = p['input'], p['amplitude']
    x0, ell = p['event_position'], p['event_length']
    u = xi - x0
    z = np.zeros_like(xi)
    dz = np.zeros_like(xi)
    if kind == 'step':
        z = np.where(u >= 0.0, A, 0.0)
    elif kind == 'ramp':
        r = np.clip(u / ell, 0.0, 1.0)
        z = A * r
        dz = np.where((u >= 0.0) & (u < ell), A / ell, 0.0)
    elif kind == 'bump':
        inside = (u >= 0.0) & (u <= ell)
        arg = math.pi * u / ell
        z = np.where(inside, A * np.sin(arg), 0.0)
        dz = np.where(inside, A * math.pi / ell * np.cos(arg), 0.0)
    elif kind == 'pothole':
        z = np.where((u >= 0.0) & (u < ell), -A, 0.0)
    elif kind == 'sweep':
        v_ref = p['speed_kmh'] / 3.6
        T = p['sweep_duration']
        f0, f1 = p['sweep_f_start_hz'], p['sweep_f_end_hz']
        tt = u / v_ref                       # time at the reference speed [s]
        inside = (tt >= 0.0) & (tt <= T)
        phase = 2.0 * math.pi * (f0 * tt + 0.5 * (f1 - f0) / T * tt * tt)
        freq = f0 + (f1 - f0) * tt / T
        z = np.where(inside, A * np.sin(phase), 0.0)
        dz = np.where(inside, A * np.cos(phase) * 2.0 * math.pi * freq / v_ref, 0.0)
    return z, dz


#: Thesis Appendix A / Fig. 3-13 validation input: (corners, t_start, t_end, height m).
THESIS_STEPS = ((('fl', 'fr'), 1.0, 3.0, -0.15), (('rl', 'rr'), 7.0, 9.0, -0.15))


# --------------------------------------------------------------------------- source stage


class RoadProfileSource:
    """Source stage: wheel elevations and rates for FL, FR, RL, RR in blocks.

    Parameters
    ----------
    params : dict
        ``road_profile`` parameters; validated with :data:`ROAD_PROFILE_SCHEMA` (defaults fill
        missing keys; unknown keys and bad values raise ParameterError naming the key).

    Attributes
    ----------
    channels : tuple of str
        :data:`CHANNELS`: ``t`` [s], ``z_*`` [m], ``zd_*`` [m/s].
    dt : float
        Sample time [s].
    excited_band_hz : tuple of float
        Temporal frequency band [Hz] the run excites: ``(n_min v_min, n_max v_max)`` for the
        random road, ``(f_start, f_end)`` (at the actual speeds) for the sweep, ``(0, 1/(2 dt))``
        for steps, ramps, bumps and potholes, ``(v_min / length, min(1/(2 dt), v_max /
        (2 x largest row spacing)))`` for a measured profile.
    """

    channels = CHANNELS

    def __init__(self, params: Optional[dict] = None):
        p = ROAD_PROFILE_SCHEMA.validate(params or {})
        self.params = p
        self.dt = p['dt']
        self.block_size = p['block_size']
        self.duration = p['duration']
        self.wheelbase = p['wheelbase']
        nyquist = 0.5 / self.dt
        if p['speed_profile']:
            self.speed = SpeedProfile.from_flat(p['speed_profile'])
        else:
            self.speed = SpeedProfile.constant(p['speed_kmh'] / 3.6)
        self.total_samples = (int(round(self.duration / self.dt)) if self.duration > 0
                              else None)
        v_min, v_max = self.speed.speed_range(self.duration if self.duration > 0 else None)
        if p['road_class'] == 'custom':
            self.gd_n0, self.waviness = p['gd_n0'], p['waviness']
        else:
            self.gd_n0, self.waviness = ISO8608_CLASSES[p['road_class']], ISO8608_WAVINESS
        self.field = None
        kind = p['input']
        if kind == 'random':
            if not p['n_max'] > p['n_min']:
                raise ParameterError('road_profile.n_max', f'> n_min = {p["n_min"]} cycles/m',
                                     p['n_max'])
            if p['n_max'] * v_max > nyquist:
                raise ParameterError(
                    'road_profile.n_max', f'n_max * v_max <= 1/(2 dt) = {nyquist:g} Hz '
                    f'(v_max = {v_max:g} m/s; lower n_max or dt, or the road aliases)',
                    p['n_max'])
            self.field = RandomRoadField(self.gd_n0, self.waviness, p['n_min'], p['n_max'],
                                         p['seed'], p['two_track'], p['track_width'])
            self.excited_band_hz = (p['n_min'] * v_min, p['n_max'] * v_max)
        elif kind == 'sweep':
            if not p['sweep_f_end_hz'] > p['sweep_f_start_hz']:
                raise ParameterError('road_profile.sweep_f_end_hz',
                                     f'> sweep_f_start_hz = {p["sweep_f_start_hz"]} Hz',
                                     p['sweep_f_end_hz'])
            scale = 3.6 / p['speed_kmh']
            f_lo, f_hi = p['sweep_f_start_hz'] * v_min * scale, p['sweep_f_end_hz'] * v_max * scale
            if f_hi > nyquist:
                raise ParameterError('road_profile.sweep_f_end_hz',
                                     f'a sweep below 1/(2 dt) = {nyquist:g} Hz at the speeds '
                                     'driven', p['sweep_f_end_hz'])
            self.excited_band_hz = (f_lo, f_hi)
        elif kind == 'file':
            self.field = self._measured_profile(p, v_min, v_max, nyquist)
        else:
            self.excited_band_hz = (0.0, nyquist)
        self._next = 0
        fingerprinted = {k: v for k, v in p.items() if k not in (
            'block_size', 'real_time_factor', 'max_blocks_in_flight', 'flow_consumers')}
        if kind == 'file':      # the profile's content, not only its path
            fingerprinted['profile_digest'] = self.field.digest
        else:                   # the synthetic road's fingerprint as before the file input
            for key in ('profile_file', 'profile_detrend'):
                fingerprinted.pop(key, None)
        self._fingerprint = hashlib.sha256(
            json.dumps(fingerprinted, sort_keys=True, default=list).encode()).hexdigest()[:16]

    def _measured_profile(self, p: dict, v_min: float, v_max: float,
                          nyquist: float) -> 'MeasuredProfile':
        """The ``input: file`` profile, checked to cover the whole run.

        The rear axle starts on the first row (road coordinate ``xi = -wheelbase``), the front
        axle ``wheelbase`` further on; the front axle must stay on the profile until the last
        sample.
        """
        from msg_tools.errors import InputFileError

        if not p['profile_file']:
            raise ParameterError('road_profile.profile_file', 'the path of a profile CSV '
                                 f'({PROFILE_HEADER}) with input: file', p['profile_file'])
        if self.total_samples is None:
            raise ParameterError('road_profile.duration', 'a finite duration (> 0 s) with '
                                 'input: file (a file has an end)', self.duration)
        prof = MeasuredProfile(p['profile_file'], p['profile_detrend'])
        t_last = max(self.total_samples - 1, 0) * self.dt
        travelled = float(self.speed.distance(t_last))
        need = self.wheelbase + travelled
        if prof.start + need > prof.end:
            raise InputFileError(
                p['profile_file'], f'row {prof.distance.size} (line {prof.lines[-1]}), the '
                f'last, is at {prof.end:g} m: the profile covers {prof.end - prof.start:g} m '
                f'from {prof.start:g} m, the run needs {need:g} m (wheelbase '
                f'{self.wheelbase:g} m + {travelled:g} m driven in {t_last:g} s); shorten '
                'road_profile.duration or use a longer profile')
        self._xi_offset = prof.start + self.wheelbase
        # Wavelengths from the profile's length to twice its largest row spacing, at the
        # speeds driven (the rows are linearly interpolated; no content is added between them).
        lo, hi = prof.spacing_range
        self.excited_band_hz = (v_min / (prof.end - prof.start), min(nyquist, v_max / (2 * hi)))
        return prof

    # ----------------------------------------------------------------- streaming
    @property
    def next_index(self) -> int:
        """Sample index of the next sample to produce."""
        return self._next

    @property
    def finished(self) -> bool:
        return self.total_samples is not None and self._next >= self.total_samples

    def next_block(self, n: Optional[int] = None) -> Optional[Block]:
        """The next ``n`` samples (default ``block_size``); None once ``duration`` is reached.

        The last block of a finite run may be shorter than ``n``.
        """
        n = self.block_size if n is None else int(n)
        if n < 1:
            raise ParameterError('n', 'a block length >= 1 sample', n)
        if self.total_samples is not None:
            n = min(n, self.total_samples - self._next)
            if n <= 0:
                return None
        k = np.arange(self._next, self._next + n, dtype=np.int64)
        self._next += n
        return self.samples_at(k)

    def samples_at(self, k: np.ndarray) -> Block:
        """Samples at integer indices ``k`` (a pure function of ``k``); times ``k * dt``."""
        t = k * self.dt
        p = self.params
        if p['input'] == 'thesis_steps':
            cols = {c: np.zeros_like(t) for c in CHANNELS[1:]}
            for corners, t0, t1, h in THESIS_STEPS:
                on = np.where((t >= t0) & (t <= t1), h, 0.0)
                for c in corners:
                    cols['z_' + c] = cols['z_' + c] + on
            return Block.from_columns(t, np.column_stack([cols[c] for c in CHANNELS[1:]]),
                                      CHANNELS)
        s = self.speed.distance(t)
        v = self.speed.speed(t)
        xi = np.concatenate([s, s - self.wheelbase])      # front then rear axle
        m = t.size
        if p['input'] == 'file':    # profile distance = xi + first row + wheelbase
            zl, zr, dl, dr = self.field.evaluate(xi + self._xi_offset)
        elif self.field is not None:
            zl, zr, dl, dr = self.field.evaluate(xi, release=True)
        else:
            ze, de = _event_field(p, xi)
            zero = np.zeros_like(ze)
            track = p['event_track']
            zl, dl = (ze, de) if track in ('both', 'left') else (zero, zero)
            zr, dr = (ze, de) if track in ('both', 'right') else (zero, zero)
        values = np.column_stack([
            zl[:m], zr[:m], zl[m:], zr[m:],
            dl[:m] * v, dr[:m] * v, dl[m:] * v, dr[m:] * v,
        ])
        return Block.from_columns(t, values, CHANNELS)

    def get_state(self) -> dict:
        """JSON-serialisable state: the next sample index (everything else is seeded)."""
        return {'kind': 'road_profile', 'version': _STATE_VERSION,
                'fingerprint': self._fingerprint, 'next_index': int(self._next)}

    def set_state(self, state: dict) -> None:
        """Restore a state from :meth:`get_state` of a source with the same parameters."""
        try:
            kind, version = state['kind'], state['version']
            fingerprint, nxt = state['fingerprint'], int(state['next_index'])
        except (KeyError, TypeError, ValueError):
            raise StateError('road_profile state: expected keys kind, version, fingerprint, '
                             f'next_index, got {state!r}') from None
        if kind != 'road_profile' or version != _STATE_VERSION:
            raise StateError(f'road_profile state: expected kind road_profile version '
                             f'{_STATE_VERSION}, got {kind!r} version {version!r}')
        if fingerprint != self._fingerprint:
            raise StateError('road_profile state: saved with different road parameters '
                             f'(fingerprint {fingerprint}, this source {self._fingerprint})')
        if nxt < 0:
            raise StateError(f'road_profile state: next_index must be >= 0, got {nxt}')
        self._next = nxt

    # ----------------------------------------------------------------- targets
    def target_psd(self, n) -> np.ndarray:
        """Target one-sided displacement PSD [m^3] at spatial frequency ``n`` [cycles/m]."""
        return displacement_psd(n, self.gd_n0, self.waviness)

    def target_variance(self) -> float:
        """Target variance [m^2] over the synthesised band (random input)."""
        return band_variance(self.params['n_min'], self.params['n_max'], self.gd_n0,
                             self.waviness)
