"""The pipeline's parameters: one ROS 2 params file, every node's section validated (pure).

The same file drives ``ros2 run ... --params-file``, ``suspension-fatigue run``, ``replay`` and
``study``. This module loads it, applies ``--set node.param=value`` overrides and the
convenience options (``--duration``, ``--location``), validates every section with its node's
schema, and enforces the quantities that several nodes must agree on (one source of truth):

* ``dt`` — the sample step of the road; every downstream stage uses the same grid.
* ``wheelbase`` / ``track_width`` of the road — taken from the vehicle's ``corner_x`` /
  ``corner_y`` unless the road section sets them, in which case they must agree.
* the component geometry — the ``mount_force`` section is the only place it is defined; the
  fatigue stage's plate model is built from it.
"""
from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, Mapping, Optional, Sequence

from msg_tools.errors import ParameterError
from msg_tools.params import apply_overrides, load_params_file

__all__ = ['NODE_SCHEMAS', 'PipelineParams', 'default_params_path', 'load_pipeline_params',
           'params_from_tree', 'schema_for']

#: node name -> (module, attribute) of its ParamSchema (imported lazily).
NODE_SCHEMAS = {
    'road_profile': ('suspension_sim.road', 'ROAD_PROFILE_SCHEMA'),
    'vehicle_sim': ('suspension_sim.vehicle', 'VEHICLE_SIM_SCHEMA'),
    'mount_force': ('suspension_sim.component', 'MOUNT_FORCE_SCHEMA'),
    'fatigue': ('fatigue_node.pipeline', 'FATIGUE_SCHEMA'),
    'recorder': ('msg_tools.bag', 'RECORDER_SCHEMA'),
    'imu_motion': ('suspension_sim.imu', 'IMU_MOTION_SCHEMA'),
}

#: Tolerance for quantities two sections must agree on (m, s).
_AGREE = 1e-9


def schema_for(node_name: str):
    """The ParamSchema of ``node_name``."""
    try:
        module, attr = NODE_SCHEMAS[node_name]
    except KeyError:
        raise ParameterError('params file section', 'one of ' + ', '.join(NODE_SCHEMAS),
                             node_name) from None
    return getattr(importlib.import_module(module), attr)


def default_params_path() -> Path:
    """The packaged default params file (the thesis scenario, ``config/thesis_vehicle.yaml``)."""
    return Path(__file__).resolve().parent / 'data' / 'thesis_vehicle.yaml'


@dataclass
class PipelineParams:
    """Validated parameters of every node, plus where they came from."""

    sections: Dict[str, Dict[str, Any]]
    source: str
    raw: Dict[str, Dict[str, Any]] = field(default_factory=dict)

    def __getitem__(self, node_name: str) -> Dict[str, Any]:
        return self.sections[node_name]

    @property
    def dt(self) -> float:
        return float(self.sections['road_profile']['dt'])

    def as_tree(self) -> Dict[str, Dict[str, Any]]:
        """``{node: {key: value}}`` with tuples as lists (JSON/YAML friendly)."""
        def plain(v):
            return list(v) if isinstance(v, tuple) else v
        return {n: {k: plain(v) for k, v in s.items()} for n, s in self.sections.items()}

    def to_params_yaml(self) -> str:
        """A ROS 2 params file reproducing these parameters exactly."""
        import yaml
        doc = {n: {'ros__parameters': s} for n, s in self.as_tree().items()}
        return yaml.safe_dump(doc, sort_keys=False)


def load_pipeline_params(params_path: Optional[str] = None, overrides: Sequence[str] = (),
                         duration: Optional[float] = None, location: Optional[str] = None,
                         nodes: Sequence[str] = tuple(NODE_SCHEMAS)) -> PipelineParams:
    """Load, override, validate and reconcile the params of ``nodes``.

    Parameters
    ----------
    params_path : str, optional
        A ROS 2 params file; default :func:`default_params_path`.
    overrides : sequence of str
        ``node.param=value`` strings (``--set``), applied after the file.
    duration : float, optional
        Simulated duration [s] (``road_profile.duration``).
    location : str, optional
        Mounting location preset (``mount_force.location``).
    """
    path = Path(params_path) if params_path else default_params_path()
    tree = load_params_file(path)
    return params_from_tree(tree, str(path), overrides, duration, location, nodes)


def params_from_tree(tree: Mapping[str, Mapping[str, Any]], source: str = '<tree>',
                     overrides: Sequence[str] = (), duration: Optional[float] = None,
                     location: Optional[str] = None,
                     nodes: Sequence[str] = tuple(NODE_SCHEMAS)) -> PipelineParams:
    """Like :func:`load_pipeline_params` from an already loaded ``{node: {key: value}}``."""
    tree = apply_overrides(tree, overrides)
    if duration is not None:
        if not duration > 0:
            raise ParameterError('--duration', 'a positive duration in s', duration)
        tree.setdefault('road_profile', {})['duration'] = float(duration)
    if location is not None:
        tree.setdefault('mount_force', {})['location'] = location
    shared = dict(tree.get('**', {}))
    for name in tree:
        if name != '**' and name not in NODE_SCHEMAS:
            raise ParameterError('params file section', 'one of ' + ', '.join(NODE_SCHEMAS) +
                                 ' or /**', name)
    sections = {}
    for name in nodes:
        sections[name] = schema_for(name).validate(tree.get(name, {}), shared=shared)
    _reconcile(sections, tree)
    # Re-validate after reconciliation (derived values must satisfy the schemas too).
    for name in nodes:
        sections[name] = schema_for(name).validate(sections[name])
    _check_files(sections)
    return PipelineParams(sections, source, {k: dict(v) for k, v in tree.items()})


def _check_files(sections: Mapping[str, Mapping[str, Any]]) -> None:
    """Values that name things the schemas cannot check (a material by name or file) are
    resolved now, before a run creates any output: one error naming the parameter.
    """
    fatigue = sections.get('fatigue')
    if fatigue is not None and 'material' in fatigue:
        from fatigue_node.materials import load_material
        load_material(fatigue['material'], param='fatigue.material')


def _reconcile(sections: Dict[str, Dict[str, Any]], tree: Mapping[str, Mapping[str, Any]]):
    road = sections.get('road_profile')
    vehicle = sections.get('vehicle_sim')
    if road is not None:
        dt = road['dt']
        explicit = {n for n, s in tree.items() if n != '**' and 'dt' in s}
        for name, sec in sections.items():
            if name == 'road_profile' or 'dt' not in sec:
                continue
            if name in explicit and abs(sec['dt'] - dt) > _AGREE * dt:
                raise ParameterError(f'{name}.dt', f'the road time step {dt} s (road_profile.dt)',
                                     sec['dt'])
            sec['dt'] = dt
    if road is not None and vehicle is not None:
        from suspension_sim.road import road_geometry_from_vehicle
        geo = road_geometry_from_vehicle(vehicle)
        user_road = tree.get('road_profile', {})
        for key, value in geo.items():
            if key not in road:
                continue
            if key in user_road and abs(float(user_road[key]) - float(value)) > 1e-6:
                raise ParameterError(f'road_profile.{key}',
                                     f'{value:g} m, as given by vehicle_sim.corner_x/corner_y',
                                     user_road[key])
            road[key] = float(value)
    fatigue = sections.get('fatigue')
    if fatigue is not None and road is not None and 'speed_kmh' in fatigue:
        if 'speed_kmh' not in tree.get('fatigue', {}) and 'speed_kmh' in road:
            fatigue['speed_kmh'] = road['speed_kmh']
