"""Margins, damage-equivalent amplitude and verdicts of a cycle set (pure numpy).

Definitions (``docs/fatigue.md``, section "Margins and equivalent stress"), for an S-N curve
``N(S)`` (:class:`~fatigue_node.sn.SNCurve`, with its mean-stress rule and its extension below
the knee) and rainflow cycles ``(range_i, mean_i, count_i)``:

* corrected amplitude of a cycle: ``S_i = sigma_ar(range_i / 2, mean_i)`` (the curve's
  mean-stress rule);
* damage: ``D = sum_i count_i / N(S_i)`` (Miner);
* damage-equivalent amplitude ``S_eq``: the fully reversed amplitude that, applied ``n_ref``
  times, does the same damage on the same curve: ``n_ref / N(S_eq) = D``. The curve is
  inverted piecewise and exactly (``d* = D / n_ref`` the damage per reference cycle,
  ``k = -1/b``, ``sigma_e`` the knee amplitude, ``N_e`` the knee cycles):

  - on the Basquin branch (every ``d*`` for ``'none'``; ``d* >= 1 / N_e`` otherwise):
    ``S_eq = sigma'_f (d* / 2)^(1/k)``;
  - ``'haibach'``, ``d* < 1 / N_e``: ``S_eq = sigma_e (d* N_e)^(1 / (2k - 1))``;
  - ``'endurance_limit'``, ``0 < d* < 1 / N_e``: the curve jumps from 0 to ``1 / N_e`` at
    ``sigma_e``, so no amplitude gives exactly ``d*``; ``S_eq`` then continues the Basquin
    line (``sigma'_f (d* / 2)^(1/k)``, below ``sigma_e``: the amplitude whose Basquin damage is
    ``d*``), which keeps ``S_eq`` continuous and monotonic in ``D`` for rankings;
  - ``D = 0``: ``S_eq = 0``; ``D = inf`` (static failure): ``S_eq = inf``.

* largest corrected amplitude ``S_max = max_i S_i`` (0 without cycles);
* knee amplitude ``sigma_e = sigma'_f (2 N_e)^b`` (for ``'none'`` too: the amplitude at
  ``knee_cycles`` on the Basquin line, where the test data of a Basquin fit end);
* margin ``sigma_e / S_max`` (``inf`` without cycles, 0 for an infinite amplitude): above 1
  every cycle lies below the knee.

Verdicts (:func:`verdict`): a static failure; "every cycle below the endurance limit" (no
damage, ``'endurance_limit'`` and margin > 1); "extrapolated N decades below the knee"
(``'none'`` and margin > 1: ``N = log10(N(S_max) / N_e) = k log10(sigma_e / S_max)`` decades of
cycles of pure Basquin extrapolation); otherwise a finite life (with its interval when one is
given).

Everything here is in Pa; the summaries convert to MPa.
"""
from __future__ import annotations

import math
from typing import Optional, Sequence

import numpy as np

from msg_tools.errors import ParameterError

from .sn import SNCurve

__all__ = ['DEFAULT_N_REF', 'corrected_amplitudes', 'max_corrected_amplitude',
           'equivalent_amplitude_of_damage', 'margin_of', 'decades_below_knee',
           'sn_extrapolated', 'sn_extrapolation_flag', 'verdict', 'cycle_margins',
           'check_n_ref']

#: Default reference number of cycles of the damage-equivalent amplitude.
DEFAULT_N_REF = 1e6


def check_n_ref(n_ref, name: str = 'n_ref') -> float:
    """``n_ref`` as a float, or ParameterError (a finite number of cycles > 0)."""
    if isinstance(n_ref, bool) or not isinstance(n_ref, (int, float)) or \
            not math.isfinite(n_ref) or n_ref <= 0:
        raise ParameterError(name, 'a finite number of cycles > 0', n_ref)
    return float(n_ref)


def corrected_amplitudes(sn: SNCurve, cycles) -> np.ndarray:
    """Mean-corrected amplitudes ``sigma_ar(range / 2, mean)`` [Pa] of cycles ``(c, >=2)``."""
    c = np.asarray(cycles, dtype=float)
    if c.shape[0] == 0:
        return np.zeros(0)
    return sn.equivalent_amplitude(0.5 * c[:, 0], c[:, 1])


def max_corrected_amplitude(sn: SNCurve, cycles) -> float:
    """Largest mean-corrected amplitude ``S_max`` [Pa] of the cycles (0 without cycles)."""
    s = corrected_amplitudes(sn, cycles)
    return float(s.max()) if s.size else 0.0


def equivalent_amplitude_of_damage(sn: SNCurve, damage: float,
                                   n_ref: float = DEFAULT_N_REF) -> float:
    """Damage-equivalent amplitude ``S_eq`` [Pa]: ``n_ref / N(S_eq) = damage`` (module doc).

    Parameters
    ----------
    sn : SNCurve
    damage : float
        Miner damage ``D`` [-] (>= 0, may be inf).
    n_ref : float
        Reference number of cycles [cycles].
    """
    n_ref = check_n_ref(n_ref)
    D = float(damage)
    if not D >= 0.0:
        raise ParameterError('damage', 'a damage >= 0', damage)
    if D == 0.0:
        return 0.0
    if math.isinf(D):
        return math.inf
    m = sn.material
    k = sn.k
    d = D / n_ref                                   # damage per reference cycle
    if sn.extension == 'haibach' and d < 1.0 / sn.knee_cycles:
        return float(sn.knee_amplitude * (d * sn.knee_cycles) ** (1.0 / (2.0 * k - 1.0)))
    return float(m.fatigue_strength_coefficient * (0.5 * d) ** (1.0 / k))


def margin_of(knee_amplitude: float, max_amplitude: float) -> float:
    """Margin ``sigma_e / S_max`` [-] (inf when ``S_max`` is 0, 0 when it is inf)."""
    if max_amplitude <= 0.0:
        return math.inf
    if math.isinf(max_amplitude):
        return 0.0
    return float(knee_amplitude / max_amplitude)


def decades_below_knee(sn: SNCurve, max_amplitude: float) -> float:
    """Decades of cycles between the knee and the largest cycle on the Basquin line:
    ``log10(N(S_max) / N_e) = k log10(sigma_e / S_max)`` (inf for ``S_max = 0``).
    """
    if max_amplitude <= 0.0:
        return math.inf
    return float(sn.k * math.log10(sn.knee_amplitude / max_amplitude))


def sn_extrapolated(sn: SNCurve, max_amplitude: float) -> bool:
    """True when every cycle lies below the knee (margin > 1) on a curve that still damages
    there: Basquin's line extrapolated (``'none'``) or Haibach's fictitious slope.
    """
    return sn.extension != 'endurance_limit' and \
        margin_of(sn.knee_amplitude, max_amplitude) > 1.0


def sn_extrapolation_flag(sn: SNCurve, max_amplitude: float) -> dict:
    """Validity flag ``{value, threshold, ok, advice}``: do the cycles lie below the knee?

    ``value`` is the margin (knee amplitude / largest corrected amplitude ``max_amplitude``
    [Pa]), ``threshold`` 1: above it every cycle is below the knee, where the curve is
    extrapolated (``'none'``: Basquin's line beyond its test data) or a convention
    (``'haibach'``): not ok then. Under ``'endurance_limit'`` it is always ok (no damage below
    the limit).
    """
    m = margin_of(sn.knee_amplitude, max_amplitude)
    ok = not sn_extrapolated(sn, max_amplitude)
    if ok and m > 1.0:
        advice = 'every cycle below the endurance limit: no damage under this extension'
    elif ok:
        advice = 'the largest cycles lie on the fitted part of the S-N curve'
    elif sn.extension == 'none':
        n = decades_below_knee(sn, max_amplitude)
        advice = (f'the life is Basquin extrapolation {n:.1f} decades of cycles below the '
                  'knee: read it as no fatigue damage and quote the margin, or set '
                  'fatigue.sn_extension to endurance_limit or haibach')
    else:
        advice = ("every cycle lies on Haibach's fictitious slope below the knee: the life "
                  'depends on that convention; quote the margin beside it')
    return {'value': m, 'threshold': 1.0, 'ok': ok, 'advice': advice}


def _g(x: float) -> str:
    return f'{x:.3g}'


def verdict(sn: SNCurve, damage: float, max_amplitude: float, life_hours: float,
            life_hours_ci: Optional[Sequence[float]] = None, life_unit: str = 'h') -> str:
    """The result in words (module doc).

    Parameters
    ----------
    sn : SNCurve
    damage : float
        Miner damage [-].
    max_amplitude : float
        Largest mean-corrected amplitude [Pa].
    life_hours : float
        Life [h].
    life_hours_ci : (low, high), optional
        An interval of the life [h] (studies: 90 % over seeds), quoted with a finite life.
    life_unit : str
        Unit quoted with the life (``'h'``; ``'repetitions'`` when no duration is known).
    """
    knee = sn.knee_amplitude
    margin = margin_of(knee, max_amplitude)
    if math.isinf(damage):
        return 'static failure: a mean stress at or above the strength (life 0)'
    if sn.extension == 'endurance_limit' and margin > 1.0:
        return (f'every cycle below the endurance limit {_g(knee / 1e6)} MPa (no damage; '
                f'margin {_g(margin)})')
    if damage <= 0.0:
        return 'no damage (no cycles)'
    if life_hours_ci is not None and all(v is not None and math.isfinite(v)
                                         for v in life_hours_ci):
        life = (f'finite life {_g(life_hours)} {life_unit} (90 % interval '
                f'{_g(life_hours_ci[0])} to {_g(life_hours_ci[1])} {life_unit})')
    else:
        life = f'finite life {_g(life_hours)} {life_unit}'
    if sn.extension == 'none' and margin > 1.0:
        n = decades_below_knee(sn, max_amplitude)
        return (f'extrapolated {n:.1f} decades below the knee ({_g(knee / 1e6)} MPa at '
                f'{sn.knee_cycles:.3g} cycles; margin {_g(margin)}): {life} of pure Basquin '
                'extrapolation, read it as no fatigue damage')
    if sn.extension == 'haibach' and margin > 1.0:
        return (f'{life}, every cycle below the knee on Haibach\'s fictitious slope '
                f'(margin {_g(margin)})')
    return f'{life} (margin {_g(margin)})'


def cycle_margins(cycles, sn: SNCurve, n_ref: float = DEFAULT_N_REF,
                  duration_s: Optional[float] = None) -> dict:
    """Damage, ``S_eq``, ``S_max``, knee amplitude, margin and verdict of one cycle set.

    For a CLI (``damage``) or a test: the same formulas as the fatigue stage's summary.

    Parameters
    ----------
    cycles : array_like, shape (c, >=3)
        Rainflow cycles: range [Pa], mean [Pa], count (1 or 0.5).
    sn : SNCurve
        The S-N curve with its mean-stress rule and extension.
    n_ref : float
        Reference cycles of ``S_eq`` [cycles].
    duration_s : float, optional
        Duration of the history [s], for the life in hours of the verdict (None: the life
        is quoted in repetitions of the history).

    Returns
    -------
    dict
        ``damage`` [-], ``equivalent_amplitude`` [Pa], ``n_ref`` [cycles], ``max_amplitude``
        [Pa], ``knee_amplitude`` [Pa], ``margin`` [-], ``sn_extrapolated`` (bool),
        ``verdict`` (str).
    """
    n_ref = check_n_ref(n_ref)
    c = np.asarray(cycles, dtype=float)
    if c.size == 0:
        c = np.zeros((0, 3))
    if c.ndim != 2 or c.shape[1] < 3:
        raise ParameterError('cycles', 'a (c, >=3) array of range, mean, count',
                             f'shape {c.shape}')
    D = sn.damage(c)
    smax = max_corrected_amplitude(sn, c)
    knee = sn.knee_amplitude
    if duration_s is not None and duration_s > 0:
        life = math.inf if D <= 0 else (0.0 if math.isinf(D) else duration_s / 3600.0 / D)
        text = verdict(sn, D, smax, life)
    else:
        reps = math.inf if D <= 0 else (0.0 if math.isinf(D) else 1.0 / D)
        text = verdict(sn, D, smax, reps, life_unit='repetitions of the history')
    return {'damage': D, 'equivalent_amplitude': equivalent_amplitude_of_damage(sn, D, n_ref),
            'n_ref': n_ref, 'max_amplitude': smax, 'knee_amplitude': knee,
            'margin': margin_of(knee, smax), 'sn_extrapolated': sn_extrapolated(sn, smax),
            'verdict': text}
