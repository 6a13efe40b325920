"""One-way (base-excitation) vs coupled component models: how large is the error? (pure)

The pipeline's default is *one-way*: the vehicle is simulated without the component, and the
component on its mounts is driven by the body motion (:mod:`suspension_sim.component`). The
component's reaction on the body is neglected. The *coupled* model adds the same component and
mounts to the vehicle's bond graph (thesis Fig. 3-20;
:func:`suspension_sim.vehicle.build_full_car_with_component`), so the body motion includes the
reaction.

To isolate the modelling error from any discretization error, the one-way chain is formed as
one continuous LTI model: the vehicle's body-acceleration outputs feed the component model's
inputs (series connection), and both chains are simulated with the same exact FOH recurrence
on the same road samples. The streaming stage's own sampling error (FOH on the sampled body
accelerations) is reported separately.

An independent Newton-Euler derivation of the coupled full car (:func:`reference_coupled_model`)
cross-checks the bond-graph model in the tests.
"""
from __future__ import annotations

import dataclasses
from typing import Any, Dict, Mapping, Optional, Sequence

import numpy as np

from msg_tools.blocks import Block
from msg_tools.errors import BlockError, ParameterError, StateError

from .component import (ComponentParams, body_input_matrix, component_model,
                        component_params_from_dict, damping_matrix, mass_matrix, point_matrix,
                        stiffness_matrix, transport)
from .lti import FOHSimulator, StateSpace
from .mounts_stage import BODY_MOTION_CHANNELS, MountForceStage
from .road import RoadProfileSource
from .vehicle import (BODY_OUTPUTS, build_full_car_with_component, build_vehicle_model,
                      validate_vehicle_params)

__all__ = ['scaled_component', 'one_way_model', 'coupled_model', 'reference_coupled_model',
           'series', 'compare_one_way_coupled', 'MASS_RATIOS']

#: Component-to-body mass ratios of the issue's comparison.
MASS_RATIOS = (0.005, 0.02, 0.10)

_ACC_OUTPUTS = ('body_heave_acc', 'body_pitch_acc', 'body_roll_acc')


def scaled_component(cp: ComponentParams, mass: float) -> ComponentParams:
    """The same component and layout with mass ``mass`` [kg]: inertia, mount stiffness and
    damping scale with the mass, so the mount frequencies and damping ratios are unchanged.
    """
    if not (np.isfinite(mass) and mass > 0):
        raise ParameterError('component_mass', 'a positive mass in kg', mass)
    s = mass / cp.mass
    return dataclasses.replace(cp, mass=float(mass), inertia=cp.inertia * s,
                               mount_stiffness=cp.mount_stiffness * s,
                               mount_damping=cp.mount_damping * s,
                               density=cp.density * s)


def series(first: StateSpace, first_outputs: Sequence[str], second: StateSpace) -> StateSpace:
    """Series connection: ``first``'s outputs ``first_outputs`` drive ``second``'s inputs.

    States ``[x1, x2]``; inputs of ``first``; outputs of ``second``.
    """
    idx = [first.output_index(n) for n in first_outputs]
    C1, D1 = first.C[idx], first.D[idx]
    n1, n2 = first.n_states, second.n_states
    A = np.zeros((n1 + n2, n1 + n2))
    A[:n1, :n1] = first.A
    A[n1:, :n1] = second.B @ C1
    A[n1:, n1:] = second.A
    B = np.vstack([first.B, second.B @ D1])
    C = np.hstack([second.D @ C1, second.C])
    D = second.D @ D1
    return StateSpace(A, B, C, D, first.state_names + second.state_names, first.input_names,
                      second.output_names, first.state_units + second.state_units,
                      first.input_units, second.output_units)


def one_way_model(vehicle_params: Mapping[str, Any], cp: ComponentParams) -> StateSpace:
    """Vehicle without the component, then the base-excited component (series); inputs
    ``z_<c>, zd_<c>``; outputs ``fx_<m>, fy_<m>, fz_<m>`` [N] (dynamic).
    """
    p = dict(vehicle_params)
    p['model'] = 'full_car'
    return series(build_vehicle_model(p), _ACC_OUTPUTS, component_model(cp))


def coupled_model(vehicle_params: Mapping[str, Any], cp: ComponentParams) -> StateSpace:
    """The bond-graph full car with the component (vehicle issue); outputs renamed to the mount
    names and restricted to ``fx_<m>, fy_<m>, fz_<m>`` [N], then the body outputs.
    """
    model = build_full_car_with_component(dict(vehicle_params), cp.mass, cp.inertia, cp.cg,
                                          cp.mount_points, cp.mount_stiffness,
                                          cp.mount_damping)
    names = [f'f{a}_{i}' for i in range(cp.n_mounts) for a in 'xyz']
    body = [n for n, _ in BODY_OUTPUTS]
    sel = model.select_outputs(names + body)
    renamed = [f'f{a}_{m}' for m in cp.mount_names for a in 'xyz'] + body
    return StateSpace(sel.A, sel.B, sel.C, sel.D, sel.state_names, sel.input_names,
                      tuple(renamed), sel.state_units, sel.input_units, sel.output_units)


def reference_coupled_model(vehicle_params: Mapping[str, Any], cp: ComponentParams
                            ) -> StateSpace:
    """Independent Newton-Euler derivation of the full car with the component (for tests).

    Coordinates ``w = (heave, pitch, roll)`` of the body, ``z_u`` (4) of the wheels and ``q``
    (6, absolute) of the component; corner ``i`` at ``(x_i, y_i)`` moves by
    ``heave - x_i pitch + y_i roll``. With the component's ``M6, K6, C6`` and the transport
    ``T S`` of the body motion to its CG, the mounts add ``K6 (q - T S w)`` to the component and
    ``-(T S)^T K6 (q - T S w)`` to the body (and the same for damping): the reaction. Inputs
    road ``z_<c>`` [m] and ``zd_<c>`` [m/s]; outputs mount forces then body heave, pitch, roll
    and their accelerations.
    """
    p = dict(vehicle_params)
    p['model'] = 'full_car'
    p = validate_vehicle_params(p)
    x, y = np.asarray(p['corner_x']), np.asarray(p['corner_y'])
    ks, cs = np.asarray(p['spring_stiffness']), np.asarray(p['damping'])
    kt, ct = np.asarray(p['tire_stiffness']), np.asarray(p['tire_damping'])
    mu = np.asarray(p['unsprung_mass'])
    Gc = np.column_stack([np.ones(4), -x, y])            # corner heights from w
    n = 3 + 4 + 6
    M = np.zeros((n, n))
    K = np.zeros((n, n))
    C = np.zeros((n, n))
    M[:3, :3] = np.diag([p['body_mass'], p['body_pitch_inertia'], p['body_roll_inertia']])
    M[3:7, 3:7] = np.diag(mu)
    M[7:, 7:] = mass_matrix(cp)
    # suspension: relative displacement body corner - wheel
    for i in range(4):
        e = np.zeros(n)
        e[:3] = Gc[i]
        e[3 + i] = -1.0
        K += ks[i] * np.outer(e, e)
        C += cs[i] * np.outer(e, e)
    K[3:7, 3:7] += np.diag(kt)
    C[3:7, 3:7] += np.diag(ct)
    # mounts: relative motion  q - T S w  of the component
    E = np.zeros((6, n))
    E[:, :3] = -transport(cp.cg) @ body_input_matrix()
    E[:, 7:] = np.eye(6)
    K += E.T @ stiffness_matrix(cp) @ E
    C += E.T @ damping_matrix(cp) @ E
    Bz = np.zeros((n, 4))
    Bz[3:7, :] = np.diag(kt)
    Bzd = np.zeros((n, 4))
    Bzd[3:7, :] = np.diag(ct)
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ K, -Minv @ C]])
    B = np.vstack([np.zeros((n, 8)), Minv @ np.hstack([Bz, Bzd])])
    # force of mount i on the component: -K_i G(p_i) E q - R_i G(p_i) E q'
    rows_k, rows_c = [], []
    for pi, ki, ci in zip(cp.mount_offsets, cp.mount_stiffness, cp.mount_damping):
        G = point_matrix(pi) @ E
        rows_k.append(-ki[:, None] * G)
        rows_c.append(-ci[:, None] * G)
    Cf = np.hstack([np.vstack(rows_k), np.vstack(rows_c)])
    Cw = np.hstack([np.eye(3, n), np.zeros((3, n))])
    Ca = A[n:n + 3]
    Cout = np.vstack([Cf, Cw, Ca])
    Dout = np.vstack([np.zeros((Cf.shape[0] + 3, 8)), B[n:n + 3]])
    corners = ('fl', 'fr', 'rl', 'rr')
    outputs = tuple(f'f{a}_{m}' for m in cp.mount_names for a in 'xyz') + (
        'body_heave', 'body_pitch', 'body_roll') + _ACC_OUTPUTS
    return StateSpace(A, B, Cout, Dout, None,
                      tuple(f'z_{c}' for c in corners) + tuple(f'zd_{c}' for c in corners),
                      outputs)


def _rms(a: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean(a * a, axis=0))


def _simulate(model: StateSpace, u: np.ndarray, dt: float, outputs: Sequence[str]) -> np.ndarray:
    sel = model.select_outputs(list(outputs))
    return FOHSimulator(sel, dt).step_block(u)


def _modes_below(model: StateSpace, f_max: float) -> np.ndarray:
    lam = np.linalg.eigvals(model.A)
    lam = lam[(lam.imag > 1e-9) & (np.abs(lam) / (2 * np.pi) < f_max)]
    return lam[np.argsort(np.abs(lam))]


def compare_one_way_coupled(mount_params: Optional[Mapping[str, Any]] = None,
                            vehicle_params: Optional[Mapping[str, Any]] = None,
                            road_params: Optional[Mapping[str, Any]] = None,
                            mass_ratios: Sequence[float] = MASS_RATIOS,
                            duration: float = 20.0) -> Dict[str, Any]:
    """Error of the one-way model against the coupled one for several mass ratios.

    For each ratio ``mu`` the configured component is scaled to ``mu * body_mass``
    (:func:`scaled_component`), both models are simulated on the same random road, and the
    errors are reported.

    Parameters
    ----------
    mount_params, vehicle_params, road_params : mapping, optional
        ``mount_force``, ``vehicle_sim`` and ``road_profile`` sections (defaults if None).
    mass_ratios : sequence of float
        Component mass / body mass.
    duration : float
        Simulated road length [s].

    Returns
    -------
    dict
        ``{'location', 'dt', 'duration', 'results': [{'mass_ratio', 'component_mass',
        'rms_force_error' (all channels: rms(F_1way - F_coupled) / rms(F_coupled)),
        'rms_fz_error', 'max_channel_error', 'rms_force_coupled' [N], 'rms_force_one_way' [N],
        'body_acc_rms_change' (heave, pitch, roll), 'body_mode_shift' [{'f_vehicle_hz',
        'f_coupled_hz', 'shift'}]}], 'stage_sampling_error'}``.
    """
    vp = dict(vehicle_params or {})
    vp['model'] = 'full_car'
    vpv = validate_vehicle_params(vp)
    base = component_params_from_dict(mount_params or {}, vpv)
    rp = dict(road_params or {})
    rp['duration'] = duration
    rp.setdefault('dt', 0.001)
    road = RoadProfileSource(rp)
    block = road.next_block(int(round(duration / road.dt)))
    dt = road.dt
    corners = ('fl', 'fr', 'rl', 'rr')
    u = block.columns([f'z_{c}' for c in corners] + [f'zd_{c}' for c in corners])
    vehicle = build_vehicle_model(vp)
    f_names = [f'f{a}_{m}' for m in base.mount_names for a in 'xyz']
    body_v = _simulate(vehicle, u, dt, _ACC_OUTPUTS)
    lam_v = _modes_below(vehicle, 20.0)
    results = []
    stage_err = None
    for mu in mass_ratios:
        cp = scaled_component(base, mu * vpv['body_mass'])
        F1 = _simulate(one_way_model(vp, cp), u, dt, f_names)
        coupled = coupled_model(vp, cp)
        Fc = _simulate(coupled, u, dt, f_names)
        body_c = _simulate(coupled, u, dt, _ACC_OUTPUTS)
        err = F1 - Fc
        z = slice(2, None, 3)
        lam_c = _modes_below(coupled, 20.0 * 1.5)
        shifts = []
        for lv in lam_v:
            lc = lam_c[np.argmin(np.abs(lam_c - lv))]
            shifts.append({'f_vehicle_hz': float(abs(lv) / (2 * np.pi)),
                           'f_coupled_hz': float(abs(lc) / (2 * np.pi)),
                           'shift': float(abs(lc) / abs(lv) - 1.0)})
        results.append({
            'mass_ratio': float(mu), 'component_mass': float(cp.mass),
            'rms_force_error': float(np.sqrt(np.sum(err ** 2) / np.sum(Fc ** 2))),
            'rms_fz_error': float(np.sqrt(np.sum(err[:, z] ** 2) / np.sum(Fc[:, z] ** 2))),
            'max_channel_error': float(np.max(_rms(err) / _rms(Fc))),
            'rms_force_coupled': _rms(Fc).tolist(), 'rms_force_one_way': _rms(F1).tolist(),
            'body_acc_rms_change': (_rms(body_c) / _rms(body_v) - 1.0).tolist(),
            'body_mode_shift': shifts,
        })
        if stage_err is None:
            # the streaming stage on the sampled body accelerations vs the continuous chain
            body_cols = np.zeros((u.shape[0], 9))
            body_cols[:, 6:] = body_v
            st = MountForceStage(dataclasses.replace(cp, gravity=0.0), dt)
            Fs = st.process(Block.from_columns(block.t, body_cols, BODY_MOTION_CHANNELS)).values
            stage_err = float(np.sqrt(np.sum((Fs - F1) ** 2) / np.sum(F1 ** 2)))
    return {'location': base.location, 'dt': dt, 'duration': duration,
            'mounts': list(base.mount_names), 'results': results,
            'stage_sampling_error': stage_err}


def _main(argv=None) -> int:
    """``python -m suspension_sim.coupled [location ...]``: print the comparison as JSON."""
    import json
    import sys
    locations = (sys.argv[1:] if argv is None else argv) or ['cg']
    out = {loc: compare_one_way_coupled({'location': loc}) for loc in locations}
    print(json.dumps(out))
    return 0


if __name__ == '__main__':  # pragma: no cover
    raise SystemExit(_main())


class CoupledStage:
    """Road block -> mount forces with the fully coupled vehicle + component model.

    The component's reaction on the body is included (the vehicle bond graph with the
    component attached, :func:`coupled_model`); one simulation per configuration, so the
    body motion cannot be reused across locations. Output channels and the static preload
    match :class:`suspension_sim.mounts_stage.MountForceStage`, so the fatigue stage consumes
    either.

    Parameters
    ----------
    vehicle_params, mount_params : mapping
        Validated ``vehicle_sim`` and ``mount_force`` sections.
    dt : float
        Sample step [s] of the road stream.
    """

    STATE_VERSION = 2

    def __init__(self, vehicle_params: Mapping[str, Any], mount_params: Mapping[str, Any],
                 dt: float):
        from .component import mount_force_channels, static_mount_forces
        from .vehicle import validate_vehicle_params
        if validate_vehicle_params(dict(vehicle_params))['dynamics'] != 'linear':
            from msg_tools.errors import ParameterError
            raise ParameterError('vehicle_sim.dynamics', 'linear with the coupled vehicle + '
                                 'component model (it is linear; use the one-way chain)',
                                 vehicle_params['dynamics'])
        self.component = component_params_from_dict(mount_params, vehicle_params)
        model = coupled_model(vehicle_params, self.component)
        self.output_channels = mount_force_channels(self.component.mount_names)
        self.model = model.select_outputs(list(self.output_channels[1:]))
        self.input_channels = ('t',) + tuple(model.input_names)
        self.dt = float(dt)
        # driven by the elevations alone (FOH in z, its rate the hold's slope), as the
        # VehicleStage (suspension_sim.lti.rate_input_form, docs/vehicle.md)
        from .lti import rate_input_form
        corners = ('fl', 'fr', 'rl', 'rr')
        self._z = [f'z_{c}' for c in corners]
        self._form = rate_input_form(self.model, self._z, [f'zd_{c}' for c in corners])
        if np.abs(self._form.D1).max(initial=0.0) != 0.0:    # mount forces read no rate
            raise StateError('coupled model: mount forces read the road rate directly')
        self.simulator = FOHSimulator(self._form.model, self.dt)
        self.static_forces = static_mount_forces(self.component).reshape(-1)

    def process(self, block: Block) -> Block:
        """Mount forces [N] (with the static preload) for one road block."""
        if tuple(block.channels) != self.input_channels:
            raise BlockError('channels', ','.join(self.input_channels), ','.join(block.channels))
        u = block.columns(self._z)
        if u.shape[0] and self.simulator.x is None and self.simulator.u_last is None:
            self.simulator.x0 = -self._form.B1 @ u[0]      # at rest: physical state zero
        forces = self.simulator.step_block(u) + self.static_forces
        return Block.from_columns(block.t, forces, self.output_channels)

    def get_state(self) -> dict:
        return {'version': self.STATE_VERSION, 'kind': 'CoupledStage',
                'simulator': self.simulator.get_state()}

    def set_state(self, state: dict) -> None:
        if not isinstance(state, dict) or state.get('kind') != 'CoupledStage':
            raise StateError('not a CoupledStage state')
        self.simulator.set_state(state['simulator'])
