"""Cross-spectral matrix of the four wheels' road elevations at constant speed (pure numpy).

The road of :mod:`suspension_sim.road` is a two-track spatial field with one-sided PSD
``Gd(n) = Gd(n0) (n / n0)^-w`` [m^3] over ``n_min <= n <= n_max`` cycles/m and nothing
outside. At constant speed ``v`` [m/s] a wheel sees the temporal frequency ``f = n v`` and
the one-sided temporal PSD

    G(f) = Gd(f / v) / v      [m^2/Hz],   n_min v <= f <= n_max v   (0 outside).

Two tracks. :class:`suspension_sim.road.RandomRoadField` gives both tracks the same
deterministic line amplitudes and phases ``phi_r = phi_l`` (``identical``), independent
uniform phases (``independent``) or ``phi_r = phi_l +- arccos(rho(n))`` with a random sign
(``correlated``; ``rho`` the isotropic coherence of
:func:`suspension_sim.road.isotropic_coherence`). The cross-spectrum of a line is its power
times ``E[exp(j (phi_l - phi_r))]``: 1, 0, and ``E[exp(-+ j arccos rho)] = cos(arccos rho) =
rho`` (the sign's two cases average the sines away). So the left/right cross-spectrum is
real, ``G_LR(f) = rho(f / v) G(f)``, with ``rho = 1``, ``0`` or the isotropic coherence.

Wheelbase delay. The rear wheels sample the same field ``L`` behind the front ones, i.e. the
front track delayed by ``tau = L / v``: ``z_rear(t) = z_front(t - tau)``, ``Z_rear = e^(-j w
tau) Z_front``.

Convention: ``S_ij(f) = E[Z_i Z_j^*]`` (one-sided, ``i, j`` in FL, FR, RL, RR), so a linear
system ``Y = H Z`` has ``S_y = H S H^H``. (``scipy.signal.csd(x_i, x_j)`` estimates
``E[Z_i^* Z_j] = S_ji``.) The matrix has rank 2 (two independent tracks at most):
``S = L L^H`` with the exact factor (:func:`wheel_input_factor`)

    L = sqrt(G) [[1, 0], [rho, sqrt(1 - rho^2)], [e, 0], [rho e, sqrt(1 - rho^2) e]],
    e = exp(-j 2 pi f tau),

which is what the stress spectra use (no eigen-solve, exactly Hermitian positive
semi-definite).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping, Sequence, Tuple

import numpy as np

from msg_tools.errors import ParameterError

from .road import (ISO8608_CLASSES, ISO8608_WAVINESS, ROAD_PROFILE_SCHEMA, TWO_TRACK_MODES,
                   displacement_psd, isotropic_coherence)

__all__ = ['RoadSpectrum', 'road_spectrum_from_params', 'WHEELS']

#: Wheel order of the matrices (the road stream's FL, FR, RL, RR).
WHEELS = ('fl', 'fr', 'rl', 'rr')
_TRACK = (0, 1, 0, 1)        # left, right
_REAR = (False, False, True, True)


@dataclass(frozen=True)
class RoadSpectrum:
    """The random road seen by the four wheels at constant speed.

    Parameters
    ----------
    gd_n0 : float
        ``Gd(n0)`` [m^3] at ``n0 = 0.1`` cycles/m.
    waviness : float
        ``w`` [-].
    n_min, n_max : float
        Band [cycles/m].
    speed_ms : float
        Constant speed [m/s], > 0.
    wheelbase : float
        ``L`` [m].
    track_width : float
        ``b`` [m] (coherence of the correlated mode).
    two_track : {'identical', 'independent', 'correlated'}
    """

    gd_n0: float
    waviness: float
    n_min: float
    n_max: float
    speed_ms: float
    wheelbase: float
    track_width: float
    two_track: str

    def __post_init__(self):
        if self.two_track not in TWO_TRACK_MODES:
            raise ParameterError('road_profile.two_track', ', '.join(TWO_TRACK_MODES),
                                 self.two_track)
        if not (self.speed_ms > 0 and math.isfinite(self.speed_ms)):
            raise ParameterError('road_profile.speed_kmh', 'a constant speed > 0',
                                 self.speed_ms * 3.6)
        if not self.n_max > self.n_min > 0:
            raise ParameterError('road_profile.n_max', f'> n_min = {self.n_min} > 0 cycles/m',
                                 self.n_max)

    @property
    def band_hz(self) -> Tuple[float, float]:
        """Temporal band ``(n_min v, n_max v)`` [Hz] outside which the PSD is 0."""
        return self.n_min * self.speed_ms, self.n_max * self.speed_ms

    @property
    def delay_s(self) -> float:
        """Wheelbase delay ``L / v`` [s]."""
        return self.wheelbase / self.speed_ms

    def track_psd(self, f_hz) -> np.ndarray:
        """One-sided PSD ``G(f) = Gd(f/v) / v`` [m^2/Hz] of one track (0 outside the band)."""
        f = np.asarray(f_hz, dtype=float)
        n = f / self.speed_ms
        inside = (n >= self.n_min) & (n <= self.n_max)
        out = np.zeros_like(f)
        out[inside] = displacement_psd(n[inside], self.gd_n0, self.waviness) / self.speed_ms
        return out

    def coherence(self, f_hz) -> np.ndarray:
        """Left/right coherence ``rho(f / v)`` [-] (real; magnitude-squared is rho^2)."""
        f = np.asarray(f_hz, dtype=float)
        if self.two_track == 'identical':
            return np.ones_like(f)
        if self.two_track == 'independent':
            return np.zeros_like(f)
        return isotropic_coherence(f / self.speed_ms, self.track_width, self.waviness)

    def factor(self, f_hz, wheels: Sequence[str] = WHEELS) -> np.ndarray:
        """Exact factor ``L`` (nf, len(wheels), 2) with ``S = L L^H`` (module docstring)."""
        f = np.atleast_1d(np.asarray(f_hz, dtype=float))
        g = np.sqrt(self.track_psd(f))
        rho = self.coherence(f)
        s = np.sqrt(np.clip(1.0 - rho * rho, 0.0, 1.0))
        e = np.exp(-2j * np.pi * f * self.delay_s)
        out = np.zeros((f.size, len(wheels), 2), dtype=complex)
        for i, w in enumerate(wheels):
            if w not in WHEELS:
                raise ParameterError('wheels', 'names among ' + ', '.join(WHEELS), w)
            k = WHEELS.index(w)
            d = e if _REAR[k] else 1.0
            if _TRACK[k] == 0:
                out[:, i, 0] = g * d
            else:
                out[:, i, 0] = g * rho * d
                out[:, i, 1] = g * s * d
        return out

    def csd(self, f_hz, wheels: Sequence[str] = WHEELS) -> np.ndarray:
        """Cross-spectral matrix ``S_ij = E[Z_i Z_j^*]`` (nf, w, w) [m^2/Hz], one-sided."""
        L = self.factor(f_hz, wheels)
        return L @ np.conj(np.swapaxes(L, 1, 2))

    def variance(self) -> float:
        """Elevation variance of one wheel [m^2] (the band integral of Gd)."""
        from .road import band_variance
        return band_variance(self.n_min, self.n_max, self.gd_n0, self.waviness)


def road_spectrum_from_params(road_params: Mapping) -> RoadSpectrum:
    """The :class:`RoadSpectrum` of a ``road_profile`` section (validated here).

    Raises
    ------
    ParameterError
        A deterministic ``input`` (the spectral method needs the random road), or a
        ``speed_profile`` (it needs a constant speed).
    """
    p = ROAD_PROFILE_SCHEMA.validate(dict(road_params))
    if p['input'] != 'random':
        raise ParameterError('road_profile.input', 'random (the spectral method needs the ISO '
                             '8608 random road)', p['input'])
    if p['speed_profile']:
        raise ParameterError('road_profile.speed_profile', 'empty (the spectral method needs '
                             'a constant speed, speed_kmh)', list(p['speed_profile']))
    if p['road_class'] == 'custom':
        gd, w = p['gd_n0'], p['waviness']
    else:
        gd, w = ISO8608_CLASSES[p['road_class']], ISO8608_WAVINESS
    return RoadSpectrum(float(gd), float(w), float(p['n_min']), float(p['n_max']),
                        float(p['speed_kmh']) / 3.6, float(p['wheelbase']),
                        float(p['track_width']), p['two_track'])
