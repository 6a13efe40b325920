"""The stress model a run uses, from the ``fatigue`` and ``mount_force`` parameter sections.

The sources of ``H`` (:mod:`fatigue_node.plate_fe`, :mod:`fatigue_node.influence_io`) build on
:mod:`fatigue_node.stress`; this module picks one, so the three import in one direction only
(``stress`` <- ``plate_fe``, ``influence_io`` <- ``stress_sources``; no cycle).
"""
from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

from msg_tools.errors import ParameterError
from msg_tools.geometry import MOUNT_FORCE_SCHEMA

from .pipeline import FATIGUE_SCHEMA
from .stress import StressModel, force_channel_names

__all__ = ['stress_model_from_params']


def _param(params: Mapping[str, Any], schema, key: str):
    # The schemas (FATIGUE_SCHEMA, MOUNT_FORCE_SCHEMA) own the defaults; a caller passing a
    # partial dict (tests, replay of an old file) gets the schema's default for that key.
    return params[key] if key in params else schema[key].default


def _surface_mask(names: Sequence[str], surfaces: str) -> np.ndarray:
    if surfaces not in ('both', 'top', 'bottom'):
        raise ParameterError('fatigue.surfaces', 'one of both, top, bottom', surfaces)
    if surfaces == 'both':
        return np.ones(len(names), dtype=bool)
    suffix = '_top' if surfaces == 'top' else '_bot'
    return np.array([n.endswith(suffix) for n in names], dtype=bool)


def stress_model_from_params(fatigue_params: Mapping[str, Any],
                             mount_params: Mapping[str, Any]) -> StressModel:
    """The stress model described by the ``fatigue`` and ``mount_force`` parameter sections.

    Parameters
    ----------
    fatigue_params : mapping
        Validated ``fatigue`` section; keys used: ``stress_source`` (``plate_fe`` |
        ``influence_file``), ``influence_file``, ``surfaces`` (``both`` | ``top`` |
        ``bottom``), ``stress_concentration`` (Kt >= 1), ``extra_probes`` (flattened x, y in m),
        ``plate_youngs_modulus`` (Pa), ``plate_poisson``, (density:
        ``mount_params['component_density']``, kg/m^3),
        ``plate_mesh_size`` (m), ``stress_dynamics`` (``quasi_static`` | ``modal``),
        ``modal_damping_ratio``, ``modal_cutoff_hz`` (Hz), ``modal_max_modes``,
        ``modes_file`` (with ``influence_file``), ``dt`` (s, the force stream's period).
        Missing keys take the defaults of :data:`fatigue_node.pipeline.FATIGUE_SCHEMA`.
    mount_params : mapping
        Validated ``mount_force`` section; keys used: ``component_footprint`` ([length_x,
        width_y] m), ``component_thickness`` (m), ``mount_positions`` (flattened x, y, z per
        mount, m; empty = default layout), ``mount_names``, ``mount_inset`` (m),
        ``bolt_diameter`` and ``bolt_head_diameter`` (m). Missing keys take the defaults of
        :data:`msg_tools.geometry.MOUNT_FORCE_SCHEMA`.

    Returns
    -------
    StressModel
        Columns ``fx_<m>, fy_<m>, fz_<m>`` in mount order; with ``stress_dynamics: modal`` a
        :class:`fatigue_node.modal_stress.ModalStressModel` (stateful; a new instance per
        call). With ``plate_fe`` the stress
        concentration applies to the 16 bolt-hole probes only (not to ``extra_probes``); with
        ``influence_file`` it applies to every probe of the file.
    """
    fp = dict(fatigue_params)
    source = _param(fp, FATIGUE_SCHEMA, 'stress_source')
    kt = float(_param(fp, FATIGUE_SCHEMA, 'stress_concentration'))
    if not np.isfinite(kt) or kt < 1.0:
        raise ParameterError('fatigue.stress_concentration', 'a factor >= 1', kt)
    surfaces = _param(fp, FATIGUE_SCHEMA, 'surfaces')
    mount_names = tuple(_param(mount_params, MOUNT_FORCE_SCHEMA, 'mount_names'))
    channels = force_channel_names(mount_names)
    if source == 'plate_fe':
        from . import plate_fe   # heavy (scipy.sparse): only when the FE is requested
        model = plate_fe.plate_stress_model(
            footprint=tuple(_param(mount_params, MOUNT_FORCE_SCHEMA, 'component_footprint')),
            thickness=float(_param(mount_params, MOUNT_FORCE_SCHEMA, 'component_thickness')),
            mount_positions=tuple(_param(mount_params, MOUNT_FORCE_SCHEMA, 'mount_positions')),
            mount_names=mount_names,
            youngs_modulus=float(_param(fp, FATIGUE_SCHEMA, 'plate_youngs_modulus')),
            poisson=float(_param(fp, FATIGUE_SCHEMA, 'plate_poisson')),
            density=float(_param(mount_params, MOUNT_FORCE_SCHEMA, 'component_density')),
            mesh_size=float(_param(fp, FATIGUE_SCHEMA, 'plate_mesh_size')),
            extra_probes=tuple(_param(fp, FATIGUE_SCHEMA, 'extra_probes')),
            kt=kt,
            mount_inset=float(_param(mount_params, MOUNT_FORCE_SCHEMA, 'mount_inset')),
            bolt_diameter=float(_param(mount_params, MOUNT_FORCE_SCHEMA, 'bolt_diameter')),
            bolt_head_diameter=float(_param(mount_params, MOUNT_FORCE_SCHEMA,
                                            'bolt_head_diameter')))
    elif source == 'influence_file':
        from . import influence_io
        path = _param(fp, FATIGUE_SCHEMA, 'influence_file')
        if not path:
            raise ParameterError('fatigue.influence_file',
                                 'a CSV or NPZ path when stress_source is influence_file', path)
        if tuple(_param(fp, FATIGUE_SCHEMA, 'extra_probes')):
            raise ParameterError('fatigue.extra_probes',
                                 'empty with stress_source influence_file (add probes to the '
                                 'exported matrix instead)',
                                 tuple(fp['extra_probes']))
        inf = influence_io.read_influence(path)
        missing = [c for c in channels if c not in inf.force_channels]
        if missing:
            raise ParameterError('fatigue.influence_file',
                                 'columns for every mount force channel ' + ', '.join(channels),
                                 f'missing {missing} in {path}')
        cols = [inf.force_channels.index(c) for c in channels]
        model = StressModel(inf.H[:, :, cols], inf.probe_names, channels, kt=kt,
                            probe_xy=inf.probe_xy, source=str(path))
    else:
        raise ParameterError('fatigue.stress_source', 'one of plate_fe, influence_file', source)
    mask = _surface_mask(model.probe_names, surfaces)
    if not mask.any():
        raise ParameterError('fatigue.surfaces',
                             'a surface present in the probe names (suffix _top / _bot)',
                             surfaces)
    model = model if mask.all() else model.select_probes(mask)
    return _with_dynamics(model, fp, mount_params, source)


def _with_dynamics(model: StressModel, fp: Mapping[str, Any], mount_params: Mapping[str, Any],
                   source: str) -> StressModel:
    """``model`` itself (``stress_dynamics: quasi_static``) or the modal model on it."""
    dynamics = _param(fp, FATIGUE_SCHEMA, 'stress_dynamics')
    modes_file = _param(fp, FATIGUE_SCHEMA, 'modes_file')
    if dynamics == 'quasi_static':
        return model
    if dynamics != 'modal':
        raise ParameterError('fatigue.stress_dynamics', 'one of quasi_static, modal', dynamics)
    from .modal_stress import ModalStressModel
    max_modes = int(_param(fp, FATIGUE_SCHEMA, 'modal_max_modes'))
    cutoff = float(_param(fp, FATIGUE_SCHEMA, 'modal_cutoff_hz'))
    if source == 'plate_fe':
        if modes_file:
            raise ParameterError('fatigue.modes_file', 'empty with stress_source plate_fe (the '
                                 'plate FE computes its own modes)', modes_file)
        from . import plate_fe
        mp = mount_params
        basis = plate_fe.plate_modal_basis(
            footprint=tuple(_param(mp, MOUNT_FORCE_SCHEMA, 'component_footprint')),
            thickness=float(_param(mp, MOUNT_FORCE_SCHEMA, 'component_thickness')),
            mount_positions=tuple(_param(mp, MOUNT_FORCE_SCHEMA, 'mount_positions')),
            mount_names=tuple(_param(mp, MOUNT_FORCE_SCHEMA, 'mount_names')),
            youngs_modulus=float(_param(fp, FATIGUE_SCHEMA, 'plate_youngs_modulus')),
            poisson=float(_param(fp, FATIGUE_SCHEMA, 'plate_poisson')),
            density=float(_param(mp, MOUNT_FORCE_SCHEMA, 'component_density')),
            mesh_size=float(_param(fp, FATIGUE_SCHEMA, 'plate_mesh_size')),
            extra_probes=tuple(_param(fp, FATIGUE_SCHEMA, 'extra_probes')),
            mount_inset=float(_param(mp, MOUNT_FORCE_SCHEMA, 'mount_inset')),
            bolt_diameter=float(_param(mp, MOUNT_FORCE_SCHEMA, 'bolt_diameter')),
            bolt_head_diameter=float(_param(mp, MOUNT_FORCE_SCHEMA, 'bolt_head_diameter')),
            max_modes=max_modes, cutoff_hz=cutoff)
        f1 = model.natural_frequency_hz
    else:
        if not modes_file:
            raise ParameterError('fatigue.modes_file', 'a CSV or NPZ modes file with '
                                 'stress_dynamics modal and stress_source influence_file',
                                 modes_file)
        from .modes_io import read_modes
        full = read_modes(modes_file)
        f1 = float(full.frequencies_hz[0])
        basis = full.truncated(max_modes, cutoff)
        basis = basis.for_model(model.probe_names, model.force_channels, 'fatigue.modes_file')
    return ModalStressModel(model.H / model.kt[:, None, None], model.probe_names,
                            model.force_channels, basis,
                            damping_ratio=float(_param(fp, FATIGUE_SCHEMA,
                                                       'modal_damping_ratio')),
                            dt=float(_param(fp, FATIGUE_SCHEMA, 'dt')), kt=model.kt,
                            probe_xy=model.probe_xy, natural_frequency_hz=f1,
                            source=model.source)
