"""Vehicle models assembled as bond graphs from reusable sub-graphs (pure; no ROS).

Models (thesis ch. 3: quarter, half and full car bond graphs; the full car with a mounted
component, Fig. 3-20), all linear, small angles, about the static equilibrium (gravity and the
static spring preloads cancel and are left out):

``quarter_car``
    The FL corner: sprung mass = the FL corner's static share of the body mass,
    ``M * (-x_rl) / (x_fl - x_rl) / 2``; inputs ``z_fl, zd_fl``. 4 states.
``half_car``
    Pitch plane, the left track: half the body mass and half the pitch inertia on the FL and
    RL corners; inputs ``z_fl, z_rl, zd_fl, zd_rl``. 8 states.
``full_car``
    7 DOF: body heave, pitch, roll and four unsprung masses. 15 states (7 momenta, 8 spring
    deflections); one eigenvalue is exactly zero (see below).
``full_car_seat``
    ``full_car`` plus a passenger seat mass on a spring-damper at ``(seat_x, seat_y)``. 17
    states.

Sub-graphs (each a function adding elements and bonds to a :class:`BondGraph`):
:func:`add_rigid_body_hpr` (heave/pitch/roll 1-junctions with their I's), :func:`add_link`
(a spring-damper between two velocity points: one 0-junction summing the kinematic flows of
side A and, negated, of side B, then a 1-junction with C and R), lever arms as TFs (moduli
``-x`` for pitch, ``+y`` for roll, ISO 8855), tyres as links from a road flow source ``Sf``.

Conventions. Suspension state ``q_susp_<c>`` = body-corner minus unsprung displacement
(m, extension positive); tyre state ``q_tire_<c>`` = road minus unsprung displacement
(m, compression positive); momenta ``p_heave`` (N s), ``p_pitch``, ``p_roll`` (kg m^2/s),
``p_unsprung_<c>`` (N s).

Body displacements are not bond-graph states (velocity-source road inputs). They are output
exactly from the deflection states and the road elevations, which enter as extra inputs
through ``D`` only: body-corner elevation ``z_c = z_road - q_tire + q_susp``, and
``(heave, pitch, roll) = pinv(G) z_c`` with ``G`` rows ``(1, -x_i, y_i)``. This is exact
whenever the initial state is consistent with the road (``z_c(0)`` in the range of ``G``;
zero state and a road starting at zero elevation, or any static equilibrium), because
``d/dt z_c`` is then the body-point velocity, in the range of ``G``. The zero eigenvalue of
the full car is the warp combination ``w^T (q_tire + q_susp)`` with ``w^T G = 0``: it
integrates the road's warp ``w^T zd`` and stores a self-equilibrated (warp) force pattern;
the 14-state displacement form has the road elevation as input instead.

Simulation (:class:`VehicleStage`) drives the model by the elevations alone: the rate inputs
are eliminated exactly (:func:`suspension_sim.lti.rate_input_form`, ``w = x - B1 z``), so
sampled rates that do not integrate to the sampled elevations (steps, potholes, bump edges,
the warp of a random road) cannot mislead it (docs/vehicle.md).
"""
from __future__ import annotations

from typing import Dict, Optional

import numpy as np

from msg_tools.errors import ModelError, ParameterError, StateError
from msg_tools.params import Param, ParamSchema

from .bondgraph import C, I, IField, One, R, Sf, TF, Zero
from .bondgraph.graph import BondGraph
from .lti import StateSpace

__all__ = ['CORNERS', 'MODELS', 'VEHICLE_SIM_SCHEMA', 'validate_vehicle_params',
           'build_vehicle_model', 'build_full_car_with_component', 'model_corners',
           'BODY_OUTPUTS', 'add_rigid_body_hpr', 'add_link', 'body_point_kinematics',
           'VehicleStage', 'static_tyre_loads', 'THESIS_TABLE_3_1', 'GRAVITY',
           'TYRE_PULL_WARN_FRACTION', 'DYNAMICS', 'build_nonlinear_vehicle',
           'NonlinearVehicleStage']

CORNERS = ('fl', 'fr', 'rl', 'rr')
MODELS = ('quarter_car', 'half_car', 'full_car', 'full_car_seat')
#: ``vehicle_sim.dynamics``: the linear model (default) or the nonlinear one
DYNAMICS = ('linear', 'nonlinear')
#: the body-motion outputs every model has (zero rows where a model lacks the DOF)
BODY_OUTPUTS = (('body_heave', 'm'), ('body_pitch', 'rad'), ('body_roll', 'rad'),
                ('body_heave_rate', 'm/s'), ('body_pitch_rate', 'rad/s'),
                ('body_roll_rate', 'rad/s'), ('body_heave_acc', 'm/s^2'),
                ('body_pitch_acc', 'rad/s^2'), ('body_roll_acc', 'rad/s^2'))

_N = 'vehicle_sim'
VEHICLE_SIM_SCHEMA = ParamSchema(_N, (
    Param('model', 'full_car', 'vehicle model', choices=MODELS),
    Param('body_mass', 1136.0, 'sprung (body) mass M, thesis Table 3-2', 'kg', 0.0, 1e5, True),
    Param('body_roll_inertia', 460.0, 'body roll inertia Ixx about the CG, Table 3-2',
          'kg m^2', 0.0, 1e6, True),
    Param('body_pitch_inertia', 2160.0, 'body pitch inertia Iyy about the CG, Table 3-2',
          'kg m^2', 0.0, 1e6, True),
    Param('corner_x', (1.15, 1.15, -1.65, -1.65), 'corner x forward of the body CG, FL FR RL RR',
          'm', -10.0, 10.0, length=4),
    Param('corner_y', (0.5, -0.5, 0.5, -0.5), 'corner y left of the body CG, FL FR RL RR', 'm',
          -5.0, 5.0, length=4),
    Param('spring_stiffness', (36297.0, 36297.0, 19620.0, 19620.0),
          'suspension stiffness K1..K4, Table 3-2', 'N/m', 0.0, 1e8, True, length=4),
    Param('damping', (3924.0, 3924.0, 2943.0, 2943.0), 'suspension damping C1..C4, Table 3-2',
          'N s/m', 0.0, 1e7, length=4),
    Param('unsprung_mass', (63.0, 63.0, 60.0, 60.0), 'unsprung mass M1..M4, Table 3-2', 'kg',
          0.0, 1e4, True, length=4),
    Param('tire_stiffness', (200000.0,) * 4, 'tyre vertical stiffness (chosen, not in the '
          'thesis)', 'N/m', 0.0, 1e9, True, length=4),
    Param('tire_damping', (0.0,) * 4, 'tyre vertical damping', 'N s/m', 0.0, 1e6, length=4),
    Param('seat_mass', 0.0, 'seat + passenger mass (> 0 with full_car_seat)', 'kg', 0.0, 1e3),
    Param('seat_stiffness', 0.0, 'seat stiffness (> 0 with full_car_seat)', 'N/m', 0.0, 1e8),
    Param('seat_damping', 0.0, 'seat damping', 'N s/m', 0.0, 1e6),
    Param('seat_x', 0.0, 'seat x forward of the body CG', 'm', -10.0, 10.0),
    Param('seat_y', 0.0, 'seat y left of the body CG', 'm', -5.0, 5.0),
    Param('dt', 0.001, 'time step of the road stream (blocks with another step are rejected)',
          's', 0.0, 1.0, True),
    Param('viewer_max_rate_hz', 30.0, 'node: most Odometry messages per wall second (viewers; '
          '0 = no cap)', 'Hz', min=0.0, max=1e4),
    Param('odometry_decimation', 10, 'publish nav_msgs/Odometry every N-th sample', '', 1,
          1e9),
    Param('dynamics', 'linear', 'vehicle dynamics: linear (small angles, tyres always in '
          'contact, about the static equilibrium) or nonlinear (large body angles, one-sided '
          'tyres, stops, tables; quarter/half/full car; docs/vehicle.md)',
          choices=DYNAMICS),
    Param('body_yaw_inertia', 2620.0, 'body yaw inertia Izz about the CG (nonlinear only; '
          'chosen: Ixx + Iyy, a flat body)', 'kg m^2', 0.0, 1e6, True),
    Param('stop_stiffness', (0.0,) * 4, 'bump and rebound stop stiffness per corner '
          '(nonlinear only; 0 = no stops)', 'N/m', 0.0, 1e9, length=4),
    Param('bump_stop_gap', (0.07,) * 4, 'suspension compression from the static state at '
          'which the bump stop engages (nonlinear only)', 'm', 0.0, 1.0, True, length=4),
    Param('rebound_stop_gap', (0.09,) * 4, 'suspension extension from the static state at '
          'which the rebound stop engages (nonlinear only)', 'm', 0.0, 1.0, True, length=4),
    Param('spring_table_deflection', (), 'progressive spring: extension from the static '
          'state of the table points, increasing (nonlinear only; empty = linear spring)',
          'm', -1.0, 1.0, element=float),
    Param('spring_front_table_force', (), 'front spring force change from the static load '
          'at spring_table_deflection (tension +, 0 at 0; nonlinear only)', 'N', -1e7, 1e7,
          element=float),
    Param('spring_rear_table_force', (), 'rear spring force change, as the front', 'N',
          -1e7, 1e7, element=float),
    Param('damper_table_speed', (), 'damper table speeds, from 0, increasing (nonlinear '
          'only; empty = linear damping)', 'm/s', 0.0, 100.0, element=float),
    Param('damper_front_bump_force', (), 'front damper force in bump (compression) at '
          'damper_table_speed, from 0', 'N', 0.0, 1e7, element=float),
    Param('damper_front_rebound_force', (), 'front damper force in rebound (extension) at '
          'damper_table_speed, from 0', 'N', 0.0, 1e7, element=float),
    Param('damper_rear_bump_force', (), 'rear damper force in bump', 'N', 0.0, 1e7,
          element=float),
    Param('damper_rear_rebound_force', (), 'rear damper force in rebound', 'N', 0.0, 1e7,
          element=float),
))


def validate_vehicle_params(params: Dict) -> Dict:
    """Validate ``params`` (a ``vehicle_sim`` section) with :data:`VEHICLE_SIM_SCHEMA` and the
    cross-key rules; returns the full validated dict. Raises ParameterError naming the key.
    """
    p = VEHICLE_SIM_SCHEMA.validate(params)
    if p['model'] == 'full_car_seat':
        for key in ('seat_mass', 'seat_stiffness'):
            if not p[key] > 0:
                raise ParameterError(f'{_N}.{key}', 'a number > 0 with model full_car_seat',
                                     p[key])
    x, y = np.array(p['corner_x']), np.array(p['corner_y'])
    if p['model'] == 'quarter_car' or p['model'] == 'half_car':
        if not x[0] > x[2]:
            raise ParameterError(f'{_N}.corner_x', 'the FL corner forward of the RL corner',
                                 list(p['corner_x']))
    if p['model'] == 'quarter_car' and not (x[0] > 0 > x[2]):
        raise ParameterError(f'{_N}.corner_x', 'the body CG between the FL and RL axles '
                             '(x_fl > 0 > x_rl) for the quarter car load share',
                             list(p['corner_x']))
    if p['model'] in ('full_car', 'full_car_seat'):
        G = np.column_stack([np.ones(4), -x, y])
        if np.linalg.matrix_rank(G, tol=1e-9) < 3:
            raise ParameterError(f'{_N}.corner_y', 'corners not all on one line (with corner_x)',
                                 list(p['corner_y']))
    return p


def model_corners(model: str) -> tuple:
    """The corners (of :data:`CORNERS`) a model uses: quarter FL, half FL+RL, full all four."""
    return {'quarter_car': ('fl',), 'half_car': ('fl', 'rl')}.get(model, CORNERS)


# -- sub-graphs --------------------------------------------------------------------------------
def add_rigid_body_hpr(g: BondGraph, mass: float, pitch_inertia=None, roll_inertia=None,
                       prefix: str = '') -> Dict[str, str]:
    """Heave (and optionally pitch, roll) 1-junctions with their inertias.

    Returns ``{'heave': j, 'pitch': j, 'roll': j}`` junction names (only those created).
    States ``p_<prefix>heave`` (N s), ``p_<prefix>pitch``, ``p_<prefix>roll`` (kg m^2/s).
    """
    out = {}
    for dof, inertia, unit_f, unit_p in (('heave', mass, 'm/s', 'N s'),
                                         ('pitch', pitch_inertia, 'rad/s', 'kg m^2/s'),
                                         ('roll', roll_inertia, 'rad/s', 'kg m^2/s')):
        if inertia is None:
            continue
        j = f'{prefix}{dof}'
        g.add(One(j, unit_f=unit_f))
        g.add(I(f'I_{prefix}{dof}', inertia, state_name=f'p_{prefix}{dof}', state_unit=unit_p,
                unit_f=unit_f))
        g.bond(j, f'I_{prefix}{dof}')
        out[dof] = j
    return out


def body_point_kinematics(body: Dict[str, str], x: float, y: float, h: float = 0.0):
    """Flow terms of a body point's velocity (ISO 8855, small angles), per axis.

    Returns ``{'x': [(junction, modulus)], 'y': [...], 'z': [...]}`` for
    ``v = (h pitch', -h roll', heave' - x pitch' + y roll')``; zero moduli left out.
    """
    terms = {'x': [('pitch', h)], 'y': [('roll', -h)],
             'z': [('heave', 1.0), ('pitch', -x), ('roll', y)]}
    return {ax: [(body[d], m) for d, m in t if d in body and m != 0.0]
            for ax, t in terms.items()}


def add_link(g: BondGraph, name: str, side_a, side_b, stiffness: float, damping: float,
             state_name: str, unit_e: str = 'N', unit_f: str = 'm/s') -> str:
    """A spring-damper between velocity points A and B: ``F = k q + c q'``, ``q' = v_A - v_B``.

    ``side_a`` / ``side_b``: lists of ``(junction_or_source, modulus)`` whose weighted flows
    sum to the velocity of A / B. ``F`` acts on B in the positive direction and on A in the
    negative one: ``F = k (u_A - u_B) + c (v_A - v_B)`` with ``u`` displacements.
    Returns the name of the link's 0-junction (its effort is ``F``).
    """
    if not (stiffness > 0 or damping > 0):
        raise ModelError(f'link {name!r}: stiffness or damping must be > 0')
    j0 = f'{name}'
    g.add(Zero(j0, unit_e=unit_e, unit_f=unit_f))
    for sign, side in ((1.0, side_a), (-1.0, side_b)):
        for k, (src, modulus) in enumerate(side):
            m = sign * modulus
            if m == 1.0:
                g.bond(src, j0)
            else:
                tf = f'TF_{name}_{"a" if sign > 0 else "b"}{k}'
                g.add(TF(tf, m))
                g.bond(src, tf)
                g.bond(tf, j0)
    jr = f'{name}_rel'
    g.add(One(jr, unit_e=unit_e, unit_f=unit_f))
    g.bond(j0, jr)
    if stiffness > 0:
        g.add(C(f'C_{name}', 1.0 / stiffness, state_name=state_name, state_unit='m'))
        g.bond(jr, f'C_{name}')
    if damping > 0:
        g.add(R(f'R_{name}', damping))
        g.bond(jr, f'R_{name}')
    return j0


def _add_corner(g: BondGraph, c: str, body_terms, k_s, c_s, m_u, k_t, c_t) -> None:
    """Unsprung mass, tyre link from the road ``Sf``, suspension link to the body point."""
    g.add(Sf(f'road_{c}', input_name=f'zd_{c}', unit='m/s'))
    g.add(One(f'unsprung_{c}', unit_f='m/s'))
    g.add(I(f'I_unsprung_{c}', m_u, state_name=f'p_unsprung_{c}', state_unit='N s'))
    g.bond(f'unsprung_{c}', f'I_unsprung_{c}')
    add_link(g, f'tire_{c}', [(f'road_{c}', 1.0)], [(f'unsprung_{c}', 1.0)], k_t, c_t,
             f'q_tire_{c}')
    add_link(g, f'susp_{c}', body_terms, [(f'unsprung_{c}', 1.0)], k_s, c_s, f'q_susp_{c}')


def _corner_geometry(p, corners):
    idx = [CORNERS.index(c) for c in corners]
    return np.array(p['corner_x'])[idx], np.array(p['corner_y'])[idx], idx


def _assemble_vehicle(p: Dict, model: str):
    """The vehicle bond graph; returns (graph, body junctions, corners, G, dofs)."""
    corners = model_corners(model)
    x, y, idx = _corner_geometry(p, corners)
    g = BondGraph(model)
    M = p['body_mass']
    if model == 'quarter_car':
        # static load share of the FL corner: M * b / (a + b) / 2, a = x_fl, b = -x_rl
        a, b = p['corner_x'][0], -p['corner_x'][2]
        M = M * b / (a + b) / 2.0
        body = add_rigid_body_hpr(g, M)
        dofs = ('heave',)
    elif model == 'half_car':
        body = add_rigid_body_hpr(g, M / 2.0, pitch_inertia=p['body_pitch_inertia'] / 2.0)
        dofs = ('heave', 'pitch')
    else:
        body = add_rigid_body_hpr(g, M, p['body_pitch_inertia'], p['body_roll_inertia'])
        dofs = ('heave', 'pitch', 'roll')
    for c, xi, yi, i in zip(corners, x, y, idx):
        _add_corner(g, c, body_point_kinematics(body, xi, yi)['z'], p['spring_stiffness'][i],
                    p['damping'][i], p['unsprung_mass'][i], p['tire_stiffness'][i],
                    p['tire_damping'][i])
    cols = {'heave': np.ones(len(corners)), 'pitch': -x, 'roll': y}
    G = np.column_stack([cols[d] for d in dofs])
    return g, body, corners, G, dofs


def _add_body_outputs(g: BondGraph, body, corners, G, dofs, masses) -> None:
    """body_* outputs: displacements from deflections + road elevations (D), rates, accs."""
    for c in corners:
        g.add_input(f'z_{c}', 'm')
    P = np.linalg.pinv(G)            # (len(dofs), len(corners))
    for dof, unit in (('heave', 'm'), ('pitch', 'rad'), ('roll', 'rad')):
        terms = []
        if dof in dofs:
            row = P[dofs.index(dof)]
            for c, w in zip(corners, row):
                # z_c = z_road - q_tire + q_susp
                terms += [('u', f'z_{c}', w), ('x', f'q_tire_{c}', -w), ('x', f'q_susp_{c}', w)]
        g.output_terms(f'body_{dof}', terms, unit)
    for dof, unit in (('heave', 'm/s'), ('pitch', 'rad/s'), ('roll', 'rad/s')):
        terms = [('f', f'I_{dof}', 0, 1.0)] if dof in dofs else []
        g.output_terms(f'body_{dof}_rate', terms, unit)
    for dof, unit in (('heave', 'm/s^2'), ('pitch', 'rad/s^2'), ('roll', 'rad/s^2')):
        terms = [('e', f'I_{dof}', 0, 1.0 / masses[dof])] if dof in dofs else []
        g.output_terms(f'body_{dof}_acc', terms, unit)


def _add_corner_outputs(g: BondGraph, corners, p) -> None:
    for c in corners:
        g.output_terms(f'susp_deflection_{c}', [('x', f'q_susp_{c}', 1.0)], 'm')
        g.output_terms(f'susp_force_{c}', [('e', f'susp_{c}', 0, 1.0)], 'N')
        g.output_terms(f'tire_force_{c}', [('e', f'tire_{c}', 0, 1.0)], 'N')
        g.output_terms(f'unsprung_vel_{c}', [('f', f'I_unsprung_{c}', 0, 1.0)], 'm/s')


def _input_order(corners):
    return [f'z_{c}' for c in corners] + [f'zd_{c}' for c in corners]


def _body_masses(g: BondGraph, dofs):
    return {d: g.element(f'I_{d}').parameter for d in dofs}


def build_vehicle_model(params: Dict) -> StateSpace:
    """The vehicle model of ``params['model']`` as a state-space model (from its bond graph).

    Parameters
    ----------
    params : dict
        A ``vehicle_sim`` parameter section (validated with :data:`VEHICLE_SIM_SCHEMA`; missing
        keys take the defaults, unknown keys are an error).

    Returns
    -------
    StateSpace
        Inputs ``z_<c>`` (m, road elevation, enters through D only) then ``zd_<c>`` (m/s, road
        velocity) for the model's corners (:func:`model_corners`); outputs
        :data:`BODY_OUTPUTS`, then per corner ``susp_deflection_<c>`` (m), ``susp_force_<c>``,
        ``tire_force_<c>`` (N, dynamic part), ``unsprung_vel_<c>`` (m/s), and for the seat
        model ``seat_heave`` (m), ``seat_vel`` (m/s), ``seat_acc`` (m/s^2).
    """
    p = validate_vehicle_params(params)
    model = p['model']
    g, body, corners, G, dofs = _assemble_vehicle(p, model)
    if model == 'full_car_seat':
        sx, sy = p['seat_x'], p['seat_y']
        g.add(One('seat', unit_f='m/s'))
        g.add(I('I_seat', p['seat_mass'], state_name='p_seat', state_unit='N s'))
        g.bond('seat', 'I_seat')
        add_link(g, 'seat_link', body_point_kinematics(body, sx, sy)['z'], [('seat', 1.0)],
                 p['seat_stiffness'], p['seat_damping'], 'q_seat')
    _add_body_outputs(g, body, corners, G, dofs, _body_masses(g, dofs))
    _add_corner_outputs(g, corners, p)
    if model == 'full_car_seat':
        P = np.linalg.pinv(G)
        sx, sy = p['seat_x'], p['seat_y']
        # seat elevation = body point elevation - q_seat (q_seat = body point - seat)
        point = np.array([1.0, -sx, sy]) @ P
        terms = [('x', 'q_seat', -1.0)]
        for c, w in zip(corners, point):
            terms += [('u', f'z_{c}', w), ('x', f'q_tire_{c}', -w), ('x', f'q_susp_{c}', w)]
        g.output_terms('seat_heave', terms, 'm')
        g.output_terms('seat_vel', [('f', 'I_seat', 0, 1.0)], 'm/s')
        g.output_terms('seat_acc', [('e', 'I_seat', 0, 1.0 / p['seat_mass'])], 'm/s^2')
    return g.state_space(input_order=_input_order(corners))


def _as_array(name, value, shape):
    a = np.asarray(value, dtype=float)
    if a.shape != shape or not np.isfinite(a).all():
        raise ParameterError(name, f'a finite array of shape {shape}', a.shape
                             if a.shape != shape else value)
    return a


def build_full_car_with_component(vehicle_params: Dict, component_mass: float,
                                  component_inertia, component_cg, mount_points,
                                  mount_stiffness, mount_damping) -> StateSpace:
    """Full car (7 DOF) with a rigid component on N three-axis mounts (thesis Fig. 3-20).

    The vehicle body moves in heave, pitch and roll only (its x, y and yaw are held); the
    component is a 6-DOF rigid body (translations of its CG and small rotations, linearized
    Euler equations ``J w' = torque``). Mount ``i`` joins the body point ``r_i`` to the
    component point at the same place (``d_i = r_i - component_cg`` from the component CG)
    with a spring ``k_i`` and damper ``c_i`` per body axis; the mount force on the component
    is ``F = K (u_body(r_i) - u_component(r_i)) + C (rates)``. Axes ISO 8855 body frame (the
    component frame coincides with it for small motion). An axis with both ``k`` and ``c``
    zero is left free.

    Parameters
    ----------
    vehicle_params : dict
        A ``vehicle_sim`` section (its ``model`` is ignored: always the full car).
    component_mass : float
        kg, > 0.
    component_inertia : array_like, (3, 3)
        Inertia tensor about the component CG in body axes, kg m^2, symmetric positive definite.
    component_cg : array_like, (3,)
        Component CG relative to the body CG, body frame, m.
    mount_points : array_like, (N, 3)
        Attachment points relative to the body CG, body frame, m.
    mount_stiffness, mount_damping : array_like, (N, 3)
        Per mount and axis (x, y, z): N/m (>= 0) and N s/m (>= 0).

    Returns
    -------
    StateSpace
        Inputs ``z_fl..z_rr`` (m), ``zd_fl..zd_rr`` (m/s); outputs :data:`BODY_OUTPUTS`, the
        corner outputs of :func:`build_vehicle_model`, ``fx_<i>, fy_<i>, fz_<i>`` (N, force of
        mount ``i`` on the component, ``i`` = 0..N-1), component CG velocity
        ``component_v{x,y,z}`` (m/s), angular velocity ``component_w{x,y,z}`` (rad/s) and CG
        acceleration ``component_a{x,y,z}`` (m/s^2). States: the full car's 15, the
        component's 6 momenta (``p_component_{x,y,z}`` N s, ``p_component_w{x,y,z}``
        kg m^2/s) and one deflection ``q_mount<i>_{x,y,z}`` (m) per stiff mount axis.
    """
    p = dict(vehicle_params)
    p['model'] = 'full_car'
    p = validate_vehicle_params(p)
    m = float(component_mass)
    if not (np.isfinite(m) and m > 0):
        raise ParameterError('component_mass', 'a positive finite mass in kg', component_mass)
    J = _as_array('component_inertia', component_inertia, (3, 3))
    cg = _as_array('component_cg', component_cg, (3,))
    pts = np.asarray(mount_points, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3 or pts.shape[0] < 1 or not np.isfinite(pts).all():
        raise ParameterError('mount_points', 'a finite array of shape (N, 3), N >= 1',
                             pts.shape)
    n_m = pts.shape[0]
    K = _as_array('mount_stiffness', mount_stiffness, (n_m, 3))
    Cd = _as_array('mount_damping', mount_damping, (n_m, 3))
    for name, arr in (('mount_stiffness', K), ('mount_damping', Cd)):
        if (arr < 0).any():
            raise ParameterError(name, 'values >= 0', arr.tolist())
    if not np.allclose(J, J.T, rtol=1e-9, atol=0) or np.linalg.eigvalsh(J).min() <= 0:
        raise ParameterError('component_inertia', 'a symmetric positive definite (3, 3) '
                             'matrix in kg m^2', J.tolist())

    g, body, corners, G, dofs = _assemble_vehicle(p, 'full_car')
    comp = {}
    for ax in 'xyz':
        j = f'component_v{ax}'
        g.add(One(j, unit_f='m/s'))
        g.add(I(f'I_component_{ax}', m, state_name=f'p_component_{ax}', state_unit='N s'))
        g.bond(j, f'I_component_{ax}')
        comp[ax] = j
    g.add(IField('J_component', J,
                 state_names=('p_component_wx', 'p_component_wy', 'p_component_wz'),
                 state_unit='kg m^2/s'))
    for ax in 'xyz':
        j = f'component_w{ax}'
        g.add(One(j, unit_f='rad/s'))
        comp['w' + ax] = j
    for ax in 'xyz':
        g.bond(comp['w' + ax], 'J_component')
    mount_junctions = []
    for i in range(n_m):
        r = pts[i]
        d = r - cg
        kin_b = body_point_kinematics(body, r[0], r[1], r[2])
        # component point velocity v_c + w x d
        kin_c = {'x': [(comp['x'], 1.0), (comp['wy'], d[2]), (comp['wz'], -d[1])],
                 'y': [(comp['y'], 1.0), (comp['wz'], d[0]), (comp['wx'], -d[2])],
                 'z': [(comp['z'], 1.0), (comp['wx'], d[1]), (comp['wy'], -d[0])]}
        js = {}
        for a, ax in enumerate('xyz'):
            if K[i, a] > 0 or Cd[i, a] > 0:
                js[ax] = add_link(g, f'mount{i}_{ax}', kin_b[ax],
                                  [(jn, mod) for jn, mod in kin_c[ax] if mod != 0.0],
                                  K[i, a], Cd[i, a], f'q_mount{i}_{ax}')
        mount_junctions.append(js)
    _add_body_outputs(g, body, corners, G, dofs, _body_masses(g, dofs))
    _add_corner_outputs(g, corners, p)
    for i, js in enumerate(mount_junctions):
        for ax in 'xyz':
            terms = [('e', js[ax], 0, 1.0)] if ax in js else []
            g.output_terms(f'f{ax}_{i}', terms, 'N')
    for ax in 'xyz':
        g.output_terms(f'component_v{ax}', [('f', f'I_component_{ax}', 0, 1.0)], 'm/s')
    for a, ax in enumerate('xyz'):
        g.output_terms(f'component_w{ax}', [('f', 'J_component', a, 1.0)], 'rad/s')
    for ax in 'xyz':
        g.output_terms(f'component_a{ax}', [('e', f'I_component_{ax}', 0, 1.0 / m)], 'm/s^2')
    return g.state_space(input_order=_input_order(corners))


# -- streaming stage ---------------------------------------------------------------------------
#: Standard gravity [m/s^2] (static loads of the tyre-pull check).
GRAVITY = 9.80665
#: Fraction of samples with a pulling tyre above which the stage WARNs (docs/vehicle.md).
TYRE_PULL_WARN_FRACTION = 0.01

#: The thesis' validation vehicle and seat (Table 3-1; the inertias and the seat mass, which
#: Table 3-1 leaves out, from the MATLAB listing of Appendix A: m_p = 100 kg, I_x = 400,
#: I_y = 2400 kg m^2). Front axle 1.2 m ahead of the CG, rear 1.4 m behind, left side 1 m and
#: right side 0.5 m from the CG, seat 0.25 m forward and 0.375 m left (docs/vehicle.md).
THESIS_TABLE_3_1 = {
    'model': 'full_car_seat', 'body_mass': 1100.0, 'body_roll_inertia': 400.0,
    'body_pitch_inertia': 2400.0, 'corner_x': (1.2, 1.2, -1.4, -1.4),
    'corner_y': (1.0, -0.5, 1.0, -0.5),
    'spring_stiffness': (32000.0, 32000.0, 40000.0, 40000.0),
    'damping': (2500.0, 2500.0, 2500.0, 2500.0), 'unsprung_mass': (60.0, 60.0, 85.0, 85.0),
    'tire_stiffness': (200000.0,) * 4, 'tire_damping': (0.0,) * 4, 'seat_mass': 100.0,
    'seat_stiffness': 90000.0, 'seat_damping': 2500.0, 'seat_x': 0.25, 'seat_y': 0.375,
}


def static_tyre_loads(params: Dict, g: float = GRAVITY) -> Dict[str, float]:
    """Static vertical tyre loads [N] (compression positive) of the model's corners.

    The body (and seat) weight is shared by the corner springs in series (suspension and
    tyre, ``k_eq = k k_t / (k + k_t)``) as for a rigid body on springs: the body settles by
    ``d`` with ``G^T K_eq G d = W`` (``W`` the weight and its moments about the CG; the seat's
    weight acts at ``(seat_x, seat_y)``), each corner carries ``k_eq (G d)``, and each tyre
    that plus its unsprung weight ``m_u g``. Statically determinate cases (quarter car: its
    load share; half car: the lever rule) come out as such.
    """
    p = validate_vehicle_params(params)
    model = p['model']
    corners = model_corners(model)
    x, y, idx = _corner_geometry(p, corners)
    k = np.array(p['spring_stiffness'])[idx]
    kt = np.array(p['tire_stiffness'])[idx]
    keq = k * kt / (k + kt)
    if model == 'quarter_car':
        a, b = p['corner_x'][0], -p['corner_x'][2]
        G = np.ones((1, 1))
        W = np.array([p['body_mass'] * b / (a + b) / 2.0 * g])
    elif model == 'half_car':
        G = np.column_stack([np.ones(2), -x])
        W = np.array([p['body_mass'] / 2.0 * g, 0.0])
    else:
        G = np.column_stack([np.ones(4), -x, y])
        W = np.array([p['body_mass'] * g, 0.0, 0.0])
        if model == 'full_car_seat':
            ws = p['seat_mass'] * g
            W = W + ws * np.array([1.0, -p['seat_x'], p['seat_y']])
    d = np.linalg.solve(G.T @ (keq[:, None] * G), W)
    loads = keq * (G @ d) + np.array(p['unsprung_mass'])[idx] * g
    return {c: float(f) for c, f in zip(corners, loads)}


class VehicleStage:
    """Road profile blocks in, body motion (and state) blocks out, exactly (FOH) and streaming.

    Parameters
    ----------
    params : dict
        A ``vehicle_sim`` section (validated by :data:`VEHICLE_SIM_SCHEMA`).
    dt : float
        Time step of the road stream [s].

    Notes
    -----
    Channels: :attr:`input_channels` (road elevations m, velocities m/s, FL FR RL RR),
    :attr:`output_channels` (heave m, pitch/roll rad, rates m/s and rad/s, accelerations
    m/s^2 and rad/s^2; ISO 8855: pitch nose-down positive, roll left-up positive),
    :attr:`state_channels` (``t`` then the model's states). A quarter car uses the FL corner,
    a half car FL and RL; the other corners' channels are ignored and the channels of the DOFs
    a model lacks (pitch, roll) are zero. Blocks must follow each other without gaps (the
    node checks); any split of the stream gives the same output (FOH recurrence state).

    The model is driven by the road elevations ``z_*`` alone: first-order hold in ``z``, the
    road rate being the hold's slope (:func:`suspension_sim.lti.rate_input_form`,
    docs/vehicle.md). The ``zd_*`` channels are required (the road stream carries them) but
    not read: sampled analytic rates do not integrate to the sampled elevations (steps,
    potholes, the edges of a bump, the warp of a random road).

    Tyre pull (model validity): per corner, the number of samples at which the linear tyre's
    total force ``F_static + k_t q_tire + c_t (zd - v_u)`` is below zero
    (:meth:`tyre_pull_fraction`; explicit state, so block-invariant and restored with
    :meth:`set_state`).
    """

    STATE_VERSION = 2
    input_channels = ('t', 'z_fl', 'z_fr', 'z_rl', 'z_rr', 'zd_fl', 'zd_fr', 'zd_rl', 'zd_rr')
    output_channels = ('t', 'heave', 'pitch', 'roll', 'heave_rate', 'pitch_rate', 'roll_rate',
                       'heave_acc', 'pitch_acc', 'roll_acc')

    def __new__(cls, params: Dict = None, dt: float = None):
        # vehicle_sim.dynamics chooses the model for every caller (node, pipeline, study)
        if cls is VehicleStage and isinstance(params, dict) and \
                validate_vehicle_params(params)['dynamics'] == 'nonlinear':
            return super().__new__(NonlinearVehicleStage)
        return super().__new__(cls)

    def __init__(self, params: Dict, dt: float):
        from .lti import FOHSimulator, rate_input_form
        self.params = validate_vehicle_params(params)
        dt = float(dt)
        if not (np.isfinite(dt) and dt > 0):
            raise ParameterError('dt', 'a positive finite time step in s', dt)
        self.dt = dt
        self.model = build_vehicle_model(self.params)
        corners = model_corners(self.params['model'])
        self.corners = corners
        self._inputs = [f'z_{c}' for c in corners]
        names = [n for n, _ in BODY_OUTPUTS] + [f'tire_force_{c}' for c in corners]
        self._form = rate_input_form(self.model.select_outputs(names), self._inputs,
                                     [f'zd_{c}' for c in corners])
        self._nb = len(BODY_OUTPUTS)
        # tyre forces read the rate directly only with tyre damping (D1 c_t z')
        self._D1_tyre = np.array(self._form.D1[self._nb:])
        if np.abs(self._form.D1[:self._nb]).max(initial=0.0) != 0.0:
            raise ModelError('vehicle body outputs must not read the road rate directly')
        # The simulator computes the body outputs and the tyre forces only (the model's other
        # outputs are not published): each output is the same sum over the modes and inputs
        # as in the full model, so the same numbers, for fewer columns.
        self._sim = FOHSimulator(self._form.model, dt)
        self.state_channels = ('t',) + tuple(self.model.state_names)
        self._input_columns = None
        static = static_tyre_loads(self.params)
        self._static = np.array([static[c] for c in corners])
        self._neg_static = -self._static
        self._tyre_reads_rate = bool(np.abs(self._D1_tyre).max(initial=0.0) != 0.0)
        self._pull = np.zeros(len(corners), dtype=np.int64)
        self._samples = 0
        self._z_prev = None

    def _columns_of(self, block) -> list:
        if self._input_columns is None or self._input_columns[0] != block.channels:
            from msg_tools.errors import BlockError
            missing = [c for c in self.input_channels[1:] if c not in block.channels]
            if missing:
                raise BlockError('channels', f'a channel named {missing[0]!r}',
                                 ','.join(block.channels))
            self._input_columns = (block.channels,
                                   [block.channels.index(c) for c in self._inputs])
        return self._input_columns[1]

    def _start(self, z0: np.ndarray) -> None:
        """Before the first sample: the physical state is zero (x = 0), so w = -B1 z[0]."""
        if self._sim.u_last is None and self._sim.x is None:
            self._sim.x0 = -self._form.B1 @ z0

    def _count_pull(self, tyre: np.ndarray, samples: np.ndarray, cols) -> None:
        """Add the samples whose total tyre force is below zero (``tyre`` (k, n_c), dynamic
        part without the rate feedthrough; the elevations are columns ``cols`` of
        ``samples``).
        """
        if self._tyre_reads_rate:
            z = samples[:, cols]
            prev = self._z_prev if self._samples else z[0]
            zz = np.vstack([prev[None, :], z])
            slope = np.diff(zz, axis=0) / self.dt         # backward FOH slope at each sample
            tyre = tyre + slope @ self._D1_tyre.T
        pulls = tyre < self._neg_static
        if pulls.any():                     # most blocks have no pulling tyre
            self._pull += pulls.sum(axis=0)
        self._samples += tyre.shape[0]
        self._z_prev = np.array(samples[-1, cols], dtype=float)

    def process(self, block):
        """Body motion block for a road block (same time base)."""
        # The body motion of process_with_state (the node's call), states computed and
        # dropped: the same products in the same order, so a replay from the road reproduces
        # the live body motion bit for bit (an outputs-only product may round differently).
        return self.process_with_state(block)[0]

    def process_with_state(self, block):
        """``(body_motion_block, state_block)`` for a road block."""
        from msg_tools.blocks import Block
        self._columns_of(block)
        U = block.columns(self._inputs)
        if U.shape[0]:
            self._start(U[0])
        Y, W = self._sim.step_block(U, return_states=True)
        X = self._form.states(W, U)
        if U.shape[0]:
            self._count_pull(Y[:, self._nb:], U, slice(None))
        body = Block.from_columns(block.t, np.ascontiguousarray(Y[:, :self._nb]),
                                  self.output_channels)
        state = Block.from_columns(block.t, X, self.state_channels)
        return body, state

    # -- tyre pull -----------------------------------------------------------------------------
    @property
    def static_tyre_loads(self) -> Dict[str, float]:
        """Static tyre loads [N] per corner (:func:`static_tyre_loads`)."""
        return {c: float(f) for c, f in zip(self.corners, self._static)}

    def tyre_pull_fraction(self) -> Dict[str, float]:
        """Fraction of the samples so far at which each tyre would pull (total force < 0).

        Keys ``'FL', 'FR', 'RL', 'RR'`` for the model's corners; 0.0 before any sample.
        """
        n = max(self._samples, 1)
        return {c.upper(): float(k) / n for c, k in zip(self.corners, self._pull)}

    def nonlinear_report(self) -> Optional[dict]:
        """What the nonlinear model reports (off-road and stop time, largest angles): ``None``
        for this linear model (:meth:`NonlinearVehicleStage.nonlinear_report`).
        """
        return None

    def tyre_pull_warning(self, threshold: float = TYRE_PULL_WARN_FRACTION):
        """A one-line warning when a tyre pulls in more than ``threshold`` of the samples,
        else None.
        """
        frac = self.tyre_pull_fraction()
        worst = max(frac, key=frac.get)
        if frac[worst] <= threshold:
            return None
        return (f'tyre {worst} would pull (total force < 0) in {100 * frac[worst]:.1f} % of '
                f'the samples (> {100 * threshold:g} %): the linear tyre is outside its '
                'validity; use the nonlinear tyre or a smoother road')

    def tyre_pull_flag(self, threshold: float = TYRE_PULL_WARN_FRACTION) -> dict:
        """The validity flag of the summaries: ``{'value': worst fraction, 'threshold',
        'ok', 'advice'}`` (``advice`` None when ok; the format of the other flags).
        """
        frac = self.tyre_pull_fraction()
        worst = max(frac.values()) if frac else 0.0
        return {'value': worst, 'threshold': float(threshold), 'ok': worst <= threshold,
                'advice': self.tyre_pull_warning(threshold)}

    # -- state ---------------------------------------------------------------------------------
    def get_state(self) -> dict:
        return {'version': self.STATE_VERSION, 'model': self.params['model'],
                'states': list(self.model.state_names), 'simulator': self._sim.get_state(),
                'tyre_pull': [int(k) for k in self._pull], 'samples': int(self._samples),
                'z_prev': (None if not self._samples else
                           [float(v) for v in self._z_prev])}

    def set_state(self, state: dict) -> None:
        from msg_tools.errors import StateError
        if not isinstance(state, dict) or state.get('version') != self.STATE_VERSION:
            version = state.get('version') if isinstance(state, dict) else None
            raise StateError(f'vehicle stage state version {version!r}, expected '
                             f'{self.STATE_VERSION}')
        if state.get('model') != self.params['model'] or \
                list(state.get('states', ())) != list(self.model.state_names):
            raise StateError(f'vehicle stage state is for model {state.get("model")!r} with '
                             f'other states; this stage runs {self.params["model"]!r}')
        pull = state.get('tyre_pull')
        if not isinstance(pull, list) or len(pull) != len(self.corners):
            raise StateError(f'vehicle stage state tyre_pull {pull!r}, expected '
                             f'{len(self.corners)} counts')
        self._sim.set_state(state['simulator'])
        self._pull = np.array(pull, dtype=np.int64)
        self._samples = int(state.get('samples', 0))
        if state.get('z_prev') is not None:
            self._z_prev = np.array(state['z_prev'], dtype=float)


# -- the nonlinear vehicle (vehicle_sim.dynamics: nonlinear) --------------------------------
def build_nonlinear_vehicle(params: Dict):
    """The nonlinear vehicle (:class:`suspension_sim.nonlinear.NonlinearVehicle`) of a
    ``vehicle_sim`` section (validated here): large body angles, one-sided tyres, stops,
    spring and damper tables (docs/vehicle.md, "Nonlinear vehicle").
    """
    from .nonlinear import NonlinearVehicle
    p = validate_vehicle_params(params)
    return NonlinearVehicle(p, model_corners(p['model']), static_tyre_loads(p), GRAVITY)


class NonlinearVehicleStage(VehicleStage):
    """:class:`~suspension_sim.vehicle.VehicleStage` with the nonlinear vehicle
    (``vehicle_sim.dynamics: nonlinear``): the same channels, blocks and state handling.

    Body motion: heave of the CG (m), pitch and roll = the Euler angles (rad), their rates,
    the heave acceleration and the body-frame angular accelerations (equal to the linear
    model's outputs in the small-angle limit). Validity counts instead of the tyre pull:
    samples each tyre spends off the road, samples each stop is engaged, the largest
    ``|pitch|``, ``|roll|`` (:meth:`nonlinear_report`).
    """

    STATE_VERSION = 1

    def __init__(self, params: Dict, dt: float):
        self.params = validate_vehicle_params(params)
        dt = float(dt)
        if not (np.isfinite(dt) and dt > 0):
            raise ParameterError('dt', 'a positive finite time step in s', dt)
        self.dt = dt
        from .nonlinear import NonlinearSimulator
        self.vehicle = build_nonlinear_vehicle(self.params)
        self.model = self.vehicle.model
        self.corners = self.vehicle.corners
        self._inputs = [f'z_{c}' for c in self.corners]
        self._nb = len(BODY_OUTPUTS)
        self._sim = NonlinearSimulator(self.vehicle, dt)
        self.state_channels = ('t',) + tuple(self.model.state_names)
        self._input_columns = None
        self._static = self.vehicle.static_tyre.copy()
        self._off = np.zeros(len(self.corners), dtype=np.int64)
        self._stop = np.zeros(len(self.corners), dtype=np.int64)
        self._samples = 0
        self._max_angles = [0.0, 0.0]

    def process_with_state(self, block):
        """``(body_motion_block, state_block)`` for a road block."""
        from msg_tools.blocks import Block
        self._columns_of(block)
        Z = block.columns(self._inputs)
        X, Dx, RG = self._sim.step_block(Z)
        Y = self.vehicle.body_outputs(X, Dx, Z)
        if X.shape[0]:
            self._count(RG, Y)
        body = Block.from_columns(block.t, Y, self.output_channels)
        state = Block.from_columns(block.t, X, self.state_channels)
        return body, state

    def _count(self, RG, Y):
        v = self.vehicle
        self._off += (RG[:, v.tyre_sites] == 0).sum(axis=0)
        for n, j in enumerate(v.stop_sites):
            if j is not None:
                self._stop[n] += int((RG[:, j] != 0).sum())
        self._samples += RG.shape[0]
        self._max_angles = [max(self._max_angles[0], float(np.abs(Y[:, 1]).max())),
                            max(self._max_angles[1], float(np.abs(Y[:, 2]).max()))]

    # -- validity ------------------------------------------------------------------------------
    def tyre_off_road_fraction(self) -> Dict[str, float]:
        """Fraction of the samples each tyre spent off the road (no contact force)."""
        n = max(self._samples, 1)
        return {c.upper(): float(k) / n for c, k in zip(self.corners, self._off)}

    def tyre_pull_fraction(self) -> Dict[str, float]:
        """The one-sided tyres never pull: the fraction of samples each spent off the road
        (the key the linear model uses for its pull fraction).
        """
        return self.tyre_off_road_fraction()

    def tyre_pull_warning(self, threshold: float = TYRE_PULL_WARN_FRACTION):
        """None: the nonlinear tyre lifts off instead of pulling (reported, not a warning)."""
        return None

    def tyre_pull_flag(self, threshold: float = TYRE_PULL_WARN_FRACTION) -> dict:
        frac = self.tyre_off_road_fraction()
        worst = max(frac.values()) if frac else 0.0
        return {'value': worst, 'threshold': float(threshold), 'ok': True, 'advice': None,
                'model': 'nonlinear: one-sided tyres (value = time off the road)'}

    def nonlinear_report(self) -> dict:
        """Time off the road per tyre (s and fraction), stop contact time per corner (s and
        fraction), largest |pitch| and |roll| (rad and deg), events located (lift-off,
        touch-down, stop contact) and the tabled dampers' bump/rebound side switches.
        """
        n = max(self._samples, 1)
        return {
            'dynamics': 'nonlinear',
            'tyre_off_road_s': {c.upper(): float(k) * self.dt
                                for c, k in zip(self.corners, self._off)},
            'tyre_off_road_fraction': self.tyre_off_road_fraction(),
            'stop_contact_s': {c.upper(): float(k) * self.dt
                               for c, k in zip(self.corners, self._stop)},
            'stop_contact_fraction': {c.upper(): float(k) / n
                                      for c, k in zip(self.corners, self._stop)},
            'max_abs_pitch_rad': self._max_angles[0], 'max_abs_roll_rad': self._max_angles[1],
            'max_abs_pitch_deg': float(np.degrees(self._max_angles[0])),
            'max_abs_roll_deg': float(np.degrees(self._max_angles[1])),
            'events': int(self._sim.events), 'damper_side_switches': int(self._sim.side_switches),
            'samples': int(self._samples)}

    # -- state ---------------------------------------------------------------------------------
    def get_state(self) -> dict:
        return {'version': self.STATE_VERSION, 'dynamics': 'nonlinear',
                'model': self.params['model'], 'states': list(self.model.state_names),
                'simulator': self._sim.get_state(), 'off_road': [int(k) for k in self._off],
                'stop_contact': [int(k) for k in self._stop], 'samples': int(self._samples),
                'max_angles': list(self._max_angles)}

    def set_state(self, state: dict) -> None:
        if not isinstance(state, dict) or state.get('version') != self.STATE_VERSION or \
                state.get('dynamics') != 'nonlinear':
            raise StateError('vehicle stage state is not a nonlinear vehicle state of version '
                             f'{self.STATE_VERSION}')
        if state.get('model') != self.params['model'] or \
                list(state.get('states', ())) != list(self.model.state_names):
            raise StateError(f'vehicle stage state is for model {state.get("model")!r} with '
                             f'other states; this stage runs {self.params["model"]!r}')
        for key in ('off_road', 'stop_contact'):
            if not isinstance(state.get(key), list) or len(state[key]) != len(self.corners):
                raise StateError(f'vehicle stage state {key} {state.get(key)!r}, expected '
                                 f'{len(self.corners)} counts')
        self._sim.set_state(state['simulator'])
        self._off = np.array(state['off_road'], dtype=np.int64)
        self._stop = np.array(state['stop_contact'], dtype=np.int64)
        self._samples = int(state['samples'])
        self._max_angles = [float(a) for a in state['max_angles']]
