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

The method is a per-configuration evaluator (:func:`scenario_evaluator`, :data:`EVALUATORS`):
``'time'`` simulates (the reuse above), ``'spectral'`` evaluates the configuration in closed
form (:func:`suspension_fatigue.spectral.evaluate_spectral`: stress spectra from the road
spectrum and the chain's frequency response, spectral damage), once per road class and speed
(it has no seeds). ``method='both'`` runs the two; :func:`method_comparison` sets them side
by side.

Aggregation over seeds is Miner-consistent (``docs/study.md``): a configuration's damage rate
is its total damage over its total time, ``r = sum D_i / sum T_i``, its life ``1 / r``, with a
90 % interval from a Student t-interval on the per-seed log damage rates ``ln(D_i / T_i)``
centred on ``ln r``. A duty cycle (:func:`load_duty_cycle`) combines scenarios by their time
shares: ``r = sum share_j r_j``.
"""
from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import dataclass
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from msg_tools.errors import InputFileError, ParameterError

__all__ = ['Placement', 'MountVariant', 'Scenario', 'StudyPlan', 'plan_study', 'run_scenario',
           'run_study', 'aggregate', 'THESIS_LOCATIONS', 'load_mount_variants', 'DutyEntry',
           'load_duty_cycle', 'duty_cycle_table', 'miner_aggregate', 'CI_LEVEL', 'METHODS',
           'EVALUATORS', 'scenario_evaluator', 'method_comparison', 'comparison_markdown',
           'CONSTRAINT_KEYS']

THESIS_LOCATIONS = ('corner', 'front', 'cg', 'center')
#: Level of the intervals over seeds (two-sided).
CI_LEVEL = 0.90
#: Shares of a duty cycle must sum to 1 within this.
DUTY_SHARE_TOLERANCE = 1e-9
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


@dataclass(frozen=True)
class DutyEntry:
    """One part of a duty cycle: a road class at a speed for a share of the driving time."""

    road_class: str
    speed_kmh: float
    share: float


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
    duty_cycle: Optional[List[DutyEntry]] = None
    method: str = 'time'

    @property
    def methods(self) -> Tuple[str, ...]:
        """The evaluators this plan runs (``'both'``: time and spectral)."""
        return ('time', 'spectral') if self.method == 'both' else (self.method,)

    @property
    def n_configurations(self) -> int:
        """Configurations evaluated: per method, scenarios x placements x mounts; the
        spectral method evaluates each (road class, speed) once (it has no seeds).
        """
        per = len(self.placements) * len(self.mounts)
        n = 0
        for m in self.methods:
            n += per * (len(self.scenarios) if m == 'time' else len(self.spectral_scenarios))
        return n

    @property
    def spectral_scenarios(self) -> List[Scenario]:
        """The first seed's scenario of each (road class, speed): the spectral evaluation
        does not depend on the seed.
        """
        seen, out = set(), []
        for s in self.scenarios:
            if (s.road_class, s.speed_kmh) not in seen:
                seen.add((s.road_class, s.speed_kmh))
                out.append(s)
        return out

    def tasks(self) -> List[Tuple]:
        """The tasks of :func:`run_scenario`: time domain, one per scenario; spectral, one
        per speed with all its road classes (their spectra differ only by a factor, so one
        process computes them once: :class:`~suspension_fatigue.spectral.SpectralCache`).
        """
        out = []
        if 'time' in self.methods:
            out += [(self.tree, s, self.placements, self.mounts, self.coupled, ('time',))
                    for s in self.scenarios]
        if 'spectral' in self.methods:
            by_speed: Dict[float, List[Scenario]] = {}
            for s in self.spectral_scenarios:
                by_speed.setdefault(s.speed_kmh, []).append(s)
            out += [(self.tree, group, self.placements, self.mounts, self.coupled,
                     ('spectral',)) for group in by_speed.values()]
        return out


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


def _number(path, i, entry, key, lo, hi, lo_inclusive=True):
    v = entry.get(key)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or \
            not ((v >= lo) if lo_inclusive else (v > lo)) or v > hi:
        rng = f"{'[' if lo_inclusive else '('}{lo:g}, {hi:g}]"
        raise InputFileError(path, f'entry {i}: {key} must be a number in {rng}, got {v!r}')
    return float(v)


def load_duty_cycle(path) -> List[DutyEntry]:
    """Read a duty cycle from YAML: a list (or ``{duty_cycle: [...]}``) of
    ``{road_class, speed_kmh, share}``; the shares of driving time sum to 1 (within 1e-9).

    Raises
    ------
    InputFileError
        One line naming the entry and field (not a list, a missing or bad field, a duplicate
        road class and speed, shares not summing to 1).
    """
    from msg_tools.params import read_yaml_file
    from suspension_sim.road import ISO8608_CLASSES
    doc = read_yaml_file(path, 'duty cycle')
    if isinstance(doc, dict) and 'duty_cycle' in doc:
        doc = doc['duty_cycle']
    if not isinstance(doc, list) or not doc:
        raise InputFileError(path, 'expected a non-empty list of {road_class, speed_kmh, '
                             'share} (the duty cycle)')
    out, seen = [], set()
    allowed = ('road_class', 'speed_kmh', 'share')
    for i, entry in enumerate(doc):
        if not isinstance(entry, dict):
            raise InputFileError(path, f'entry {i}: expected a mapping {{road_class, '
                                 f'speed_kmh, share}}, got {entry!r}')
        extra = sorted(set(entry) - set(allowed))
        if extra:
            raise InputFileError(path, f'entry {i}: unknown field {extra[0]!r} (expected '
                                 'road_class, speed_kmh, share)')
        c = entry.get('road_class')
        if not isinstance(c, str) or c.strip().upper() not in ISO8608_CLASSES:
            raise InputFileError(path, f'entry {i}: road_class must be one of '
                                 f"{', '.join(ISO8608_CLASSES)}, got {c!r}")
        c = c.strip().upper()
        v = _number(path, i, entry, 'speed_kmh', 0.0, 500.0, lo_inclusive=False)
        share = _number(path, i, entry, 'share', 0.0, 1.0)
        if (c, v) in seen:
            raise InputFileError(path, f'entry {i}: road_class {c} at speed_kmh {v:g} '
                                 'appears twice (merge the shares)')
        seen.add((c, v))
        out.append(DutyEntry(c, v, share))
    total = math.fsum(e.share for e in out)
    if abs(total - 1.0) > DUTY_SHARE_TOLERANCE:
        raise InputFileError(path, f'share: the shares sum to {total!r}, expected 1 (within '
                             f'{DUTY_SHARE_TOLERANCE:g})')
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
               seeds: int = 1, coupled: bool = False,
               duty_cycle: Optional[Sequence[DutyEntry]] = None,
               method: str = 'time') -> StudyPlan:
    """Expand the sweep into scenarios x placements x mount variants.

    With a ``duty_cycle`` its (road class, speed) pairs are simulated too; without explicit
    ``speeds_kmh`` and ``road_classes`` only they are. ``method``: ``'time'`` (simulation),
    ``'spectral'`` (closed form, one evaluation per road class and speed whatever the seeds)
    or ``'both'`` (:data:`METHODS`).
    """
    if method not in METHODS:
        raise ParameterError('--method', 'one of ' + ', '.join(METHODS), method)
    road = params['road_profile']
    if seeds < 1:
        raise ParameterError('--seeds', 'at least 1', seeds)
    if road['input'] != 'random':
        # A measured profile (input file) or a validation input is one road: no road class
        # (the table says the input instead), no seeds to vary, and no ISO 8608 spectrum for
        # the spectral path.
        what = f"with road_profile.input {road['input']} (not an ISO 8608 random road)"
        if road_classes:
            raise ParameterError('--road-classes', 'none ' + what, ','.join(road_classes))
        if duty_cycle is not None:
            raise ParameterError('--duty-cycle', 'none ' + what, 'a duty cycle')
        if seeds != 1:
            raise ParameterError('--seeds', '1 ' + what, seeds)
        if method != 'time':
            raise ParameterError('--method', 'time ' + what + '; `road classify` gives the '
                                 'class of a measured profile', method)
    for v in speeds_kmh:
        if not (v > 0 and math.isfinite(v)):
            raise ParameterError('--speeds-kmh', 'positive speeds in km/h', v)
    pairs: List[Tuple[str, float]] = []
    if duty_cycle is None or speeds_kmh or road_classes:
        speeds = list(speeds_kmh) or [road['speed_kmh']]
        classes = list(road_classes) or [road['road_class']]
        pairs = [(c, float(v)) for c in classes for v in speeds]
    for e in duty_cycle or ():
        if (e.road_class, e.speed_kmh) not in pairs:
            pairs.append((e.road_class, e.speed_kmh))
    classes = list(dict.fromkeys(c for c, _ in pairs))
    scenarios = [Scenario(c, v, int(road['seed']) + s) for c, v in pairs for s in range(seeds)]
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
    plan = StudyPlan(params.as_tree(), scenarios, placements, mounts, coupled, grid, gx, gy,
                     list(duty_cycle) if duty_cycle is not None else None, method)
    # Validate every configuration once up front (clear errors before any work starts):
    # each road class x mount variant x preset, and one grid point (grid points differ only
    # in their generated, finite location_xyz).
    from .config import params_from_tree
    checked = [p for p in placements if p.grid_index is None] + \
        [p for p in placements if p.grid_index is not None][:1]
    for c in classes:
        for m in mounts:
            for p in checked:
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
           'damage': summary['damage'], 'duration_s': summary['duration_s'],
           'life_hours': summary['min_life_hours'],
           'life_km': summary['min_life_km'],
           'life_repetitions': summary['min_life_repetitions'],
           'equivalent_amplitude_mpa': summary['equivalent_amplitude_mpa'],
           'n_ref': summary['n_ref'], 'max_amplitude_mpa': summary['max_amplitude_mpa'],
           'knee_amplitude_mpa': summary['knee_amplitude_mpa'], 'margin': summary['margin'],
           'verdict': summary['verdict'], 'sn_extrapolated': summary['sn_extrapolated'],
           'validity': dict(summary['validity']),
           'gaps': summary['gaps']['count']}
    if summary.get('quasi_static_check') is not None:
        row['validity']['quasi_static'] = quasi_static_flag(summary['quasi_static_check'])
    if summary.get('tyre_pull_fraction') is not None:
        row['tyre_pull_fraction'] = dict(summary['tyre_pull_fraction'])
    extra = dict(extra or {})
    row['validity'].update(extra.pop('validity', {}))
    row.update(extra)
    return row


def quasi_static_flag(check: Dict[str, Any]) -> Dict[str, Any]:
    """The fatigue summary's ``quasi_static_check`` as a validity flag.

    ``value`` is the loading band's upper frequency over the component's first natural
    frequency (``stress_band_upper_hz / natural_frequency_hz``, None when either is unknown),
    ``threshold`` 1/3 (the first mode at least 3x above the band, docs/stress.md); ``ok``
    when the check gives no warning; ``advice`` its warning, or why it holds. (The plate FE's
    eigen-solve starts from a fixed vector, so the frequencies do not depend on which process
    ran a study's task.)
    """
    f1, band = check.get('natural_frequency_hz'), check.get('stress_band_upper_hz')
    warning = check.get('warning')
    value = band / f1 if f1 and band is not None else None
    modal = check.get('stress_dynamics') == 'modal'     # fatigue_node.modal_stress
    if warning:
        advice = warning if modal else \
            warning + '; use a stiffer component or fatigue.stress_dynamics: modal'
    elif modal:
        advice = check.get('note', 'modal stress model')
    elif value is None:
        advice = 'no stress band measured (too short a record): the check did not run'
    else:
        advice = (f'first natural frequency {f1:.1f} Hz at least 3x the loading band '
                  f'{band:.1f} Hz: quasi-static stresses hold')
    return {'value': value, 'threshold': 1.0 / 3.0, 'ok': not warning, 'advice': advice,
            'natural_frequency_hz': f1, 'stress_band_upper_hz': band}


def run_scenario(task: Tuple) -> List[Dict[str, Any]]:
    """One task: every placement x mount of its scenario(s), by each of the task's methods.

    ``task`` is ``(tree, scenario or list of scenarios, placements, mounts, coupled[,
    methods])``; ``methods`` (default ``('time',)``) names evaluators of :data:`EVALUATORS`.
    Deterministic for its inputs (seeded road, exact simulation, closed-form spectra), so any
    executor gives the same rows.
    """
    from msg_tools.blas import one_blas_thread

    # One BLAS thread per task, whatever the executor: the pool (or Dask) is the parallelism
    # (P workers x P BLAS threads would oversubscribe the cores), and the models' build
    # (expm, eig, the FE solve) rounds differently with many BLAS threads (8 vs 1: 1.5e-12
    # relative in the damage, measured), so only this makes the pool, Dask workers and this
    # process give identical tables on any core count (docs/performance.md).
    with one_blas_thread():
        return _run_scenario(task)


def _run_scenario(task) -> List[Dict[str, Any]]:
    tree, scenarios, placements, mounts, coupled = task[:5]
    methods = task[5] if len(task) > 5 else ('time',)
    if isinstance(scenarios, Scenario):
        scenarios = [scenarios]
    rows = []
    for method in methods:
        evaluators = [scenario_evaluator(method, tree, s, coupled) for s in scenarios]
        for mount in mounts:
            if all(hasattr(e, 'evaluate_many') for e in evaluators):
                # every placement at once (spectral: the damages evaluated together)
                each = [e.evaluate_many(placements, mount) for e in evaluators]
                rows.extend(r for group in zip(*each) for r in group)
                continue
            for placement in placements:
                for evaluate in evaluators:        # road classes inner: shared spectra
                    rows.append(evaluate(placement, mount))
    return rows


def scenario_evaluator(method: str, tree: Dict[str, Dict[str, Any]], scenario: Scenario,
                       coupled: bool = False) -> Callable[[Placement, MountVariant],
                                                          Dict[str, Any]]:
    """The per-configuration evaluator of ``method`` for one scenario.

    Parameters
    ----------
    method : str
        ``'time'`` (simulation, rainflow, Miner) or ``'spectral'`` (closed-form stress
        spectra, spectral damage): a key of :data:`EVALUATORS`.
    tree : dict
        The study's parameter tree (``StudyPlan.tree``).
    scenario : Scenario
        Road class, speed [km/h] and seed.
    coupled : bool
        The fully coupled vehicle + component model per configuration.

    Returns
    -------
    callable
        ``evaluate(placement, mount) -> row``: one study row (``method`` among its keys).
        What a scenario shares (the road and the body motion of the time path, the vehicle's
        frequency response of the spectral path) is computed once, on the first call.
    """
    try:
        factory = EVALUATORS[method]
    except KeyError:
        raise ParameterError('--method', 'one of ' + ', '.join(sorted(EVALUATORS)),
                             method) from None
    return factory(tree, scenario, coupled)


class _TimeScenario:
    """Time-domain evaluator of one scenario: road and vehicle simulated once (one-way), then
    mounts + fatigue per configuration (``coupled``: the coupled model per configuration).
    """

    def __init__(self, tree, scenario: Scenario, coupled: bool):
        self.tree, self.scenario, self.coupled = tree, scenario, coupled
        self._ready = False
        self._stress_models: Dict[str, Any] = {}

    def _prepare(self, placement, mount) -> None:
        from suspension_sim.road import RoadProfileSource
        from suspension_sim.vehicle import VehicleStage

        from .config import params_from_tree
        base = params_from_tree(_config_tree(self.tree, self.scenario, placement, mount))
        self.dt = base.dt
        source = RoadProfileSource(base['road_profile'])
        self.road_blocks = []
        while True:
            b = source.next_block()
            if b is None:
                break
            self.road_blocks.append(b)
        self.tyre_pull = self.tyre_flag = None
        self.travel = None
        if not self.coupled:
            vehicle = VehicleStage(base['vehicle_sim'], self.dt)
            pairs = [vehicle.process_with_state(b) for b in self.road_blocks]
            self.body = [b for b, _ in pairs]
            self.body_all = np.vstack([b.samples for b in self.body])
            states = np.vstack([s.samples for _, s in pairs])
            self.travel = _three_sigma_travel(states, vehicle.state_channels)
            if hasattr(vehicle, 'tyre_pull_fraction'):       # the vehicle stage's count
                self.tyre_pull = {k: float(v) for k, v in vehicle.tyre_pull_fraction().items()}
                self.tyre_flag = vehicle.tyre_pull_flag() \
                    if hasattr(vehicle, 'tyre_pull_flag') else None
        self._ready = True

    def __call__(self, placement: Placement, mount: MountVariant) -> Dict[str, Any]:
        from fatigue_node.pipeline import FatigueStage
        from fatigue_node.stress_sources import stress_model_from_params
        from suspension_sim.mounts_stage import MountForceStage

        from .config import params_from_tree
        if not self._ready:
            self._prepare(placement, mount)
        p = params_from_tree(_config_tree(self.tree, self.scenario, placement, mount))
        stress_model = self._stress_models.get(mount.name)
        if stress_model is None:
            stress_model = stress_model_from_params(p['fatigue'], p['mount_force'])
            self._stress_models[mount.name] = stress_model
        fatigue = FatigueStage(p['fatigue'], stress_model,
                               duration_hint=p['road_profile']['duration'] or None)
        extra: Dict[str, Any] = {'method': 'time'}
        forces = _ForceStats()
        if self.coupled:
            from suspension_sim.coupled import CoupledStage
            stage = CoupledStage(p['vehicle_sim'], p['mount_force'], self.dt)
            for b in self.road_blocks:
                f = stage.process(b)
                forces.add(f.samples)
                fatigue.process(f)
            mass = _component_mass(p)
            extra.update({'mount_deflection_3sigma_m': None,
                          'suspension_travel_3sigma_m': None})
        else:
            mounts_stage = MountForceStage(p['mount_force'], self.dt, p['vehicle_sim'])
            for b in self.body:
                f = mounts_stage.process(b)
                forces.add(f.samples)
                fatigue.process(f)
            extra.update(_point_motion(self.body_all, mounts_stage))
            check = mounts_stage.deflection_check()
            extra['validity'] = {'mount_deflection': check}
            if self.tyre_flag is not None:
                extra['validity']['tyre_pull'] = self.tyre_flag
            extra['mount_deflection_3sigma_m'] = max(
                a['three_sigma_m'] for a in check['per_axis'].values())
            extra['suspension_travel_3sigma_m'] = self.travel
            mass = mounts_stage.component.mass
        extra['component_rms_acceleration_m_s2'] = forces.rms_acceleration(mass)
        fatigue.finish(residue=p['fatigue']['residue'])
        summary = fatigue.summary()
        if self.tyre_pull is not None and 'tyre_pull_fraction' not in summary:
            summary['tyre_pull_fraction'] = self.tyre_pull
        return _row(self.scenario, placement, mount, summary, extra)


def _component_mass(params) -> float:
    """The component's mass [kg] of a configuration's ``mount_force`` section."""
    from suspension_sim.component import component_params_from_dict
    return float(component_params_from_dict(params['mount_force'],
                                            params['vehicle_sim']).mass)


class _ForceStats:
    """Running mean and variance of the summed mount force per axis (x, y, z) [N]."""

    def __init__(self):
        self.n = 0
        self.s = np.zeros(3)
        self.ss = np.zeros(3)

    def add(self, samples: np.ndarray) -> None:
        f = samples[:, 1:]
        tot = np.stack([f[:, a::3].sum(axis=1) for a in range(3)], axis=1)
        self.n += tot.shape[0]
        self.s += tot.sum(axis=0)
        self.ss += np.einsum('ij,ij->j', tot, tot)

    def rms_acceleration(self, mass: float) -> Optional[float]:
        """Root mean square of the component CG's absolute translational acceleration [m/s^2]:
        ``sqrt(sum_axes var(sum of mount forces)) / m`` (the mounts are the only forces on
        the component besides gravity, whose part is the mean).
        """
        if self.n == 0 or not mass > 0:
            return None
        mean = self.s / self.n
        var = np.maximum(self.ss / self.n - mean ** 2, 0.0)
        return float(math.sqrt(float(var.sum())) / mass)


def _three_sigma_travel(states: np.ndarray, channels) -> Optional[float]:
    """Largest over the corners of 3 std of the suspension deflection ``q_susp_*`` [m]."""
    cols = [i for i, c in enumerate(channels) if c.startswith('q_susp_')]
    if not cols:
        return None
    q = states[:, cols]
    return float(3.0 * q.std(axis=0).max())


class _SpectralScenario:
    """Spectral evaluator of one scenario: closed-form stress spectra from the road spectrum
    and the chain's frequency response, spectral damage
    (:func:`suspension_fatigue.spectral.evaluate_spectral`). Independent of the road seed (no
    sampling); the vehicle's frequency response and the stress model are computed once per
    process (a :class:`~suspension_fatigue.spectral.SpectralCache` shared by the process's
    evaluators).
    """

    def __init__(self, tree, scenario: Scenario, coupled: bool,
                 methods: Sequence[str] = ('dirlik', 'tovo_benasciutti', 'zhao_baker',
                                           'narrow_band')):
        self.tree, self.scenario, self.coupled = tree, scenario, coupled
        self.methods = tuple(methods)
        self._cache = _process_spectral_cache()
        self._validated: Dict[MountVariant, Any] = {}

    #: The sections the spectral path reads (the others are not validated per evaluator).
    SECTIONS = ('road_profile', 'vehicle_sim', 'mount_force', 'fatigue')

    def _base(self, placement: Placement, mount: MountVariant):
        """``(validated parameters, their cache keys)`` of a mount variant: validated once
        (``params_from_tree`` of the spectral path's sections), keyed once
        (:func:`~suspension_fatigue.spectral.section_keys`, which leave the placement out).
        """
        from .config import PipelineParams, params_from_tree
        from .spectral import mount_keys, section_keys
        hit = self._validated.get(mount)
        if hit is None:
            tree = _config_tree(self.tree, self.scenario, placement, mount)
            first = next(iter(self._validated.values()), None)
            if first is None:
                base = params_from_tree(tree, nodes=self.SECTIONS)
                keys = section_keys(base)
            else:
                # a further mount variant of this scenario: a variant overrides mount_force
                # alone, so only that section is validated again (with the road section it
                # is reconciled with: the time step), the others are the first variant's
                part = params_from_tree(tree, nodes=('road_profile', 'mount_force'))
                base = PipelineParams(dict(first[0].sections, mount_force=part['mount_force']),
                                      part.source, part.raw)
                keys = dict(first[1], **mount_keys(base, first[1]['vehicle']))
            hit = self._validated[mount] = (base, keys)
        return hit

    def params(self, placement: Placement, mount: MountVariant):
        """The validated parameters of a configuration: validated once per mount variant
        (``params_from_tree``), then the placement's ``location`` / ``location_xyz`` set in a
        copy (the only keys a placement changes, checked values).
        """
        from .config import PipelineParams
        base = self._base(placement, mount)[0]
        mp = dict(base['mount_force'], location=placement.location)
        if placement.xyz is not None:
            mp['location_xyz'] = tuple(float(v) for v in placement.xyz)
        sections = dict(base.sections, mount_force=mp)
        return PipelineParams(sections, base.source, base.raw)

    def __call__(self, placement: Placement, mount: MountVariant) -> Dict[str, Any]:
        return self.evaluate_many([placement], mount)[0]

    def evaluate_many(self, placements: Sequence[Placement],
                      mount: MountVariant) -> List[Dict[str, Any]]:
        """The rows of several placements of one mount variant (``[self(p, mount) for p in
        placements]``, the same rows), their closed-form damages evaluated together
        (:func:`~suspension_fatigue.spectral.evaluate_spectral_many`).
        """
        from .spectral import evaluate_spectral_many
        if not placements:
            return []
        keys = self._base(placements[0], mount)[1]
        rows = evaluate_spectral_many([(self.params(p, mount), p, mount) for p in placements],
                                      coupled=self.coupled, methods=self.methods,
                                      cache=self._cache, keys=keys)
        for row in rows:
            check = row.pop('quasi_static_check', None)
            if check is not None:
                row.setdefault('validity', {})['quasi_static'] = quasi_static_flag(check)
            row['component_rms_acceleration_m_s2'] = row.get('rms_component_acceleration_m_s2')
            row['method'] = 'spectral'
        return rows


_SPECTRAL_CACHE: List[Any] = []


def _process_spectral_cache():
    """The process's :class:`~suspension_fatigue.spectral.SpectralCache` (made on first use;
    bounded by its own ``MAX_ENTRIES``): every spectral evaluator of a process shares it.
    """
    if not _SPECTRAL_CACHE:
        from .spectral import SpectralCache
        _SPECTRAL_CACHE.append(SpectralCache())
    return _SPECTRAL_CACHE[0]


def reset_spectral_cache() -> None:
    """Empty the process's spectral cache (what :func:`_process_spectral_cache` holds): the
    next spectral evaluation computes everything from its parameters again (benches: a cold
    start without a new process).
    """
    _SPECTRAL_CACHE.clear()


def clear_spectral_scenarios() -> None:
    """Forget what the process's spectral cache holds per scenario (road, speed, grid, the
    responses on it), keeping the vehicle and mount-set models (benches: a new scenario).
    """
    if _SPECTRAL_CACHE:
        _SPECTRAL_CACHE[0].clear_scenarios()


def _dirlik_scenario(tree, scenario: Scenario, coupled: bool) -> _SpectralScenario:
    """The spectral evaluator with Dirlik alone (the cheapest: ``optimize``, benches)."""
    return _SpectralScenario(tree, scenario, coupled, methods=('dirlik',))


#: method name -> factory ``(tree, scenario, coupled) -> evaluate(placement, mount) -> row``.
EVALUATORS: Dict[str, Callable] = {'time': _TimeScenario, 'spectral': _SpectralScenario,
                                   'spectral_dirlik': _dirlik_scenario}
#: ``study --method`` choices.
METHODS = ('time', 'spectral', 'both')


def _point_motion(body: np.ndarray, mounts_stage) -> Dict[str, float]:
    """Root mean square vertical displacement and acceleration of the component CG's body point."""
    x, y = (float(v) for v in mounts_stage.component.cg[:2])
    col = mounts_stage.input_channels.index          # the body-motion channels
    # small angles, ISO 8855: vertical motion of (x, y) = heave - x pitch + y roll
    z = body[:, col('heave')] - x * body[:, col('pitch')] + y * body[:, col('roll')]
    a = (body[:, col('heave_acc')] - x * body[:, col('pitch_acc')] +
         y * body[:, col('roll_acc')])
    return {'rms_point_displacement_m': float(np.sqrt(np.mean((z - z.mean()) ** 2))),
            'rms_point_acceleration_m_s2': float(np.sqrt(np.mean(a ** 2)))}


def _sort_key(row):
    return (row['road_class'], row['speed_kmh'], row['mount'], row['placement'],
            row.get('method', 'time'), row['seed'])


def run_study(plan: StudyPlan, workers: int = 0, dask_address: Optional[str] = None,
              progress: Optional[Callable[[int], None]] = None) -> List[Dict[str, Any]]:
    """Run every scenario (process pool, Dask, or in-process with ``workers=1``); sorted rows.

    ``progress(done)`` is called after each task (:meth:`StudyPlan.tasks`: one per scenario,
    its methods in it).
    """
    tasks = plan.tasks()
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
    road = plan.tree['road_profile']
    if road['input'] != 'random':       # the road is the input, not the params file's class
        label = road['input']
        for r in rows:
            r['road_class'] = label
    rows.sort(key=_sort_key)
    return rows


def _t_quantile(n: int) -> float:
    """Two-sided ``CI_LEVEL`` Student-t quantile with ``n - 1`` degrees of freedom."""
    from scipy.stats import t
    return float(t.ppf(0.5 + CI_LEVEL / 2.0, n - 1))


def miner_aggregate(damages: Sequence[float], durations_s: Sequence[float]) -> Dict[str, Any]:
    """Miner-consistent damage rate and life over seeds, with a ``CI_LEVEL`` interval.

    Parameters
    ----------
    damages : sequence of float
        Damage ``D_i`` [-] of each seed's record.
    durations_s : sequence of float
        Duration ``T_i`` [s] of each record.

    Returns
    -------
    dict
        ``damage_rate_per_s`` ``r = sum D_i / sum T_i`` [1/s]; ``life_hours`` ``sum T_i /
        sum D_i / 3600`` [h] (inf without damage, 0 for infinite damage);
        ``damage_rate_ci_per_s`` and ``life_hours_ci`` ([low, high], or None);
        ``ci_note`` (why there is no interval, else '').

    Notes
    -----
    The interval is a Student t-interval on the log damage rate, centred on the aggregated
    rate: ``ln r +- t_{0.95, n-1} s / sqrt(n)``, ``s`` the sample standard deviation of
    ``ln(D_i / T_i)`` over the ``n`` seeds. It needs ``n >= 2`` seeds with a finite, non-zero
    damage each.
    """
    D = np.asarray(damages, dtype=float)
    T = np.asarray(durations_s, dtype=float)
    Dt, Tt = math.fsum(D.tolist()), math.fsum(T.tolist())
    if math.isinf(Dt):
        rate, life = math.inf, 0.0
    elif Dt <= 0.0:
        rate, life = 0.0, math.inf
    else:
        rate, life = Dt / Tt, Tt / Dt / 3600.0
    n = D.size
    out = {'damage_rate_per_s': rate, 'life_hours': life, 'damage_rate_ci_per_s': None,
           'life_hours_ci': None, 'ci_note': ''}
    if n < 2:
        out['ci_note'] = 'one seed: no interval (run --seeds 2 or more)'
    elif not (np.isfinite(D).all() and (D > 0).all()):
        out['ci_note'] = 'a seed without damage or with infinite damage: no interval'
    else:
        logs = np.log(D / T)
        half = _t_quantile(n) * float(np.std(logs, ddof=1)) / math.sqrt(n)
        lo, hi = rate * math.exp(-half), rate * math.exp(half)
        out['damage_rate_ci_per_s'] = [lo, hi]
        out['life_hours_ci'] = [1.0 / hi / 3600.0, 1.0 / lo / 3600.0]
    return out


def _worst_flags(rows) -> Dict[str, dict]:
    """Each validity flag over seeds: the worst seed's (failing before passing, then the
    largest value). The S-N extrapolation flag is recomputed from the row's margin.
    """
    out: Dict[str, dict] = {}
    for r in rows:
        for name, flag in (r.get('validity') or {}).items():
            cur = out.get(name)
            if cur is None or (cur['ok'] and not flag['ok']) or \
                    (cur['ok'] == flag['ok'] and (flag['value'] or 0.0) > (cur['value'] or 0.0)):
                out[name] = flag
    return out


def _combined_margins(sn, n_ref: float, damage_rate: float, reference_s: float,
                      max_amplitude_pa: float, life_hours: float, life_ci=None,
                      rate_ci=None) -> Dict[str, Any]:
    """S_eq (at ``n_ref`` cycles per ``reference_s`` seconds), margin and verdict of a
    damage rate [1/s].
    """
    from fatigue_node import margins as mg
    seq = mg.equivalent_amplitude_of_damage(sn, damage_rate * reference_s, n_ref) / 1e6
    out = {'equivalent_amplitude_mpa': seq,
           'equivalent_amplitude_mpa_ci': None if rate_ci is None else
           [mg.equivalent_amplitude_of_damage(sn, v * reference_s, n_ref) / 1e6
            for v in rate_ci],
           'n_ref': n_ref, 'reference_duration_s': reference_s,
           'max_amplitude_mpa': max_amplitude_pa / 1e6,
           'knee_amplitude_mpa': sn.knee_amplitude / 1e6,
           'margin': mg.margin_of(sn.knee_amplitude, max_amplitude_pa),
           'sn_extrapolated': mg.sn_extrapolated(sn, max_amplitude_pa),
           'verdict': mg.verdict(sn, damage_rate, max_amplitude_pa, life_hours, life_ci)}
    return out


def _sn_flag(sn, max_amplitude_pa):
    from fatigue_node import margins as mg
    return mg.sn_extrapolation_flag(sn, max_amplitude_pa)


def sn_of(fatigue_params):
    """The S-N curve of a ``fatigue`` parameter section and its ``n_ref`` [cycles]."""
    from fatigue_node.pipeline import FATIGUE_SCHEMA, sn_curve_from_params
    p = FATIGUE_SCHEMA.validate(fatigue_params)
    return sn_curve_from_params(p), p['n_ref']


def aggregate(rows: Sequence[Dict[str, Any]],
              fatigue_params: Dict[str, Any]) -> List[Dict[str, Any]]:
    """One row per configuration (road class, speed, mount, placement) over its seeds.

    ``life_hours`` is Miner-consistent (total time over total damage, :func:`miner_aggregate`)
    with its ``life_hours_ci``; ``equivalent_amplitude_mpa`` is the S_eq of the aggregated
    damage rate at ``n_ref`` cycles per mean record duration ``sum T_i / n`` (for equal
    durations: of the mean damage ``sum D_i / n``), with the interval mapped through S_eq;
    ``margin`` is the knee amplitude over the largest corrected amplitude of all seeds.
    ``life_hours_mean`` / ``_min`` / ``_max`` are the per-seed lives' arithmetic mean and
    extremes (the mean overstates the life; kept for comparison).

    Parameters
    ----------
    rows : sequence of dict
        Per-seed rows (:func:`run_study`).
    fatigue_params : dict
        The ``fatigue`` section the rows were computed with (S-N curve, ``n_ref``).
    """
    sn, n_ref = sn_of(fatigue_params)
    groups: Dict[Tuple, List[Dict[str, Any]]] = {}
    for r in rows:
        key = (r['road_class'], r['speed_kmh'], r['mount'], r['placement'],
               r.get('method', 'time'))
        groups.setdefault(key, []).append(r)
    out = []
    for key in sorted(groups):
        g = groups[key]
        method = key[4]
        life = np.array([r['life_hours'] for r in g], dtype=float)
        km = np.array([np.nan if r['life_km'] is None else r['life_km'] for r in g],
                      dtype=float)
        first = g[0]
        agg = miner_aggregate([r['damage'] for r in g], [r['duration_s'] for r in g])
        if method == 'spectral':
            agg['ci_note'] = SPECTRAL_CI_NOTE
        T_mean = math.fsum(r['duration_s'] for r in g) / len(g)
        smax = max(r['max_amplitude_mpa'] for r in g) * 1e6
        row = {'road_class': key[0], 'speed_kmh': key[1], 'mount': key[2],
               'placement': key[3], 'method': method, 'location': first['location'],
               'x': first['x'],
               'y': first['y'], 'grid_i': first['grid_i'], 'grid_j': first['grid_j'],
               'seeds': len(g), 'life_hours': agg['life_hours'],
               'life_hours_ci': agg['life_hours_ci'], 'ci_note': agg['ci_note'],
               'life_km': agg['life_hours'] * key[1],
               'damage_rate_per_s': agg['damage_rate_per_s'],
               'damage_rate_ci_per_s': agg['damage_rate_ci_per_s'],
               'duration_s': math.fsum(r['duration_s'] for r in g),
               'damage': math.fsum(r['damage'] for r in g)}
        row.update(_combined_margins(sn, n_ref, agg['damage_rate_per_s'], T_mean, smax,
                                     agg['life_hours'], agg['life_hours_ci'],
                                     agg['damage_rate_ci_per_s']))
        row.update({'life_hours_mean': float(life.mean()),
                    'life_hours_min': float(life.min()), 'life_hours_max': float(life.max()),
                    'life_km_mean': float(km.mean()),
                    'damage_max': float(max(r['damage'] for r in g)),
                    'worst_probe': max(g, key=lambda r: r['damage'])['worst_probe'],
                    'rms_point_acceleration_m_s2': _mean_of(g, 'rms_point_acceleration_m_s2'),
                    'rms_point_displacement_m': _mean_of(g, 'rms_point_displacement_m'),
                    'validity': _worst_flags(g)})
        for k in CONSTRAINT_KEYS:
            if any(r.get(k) is not None for r in g):
                row[k] = _mean_of(g, k)
        if all(r.get('damage_by_method') for r in g):          # spectral: each method's
            row['damage_by_method'] = {
                m: (None if any(r['damage_by_method'].get(m) is None for r in g) else
                    math.fsum(r['damage_by_method'][m] for r in g))
                for m in first['damage_by_method']}
        row['validity']['sn_extrapolation'] = _sn_flag(sn, smax)
        if all(r.get('tyre_pull_fraction') is not None for r in g):
            T = math.fsum(r['duration_s'] for r in g)
            row['tyre_pull_fraction'] = {
                w: math.fsum(r['tyre_pull_fraction'][w] * r['duration_s'] for r in g) / T
                for w in first['tyre_pull_fraction']}
        out.append(row)
    return out


#: The per-configuration response statistics of the study rows (the ``optimize``
#: constraints; their seed mean in the table).
CONSTRAINT_KEYS = ('mount_deflection_3sigma_m', 'component_rms_acceleration_m_s2',
                   'suspension_travel_3sigma_m')
#: Why a spectral row has no interval.
SPECTRAL_CI_NOTE = 'spectral: closed form, no scatter over seeds (no interval)'


def _mean_of(rows, key):
    vals = [r[key] for r in rows if r.get(key) is not None]
    return float(np.mean(vals)) if vals else None


def duty_cycle_table(table: Sequence[Dict[str, Any]], duty: Sequence[DutyEntry],
                     fatigue_params: Dict[str, Any]) -> List[Dict[str, Any]]:
    """Per (mount, placement): the duty cycle's combined life and S_eq, beside each
    scenario's own.

    The combined damage rate is ``r = sum_j share_j r_j`` over the duty's scenarios (``r_j``
    the Miner-consistent rate of :func:`aggregate`), its life ``1 / r`` (``life_hours = 1 /
    (3600 r)``), the life in km at the duty cycle's mean speed ``sum_j share_j v_j``, and
    ``equivalent_amplitude_mpa`` the S_eq of ``r`` at ``n_ref`` cycles per mean record
    duration (the same reference as the table's rows).
    """
    sn, n_ref = sn_of(fatigue_params)
    by_key = {(r['road_class'], r['speed_kmh'], r['mount'], r['placement'],
               r.get('method', 'time')): r for r in table}
    mean_speed = math.fsum(e.share * e.speed_kmh for e in duty)
    out = []
    for mount, placement, method in sorted({(r['mount'], r['placement'],
                                             r.get('method', 'time')) for r in table}):
        parts = []
        for e in duty:
            r = by_key.get((e.road_class, e.speed_kmh, mount, placement, method))
            if r is None:
                raise ParameterError('--duty-cycle', 'scenarios the study simulated',
                                     f'road_class {e.road_class} at {e.speed_kmh:g} km/h')
            parts.append((e, r))
        rate = math.fsum(e.share * r['damage_rate_per_s'] for e, r in parts)
        life = math.inf if rate == 0 else (0.0 if math.isinf(rate) else 1.0 / rate / 3600.0)
        T_ref = math.fsum(r['reference_duration_s'] for _, r in parts) / len(parts)
        smax = max(r['max_amplitude_mpa'] for _, r in parts) * 1e6
        row = {'placement': placement, 'mount': mount, 'method': method, 'life_hours': life,
               'life_km': life * mean_speed, 'mean_speed_kmh': mean_speed,
               'damage_rate_per_s': rate}
        row.update(_combined_margins(sn, n_ref, rate, T_ref, smax, life))
        row['scenarios'] = [{'road_class': e.road_class, 'speed_kmh': e.speed_kmh,
                             'share': e.share, 'life_hours': r['life_hours'],
                             'life_hours_ci': r['life_hours_ci'],
                             'equivalent_amplitude_mpa': r['equivalent_amplitude_mpa'],
                             'damage_rate_per_s': r['damage_rate_per_s']}
                            for e, r in parts]
        out.append(row)
    return out


TABLE_COLUMNS = ('road_class', 'speed_kmh', 'mount', 'placement', 'seeds', 'life_hours',
                 'life_hours_ci', 'equivalent_amplitude_mpa', 'margin', 'life_km',
                 'worst_probe', 'rms_point_acceleration_m_s2', 'x', 'y')


def table_csv(table: Sequence[Dict[str, Any]]) -> str:
    buf = io.StringIO()
    # every row's keys, in first-seen order (rows of two methods differ in a few keys)
    names = list(dict.fromkeys(k for r in table for k in r)) if table else TABLE_COLUMNS
    w = csv.DictWriter(buf, fieldnames=names, lineterminator='\n')
    w.writeheader()
    for r in table:
        w.writerow({k: (repr(v) if isinstance(v, float) else
                        json.dumps(v) if isinstance(v, (dict, list)) else v)
                    for k, v in r.items()})
    return buf.getvalue()


def readable(value, digits: int = 3) -> str:
    """A number for text output, never ``inf``, ``nan`` or ``None``.

    ``digits`` significant digits; plain between 0.01 and 1e6 with thousands separated by a
    space (``2 950``, ``0.808``), else scientific (``1.36e+38``); infinity reads
    ``infinite``, NaN ``not a number``, None ``n/a``; other types their ``str``.
    """
    if value is None:
        return 'n/a'
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return str(value)
    v = float(value)
    if v != v:
        return 'not a number'
    if math.isinf(v):
        return 'infinite' if v > 0 else '-infinite'
    if v == 0.0:
        return '0'
    if not 0.01 <= abs(v) < 1e6:
        return f'{v:.{digits - 1}e}'
    text = f'{float(f"{v:.{digits}g}"):f}'.rstrip('0').rstrip('.')
    whole, _, frac = text.partition('.')
    sign = '-' if whole.startswith('-') else ''
    whole = whole.lstrip('-')
    groups = []
    while len(whole) > 3:
        groups.insert(0, whole[-3:])
        whole = whole[:-3]
    groups.insert(0, whole)
    return sign + ' '.join(groups) + ('.' + frac if frac else '')


def readable_life(value, unit: str = '') -> str:
    """A life for text output: :func:`readable`; infinite (no damage) reads ``no damage``."""
    if isinstance(value, float) and math.isinf(value) and value > 0:
        return 'no damage'
    text = readable(value)
    finite = isinstance(value, (int, float)) and not isinstance(value, bool) and \
        math.isfinite(value)
    return f'{text} {unit}' if unit and finite else text


def format_ci(ci, note: str = '') -> str:
    """An interval as text: ``low to high``, or why there is none (never 'None')."""
    if ci is None:
        return 'n/a (' + (note or 'no interval') + ')'
    return f'{readable_life(ci[0])} to {readable_life(ci[1])}'


def table_markdown(table: Sequence[Dict[str, Any]], grid: bool = False) -> str:
    """The aggregated table as markdown (numbers by :func:`readable`: no inf/None/nan)."""
    cols = ('road_class', 'speed_kmh', 'mount', 'placement', 'seeds', 'life_hours',
            'life_hours_ci', 'equivalent_amplitude_mpa', 'margin', 'life_km', 'worst_probe')
    if any(r.get('method', 'time') != 'time' for r in table):
        cols = cols[:4] + ('method',) + cols[4:]
    heads = {'speed_kmh': 'speed [km/h]', 'life_hours': 'life [h]',
             'life_hours_ci': f'life {CI_LEVEL * 100:g} % interval [h]',
             'equivalent_amplitude_mpa': 'S_eq [MPa]', 'life_km': 'life [km]',
             'road_class': 'road class', 'worst_probe': 'worst probe'}
    lines = ['| ' + ' | '.join(heads.get(c, c) for c in cols) + ' |', '|' + '---|' * len(cols)]
    for r in display_order(table):
        if not grid and r['location'] == 'custom':
            continue
        cells = []
        for c in cols:
            v = r[c]
            if c == 'life_hours_ci':
                note = 'closed form' if r.get('method') == 'spectral' else \
                    'one seed' if r['seeds'] == 1 else r['ci_note']
                cells.append(format_ci(v, note))
            elif c in ('life_hours', 'life_km'):
                cells.append(readable_life(v))
            elif isinstance(v, float):
                cells.append(readable(v))
            else:
                cells.append(readable(v) if v is None else str(v))
        lines.append('| ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines)


def display_order(table: Sequence[Dict[str, Any]]) -> List[Dict[str, Any]]:
    """The rows for text output: per (road class, speed, mount), the thesis locations in
    their order (corner, front, cg, center), then the other placements by name.
    """
    def key(r):
        p = r['placement']
        rank = THESIS_LOCATIONS.index(p) if p in THESIS_LOCATIONS else len(THESIS_LOCATIONS)
        return (r['road_class'], r['speed_kmh'], r['mount'], rank, p, r.get('method', 'time'))
    return sorted(table, key=key)


def verdict_lines(table: Sequence[Dict[str, Any]], grid: bool = False) -> List[str]:
    """One line per configuration: its verdict, then the validity flags that WARN."""
    out = []
    for r in display_order(table):
        if not grid and r['location'] == 'custom':
            continue
        how = '' if r.get('method', 'time') == 'time' else f", {r['method']}"
        out.append(f"- {r['placement']} ({r['road_class']} at {r['speed_kmh']:g} km/h, "
                   f"mounts {r['mount']}{how}): {r['verdict']}")
        for name, flag in sorted((r.get('validity') or {}).items()):
            if not flag['ok']:
                out.append(f"  WARN {name}: {flag['advice']}")
    return out


def duty_cycle_markdown(duty_rows: Sequence[Dict[str, Any]]) -> str:
    """The duty cycle's combined life and S_eq per placement, beside each scenario's own."""
    if not duty_rows:
        return ''
    scen = duty_rows[0]['scenarios']
    methods = any(r.get('method', 'time') != 'time' for r in duty_rows)
    heads = ['placement', 'mount'] + (['method'] if methods else []) + [
        'duty life_hours', 'duty life_km', 'duty S_eq [MPa]'] + [
        f"{s['road_class']} {s['speed_kmh']:g} km/h ({s['share']:.3g}): life_hours / S_eq"
        for s in scen]
    lines = ['| ' + ' | '.join(heads) + ' |', '|' + '---|' * len(heads)]
    for r in duty_rows:
        cells = [r['placement'], r['mount']] + ([r['method']] if methods else []) + [
            readable_life(r['life_hours']), readable_life(r['life_km']),
            readable(r['equivalent_amplitude_mpa'])]
        cells += [f"{readable_life(s['life_hours'])} / {readable(s['equivalent_amplitude_mpa'])}"
                  for s in r['scenarios']]
        lines.append('| ' + ' | '.join(cells) + ' |')
    lines.append('')
    lines.append(f"duty cycle mean speed {readable(duty_rows[0]['mean_speed_kmh'])} km/h; "
                 'combined life 1 / sum(share_i * damage_rate_i)')
    return '\n'.join(lines)


def _overlap(a, b) -> Optional[bool]:
    if a is None or b is None:
        return None
    return a[0] <= b[1] and b[0] <= a[1]


def thesis_ordering(table: Sequence[Dict[str, Any]]) -> List[Dict[str, Any]]:
    """Per (road class, speed, mount): does corner < front < cg < center hold (Table 5-2)?

    Ranks by the Miner-consistent ``life_hours``; ``not_distinguishable`` lists the
    neighbours in the ranking whose ``CI_LEVEL`` intervals overlap (``intervals`` False when
    there are none, e.g. one seed).
    """
    groups: Dict[Tuple, Dict[str, Dict[str, Any]]] = {}
    for r in table:
        if r['placement'] in THESIS_LOCATIONS:
            groups.setdefault((r['road_class'], r['speed_kmh'], r['mount'],
                               r.get('method', 'time')), {})[r['placement']] = r
    out = []
    for key in sorted(groups):
        rows = groups[key]
        lives = {loc: r['life_hours'] for loc, r in rows.items()}
        present = [loc for loc in THESIS_LOCATIONS if loc in lives]
        ranking = sorted(present, key=lambda loc: lives[loc])
        holds = ranking == present and len(present) == len(THESIS_LOCATIONS)
        intervals = all(rows[loc]['life_hours_ci'] is not None for loc in present)
        pairs = [[a, b] for a, b in zip(ranking[:-1], ranking[1:])
                 if _overlap(rows[a]['life_hours_ci'], rows[b]['life_hours_ci'])]
        out.append({'road_class': key[0], 'speed_kmh': key[1], 'mount': key[2],
                    'method': key[3], 'ranking_shortest_first': ranking,
                    'thesis_order_holds': holds,
                    'life_hours': lives, 'intervals': intervals,
                    'not_distinguishable': pairs})
    return out


def ordering_line(o: Dict[str, Any]) -> str:
    """The ranking of :func:`thesis_ordering` in words, with its distinguishability."""
    how = '' if o.get('method', 'time') == 'time' else f" ({o['method']})"
    text = (f"- {o['road_class']} at {o['speed_kmh']:g} km/h, mounts {o['mount']}{how}: "
            f"shortest life first {' < '.join(o['ranking_shortest_first'])}; thesis order "
            f"corner < front < cg < center "
            f"{'holds' if o['thesis_order_holds'] else 'does not hold'}")
    if o.get('method') == 'spectral':
        return text + ' (closed form: no intervals)'
    if not o['intervals']:
        return text + (' (no intervals, one seed or a seed without damage: not tested for '
                       'distinguishability)')
    if o['not_distinguishable']:
        return text + (f'; not distinguishable at the {CI_LEVEL * 100:g} % level (overlapping '
                       'intervals): ' +
                       ', '.join(f'{a} ~ {b}' for a, b in o['not_distinguishable']))
    return text + f'; every neighbour distinguishable at the {CI_LEVEL * 100:g} % level'


def method_comparison(table: Sequence[Dict[str, Any]]) -> List[Dict[str, Any]]:
    """Spectral beside time domain, per configuration (``study --method both``).

    For each (road class, speed, mount, placement) evaluated by both methods: each method's
    ``life_hours``, ``damage_rate_per_s`` and ``equivalent_amplitude_mpa``, the ratios
    spectral / time of the damage rate (``damage_ratio``, = the time life over the spectral
    life; ``damage_ratio_by_method``: each spectral method's) and of S_eq (``s_eq_ratio``),
    and whether the spectral life lies in the time
    domain's interval over seeds (``spectral_in_time_interval``; None without an interval).
    """
    by = {}
    for r in table:
        by.setdefault((r['road_class'], r['speed_kmh'], r['mount'], r['placement']),
                      {})[r.get('method', 'time')] = r
    out = []
    for key in sorted(by):
        pair = by[key]
        if 'time' not in pair or 'spectral' not in pair:
            continue
        t, sp = pair['time'], pair['spectral']
        rt, rs = t['damage_rate_per_s'], sp['damage_rate_per_s']
        qt, qs = t['equivalent_amplitude_mpa'], sp['equivalent_amplitude_mpa']
        ci = t.get('life_hours_ci')
        out.append({'road_class': key[0], 'speed_kmh': key[1], 'mount': key[2],
                    'placement': key[3], 'life_hours_time': t['life_hours'],
                    'life_hours_time_ci': ci, 'life_hours_spectral': sp['life_hours'],
                    'damage_rate_time_per_s': rt, 'damage_rate_spectral_per_s': rs,
                    'damage_ratio': _ratio(rs, rt),
                    'equivalent_amplitude_mpa_time': qt,
                    'equivalent_amplitude_mpa_spectral': qs, 's_eq_ratio': _ratio(qs, qt),
                    'damage_ratio_by_method': {
                        m: _ratio(None if d is None else d / sp['duration_s'], rt)
                        for m, d in (sp.get('damage_by_method') or {}).items()},
                    'spectral_in_time_interval': None if ci is None else
                    bool(ci[0] <= sp['life_hours'] <= ci[1]),
                    'seeds_time': t['seeds']})
    return out


def _ratio(a, b) -> Optional[float]:
    if a is None or b is None or b == 0 or not (math.isfinite(a) and math.isfinite(b)):
        return None
    return float(a / b)


def comparison_markdown(rows: Sequence[Dict[str, Any]]) -> str:
    """The :func:`method_comparison` rows as a markdown table."""
    if not rows:
        return ''
    heads = ['road class', 'speed [km/h]', 'mount', 'placement', 'life [h] time',
             f'time {CI_LEVEL * 100:g} % interval [h]', 'life [h] spectral',
             'damage spectral / time', 'S_eq [MPa] time', 'S_eq [MPa] spectral',
             'S_eq spectral / time']
    lines = ['| ' + ' | '.join(heads) + ' |', '|' + '---|' * len(heads)]
    for r in sorted(rows, key=lambda r: (r['road_class'], r['speed_kmh'], r['mount'],
                                         THESIS_LOCATIONS.index(r['placement'])
                                         if r['placement'] in THESIS_LOCATIONS else 99,
                                         r['placement'])):
        lines.append('| ' + ' | '.join([
            r['road_class'], readable(r['speed_kmh']), r['mount'], r['placement'],
            readable_life(r['life_hours_time']),
            format_ci(r['life_hours_time_ci'], 'one seed'),
            readable_life(r['life_hours_spectral']), readable(r['damage_ratio']),
            readable(r['equivalent_amplitude_mpa_time']),
            readable(r['equivalent_amplitude_mpa_spectral']), readable(r['s_eq_ratio'])]) + ' |')
    return '\n'.join(lines)
