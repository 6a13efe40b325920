"""Design optimisation: continuous parameters within bounds for the longest life (pure).

``suspension-fatigue optimize`` chooses parameters of the params tree (``--vary
node.param=LO:HI`` for a scalar, ``--vary node.param[i]=LO:HI`` for one element of an array
parameter) to maximise the component's fatigue life (``objective='life'``: minimise the
log10 of the damage rate) or to minimise its damage-equivalent amplitude (``'s_eq'``:
minimise log10 S_eq), for one scenario (road class, speed) or a duty cycle (time shares
of scenarios, the study's :func:`~suspension_fatigue.study.load_duty_cycle`), subject to
upper limits on response statistics (:data:`CONSTRAINTS`).

The search runs on the spectral (closed-form) evaluation of the study
(:func:`suspension_fatigue.study.scenario_evaluator` with ``'spectral'``): a global
``scipy.optimize.differential_evolution`` with a fixed seed on the parameters scaled to
[0, 1], the constraints as ``NonlinearConstraint`` (a candidate violating one is ranked by
its violation, never by its objective), then a local polish (SLSQP from the global
optimum, kept only when it is feasible and better). The baseline (the parameters as given)
and the optimum are then confirmed in the time domain over the same roads and seeds
(:func:`confirm_time`: the study's time-domain evaluator, Miner-aggregated over seeds with
the 90 % interval of ``docs/study.md``).

Constraint quantities (each row of a study carries them, both methods; for a duty cycle the
largest over its scenarios):

* ``mount_deflection_3sigma_m`` [m]: the largest over the mounts and axes of ``|static
  deflection| + 3 sigma`` of the mount deflection;
* ``component_rms_acceleration_m_s2`` [m/s^2]: the rms of the component CG's absolute
  translational acceleration (the summed mount forces over the mass, mean removed);
* ``suspension_travel_3sigma_m`` [m]: the largest over the corners of 3 sigma of the
  dynamic suspension deflection.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from msg_tools.errors import ParameterError

__all__ = ['Variable', 'Constraint', 'CONSTRAINTS', 'OBJECTIVES', 'parse_vary',
           'parse_constraint', 'apply_values', 'box_optimize', 'Problem', 'confirm_time',
           'grid_search', 'run_optimize']

#: Constraint names -> (unit, description).
CONSTRAINTS: Dict[str, Tuple[str, str]] = {
    'mount_deflection_3sigma_m': (
        'm', "largest over the mounts and axes of |static deflection| + 3 sigma of the "
             "mount deflection"),
    'component_rms_acceleration_m_s2': (
        'm/s^2', "rms of the component CG's absolute translational acceleration"),
    'suspension_travel_3sigma_m': (
        'm', 'largest over the corners of 3 sigma of the dynamic suspension deflection'),
}
#: Default fraction the search keeps below each constraint limit (:class:`Problem`).
DEFAULT_MARGIN = 0.02
#: Objective names -> what is minimised.
OBJECTIVES = {'life': 'log10 of the damage rate (maximises the life)',
              's_eq': 'log10 of the damage-equivalent amplitude S_eq'}

_VARY = re.compile(r'^\s*([A-Za-z_]\w*)\.([A-Za-z_]\w*)(?:\[\s*(-?\d+)\s*\])?\s*=\s*(.+?)'
                   r'\s*:\s*(.+?)\s*$')
_CONSTRAINT = re.compile(r'^\s*([A-Za-z_]\w*)\s*<=\s*(.+?)\s*$')


@dataclass(frozen=True)
class Variable:
    """One varied parameter: ``node.param`` or ``node.param[index]`` in ``[lo, hi]``."""

    node: str
    param: str
    index: Optional[int]
    lo: float
    hi: float

    @property
    def name(self) -> str:
        return f'{self.node}.{self.param}' + ('' if self.index is None else f'[{self.index}]')

    def value(self, u: float) -> float:
        """The parameter value [its unit] at the scaled coordinate ``u`` in [0, 1]."""
        return float(self.lo + (self.hi - self.lo) * float(u))


@dataclass(frozen=True)
class Constraint:
    """An upper limit ``value <= limit`` on one of :data:`CONSTRAINTS`."""

    name: str
    limit: float


def _number(text: str, what: str, option: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise ParameterError(option, f'{what} as a number', text) from None
    if not math.isfinite(v):
        raise ParameterError(option, f'{what} as a finite number', text)
    return v


def parse_vary(text: str, tree: Mapping[str, Mapping[str, Any]]) -> Variable:
    """A ``--vary`` option checked against the parameter schemas.

    Parameters
    ----------
    text : str
        ``node.param=LO:HI`` (a scalar number parameter) or ``node.param[i]=LO:HI`` (element
        ``i`` of an array of numbers).
    tree : mapping
        The validated parameter tree (``PipelineParams.as_tree()``): array lengths.

    Raises
    ------
    ParameterError
        One line: a malformed option, an unknown node or parameter, a parameter that is not
        a number, ``[i]`` on a scalar or no ``[i]`` on an array, an index out of range,
        ``LO >= HI``, a bound the schema does not allow.
    """
    from .config import NODE_SCHEMAS, schema_for
    m = _VARY.match(text)
    if not m:
        raise ParameterError('--vary', 'node.param=LO:HI or node.param[i]=LO:HI', text)
    node, param, idx, lo_t, hi_t = m.groups()
    if node not in NODE_SCHEMAS:
        raise ParameterError('--vary', 'a node among ' + ', '.join(NODE_SCHEMAS), node)
    schema = schema_for(node)
    try:
        spec = schema[param]
    except KeyError:
        raise ParameterError('--vary', f'a parameter of {node} (one of '
                             f"{', '.join(sorted(schema.names()))})",
                             f'{node}.{param}') from None
    name = f'{node}.{param}'
    if spec.kind is not float and spec.kind is not int:
        raise ParameterError(name, 'a number parameter to vary', spec.expected())
    values = tree.get(node, {}).get(param, spec.default)
    if spec.is_array:
        if idx is None:
            raise ParameterError(name, f'an element [i] of this array (0 <= i < '
                                 f'{len(values)})', 'no index')
        index = int(idx)
        if not 0 <= index < len(values):
            raise ParameterError(name, f'an index 0 <= i < {len(values)}', index)
    else:
        if idx is not None:
            raise ParameterError(name, 'no index (a scalar parameter)', f'[{idx}]')
        index = None
    lo = _number(lo_t, 'the lower bound LO', '--vary ' + name)
    hi = _number(hi_t, 'the upper bound HI', '--vary ' + name)
    if not lo < hi:
        raise ParameterError('--vary ' + name, 'LO < HI', f'{lo:g}:{hi:g}')
    var = Variable(node, param, index, lo, hi)
    label = var.name
    for bound in (lo, hi):
        if spec.is_array:
            arr = list(values)
            arr[index] = bound
            spec.check(label, arr)
        else:
            spec.check(label, bound)
    if node == 'mount_force' and param == 'location_xyz' and \
            tree.get('mount_force', {}).get('location') != 'custom':
        raise ParameterError(label, 'mount_force.location custom (--set '
                             'mount_force.location=custom)',
                             tree.get('mount_force', {}).get('location'))
    return var


def parse_constraint(text: str) -> Constraint:
    """A ``--constraint NAME<=VALUE`` option (NAME among :data:`CONSTRAINTS`, VALUE > 0)."""
    m = _CONSTRAINT.match(text)
    if not m:
        raise ParameterError('--constraint', 'NAME<=VALUE', text)
    name, val = m.groups()
    if name not in CONSTRAINTS:
        raise ParameterError('--constraint', 'a name among ' + ', '.join(CONSTRAINTS), name)
    v = _number(val, 'the limit VALUE', '--constraint ' + name)
    if not v > 0:
        raise ParameterError('--constraint ' + name, f'a limit > 0 in {CONSTRAINTS[name][0]}',
                             v)
    return Constraint(name, v)


def check_variables(variables: Sequence[Variable]) -> None:
    """No parameter (or array element) varied twice; at least one variable."""
    if not variables:
        raise ParameterError('--vary', 'at least one node.param=LO:HI', 'none')
    names = [v.name for v in variables]
    for n in names:
        if names.count(n) > 1:
            raise ParameterError('--vary', 'each parameter once', f'{n} twice')


def apply_values(tree: Mapping[str, Mapping[str, Any]], variables: Sequence[Variable],
                 values: Sequence[float]) -> Dict[str, Dict[str, Any]]:
    """A copy of ``tree`` with each variable set to its value (arrays copied)."""
    t = {k: dict(v) for k, v in tree.items()}
    for var, x in zip(variables, values):
        sec = t.setdefault(var.node, {})
        if var.index is None:
            sec[var.param] = float(x)
        else:
            arr = list(sec[var.param])
            arr[var.index] = float(x)
            sec[var.param] = arr
    return t


# -- the optimiser ---------------------------------------------------------------------------

def box_optimize(objective: Callable[[np.ndarray], float],
                 constraints: Callable[[np.ndarray], np.ndarray], n: int, n_constraints: int,
                 seed: int = 1, popsize: int = 12, maxiter: int = 60, atol: float = 0.01,
                 polish: bool = True, callback=None) -> Dict[str, Any]:
    """Minimise ``objective(u)`` over ``u`` in [0, 1]^n subject to ``constraints(u) <= 0``.

    Global: ``scipy.optimize.differential_evolution`` (seeded, Sobol initial population,
    ``NonlinearConstraint`` for the constraints: feasible candidates are ranked by the
    objective, infeasible ones by their violation); local: SLSQP from its result (kept when
    feasible and better).

    Parameters
    ----------
    objective : callable
        ``u (n,) -> float``.
    constraints : callable
        ``u (n,) -> (n_constraints,)``, feasible where every value is <= 0 (ignored when
        ``n_constraints`` is 0).
    n, n_constraints : int
    seed, popsize, maxiter : differential-evolution settings.
    atol : float
        The population has converged when the standard deviation of its objective values is
        below ``atol`` (absolute: the objectives are log10 values, so 0.01 is 2.3 % in the
        damage rate; a relative tolerance means nothing for a log10 near -40).
    polish : bool
        Run the local polish.
    callback : callable, optional
        ``callback(generation, best_u, best_f)`` after each generation.

    Returns
    -------
    dict
        ``u`` (the optimum), ``f``, ``feasible``, ``global_u``, ``global_f``, ``polished``
        (bool: the polish improved it), ``generations``, ``message``.
    """
    from scipy.optimize import NonlinearConstraint, differential_evolution, minimize
    bounds = [(0.0, 1.0)] * n
    cons = ()
    if n_constraints:
        cons = (NonlinearConstraint(lambda u: np.asarray(constraints(u), float), -np.inf,
                                    0.0),)
    gen = [0]

    def cb(intermediate_result):
        gen[0] += 1
        if callback is not None:
            callback(gen[0], np.asarray(intermediate_result.x),
                     float(intermediate_result.fun))

    res = differential_evolution(objective, bounds, seed=seed, popsize=popsize,
                                 maxiter=maxiter, tol=0.0, atol=atol, polish=False,
                                 init='sobol',
                                 constraints=cons, callback=cb, updating='immediate')
    u, f = np.clip(np.asarray(res.x, float), 0.0, 1.0), float(res.fun)

    def feasible(v):
        return not n_constraints or bool(np.all(np.asarray(constraints(v)) <= 1e-9))

    out = {'global_u': u.tolist(), 'global_f': f, 'generations': gen[0],
           'message': str(res.message), 'polished': False}
    if polish:
        kw = {}
        if n_constraints:
            kw['constraints'] = [{'type': 'ineq',
                                  'fun': lambda v: -np.asarray(constraints(v), float)}]
        loc = minimize(objective, u, method='SLSQP', bounds=bounds,
                       options={'maxiter': 50, 'ftol': 1e-10}, **kw)
        v = np.clip(np.asarray(loc.x, float), 0.0, 1.0)
        fv = float(objective(v))
        if np.isfinite(fv) and fv < f and feasible(v):
            u, f = v, fv
            out['polished'] = True
    out.update({'u': u.tolist(), 'f': f, 'feasible': feasible(u)})
    return out


def grid_search(objective: Callable[[np.ndarray], float],
                constraints: Callable[[np.ndarray], np.ndarray], n: int, n_constraints: int,
                points: int) -> Dict[str, Any]:
    """Brute force on a ``points``^n grid of [0, 1]^n: the best feasible point.

    Returns ``u``, ``f`` (None when no point is feasible), ``step`` (the grid step in u),
    ``evaluated``.
    """
    axes = [np.linspace(0.0, 1.0, points)] * n
    best_u, best_f = None, math.inf
    count = 0
    for u in np.array(np.meshgrid(*axes, indexing='ij')).reshape(n, -1).T:
        count += 1
        if n_constraints and np.any(np.asarray(constraints(u)) > 0):
            continue
        f = objective(u)
        if f < best_f:
            best_u, best_f = u.copy(), f
    return {'u': None if best_u is None else best_u.tolist(),
            'f': None if best_u is None else float(best_f), 'step': 1.0 / (points - 1),
            'evaluated': count}


# -- the problem on the study's evaluators ----------------------------------------------------

class Problem:
    """The optimisation problem on a parameter tree: variables, objective, constraints and
    the scenarios (one, or a duty cycle), evaluated by the study's evaluators.

    Parameters
    ----------
    params : PipelineParams
        The baseline parameters (road, vehicle, placement in ``mount_force.location``,
        mounts, S-N curve).
    variables : sequence of Variable
    objective : str
        A key of :data:`OBJECTIVES`.
    constraints : sequence of Constraint
    duty_cycle : sequence of DutyEntry, optional
        Scenarios and their time shares; default the params' road class and speed alone.
    coupled : bool
        The coupled vehicle + component model.
    margin : float
        The search keeps each constraint quantity ``margin`` (a fraction, default
        :data:`DEFAULT_MARGIN`) below its limit, so that the time-domain confirmation, whose
        3-sigma and rms estimates scatter by about 1 % over minutes of road, holds too.
    """

    #: The study evaluator of the search (Dirlik's damage alone: the cheapest spectral one).
    evaluator = 'spectral_dirlik'

    def __init__(self, params, variables: Sequence[Variable], objective: str = 'life',
                 constraints: Sequence[Constraint] = (), duty_cycle=None,
                 coupled: bool = False, margin: Optional[float] = None):
        from .study import DutyEntry, sn_of
        if objective not in OBJECTIVES:
            raise ParameterError('--objective', 'one of ' + ', '.join(OBJECTIVES), objective)
        check_variables(variables)
        margin = DEFAULT_MARGIN if margin is None else margin
        if isinstance(margin, bool) or not isinstance(margin, (int, float)) or \
                not 0.0 <= margin < 0.5:
            raise ParameterError('--constraint-margin', 'a fraction in [0, 0.5)', margin)
        self.margin = float(margin)
        self.params = params
        self.tree = params.as_tree()
        self.variables = list(variables)
        self.objective = objective
        self.constraints = list(constraints)
        self.coupled = coupled
        road = params['road_profile']
        #: True when the scenarios come from a duty-cycle file (else the params' road)
        self.is_duty_cycle = bool(duty_cycle)
        self.duty = list(duty_cycle) if duty_cycle else \
            [DutyEntry(road['road_class'], float(road['speed_kmh']), 1.0)]
        self.sn, self.n_ref = sn_of(self.tree['fatigue'])
        self.evaluations = 0
        self.history: List[Dict[str, Any]] = []
        self._memo: Dict[Tuple[float, ...], Dict[str, Any]] = {}
        # mount_force variables go through the study's mount variants, so the evaluators of
        # each scenario (the vehicle's frequency response) are built once and reused
        self._reuse = all(v.node == 'mount_force' for v in self.variables)
        self._evaluators: Dict[int, Any] = {}
        self.baseline_values = [self._current(v) for v in self.variables]

    def _current(self, v: Variable) -> float:
        val = self.tree[v.node][v.param]
        return float(val if v.index is None else val[v.index])

    def values_of(self, u: Sequence[float]) -> List[float]:
        """Parameter values of the scaled coordinates ``u``."""
        return [v.value(x) for v, x in zip(self.variables, u)]

    def scaled(self, values: Sequence[float]) -> List[float]:
        """Scaled coordinates of parameter values (may lie outside [0, 1])."""
        return [(x - v.lo) / (v.hi - v.lo) for v, x in zip(self.variables, values)]

    def _placement_and_mount(self, values):
        from .study import MountVariant, Placement
        mp = self.tree['mount_force']
        over = []
        if self._reuse:
            t = apply_values(self.tree, self.variables, values)['mount_force']
            over = [(k, tuple(t[k]) if isinstance(t[k], list) else t[k])
                    for k in sorted({v.param for v in self.variables})]
        loc = mp['location']
        return Placement(loc, loc), MountVariant('candidate', tuple(over))

    def tree_of(self, values: Sequence[float]) -> Dict[str, Dict[str, Any]]:
        """The parameter tree of a candidate."""
        return apply_values(self.tree, self.variables, values)

    def spectral(self, values: Sequence[float]) -> Dict[str, Any]:
        """Spectral evaluation of a candidate (memoised): ``damage_rate_per_s``,
        ``life_hours``, ``equivalent_amplitude_mpa``, the constraint quantities, each
        scenario's row, ``objective``.
        """
        key = tuple(float(x) for x in values)
        hit = self._memo.get(key)
        if hit is not None:
            return hit
        from .study import Scenario, scenario_evaluator
        placement, mount = self._placement_and_mount(values)
        tree = self.tree if self._reuse else self.tree_of(values)
        seed = int(self.tree['road_profile']['seed'])
        rows = []
        for j, e in enumerate(self.duty):
            ev = self._evaluators.get(j) if self._reuse else None
            if ev is None:
                ev = scenario_evaluator(self.evaluator, tree,
                                        Scenario(e.road_class, e.speed_kmh, seed),
                                        self.coupled)
                if self._reuse:
                    self._evaluators[j] = ev
            rows.append(ev(placement, mount))
        self.evaluations += 1
        out = combine(rows, self.duty, self.sn, self.n_ref)
        out['objective'] = self._objective_value(out)
        out['params'] = {v.name: x for v, x in zip(self.variables, key)}
        self._memo[key] = out
        self.history.append({'values': list(key), 'objective': out['objective'],
                             'feasible': self.feasible(out)})
        return out

    def _objective_value(self, ev: Mapping[str, Any]) -> float:
        q = ev['damage_rate_per_s'] if self.objective == 'life' else \
            ev['equivalent_amplitude_mpa']
        if q is None or not q > 0:
            return -300.0 if q == 0 else math.inf
        return math.log10(q) if math.isfinite(q) else math.inf

    def constraint_values(self, ev: Mapping[str, Any]) -> np.ndarray:
        """``value / (limit (1 - margin)) - 1`` per constraint (<= 0: holds with the
        search's margin).
        """
        out = []
        for c in self.constraints:
            v = ev.get(c.name)
            out.append(math.inf if v is None else v / (c.limit * (1.0 - self.margin)) - 1.0)
        return np.array(out, dtype=float)

    def feasible(self, ev: Mapping[str, Any]) -> bool:
        return bool(np.all(self.constraint_values(ev) <= 1e-9))

    def f(self, u) -> float:
        return self.spectral(self.values_of(u))['objective']

    def g(self, u) -> np.ndarray:
        return self.constraint_values(self.spectral(self.values_of(u)))


def combine(rows: Sequence[Mapping[str, Any]], duty, sn, n_ref) -> Dict[str, Any]:
    """One candidate's scenarios combined by their time shares (``docs/study.md``, duty
    cycles): the damage rate ``sum share_j D_j / T_j``, its life and S_eq (at ``n_ref``
    cycles per mean record duration), and each constraint quantity's largest value.
    """
    from .study import CONSTRAINT_KEYS, _combined_margins
    rate = math.fsum(e.share * r['damage'] / r['duration_s'] for e, r in zip(duty, rows))
    life = math.inf if rate == 0 else (0.0 if math.isinf(rate) else 1.0 / rate / 3600.0)
    T_ref = math.fsum(r['duration_s'] for r in rows) / len(rows)
    smax = max(r['max_amplitude_mpa'] for r in rows) * 1e6
    out = {'damage_rate_per_s': rate, 'life_hours': life,
           'life_km': life * math.fsum(e.share * e.speed_kmh for e in duty)}
    m = _combined_margins(sn, n_ref, rate, T_ref, smax, life)
    out.update({k: m[k] for k in ('equivalent_amplitude_mpa', 'margin', 'verdict',
                                  'max_amplitude_mpa')})
    for k in CONSTRAINT_KEYS:
        vals = [r.get(k) for r in rows]
        out[k] = None if any(v is None for v in vals) else max(vals)
    out['worst_probe'] = max(rows, key=lambda r: r['damage'])['worst_probe']
    out['scenarios'] = [{'road_class': e.road_class, 'speed_kmh': e.speed_kmh,
                         'share': e.share, 'life_hours': r['life_hours'],
                         'equivalent_amplitude_mpa': r['equivalent_amplitude_mpa']}
                        for e, r in zip(duty, rows)]
    return out


def confirm_time(problem: Problem, values: Sequence[float], seeds: int, workers: int = 1,
                 progress=None) -> Dict[str, Any]:
    """Time-domain life of a candidate over the same roads and seeds as the study takes them
    (road seeds ``seed .. seed + seeds - 1`` of each scenario), Miner-aggregated with the
    90 % interval (one scenario) or combined over the duty cycle.
    """
    from . import study
    from .config import params_from_tree
    params = params_from_tree(problem.tree_of(values))
    placement, _ = problem._placement_and_mount(values)
    plan = study.plan_study(params, ('corner',), seeds=seeds, coupled=problem.coupled,
                            duty_cycle=problem.duty if problem.is_duty_cycle else None)
    plan.placements = [placement]
    rows = study.run_study(plan, workers=workers, progress=progress)
    table = study.aggregate(rows, plan.tree['fatigue'])
    out: Dict[str, Any] = {}
    if problem.is_duty_cycle:
        d = study.duty_cycle_table(table, problem.duty, plan.tree['fatigue'])[0]
        out.update({k: d[k] for k in ('life_hours', 'life_km', 'damage_rate_per_s',
                                      'equivalent_amplitude_mpa', 'margin', 'verdict')})
        out['life_hours_ci'] = None
        out['ci_note'] = 'duty cycle: per-scenario intervals in scenarios'
        out['scenarios'] = d['scenarios']
    else:
        r = table[0]
        out.update({k: r[k] for k in ('life_hours', 'life_hours_ci', 'ci_note', 'life_km',
                                      'damage_rate_per_s', 'damage_rate_ci_per_s',
                                      'equivalent_amplitude_mpa',
                                      'equivalent_amplitude_mpa_ci', 'margin', 'verdict',
                                      'worst_probe')})
    for k in study.CONSTRAINT_KEYS:
        vals = [r.get(k) for r in table]
        out[k] = None if any(v is None for v in vals) else max(vals)
    out['seeds'] = seeds
    out['duration_s'] = float(plan.tree['road_profile']['duration'])
    return out


def _constraint_report(problem: Problem, base_s, best_s, base_t=None, best_t=None):
    out = {}
    for c in problem.constraints:
        e = {'limit': c.limit, 'unit': CONSTRAINTS[c.name][0],
             'search_limit': c.limit * (1.0 - problem.margin),
             'baseline_spectral': base_s.get(c.name), 'best_spectral': best_s.get(c.name)}
        e['holds_spectral'] = e['best_spectral'] is not None and \
            e['best_spectral'] <= c.limit * (1 + 1e-9)
        if best_t is not None:
            e['baseline_time'] = base_t.get(c.name)
            e['best_time'] = best_t.get(c.name)
            e['holds_time'] = e['best_time'] is not None and e['best_time'] <= c.limit
        out[c.name] = e
    return out


def _public(ev: Mapping[str, Any]) -> Dict[str, Any]:
    return {k: v for k, v in ev.items() if k not in ('objective', 'params')}


def run_optimize(problem: Problem, seed: int = 1, popsize: int = 12, maxiter: int = 60,
                 time_seeds: int = 3, workers: int = 1, confirm: bool = True,
                 progress=None) -> Dict[str, Any]:
    """Optimise on the spectral objective, then confirm baseline and optimum in time.

    Returns
    -------
    dict
        ``baseline`` ({params, spectral, time}), ``best`` ({params, spectral, time}),
        ``constraints`` (limit, values and whether they hold), ``evaluations`` (spectral
        evaluations of the search), ``objective``, ``variables``, ``optimizer``,
        ``convergence`` (the best feasible objective after each evaluation), ``duty_cycle``.
    """
    import time as _time
    t0 = _time.monotonic()
    n = len(problem.variables)
    base_vals = problem.baseline_values
    base_s = problem.spectral(base_vals)

    def cb(generation, u, f):
        if progress is not None:
            progress('search', generation, maxiter, f'{problem.evaluations} evaluations')

    res = box_optimize(problem.f, problem.g, n, len(problem.constraints), seed=seed,
                       popsize=popsize, maxiter=maxiter, callback=cb)
    best_vals = problem.values_of(res['u'])
    best_s = problem.spectral(best_vals)
    evaluations = problem.evaluations
    search_s = _time.monotonic() - t0
    doc: Dict[str, Any] = {
        'objective': problem.objective, 'objective_minimised': OBJECTIVES[problem.objective],
        'variables': [{'name': v.name, 'lo': v.lo, 'hi': v.hi,
                       'baseline': b} for v, b in zip(problem.variables, base_vals)],
        'baseline': {'params': {v.name: x for v, x in zip(problem.variables, base_vals)},
                     'spectral': _public(base_s)},
        'best': {'params': {v.name: x for v, x in zip(problem.variables, best_vals)},
                 'spectral': _public(best_s)},
        'evaluations': evaluations,
        'optimizer': {'global': 'scipy.optimize.differential_evolution', 'seed': seed,
                      'popsize': popsize, 'maxiter': maxiter, 'init': 'sobol',
                      'generations': res['generations'], 'message': res['message'],
                      'local': 'scipy.optimize.minimize(SLSQP)', 'polished': res['polished'],
                      'feasible': res['feasible'], 'search_wall_s': search_s},
        'duty_cycle': [{'road_class': e.road_class, 'speed_kmh': e.speed_kmh,
                        'share': e.share} for e in problem.duty],
        'convergence': _convergence(problem.history),
    }
    base_t = best_t = None
    if confirm:
        def bar(which):
            if progress is None:
                return None
            return lambda done: progress(f'time domain, {which}', done,
                                         len(problem.duty) * time_seeds, '')
        base_t = confirm_time(problem, base_vals, time_seeds, workers, bar('baseline'))
        best_t = confirm_time(problem, best_vals, time_seeds, workers, bar('optimum'))
        doc['baseline']['time'] = base_t
        doc['best']['time'] = best_t
        doc['time_life_gain'] = None if not base_t['life_hours'] else \
            best_t['life_hours'] / base_t['life_hours']
        lo_best = (best_t.get('life_hours_ci') or [None])[0]
        hi_base = (base_t.get('life_hours_ci') or [None, None])[1]
        doc['time_optimum_above_baseline_interval'] = None if lo_best is None or \
            hi_base is None else bool(lo_best > hi_base)
    doc['constraints'] = _constraint_report(problem, base_s, best_s, base_t, best_t)
    doc['spectral_life_gain'] = None if not base_s['life_hours'] else \
        best_s['life_hours'] / base_s['life_hours']
    doc['wall_time_s'] = _time.monotonic() - t0
    return doc


def _convergence(history) -> List[Optional[float]]:
    best, out = math.inf, []
    for h in history:
        if h['feasible'] and h['objective'] < best:
            best = h['objective']
        out.append(None if math.isinf(best) else best)
    return out


def sweep_lines(problem: Problem, best_values: Sequence[float], points: int = 21):
    """The objective along each parameter through the optimum (others held there):
    ``{name: {'x': [...], 'objective': [...], 'feasible': [...]}}``.
    """
    out = {}
    for i, v in enumerate(problem.variables):
        xs = np.linspace(v.lo, v.hi, points)
        objs, feas = [], []
        for x in xs:
            vals = list(best_values)
            vals[i] = float(x)
            ev = problem.spectral(vals)
            objs.append(ev['objective'])
            feas.append(problem.feasible(ev))
        out[v.name] = {'x': xs.tolist(), 'objective': objs, 'feasible': feas}
    return out
