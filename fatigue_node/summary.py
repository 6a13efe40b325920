"""End-of-run results of the fatigue stage: damage and lives, margins, rainflow matrices, the
spectral (Dirlik) cross-check and the quasi-static check (pure numpy; no rclpy).

:class:`fatigue_node.pipeline.FatigueStage` does the streaming work (stress, rainflow, Miner)
and keeps its state; the functions here read that state through the stage's public attributes
(``params``, ``sn``, ``material``, ``miner``, ``welch``, ``continuity``, ``gap_events``,
``first_t``, ``last_t``, ``last_provisional``, ``probe_names``, ``stress_model``,
``duration_s``, ``samples``, ``finished``, ``current_damage()``, ``life_hours()``) and never
change it, so a summary may be taken at any moment of a run (``docs/fatigue.md``).
"""
from __future__ import annotations

import math

import numpy as np

from . import margins
from .miner import life_from_damage
from .spectral import spectral_cross_check, spectral_moments

__all__ = ['BAND_ENERGY', 'current_margins', 'margins_of', 'quasi_static_check',
           'spectral_results', 'summary']

#: Fraction of the stress variance below the band's upper frequency (quasi-static check).
BAND_ENERGY = 0.99


def margins_of(sn, n_ref: float, damage: float, max_amplitude: float,
               life_hours: float) -> dict:
    """The margin keys of a probe or of the component (:mod:`fatigue_node.margins`).

    Parameters
    ----------
    sn : fatigue_node.sn.SNCurve
    n_ref : float
        Reference cycles of the damage-equivalent amplitude.
    damage : float
        Miner damage [-].
    max_amplitude : float
        Largest mean-corrected amplitude [Pa].
    life_hours : float
        Life [h] from ``damage``.

    Returns
    -------
    dict
        ``equivalent_amplitude_mpa``, ``n_ref``, ``max_amplitude_mpa``,
        ``knee_amplitude_mpa`` [MPa], ``margin``, ``verdict``, ``sn_extrapolated``.
    """
    knee = sn.knee_amplitude
    return {'equivalent_amplitude_mpa':
            margins.equivalent_amplitude_of_damage(sn, damage, n_ref) / 1e6,
            'n_ref': n_ref, 'max_amplitude_mpa': float(max_amplitude) / 1e6,
            'knee_amplitude_mpa': knee / 1e6,
            'margin': margins.margin_of(knee, max_amplitude),
            'verdict': margins.verdict(sn, damage, max_amplitude, life_hours),
            'sn_extrapolated': margins.sn_extrapolated(sn, max_amplitude)}


def current_margins(stage) -> dict:
    """The component's margin keys now, from the provisional damage of the last row.

    Closed + residue as half cycles (the final damage once finished), with the
    ``sn_extrapolation`` flag: what the node's ``/diagnostics`` publishes. Cheap: no matrices,
    no spectral estimate.
    """
    D = stage.miner.final if stage.finished else stage.last_provisional
    smax = stage.miner.max_amplitude('half')
    worst = int(np.argmax(D))
    life = float(stage.life_hours(np.asarray(D[worst:worst + 1], dtype=float))[0])
    out = margins_of(stage.sn, stage.params['n_ref'], float(D[worst]), float(smax.max()), life)
    out['sn_extrapolation'] = margins.sn_extrapolation_flag(stage.sn, float(smax.max()))
    return out


def quasi_static_check(stage, band_energy: float = BAND_ENERGY) -> dict:
    """Is the component's first natural frequency far above the stress band?

    ``sigma = H F`` (quasi-static superposition) ignores the component's own dynamics; it
    holds when the first elastic natural frequency is at least 3x the upper frequency of the
    loading. The band's upper frequency is measured on the stress itself: the frequency below
    which ``band_energy`` (99 %) of the (Welch) stress variance lies, the largest over the
    probes.

    Returns
    -------
    dict
        ``natural_frequency_hz`` [Hz] (None when unknown), ``stress_band_upper_hz`` [Hz]
        (None without a spectral estimate) and ``warning`` (None when the assumption holds);
        for a stress model with ``dynamics_check(band_upper_hz)`` (the modal model) its keys,
        whose ``warning`` replaces the first-mode one.
    """
    from .plate_fe import natural_frequency_warning
    f1 = getattr(stage.stress_model, 'natural_frequency_hz', None)
    band = None
    welch = stage.welch
    if welch is not None and welch.psd() is not None:
        f = welch.frequencies
        G = welch.psd()[1:]                    # without the static mean (0 Hz)
        cum = np.cumsum(G, axis=0)
        total = cum[-1]
        ok = total > 0
        if ok.any():
            idx = np.argmax(cum[:, ok] >= band_energy * total[ok], axis=0)
            band = float(f[1:][idx].max())
    warning = None if band is None else natural_frequency_warning(f1, band)
    out = {'natural_frequency_hz': f1, 'stress_band_upper_hz': band, 'warning': warning}
    if hasattr(stage.stress_model, 'dynamics_check'):
        # A model with dynamics (modal) carries its own modes: its check replaces the
        # first-mode warning, and adds stress_dynamics, note, highest_dynamic_mode_hz, modes.
        out.update(stage.stress_model.dynamics_check(band))
    return out


def spectral_results(stage, damage) -> dict:
    """Per probe: the spectral cross-check (Dirlik, narrow band) of the Welch stress PSD.

    Parameters
    ----------
    stage : fatigue_node.pipeline.FatigueStage
    damage : array_like, shape (P,)
        The rainflow damage of each probe (for ``rainflow_to_dirlik``).

    Returns
    -------
    dict
        ``{probe: {...spectral_cross_check keys, static_mean_pa [Pa], rainflow_to_dirlik}}``;
        empty without a spectral estimate (``spectral_nperseg`` 0, or too few samples).
    """
    welch = stage.welch
    if welch is None or welch.psd() is None:
        return {}
    f = welch.frequencies
    G = welch.psd()
    mean = welch.mean()
    T = stage.duration_s
    out = {}
    M = spectral_moments(f, G)                 # every probe at once
    for i, p in enumerate(stage.probe_names):
        m = {j: float(M[j][i]) for j in M}
        # a constant stress or an undefined Dirlik fit: a note, not an exception
        sc = spectral_cross_check(f, G[:, i], T, stage.material, mean[i], moments=m,
                                  compressive_mean_benefit=stage.sn.compressive_mean_benefit)
        dd = sc['dirlik_damage']
        out[p] = {**sc, 'static_mean_pa': float(mean[i]),
                  'rainflow_to_dirlik': float(damage[i] / dd) if dd else None}
    return out


def summary(stage) -> dict:
    """Per-probe damage and life, worst probe, margins, rainflow matrices, counts and gaps,
    the spectral and quasi-static checks and the validity flags of a fatigue stage.

    Before the stage's ``finish`` the damage is closed + residue closed by the ``residue``
    rule (what finishing now would give); ``finished`` tells which. Keys: ``docs/fatigue.md``.
    """
    names = stage.probe_names
    miner = stage.miner
    finished = stage.finished
    D = stage.current_damage()
    T = stage.duration_s
    speed = stage.params['speed_kmh']
    n_ref = stage.params['n_ref']
    probes = {}
    for i, p in enumerate(names):
        life = life_from_damage(D[i], T, speed)
        probes[p] = {'damage': float(D[i]), 'damage_closed': float(miner.closed[i]),
                     'damage_provisional_half': float(stage.last_provisional[i])
                     if not finished else float(D[i]),
                     'full_cycles': float(miner.full_cycles[i]),
                     'half_cycles': float(miner.half_cycles[i]), **life}
    worst = int(np.argmax(D)) if len(D) else 0
    worst_life = life_from_damage(D[worst], T, speed)
    spectral = spectral_results(stage, D)
    for p in names:
        probes[p].update(spectral.get(p, {}))
    res = stage.params['residue'] if not finished else miner.residue_rule
    smax = miner.max_amplitude(res)
    for i, p in enumerate(names):
        probes[p].update(margins_of(stage.sn, n_ref, D[i], smax[i], probes[p]['life_hours']))
    component = margins_of(stage.sn, n_ref, D[worst], float(smax.max()) if len(smax) else 0.0,
                           worst_life['life_hours'])
    c = stage.continuity
    return {
        'finished': finished,
        'residue': res,
        'material': stage.material.name,
        'mean_stress': stage.params['mean_stress'],
        'equivalent_stress': stage.params['equivalent_stress'],
        'probes': probes,
        'worst_probe': names[worst],
        'damage': float(D[worst]),
        'min_life_hours': worst_life['life_hours'],
        'min_life_repetitions': worst_life['life_repetitions'],
        'min_life_km': worst_life['life_km'],
        'static_failure': [p for i, p in enumerate(names) if math.isinf(D[i])],
        'duration_s': T,
        'samples': stage.samples,
        'blocks': c.blocks,
        'first_t': stage.first_t,
        'last_t': stage.last_t,
        'gaps': {'count': c.gaps, 'missing_samples': c.missing_samples,
                 'events': list(stage.gap_events)},
        'gap_flag': c.gaps > 0,
        'rainflow_matrices': {p: miner.matrix(i, None if finished else res).to_dict()
                              for i, p in enumerate(names)},
        'quasi_static_check': quasi_static_check(stage),
        **component,
        'validity': {'sn_extrapolation': margins.sn_extrapolation_flag(
            stage.sn, component['max_amplitude_mpa'] * 1e6)},
    }
