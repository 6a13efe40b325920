"""Studies: mounting-location and parameter sweeps, life maps (pure; thesis ch. 5, sec. 5.5).

The vehicle is simulated once per *scenario* (road class, speed, seed); the mounts + fatigue
stages then run for every *placement* (a preset location or a grid point on the body) and
*mount variant* on that one body motion — the one-way (base-excitation) model makes this
exact. With ``coupled=True`` each configuration instead runs the fully coupled vehicle +
component model from the road (the component's reaction on the body included), at the cost of
one vehicle simulation per configuration.

A scenario is one task: a pure function of picklable data (:func:`run_scenario`), so a local
process pool and a Dask cluster run the same tasks and give identical tables (each task is
seeded; results are sorted, never order-dependent).
"""
from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import asdict, dataclass, field
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from msg_tools.errors import InputFileError, ParameterError

__all__ = ['Placement', 'MountVariant', 'Scenario', 'StudyPlan', 'plan_study', 'run_scenario',
           'run_study', 'aggregate', 'THESIS_LOCATIONS', 'load_mount_variants']

THESIS_LOCATIONS = ('corner', 'front', 'cg', 'center')
#: Thesis Table 5-2: life [h] at the four locations (ordering corner < front < cg < center).
THESIS_TABLE_5_2_HOURS = {'corner': 3.5561e21, 'front': 6.7513e21, 'cg': 6.8503e21,
                          'center': 8.3125e21}


@dataclass(frozen=True)
class Placement:
    """Where the component sits: a preset, or the CG at ``xyz`` [m] in the body frame."""

    name: str
    location: str
    xyz: Optional[Tuple[float, float, float]] = None
    grid_index: Optional[Tuple[int, int]] = None


@dataclass(frozen=True)
class MountVariant:
    """A named set of ``mount_force`` overrides (stiffness, damping, positions ...)."""

    name: str
    overrides: Tuple[Tuple[str, Any], ...] = ()


@dataclass(frozen=True)
class Scenario:
    road_class: str
    speed_kmh: float
    seed: int


@dataclass
class StudyPlan:
    tree: Dict[str, Dict[str, Any]]
    scenarios: List[Scenario]
    placements: List[Placement]
    mounts: List[MountVariant]
    coupled: bool = False
    grid: Optional[Tuple[int, int]] = None
    grid_x: Optional[List[float]] = None
    grid_y: Optional[List[float]] = None

    @property
    def n_configurations(self) -> int:
        return len(self.scenarios) * len(self.placements) * len(self.mounts)


def load_mount_variants(path) -> List[MountVariant]:
    """Read mount variants from YAML: a list of ``{name: ..., <mount_force key>: value}``."""
    from msg_tools.params import read_yaml_file
    doc = read_yaml_file(path, 'mounts')
    if isinstance(doc, dict) and 'mounts' in doc:
        doc = doc['mounts']
    if not isinstance(doc, list) or not doc:
        raise InputFileError(path, 'expected a non-empty list of mount variants '
                             '({name: ..., mount_stiffness: [...], ...})')
    out, names = [], set()
    for i, entry in enumerate(doc):
        if not isinstance(entry, dict) or 'name' not in entry:
            raise InputFileError(path, f'entry {i}: expected a mapping with a name')
        name = str(entry['name'])
        if name in names:
            raise InputFileError(path, f'entry {i}: duplicate name {name!r}')
        names.add(name)
        over = tuple(sorted((k, tuple(v) if isinstance(v, list) else v)
                            for k, v in entry.items() if k != 'name'))
        out.append(MountVariant(name, over))
    return out


def _grid_placements(params, nx: int, ny: int):
    """Grid of CG positions on the body where the footprint fits (ISO 8855 body frame)."""
    from suspension_sim.component import body_outline, component_params_from_dict
    mp = params['mount_force']
    outline = body_outline(mp, params['vehicle_sim'])
    L, W = (float(v) for v in mp['component_footprint'])
    cp = component_params_from_dict(dict(mp, location='cg'), params['vehicle_sim'])
    z = float(cp.cg[2])
    x0, x1 = outline.rear_x + L / 2, outline.front_x - L / 2
    y0, y1 = -outline.width / 2 + W / 2, outline.width / 2 - W / 2
    if x1 < x0 or y1 < y0:
        raise ParameterError('--grid', 'a component that fits on the body outline',
                             f'footprint {L} x {W} m')
    xs = np.linspace(x1, x0, nx) if nx > 1 else np.array([(x0 + x1) / 2])
    ys = np.linspace(y1, y0, ny) if ny > 1 else np.array([0.0])
    places = []
    for i, x in enumerate(xs):
        for j, y in enumerate(ys):
            places.append(Placement(f'grid_{i}_{j}', 'custom',
                                    (float(x), float(y), z), (i, j)))
    return places, xs.tolist(), ys.tolist()


def plan_study(params, locations: Sequence[str] = THESIS_LOCATIONS,
               grid: Optional[Tuple[int, int]] = None, speeds_kmh: Sequence[float] = (),
               road_classes: Sequence[str] = (), mounts: Sequence[MountVariant] = (),
               seeds: int = 1, coupled: bool = False) -> StudyPlan:
    """Expand the sweep into scenarios x placements x mount variants."""
    road = params['road_profile']
    speeds = list(speeds_kmh) or [road['speed_kmh']]
    classes = list(road_classes) or [road['road_class']]
    if seeds < 1:
        raise ParameterError('--seeds', 'at least 1', seeds)
    for v in speeds:
        if not (v > 0 and math.isfinite(v)):
            raise ParameterError('--speeds-kmh', 'positive speeds in km/h', v)
    scenarios = [Scenario(c, float(v), int(road['seed']) + s)
                 for c in classes for v in speeds for s in range(seeds)]
    placements = []
    for loc in locations:
        if loc not in THESIS_LOCATIONS:
            raise ParameterError('--locations', 'names among ' + ', '.join(THESIS_LOCATIONS),
                                 loc)
        placements.append(Placement(loc, loc))
    gx = gy = None
    if grid is not None:
        nx, ny = grid
        if nx < 1 or ny < 1:
            raise ParameterError('--grid', 'NX,NY with NX, NY >= 1', grid)
        gp, gx, gy = _grid_placements(params, nx, ny)
        placements.extend(gp)
    if not placements:
        raise ParameterError('--locations/--grid', 'at least one placement', 'none')
    mounts = list(mounts) or [MountVariant('default')]
    plan = StudyPlan(params.as_tree(), scenarios, placements, mounts, coupled, grid, gx, gy)
    # Validate every configuration once up front (clear errors before any work starts).
    from .config import params_from_tree
    for c in classes:
        for m in mounts:
            for p in placements:
                params_from_tree(_config_tree(plan.tree, scenarios[0], p, m, road_class=c))
    return plan


def _config_tree(tree, scenario: Scenario, placement: Placement, mount: MountVariant,
                 road_class: Optional[str] = None) -> Dict[str, Dict[str, Any]]:
    t = {k: dict(v) for k, v in tree.items()}
    rp = t.setdefault('road_profile', {})
    rp['road_class'] = road_class or scenario.road_class
    rp['speed_kmh'] = scenario.speed_kmh
    rp['seed'] = scenario.seed
    rp['speed_profile'] = []
    t.setdefault('fatigue', {})['speed_kmh'] = scenario.speed_kmh
    mp = t.setdefault('mount_force', {})
    for k, v in mount.overrides:
        mp[k] = list(v) if isinstance(v, tuple) else v
    mp['location'] = placement.location
    if placement.xyz is not None:
        mp['location_xyz'] = list(placement.xyz)
    return t


def _row(scenario, placement, mount, summary, extra=None) -> Dict[str, Any]:
    row = {'road_class': scenario.road_class, 'speed_kmh': scenario.speed_kmh,
           'seed': scenario.seed, 'placement': placement.name, 'location': placement.location,
           'x': placement.xyz[0] if placement.xyz else None,
           'y': placement.xyz[1] if placement.xyz else None,
           'grid_i': placement.grid_index[0] if placement.grid_index else None,
           'grid_j': placement.grid_index[1] if placement.grid_index else None,
           'mount': mount.name, 'worst_probe': summary['worst_probe'],
           'damage': summary['damage'], 'life_hours': summary['min_life_hours'],
           'life_km': summary['min_life_km'],
           'life_repetitions': summary['min_life_repetitions'],
           'gaps': summary['gaps']['count']}
    row.update(extra or {})
    return row


def run_scenario(task: Tuple[Dict, Scenario, List[Placement], List[MountVariant], bool]
                 ) -> List[Dict[str, Any]]:
    """One task: simulate the vehicle once on this road, then every placement x mount.

    Deterministic for its inputs (seeded road, exact simulation), so any executor gives the
    same rows.
    """
    from msg_tools.blas import one_blas_thread

    # One BLAS thread: a matrix product's rounding depends on how BLAS splits it over threads,
    # so this is what makes a pool, Dask workers and this process give identical numbers.
    with one_blas_thread():
        return _run_scenario(task)


def _run_scenario(task) -> List[Dict[str, Any]]:
    tree, scenario, placements, mounts, coupled = task
    from fatigue_node.pipeline import FatigueStage
    from fatigue_node.stress import stress_model_from_params
    from suspension_sim.mounts_stage import MountForceStage
    from suspension_sim.road import RoadProfileSource
    from suspension_sim.vehicle import VehicleStage

    from .config import params_from_tree

    base = params_from_tree(_config_tree(tree, scenario, placements[0], mounts[0]))
    dt = base.dt
    source = RoadProfileSource(base['road_profile'])
    road_blocks = []
    while True:
        b = source.next_block()
        if b is None:
            break
        road_blocks.append(b)
    rows = []
    if not coupled:
        vehicle = VehicleStage(base['vehicle_sim'], dt)
        body = [vehicle.process(b) for b in road_blocks]
        body_all = np.vstack([b.samples for b in body])
    for mount in mounts:
        stress_model = None
        for placement in placements:
            p = params_from_tree(_config_tree(tree, scenario, placement, mount))
            if stress_model is None:
                stress_model = stress_model_from_params(p['fatigue'], p['mount_force'])
            fatigue = FatigueStage(p['fatigue'], stress_model,
                                   duration_hint=p['road_profile']['duration'] or None)
            extra = {}
            if coupled:
                from suspension_sim.coupled import CoupledStage
                stage = CoupledStage(p['vehicle_sim'], p['mount_force'], dt)
                for b in road_blocks:
                    fatigue.process(stage.process(b))
            else:
                mounts_stage = MountForceStage(p['mount_force'], dt, p['vehicle_sim'])
                for b in body:
                    fatigue.process(mounts_stage.process(b))
                extra = _point_motion(body_all, mounts_stage)
            fatigue.finish(residue=p['fatigue']['residue'])
            rows.append(_row(scenario, placement, mount, fatigue.summary(), extra))
    return rows


def _point_motion(body: np.ndarray, mounts_stage) -> Dict[str, float]:
    """rms vertical displacement and acceleration of the component CG's body point."""
    x, y = (float(v) for v in mounts_stage.component.cg[:2])
    col = mounts_stage.input_channels.index          # the body-motion channels
    # small angles, ISO 8855: vertical motion of (x, y) = heave - x pitch + y roll
    z = body[:, col('heave')] - x * body[:, col('pitch')] + y * body[:, col('roll')]
    a = (body[:, col('heave_acc')] - x * body[:, col('pitch_acc')] +
         y * body[:, col('roll_acc')])
    return {'rms_point_displacement_m': float(np.sqrt(np.mean((z - z.mean()) ** 2))),
            'rms_point_acceleration_m_s2': float(np.sqrt(np.mean(a ** 2)))}


def _sort_key(row):
    return (row['road_class'], row['speed_kmh'], row['mount'], row['placement'], row['seed'])


def run_study(plan: StudyPlan, workers: int = 0, dask_address: Optional[str] = None,
              progress: Optional[Callable[[int], None]] = None) -> List[Dict[str, Any]]:
    """Run every scenario (process pool, Dask, or in-process with ``workers=1``); sorted rows."""
    tasks = [(plan.tree, s, plan.placements, plan.mounts, plan.coupled) for s in plan.scenarios]
    rows: List[Dict[str, Any]] = []
    done = 0
    if dask_address:
        try:
            from distributed import Client, as_completed
        except ImportError:     # pragma: no cover - pinned in requirements.lock
            raise ParameterError('--dask', 'dask distributed installed', 'not importable')
        try:
            client = Client(dask_address, timeout=10)
        except (OSError, TimeoutError) as exc:
            raise ParameterError('--dask', 'the address of a running Dask scheduler '
                                 '(tcp://HOST:8786)', f'{dask_address} ({exc})') from None
        try:
            futures = client.map(run_scenario, tasks, pure=True)
            for fut in as_completed(futures):
                rows.extend(fut.result())
                done += 1
                if progress:
                    progress(done)
        finally:
            client.close()
    elif workers == 1 or len(tasks) == 1:
        for t in tasks:
            rows.extend(run_scenario(t))
            done += 1
            if progress:
                progress(done)
    else:
        import concurrent.futures as cf
        import multiprocessing
        n = workers or min(len(tasks), multiprocessing.cpu_count())
        ctx = multiprocessing.get_context('spawn')
        with cf.ProcessPoolExecutor(max_workers=n, mp_context=ctx) as pool:
            futures = [pool.submit(run_scenario, t) for t in tasks]
            for fut in cf.as_completed(futures):
                rows.extend(fut.result())
                done += 1
                if progress:
                    progress(done)
    rows.sort(key=_sort_key)
    return rows


def aggregate(rows: Sequence[Dict[str, Any]]) -> List[Dict[str, Any]]:
    """Life per configuration over seeds: mean, min, max (hours), and the worst probe."""
    groups: Dict[Tuple, List[Dict[str, Any]]] = {}
    for r in rows:
        key = (r['road_class'], r['speed_kmh'], r['mount'], r['placement'])
        groups.setdefault(key, []).append(r)
    out = []
    for key in sorted(groups):
        g = groups[key]
        life = np.array([r['life_hours'] for r in g], dtype=float)
        km = np.array([r['life_km'] for r in g], dtype=float)
        first = g[0]
        out.append({'road_class': key[0], 'speed_kmh': key[1], 'mount': key[2],
                    'placement': key[3], 'location': first['location'], 'x': first['x'],
                    'y': first['y'], 'grid_i': first['grid_i'], 'grid_j': first['grid_j'],
                    'seeds': len(g), 'life_hours_mean': float(life.mean()),
                    'life_hours_min': float(life.min()), 'life_hours_max': float(life.max()),
                    'life_km_mean': float(km.mean()),
                    'damage_max': float(max(r['damage'] for r in g)),
                    'worst_probe': max(g, key=lambda r: r['damage'])['worst_probe'],
                    'rms_point_acceleration_m_s2': _mean_of(g, 'rms_point_acceleration_m_s2'),
                    'rms_point_displacement_m': _mean_of(g, 'rms_point_displacement_m')})
    return out


def _mean_of(rows, key):
    vals = [r[key] for r in rows if r.get(key) is not None]
    return float(np.mean(vals)) if vals else None


TABLE_COLUMNS = ('road_class', 'speed_kmh', 'mount', 'placement', 'seeds', 'life_hours_mean',
                 'life_hours_min', 'life_hours_max', 'life_km_mean', 'worst_probe',
                 'rms_point_acceleration_m_s2', 'x', 'y')


def table_csv(table: Sequence[Dict[str, Any]]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(table[0].keys()) if table else TABLE_COLUMNS,
                       lineterminator='\n')
    w.writeheader()
    for r in table:
        w.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in r.items()})
    return buf.getvalue()


def table_markdown(table: Sequence[Dict[str, Any]], grid: bool = False) -> str:
    cols = ('road_class', 'speed_kmh', 'mount', 'placement', 'seeds', 'life_hours_mean',
            'life_hours_min', 'life_hours_max', 'life_km_mean', 'worst_probe')
    lines = ['| ' + ' | '.join(cols) + ' |', '|' + '---|' * len(cols)]
    for r in table:
        if not grid and r['location'] == 'custom':
            continue
        cells = []
        for c in cols:
            v = r[c]
            cells.append(f'{v:.4g}' if isinstance(v, float) else str(v))
        lines.append('| ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines)


def thesis_ordering(table: Sequence[Dict[str, Any]]) -> List[Dict[str, Any]]:
    """Per (road class, speed, mount): does corner < front < cg < center hold (Table 5-2)?"""
    groups: Dict[Tuple, Dict[str, float]] = {}
    for r in table:
        if r['placement'] in THESIS_LOCATIONS:
            groups.setdefault((r['road_class'], r['speed_kmh'], r['mount']), {})[
                r['placement']] = r['life_hours_mean']
    out = []
    for key in sorted(groups):
        lives = groups[key]
        present = [loc for loc in THESIS_LOCATIONS if loc in lives]
        ranking = sorted(present, key=lambda loc: lives[loc])
        holds = ranking == present and len(present) == len(THESIS_LOCATIONS)
        out.append({'road_class': key[0], 'speed_kmh': key[1], 'mount': key[2],
                    'ranking_shortest_first': ranking, 'thesis_order_holds': holds,
                    'life_hours': lives})
    return out
