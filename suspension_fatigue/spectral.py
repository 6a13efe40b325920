"""Spectral evaluation of one configuration: closed-form stress spectra -> spectral damage.

The chain road -> vehicle -> component on its mounts -> stress is linear, so for the
stationary Gaussian ISO 8608 road at constant speed the stress spectra follow in closed form
(docs/spectral.md):

1. the four wheels' cross-spectral matrix ``S_Z = L L^H`` (:mod:`suspension_sim.road_spectrum`);
2. the mount forces per road elevation ``H_F(j w)`` (:mod:`suspension_sim.frf`): one-way
   ``H_force/body H_body/road`` (the vehicle's modal decomposition once per vehicle, its body
   channels under the road's factor once per road and frequency grid, cached in a
   :class:`SpectralCache`; the component's 12-state model decomposed once per mount set, its
   input matrix per placement) or the coupled model;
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
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from msg_tools.errors import ParameterError

__all__ = ['evaluate_spectral', 'evaluate_spectral_many', 'SpectralCache', 'frequency_grid',
           'stress_spectra', 'section_keys', 'mount_keys', 'POINTS_PER_DECADE',
           'DEFAULT_SPECTRAL_METHOD']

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


#: The ``mount_force`` keys of a placement (every other key is the mount set's).
_PLACEMENT_KEYS = ('location', 'location_xyz')


def section_keys(params) -> Dict[str, str]:
    """The cache keys of a configuration's sections (JSON of their values), for
    :func:`evaluate_spectral` and :func:`stress_spectra` (``keys``).

    A study evaluator computes them once per validated parameter set and passes them with
    every placement: the placement's ``location`` / ``location_xyz`` are not in them (they
    are keyed per call), so the keys hold for any placement of the same parameters.

    Returns
    -------
    dict
        ``road`` (the road keys that shape the spectra: not the roughness, the seed, the
        record), ``vehicle``, ``mounts`` (the ``mount_force`` section but the placement,
        and the vehicle), ``geometry`` (the component's geometry), ``stress`` (the stress
        model and equivalent stress of ``fatigue``), ``sn`` (the S-N curve).
    """
    road_p, veh_p = _section(params, 'road_profile'), _section(params, 'vehicle_sim')
    fat_p = _section(params, 'fatigue')
    keys = {'road': _key({k: v for k, v in road_p.items() if k not in _ROAD_IRRELEVANT}),
            'vehicle': _key(veh_p),
            'stress': _key({k: fat_p[k] for k in _STRESS_KEYS + ('equivalent_stress',
                                                                 'stress_component')}),
            'sn': _key({k: fat_p[k] for k in _SN_KEYS})}
    keys.update(mount_keys(params, keys['vehicle']))
    return keys


def mount_keys(params, vehicle_key: Optional[str] = None) -> Dict[str, str]:
    """:func:`section_keys`'s ``mounts`` (with the vehicle's, ``vehicle_key`` when known)
    and ``geometry`` alone (a further mount variant of parameters whose other sections are
    keyed already).
    """
    mount_p = _section(params, 'mount_force')
    vkey = vehicle_key if vehicle_key is not None else _key(_section(params, 'vehicle_sim'))
    return {'mounts': _key({k: v for k, v in mount_p.items() if k not in _PLACEMENT_KEYS})
            + '|' + vkey,
            'geometry': _key({k: mount_p[k] for k in _GEOMETRY_KEYS})}


def _placement_key(mount_params: Mapping) -> str:
    """The placement's part of a component's key (``location``, ``location_xyz``)."""
    xyz = mount_params.get('location_xyz') if hasattr(mount_params, 'get') else None
    return repr((mount_params['location'], None if xyz is None else np.ravel(xyz).tolist()))


class SpectralCache:
    """What many configurations of one study share (plain dicts, one per process):

    * the vehicle's model and modal decomposition per vehicle, its body-channel,
      suspension-travel and tyre-force responses per vehicle, road and frequency grid;
    * the resolved component (placement, mounts), its modal decomposition per mount set and
      its modal resolvent per grid;
    * the stress model per stress and geometry parameters, the equivalent stress PSD's
      weights per stress model;
    * the spectra of a configuration per everything but the road's roughness ``Gd(n0)``:
      every spectrum is proportional to it, so the road classes of one speed share one
      computation (scaled by ``Gd(n0)``).
    """

    #: The tables whose entries depend on the scenario (road, speed: the frequency grid);
    #: :meth:`clear_scenarios` empties them.
    SCENARIO_TABLES = ('body', 'component_frfs', 'spectra', 'roads', 'factors', 'grids',
                       'vehicle_roads', 'component_res', 'forms', 'moment_weights')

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
        self.grids: Dict[str, Any] = {}
        self.vehicle_roads: Dict[str, Any] = {}
        self.component_modals: Dict[Any, Any] = {}
        self.statics: Dict[Any, Any] = {}
        self.forms: Dict[Any, Any] = {}
        self.means: Dict[Any, Any] = {}
        self.moment_weights: Dict[str, Any] = {}
        self.vehicle_models: Dict[str, Any] = {}
        self.psd_weights: Dict[Any, Any] = {}
        self.component_res: Dict[Any, Any] = {}
        self.bases: Dict[Any, Any] = {}

    def clear_scenarios(self) -> None:
        """Forget everything that depends on a scenario (:data:`SCENARIO_TABLES`), keep what
        depends on the vehicle, the mounts or the stress model alone (benches: a new
        scenario of a study without a new scenario's parameters).
        """
        for name in self.SCENARIO_TABLES:
            getattr(self, name).clear()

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
        from suspension_sim.frf import BODY_CHANNELS
        vkey = vkey or _key(vehicle_params)
        key = vkey + _grid_key(f)
        hit = self.body.get(key)
        if hit is None:
            frf, corners, extra = self.vehicle_model(vehicle_params, vkey)
            H = frf(f)
            hit = self._put(self.body, key, (H[:, :len(BODY_CHANNELS)],
                                             H[:, len(BODY_CHANNELS):], tuple(corners),
                                             tuple(extra)))
        return hit

    def vehicle_model(self, vehicle_params: Mapping, vkey: Optional[str] = None):
        """``(ModalFRF, corners, extra_names)`` of the vehicle (its modal decomposition, per
        vehicle: every road and frequency grid shares it): the
        :data:`~suspension_sim.frf.BODY_CHANNELS`, then ``susp_deflection_<c>`` and
        ``tire_force_<c>`` per road elevation.
        """
        from suspension_sim.frf import BODY_CHANNELS, ModalFRF
        from suspension_sim.vehicle import build_vehicle_model, model_corners
        vkey = vkey or _key(vehicle_params)
        hit = self.vehicle_models.get(vkey)
        if hit is None:
            corners = model_corners(vehicle_params['model'])
            extra = [f'susp_deflection_{c}' for c in corners] + \
                [f'tire_force_{c}' for c in corners]
            model = build_vehicle_model(dict(vehicle_params))
            frf = ModalFRF(model, ([f'z_{c}' for c in corners], [f'zd_{c}' for c in corners]),
                           list(BODY_CHANNELS) + extra)
            hit = self._put(self.vehicle_models, vkey, (frf, tuple(corners), tuple(extra)))
        return hit

    def component(self, mount_params: Mapping, vehicle_params: Mapping,
                  key: Optional[str] = None, base_key: Optional[str] = None):
        """The resolved :class:`~suspension_sim.component.ComponentParams` (``key``: of the
        mount set and placement; ``base_key``: of the mount set, :func:`section_keys`'s
        ``mounts``).
        """
        import dataclasses

        from suspension_sim.component import component_cg, component_params_from_dict
        if base_key is None:
            base_key = _key({k: v for k, v in mount_params.items()
                             if k not in _PLACEMENT_KEYS}) + '|' + _key(vehicle_params)
        key = key or base_key + _placement_key(mount_params)
        cp = self.components.get(key)
        if cp is None:
            # the placement (location, location_xyz) moves the CG only: the component of the
            # same mounts at another placement is resolved once, then its CG is placed
            # (component_cg checks the location and the footprint on the body)
            bkey = base_key
            base = self.components.get(bkey)
            if base is None:
                base = self._put(self.components, bkey,
                                 component_params_from_dict(mount_params, vehicle_params))
            loc = mount_params.get('location', base.location) if hasattr(
                mount_params, 'get') else mount_params['location']
            xyz = mount_params.get('location_xyz') if hasattr(mount_params, 'get') else None
            if loc == 'custom':
                xyz = np.asarray(xyz if xyz is not None else [], dtype=float).reshape(-1)
                if xyz.size != 3 or not np.isfinite(xyz).all():
                    raise ParameterError('mount_force.location_xyz', 'x, y, z of the '
                                         'component CG in m', mount_params.get('location_xyz'))
            cg = component_cg(loc, base.outline, base.footprint, base.mount_offsets, xyz)
            cp = self._put(self.components, key, dataclasses.replace(base, cg=cg, location=loc))
        return cp

    def component_frf(self, cp, ckey: str, f: np.ndarray) -> np.ndarray:
        """:func:`suspension_sim.frf.component_response_frf` of ``cp`` at ``f`` (nf, 6N+3, 5)."""
        from suspension_sim.frf import component_response_frf
        key = ckey + _grid_key(f)
        H = self.component_frfs.get(key)
        if H is None:
            H = self._put(self.component_frfs, key, component_response_frf(cp)(f))
        return H

    def stress_model(self, fatigue_params: Mapping, mount_params: Mapping,
                     key: Optional[str] = None):
        """The stress model of :func:`fatigue_node.stress_sources.stress_model_from_params`
        (``key``: :func:`section_keys`'s ``stress`` and ``geometry``).
        """
        from fatigue_node.stress_sources import stress_model_from_params
        key = key or (_key({k: fatigue_params[k] for k in _STRESS_KEYS + (
            'equivalent_stress', 'stress_component')}) +
            _key({k: mount_params[k] for k in _GEOMETRY_KEYS}))
        model = self.stress.get(key)
        if model is None:
            model = self._put(self.stress, key,
                              stress_model_from_params(fatigue_params, mount_params))
        return model

    def sn_curve(self, fatigue_params: Mapping, key: Optional[str] = None):
        """``(SNCurve, n_ref)`` of a ``fatigue`` section (``key``: :func:`section_keys`'s
        ``sn``).
        """
        from fatigue_node.pipeline import sn_curve_from_params
        key = key or _key({k: fatigue_params[k] for k in _SN_KEYS})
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

    def grid(self, band_hz: Tuple[float, float]) -> np.ndarray:
        """:func:`frequency_grid` of a band, cached."""
        key = repr(tuple(float(v) for v in band_hz))
        f = self.grids.get(key)
        if f is None:
            f = self._put(self.grids, key, frequency_grid(band_hz))
        return f

    def vehicle_road(self, vehicle_params: Mapping, vkey: str, road, rkey: str,
                     f: np.ndarray) -> Dict[str, Any]:
        """The vehicle under the unit-roughness ``road`` (per vehicle, road geometry and grid):
        ``L`` (nf, m, r), the body channels' factors ``BL = H_body L`` (nf, 5, r) and ``BLt``
        (5, nf r), ``corners``, ``var_travel`` and ``var_tyre``, from the vehicle's modal
        decomposition applied to the road's factor
        (:meth:`suspension_sim.frf.ModalFRF.factor_response`; the body FRF itself,
        :meth:`body_frf`, only where a path needs it).
        """
        key = vkey + '|' + rkey + _grid_key(f)
        hit = self.vehicle_roads.get(key)
        if hit is None:
            from suspension_sim.frf import BODY_CHANNELS
            frf, corners, _ = self.vehicle_model(vehicle_params, vkey)
            L = self.input_factor(road, corners, f, rkey)
            Y = frf.factor_response(f, L)                          # (5 + 2c, nf, r)
            nb = len(BODY_CHANNELS)
            BLt = np.ascontiguousarray(Y[:nb]).reshape(nb, -1)
            var_ex = _variance_of_factor(f, Y[nb:])
            nc = len(corners)
            hit = self._put(self.vehicle_roads, key, {
                'L': L, 'BL': Y[:nb].transpose(1, 0, 2), 'corners': corners, 'BLt': BLt,
                'var_travel': var_ex[:nc], 'var_tyre': var_ex[nc:]})
        return hit

    def component_modal(self, cp, f: np.ndarray):
        """``(frf, resolvent)`` of the component's mount set (its mass, inertia and mounts,
        not its placement): ``frf`` the :class:`~suspension_sim.frf.ModalFRF` of
        :func:`~suspension_sim.frf.component_response_frf`, ``resolvent`` (n, nf) ``1 / (j w -
        lambda)`` (None when the model is not modal).
        """
        from suspension_sim.frf import component_response_frf
        mkey = _mount_set_key(cp)
        key = (mkey, _grid_key(f))
        hit = self.component_res.get(key)
        if hit is None:
            frf = self.component_modals.get(mkey)          # the decomposition, per mount set
            if frf is None:
                frf = self._put(self.component_modals, mkey, component_response_frf(cp))
            res = None
            if frf.modal:
                res = 1.0 / (2j * np.pi * f[None, :] - frf.eigenvalues[:, None])
            hit = self._put(self.component_res, key, (frf, res))
        return hit

    #: Placements of a mount set (same stress model, vehicle, road) evaluated directly
    #: before its quadratic forms are built (they cost a few direct placements; a mount set
    #: seen once, e.g. in an optimisation of the mounts, never pays for them).
    FORMS_AFTER = 4

    def placement_forms(self, cp, f, vr, modal, model, method, component, keys):
        """:func:`_placement_forms` of a mount set once it has had :attr:`FORMS_AFTER`
        placements (None before: those are evaluated directly).
        """
        key = (_mount_set_key(cp), keys, _grid_key(f), tuple(model.probe_names))
        hit = self.forms.get(key, 0)
        if isinstance(hit, int):
            if hit < self.FORMS_AFTER:
                self._put(self.forms, key, hit + 1)
                return None
            hit = self._put(self.forms, key, _placement_forms(cp, f, vr, modal, model.H,
                                                              method, component))
        return hit

    def affine_bases(self, cp, frf) -> Tuple[np.ndarray, np.ndarray]:
        """:func:`_affine_bases` of a mount set (``frf`` its :meth:`component_modal`'s)."""
        key = _mount_set_key(cp)
        hit = self.bases.get(key)
        if hit is None:
            hit = self._put(self.bases, key, _affine_bases(cp, frf))
        return hit

    def static_mounts(self, cp) -> Tuple[np.ndarray, np.ndarray]:
        """``(F0 (3N,) N, static deflections (3N,) m)`` of the gravity preload, per mount set:
        gravity acts as a pure heave of the body, whose transport to the CG has no lever
        arm (``T(cg) S (g, 0, 0) = (0, 0, g, 0, 0, 0)`` exactly), so the placement does not
        enter.
        """
        from suspension_sim.component import static_mount_forces
        key = _mount_set_key(cp)
        hit = self.statics.get(key)
        if hit is None:
            hit = self._put(self.statics, key, (static_mount_forces(cp).reshape(-1),
                                                _static_deflection(cp)))
        return hit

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


def _mount_set_key(cp) -> tuple:
    """What the component's state matrix depends on (not the placement)."""
    return (float(cp.mass), cp.inertia.tobytes(), cp.mount_offsets.tobytes(),
            cp.mount_stiffness.tobytes(), cp.mount_damping.tobytes(), float(cp.gravity),
            tuple(cp.mount_names))


def _grid_key(f: np.ndarray) -> str:
    return repr((float(f[0]), float(f[-1]), int(f.size), float(f[f.size // 2])))


def _section(params, name: str) -> Mapping:
    try:
        return params[name]
    except (KeyError, TypeError):
        raise ParameterError(name, f'a {name} parameter section', 'missing') from None


def stress_spectra(params, coupled: bool = False, cache: Optional[SpectralCache] = None,
                   f_hz: Optional[np.ndarray] = None, factors: bool = True,
                   keys: Optional[Mapping[str, str]] = None) -> Dict[str, Any]:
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
    factors : bool
        Also return the factors ``force_frf``, ``input_factor`` and ``stress_factor`` (the
        one-way path does not need them for the PSDs: :func:`evaluate_spectral` asks without).
    keys : mapping, optional
        :func:`section_keys` of ``params`` (computed here when not given; a study evaluator
        computes them once for all its placements).

    Returns
    -------
    dict
        ``f`` (nf,) Hz; ``force_frf`` (nf, 3N, m) N/m; ``input_factor`` (nf, m, 2) (``S_Z =
        L L^H``, m^2/Hz); ``stress_factor`` (nf, P, 3, 2) (``S_s = K K^H``, Pa^2/Hz) (these
        three with ``factors``); ``G_eq`` (nf, P) Pa^2/Hz; ``moments`` (its spectral moments
        ``{0, 1, 2, 4}``, (P,) each); ``band_upper_hz`` (99 % of every probe's variance
        below it); ``mean`` (P,) Pa; ``static_tensor`` (P, 3) Pa;
        ``probe_names``; ``stress_model``; ``component`` (ComponentParams); ``road``
        (RoadSpectrum); ``corners``; the response variances ``var_point_acc``,
        ``var_point_disp`` (the component CG's body point, vertical; m^2/s^4, m^2),
        ``var_travel`` (per corner, m^2), ``var_tyre`` (per corner, N^2), and one-way only
        (None coupled) ``var_deflection`` (3N, m^2), ``static_deflection`` (3N, m),
        ``var_component_acc`` (3, m^2/s^4).
    """
    cache = cache if cache is not None else SpectralCache()
    keys = section_keys(params) if keys is None else keys
    road, f, ckey, key = _spectra_key(params, coupled, cache, f_hz, keys)
    base = cache.spectra.get(key)
    if base is None or (factors and 'stress_factor' not in base):
        from msg_tools.blas import one_blas_thread
        # small matrix products: one BLAS thread is faster than several on a shared machine,
        # and rounds alike whoever calls (the study's tasks, optimize, a script)
        with one_blas_thread():
            base = cache._put(cache.spectra, key, _unit_spectra(
                params, coupled, cache, f, _unit_road(cache, road, keys['road']), keys, ckey,
                factors))
    return _scaled(base, road)


def _stress_spectra_many(items, coupled: bool, cache: SpectralCache) -> List[Dict[str, Any]]:
    """:func:`stress_spectra` (``factors=False``) of several configurations ``(params,
    keys)``: the ones not cached and on the usual one-way modal route computed together
    (:func:`_unit_spectra`'s ``defer``, :func:`_finish_many`); the same spectra.
    """
    from msg_tools.blas import one_blas_thread
    bases, jobs = [], []
    with one_blas_thread():
        for params, keys in items:
            road, f, ckey, key = _spectra_key(params, coupled, cache, None, keys)
            base = cache.spectra.get(key)
            if base is None:
                base = cache._put(cache.spectra, key, _unit_spectra(
                    params, coupled, cache, f, _unit_road(cache, road, keys['road']), keys,
                    ckey, False, defer=jobs))
            bases.append((base, road))
        if jobs:
            _finish_many(cache, jobs)
    return [_scaled(base, road) for base, road in bases]


def _spectra_key(params, coupled, cache, f_hz, keys):
    """``(road, f, component key, spectra key)`` of a configuration (the sections checked)."""
    road_p, mount_p = _section(params, 'road_profile'), _section(params, 'mount_force')
    for name in ('vehicle_sim', 'fatigue'):
        _section(params, name)
    rkey = keys['road']
    road = cache.road(road_p, rkey + repr((road_p['road_class'], road_p['gd_n0'])))
    f = cache.grid(road.band_hz) if f_hz is None else np.asarray(f_hz, dtype=float)
    ckey = keys['mounts'] + _placement_key(mount_p)
    key = '|'.join((ckey, keys['stress'], rkey, str(bool(coupled)), _grid_key(f)))
    return road, f, ckey, key


def _unit_road(cache: SpectralCache, road, rkey: str):
    """``road`` with ``Gd(n0) = 1 m^3`` (per road geometry ``rkey``, cached)."""
    import dataclasses
    unit = cache.roads.get(rkey + '|unit')
    if unit is None:
        unit = cache._put(cache.roads, rkey + '|unit', dataclasses.replace(road, gd_n0=1.0))
    return unit


def _unit_spectra(params, coupled, cache, f, road, keys, ckey,
                  factors=True, defer: Optional[list] = None) -> Dict[str, Any]:
    """:func:`stress_spectra` for ``road`` (whose ``Gd(n0)`` is 1 m^3).

    One-way with a modal component model (the usual case): every response is a linear
    combination of the component's modal coordinates driven by the body channels, ``X =
    diag(1 / (j w - lambda)) V^-1 B (H_body L)``, with ``H_body L`` once per vehicle and road,
    ``V``, ``lambda`` once per mount set, ``V^-1 B`` per placement (:func:`_one_way_modal`);
    otherwise (coupled, a non-modal component) the frequency responses are formed.

    ``defer``: a list collecting the configurations of that usual case (quasi-static
    stresses, an equivalent stress from the forces' cross-spectra, no factors asked) instead
    of computing their forces, PSDs, variances, moments and band here: :func:`_finish_many`
    computes them for the whole list at once and fills in the returned dicts.
    """
    from fatigue_node.spectral_stress import (equivalent_psd_from_factor,
                                              equivalent_psd_from_force_weights,
                                              force_psd_weights, max_normal_plane,
                                              normal_stress_psd_from_factor, static_equivalent,
                                              static_tensor, stress_factor,
                                              stress_factor_from_force_factor)
    from suspension_sim.component import mount_force_channels
    from suspension_sim.frf import coupled_force_frf

    veh_p, mount_p, fat_p = params['vehicle_sim'], params['mount_force'], params['fatigue']
    vkey, rkey, skey = keys['vehicle'], keys['road'], keys['stress']
    cp = cache.component(mount_p, veh_p, ckey, keys['mounts'])
    vr = cache.vehicle_road(veh_p, vkey, road, rkey, f)
    L, corners = vr['L'], vr['corners']

    def body():                     # the body FRF (nf, 5, m), for the paths that form FRFs
        return cache.body_frf(veh_p, f, vkey)[0]
    n3 = 3 * cp.n_mounts
    out: Dict[str, Any] = {'var_deflection': None, 'static_deflection': None,
                           'var_component_acc': None}
    model = cache.stress_model(fat_p, mount_p, skey + keys['geometry'])
    channels = tuple(mount_force_channels(cp.mount_names)[1:])
    if tuple(model.force_channels) != channels:
        model = model.for_channels(channels)
    method, component = fat_p['equivalent_stress'], fat_p['stress_component']
    # a dynamic stress model (fatigue.stress_dynamics: modal) gives its stress per harmonic
    # force at each frequency; the static mean is its quasi-static H on the preload
    dynamic = getattr(model, 'stress_dynamics', 'quasi_static') != 'quasi_static' and \
        hasattr(model, 'frequency_response')
    Hs = model.frequency_response(f) if dynamic else model.H
    if coupled:
        if veh_p['model'] != 'full_car':
            raise ParameterError('vehicle_sim.model', 'full_car with the coupled model',
                                 veh_p['model'])
        modal = None
    else:
        modal = cache.component_modal(cp, f)
        if modal[1] is None:
            modal = None
    K = G_eq = None
    forms = None
    if modal is not None and not (dynamic or factors or method == 'max_abs_principal'):
        forms = cache.placement_forms(cp, f, vr, modal, model, method, component,
                                      (skey, vkey, rkey))
    if forms is not None:
        # a further placement of a mount set seen before: quadratic forms in (1, x, y, z)
        c = np.concatenate([[1.0], np.asarray(cp.cg, dtype=float)])
        w = np.array([fa * c[a] * c[b] for a, b, fa in _PAIRS])
        out['var_deflection'] = w @ forms['defl']
        out['var_component_acc'] = w @ forms['acc']
        out['static_deflection'] = cache.static_mounts(cp)[1]
        G_eq = (w @ forms['G']).reshape(f.size, -1)
    elif modal is not None:
        bases = cache.affine_bases(cp, modal[0])
        out['static_deflection'] = cache.static_mounts(cp)[1]
        if not (dynamic or factors or method == 'max_abs_principal'):
            # the PSD from the forces' cross-spectra, the weights once per model
            wkey = (skey, keys['geometry'], tuple(model.force_channels), method, component)
            W = cache.psd_weights.get(wkey)
            if W is None:
                W = cache._put(cache.psd_weights, wkey,
                               force_psd_weights(model.H, method, component))
        if defer is not None and not (dynamic or factors or method == 'max_abs_principal'):
            defer.append({'out': out, 'cg': np.asarray(cp.cg, dtype=float), 'n3': n3,
                          'group': (_mount_set_key(cp), wkey, vkey, rkey, _grid_key(f)),
                          'shared': (f, vr, modal, bases, W)})
            G_eq = _DEFERRED
        else:
            FL, defl, acc = _one_way_modal(cp, f, vr, modal, bases)
            w = _grid_weights(cache, f)['trapezoid']
            out['var_deflection'] = _variance_of_factor(f, defl, w)
            out['var_component_acc'] = _variance_of_factor(f, acc, w)
            if dynamic or factors or method == 'max_abs_principal':
                K = stress_factor_from_force_factor(Hs, FL)
            else:
                G_eq = equivalent_psd_from_force_weights(W, FL).T
        if factors:
            out['force_frf'] = cache.component_frf(cp, ckey, f)[:, :n3] @ body()
    else:
        if coupled:
            HF = coupled_force_frf(veh_p, cp)(f)
        else:
            H_body = body()
            Hc = cache.component_frf(cp, ckey, f) @ H_body              # (nf, 6N+3, m)
            HF = Hc[:, :n3]
            out['var_deflection'] = _variance(f, Hc[:, n3:2 * n3], L)
            out['static_deflection'] = _static_deflection(cp)
            out['var_component_acc'] = _variance(
                f, _component_acc(cp, f, H_body, Hc[:, 2 * n3:]), L)
        K = stress_factor(Hs, HF, L)
        out['force_frf'] = HF
    F0 = cache.static_mounts(cp)[0]
    mkey = (skey, _mount_set_key(cp), tuple(model.probe_names))
    statics = cache.means.get(mkey)
    if statics is None:
        s0 = static_tensor(model.H, F0)
        statics = cache._put(cache.means, mkey, (s0, None if method == 'max_abs_principal'
                                                 else static_equivalent(model.H, F0, method,
                                                                        component)))
    s0 = statics[0]
    if method == 'max_abs_principal':
        # the critical plane of maximum normal-stress variance (docs/spectral.md)
        a = max_normal_plane(K, f)
        G_eq = normal_stress_psd_from_factor(K, a)
        mean = np.einsum('pa,pa->p', a, s0)
    else:
        if G_eq is None:
            G_eq = equivalent_psd_from_factor(K, method, component)
        mean = statics[1]
    if factors:
        out.update({'input_factor': L, 'stress_factor': K})
    BL = vr['BL']
    x, y = float(cp.cg[0]), float(cp.cg[1])
    # the body point's vertical acceleration per unit road (nf, r): |.|^2 summed over r,
    # integrated with the trapezoid weights (acceleration) and those over (2 pi f)^4
    # (displacement, a / (j w)^2)
    a_pt = np.ascontiguousarray(BL[:, 0] - x * BL[:, 1] + y * BL[:, 2]).view(np.float64)
    gw = _grid_weights(cache, f)
    p_pt = np.einsum('fk,fk->f', a_pt, a_pt)
    later = G_eq is _DEFERRED                   # G_eq, moments, band: _finish_many's
    out.update({'f': f, 'G_eq': None if later else G_eq, 'mean': mean, 'static_tensor': s0,
                'moments': None if later else _moments(cache, f, G_eq),
                'band_upper_hz': None if later else _band_upper(f, G_eq),
                'probe_names': model.probe_names,
                'stress_model': model, 'component': cp, 'road': road, 'corners': corners,
                'var_point_acc': float(gw['trapezoid'] @ p_pt),
                'var_point_disp': float(gw['displacement'] @ p_pt),
                'var_travel': vr['var_travel'], 'var_tyre': vr['var_tyre']})
    return out


#: :func:`_unit_spectra`'s placeholder of a deferred configuration's PSD.
_DEFERRED = object()


def _finish_many(cache: SpectralCache, jobs: list) -> None:
    """Complete the configurations :func:`_unit_spectra` deferred: per group (one mount set,
    stress model, vehicle, road and grid) the one-way modal factors of every placement in one
    product (:func:`_one_way_modal`'s, the CG's affine bases combined per placement), the
    deflection and acceleration variances, the forces' cross-spectra and the equivalent
    stress PSDs (:func:`fatigue_node.spectral_stress.equivalent_psd_from_force_weights`'s),
    their moments and band, all placements at once. Fills in each job's ``out``.
    """
    groups: Dict[tuple, list] = {}
    for job in jobs:
        groups.setdefault(job['group'], []).append(job)
    for members in groups.values():
        f, vr, (frf, res), (VB, base), W = members[0]['shared']
        n3 = members[0]['n3']
        nf, r = f.size, vr['BL'].shape[2]
        k = len(members)
        c = np.ones((k, 4))
        c[:, 1:] = [job['cg'] for job in members]
        n = VB.shape[1]
        Bm = (c @ VB.reshape(4, -1)).reshape(k * n, -1)                 # (k n, 5)
        X = (Bm @ vr['BLt']).reshape(k, n, nf * r)
        X *= np.repeat(res, r, axis=1)[None]                            # (n, nf r)
        Xn = np.ascontiguousarray(X.transpose(1, 0, 2)).reshape(n, k * nf * r)
        Y = (frf.modal_output_matrix @ Xn).reshape(-1, k, nf, r)         # (6N+3, k, nf, r)
        ba = (c @ base.reshape(4, -1)).reshape(k * 3, 3)                  # body -> CG acc
        acc = (np.repeat(2j * np.pi * f, r) * Y[2 * n3:].reshape(3, k, nf * r) + (
            ba @ vr['BLt'][:3]).reshape(k, 3, nf * r).transpose(1, 0, 2)).reshape(3, k, nf, r)
        gw = _grid_weights(cache, f)
        wr = np.repeat(gw['trapezoid'], 2 * r)

        def variances(Z):           # (q, k, nf, r) complex -> (q, k)
            V = np.ascontiguousarray(Z).view(np.float64).reshape(Z.shape[0], k, -1)
            return (V * V) @ wr
        var_d, var_a = variances(Y[n3:2 * n3]), variances(acc)
        # forces (F, k, nf, r) -> real and imaginary parts of the columns as rows (F, k, 2r,
        # nf), the upper triangle of Re S_F per placement, the PSDs (P, k, nf)
        F = n3
        A = np.ascontiguousarray(np.ascontiguousarray(Y[:n3]).view(np.float64).reshape(
            F, k, nf, 2 * r).transpose(0, 1, 3, 2))
        S = np.empty((F * (F + 1) // 2, k, nf))
        o = 0
        for j in range(F):
            np.einsum('bcf,jbcf->jbf', A[j], A[j:], out=S[o:o + F - j])
            o += F - j
        G = np.ascontiguousarray((W @ S.reshape(S.shape[0], -1)).reshape(-1, k, nf).transpose(
            1, 0, 2))                                                    # (k, P, nf)
        P = G.shape[1]
        mom = G.reshape(k * P, nf) @ gw['moments'].T                     # (k P, 4)
        band = _band_rows(f, G.reshape(k * P, nf))
        for i, job in enumerate(members):
            out = job['out']
            rows = slice(i * P, (i + 1) * P)
            b = band[rows]
            b = b[~np.isnan(b)]
            out.update({'var_deflection': var_d[:, i], 'var_component_acc': var_a[:, i],
                        'G_eq': G[i].T,
                        'moments': {j: mom[rows, q] for q, j in enumerate((0, 1, 2, 4))},
                        'band_upper_hz': float(b.max()) if b.size else None})


#: The pairs ``(a, b, factor)`` of the quadratic forms in ``c = (1, x, y, z)``: ``sum factor
#: c_a c_b F_ab`` over ``a <= b`` (off-diagonal terms twice).
_PAIRS = tuple((a, b, 1.0 if a == b else 2.0) for a in range(4) for b in range(a, 4))


def _placement_forms(cp, f, vr, modal, H, method, component) -> Dict[str, np.ndarray]:
    """Every one-way PSD and variance of a mount set as quadratic forms of its CG ``(x, y,
    z)``.

    The component's input matrix is affine in the CG (:func:`suspension_sim.frf.
    component_input_matrix`: ``B(cg) = B_0 + x B_x + y B_y + z B_z``, exactly, its entries
    being the CG's coordinates), so every factor is ``K(cg) = sum_a c_a K_a``, ``c = (1, x, y,
    z)``, and every PSD ``sum |K|^2 = sum_ab c_a c_b Re(K_a K_b^H)``: ten terms per PSD
    (:data:`_PAIRS`), computed once per mount set, stress model, vehicle and road; a placement
    then costs ten products. Returns ``G`` (10, nf P) (the equivalent stress PSD's terms),
    ``defl`` (10, 3N) and ``acc`` (10, 3) (the variances' terms).
    """
    import dataclasses

    from fatigue_node.spectral_stress import VON_MISES_CHOLESKY
    from fatigue_node.stress import STRESS_COMPONENTS
    from suspension_sim.component import body_input_matrix, transport
    from suspension_sim.frf import component_input_matrix
    H = np.asarray(H, dtype=float)
    if method == 'component':
        Hq = H[:, STRESS_COMPONENTS.index(component)][:, None]
    else:
        Hq = np.einsum('ab,pbf->paf', VON_MISES_CHOLESKY, H)
    P, q, F = Hq.shape
    Hq = Hq.reshape(P * q, F)
    nf = f.size
    frf, res = modal
    r = vr['BL'].shape[2]
    # the four bases at once: B_0 (CG at the origin, with gravity) and B_x, B_y, B_z
    B0 = component_input_matrix(dataclasses.replace(cp, cg=np.zeros(3)))
    base0 = (transport(np.zeros(3)) @ body_input_matrix())[:3]
    Bs, bases = [B0], [base0]
    for i in range(3):
        e = np.zeros(3)
        e[i] = 1.0
        Bs.append(component_input_matrix(dataclasses.replace(cp, cg=e)) - B0)
        bases.append((transport(e) @ body_input_matrix())[:3] - base0)
    Vinv = frf.eigenvector_inverse
    n = Vinv.shape[0]
    Bm = np.concatenate([Vinv @ B for B in Bs])                        # (4 n, 5)
    X = (Bm @ vr['BLt']).reshape(4, n, nf, r) * res[None, :, :, None]
    Y = (frf.modal_output_matrix @ X.transpose(1, 0, 2, 3).reshape(n, -1)).reshape(
        -1, 4, nf, r)                                                  # (6N+3, 4, nf, r)
    n3 = 3 * cp.n_mounts
    # stresses: real and imaginary parts of the r columns as rows, (F, 4, 2r, nf)
    FLv = np.ascontiguousarray(np.ascontiguousarray(Y[:n3]).view(np.float64).reshape(
        F, 4, nf, 2 * r).transpose(0, 1, 3, 2))
    K = (Hq @ FLv.reshape(F, -1)).reshape(P, q, 4, 2 * r, nf)
    Ks = [np.ascontiguousarray(K[:, :, a]).reshape(P, -1, nf) for a in range(4)]
    G = np.stack([(Ks[a] * Ks[b]).sum(axis=1).T.reshape(-1) for a, b, _ in _PAIRS])
    jw = 2j * np.pi * f

    def parts(Z):                   # (m, nf, r) complex -> (m, 2r, nf) real
        return np.ascontiguousarray(np.ascontiguousarray(Z).view(np.float64).transpose(0, 2, 1))
    Ds = [parts(Y[n3:2 * n3, a]) for a in range(4)]
    As = [parts(jw[None, :, None] * Y[2 * n3:, a] + (bases[a] @ vr['BLt'][:3]).reshape(3, nf, r))
          for a in range(4)]
    w = _trapezoid_weights(f)
    defl = np.stack([(Ds[a] * Ds[b]).sum(axis=1) @ w for a, b, _ in _PAIRS])
    acc = np.stack([(As[a] * As[b]).sum(axis=1) @ w for a, b, _ in _PAIRS])
    return {'G': G, 'defl': defl, 'acc': acc}


def _affine_bases(cp, frf) -> Tuple[np.ndarray, np.ndarray]:
    """The placement's part of the one-way model as affine functions of the CG ``c = (1, x,
    y, z)``: ``V^-1 B(cg) = sum_a c_a VB[a]`` (4, n, 5) (:func:`suspension_sim.frf.
    component_input_matrix` is affine in the CG, exactly: :func:`_placement_forms`) and the
    body-acceleration-to-CG-acceleration rows ``T(cg)[:3] S = sum_a c_a base[a]`` (4, 3, 3),
    per mount set (the placement then costs a sum of four small matrices).
    """
    import dataclasses

    from suspension_sim.component import body_input_matrix, transport
    from suspension_sim.frf import component_input_matrix
    S = body_input_matrix()
    B0 = component_input_matrix(dataclasses.replace(cp, cg=np.zeros(3)))
    a0 = (transport(np.zeros(3)) @ S)[:3]
    Bs, bases = [B0], [a0]
    for i in range(3):
        e = np.zeros(3)
        e[i] = 1.0
        Bs.append(component_input_matrix(dataclasses.replace(cp, cg=e)) - B0)
        bases.append((transport(e) @ S)[:3] - a0)
    return frf.eigenvector_inverse @ np.stack(Bs), np.stack(bases)


def _one_way_modal(cp, f, vr, modal, bases=None):
    """Factors (rows, nf, r) of the mount forces (3N), the dynamic mount deflections (3N)
    and the component CG's absolute acceleration (3) under the unit road, one-way, from the
    component's modal decomposition: ``X = R (V^-1 B) (H_body L)`` (n, nf, r) and ``Y = C V
    X`` (:func:`suspension_sim.frf.component_response_frf`'s outputs). ``bases``:
    :func:`_affine_bases` of the mount set (computed when not given).
    """
    frf, res = modal
    nf, r = f.size, vr['BL'].shape[2]
    VB, base = _affine_bases(cp, frf) if bases is None else bases
    x, y, z = (float(v) for v in cp.cg)
    Bm = VB[0] + x * VB[1] + y * VB[2] + z * VB[3]                   # (n, 5)
    X = (Bm @ vr['BLt']).reshape(-1, nf, r)
    X *= res[:, :, None]
    Y = (frf.modal_output_matrix @ X.reshape(X.shape[0], -1)).reshape(-1, nf, r)
    n3 = 3 * cp.n_mounts
    ba = base[0] + x * base[1] + y * base[2] + z * base[3]          # body acc -> CG acc
    acc = (2j * np.pi * f)[None, :, None] * Y[2 * n3:] + (ba @ vr['BLt'][:3]).reshape(3, nf, r)
    return Y[:n3], Y[n3:2 * n3], acc


_SCALED_VARIANCES = ('var_deflection', 'var_component_acc', 'var_point_acc', 'var_point_disp',
                     'var_travel', 'var_tyre', 'G_eq')


def _scaled(base: Dict[str, Any], road) -> Dict[str, Any]:
    """The unit-roughness spectra ``base`` for ``road``'s ``Gd(n0)`` (every PSD, moment and
    variance times ``Gd(n0)``, every factor times its root).
    """
    g = road.gd_n0
    out = dict(base)
    for k in _SCALED_VARIANCES:
        if out[k] is not None:
            out[k] = out[k] * g
    out['moments'] = {j: v * g for j, v in base['moments'].items()}
    out['damage_memo'] = base.setdefault('damage_memo', {})     # shared by the road classes
    r = math.sqrt(g)
    for k in ('input_factor', 'stress_factor'):
        if k in base:
            out[k] = base[k] * r
    out['road'] = road
    return out


def _trapezoid_weights(f: np.ndarray) -> np.ndarray:
    """Weights ``w`` (nf,) with ``w @ y = np.trapezoid(y, f)``."""
    w = np.zeros(f.size)
    d = np.diff(f)
    w[:-1] += 0.5 * d
    w[1:] += 0.5 * d
    return w


def _grid_weights(cache: SpectralCache, f: np.ndarray) -> Dict[str, np.ndarray]:
    """Integration weights of a grid (cached per grid): ``trapezoid`` (nf,) (``w @ y =
    np.trapezoid(y, f)``), ``moments`` (4, nf) (times ``f^j``, ``j = 0, 1, 2, 4``) and
    ``displacement`` (nf,) (over ``(2 pi f)^4``: the variance of ``a / (j w)^2``).
    """
    key = _grid_key(f)
    hit = cache.moment_weights.get(key)
    if hit is None:
        w = _trapezoid_weights(f)
        hit = cache._put(cache.moment_weights, key, {
            'trapezoid': w, 'moments': np.stack([w * f ** j for j in (0, 1, 2, 4)]),
            'displacement': w / (2.0 * np.pi * f) ** 4})
    return hit


def _moments(cache: SpectralCache, f: np.ndarray, G: np.ndarray) -> Dict[int, np.ndarray]:
    """:func:`fatigue_node.spectral.spectral_moments` (orders 0, 1, 2, 4) of the columns of
    ``G`` (nf, P) as one product with the trapezoid weights times ``f^j`` (cached per grid).
    """
    M = _grid_weights(cache, f)['moments'] @ G
    return {j: M[i] for i, j in enumerate((0, 1, 2, 4))}


def _variance_of_factor(f: np.ndarray, Y: np.ndarray,
                        w: Optional[np.ndarray] = None) -> np.ndarray:
    """Variances (q,) of outputs with factors ``Y`` (q, nf, r) (``S_y = Y Y^H``); ``w`` the
    grid's trapezoid weights (:func:`_trapezoid_weights`, computed when not given).
    """
    w = _trapezoid_weights(f) if w is None else w
    q, nf, r = Y.shape
    V = np.ascontiguousarray(Y, dtype=complex).view(np.float64).reshape(q, nf * 2 * r)
    return (V * V) @ np.repeat(w, 2 * r)


def _variance(f: np.ndarray, H: np.ndarray, L: np.ndarray) -> np.ndarray:
    """Variances of outputs ``Y = H Z`` (H (nf, q, m)) under ``S_Z = L L^H``: (q,)."""
    K = H @ L
    G = np.sum(K.real ** 2 + K.imag ** 2, axis=-1)
    return np.trapezoid(G, f, axis=0)


def _band_upper(f: np.ndarray, G: np.ndarray, energy: float = 0.99) -> Optional[float]:
    """Frequency below which ``energy`` of each PSD column's variance lies; largest [Hz]."""
    b = _band_rows(f, G.T, energy)
    b = b[~np.isnan(b)]
    return float(b.max()) if b.size else None


def _band_rows(f: np.ndarray, Gt: np.ndarray, energy: float = 0.99) -> np.ndarray:
    """Per row of ``Gt`` (q, nf) the frequency [Hz] below which ``energy`` of its variance
    (trapezoid) lies; nan for a row without variance. Along the rows (contiguous for a
    (q, nf) array; each row's cumulative sum is the same sequence of operations whatever
    the layout).
    """
    cum = np.empty(Gt.shape)
    cum[:, 0] = 0.0
    inc = Gt[:, 1:] + Gt[:, :-1]
    inc *= 0.5 * np.diff(f)
    np.cumsum(inc, axis=1, out=cum[:, 1:])
    total = cum[:, -1]
    ok = total > 0
    out = np.full(Gt.shape[0], np.nan)
    if ok.any():
        c = cum[ok] if not ok.all() else cum
        out[ok] = f[np.argmax(c >= energy * total[ok][:, None], axis=1)]
    return out


def evaluate_spectral(params, placement=None, mount=None, coupled: bool = False,
                      method: str = DEFAULT_SPECTRAL_METHOD,
                      methods: Sequence[str] = ('dirlik', 'tovo_benasciutti', 'zhao_baker',
                                                'narrow_band'),
                      cache: Optional[SpectralCache] = None,
                      duration_s: Optional[float] = None,
                      keys: Optional[Mapping[str, str]] = None) -> Dict[str, Any]:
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
    keys : mapping, optional
        :func:`section_keys` of ``params`` (a study evaluator computes them once per
        parameter set; computed here when not given).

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
    return evaluate_spectral_many([(params, placement, mount)], coupled, method, methods,
                                  cache, duration_s, keys)[0]


def evaluate_spectral_many(configs: Sequence[Tuple[Any, Any, Any]], coupled: bool = False,
                           method: str = DEFAULT_SPECTRAL_METHOD,
                           methods: Sequence[str] = ('dirlik', 'tovo_benasciutti',
                                                     'zhao_baker', 'narrow_band'),
                           cache: Optional[SpectralCache] = None,
                           duration_s: Optional[float] = None,
                           keys: Optional[Mapping[str, str]] = None) -> List[Dict[str, Any]]:
    """:func:`evaluate_spectral` of several configurations at once: the same rows, in order.

    Parameters
    ----------
    configs : sequence of (params, placement, mount)
        As :func:`evaluate_spectral`'s first three arguments.
    coupled, method, methods, cache, duration_s
        As :func:`evaluate_spectral`.
    keys : mapping, optional
        :func:`section_keys`, shared by every configuration (their parameters equal but for
        the placement, as a study evaluator's); computed per configuration when not given.

    Returns
    -------
    list of dict
        One row per configuration. The spectra are computed per configuration; the
        closed-form damages of every configuration's probes in one vectorised evaluation
        (:func:`_worst_scaled_many`), whose cost is then shared.
    """
    from fatigue_node.spectral import SPECTRAL_METHODS, closed_form_applies

    methods = tuple(methods)
    for m in methods:
        if m not in SPECTRAL_METHODS:
            raise ParameterError('spectral_method', 'one of ' + ', '.join(SPECTRAL_METHODS), m)
    if method not in methods:
        raise ParameterError('spectral_method', 'one of the methods evaluated (' +
                             ', '.join(methods) + ')', method)
    cache = cache if cache is not None else SpectralCache()
    prepared = []
    ks = [section_keys(params) if keys is None else keys for params, _, _ in configs]
    sps = _stress_spectra_many([(c[0], k) for c, k in zip(configs, ks)], coupled, cache)
    for (params, placement, mount), k, sp in zip(configs, ks, sps):
        road_p = params['road_profile']
        T = float(road_p['duration'] if duration_s is None else duration_s)
        if not (T > 0 and math.isfinite(T)):
            raise ParameterError('road_profile.duration', 'a record length > 0 s for the '
                                 'spectral damage', T)
        sn, n_ref = cache.sn_curve(params['fatigue'], k['sn'])
        prepared.append((params, placement, mount, k, sp, sn, n_ref, T))
    closed = [i for i, c in enumerate(prepared) if closed_form_applies(c[5])]
    worst: Dict[int, tuple] = dict(zip(closed, _worst_scaled_many(
        [(prepared[i][4], prepared[i][5], prepared[i][7]) for i in closed], method, methods)))
    rows = []
    for i, (params, placement, mount, k, sp, sn, n_ref, T) in enumerate(prepared):
        hit = worst.get(i)
        if hit is None:
            hit = _worst_screened(sp['moments'], sp['mean'], sn, T, method, methods)
        rows.append(_spectral_row(params, placement, mount, coupled, method, cache, k, sp,
                                  sn, n_ref, T, *hit))
    return rows


def _spectral_row(params, placement, mount, coupled, method, cache, keys, sp, sn, n_ref, T,
                  worst, D, by_method) -> Dict[str, Any]:
    """:func:`evaluate_spectral`'s row of a configuration from its spectra and worst probe."""
    from fatigue_node import margins as mg
    from fatigue_node.miner import life_from_damage
    from fatigue_node.plate_fe import natural_frequency_warning
    from fatigue_node.spectral import expected_max_amplitude
    from suspension_sim.vehicle import TYRE_PULL_WARN_FRACTION

    road_p = params['road_profile']
    mean, M = sp['mean'], sp['moments']
    names = sp['probe_names']
    mw = {j: float(M[j][worst]) for j in M}
    speed = float(road_p['speed_kmh'])
    life = life_from_damage(D, T, speed)
    peak = expected_max_amplitude(mw, T)
    smax = float(sn.equivalent_amplitude(peak, float(mean[worst])))
    knee = sn.knee_amplitude
    # validity flags (the time domain's, estimated from the spectra)
    validity = {'sn_extrapolation': mg.sn_extrapolation_flag(sn, smax)}
    f1 = getattr(sp['stress_model'], 'natural_frequency_hz', None)
    band = sp['band_upper_hz']
    warning = None if band is None else natural_frequency_warning(f1, band)
    quasi_static_check = {'natural_frequency_hz': f1, 'stress_band_upper_hz': band,
                          'warning': warning}
    if hasattr(sp['stress_model'], 'dynamics_check'):      # a dynamic stress model's own check
        quasi_static_check.update(sp['stress_model'].dynamics_check(band))
    rms_acc = math.sqrt(sp['var_point_acc'])
    rms_disp = math.sqrt(sp['var_point_disp'])
    travel = 3.0 * math.sqrt(float(np.max(sp['var_travel'])))
    static = cache.static_tyre_loads(params['vehicle_sim'], keys['vehicle'])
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


def _worst_scaled_many(items, method, methods):
    """Worst probe, its damage and ``{method: damage or None}`` of several configurations
    ``(spectra, sn, T)`` for closed-form curves (:func:`_pick_worst`), every probe evaluated
    by :func:`fatigue_node.spectral.spectral_damage_vectors` (FLife's formulas on arrays):
    those the memo does not serve together, one call over all their probes per S-N curve and
    duration (each probe's damage is its own elementwise formula: the same numbers as one
    call per configuration, at the cost of one).

    The memo reuses another road class of the same spectra: every PSD scales with ``Gd(n0)``
    and the static mean does not, so for a power law each closed form scales as ``(Gd /
    Gd_0)^(k/2)`` (the mean-stress factor is amplitude-free, the bandwidth parameters
    scale-free) and the worst probe is the same. Used only when no probe changes between
    "constant" and "varying" (the absolute rms threshold of
    :func:`fatigue_node.spectral.spectral_applicability`) and the scaled damage stays finite;
    otherwise, and for the first class, evaluated.
    """
    from fatigue_node.spectral import (NEGLIGIBLE_RMS_FRACTION, NEGLIGIBLE_RMS_PA,
                                       spectral_damage_vectors)
    if not items:
        return []
    out: list = [None] * len(items)
    groups: Dict[tuple, list] = {}
    # the probes above the negligible rms (spectral_applicability's test), of every item at
    # once, then per item
    m0 = np.concatenate([sp['moments'][0] for sp, _, _ in items])
    with np.errstate(invalid='ignore'):
        louds = np.sqrt(np.where(m0 > 0, m0, 0.0)) > np.maximum(
            NEGLIGIBLE_RMS_PA, NEGLIGIBLE_RMS_FRACTION * np.abs(
                np.concatenate([sp['mean'] for sp, _, _ in items])))
    o = 0
    for i, (sp, sn, T) in enumerate(items):
        n = sp['mean'].size
        loud = louds[o:o + n]
        o += n
        memo = sp.get('damage_memo')
        gd = float(sp['road'].gd_n0)
        key = (sn.material, sn.mean_stress, sn.compressive_mean_benefit, float(sn.k),
               float(T), method, tuple(methods))
        hit = memo.get(key) if memo is not None else None
        if hit is not None and np.array_equal(hit[1], loud):
            gd0, _, worst, D0, by0 = hit
            scale = (gd / gd0) ** (0.5 * sn.k)
            D = D0 * scale
            if math.isfinite(D) or not math.isfinite(D0):
                out[i] = (worst, D, {m: (None if v is None else v * scale)
                                     for m, v in by0.items()})
                continue
        groups.setdefault(key, []).append((i, memo, gd, loud))
    for key, members in groups.items():
        sp0, sn, T = items[members[0][0]]
        Ms = [items[i][0]['moments'] for i, *_ in members]
        means = [items[i][0]['mean'] for i, *_ in members]
        if len(members) == 1:
            Mc, meanc = Ms[0], means[0]
        else:
            Mc = {j: np.concatenate([M[j] for M in Ms]) for j in Ms[0]}
            meanc = np.concatenate(means)
        dam = spectral_damage_vectors(Mc, T, sn, meanc, tuple(dict.fromkeys(methods)))
        sizes = {mean.size for mean in means}
        fast = None
        if len(sizes) == 1:         # one largest finite damage per item: no tie, no nan
            prim = dam[method].reshape(len(members), -1)
            arg = np.argmax(prim, axis=1)
            best = prim[np.arange(len(members)), arg]
            if not np.isnan(prim).any() and np.all((prim == best[:, None]).sum(axis=1) == 1):
                n = prim.shape[1]
                at = arg + n * np.arange(len(members))
                vals = {m: dam[m][at].tolist() for m in methods}
                fast = [(int(w), float(best[q]), {m: (None if math.isnan(vals[m][q]) else
                                                      vals[m][q]) for m in methods})
                        for q, w in enumerate(arg)]
        o = 0
        for q, ((i, memo, gd, loud), M, mean) in enumerate(zip(members, Ms, means)):
            n = mean.size
            if fast is not None:
                res = out[i] = fast[q]
            else:
                part = {m: v[o:o + n] for m, v in dam.items()}
                res = out[i] = _pick_worst(part, M, mean, sn, T, method, methods)
            o += n
            if memo is not None and len(memo) < 64:
                memo[key] = (gd, loud) + res
    return out


def _pick_worst(dam, M, mean, sn, T, method, methods):
    """The worst probe of one configuration from its probes' damages ``dam`` ``{method:
    (P,)}``: the largest finite damage of ``method`` (ties: the first in decreasing
    narrow-band order, as the screened search), the narrow-band order's first when none is
    finite; ``(worst, its damage, {method: damage or None})``.
    """
    from fatigue_node.spectral import spectral_damage_vectors
    primary = dam[method]
    finite = ~np.isnan(primary)
    if finite.all():                            # the usual case: one largest
        worst = int(np.argmax(primary))
        top = np.flatnonzero(primary == primary[worst])
    else:
        top = np.flatnonzero(finite & (primary == np.max(primary[finite]))) if finite.any() \
            else np.arange(primary.size)
        worst = int(top[0])
    if top.size > 1:
        nb = _narrow_band_screen(M, mean, sn, T)
        order = np.argsort(-nb, kind='stable')
        worst = int(order[np.isin(order, top)][0])
    by_method = {m: (None if math.isnan(float(dam[m][worst])) else float(dam[m][worst]))
                 for m in methods}
    D = float(primary[worst])
    if math.isnan(D):
        D = by_method.get('narrow_band') or float(
            spectral_damage_vectors(M, T, sn, mean, ('narrow_band',))['narrow_band'][worst])
    return worst, D, by_method


def _worst_screened(M, mean, sn, T, method, methods):
    """As :func:`_worst_scaled_many` for the curves FLife's closed forms cannot express
    (knee, SWT): FLife's density integrals one probe at a time, on the probes in decreasing
    narrow-band order until the narrow band (an upper bound of the methods, with a factor 2
    to spare: :data:`SCREEN_FACTOR`) falls below the largest damage found.
    """
    from fatigue_node.spectral import spectral_damage
    nb = _narrow_band_screen(M, mean, sn, T)

    def moments(i):
        return {j: float(M[j][i]) for j in M}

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
    return worst, D, by_method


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
