"""Spectral fatigue: damage from a stress PSD (FLife), and the streaming Welch PSD.

The stress of each probe is a stationary Gaussian process around its static mean, with
one-sided PSD ``G(f)`` [Pa^2/Hz]: from a record (:class:`StreamingWelch`, the fatigue stage's
end-of-run cross-check) or in closed form from the road (:mod:`fatigue_node.spectral_stress`,
the spectral study). Spectral moments ``m_j = int f^j G(f) df``.

Welch (:class:`StreamingWelch`): Hann window, 50 % overlap, constant detrend, density scaling
(the defaults of ``scipy.signal.welch``), in streaming form (``scipy.signal.get_window`` and
``scipy.fft.rfft`` on the segments as they complete; the detrend applied after the FFT, at the
two bins it changes; equal to ``scipy.signal.welch`` on the whole record, to rounding, for any
block split).

Damage (:func:`spectral_damage`; one implementation per method, FLife 2.3's, Zorman, Slavic
& Boltezar 2023): the methods of :data:`SPECTRAL_METHODS`,

* ``'narrow_band'`` (Rayleigh amplitudes at the zero up-crossing rate ``nu_0``; Bendat 1964),
* ``'dirlik'`` (Dirlik 1985: exponential + two Rayleigh densities at the peak rate ``nu_p``),
* ``'tovo_benasciutti'`` (Tovo 2002, Benasciutti & Tovo 2005: ``D = [b + (1 - b)
  alpha_2^(k-1)] D_NB``, FLife's "method 2" weight ``b``),
* ``'zhao_baker'`` (Zhao & Baker 1992: Weibull + Rayleigh at ``nu_p``; FLife's "method 1",
  tuned for ``2 <= k <= 6``: an extrapolation for steeper curves such as AISI 1040's 14.3),

with the project's S-N curve (:class:`fatigue_node.sn.SNCurve`) and its mean-stress rule on
the static mean ``sigma_m``. In FLife's terms the curve is ``N = C s^-k`` in amplitude ``s``:
Basquin ``1/N = 2 (g s / sigma'_f)^k`` is ``C = (sigma'_f / g)^k / 2`` with ``g`` the
amplitude-free mean-stress factor (``sigma_ar = g s``: Goodman ``1 / (1 - sigma_m / S_u)``,
Gerber, Morrow, none; a compressive mean counts as 0 unless ``compressive_mean_benefit``,
exactly the time domain's :func:`fatigue_node.sn.equivalent_amplitude`).

* Pure Basquin (``sn_extension: none``) with an amplitude-free rule: FLife's closed form
  ``get_life(C, k)``.
* A knee (``endurance_limit``, ``haibach``: two slopes or a cut-off) or Smith-Watson-Topper
  (its factor depends on the amplitude): FLife cannot express the curve, so the damage is
  the integral of FLife's cycle-amplitude density (``get_PDF``) against the project's curve,
  ``D = nu T int p(s) / N(sigma_ar(s, sigma_m)) ds`` (``nu`` the method's cycle rate), on a
  grid split at the knee (:func:`_pdf_damage`). For Tovo-Benasciutti FLife's density and
  closed form disagree (its density weights the range-counting part without the factor
  ``alpha_2``, 1.5 % on a test PSD), so the closed form is the definition and the integral is
  its two parts, ``b D_NB + (1 - b) D_RC``, each a Rayleigh integral (narrow band at
  ``nu_0``; range counting: variance ``alpha_2^2 m0`` at ``nu_p``), which reduce to the closed
  form for a power law (tested).

FLife's classes read only the moments of the PSD; they are given them through
:class:`_Moments` (m0 ... m4 in FLife's angular-frequency convention, MPa), so a PSD's
moments are integrated once (vectorised over probes) and moments alone suffice.

Degenerate signals (defined values, never an exception): a stress whose spectral moments are
not all positive, or whose rms ``sqrt(m0)`` is at most :data:`NEGLIGIBLE_RMS_PA` or
:data:`NEGLIGIBLE_RMS_FRACTION` of its static mean, is constant for this purpose: every
estimate is 0. A PSD for which Dirlik's fitted parameters are undefined (``D1 <= 0``,
``Q <= 0``, ``R = 1``, a division by zero or a non-finite value; e.g. all power in one bin,
as for a step or a single event) gives ``nan`` from the Dirlik damage;
:func:`spectral_cross_check` turns both cases into a ``spectral_note`` ("not applicable: ...")
with ``dirlik_damage`` None.

References: Dirlik, T. (1985), Application of computers in fatigue analysis, PhD thesis,
University of Warwick; Benasciutti, D. & Tovo, R. (2005), Int. J. Fatigue 27(8); Zhao, W. &
Baker, M. J. (1992), Int. J. Fatigue 14(2); Zorman, A., Slavic, J. & Boltezar, M. (2023),
Mech. Syst. Signal Process. 190, 110149 (FLife); Welch, P. D. (1967), IEEE Trans. Audio
Electroacoust. 15(2).
"""
from __future__ import annotations

import functools
import math
from typing import Dict, Optional, Sequence

import numpy as np
import scipy.fft
from numpy.lib.stride_tricks import sliding_window_view

from msg_tools.errors import ParameterError, StateError

from .materials import Material
from .sn import SNCurve

__all__ = ['StreamingWelch', 'spectral_moments', 'dirlik_damage', 'narrow_band_damage',
           'dirlik_pdf', 'goodman_factor', 'spectral_applicability', 'dirlik_applicability',
           'spectral_cross_check', 'NEGLIGIBLE_RMS_PA', 'NEGLIGIBLE_RMS_FRACTION',
           'SPECTRAL_METHODS', 'spectral_damage', 'spectral_damages', 'expected_max_amplitude',
           'cycle_rate', 'spectral_damage_vector', 'spectral_damage_vectors',
           'closed_form_applies']

#: A stress of rms at most this [Pa] is constant for the spectral cross-check.
NEGLIGIBLE_RMS_PA = 1e-3
#: ... or of rms at most this fraction of its static mean (round-off around a constant).
NEGLIGIBLE_RMS_FRACTION = 1e-9
#: Spectral damage methods (:func:`spectral_damage`).
SPECTRAL_METHODS = ('dirlik', 'tovo_benasciutti', 'zhao_baker', 'narrow_band')

_STATE_KIND = 'fatigue_node.spectral.StreamingWelch'
#: Points per piece of the amplitude grid of the density integrals (Simpson's rule).
_PDF_POINTS = 1025
#: Stresses are handed to FLife in MPa (its convention; keeps C = sigma'_f^k in range).
_MPA = 1e-6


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
        # The periodic Hann window (scipy.signal.get_window('hann', n), to 1 ulp), from
        # numpy: importing scipy.signal costs about 1 s of every command's start-up.
        self._win = np.hanning(n + 1)[:-1]
        self._scale = 1.0 / (self.fs * np.sum(self._win ** 2))
        # Density scale per frequency, doubled in the one-sided band (all but 0 and Nyquist).
        self._weight = np.full(n // 2 + 1, 2.0 * self._scale)
        self._weight[0] = self._scale
        if n % 2 == 0:
            self._weight[-1] = self._scale
        # The constant detrend done after the FFT: the periodic Hann window's DFT W is
        # non-zero only at bins 0 and 1 (n / 2 and -n / 4), so X(x - mean) = X(x) - mean W
        # there and X(x) elsewhere (equal to detrending first, to rounding).
        self._win_dft = scipy.fft.rfft(self._win)[:2]
        self.segments = 0
        self.n = 0
        self._psd_sum = np.zeros((n // 2 + 1, self.P))
        self._sum = np.zeros(self.P)       # for the static mean
        # Samples not consumed by a computed segment yet, channel by channel (contiguous in
        # time, so segments are contiguous): _store[:, :_rows]. Its first column is the start
        # of the next segment to compute.
        self._store = np.empty((self.P, n + self.BATCH_SEGMENTS * self.step))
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
        if self._rows + m > self._store.shape[1]:
            self._flush()
            if self._rows + m > self._store.shape[1]:
                store = np.empty((self.P, self._rows + m + self.BATCH_SEGMENTS * self.step))
                store[:, :self._rows] = self._store[:, :self._rows]
                self._store = store
        self._store[:, self._rows:self._rows + m] = x.T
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
            # (P, total, n) view of the overlapping segments, no copy; windowed into a new
            # array; the constant detrend at bins 0 and 1 after the FFT (see __init__).
            view = sliding_window_view(self._store[:, :(total - 1) * step + n], n,
                                       axis=1)[:, ::step]
            mean = view.mean(axis=-1)
            spec = scipy.fft.rfft(view * self._win, axis=-1, overwrite_x=True)
            spec[..., :2] -= mean[..., None] * self._win_dft
            # |X|^2 summed over each call's segments, from the interleaved (re, im) pairs,
            # times the density scale (twice that inside the one-sided band).
            pairs = spec.view(np.float64)
            a = 0
            for count in self._groups:
                if count:
                    part = pairs[:, a:a + count]
                    sq = np.einsum('ptk,ptk->pk', part, part)
                    self._psd_sum += ((sq[:, 0::2] + sq[:, 1::2]) * self._weight).T
                    a += count
            left = self._rows - total * step
            self._store[:, :left] = self._store[:, total * step:self._rows].copy()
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
                'buf': self._store[:, :self._rows].T.tolist(),
                'psd_sum': self._psd_sum.tolist(),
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
        self._store = np.empty((self.P, max(buf.shape[0], self.nperseg)
                                + self.BATCH_SEGMENTS * self.step))
        self._store[:, :buf.shape[0]] = buf.T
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


class _Moments:
    """What FLife's estimators read of a ``SpectralData``, from the moments alone.

    ``moments`` ``[m0, ..., m4]`` in FLife's convention ``int (2 pi f)^i G df`` and in
    ``scale``-d units (MPa), the rates ``nu`` (zero up-crossings) and ``m_p`` (peaks) [Hz],
    the bandwidth parameters ``alpha1``, ``alpha2`` and (when ``m_{0.75}``, ``m_{1.5}`` are
    known) ``alpha075``.
    """

    def __init__(self, m: dict, scale: float = _MPA):
        s2 = scale * scale
        w = 2.0 * math.pi
        mm = {j: float(v) * s2 * w ** j for j, v in m.items()}
        nan = math.nan
        get = mm.get
        m0, m1, m2, m4 = (get(j, nan) for j in (0, 1, 2, 4))
        self.moments = np.array([m0, m1, m2, get(3, nan), m4])
        self.nu = _ratio_root(m2, m0) / w
        self.m_p = _ratio_root(m4, m2) / w
        self.alpha1 = _ratio_root(m1 * m1, m0 * m2)
        self.alpha2 = _ratio_root(m2 * m2, m0 * m4)
        self.alpha075 = (_ratio_root(mm[0.75] ** 2, m0 * mm[1.5])
                         if 0.75 in mm and 1.5 in mm else nan)


def _ratio_root(a: float, b: float) -> float:
    """``sqrt(a / b)`` (nan when undefined: b <= 0, a < 0, not finite)."""
    try:
        return math.sqrt(a / b)
    except (ZeroDivisionError, ValueError):
        return math.nan


_ESTIMATORS: Dict[str, type] = {}


def _estimator(method: str, sd: _Moments):
    """The FLife estimator of ``method`` on ``sd`` (FLife imported on first use: it takes
    seconds to import, and only the spectral paths need it).
    """
    if not _ESTIMATORS:
        from FLife.freq_domain.dirlik import Dirlik
        from FLife.freq_domain.narrowband import Narrowband
        from FLife.freq_domain.tovo_benasciutti import TovoBenasciutti
        from FLife.freq_domain.zhao_baker import ZhaoBaker
        _ESTIMATORS.update({'dirlik': Dirlik, 'tovo_benasciutti': TovoBenasciutti,
                            'zhao_baker': ZhaoBaker, 'narrow_band': Narrowband})
    return _ESTIMATORS[method](sd)


def _check_method(method: str) -> None:
    if method not in SPECTRAL_METHODS:
        raise ParameterError('spectral_method', 'one of ' + ', '.join(SPECTRAL_METHODS),
                             method)


def cycle_rate(method: str, m: dict) -> float:
    """Cycles per second [Hz] a method counts: ``nu_0 = sqrt(m2/m0)`` (narrow band,
    Tovo-Benasciutti) or ``nu_p = sqrt(m4/m2)`` (Dirlik, Zhao-Baker); ``m`` in f-moments.
    """
    _check_method(method)
    if method in ('narrow_band', 'tovo_benasciutti'):
        return math.sqrt(m[2] / m[0])
    return math.sqrt(m[4] / m[2])


def _amplitude_free_factor(sn: SNCurve, mean: float) -> Optional[float]:
    """``g`` with ``sigma_ar = g s`` for every amplitude (None for SWT, amplitude-dependent)."""
    if sn.mean_stress == 'swt':
        return None
    if sn.mean_stress == 'goodman':
        return goodman_factor(mean, sn.material, sn.compressive_mean_benefit)
    return float(sn.equivalent_amplitude(1.0, mean))


def _integrate(s: np.ndarray, y: np.ndarray) -> float:
    from scipy.integrate import simpson
    return float(simpson(y, x=s))


def _pdf_damage_rate(method: str, sd: _Moments, est, sn: SNCurve, mean: float) -> float:
    """Damage per second of FLife's amplitude density against the project's S-N curve:
    ``nu int p(s) / N(sigma_ar(s, sigma_m)) ds`` (amplitudes ``s`` in MPa here), on a grid
    split at the amplitude whose corrected value is the knee.
    """
    sigma = math.sqrt(sd.moments[0])                      # MPa
    k = sn.k
    # the integrand's support: far beyond the largest density scale times the slope's pull
    if method == 'dirlik':
        c = est.coeff
        scale = max(abs(c[7]), abs(c[4]), 1.0)
    elif method == 'zhao_baker':
        a, b, _ = est._calculate_coefficients(method='method 1')
        scale = max(a ** (-1.0 / b), 1.0)
    else:
        scale = 1.0
    s_max = sigma * scale * (k + 12.0 * math.sqrt(k + 1.0) + 40.0)

    def life_inv(s_mpa):
        sar = sn.equivalent_amplitude(s_mpa / _MPA, np.full_like(s_mpa, mean))
        return sn.inverse_life(sar)

    # knee: the amplitude whose corrected value is the knee amplitude (bisection-free for
    # amplitude-free rules; SWT: solve sqrt((m + s) s) = se for s)
    se = sn.knee_amplitude
    g = _amplitude_free_factor(sn, mean)
    if g is None:
        m = max(mean, 0.0) if not sn.compressive_mean_benefit else mean
        s_knee = 0.5 * (-m + math.sqrt(m * m + 4.0 * se * se))
    else:
        s_knee = se / g if g > 0 and math.isfinite(g) else math.inf
    s_knee *= _MPA
    pieces = [0.0, s_max] if not (0.0 < s_knee < s_max) else [0.0, s_knee, s_max]

    def integral(pdf) -> float:
        total = 0.0
        for lo, hi in zip(pieces[:-1], pieces[1:]):
            s = np.linspace(lo, hi, _PDF_POINTS)
            with np.errstate(over='ignore', invalid='ignore', under='ignore'):
                y = pdf(s) * life_inv(s)
            y = np.nan_to_num(y, nan=0.0)
            total += _integrate(s, y)
        return total

    if method == 'tovo_benasciutti':
        b = float(est._calculate_coefficient(method='method 2'))
        a2 = sd.alpha2
        m0 = sd.moments[0]

        def rayleigh(var):
            return lambda s: s / var * np.exp(-s * s / (2.0 * var))
        d_nb = sd.nu * integral(rayleigh(m0))
        d_rc = sd.m_p * integral(rayleigh(a2 * a2 * m0))
        return b * d_nb + (1.0 - b) * d_rc
    rate = sd.nu if method == 'narrow_band' else sd.m_p
    return rate * integral(est.get_PDF)


def _damage_rate(method: str, m: dict, sn: SNCurve, mean: float) -> float:
    """Damage per second [1/s] of one method (moments ``m`` in Pa^2 Hz^j, f-moments)."""
    sd = _Moments(m)
    est = _estimator(method, sd)
    g = _amplitude_free_factor(sn, mean)
    if sn.extension == 'none' and g is not None:
        if math.isinf(g):
            return math.inf
        k = sn.k
        C = 0.5 * (sn.material.fatigue_strength_coefficient * _MPA / g) ** k
        kwargs = {'method': 'method 2'} if method == 'tovo_benasciutti' else \
            {'method': 'method 1'} if method == 'zhao_baker' else {}
        with np.errstate(divide='ignore', over='ignore'):
            life = float(est.get_life(C, k, **kwargs))
        return 0.0 if math.isinf(life) else 1.0 / life
    if g is not None and math.isinf(g):
        return math.inf
    return _pdf_damage_rate(method, sd, est, sn, mean)


def closed_form_applies(sn: SNCurve) -> bool:
    """True when :func:`spectral_damage_vector` evaluates ``sn`` in closed form: a pure
    Basquin curve (``sn_extension: none``) with an amplitude-free mean-stress rule (not SWT).
    """
    return sn.extension == 'none' and sn.mean_stress != 'swt'


def spectral_damage_vector(M: Dict[int, np.ndarray], duration_s: float, sn: SNCurve, mean,
                           method: str = 'dirlik') -> np.ndarray:
    """:func:`spectral_damage` of many PSDs at once, from their moments (closed forms only).

    The same formulas as FLife 2.3's ``get_life`` (``Narrowband.damage_intesity_NB``,
    ``Dirlik``, ``TovoBenasciutti`` method 2, ``ZhaoBaker`` method 1) written on arrays of
    moments, with the same units (MPa, FLife's angular moments) and the same checks as
    :func:`spectral_damage` (0 for a constant stress, ``nan`` for undefined Dirlik
    parameters, ``inf`` for a static failure); FLife remains the definition: the test suite
    checks the two agree to 1e-10 per PSD.

    Parameters
    ----------
    M : dict
        ``{0: m0, 1: m1, 2: m2, 4: m4}``, arrays (P,) [Pa^2 Hz^j] (:func:`spectral_moments`).
    duration_s : float
        Duration [s].
    sn : SNCurve
        A curve with :func:`closed_form_applies` (else ParameterError).
    mean : array_like (P,)
        Static mean stress [Pa] of each PSD.
    method : str
        One of :data:`SPECTRAL_METHODS`.

    Returns
    -------
    ndarray (P,)
        Damage [-] of ``duration_s`` seconds.
    """
    return spectral_damage_vectors(M, duration_s, sn, mean, (method,))[method]


def spectral_damage_vectors(M: Dict[int, np.ndarray], duration_s: float, sn: SNCurve, mean,
                            methods: Sequence[str] = SPECTRAL_METHODS) -> Dict[str, np.ndarray]:
    """:func:`spectral_damage_vector` of several methods, ``{method: (P,)}``, sharing the
    moments' conversion and the mean-stress factor.
    """
    from scipy.special import gamma
    for method in methods:
        _check_method(method)
    if not closed_form_applies(sn):
        raise ParameterError('fatigue.sn_extension', 'none with a mean-stress rule other than '
                             'swt for the vectorised closed form',
                             f'{sn.extension}, {sn.mean_stress}')
    w = 2.0 * math.pi
    s2 = _MPA * _MPA
    out = {}
    with np.errstate(divide='ignore', invalid='ignore', over='ignore', under='ignore'):
        f0, f1, f2 = (np.asarray(M[j], dtype=float) for j in (0, 1, 2))
        f4 = np.asarray(M[4], dtype=float) if 4 in M else None
        if f4 is None and any(m != 'narrow_band' for m in methods):
            raise ParameterError('moments', 'm0, m1, m2 and m4', sorted(M))
        mean = np.broadcast_to(np.asarray(mean, dtype=float), f0.shape)
        # spectral_applicability (Pa, Hz moments; the narrow band reads m0 and m2 only)
        loud = np.sqrt(np.where(f0 > 0, f0, 0.0)) > np.maximum(
            NEGLIGIBLE_RMS_PA, NEGLIGIBLE_RMS_FRACTION * np.abs(mean))
        varying02 = np.isfinite(f0) & np.isfinite(f2) & (f0 > 0) & (f2 > 0) & loud
        # FLife's spectral data (_Moments): MPa, angular moments
        m0, m1, m2 = f0 * s2, f1 * s2 * w, f2 * s2 * w ** 2
        nu = np.sqrt(m2 / m0) / w
        if f4 is not None:
            varying = varying02 & np.isfinite(f4) & (f4 > 0)
            m4 = f4 * s2 * w ** 4
            m_p = np.sqrt(m4 / m2) / w
            alpha1 = np.sqrt(m1 * m1 / (m0 * m2))
            alpha2 = np.sqrt(m2 * m2 / (m0 * m4))
        # the amplitude-free mean-stress factor g (sigma_ar = g s)
        if sn.mean_stress == 'goodman':
            sm = mean if sn.compressive_mean_benefit else np.maximum(mean, 0.0)
            Su = sn.material.ultimate_strength
            g = np.where(sm >= Su, np.inf, 1.0 / (1.0 - sm / Su))
        else:
            g = np.asarray(sn.equivalent_amplitude(np.ones_like(f0), mean), dtype=float)
        failed = np.isinf(g)
        k = sn.k
        C = 0.5 * (sn.material.fatigue_strength_coefficient * _MPA / g) ** k
        d_nb = nu * np.sqrt(2 * m0) ** k * gamma(1.0 + k / 2.0) / C
        for method in methods:
            ok = True
            if method == 'narrow_band':
                d = d_nb
            elif method == 'tovo_benasciutti':
                b = (alpha1 - alpha2) * (1.112 * (1 + alpha1 * alpha2 - (alpha1 + alpha2)) *
                                         np.exp(2.11 * alpha2) + (alpha1 - alpha2)) / \
                    ((alpha2 - 1) ** 2)
                d = d_nb * (b + (1.0 - b) * alpha2 ** (k - 1.0))
            elif method == 'zhao_baker':
                a = 8.0 - 7.0 * alpha2
                b = np.where(alpha2 < 0.9, 1.1, 1.1 + 9.0 * (alpha2 - 0.9))
                wz = (1.0 - alpha2) / (1.0 - np.sqrt(2.0 / np.pi) * gamma(1.0 + 1.0 / b) *
                                       a ** (-1.0 / b))
                d = (m_p / C) * m0 ** (0.5 * k) * (
                    wz * a ** (-k / b) * gamma(1.0 + k / b) +
                    (1.0 - wz) * 2 ** (0.5 * k) * gamma(1.0 + 0.5 * k))
            else:
                c1 = (m1 / m0) * np.sqrt(m2 / m4)
                c2 = np.sqrt(1. / (m0 * m4)) * m2
                G1 = 2. * (c1 - c2 ** 2) / (1. + c2 ** 2)
                R = (c2 - c1 - G1 ** 2) / (1 - c2 - G1 + G1 ** 2)
                G2 = (1. - c2 - G1 + G1 ** 2) / (1. - R)
                G3 = 1. - G1 - G2
                Q = 1.25 * (c2 - G3 - G2 * R) / G1
                d = 1 / C * (m_p * np.sqrt(m0) ** k *
                             (G1 * (Q ** k) * gamma(1.0 + k) + (np.sqrt(2.0) ** k) *
                              gamma(1. + k / 2.) * (G2 * abs(R) ** k + G3)))
                # dirlik_applicability (its parameters are unit-free)
                ok = np.isfinite(G1) & np.isfinite(G2) & np.isfinite(G3) & np.isfinite(Q) & \
                    np.isfinite(R) & (G1 > 0.0) & (Q > 0.0)
            # FLife's life 1/d; spectral_damage's rate 1/life (0 for an infinite life)
            life = 1.0 / d
            rate = np.where(np.isinf(life), 0.0, 1.0 / life)
            rate = np.where(failed, np.inf, rate)
            rate = np.where(ok, rate, np.nan)           # Dirlik undefined: nan, as one by one
            out[method] = np.where(varying02 if method == 'narrow_band' else varying,
                                   rate * float(duration_s), 0.0)
    return out


def _moments_of(f, G, moments):
    if moments is not None:
        return moments
    f, G = _check(f, G)
    return spectral_moments(f, G)


def spectral_damage(f, G, duration_s: float, sn: SNCurve, mean: float = 0.0,
                    method: str = 'dirlik', moments: Optional[dict] = None) -> float:
    """Damage [-] of ``duration_s`` seconds of a Gaussian stress with one-sided PSD ``G(f)``.

    Parameters
    ----------
    f : array_like, shape (n,)
        Frequencies [Hz] (not read when ``moments`` is given).
    G : array_like, shape (n,)
        One-sided stress PSD [Pa^2/Hz].
    duration_s : float
        Duration [s].
    sn : SNCurve
        The project's S-N curve, mean-stress rule and knee option.
    mean : float
        Static mean stress [Pa].
    method : str
        One of :data:`SPECTRAL_METHODS`.
    moments : dict, optional
        ``{0: m0, 1: m1, 2: m2, 4: m4}`` [Pa^2 Hz^j] of ``G`` already computed
        (:func:`spectral_moments`).

    Returns
    -------
    float
        The damage; 0 for a constant stress (:func:`spectral_applicability`), ``inf`` for a
        static failure (mean at or above the strength), ``nan`` for Dirlik when its
        parameters are undefined (:func:`dirlik_applicability`).
    """
    _check_method(method)
    m = _moments_of(f, G, moments)
    if spectral_applicability(m if method != 'narrow_band' else {0: m[0], 2: m[2]},
                              mean) is not None:
        return 0.0
    if method == 'dirlik' and dirlik_applicability(m) is not None:
        return math.nan
    rate = _damage_rate(method, m, sn, float(mean))
    return rate * float(duration_s)


def spectral_damages(f, G, duration_s: float, sn: SNCurve, mean: float = 0.0,
                     methods: Sequence[str] = SPECTRAL_METHODS,
                     moments: Optional[dict] = None) -> Dict[str, float]:
    """:func:`spectral_damage` of several methods: ``{method: damage}``."""
    m = _moments_of(f, G, moments)
    return {meth: spectral_damage(None, None, duration_s, sn, mean, meth, moments=m)
            for meth in methods}


def expected_max_amplitude(m: dict, duration_s: float) -> float:
    """Expected largest peak [Pa] of a zero-mean Gaussian stress over ``duration_s``
    (Davenport 1964): ``sigma (sqrt(2 ln(nu_0 T)) + 0.5772 / sqrt(2 ln(nu_0 T)))``, with
    ``nu_0 T`` taken as at least ``e`` (one crossing).
    """
    m0, m2 = float(m[0]), float(m[2])
    if not (m0 > 0 and m2 > 0):
        return 0.0
    x = math.sqrt(2.0 * math.log(max(math.sqrt(m2 / m0) * float(duration_s), math.e)))
    return math.sqrt(m0) * (x + 0.5772156649 / x)


def dirlik_pdf(S, m: dict) -> np.ndarray:
    """Dirlik's probability density of stress *ranges* ``S`` [Pa] for moments ``m`` (FLife's
    amplitude density ``p_s(S / 2) / 2``).
    """
    sd = _Moments(m, scale=1.0)
    S = np.asarray(S, dtype=float)
    return _estimator('dirlik', sd).get_PDF(0.5 * S) * 0.5


def _check(f, G):
    f = np.asarray(f, dtype=float)
    G = np.asarray(G, dtype=float)
    if f.shape != G.shape or f.ndim != 1 or f.size < 3:
        raise ParameterError('psd', 'frequencies and PSD of the same 1-D shape (>= 3 points)',
                             f'{f.shape} and {G.shape}')
    return f, G


@functools.lru_cache(maxsize=32)
def _goodman_curve(material: Material, compressive_mean_benefit: bool) -> SNCurve:
    return SNCurve(material, 'goodman', 'none', compressive_mean_benefit=compressive_mean_benefit)


def dirlik_damage(f, G, duration_s: float, material: Material, mean: float = 0.0,
                  moments: Optional[dict] = None,
                  compressive_mean_benefit: bool = False) -> float:
    """Dirlik damage [-] with Basquin and Goodman on ``mean`` (the cross-check's curve):
    :func:`spectral_damage` with ``SNCurve(material, 'goodman', 'none')``.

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
        ``{0: m0, 1: m1, 2: m2, 4: m4}`` of ``G`` already computed; ``f`` and ``G`` are then
        not read.

    Returns
    -------
    float
        The damage; 0 for a constant stress, ``nan`` when Dirlik's parameters are undefined.
    """
    return spectral_damage(f, G, duration_s, _goodman_curve(material, compressive_mean_benefit),
                           mean, 'dirlik', moments)


def narrow_band_damage(f, G, duration_s: float, material: Material, mean: float = 0.0,
                       moments: Optional[dict] = None,
                       compressive_mean_benefit: bool = False) -> float:
    """Narrow-band (Rayleigh) damage [-]; arguments as :func:`dirlik_damage`."""
    return spectral_damage(f, G, duration_s, _goodman_curve(material, compressive_mean_benefit),
                           mean, 'narrow_band', moments)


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
