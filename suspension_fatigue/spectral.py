"""Spectral evaluation of one configuration: closed-form stress spectra -> spectral damage.

The chain road -> vehicle -> component on its mounts -> stress is linear, so for the
stationary Gaussian ISO 8608 road at constant speed the stress spectra follow in closed form
(docs/spectral.md):

1. the four wheels' cross-spectral matrix ``S_Z = L L^H`` (:mod:`suspension_sim.road_spectrum`);
2. the mount forces per road elevation ``H_F(j w)`` (:mod:`suspension_sim.frf`): one-way
   ``H_force/body H_body/road`` (the vehicle's body channels once per vehicle and frequency
   grid, cached in a :class:`SpectralCache`; the component's 12-state model per placement and
   mounts) or the coupled model;
3. the stress-tensor cross-spectra and the equivalent stress PSD at every probe, and the
   static mean from the gravity preload (:mod:`fatigue_node.spectral_stress`);
4. the damage of each probe by the spectral methods with the project's S-N curve and
   mean-stress rule (:func:`fatigue_node.spectral.spectral_damage`, FLife).

:func:`evaluate_spectral` takes the parameters of one time-domain study configuration
(the :class:`~suspension_fatigue.config.PipelineParams` the study builds for a scenario,
placement and mount variant) and returns a row shaped like the time-domain study rows.
"""
from __future__ import annotations

import json
import math
from typing import Any, Dict, Mapping, Optional, Sequence, Tuple

import numpy as np

from msg_tools.errors import ParameterError

__all__ = ['evaluate_spectral', 'SpectralCache', 'frequency_grid', 'stress_spectra',
           'POINTS_PER_DECADE', 'DEFAULT_SPECTRAL_METHOD']

#: Frequency grid density (log-spaced; 1.2 % spacing resolves peaks of damping ratio >= 0.03
#: with >= 5 points in their half-power band).
POINTS_PER_DECADE = 200
#: Method whose damage is the row's ``damage``.
DEFAULT_SPECTRAL_METHOD = 'dirlik'
#: Screening of the probes: a probe whose narrow-band damage (Basquin line, the static
#: mean's factor) is below this fraction of the largest damage already found is not
#: evaluated. The narrow band is an upper bound of Tovo-Benasciutti (``b + (1 - b)
#: alpha_2^(k-1) <= 1``) and, on road spectra, of Dirlik and Zhao-Baker; the factor keeps a
#: margin of 2 for spectra where they exceed it. With a knee the narrow band on the Basquin
#: line still orders the probes by stress level.
SCREEN_FACTOR = 0.5


def frequency_grid(band_hz: Tuple[float, float],
                   points_per_decade: int = POINTS_PER_DECADE) -> np.ndarray:
    """Log-spaced frequencies [Hz] over the road's band ``(f_lo, f_hi)``, ends included."""
    lo, hi = (float(v) for v in band_hz)
    if not (0 < lo < hi and math.isfinite(hi)):
        raise ParameterError('band_hz', '0 < f_lo < f_hi', band_hz)
    n = max(16, int(math.ceil(points_per_decade * math.log10(hi / lo))) + 1)
    return np.geomspace(lo, hi, n)


def _key(*sections) -> str:
    return json.dumps([dict(s) for s in sections], sort_keys=True, default=list)


class SpectralCache:
    """What many configurations of one study share (plain dicts, one per process):

    * the vehicle's body-channel, suspension-travel and tyre-force FRFs per vehicle and
      frequency grid;
    * the resolved component (placement, mounts) and its modal FRF per grid;
    * the stress model per stress and geometry parameters;
    * the spectra of a configuration per everything but the road's roughness ``Gd(n0)``:
      every spectrum is proportional to it, so the road classes of one speed share one
      computation (scaled by ``Gd(n0)``).
    """

    #: Entries kept per table before the table is emptied (bounded memory in long studies).
    MAX_ENTRIES = 4096

    def __init__(self):
        self.body: Dict[str, Any] = {}
        self.components: Dict[str, Any] = {}
        self.component_frfs: Dict[str, Any] = {}
        self.stress: Dict[str, Any] = {}
        self.spectra: Dict[str, Any] = {}
        self.tyre_loads: Dict[str, Any] = {}
        self.curves: Dict[str, Any] = {}
        self.roads: Dict[str, Any] = {}
        self.factors: Dict[str, Any] = {}

    def _put(self, table: Dict[str, Any], key: str, value):
        if len(table) >= self.MAX_ENTRIES:
            table.clear()
        table[key] = value
        return value

    def body_frf(self, vehicle_params: Mapping, f: np.ndarray, vkey: Optional[str] = None):
        """``(body (nf, 5, m), extra (nf, 2c, m), corners, extra_names)`` for the vehicle:
        the :data:`~suspension_sim.frf.BODY_CHANNELS`, then ``susp_deflection_<c>`` and
        ``tire_force_<c>`` per road elevation.
        """
        from suspension_sim.frf import BODY_CHANNELS, ModalFRF
        from suspension_sim.vehicle import build_vehicle_model, model_corners
        key = (vkey or _key(vehicle_params)) + _grid_key(f)
        hit = self.body.get(key)
        if hit is None:
            corners = model_corners(vehicle_params['model'])
            extra = [f'susp_deflection_{c}' for c in corners] + \
                [f'tire_force_{c}' for c in corners]
            model = build_vehicle_model(dict(vehicle_params))
            frf = ModalFRF(model, ([f'z_{c}' for c in corners], [f'zd_{c}' for c in corners]),
                           list(BODY_CHANNELS) + extra)
            H = frf(f)
            hit = self._put(self.body, key, (H[:, :len(BODY_CHANNELS)],
                                             H[:, len(BODY_CHANNELS):], tuple(corners),
                                             tuple(extra)))
        return hit

    def component(self, mount_params: Mapping, vehicle_params: Mapping,
                  key: Optional[str] = None):
        """The resolved :class:`~suspension_sim.component.ComponentParams`."""
        from suspension_sim.component import component_params_from_dict
        key = key or _key(mount_params, vehicle_params)
        cp = self.components.get(key)
        if cp is None:
            cp = self._put(self.components, key,
                           component_params_from_dict(mount_params, vehicle_params))
        return cp

    def component_frf(self, cp, ckey: str, f: np.ndarray) -> np.ndarray:
        """:func:`suspension_sim.frf.component_response_frf` of ``cp`` at ``f`` (nf, 6N+3, 5)."""
        from suspension_sim.frf import component_response_frf
        key = ckey + _grid_key(f)
        H = self.component_frfs.get(key)
        if H is None:
            H = self._put(self.component_frfs, key, component_response_frf(cp)(f))
        return H

    def stress_model(self, fatigue_params: Mapping, mount_params: Mapping):
        """The stress model of :func:`fatigue_node.stress_sources.stress_model_from_params`."""
        from fatigue_node.stress_sources import stress_model_from_params
        key = _key({k: fatigue_params[k] for k in _STRESS_KEYS},
                   {k: mount_params[k] for k in _GEOMETRY_KEYS})
        model = self.stress.get(key)
        if model is None:
            model = self._put(self.stress, key,
                              stress_model_from_params(fatigue_params, mount_params))
        return model

    def sn_curve(self, fatigue_params: Mapping):
        """``(SNCurve, n_ref)`` of a ``fatigue`` section."""
        from fatigue_node.pipeline import sn_curve_from_params
        key = _key({k: fatigue_params[k] for k in _SN_KEYS})
        hit = self.curves.get(key)
        if hit is None:
            hit = self._put(self.curves, key, (sn_curve_from_params(fatigue_params),
                                               float(fatigue_params['n_ref'])))
        return hit

    def road(self, road_params: Mapping, rkey: str):
        """The :class:`~suspension_sim.road_spectrum.RoadSpectrum` of a ``road_profile``."""
        from suspension_sim.road_spectrum import road_spectrum_from_params
        hit = self.roads.get(rkey)
        if hit is None:
            hit = self._put(self.roads, rkey, road_spectrum_from_params(road_params))
        return hit

    def input_factor(self, road, corners, f: np.ndarray, rkey: str) -> np.ndarray:
        """``road.factor(f, corners)`` (the road's rank-2 factor), cached."""
        key = rkey + repr(tuple(corners)) + _grid_key(f) + repr(road.gd_n0)
        L = self.factors.get(key)
        if L is None:
            L = self._put(self.factors, key, road.factor(f, corners))
        return L

    def static_tyre_loads(self, vehicle_params: Mapping, vkey: str) -> Dict[str, float]:
        from suspension_sim.vehicle import static_tyre_loads
        hit = self.tyre_loads.get(vkey)
        if hit is None:
            hit = self._put(self.tyre_loads, vkey, static_tyre_loads(dict(vehicle_params)))
        return hit


_SN_KEYS = ('material', 'mean_stress', 'compressive_mean_benefit', 'sn_extension',
            'knee_cycles', 'n_ref')
_STRESS_KEYS = ('stress_source', 'influence_file', 'surfaces', 'stress_concentration',
                'extra_probes', 'plate_youngs_modulus', 'plate_poisson', 'plate_mesh_size',
                'stress_dynamics', 'modal_damping_ratio', 'modal_cutoff_hz', 'modal_max_modes',
                'modes_file')
_GEOMETRY_KEYS = ('component_footprint', 'component_thickness', 'mount_positions',
                  'mount_names', 'mount_inset', 'bolt_diameter', 'bolt_head_diameter',
                  'component_density')
#: road keys that do not change the spectra (the seed, the record, the streaming)
_ROAD_IRRELEVANT = ('road_class', 'gd_n0', 'seed', 'duration', 'dt', 'block_size',
                    'real_time_factor', 'max_blocks_in_flight', 'flow_consumers',
                    'min_subscribers', 'wait_for', 'exit_when_done', 'amplitude',
                    'event_position', 'event_length', 'event_track', 'sweep_f_start_hz',
                    'sweep_f_end_hz', 'sweep_duration')


def _grid_key(f: np.ndarray) -> str:
    return repr((float(f[0]), float(f[-1]), int(f.size), float(f[f.size // 2])))


def _section(params, name: str) -> Mapping:
    try:
        return params[name]
    except (KeyError, TypeError):
        raise ParameterError(name, f'a {name} parameter section', 'missing') from None


def stress_spectra(params, coupled: bool = False, cache: Optional[SpectralCache] = None,
                   f_hz: Optional[np.ndarray] = None) -> Dict[str, Any]:
    """Closed-form spectra of one configuration (the maths of :func:`evaluate_spectral`).

    Parameters
    ----------
    params : PipelineParams or mapping of sections
        Validated ``road_profile``, ``vehicle_sim``, ``mount_force``, ``fatigue`` sections.
    coupled : bool
        The coupled vehicle + component model (else one-way).
    cache : SpectralCache, optional
    f_hz : array_like, optional
        Frequencies [Hz] (default :func:`frequency_grid` of the road's band).

    Returns
    -------
    dict
        ``f`` (nf,) Hz; ``force_frf`` (nf, 3N, m) N/m; ``input_factor`` (nf, m, 2) (``S_Z =
        L L^H``, m^2/Hz); ``stress_factor`` (nf, P, 3, 2) (``S_s = K K^H``, Pa^2/Hz);
        ``G_eq`` (nf, P) Pa^2/Hz; ``mean`` (P,) Pa; ``static_tensor`` (P, 3) Pa;
        ``probe_names``; ``stress_model``; ``component`` (ComponentParams); ``road``
        (RoadSpectrum); ``corners``; the response variances ``var_point_acc``,
        ``var_point_disp`` (the component CG's body point, vertical; m^2/s^4, m^2),
        ``var_travel`` (per corner, m^2), ``var_tyre`` (per corner, N^2), and one-way only
        (None coupled) ``var_deflection`` (3N, m^2), ``static_deflection`` (3N, m),
        ``var_component_acc`` (3, m^2/s^4).
    """
    import dataclasses

    cache = cache if cache is not None else SpectralCache()
    road_p, veh_p = _section(params, 'road_profile'), _section(params, 'vehicle_sim')
    mount_p, fat_p = _section(params, 'mount_force'), _section(params, 'fatigue')
    road = cache.road(road_p, _key({k: v for k, v in road_p.items()
                                    if k not in _ROAD_IRRELEVANT[2:]}))
    f = frequency_grid(road.band_hz) if f_hz is None else np.asarray(f_hz, dtype=float)
    vkey = _key(veh_p)
    ckey = _key(mount_p) + vkey
    skey = _key({k: fat_p[k] for k in _STRESS_KEYS + ('equivalent_stress',
                                                      'stress_component')})
    rkey = _key({k: v for k, v in road_p.items() if k not in _ROAD_IRRELEVANT})
    key = '|'.join((ckey, skey, rkey, str(bool(coupled)), _grid_key(f)))
    base = cache.spectra.get(key)
    if base is None:
        unit = dataclasses.replace(road, gd_n0=1.0)
        base = cache._put(cache.spectra, key,
                          _unit_spectra(params, coupled, cache, f, unit, vkey, ckey, rkey))
    return _scaled(base, road)


def _unit_spectra(params, coupled, cache, f, road, vkey, ckey, rkey) -> Dict[str, Any]:
    """:func:`stress_spectra` for ``road`` (whose ``Gd(n0)`` is 1 m^3)."""
    from fatigue_node.spectral_stress import (equivalent_psd_from_factor, max_normal_plane,
                                              normal_stress_psd_from_factor, static_equivalent,
                                              static_tensor, stress_factor)
    from suspension_sim.component import mount_force_channels, static_mount_forces
    from suspension_sim.frf import body_point_frf, coupled_force_frf

    veh_p, mount_p, fat_p = params['vehicle_sim'], params['mount_force'], params['fatigue']
    cp = cache.component(mount_p, veh_p, ckey)
    body, extra, corners, _ = cache.body_frf(veh_p, f, vkey)
    L = cache.input_factor(road, corners, f, rkey)
    n3 = 3 * cp.n_mounts
    out: Dict[str, Any] = {'var_deflection': None, 'static_deflection': None,
                           'var_component_acc': None}
    if coupled:
        if veh_p['model'] != 'full_car':
            raise ParameterError('vehicle_sim.model', 'full_car with the coupled model',
                                 veh_p['model'])
        HF = coupled_force_frf(veh_p, cp)(f)
    else:
        Hc = cache.component_frf(cp, ckey, f) @ body                # (nf, 6N+3, m)
        HF = Hc[:, :n3]
        out['var_deflection'] = _variance(f, Hc[:, n3:2 * n3], L)
        out['static_deflection'] = _static_deflection(cp)
        out['var_component_acc'] = _variance(f, _component_acc(cp, f, body, Hc[:, 2 * n3:]), L)
    model = cache.stress_model(fat_p, mount_p)
    channels = tuple(mount_force_channels(cp.mount_names)[1:])
    if tuple(model.force_channels) != channels:
        model = model.for_channels(channels)
    method, component = fat_p['equivalent_stress'], fat_p['stress_component']
    # a dynamic stress model (fatigue.stress_dynamics: modal) gives its stress per harmonic
    # force at each frequency; the static mean is its quasi-static H on the preload
    dynamic = getattr(model, 'stress_dynamics', 'quasi_static') != 'quasi_static' and \
        hasattr(model, 'frequency_response')
    K = stress_factor(model.frequency_response(f) if dynamic else model.H, HF, L)
    F0 = static_mount_forces(cp).reshape(-1)
    s0 = static_tensor(model.H, F0)
    if method == 'max_abs_principal':
        # the critical plane of maximum normal-stress variance (docs/spectral.md)
        a = max_normal_plane(K, f)
        G_eq = normal_stress_psd_from_factor(K, a)
        mean = np.einsum('pa,pa->p', a, s0)
    else:
        G_eq = equivalent_psd_from_factor(K, method, component)
        mean = static_equivalent(model.H, F0, method, component)
    a_pt = body_point_frf(body, float(cp.cg[0]), float(cp.cg[1]))[:, None, :]
    jw2 = (2j * np.pi * f) ** 2
    var_ex = _variance(f, extra, L)
    nc = len(corners)
    out.update({'f': f, 'force_frf': HF, 'input_factor': L, 'stress_factor': K,
                'G_eq': G_eq, 'mean': mean, 'static_tensor': s0,
                'probe_names': model.probe_names,
                'stress_model': model, 'component': cp, 'road': road, 'corners': corners,
                'var_point_acc': float(_variance(f, a_pt, L)[0]),
                'var_point_disp': float(_variance(f, a_pt / jw2[:, None, None], L)[0]),
                'var_travel': var_ex[:nc], 'var_tyre': var_ex[nc:]})
    return out


_SCALED_VARIANCES = ('var_deflection', 'var_component_acc', 'var_point_acc', 'var_point_disp',
                     'var_travel', 'var_tyre', 'G_eq')


def _scaled(base: Dict[str, Any], road) -> Dict[str, Any]:
    """The unit-roughness spectra ``base`` for ``road``'s ``Gd(n0)`` (every PSD and variance
    times ``Gd(n0)``, every factor times its root).
    """
    g = road.gd_n0
    out = dict(base)
    for k in _SCALED_VARIANCES:
        if out[k] is not None:
            out[k] = out[k] * g
    r = math.sqrt(g)
    out['input_factor'] = base['input_factor'] * r
    out['stress_factor'] = base['stress_factor'] * r
    out['road'] = road
    return out


def _variance(f: np.ndarray, H: np.ndarray, L: np.ndarray) -> np.ndarray:
    """Variances of outputs ``Y = H Z`` (H (nf, q, m)) under ``S_Z = L L^H``: (q,)."""
    K = H @ L
    G = np.sum(K.real ** 2 + K.imag ** 2, axis=-1)
    return np.trapezoid(G, f, axis=0)


def _band_upper(f: np.ndarray, G: np.ndarray, energy: float = 0.99) -> Optional[float]:
    """Frequency below which ``energy`` of each PSD column's variance lies; largest [Hz]."""
    from scipy.integrate import cumulative_trapezoid
    cum = cumulative_trapezoid(G, f, axis=0, initial=0.0)
    total = cum[-1]
    ok = total > 0
    if not ok.any():
        return None
    idx = np.argmax(cum[:, ok] >= energy * total[ok], axis=0)
    return float(f[idx].max())


def evaluate_spectral(params, placement=None, mount=None, coupled: bool = False,
                      method: str = DEFAULT_SPECTRAL_METHOD,
                      methods: Sequence[str] = ('dirlik', 'tovo_benasciutti', 'zhao_baker',
                                                'narrow_band'),
                      cache: Optional[SpectralCache] = None,
                      duration_s: Optional[float] = None) -> Dict[str, Any]:
    """Spectral damage, life, ``S_eq`` and margins of one configuration: one study row.

    Parameters
    ----------
    params : PipelineParams or mapping of sections
        What ``params_from_tree(_config_tree(tree, scenario, placement, mount))`` gives in
        the time-domain study: validated ``road_profile`` (random road, constant
        ``speed_kmh``; ``duration`` is the record length the damage is quoted over),
        ``vehicle_sim``, ``mount_force``, ``fatigue`` sections.
    placement : suspension_fatigue.study.Placement or str, optional
        Names the row (``placement``, ``location``, ``x``, ``y``, ``grid_i``, ``grid_j``);
        default: ``mount_force.location``.
    mount : suspension_fatigue.study.MountVariant or str, optional
        Names the row's ``mount`` (default ``'default'``).
    coupled : bool
        Coupled vehicle + component model (the time domain's ``--coupled``).
    method : str
        The method whose damage is the row's ``damage`` (one of ``methods``).
    methods : sequence of str
        Methods evaluated at the worst probe (:data:`fatigue_node.spectral.SPECTRAL_METHODS`);
        ``('dirlik',)`` is the cheapest.
    cache : SpectralCache, optional
        Share one across the configurations of a study (the vehicle FRF, the stress model).
    duration_s : float, optional
        Record length [s] the damage is quoted over (default ``road_profile.duration``).

    Returns
    -------
    dict
        The time-domain row's keys (``road_class``, ``speed_kmh``, ``seed``, ``placement``,
        ``location``, ``x``, ``y``, ``grid_i``, ``grid_j``, ``mount``, ``worst_probe``,
        ``damage``, ``duration_s``, ``life_hours``, ``life_km``, ``life_repetitions``,
        ``equivalent_amplitude_mpa``, ``n_ref``, ``max_amplitude_mpa``,
        ``knee_amplitude_mpa``, ``margin``, ``verdict``, ``sn_extrapolated``, ``validity``,
        ``gaps`` (0), ``rms_point_acceleration_m_s2``, ``rms_point_displacement_m``,
        ``tyre_pull_fraction``, ``quasi_static_check`` (the fatigue summary's: the study turns
        it into ``validity['quasi_static']`` with its ``quasi_static_flag``, as for the time
        domain's summaries)) plus ``method`` (``'spectral'``), ``spectral_method``,
        ``damage_by_method``, ``life_hours_by_method``, ``static_mean_mpa``,
        ``rms_stress_mpa`` (worst probe's equivalent stress), ``coupled``, and the
        constraint quantities ``mount_deflection_3sigma_m`` (largest over mounts and axes,
        static included; None coupled), ``mount_deflection_3sigma_per_axis_m``,
        ``suspension_travel_3sigma_m`` (largest over corners, vehicle without the
        component), ``rms_component_acceleration_m_s2`` (the component CG's absolute
        acceleration, the three axes combined; None coupled).
    """
    from fatigue_node import margins as mg
    from fatigue_node.miner import life_from_damage
    from fatigue_node.plate_fe import natural_frequency_warning
    from fatigue_node.spectral import (SPECTRAL_METHODS, expected_max_amplitude,
                                       spectral_damage, spectral_moments)
    from suspension_sim.vehicle import TYRE_PULL_WARN_FRACTION

    methods = tuple(methods)
    for m in methods:
        if m not in SPECTRAL_METHODS:
            raise ParameterError('spectral_method', 'one of ' + ', '.join(SPECTRAL_METHODS), m)
    if method not in methods:
        raise ParameterError('spectral_method', 'one of the methods evaluated (' +
                             ', '.join(methods) + ')', method)
    cache = cache if cache is not None else SpectralCache()
    sp = stress_spectra(params, coupled, cache)
    road_p, fat_p = params['road_profile'], params['fatigue']
    T = float(road_p['duration'] if duration_s is None else duration_s)
    if not (T > 0 and math.isfinite(T)):
        raise ParameterError('road_profile.duration', 'a record length > 0 s for the '
                             'spectral damage', T)
    sn, n_ref = cache.sn_curve(fat_p)
    f, G, mean = sp['f'], sp['G_eq'], sp['mean']
    M = spectral_moments(f, G)
    # screening: the narrow-band damage of every probe on the Basquin line with its static
    # mean's factor (FLife's narrow-band formula, vectorised over the probes; MPa)
    nb = _narrow_band_screen(M, mean, sn, T)
    names = sp['probe_names']

    def moments(i):
        return {j: float(M[j][i]) for j in M}

    # the worst probe: evaluate the method on the probes in decreasing narrow-band order
    # until the narrow band (an upper bound of the methods, with a factor 2 to spare: see
    # SCREEN_FACTOR) falls below the largest damage found
    primary: Dict[int, float] = {}
    best = -1.0
    for i in np.argsort(-nb, kind='stable'):
        i = int(i)
        if primary and nb[i] < SCREEN_FACTOR * best:
            break
        d = spectral_damage(None, None, T, sn, float(mean[i]), method, moments=moments(i))
        primary[i] = d
        if not math.isnan(d) and d > best:
            best = d
    finite = {i: d for i, d in primary.items() if not math.isnan(d)}
    worst = max(finite, key=finite.get) if finite else next(iter(primary))
    mw = moments(worst)
    by_method = {m: (primary[worst] if m == method else
                     spectral_damage(None, None, T, sn, float(mean[worst]), m, moments=mw))
                 for m in methods}
    by_method = {m: (None if math.isnan(d) else d) for m, d in by_method.items()}
    D = primary[worst]
    if math.isnan(D):
        D = by_method.get('narrow_band') or spectral_damage(None, None, T, sn,
                                                            float(mean[worst]), 'narrow_band',
                                                            moments=mw)
    speed = float(road_p['speed_kmh'])
    life = life_from_damage(D, T, speed)
    peak = expected_max_amplitude(mw, T)
    smax = float(sn.equivalent_amplitude(peak, float(mean[worst])))
    knee = sn.knee_amplitude
    # validity flags (the time domain's, estimated from the spectra)
    validity = {'sn_extrapolation': mg.sn_extrapolation_flag(sn, smax)}
    f1 = getattr(sp['stress_model'], 'natural_frequency_hz', None)
    band = _band_upper(f, G)
    warning = None if band is None else natural_frequency_warning(f1, band)
    quasi_static_check = {'natural_frequency_hz': f1, 'stress_band_upper_hz': band,
                          'warning': warning}
    if hasattr(sp['stress_model'], 'dynamics_check'):      # a dynamic stress model's own check
        quasi_static_check.update(sp['stress_model'].dynamics_check(band))
    rms_acc = math.sqrt(sp['var_point_acc'])
    rms_disp = math.sqrt(sp['var_point_disp'])
    travel = 3.0 * math.sqrt(float(np.max(sp['var_travel'])))
    static = cache.static_tyre_loads(params['vehicle_sim'], _key(params['vehicle_sim']))
    # Gaussian estimate of the fraction of time the tyre force is below -F_static
    pull = {c.upper(): (0.5 * math.erfc(static[c] / math.sqrt(2.0 * v)) if v > 0 else 0.0)
            for c, v in zip(sp['corners'], sp['var_tyre'])}
    worst_pull = max(pull.values()) if pull else 0.0
    validity['tyre_pull'] = {
        'value': worst_pull, 'threshold': TYRE_PULL_WARN_FRACTION,
        'ok': worst_pull <= TYRE_PULL_WARN_FRACTION,
        'advice': None if worst_pull <= TYRE_PULL_WARN_FRACTION else
        (f'tyre {max(pull, key=pull.get)} would pull in {100 * worst_pull:.1f} % of the time '
         '(Gaussian estimate from the tyre-force spectrum): the linear tyre is outside its '
         'validity; use the nonlinear tyre or a smoother road')}
    defl3 = per_axis = acc_c = None
    if sp['var_deflection'] is not None:
        three = np.abs(sp['static_deflection']) + 3.0 * np.sqrt(sp['var_deflection'])
        per_axis = {a: float(three[j::3].max()) for j, a in enumerate('xyz')}
        defl3 = max(per_axis.values())
        allow = _allowable(params['mount_force'])
        ok = allow is None or defl3 <= allow
        validity['mount_deflection'] = {
            'value': defl3, 'threshold': allow, 'ok': ok,
            'advice': ('no allowable given (set mount_force.mount_max_deflection from the '
                       "mount's datasheet to check the deflections)") if allow is None else
            (f'3-sigma mount deflection {defl3 * 1e3:.3g} mm '
             f"{'within' if ok else 'exceeds'} the allowable {allow * 1e3:.3g} mm" +
             ('' if ok else ': the linear mount model is not valid there; use stiffer '
              'mounts (mount_force.mount_stiffness), add travel limiters, or a smoother '
              'road')),
            'per_axis': per_axis}
        acc_c = math.sqrt(float(np.sum(sp['var_component_acc'])))
    pl_name, location, xyz, grid = _placement(placement, params['mount_force'])
    row = {'road_class': road_p['road_class'], 'speed_kmh': speed, 'seed': road_p['seed'],
           'placement': pl_name, 'location': location,
           'x': xyz[0] if xyz else None, 'y': xyz[1] if xyz else None,
           'grid_i': grid[0] if grid else None, 'grid_j': grid[1] if grid else None,
           'mount': getattr(mount, 'name', mount) if mount is not None else 'default',
           'worst_probe': names[worst], 'damage': D, 'duration_s': T,
           'life_hours': life['life_hours'], 'life_km': life['life_km'],
           'life_repetitions': life['life_repetitions'],
           'equivalent_amplitude_mpa': mg.equivalent_amplitude_of_damage(sn, D, n_ref) / 1e6,
           'n_ref': n_ref, 'max_amplitude_mpa': smax / 1e6, 'knee_amplitude_mpa': knee / 1e6,
           'margin': mg.margin_of(knee, smax),
           'verdict': mg.verdict(sn, D, smax, life['life_hours']),
           'sn_extrapolated': mg.sn_extrapolated(sn, smax), 'validity': validity, 'gaps': 0,
           'rms_point_acceleration_m_s2': rms_acc, 'rms_point_displacement_m': rms_disp,
           'tyre_pull_fraction': pull, 'quasi_static_check': quasi_static_check,
           'method': 'spectral', 'spectral_method': method, 'coupled': bool(coupled),
           'damage_by_method': by_method,
           'life_hours_by_method': {m: (None if d is None else
                                        life_from_damage(d, T, speed)['life_hours'])
                                    for m, d in by_method.items()},
           'static_mean_mpa': float(mean[worst]) / 1e6,
           'rms_stress_mpa': math.sqrt(mw[0]) / 1e6,
           'mount_deflection_3sigma_m': defl3,
           'mount_deflection_3sigma_per_axis_m': per_axis,
           'suspension_travel_3sigma_m': travel,
           'rms_component_acceleration_m_s2': acc_c}
    return row


def _narrow_band_screen(M: Dict[int, np.ndarray], mean: np.ndarray, sn, T: float) -> np.ndarray:
    """Narrow-band damage (P,) [-] over ``T`` of every probe, vectorised, to order the probes
    (not a result: the row's damages are FLife's).

    Basquin (``sn_extension: none``): FLife's narrow-band formula. With a knee: the Rayleigh
    integral of the two-part curve in closed form, ``int_0^c s^m R(s) ds = (sqrt(2) sigma)^m
    Gamma(1 + m/2) P(1 + m/2, c^2 / (2 sigma^2))`` (``P`` the regularised lower incomplete
    gamma function), split at the amplitude whose corrected value is the knee. SWT: the
    Basquin line without a mean factor.
    """
    from FLife.freq_domain.narrowband import Narrowband
    from scipy.special import gammainc, gammaln
    s2 = 1e-12                                                   # Pa^2 -> MPa^2
    m0 = np.asarray(M[0], dtype=float) * s2
    with np.errstate(divide='ignore', over='ignore', invalid='ignore'):
        nu = np.sqrt(np.asarray(M[2], dtype=float) / np.asarray(M[0], dtype=float))
        g = np.ones_like(m0) if sn.mean_stress == 'swt' else np.asarray(
            sn.equivalent_amplitude(np.ones_like(m0), mean), dtype=float)
        k, sf = sn.k, sn.material.fatigue_strength_coefficient * 1e-6
        if sn.extension == 'none' or sn.mean_stress == 'swt':
            C = 0.5 * (sf / g) ** k
            d = Narrowband(None).damage_intesity_NB(m0=m0, nu=nu, C=C, k=k) * T
            return np.nan_to_num(d, nan=0.0, posinf=np.inf)
        se, Ne = sn.knee_amplitude * 1e-6, sn.knee_cycles
        x = (se / g) ** 2 / (2.0 * m0)                           # knee, in Rayleigh units
        r2 = np.sqrt(2.0 * m0)

        def part(m, lower):
            full = np.exp(m * np.log(r2) + gammaln(1.0 + 0.5 * m))
            frac = gammainc(1.0 + 0.5 * m, x)
            return full * (frac if lower else 1.0 - frac)
        above = 2.0 * (g / sf) ** k * part(k, False)
        below = 0.0 if sn.extension == 'endurance_limit' else \
            (g / se) ** (2.0 * k - 1.0) / Ne * part(2.0 * k - 1.0, True)
        d = nu * T * (above + below)
    return np.nan_to_num(d, nan=0.0, posinf=np.inf)


def _component_acc(cp, f, body, rel_vel):
    """Absolute acceleration (x, y, z) [m/s^2] of the component CG per road elevation (nf, 3,
    m): the body's rigid motion at the CG plus the relative ``z''`` (one-way).
    """
    from suspension_sim.component import body_input_matrix, transport
    jw = 2j * np.pi * f
    base = (transport(cp.cg) @ body_input_matrix())[:3]          # body acc -> CG acc
    return jw[:, None, None] * rel_vel + base[None] @ body[:, :3]


def _static_deflection(cp) -> np.ndarray:
    from suspension_sim.component import (body_input_matrix, mass_matrix, point_matrix,
                                          stiffness_matrix, transport)
    G = np.vstack([point_matrix(p) for p in cp.mount_offsets])
    if not cp.gravity:
        return np.zeros(G.shape[0])
    rhs = -mass_matrix(cp) @ transport(cp.cg) @ body_input_matrix() @ np.array(
        [cp.gravity, 0.0, 0.0])
    return G @ np.linalg.solve(stiffness_matrix(cp), rhs)


def _allowable(mount_params) -> Optional[float]:
    v = float(mount_params.get('mount_max_deflection', 0.0) or 0.0) \
        if hasattr(mount_params, 'get') else 0.0
    return v if v > 0 else None


def _placement(placement, mount_params):
    if placement is None:
        loc = mount_params['location']
        xyz = tuple(mount_params['location_xyz']) if loc == 'custom' else None
        return loc, loc, xyz, None
    if isinstance(placement, str):
        return placement, mount_params['location'], None, None
    return placement.name, placement.location, placement.xyz, placement.grid_index
