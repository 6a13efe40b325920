"""Spectral fatigue cross-check: Dirlik and narrow-band damage from a Welch stress PSD.

The stress of each probe is treated as a stationary Gaussian process around its static mean.
Its one-sided PSD ``G(f)`` [Pa^2/Hz] is estimated by Welch's method (Hann window, 50 %
overlap, constant detrend, density scaling: the defaults of ``scipy.signal.welch``), here in
streaming form (:class:`StreamingWelch`: ``scipy.signal.get_window`` and ``scipy.fft.rfft`` on
the segments as they complete; equal to ``scipy.signal.welch`` on the whole record, to rounding,
for any block split). Spectral moments ``m_j = int f^j G(f) df``.

Damage over ``T`` seconds with Basquin ``1/N = 2 (sigma_ar / sigma'_f)^k`` (``k = -1/b``, no
knee) and Goodman on the static mean ``sigma_m`` (``sigma_ar = g S / 2``,
``g = 1 / (1 - sigma_m / S_u)``, ``g = 1`` for compressive means as in :mod:`fatigue_node.sn`):

``D = nu T 2 (g / (2 sigma'_f))^k E[S^k]``

* narrow band (Rayleigh ranges; Bendat 1964): ``nu = nu_0 = sqrt(m2/m0)``,
  ``E[S^k] = (2 sqrt(2 m0))^k Gamma(1 + k/2)``;
* Dirlik (1985), ranges from the mixture of an exponential and two Rayleigh densities,
  ``nu = nu_p = sqrt(m4/m2)``, with ``x_m = m1/m0 sqrt(m2/m4)``, ``gamma = m2 / sqrt(m0 m4)``,
  ``D1 = 2 (x_m - gamma^2) / (1 + gamma^2)``, ``R = (gamma - x_m - D1^2) / (1 - gamma - D1 +
  D1^2)``, ``D2 = (1 - gamma - D1 + D1^2) / (1 - R)``, ``D3 = 1 - D1 - D2``,
  ``Q = 1.25 (gamma - D3 - D2 R) / D1``, and in closed form
  ``E[S^k] = (2 sqrt(m0))^k [D1 Q^k Gamma(1+k) + 2^(k/2) Gamma(1+k/2) (D2 |R|^k + D3)]``.

Degenerate signals (defined values, never an exception): a stress whose spectral moments are
not all positive, or whose rms ``sqrt(m0)`` is at most :data:`NEGLIGIBLE_RMS_PA` or
:data:`NEGLIGIBLE_RMS_FRACTION` of its static mean, is constant for this purpose: both
estimates are 0. A PSD for which Dirlik's fitted parameters are undefined (``D1 <= 0``,
``Q <= 0``, ``R = 1``, a division by zero or a non-finite value; e.g. all power in one bin,
as for a step or a single event) gives ``nan`` from :func:`dirlik_damage`;
:func:`spectral_cross_check` turns both cases into a ``spectral_note`` ("not applicable: ...")
with ``dirlik_damage`` None.

References: Dirlik, T. (1985), Application of computers in fatigue analysis, PhD thesis,
University of Warwick; Welch, P. D. (1967), IEEE Trans. Audio Electroacoust. 15(2).
"""
from __future__ import annotations

import math
from typing import Optional

import numpy as np
import scipy.fft
import scipy.signal
from numpy.lib.stride_tricks import sliding_window_view
from scipy.special import gammaln

from msg_tools.errors import ParameterError, StateError

from .materials import Material

__all__ = ['StreamingWelch', 'spectral_moments', 'dirlik_damage', 'narrow_band_damage',
           'dirlik_pdf', 'goodman_factor', 'spectral_applicability', 'dirlik_applicability',
           'spectral_cross_check', 'NEGLIGIBLE_RMS_PA', 'NEGLIGIBLE_RMS_FRACTION']

#: A stress of rms at most this [Pa] is constant for the spectral cross-check.
NEGLIGIBLE_RMS_PA = 1e-3
#: ... or of rms at most this fraction of its static mean (round-off around a constant).
NEGLIGIBLE_RMS_FRACTION = 1e-9

_STATE_KIND = 'fatigue_node.spectral.StreamingWelch'


class StreamingWelch:
    """Welch PSD of ``P`` channels accumulated block by block.

    Segments of ``nperseg`` samples start every ``nperseg - nperseg // 2`` samples from the
    first sample of the stream (as ``scipy.signal.welch`` with ``noverlap=nperseg // 2``); a
    trailing partial segment is not used. Each segment has its mean removed, is multiplied by
    the periodic Hann window (``scipy.signal.get_window('hann', nperseg)``), transformed with
    ``scipy.fft.rfft`` and its one-sided density periodogram added to a running sum; the PSD is
    that sum over the number of segments. Memory: one segment of samples plus a batch.

    :meth:`process` only stores the samples (and the static-mean sum); the segments are
    transformed in batches of about :attr:`BATCH_SEGMENTS` segments, or when :meth:`psd` or
    :meth:`get_state` needs them. The periodograms completed by each :meth:`process` call are
    summed as one group, so the PSD's floats depend on the calls' block sizes only, never on
    when a batch ran (a checkpoint taken at any moment does not change the result).

    Parameters
    ----------
    n_channels : int
    fs : float
        Sampling frequency [Hz].
    nperseg : int
        Segment length [samples], >= 8.
    """

    #: Buffered samples (in segments) before a batch of periodograms is computed.
    BATCH_SEGMENTS = 32

    def __init__(self, n_channels: int, fs: float, nperseg: int = 256):
        if int(nperseg) < 8:
            raise ParameterError('spectral_nperseg', 'an integer >= 8', nperseg)
        if not (fs > 0 and math.isfinite(fs)):
            raise ParameterError('fs', 'a positive sampling frequency in Hz', fs)
        self.P = int(n_channels)
        self.fs = float(fs)
        self.nperseg = int(nperseg)
        self.step = self.nperseg - self.nperseg // 2
        n = self.nperseg
        self._win = scipy.signal.get_window('hann', n)          # periodic (fftbins=True)
        self._scale = 1.0 / (self.fs * np.sum(self._win ** 2))
        # Density scale per frequency, doubled in the one-sided band (all but 0 and Nyquist).
        self._weight = np.full(n // 2 + 1, 2.0 * self._scale)
        self._weight[0] = self._scale
        if n % 2 == 0:
            self._weight[-1] = self._scale
        self.segments = 0
        self.n = 0
        self._psd_sum = np.zeros((n // 2 + 1, self.P))
        self._sum = np.zeros(self.P)       # for the static mean
        # Samples not consumed by a computed segment yet: _store[:_rows]. Its first row is the
        # start of the next segment to compute.
        self._store = np.empty((n + self.BATCH_SEGMENTS * self.step, self.P))
        self._rows = 0
        self._vlen = 0                     # rows not consumed by a counted segment
        self._groups: list = []            # segments completed by each process() call, pending

    @property
    def frequencies(self) -> np.ndarray:
        """Frequencies [Hz], shape (nperseg // 2 + 1,)."""
        return scipy.fft.rfftfreq(self.nperseg, 1.0 / self.fs)

    def process(self, x) -> None:
        """Add samples ``x`` of shape (n, P)."""
        x = np.asarray(x, dtype=float).reshape(-1, self.P)
        m = x.shape[0]
        self.n += m
        self._sum += x.sum(axis=0)
        if m == 0:
            return
        if self._rows + m > self._store.shape[0]:
            self._flush()
            if self._rows + m > self._store.shape[0]:
                store = np.empty((self._rows + m + self.BATCH_SEGMENTS * self.step, self.P))
                store[:self._rows] = self._store[:self._rows]
                self._store = store
        self._store[self._rows:self._rows + m] = x
        self._rows += m
        self._groups.append(self._count(m))

    def _count(self, m: int) -> int:
        """Segments completed by a call of ``m`` rows."""
        n, step = self.nperseg, self.step
        length = self._vlen + m
        count = 0 if length < n else (length - n) // step + 1
        self._vlen = length - count * step
        self.segments += count
        return count

    def _flush(self) -> None:
        """Compute the pending segments' periodograms and add them, call by call."""
        total = sum(self._groups)
        if total:
            n, step = self.nperseg, self.step
            # (total, P, n) view of the overlapping segments, no copy; then the constant
            # detrend (each segment's mean removed) into a new array, windowed in place.
            view = sliding_window_view(self._store[:(total - 1) * step + n], n, axis=0)[::step]
            seg = view - view.mean(axis=-1, keepdims=True)
            seg *= self._win
            spec = scipy.fft.rfft(seg, axis=-1, overwrite_x=True)
            # |X|^2 from the interleaved (re, im) pairs, times the density scale (twice that
            # inside the one-sided band).
            sq = np.square(spec.view(np.float64))
            p = sq[..., 0::2] + sq[..., 1::2]
            p *= self._weight
            a = 0
            for count in self._groups:
                if count:
                    self._psd_sum += p[a:a + count].sum(axis=0).T
                    a += count
            left = self._rows - total * step
            self._store[:left] = self._store[total * step:self._rows].copy()
            self._rows = left
        self._groups = []

    def __getstate__(self) -> dict:
        return self.get_state()

    def __setstate__(self, state: dict) -> None:
        self.__init__(state['P'], state['fs'], state['nperseg'])
        self.set_state(state)

    def psd(self) -> Optional[np.ndarray]:
        """Mean periodogram [unit^2/Hz], shape (nperseg // 2 + 1, P); None before a segment."""
        if self.segments == 0:
            return None
        self._flush()
        return self._psd_sum / self.segments

    def mean(self) -> np.ndarray:
        """Static mean of each channel over all samples seen."""
        return self._sum / self.n if self.n else np.zeros(self.P)

    def get_state(self) -> dict:
        self._flush()
        return {'kind': _STATE_KIND, 'P': self.P, 'fs': self.fs, 'nperseg': self.nperseg,
                'buf': self._store[:self._rows].tolist(), 'psd_sum': self._psd_sum.tolist(),
                'segments': self.segments, 'n': self.n, 'sum': self._sum.tolist()}

    def set_state(self, state: dict) -> None:
        if state.get('kind') != _STATE_KIND or state['P'] != self.P or \
                state['nperseg'] != self.nperseg or state['fs'] != self.fs:
            raise StateError('StreamingWelch.set_state: state of another PSD estimator')
        buf = np.asarray(state['buf'], dtype=float).reshape(-1, self.P)
        psd_sum = np.asarray(state['psd_sum'], dtype=float)
        total = np.asarray(state['sum'], dtype=float)
        if psd_sum.shape != (self.nperseg // 2 + 1, self.P) or total.shape != (self.P,):
            raise StateError(f'StreamingWelch.set_state: psd_sum of shape {psd_sum.shape} and '
                             f'sum of shape {total.shape}, expected '
                             f'{(self.nperseg // 2 + 1, self.P)} and {(self.P,)}')
        self._store = np.empty((max(buf.shape[0], self.nperseg)
                                + self.BATCH_SEGMENTS * self.step, self.P))
        self._store[:buf.shape[0]] = buf
        self._rows = buf.shape[0]
        self._vlen = buf.shape[0]
        self._groups = []
        self._psd_sum = psd_sum
        self._sum = total
        self.segments = int(state['segments'])
        self.n = int(state['n'])


def spectral_moments(f, G, orders=(0, 1, 2, 4)) -> dict:
    """``m_j = int f^j G(f) df`` (trapezoid) for each order j; f [Hz], G one-sided.

    ``G`` of shape (n,) gives floats; of shape (n, P) (one PSD per column) arrays of shape (P,).
    """
    f = np.asarray(f, dtype=float)
    G = np.asarray(G, dtype=float)
    if G.ndim == 2:
        fj = f[:, None]
        return {j: np.trapezoid(fj ** j * G, f, axis=0) for j in orders}
    return {j: float(np.trapezoid(f ** j * G, f)) for j in orders}


def goodman_factor(mean: float, material: Material,
                   compressive_mean_benefit: bool = False) -> float:
    """``g = 1 / (1 - sigma_m / S_u)`` (inf for sigma_m >= S_u): the time domain's Goodman
    rule (:func:`fatigue_node.sn.equivalent_amplitude`, amplitude-free for Goodman), so a
    compressive mean counts as 0 (``g = 1``) unless ``compressive_mean_benefit`` (then
    ``g < 1``).
    """
    sm = float(mean)
    if not compressive_mean_benefit:
        sm = max(sm, 0.0)
    Su = material.ultimate_strength
    return math.inf if sm >= Su else 1.0 / (1.0 - sm / Su)


def _prefactor(material: Material, g: float, k: float) -> float:
    # 2 (g / (2 sigma'_f))^k, in logs is not needed for k ~ 14 but keeps inf handling simple
    if math.isinf(g):
        return math.inf
    return 2.0 * (g / (2.0 * material.fatigue_strength_coefficient)) ** k


def _dirlik_params(m: dict):
    m0, m1, m2, m4 = m[0], m[1], m[2], m[4]
    xm = m1 / m0 * math.sqrt(m2 / m4)
    gam = m2 / math.sqrt(m0 * m4)
    D1 = 2.0 * (xm - gam ** 2) / (1.0 + gam ** 2)
    R = (gam - xm - D1 ** 2) / (1.0 - gam - D1 + D1 ** 2)
    D2 = (1.0 - gam - D1 + D1 ** 2) / (1.0 - R)
    D3 = 1.0 - D1 - D2
    Q = 1.25 * (gam - D3 - D2 * R) / D1
    return D1, D2, D3, Q, R


def spectral_applicability(m: dict, mean: float = 0.0) -> Optional[str]:
    """None when the moments ``m`` describe a varying stress, else why the spectral estimates
    are 0 (``'constant stress ...'``).

    Parameters
    ----------
    m : dict
        ``{0: m0, 2: m2, ...}`` [Pa^2 Hz^j].
    mean : float
        Static mean stress [Pa].
    """
    m0, m2 = float(m[0]), float(m[2])
    m4 = float(m.get(4, 1.0))
    if not all(math.isfinite(v) and v > 0 for v in (m0, m2, m4)):
        return 'constant stress (zero spectral moments)'
    rms = math.sqrt(m0)
    if rms <= max(NEGLIGIBLE_RMS_PA, NEGLIGIBLE_RMS_FRACTION * abs(float(mean))):
        return f'constant stress (rms {rms:.3g} Pa)'
    return None


def dirlik_applicability(m: dict) -> Optional[str]:
    """None when Dirlik's parameters are defined for the moments ``m`` (m0, m1, m2, m4 > 0),
    else why not (``'Dirlik parameters undefined: ...'``).
    """
    try:
        D1, D2, D3, Q, R = _dirlik_params(m)
    except (ZeroDivisionError, ValueError, OverflowError):
        return 'Dirlik parameters undefined (division by zero; power in one frequency bin?)'
    values = (D1, D2, D3, Q, R)
    if not all(math.isfinite(v) for v in values):
        return 'Dirlik parameters undefined (not finite)'
    if D1 <= 0.0 or Q <= 0.0:
        return f'Dirlik parameters undefined (D1 = {D1:.3g}, Q = {Q:.3g}; expected > 0)'
    return None


def dirlik_pdf(S, m: dict) -> np.ndarray:
    """Dirlik's probability density of stress ranges ``S`` [Pa] for moments ``m``."""
    D1, D2, D3, Q, R = _dirlik_params(m)
    s0 = 2.0 * math.sqrt(m[0])
    Z = np.asarray(S, dtype=float) / s0
    return (D1 / Q * np.exp(-Z / Q) + D2 * Z / R ** 2 * np.exp(-Z ** 2 / (2 * R ** 2))
            + D3 * Z * np.exp(-Z ** 2 / 2)) / s0


def _check(f, G):
    f = np.asarray(f, dtype=float)
    G = np.asarray(G, dtype=float)
    if f.shape != G.shape or f.ndim != 1 or f.size < 3:
        raise ParameterError('psd', 'frequencies and PSD of the same 1-D shape (>= 3 points)',
                             f'{f.shape} and {G.shape}')
    return f, G


def dirlik_damage(f, G, duration_s: float, material: Material, mean: float = 0.0,
                  moments: Optional[dict] = None,
                  compressive_mean_benefit: bool = False) -> float:
    """Dirlik damage [-] of ``duration_s`` seconds of a process with one-sided PSD ``G(f)``.

    Parameters
    ----------
    f : array_like, shape (n,)
        Frequencies [Hz].
    G : array_like, shape (n,)
        One-sided stress PSD [Pa^2/Hz].
    duration_s : float
    material : Material
        Basquin constants and S_u (Goodman on ``mean``).
    mean : float
        Static mean stress [Pa].
    moments : dict, optional
        ``{0: m0, 1: m1, 2: m2, 4: m4}`` of ``G`` already computed (:func:`spectral_moments`
        or its vectorised form for many PSDs); ``f`` and ``G`` are then not read.

    Returns
    -------
    float
        The damage; 0 for a constant stress (:func:`spectral_applicability`), ``nan`` when
        Dirlik's parameters are undefined for this PSD (:func:`dirlik_applicability`).
    """
    if moments is None:
        f, G = _check(f, G)
        m = spectral_moments(f, G)
    else:
        m = moments
    if spectral_applicability(m, mean) is not None:
        return 0.0
    if dirlik_applicability(m) is not None:
        return math.nan
    k = -1.0 / material.fatigue_strength_exponent
    D1, D2, D3, Q, R = _dirlik_params(m)
    ESk = (2.0 * math.sqrt(m[0])) ** k * (
        D1 * math.exp(k * math.log(Q) + gammaln(1.0 + k)) +
        math.exp(0.5 * k * math.log(2.0) + gammaln(1.0 + 0.5 * k)) * (D2 * abs(R) ** k + D3))
    nu_p = math.sqrt(m[4] / m[2])
    return nu_p * duration_s * _prefactor(
        material, goodman_factor(mean, material, compressive_mean_benefit), k) * ESk


def narrow_band_damage(f, G, duration_s: float, material: Material, mean: float = 0.0,
                       moments: Optional[dict] = None,
                       compressive_mean_benefit: bool = False) -> float:
    """Narrow-band (Rayleigh) damage [-]; arguments as :func:`dirlik_damage`."""
    if moments is None:
        f, G = _check(f, G)
        m = spectral_moments(f, G, orders=(0, 2))
    else:
        m = moments
    if spectral_applicability({0: m[0], 2: m[2]}, mean) is not None:
        return 0.0
    k = -1.0 / material.fatigue_strength_exponent
    ESk = (2.0 * math.sqrt(2.0 * m[0])) ** k * math.exp(gammaln(1.0 + 0.5 * k))
    nu0 = math.sqrt(m[2] / m[0])
    return nu0 * duration_s * _prefactor(
        material, goodman_factor(mean, material, compressive_mean_benefit), k) * ESk


def spectral_cross_check(f, G, duration_s: float, material: Material, mean: float = 0.0,
                         moments: Optional[dict] = None,
                         compressive_mean_benefit: bool = False) -> dict:
    """Dirlik and narrow-band damage [-] with a note when they do not apply.

    Arguments as :func:`dirlik_damage`.

    Returns
    -------
    dict
        ``dirlik_damage`` (float, or None when Dirlik's parameters are undefined),
        ``narrow_band_damage`` (float; 0 for a constant stress) and ``spectral_note``
        (None, or ``'not applicable: <reason>'``).
    """
    if moments is None:
        f, G = _check(f, G)
        moments = spectral_moments(f, G)
    note = spectral_applicability(moments, mean)
    if note is None:
        note = dirlik_applicability(moments)
    dd = dirlik_damage(f, G, duration_s, material, mean, moments=moments,
                       compressive_mean_benefit=compressive_mean_benefit)
    nb = narrow_band_damage(f, G, duration_s, material, mean, moments=moments,
                            compressive_mean_benefit=compressive_mean_benefit)
    return {'dirlik_damage': None if math.isnan(dd) else dd, 'narrow_band_damage': nb,
            'spectral_note': None if note is None else f'not applicable: {note}'}
