"""A measured road profile classified: ISO 8608 displacement PSD fit and the IRI (pure maths).

ISO 8608 fit
------------
The one-sided displacement PSD of each track is estimated with Welch's method
(:func:`scipy.signal.welch`: Hann window, 50 % overlap, linear detrend per segment) over the
spatial frequency ``n`` [cycles/m] of the profile, sampled at ``dx`` [m] (a profile with
uneven spacing is first interpolated linearly onto its median spacing). The segment is
``2^k`` points, the longest not above ``min(8 / 0.011 cycles/m, L / 4)`` (``L`` the profile
length): 727 m, so the lowest ISO 8608 line is resolved with 8 bins below it, or a quarter of
the profile (at least 7 averages). The **fit band** is

    [max(0.011, 8 df), min(2.83, n_Nyquist / 2)] cycles/m,    df = 1 / (segment length),

(the ISO 8608 band where the profile resolves it: 8 bins above the detrended segment's DC,
below half the Nyquist frequency ``1 / (4 dx)`` where a profilometer's anti-alias filter acts)
unless given. The band is split into third-octave bands (base-2: ``2^(1/3)``); the PSD's power
in each band, ``P_b = sum G(n_i) df`` over its Welch bins, is fitted by the model's power over
the same bins, ``Gd(n0) sum (n_i / n0)^-w df``, in least squares on ``log P_b`` (every band
weighs the same, whatever its number of bins; for a given ``w``, ``log Gd(n0)`` is the mean
log ratio, and ``w`` minimises the residual on [0.5, 4]). The **class** is the ISO 8608 class
whose limits (half and twice its geometric mean ``Gd(n0)``: A below 32e-6 m^3, H from
131072e-6 m^3) hold the fitted ``Gd(n0)``; the fit with ``w`` fixed at 2 (the class lines) is
reported beside it.

IRI (ASTM E1926-08, Sayers' reference quarter car)
-------------------------------------------------
The "golden car" per unit sprung mass: ``k1 = 653 s^-2`` (tyre), ``k2 = 63.3 s^-2``
(spring), ``c = 6.0 s^-1`` (damper), ``mu = 0.15`` (unsprung / sprung mass), at
``v = 80 km/h``:

    zs'' = -c (zs' - zu') - k2 (zs - zu)
    mu zu'' = c (zs' - zu') + k2 (zs - zu) - k1 (zu - y)

driven by the profile smoothed by a 250 mm moving average (the tyre's footprint). As the
standard computes it, the car is driven by the *slope* of the smoothed profile,
``u_i = (z_{i+k} - z_i) / (k dx)``, ``k = max(1, round(0.25 m / dx))``, held constant over each
step ``dx / v`` (the exact zero-order-hold transition, :func:`scipy.signal.cont2discrete`);
its states are then the derivatives in distance of the elevation-driven ones, and

    IRI = mean_i |Z1_i - Z3_i|   [m/m] = 1000 x [m/km],  Z1 = dzs/dx, Z3 = dzu/dx,

i.e. the suspension's accumulated travel ``integral |zs' - zu'| dt`` over the distance
driven. The car starts in the steady state of the first 11 m's mean slope
(``Z1 = Z3 = (z(11 m) - z(0)) / 11 m``, ``Z2 = Z4 = 0``), as E1926 does. The standard asks for
``dx <= 0.25 m``.

References: ISO 8608:2016, Mechanical vibration - Road surface profiles - Reporting of
measured data; ASTM E1926-08, Standard Practice for Computing International Roughness Index
of Roads from Longitudinal Profile Measurements; Sayers, M. W. (1995), On the calculation of
International Roughness Index from longitudinal road profile, Transportation Research Record
1501.
"""
from __future__ import annotations

import math
from typing import Dict, Optional, Sequence, Tuple

import numpy as np

from msg_tools.errors import ParameterError

from .road import ISO8608_BAND, ISO8608_CLASSES, ISO8608_N0, ISO8608_WAVINESS

__all__ = ['GOLDEN_CAR', 'IRI_SPEED_KMH', 'IRI_BASE_LENGTH_M', 'IRI_INIT_LENGTH_M',
           'uniform_profile', 'welch_psd', 'default_fit_band', 'fit_iso8608', 'iso8608_class',
           'quarter_car_matrices', 'iri', 'classify_profile']

#: ASTM E1926 reference quarter car per unit sprung mass: k1 [1/s^2], k2 [1/s^2], c [1/s], mu.
GOLDEN_CAR = {'k1': 653.0, 'k2': 63.3, 'c': 6.0, 'mu': 0.15}
#: Simulated speed of the IRI [km/h].
IRI_SPEED_KMH = 80.0
#: Moving-average base length of the IRI's profile smoothing [m].
IRI_BASE_LENGTH_M = 0.25
#: Length over which E1926 takes the initial slope [m].
IRI_INIT_LENGTH_M = 11.0
#: Third-octave bands of the PSD fit (factor between band edges).
_BAND_RATIO = 2.0 ** (1.0 / 3.0)
#: Longest Welch segment [m]: 8 bins below the lowest ISO 8608 spatial frequency.
_MAX_SEGMENT_M = 8.0 / ISO8608_BAND[0]
#: Relative spread of the row spacing above which a profile is resampled.
_UNEVEN = 1e-6


def uniform_profile(distance, elevation) -> Tuple[float, np.ndarray, bool]:
    """Elevations on an even grid: ``(dx [m], z [m] (n,) or (n, tracks), resampled)``.

    An evenly spaced profile (spacing spread below 1e-6 relative) is returned as is;
    otherwise it is interpolated linearly onto its median spacing from its first distance.
    """
    d = np.asarray(distance, dtype=float)
    z = np.asarray(elevation, dtype=float)
    step = np.diff(d)
    if d.size < 2 or not (step > 0).all():
        raise ParameterError('distance', 'at least 2 strictly increasing distances in m',
                             f'{d.size} value(s)')
    dx = float(np.median(step))
    if float(np.ptp(step)) <= _UNEVEN * dx:
        return float((d[-1] - d[0]) / (d.size - 1)), z, False
    grid = d[0] + dx * np.arange(int(math.floor((d[-1] - d[0]) / dx + 1e-9)) + 1)
    if z.ndim == 1:
        return dx, np.interp(grid, d, z), True
    return dx, np.column_stack([np.interp(grid, d, z[:, j]) for j in range(z.shape[1])]), True


def _segment_points(n: int, dx: float) -> int:
    longest = min(_MAX_SEGMENT_M / dx, n / 4.0)
    if longest < 16:
        raise ParameterError('profile', f'at least 64 rows over >= {16 * 4 * dx:g} m for a PSD',
                             f'{n} rows')
    return int(2 ** math.floor(math.log2(longest)))


def welch_psd(z, dx: float, nperseg: Optional[int] = None) -> Tuple[np.ndarray, np.ndarray, int]:
    """One-sided displacement PSD ``G(n)`` [m^3] of an even profile: ``(n, G, nperseg)``.

    Welch (Hann window, 50 % overlap, linear detrend per segment); ``n`` in cycles/m.
    """
    from scipy import signal

    z = np.asarray(z, dtype=float)
    if nperseg is None:
        nperseg = _segment_points(z.size, dx)
    n, G = signal.welch(z, fs=1.0 / dx, window='hann', nperseg=nperseg,
                        noverlap=nperseg // 2, detrend='linear', scaling='density')
    return n, G, int(nperseg)


def default_fit_band(dx: float, nperseg: int) -> Tuple[float, float]:
    """The default fit band [cycles/m] (module docstring)."""
    df = 1.0 / (nperseg * dx)
    return max(ISO8608_BAND[0], 8.0 * df), min(ISO8608_BAND[1], 0.25 / dx)


def _band_sums(n, G, band) -> Tuple[list, list]:
    lo, hi = band
    edges = [lo]
    while edges[-1] * _BAND_RATIO < hi * (1.0 + 1e-9):
        edges.append(edges[-1] * _BAND_RATIO)
    if hi / edges[-1] > _BAND_RATIO ** 0.5 or len(edges) == 1:
        edges.append(hi)
    else:
        edges[-1] = hi
    sel_bins, powers = [], []
    for a, b in zip(edges[:-1], edges[1:]):
        sel = (n >= a) & (n < b)
        if sel.any() and G[sel].sum() > 0:
            sel_bins.append(n[sel])
            powers.append(float(G[sel].sum()))
    return sel_bins, powers


def fit_iso8608(n, G, band: Sequence[float],
                waviness: Optional[float] = None) -> Dict[str, float]:
    """Fit ``Gd(n) = Gd(n0) (n/n0)^-w`` to a PSD over ``band`` (module docstring).

    Parameters
    ----------
    n, G : array_like
        Spatial frequencies [cycles/m] (evenly spaced) and the PSD [m^3].
    band : (float, float)
        Fit band [cycles/m].
    waviness : float, optional
        Fix ``w`` (2: the class lines); None fits it on [0.5, 4].

    Returns
    -------
    dict
        ``gd_n0_m3``, ``waviness``, ``bands`` (third-octave bands used), ``rms_log10_residual``.
    """
    from scipy.optimize import minimize_scalar

    n = np.asarray(n, dtype=float)
    G = np.asarray(G, dtype=float)
    lo, hi = float(band[0]), float(band[1])
    if not (0 < lo < hi):
        raise ParameterError('band', '0 < low < high in cycles/m', (lo, hi))
    bins, powers = _band_sums(n, G, (lo, hi))
    if len(powers) < 2:
        raise ParameterError('band', 'a fit band holding at least 2 third-octave bands of the '
                             'PSD', (lo, hi))
    logp = np.log(np.asarray(powers))

    def solve(w):
        logm = np.array([math.log(np.sum((b / ISO8608_N0) ** (-w))) for b in bins])
        log_g = float(np.mean(logp - logm))
        return log_g, float(np.sum((logp - logm - log_g) ** 2))

    if waviness is None:
        res = minimize_scalar(lambda w: solve(w)[1], bounds=(0.5, 4.0), method='bounded',
                              options={'xatol': 1e-6})
        w = float(res.x)
    else:
        w = float(waviness)
    log_g, sse = solve(w)
    return {'gd_n0_m3': math.exp(log_g), 'waviness': w, 'bands': len(powers),
            'rms_log10_residual': math.sqrt(sse / len(powers)) / math.log(10.0)}


def iso8608_class(gd_n0: float) -> str:
    """The ISO 8608 class A..H whose limits (half, twice its mean) hold ``Gd(n0)`` [m^3]."""
    best = 'A'
    for name, g in ISO8608_CLASSES.items():
        if gd_n0 >= g / 2.0:
            best = name
    return best


def quarter_car_matrices(
        car: Optional[Dict[str, float]] = None) -> Tuple[np.ndarray, np.ndarray]:
    """``(A, B)`` of the reference quarter car, state ``[zs, zs', zu, zu']``, input ``y``."""
    p = dict(GOLDEN_CAR if car is None else car)
    k1, k2, c, mu = p['k1'], p['k2'], p['c'], p['mu']
    A = np.array([[0.0, 1.0, 0.0, 0.0],
                  [-k2, -c, k2, c],
                  [0.0, 0.0, 0.0, 1.0],
                  [k2 / mu, c / mu, -(k1 + k2) / mu, -c / mu]])
    B = np.array([[0.0], [0.0], [0.0], [k1 / mu]])
    return A, B


def iri(z, dx: float, speed_kmh: float = IRI_SPEED_KMH,
        base_length: float = IRI_BASE_LENGTH_M) -> float:
    """International Roughness Index [m/km] of an evenly sampled profile (ASTM E1926).

    Parameters
    ----------
    z : array_like, shape (n,)
        Elevations [m] at spacing ``dx``.
    dx : float
        Spacing [m] (E1926: <= 0.25 m).
    speed_kmh : float
        Simulated speed (80 km/h).
    base_length : float
        Moving-average base length [m] (0.25 m).
    """
    from scipy import signal

    z = np.asarray(z, dtype=float)
    k = max(1, int(round(base_length / dx)))
    k0 = max(1, int(round(IRI_INIT_LENGTH_M / dx)))
    if z.size < max(k, k0) + 2:
        raise ParameterError('profile', f'longer than {max(k, k0) * dx:g} m for the IRI',
                             f'{z.size * dx:g} m')
    slope = (z[k:] - z[:-k]) / (k * dx)           # slope of the 250 mm moving average
    A, B = quarter_car_matrices()
    C = np.array([[1.0, 0.0, -1.0, 0.0]])
    v = speed_kmh / 3.6
    Ad, Bd, Cd, Dd, _ = signal.cont2discrete((A, B, C, np.zeros((1, 1))), dx / v,
                                             method='zoh')
    b, a = signal.ss2tf(Ad, Bd, Cd, Dd)
    b = b[0]
    # E1926's start: Z1 = Z3 = the first 11 m's slope, Z2 = Z4 = 0 -- the steady state of a
    # constant slope input, i.e. the filter's steady state for that input.
    s0 = (z[k0] - z[0]) / (k0 * dx)
    zi = signal.lfilter_zi(b, a) * s0
    rel, _ = signal.lfilter(b, a, slope, zi=zi)
    return float(np.mean(np.abs(rel)) * 1000.0)


def classify_profile(distance, left, right=None,
                     band: Optional[Sequence[float]] = None) -> Dict:
    """ISO 8608 fit, class and IRI of each track of a measured profile.

    Parameters
    ----------
    distance : array_like
        Distances [m], strictly increasing.
    left : array_like
        Left-track elevations [m].
    right : array_like, optional
        Right-track elevations [m].
    band : (float, float), optional
        Fit band [cycles/m]; default :func:`default_fit_band`.

    Returns
    -------
    dict
        ``spacing_m``, ``length_m``, ``rows``, ``resampled``, ``welch`` (segment, averages),
        ``fit_band_cycles_per_m``, ``tracks`` (per track: ``gd_n0_m3``, ``waviness``,
        ``class``, ``gd_n0_w2_m3``, ``class_w2``, ``rms_log10_residual``, ``iri_m_per_km``,
        and ``psd`` arrays ``n``, ``G`` for plots), ``gd_n0_m3`` and ``class`` (geometric
        mean over the tracks), ``iri_m_per_km`` (mean of the tracks).
    """
    d = np.asarray(distance, dtype=float)
    tracks = {'left': np.asarray(left, dtype=float)}
    if right is not None:
        tracks['right'] = np.asarray(right, dtype=float)
    zz = np.column_stack(list(tracks.values()))
    dx, zz, resampled = uniform_profile(d, zz)
    nperseg = _segment_points(zz.shape[0], dx)
    fit_band = tuple(default_fit_band(dx, nperseg) if band is None else
                     (float(band[0]), float(band[1])))
    if band is None and not fit_band[0] < fit_band[1]:
        raise ParameterError('profile', 'a profile long and finely enough sampled for a fit '
                             'band (8 / segment length < 1 / (4 spacing))',
                             f'{d[-1] - d[0]:g} m at {dx:g} m spacing: band '
                             f'{fit_band[0]:g}..{fit_band[1]:g} cycles/m')
    out = {'rows': int(d.size), 'spacing_m': dx, 'length_m': float(d[-1] - d[0]),
           'resampled': resampled,
           'welch': {'window': 'hann', 'nperseg': nperseg, 'segment_length_m': nperseg * dx,
                     'overlap': 0.5, 'averages': int((zz.shape[0] - nperseg) //
                                                     (nperseg // 2) + 1),
                     'df_cycles_per_m': 1.0 / (nperseg * dx)},
           'fit_band_cycles_per_m': list(fit_band), 'tracks': {}}
    for j, name in enumerate(tracks):
        n, G, _ = welch_psd(zz[:, j], dx, nperseg)
        free = fit_iso8608(n, G, fit_band)
        fixed = fit_iso8608(n, G, fit_band, waviness=ISO8608_WAVINESS)
        out['tracks'][name] = {
            'gd_n0_m3': free['gd_n0_m3'], 'waviness': free['waviness'],
            'class': iso8608_class(free['gd_n0_m3']),
            'gd_n0_w2_m3': fixed['gd_n0_m3'], 'class_w2': iso8608_class(fixed['gd_n0_m3']),
            'rms_log10_residual': free['rms_log10_residual'], 'bands': free['bands'],
            'iri_m_per_km': iri(zz[:, j], dx), 'psd': {'n': n, 'G': G}}
    gds = [t['gd_n0_m3'] for t in out['tracks'].values()]
    out['gd_n0_m3'] = float(math.exp(np.mean(np.log(gds))))
    out['class'] = iso8608_class(out['gd_n0_m3'])
    out['iri_m_per_km'] = float(np.mean([t['iri_m_per_km'] for t in out['tracks'].values()]))
    return out
