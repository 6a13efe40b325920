"""Stress-life (S-N) curve with mean-stress corrections and Miner damage per cycle (pure numpy).

Basquin (thesis eq. 5.4): ``sigma_a = sigma'_f (2 N)^b``, so a fully reversed cycle of amplitude
``sigma_ar`` fails after ``N = 0.5 (sigma_ar / sigma'_f)^(1/b)`` cycles and each such cycle does
Miner damage ``1 / N = 2 (sigma_ar / sigma'_f)^k`` with ``k = -1/b``.

Extensions below the knee ``N_e`` (``knee_cycles``), where ``sigma_e = sigma'_f (2 N_e)^b``:

* ``'none'``: Basquin for every amplitude (the thesis);
* ``'endurance_limit'``: no damage for ``sigma_ar < sigma_e``;
* ``'haibach'``: ``N = N_e (sigma_ar / sigma_e)^-(2k - 1)`` for ``sigma_ar < sigma_e``
  (Haibach's fictitious slope ``2k - 1``, continuous at the knee).

Mean-stress corrections give the equivalent fully reversed amplitude ``sigma_ar`` of a cycle of
amplitude ``sigma_a = range / 2`` and mean ``sigma_m``:

=========  ==============================================================  ====================
method     sigma_ar                                                        infinite (failure) if
=========  ==============================================================  ====================
goodman    ``sigma_a / (1 - sigma_m / S_u)`` (thesis eq. 5.5, default)      ``sigma_m >= S_u``
gerber     ``sigma_a / (1 - (sigma_m / S_u)^2)``                             ``sigma_m >= S_u``
morrow     ``sigma_a / (1 - sigma_m / sigma'_f)``                           ``sigma_m >= sigma'_f``
swt        ``sqrt(sigma_max sigma_a)``, ``sigma_max = sigma_m + sigma_a``;   never; 0 (no damage)
           (Smith-Watson-Topper)                                           if ``sigma_max <= 0``
none       ``sigma_a``                                                     never
=========  ==============================================================  ====================

Behaviour at the limits (documented in ``docs/fatigue.md`` and tested):

* ``sigma_m >= S_u`` (Goodman, Gerber) or ``sigma_m >= sigma'_f`` (Morrow): the mean alone
  exceeds the strength, ``sigma_ar = inf``: the cycle's damage is ``inf`` (static failure, life
  0), whatever its amplitude. Callers flag it; nothing is clipped silently.
* Compressive means ``sigma_m < 0``: by default (``compressive_mean_benefit=False``) they are
  treated as ``sigma_m = 0``, i.e. no credit is taken for compression (the conservative
  practice, e.g. Dowling, *Mechanical Behavior of Materials*, sec. 9.7; the Goodman line is not
  validated in compression). With ``compressive_mean_benefit=True`` the formulas are applied as
  written for Goodman, Morrow and SWT (lower ``sigma_ar``). Gerber's parabola is symmetric and
  would *penalise* compression, so Gerber always uses ``sigma_m = 0`` for compressive means.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from msg_tools.errors import ParameterError

from .materials import Material

__all__ = ['SNCurve', 'MEAN_STRESS_METHODS', 'SN_EXTENSIONS', 'equivalent_amplitude']

MEAN_STRESS_METHODS = ('goodman', 'gerber', 'morrow', 'swt', 'none')
SN_EXTENSIONS = ('none', 'endurance_limit', 'haibach')


def equivalent_amplitude(sigma_a, sigma_m, material: Material, method: str = 'goodman',
                         compressive_mean_benefit: bool = False) -> np.ndarray:
    """Equivalent fully reversed amplitude ``sigma_ar`` [Pa] (see the module table).

    Parameters
    ----------
    sigma_a, sigma_m : array_like
        Amplitude (>= 0) and mean [Pa] of the cycles (broadcast together).
    material : Material
    method : {'goodman', 'gerber', 'morrow', 'swt', 'none'}
    compressive_mean_benefit : bool
        Apply the formula to compressive means (else they count as 0).
    """
    if method not in MEAN_STRESS_METHODS:
        raise ParameterError('mean_stress', 'one of ' + ', '.join(MEAN_STRESS_METHODS), method)
    Sa = np.asarray(sigma_a, dtype=float)
    Sm = np.asarray(sigma_m, dtype=float)
    if Sa.shape != Sm.shape:
        Sa, Sm = np.broadcast_arrays(Sa, Sm)
    if method == 'none':
        return Sa.copy()
    if not compressive_mean_benefit or method == 'gerber':
        Sm = np.maximum(Sm, 0.0)
    Su = material.ultimate_strength
    sf = material.fatigue_strength_coefficient
    with np.errstate(divide='ignore', invalid='ignore'):
        if method == 'goodman':
            denom = 1.0 - Sm / Su
            limit = Sm >= Su
        elif method == 'gerber':
            denom = 1.0 - (Sm / Su) ** 2
            limit = Sm >= Su
        elif method == 'morrow':
            denom = 1.0 - Sm / sf
            limit = Sm >= sf
        else:   # swt
            smax = Sm + Sa
            return np.where(smax > 0.0, np.sqrt(np.maximum(smax, 0.0) * Sa), 0.0)
        if not limit.any():
            return Sa / denom           # what the general expression gives without a limit
        return np.where(limit, np.inf, Sa / np.where(limit, 1.0, denom))


@dataclass(frozen=True)
class SNCurve:
    """Basquin S-N curve of a material with a mean-stress correction and a knee option.

    Parameters
    ----------
    material : Material
    mean_stress : {'goodman', 'gerber', 'morrow', 'swt', 'none'}
    extension : {'none', 'endurance_limit', 'haibach'}
    knee_cycles : float
        ``N_e`` [cycles] where the extension starts (> 0.5).
    compressive_mean_benefit : bool
    """

    material: Material
    mean_stress: str = 'goodman'
    extension: str = 'none'
    knee_cycles: float = 1e7
    compressive_mean_benefit: bool = False

    def __post_init__(self):
        if self.mean_stress not in MEAN_STRESS_METHODS:
            raise ParameterError('mean_stress', 'one of ' + ', '.join(MEAN_STRESS_METHODS),
                                 self.mean_stress)
        if self.extension not in SN_EXTENSIONS:
            raise ParameterError('sn_extension', 'one of ' + ', '.join(SN_EXTENSIONS),
                                 self.extension)
        if not (np.isfinite(self.knee_cycles) and self.knee_cycles > 0.5):
            raise ParameterError('knee_cycles', 'a number of cycles > 0.5', self.knee_cycles)

    @property
    def k(self) -> float:
        """Inverse Basquin slope ``k = -1/b`` [-]."""
        return -1.0 / self.material.fatigue_strength_exponent

    @property
    def knee_amplitude(self) -> float:
        """``sigma_e = sigma'_f (2 N_e)^b`` [Pa]."""
        m = self.material
        return m.fatigue_strength_coefficient * (2.0 * self.knee_cycles) ** \
            m.fatigue_strength_exponent

    def equivalent_amplitude(self, sigma_a, sigma_m) -> np.ndarray:
        """``sigma_ar`` [Pa] of cycles of amplitude ``sigma_a`` and mean ``sigma_m`` [Pa]."""
        return equivalent_amplitude(sigma_a, sigma_m, self.material, self.mean_stress,
                                    self.compressive_mean_benefit)

    def inverse_life(self, sigma_ar) -> np.ndarray:
        """Damage of one cycle, ``1 / N(sigma_ar)`` [-] (``inf`` for ``sigma_ar = inf``)."""
        s = np.asarray(sigma_ar, dtype=float)
        sf = self.material.fatigue_strength_coefficient
        k = self.k
        with np.errstate(over='ignore'):
            d = 2.0 * (s / sf) ** k
            if self.extension != 'none':
                se = self.knee_amplitude
                below = s < se
                if self.extension == 'endurance_limit':
                    d = np.where(below, 0.0, d)
                else:
                    d = np.where(below, (s / se) ** (2.0 * k - 1.0) / self.knee_cycles, d)
        return d

    def cycles_to_failure(self, sigma_ar) -> np.ndarray:
        """``N(sigma_ar)`` [cycles] (``inf`` below an endurance limit or for zero amplitude)."""
        with np.errstate(divide='ignore'):
            return 1.0 / self.inverse_life(sigma_ar)

    def cycle_damage(self, cycles: np.ndarray, sar: Optional[np.ndarray] = None) -> np.ndarray:
        """Miner damage of each cycle of a rainflow cycle array (range, mean, count, ...).

        Parameters
        ----------
        cycles : ndarray, shape (c, >=3)
            Columns range [Pa], mean [Pa], count (1 or 0.5).
        sar : ndarray, shape (c,), optional
            The cycles' :meth:`equivalent_amplitude` [Pa] when the caller already has them
            (the same floats are then not computed twice).

        Returns
        -------
        ndarray, shape (c,)
            ``count / N(sigma_ar(range / 2, mean))``: one vectorised power for all cycles.
        """
        cycles = np.asarray(cycles, dtype=float)
        if cycles.shape[0] == 0:
            return np.zeros(0)
        if sar is None:
            sar = self.equivalent_amplitude(0.5 * cycles[:, 0], cycles[:, 1])
        return cycles[:, 2] * self.inverse_life(sar)

    def damage(self, cycles: np.ndarray) -> float:
        """Total Miner damage ``sum n_i / N_i`` of a cycle array (thesis eq. 5.2)."""
        return float(np.sum(self.cycle_damage(cycles)))
