"""The mounted component: a rigid body on N anti-vibration mounts, base-excited by the body.

Thesis sections 3.6 (component on four anti-vibration mounts, eqs. 3.1-3.2), 5.2 (mounting
locations) and 5.3.8 (10 mm bolts, 15 mm bolt heads). Pure numpy/scipy (no rclpy).

Model (small motion, linear, ISO 8855 axes, generalized coordinates ordered
``x, y, z, roll, pitch, yaw``)
---------------------------------------------------------------------------------------------
The vehicle body moves rigidly with heave ``z_b``, pitch ``theta`` and roll ``phi`` (no x, y, yaw:
the vehicle models have none). As a 6-vector at the body CG, ``b = S w`` with
``w = (heave, pitch, roll)`` and ``b = (0, 0, heave, roll, pitch, 0)``. A body point at ``r``
(relative to the body CG) moves by ``t + omega x r`` = ``(h*pitch, -h*roll, heave - x*pitch +
y*roll)`` for ``r = (x, y, h)``: pitch and roll move points above the CG horizontally.

The component (mass ``m``, inertia tensor ``J`` about its CG, CG at ``r_c`` in the body frame)
is carried on mounts at ``p_i`` relative to its CG (``P_i = r_c + p_i`` in the body frame). Each
mount is a zero-length 3-axis spring-damper along the component axes (parallel to the body
axes), ``K_i = diag(kx, ky, kz)``, ``R_i = diag(cx, cy, cz)``, pad and bolt in parallel:
``K = K_pad + K_bolt``, ``R = R_pad + R_bolt`` (eqs. 3.1-3.2).

With ``G(p) = [I, -[p]x]`` (3x6: rigid motion at the CG -> displacement of the point ``p``) and
the transport ``T(r) = [[I, -[r]x], [0, I]]`` (rigid motion at the body CG -> at ``r``), the
relative coordinates ``z = q - T(r_c) S w`` of the component (its motion relative to the
body-fixed frame at its rest position) obey

    M z'' + C z' + K z = -M T S w''                                      (base excitation)
    M = blockdiag(m I, J),  K = sum_i G(p_i)^T K_i G(p_i),  C = sum_i G(p_i)^T R_i G(p_i)

and the force mount ``i`` applies on the component, in the component frame, is

    F_i = -K_i G(p_i) z - R_i G(p_i) z'  (+ the static share of the weight, see ``gravity``).

So the model's inputs are the body accelerations ``heave_acc`` (m/s^2), ``pitch_acc`` and
``roll_acc`` (rad/s^2): the component is assumed at rest relative to the body at the first
sample (no spurious start transient when a recorded stream starts mid-run), and the model is
exact for any body motion. Gravity is a constant upward acceleration ``g`` of the body in this
frame; its response (the static preload of the mounts) is added as a constant so the dynamic
states stay deflections from static equilibrium. When the body pitches and rolls, gravity tilts
in the body frame: ``m g (pitch, -roll, 0)`` on the component's CG (linearized; inputs
``pitch``, ``roll`` of :func:`component_model` with ``gravity_tilt``, used by the mount stage).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Dict, List, Mapping, Optional, Tuple

import numpy as np
import scipy.linalg
import scipy.optimize

from msg_tools.errors import ParameterError
# the component's geometry and schema live on the ground floor (fatigue_node reads them too)
from msg_tools.geometry import (LOCATIONS, MOUNT_FORCE_SCHEMA, NODE,  # noqa: F401
                                default_mount_positions, mount_force_channels)
from msg_tools.geometry import PLATE_DENSITY as _DENSITY
from msg_tools.geometry import PLATE_FOOTPRINT as _PLATE
from msg_tools.geometry import PLATE_THICKNESS as _THICKNESS
from msg_tools.params import node_section

from .lti import StateSpace
from .vehicle import VEHICLE_SIM_SCHEMA

__all__ = [
    'MOUNT_FORCE_SCHEMA', 'LOCATIONS', 'DOF_NAMES', 'DEFAULT_FRONT_AXLE_X', 'BodyOutline',
    'ComponentParams', 'default_mount_positions', 'plate_inertia', 'body_outline',
    'component_cg', 'component_params_from_dict', 'transport', 'point_matrix',
    'body_input_matrix', 'mass_matrix', 'stiffness_matrix', 'damping_matrix',
    'component_model', 'tilt_equilibrium', 'static_mount_forces', 'mount_modes', 'component_modes',
    'mount_force_channels',
]

#: Generalized coordinates of a rigid body (m, m, m, rad, rad, rad).
DOF_NAMES = ('x', 'y', 'z', 'roll', 'pitch', 'yaw')

#: x of the front axle ahead of the body CG [m] when no vehicle parameters are given: the mean
#: of the FL, FR entries of the ``vehicle_sim.corner_x`` schema default (1.15 m).
DEFAULT_FRONT_AXLE_X = float(np.mean(VEHICLE_SIM_SCHEMA['corner_x'].default[:2]))


def _key(name: str) -> str:
    return f'{NODE}.{name}'


def plate_inertia(mass: float, footprint, thickness: float) -> np.ndarray:
    """Inertia tensor [kg m^2] (3, 3) of a uniform rectangular plate about its CG.

    ``Ixx = m (W^2 + t^2)/12``, ``Iyy = m (L^2 + t^2)/12``, ``Izz = m (L^2 + W^2)/12``.
    """
    L, W = (float(v) for v in footprint)
    t = float(thickness)
    return np.diag([mass * (W * W + t * t) / 12, mass * (L * L + t * t) / 12,
                    mass * (L * L + W * W) / 12])


@dataclass(frozen=True)
class BodyOutline:
    """The body's plan outline (a rectangle centred on y = 0) and mounting-surface height [m].

    ``front_x``/``rear_x``: x of the front and rear edges relative to the body CG;
    ``attachment_height``: z of the mounting surface above the body CG.
    """

    front_x: float
    length: float
    width: float
    attachment_height: float

    @property
    def rear_x(self) -> float:
        return self.front_x - self.length

    @property
    def center_x(self) -> float:
        return self.front_x - self.length / 2

    def contains(self, x, y, tol: float = 1e-9) -> bool:
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        return bool(np.all((x <= self.front_x + tol) & (x >= self.rear_x - tol) &
                           (np.abs(y) <= self.width / 2 + tol)))


def body_outline(params: Mapping[str, Any],
                 vehicle_params: Optional[Mapping[str, Any]] = None) -> BodyOutline:
    """The body outline from validated ``mount_force`` parameters.

    The front edge is ``body_front_overhang`` ahead of the front axle; the front axle is at the
    mean x of the FL and FR corners of ``vehicle_params['corner_x']`` when vehicle parameters
    are given, else at :data:`DEFAULT_FRONT_AXLE_X`.
    """
    if vehicle_params is not None and 'corner_x' in vehicle_params:
        cx = np.asarray(vehicle_params['corner_x'], dtype=float).reshape(-1)
        if cx.size != 4:
            raise ParameterError('vehicle_sim.corner_x', '4 values (FL, FR, RL, RR)', list(cx))
        front_axle = float(np.mean(cx[:2]))
    else:
        front_axle = DEFAULT_FRONT_AXLE_X
    return BodyOutline(front_axle + float(params['body_front_overhang']),
                       float(params['body_length']), float(params['body_width']),
                       float(params['attachment_height']))


def component_cg(location: str, outline: BodyOutline, footprint, mount_offsets: np.ndarray,
                 location_xyz=None) -> np.ndarray:
    """Component CG [m] (3,) in the body frame for a mounting location (thesis sec. 5.2).

    * ``corner``: the component's front-left corner on the body's front-left corner;
    * ``front``: centred laterally, its front edge on the body's front edge;
    * ``cg``: component centre over the body CG;
    * ``center``: component centre over the body outline's geometric centre;
    * ``custom``: ``location_xyz``.

    For the presets the mounts sit on the mounting surface: ``z = attachment_height -
    mean(mount z offsets)``. A footprint outside the body outline raises a ParameterError
    naming ``mount_force.location``.
    """
    L, W = (float(v) for v in footprint)
    z = outline.attachment_height - float(np.mean(mount_offsets[:, 2]))
    if location == 'corner':
        cg = np.array([outline.front_x - L / 2, outline.width / 2 - W / 2, z])
    elif location == 'front':
        cg = np.array([outline.front_x - L / 2, 0.0, z])
    elif location == 'cg':
        cg = np.array([0.0, 0.0, z])
    elif location == 'center':
        cg = np.array([outline.center_x, 0.0, z])
    elif location == 'custom':
        if location_xyz is None:
            raise ParameterError(_key('location_xyz'), 'x, y, z of the component CG in m',
                                 None)
        cg = np.asarray(location_xyz, dtype=float).reshape(3)
    else:
        raise ParameterError(_key('location'), 'one of ' + ', '.join(LOCATIONS), location)
    xs = cg[0] + np.array([L, L, -L, -L]) / 2
    ys = cg[1] + np.array([W, -W, W, -W]) / 2
    if not outline.contains(xs, ys):
        raise ParameterError(
            _key('location'),
            f'a component footprint inside the body outline (x from {outline.rear_x:.4g} to '
            f'{outline.front_x:.4g} m, |y| <= {outline.width / 2:.4g} m)',
            f'{location!r}: footprint x {xs.min():.4g}..{xs.max():.4g} m, '
            f'y {ys.min():.4g}..{ys.max():.4g} m')
    return cg


@dataclass(frozen=True)
class ComponentParams:
    """The component on its mounts, resolved to numbers (SI units, body frame axes).

    Attributes
    ----------
    mass : float
        kg.
    inertia : ndarray (3, 3)
        Inertia tensor about the component CG [kg m^2].
    cg : ndarray (3,)
        Component CG in the body frame, relative to the body CG [m].
    mount_names : tuple of str
    mount_offsets : ndarray (N, 3)
        Mount centres relative to the component CG [m] (component frame).
    mount_stiffness, mount_damping : ndarray (N, 3)
        Combined (pad + bolt) stiffness [N/m] and damping [N s/m] along x, y, z per mount.
    footprint : (float, float)
        Plate length (x) and width (y) [m].
    thickness, density : float
        Plate thickness [m]; effective plate density ``mass / (L W t)`` [kg/m^3].
    location : str
    outline : BodyOutline or None
    gravity : float
        m/s^2 (0 = no static preload).
    bolt_diameter, bolt_head_diameter : float
        m.
    """

    mass: float
    inertia: np.ndarray
    cg: np.ndarray
    mount_names: Tuple[str, ...]
    mount_offsets: np.ndarray
    mount_stiffness: np.ndarray
    mount_damping: np.ndarray
    footprint: Tuple[float, float] = _PLATE
    thickness: float = _THICKNESS
    density: float = _DENSITY
    location: str = 'custom'
    outline: Optional[BodyOutline] = None
    gravity: float = 0.0
    bolt_diameter: float = MOUNT_FORCE_SCHEMA['bolt_diameter'].default
    bolt_head_diameter: float = MOUNT_FORCE_SCHEMA['bolt_head_diameter'].default

    def __post_init__(self):
        for name in ('inertia', 'cg', 'mount_offsets', 'mount_stiffness', 'mount_damping'):
            arr = np.array(getattr(self, name), dtype=float)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        object.__setattr__(self, 'mount_names', tuple(self.mount_names))
        n = self.n_mounts
        if self.mount_offsets.shape != (n, 3) or self.mount_stiffness.shape != (n, 3) or \
                self.mount_damping.shape != (n, 3):
            raise ParameterError(_key('mount_positions'), f'(N, 3) arrays for {n} mounts',
                                 (self.mount_offsets.shape, self.mount_stiffness.shape,
                                  self.mount_damping.shape))
        if self.inertia.shape != (3, 3) or self.cg.shape != (3,):
            raise ParameterError(_key('component_inertia'), 'a (3, 3) tensor and a (3,) CG',
                                 (self.inertia.shape, self.cg.shape))

    @property
    def n_mounts(self) -> int:
        return len(self.mount_names)

    @property
    def mount_points(self) -> np.ndarray:
        """Mount centres in the body frame relative to the body CG [m], (N, 3)."""
        return self.cg + self.mount_offsets


def _per_mount(params: Mapping[str, Any], key: str, n: int) -> np.ndarray:
    values = np.asarray(params[key], dtype=float)
    if values.size == 3:
        return np.tile(values, (n, 1))
    if values.size == 3 * n:
        return values.reshape(n, 3)
    raise ParameterError(_key(key), f'3 values (x, y, z for every mount) or {3 * n} (3 per '
                         f'mount for {n} mounts)', list(params[key]))


def component_params_from_dict(params: Mapping[str, Any],
                               vehicle_params: Optional[Mapping[str, Any]] = None
                               ) -> ComponentParams:
    """Validate a ``mount_force`` section and resolve it to :class:`ComponentParams`.

    Parameters
    ----------
    params : mapping
        The ``mount_force`` ros__parameters (missing keys take the schema defaults).
    vehicle_params : mapping, optional
        The ``vehicle_sim`` section; only ``corner_x`` is used (front-axle position for the
        body outline).

    Raises
    ------
    ParameterError
        Naming ``mount_force.<key>``: unknown key, wrong type, range or array length, fewer
        than 3 mounts, a footprint off the body outline, mounts outside the footprint, a
        non-physical inertia, or mounts that do not restrain all six rigid-body motions.
    """
    p = MOUNT_FORCE_SCHEMA.validate(params)
    names = tuple(p['mount_names'])
    footprint = tuple(p['component_footprint'])
    L, W = footprint
    t = p['component_thickness']
    if p['mount_positions']:
        flat = np.asarray(p['mount_positions'], dtype=float)
        if flat.size % 3:
            raise ParameterError(_key('mount_positions'), 'x, y, z per mount (a multiple of '
                                 '3 values)', list(p['mount_positions']))
        offsets = flat.reshape(-1, 3)
    else:
        offsets = default_mount_positions(footprint, t, p['mount_inset'])
    n = offsets.shape[0]
    if n < 3:
        raise ParameterError(_key('mount_positions'), 'at least 3 mounts (9 values)',
                             list(p['mount_positions']))
    if len(names) != n:
        raise ParameterError(_key('mount_names'), f'{n} names (one per mount)', list(names))
    if len(set(names)) != n or any((not m) or (',' in m) or (m != m.strip()) for m in names):
        raise ParameterError(_key('mount_names'), 'unique non-empty names without commas or '
                             'blanks', list(names))
    tol = 1e-9
    if np.any(np.abs(offsets[:, 0]) > L / 2 + tol) or np.any(np.abs(offsets[:, 1]) > W / 2 + tol):
        raise ParameterError(_key('mount_positions'), f'mounts inside the footprint '
                             f'(|x| <= {L / 2:g} m, |y| <= {W / 2:g} m)', offsets.tolist())
    k = _per_mount(p, 'mount_stiffness', n) + _per_mount(p, 'mount_bolt_stiffness', n)
    c = _per_mount(p, 'mount_damping', n) + _per_mount(p, 'mount_bolt_damping', n)
    mass = p['component_mass'] or p['component_density'] * L * W * t
    Iv = np.asarray(p['component_inertia'], dtype=float)
    if np.all(Iv == 0):
        inertia = plate_inertia(mass, footprint, t)
    else:
        a, b, cc = Iv
        if np.any(Iv <= 0) or a + b < cc * (1 - 1e-12) or b + cc < a * (1 - 1e-12) or \
                a + cc < b * (1 - 1e-12):
            raise ParameterError(_key('component_inertia'), 'all three positive (or all 0 for '
                                 'the plate) and satisfying Ixx + Iyy >= Izz etc.', list(Iv))
        inertia = np.diag(Iv)
    outline = body_outline(p, vehicle_params)
    cg = component_cg(p['location'], outline, footprint, offsets, p['location_xyz'])
    cp = ComponentParams(mass=float(mass), inertia=inertia, cg=cg, mount_names=names,
                         mount_offsets=offsets, mount_stiffness=k, mount_damping=c,
                         footprint=footprint, thickness=t, density=mass / (L * W * t),
                         location=p['location'], outline=outline, gravity=p['gravity'],
                         bolt_diameter=p['bolt_diameter'],
                         bolt_head_diameter=p['bolt_head_diameter'])
    Kmat = stiffness_matrix(cp)
    if np.linalg.eigvalsh(Kmat).min() <= 1e-9 * np.abs(Kmat).max():
        raise ParameterError(_key('mount_stiffness'), 'mounts that restrain all six rigid-body '
                             'motions (a positive-definite 6x6 stiffness; check zero axes or '
                             'collinear mount_positions)', list(p['mount_stiffness']))
    return cp


# --- kinematics and 6x6 matrices ---------------------------------------------------------------

def _skew(r) -> np.ndarray:
    x, y, z = (float(v) for v in r)
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def point_matrix(p) -> np.ndarray:
    """``G(p) = [I, -[p]x]`` (3, 6): rigid motion (t, omega) at a CG -> displacement ``t +
    omega x p`` of the point ``p`` [m] relative to it.
    """
    return np.hstack([np.eye(3), -_skew(p)])


def transport(r) -> np.ndarray:
    """``T(r) = [[I, -[r]x], [0, I]]`` (6, 6): rigid motion at the body CG -> at the point r."""
    T = np.eye(6)
    T[:3, 3:] = -_skew(r)
    return T


def body_input_matrix() -> np.ndarray:
    """``S`` (6, 3): body (heave, pitch, roll) -> 6-vector (x, y, z, roll, pitch, yaw)."""
    S = np.zeros((6, 3))
    S[2, 0] = 1.0   # heave -> z
    S[4, 1] = 1.0   # pitch -> rotation about y
    S[3, 2] = 1.0   # roll -> rotation about x
    return S


def mass_matrix(cp: ComponentParams) -> np.ndarray:
    """``M = blockdiag(m I3, J)`` (6, 6) [kg, kg m^2] about the component CG."""
    M = np.zeros((6, 6))
    M[:3, :3] = cp.mass * np.eye(3)
    M[3:, 3:] = cp.inertia
    return M


def _assemble(cp: ComponentParams, coef: np.ndarray) -> np.ndarray:
    out = np.zeros((6, 6))
    for p, kc in zip(cp.mount_offsets, coef):
        G = point_matrix(p)
        out += G.T @ (kc[:, None] * G)
    return out


def stiffness_matrix(cp: ComponentParams) -> np.ndarray:
    """``K = sum_i G(p_i)^T K_i G(p_i)`` (6, 6) [N/m, N, N m/rad] about the component CG."""
    return _assemble(cp, cp.mount_stiffness)


def damping_matrix(cp: ComponentParams) -> np.ndarray:
    """``C = sum_i G(p_i)^T R_i G(p_i)`` (6, 6) [N s/m, N s, N m s/rad]."""
    return _assemble(cp, cp.mount_damping)


def _force_rows(cp: ComponentParams) -> Tuple[np.ndarray, np.ndarray]:
    """(3N, 6) maps of relative displacement / velocity -> mount forces on the component."""
    Fk = np.vstack([-(k[:, None] * point_matrix(p))
                    for p, k in zip(cp.mount_offsets, cp.mount_stiffness)])
    Fc = np.vstack([-(c[:, None] * point_matrix(p))
                    for p, c in zip(cp.mount_offsets, cp.mount_damping)])
    return Fk, Fc


def component_model(cp: ComponentParams, gravity_tilt: bool = False) -> StateSpace:
    """The base-excited 6-DOF component as a StateSpace.

    States ``z`` (x, y, z [m], roll, pitch, yaw [rad] of the component relative to the
    body-fixed frame) and their rates; inputs ``heave_acc`` [m/s^2], ``pitch_acc``,
    ``roll_acc`` [rad/s^2] (body accelerations at the body CG), and with ``gravity_tilt``
    also the body ``pitch`` and ``roll`` [rad]; outputs ``fx_<m>, fy_<m>, fz_<m>`` [N], the
    dynamic force of each mount on the component (no static preload).

    Gravity tilt: in the body frame, gravity ``(0, 0, -g)`` of the world reads
    ``g (sin pitch, -sin roll cos pitch, -cos roll cos pitch)``; linearized, the body's pitch
    and roll add ``m g (pitch, -roll, 0)`` to the force on the component's CG (ISO 8855:
    pitch nose-down and roll left-up positive), so a front-up pitch (``pitch < 0``) loads
    the mounts rearward and they push the component forward: sum of ``fx`` = ``-m g pitch``.
    The vertical change is of second order (left out). Scaled by ``cp.gravity``.
    """
    M, K, C = mass_matrix(cp), stiffness_matrix(cp), damping_matrix(cp)
    Minv = np.linalg.inv(M)
    A = np.zeros((12, 12))
    A[:6, 6:] = np.eye(6)
    A[6:, :6] = -Minv @ K
    A[6:, 6:] = -Minv @ C
    n_in = 5 if gravity_tilt else 3
    B = np.zeros((12, n_in))
    B[6:, :3] = -transport(cp.cg) @ body_input_matrix()
    inputs = ('heave_acc', 'pitch_acc', 'roll_acc')
    input_units = ('m/s^2', 'rad/s^2', 'rad/s^2')
    if gravity_tilt:
        B[6, 3] = cp.gravity          # x'' += g pitch  (force m g pitch at the CG, / m)
        B[7, 4] = -cp.gravity         # y'' -= g roll
        inputs += ('pitch', 'roll')
        input_units += ('rad', 'rad')
    Fk, Fc = _force_rows(cp)
    Cout = np.hstack([Fk, Fc])
    states = tuple(f'component_{d}' for d in DOF_NAMES) + \
        tuple(f'component_{d}_rate' for d in DOF_NAMES)
    units = ('m',) * 3 + ('rad',) * 3 + ('m/s',) * 3 + ('rad/s',) * 3
    outputs = mount_force_channels(cp.mount_names)[1:]
    return StateSpace(A, B, Cout, np.zeros((Cout.shape[0], n_in)), states, inputs, outputs,
                      units, input_units, ('N',) * len(outputs))


def tilt_equilibrium(cp: ComponentParams, pitch: float, roll: float) -> np.ndarray:
    """State (12,) of :func:`component_model` at rest under a constant body ``pitch`` and
    ``roll`` [rad] (zero accelerations): ``K z = m g (pitch, -roll, 0, 0, 0, 0)``, zero rates.
    """
    rhs = np.zeros(6)
    rhs[0], rhs[1] = cp.mass * cp.gravity * pitch, -cp.mass * cp.gravity * roll
    x = np.zeros(12)
    if rhs.any():
        x[:6] = np.linalg.solve(stiffness_matrix(cp), rhs)
    return x


def static_mount_forces(cp: ComponentParams) -> np.ndarray:
    """Static preload (N, 3) [N] of each mount on the component under gravity ``cp.gravity``.

    Gravity is equivalent to an upward body acceleration ``g``: ``K z_s = -M T S (g, 0, 0)``.
    """
    if cp.gravity == 0:
        return np.zeros((cp.n_mounts, 3))
    rhs = -mass_matrix(cp) @ transport(cp.cg) @ body_input_matrix() @ np.array(
        [cp.gravity, 0.0, 0.0])
    z_s = np.linalg.solve(stiffness_matrix(cp), rhs)
    Fk, _ = _force_rows(cp)
    return (Fk @ z_s).reshape(-1, 3)


# --- modal analysis ---------------------------------------------------------------------------

def _label(fractions: np.ndarray) -> str:
    order = np.argsort(fractions)[::-1]
    parts = [DOF_NAMES[order[0]]]
    if fractions[order[1]] >= 0.2:
        parts.append(DOF_NAMES[order[1]])
    return 'mount ' + '+'.join(parts)


def _align_degenerate(w2: np.ndarray, Phi: np.ndarray, M: np.ndarray,
                      rtol: float = 1e-8) -> np.ndarray:
    """Within each cluster of equal eigenvalues pick the M-orthonormal basis closest to the
    coordinate axes (a symmetric layout has equal x and y modes; eigh's basis is arbitrary).
    """
    Phi = Phi.copy()
    i = 0
    while i < len(w2):
        j = i + 1
        while j < len(w2) and abs(w2[j] - w2[i]) <= rtol * max(abs(w2[i]), 1e-300):
            j += 1
        if j - i > 1:
            Q = Phi[:, i:j]
            P = Q @ Q.T @ M              # M-orthogonal projector onto the cluster
            basis = []
            candidates = list(range(6))
            for _ in range(j - i):
                best, best_v, best_n = None, None, -1.0
                for c in candidates:
                    v = P[:, c].copy()
                    for b in basis:
                        v -= (b @ M @ v) * b
                    nrm = float(np.sqrt(max(v @ M @ v, 0.0)))
                    if nrm > best_n + 1e-12:
                        best, best_v, best_n = c, v, nrm
                candidates.remove(best)
                basis.append(best_v / best_n)
            Phi[:, i:j] = np.column_stack(basis)
        i = j
    return Phi


def mount_modes(cp: ComponentParams) -> List[Dict[str, Any]]:
    """The six rigid-body modes of the component on its mounts, sorted by frequency.

    Undamped natural frequencies and mode shapes from ``K phi = w^2 M phi``
    (``scipy.linalg.eigh``); damping ratio and damped eigenvalue from the damped state matrix,
    each complex mode matched to an undamped one by the modal assurance criterion (for
    non-proportional damping the damped mode shapes differ slightly). ``decoupling`` gives each
    coordinate's share of the modal kinetic energy (``|phi_j (M phi)_j| / sum``); the label
    names the dominant coordinate(s).

    Returns
    -------
    list of dict
        ``frequency_hz`` (undamped), ``damped_frequency_hz``, ``damping_ratio``,
        ``eigenvalue`` [re, im] (1/s), ``label``, ``shape`` (mass-normalised coordinates
        x, y, z [m], roll, pitch, yaw [rad]), ``mount_displacement`` ({mount: [dx, dy, dz]}
        of that shape), ``decoupling`` ({coordinate: energy fraction}), ``source`` 'mount'.
    """
    M, K, C = mass_matrix(cp), stiffness_matrix(cp), damping_matrix(cp)
    w2, Phi = scipy.linalg.eigh(K, M)
    Phi = _align_degenerate(w2, Phi, M)
    omega = np.sqrt(np.clip(w2, 0.0, None))
    # Damped modes of the first-order system.
    model = component_model(cp)
    lam, V = np.linalg.eig(model.A)
    upper = lam.imag > 0
    lam_u, V_u = lam[upper], V[:6, upper]
    damp = np.full(6, np.nan)
    eig = [None] * 6
    if lam_u.size:
        mac = np.zeros((6, lam_u.size))
        for i in range(6):
            for j in range(lam_u.size):
                num = abs(np.vdot(Phi[:, i], M @ V_u[:, j])) ** 2
                den = (Phi[:, i] @ M @ Phi[:, i]) * np.real(np.vdot(V_u[:, j], M @ V_u[:, j]))
                mac[i, j] = num / den
        rows, cols = scipy.optimize.linear_sum_assignment(-mac)
        for i, j in zip(rows, cols):
            damp[i] = -lam_u[j].real / abs(lam_u[j])
            eig[i] = lam_u[j]
    modes = []
    for i in range(6):
        phi = Phi[:, i]
        if np.isnan(damp[i]):   # overdamped: modal projection estimate
            damp[i] = float(phi @ C @ phi) / (2 * omega[i])
        big = np.argmax(np.abs(phi))
        phi = phi * np.sign(phi[big])
        frac = np.abs(phi * (M @ phi))
        frac = frac / frac.sum()
        lam_i = eig[i] if eig[i] is not None else complex(-damp[i] * omega[i], 0.0)
        disp = {m: (point_matrix(p) @ phi).tolist() for m, p in zip(cp.mount_names,
                                                                    cp.mount_offsets)}
        modes.append({
            'frequency_hz': float(omega[i] / (2 * np.pi)),
            'damped_frequency_hz': float(abs(lam_i.imag) / (2 * np.pi)),
            'damping_ratio': float(damp[i]),
            'eigenvalue': [float(lam_i.real), float(lam_i.imag)],
            'label': _label(frac),
            'shape': {d: float(v) for d, v in zip(DOF_NAMES, phi)},
            'mount_displacement': disp,
            'decoupling': {d: float(v) for d, v in zip(DOF_NAMES, frac)},
            'source': 'mount',
        })
    modes.sort(key=lambda m: m['frequency_hz'])
    return modes


def component_modes(params_tree: Mapping[str, Mapping[str, Any]]) -> List[Dict[str, Any]]:
    """Mount modes of the component configured in a params tree ``{node_name: section}``.

    Uses the ``mount_force`` section and, if present, ``vehicle_sim`` (front axle of the body
    outline), each with the ``**`` wildcard section overlaid. Called by
    ``suspension-fatigue modes`` when a ``mount_force`` section exists.
    """
    if NODE not in params_tree:
        raise ParameterError(NODE, 'a mount_force section in the params file', 'none')
    vehicle = node_section(params_tree, 'vehicle_sim') if 'vehicle_sim' in params_tree else None
    return mount_modes(component_params_from_dict(node_section(params_tree, NODE), vehicle))
