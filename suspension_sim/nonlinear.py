"""The nonlinear vehicle: large body angles, one-sided tyres, stops, tables (pure; no ROS).

Model (:func:`suspension_sim.vehicle.build_nonlinear_vehicle`, a bond graph of
:mod:`suspension_sim.bondgraph` with its nonlinear elements, :mod:`.bondgraph.nonlinear`): the
body is a
rigid body whose angular momenta ``h = J omega`` are states in its own frame (an ``IField``,
``J = diag(Ixx, Iyy, Izz)``), with the Euler junction structure ``-omega x h`` (three
modulated gyrators). Its orientation is ``R = Rz(psi) Ry(theta) Rx(phi)`` (the thesis'
yaw-pitch-roll sequence, sec. 3.6.2); pitch ``theta`` and roll ``phi`` are integrated from
the body rates (``theta' = w_y cos phi - w_z sin phi``, ``phi' = w_x + (w_y sin phi +
w_z cos phi) tan theta``); yaw enters no force and is not integrated. Each corner's
suspension joins the body point ``r_i`` to its wheel: the point's vertical velocity is
``heave' + (r_i x g_b) . omega`` with ``g_b = R^T e_z`` (modulated transformers, the gtl
block of the thesis' Fig. 3-24: the vertical suspension force enters the body frame as the
torque ``(r_i x g_b) F``), so at small angles the moduli are the lever arms ``(y, -x, 0)``
of the linear model. Gravity and the static preloads are explicit (the one-sided tyre needs
the absolute load): tyre ``max(0, F_static + k_t q + c_t q')``, suspension spring ``-F0 +
k q`` (or a table) plus bump/rebound stops past their gaps, damper ``c f`` or separate bump
and rebound force-velocity tables. Wheels and suspension forces are vertical (world);
body x, y are held (vertical forces do not move them), yaw is free (no yaw torque is
applied: only the gyroscopic coupling).

Simulation (:class:`NonlinearSimulator`): ``x' = A_r x + B_r s + c_r + g(x)`` with
``(A_r, B_r, c_r)`` the exact affine model of the current regime ``r`` (which tyres touch
the road, which stops are engaged, which side a tabled damper is on: bump or rebound, each
with its own slope; :meth:`NonlinearModel.affine`) and ``g`` the smooth remainder (angles,
the tables' departure from the regime's lines). Within a regime each step is the exact
discretisation of the affine part (road elevation linear between samples, its slope ``s``
constant) plus the remainder linear between samples (exponential trapezoidal rule,
implicit): solved for a whole window of samples at once by waveform relaxation (scan,
evaluate ``g`` vectorised, rescan until the states change by less than ``rtol``). Regime
changes (lift-off, touch-down, stop contact, a damper's zero velocity) are located inside
the step (the regime's affine ODE with the remainder linear in time, solved exactly as its
Taylor series: the affine switching functions become polynomials in time, whose first root
is found by Newton's method) and the step is finished in the new regime; the window is cut
a few samples past the change and the next one starts after the step.
Block-invariant (the discrete solution does not depend on the windows), explicit JSON
state. docs/vehicle.md, "Nonlinear vehicle".
"""
from __future__ import annotations

from typing import Dict

import numpy as np
import scipy.linalg
import scipy.signal

from msg_tools.blas import one_blas_thread
from msg_tools.errors import ModelError, ParameterError, StateError

from .bondgraph import C, I, IField, One, R, Se, Sf, TF, Zero
from .bondgraph.elements import LinearLaw
from .bondgraph.graph import BondGraph
from .bondgraph.nonlinear import (MGY, MTF, BodyFrameModulus, DamperLaw, EulerRateLaw,
                                  OneSidedLaw, SpringLaw, StateModulus, nonlinear_model,
                                  switch_affine)

__all__ = ['NonlinearVehicle', 'NonlinearSimulator']

_N = 'vehicle_sim'


class NonlinearVehicle:
    """The nonlinear vehicle model of a validated ``vehicle_sim`` section ``p``, its
    ``corners`` and static tyre loads [N] (:func:`suspension_sim.vehicle.static_tyre_loads`),
    ``gravity`` [m/s^2]; built by :func:`suspension_sim.vehicle.build_nonlinear_vehicle`.

    Attributes
    ----------
    model : NonlinearModel
        ``x' = f(x, s)``; inputs ``zd_<c>`` (m/s, the road slope under each tyre).
    corners, dofs : tuple of str
    G, P : ndarray
        Small-angle corner kinematics ``(1, -x, y)`` per corner and its pseudo-inverse.
    """

    def __init__(self, p: Dict, corners, static_tyre_loads: Dict[str, float], gravity: float):
        model = p['model']
        GRAVITY = gravity
        if model not in ('quarter_car', 'half_car', 'full_car'):
            raise ParameterError(f'{_N}.model', 'quarter_car, half_car or full_car with '
                                 'dynamics nonlinear', model)
        corners = tuple(corners)
        idx = [('fl', 'fr', 'rl', 'rr').index(c) for c in corners]
        x = np.array(p['corner_x'])[idx]
        y = np.array(p['corner_y'])[idx]
        g = BondGraph(f'{model} (nonlinear)')
        Mb = p['body_mass']
        if model == 'quarter_car':
            a, b = p['corner_x'][0], -p['corner_x'][2]
            Mb = Mb * b / (a + b) / 2.0
            dofs = ('heave',)
        elif model == 'half_car':
            Mb = Mb / 2.0
            dofs = ('heave', 'pitch')
        else:
            dofs = ('heave', 'pitch', 'roll')
        self.dofs, self.corners, self.mass = dofs, corners, Mb
        consts = {'gravity_body': -Mb * GRAVITY}
        g.add(One('heave', unit_f='m/s'))
        g.add(I('I_heave', Mb, state_name='p_heave', state_unit='N s'))
        g.bond('heave', 'I_heave')
        g.add(Se('gravity_body', unit='N'))
        g.bond('gravity_body', 'heave')
        theta = 'pitch' if 'pitch' in dofs else ''
        phi = 'roll' if 'roll' in dofs else ''
        if model == 'full_car':
            J = np.diag([p['body_roll_inertia'], p['body_pitch_inertia'],
                         p['body_yaw_inertia']])
            self.inertia = np.diag(J).copy()
            for j in ('roll', 'pitch', 'yaw'):
                g.add(One(f'w_{j}', unit_f='rad/s'))
            g.add(IField('J_body', J, state_names=('p_roll', 'p_pitch', 'p_yaw'),
                         state_unit='kg m^2/s'))
            for j in ('roll', 'pitch', 'yaw'):
                g.bond(f'w_{j}', 'J_body')
            # Euler junction structure -omega x h: MGY_a (modulus h_a) from the next axis'
            # junction to the one after it
            for a, (s0, s1) in zip(('roll', 'pitch', 'yaw'),
                                   (('pitch', 'yaw'), ('yaw', 'roll'), ('roll', 'pitch'))):
                g.add(MGY(f'EJS_{a}', StateModulus(f'p_{a}')))
                g.bond(f'w_{s0}', f'EJS_{a}')
                g.bond(f'EJS_{a}', f'w_{s1}')
            axes = (('w_roll', 0), ('w_pitch', 1), ('w_yaw', 2))
            integrals = [(name, 'rad', [('J_body', a, EulerRateLaw(angle, a, theta, phi))
                                        for a in range(3)])
                         for name, angle in (('pitch', 'theta'), ('roll', 'phi'))]
        elif model == 'half_car':
            g.add(One('w_pitch', unit_f='rad/s'))
            g.add(I('I_pitch', p['body_pitch_inertia'] / 2.0, state_name='p_pitch',
                    state_unit='kg m^2/s'))
            g.bond('w_pitch', 'I_pitch')
            self.inertia = np.array([np.nan, p['body_pitch_inertia'] / 2.0, np.nan])
            axes = (('w_pitch', 1),)
            rate = EulerRateLaw('theta', 1, theta, phi)
            integrals = [('pitch', 'rad', [('I_pitch', 0, rate)])]
        else:
            axes = ()
            integrals = []
            self.inertia = np.full(3, np.nan)
        self.static_tyre = np.array([static_tyre_loads[c] for c in corners])
        m_u = np.array(p['unsprung_mass'])[idx]
        self.static_spring = self.static_tyre - m_u * GRAVITY
        tables = _damper_tables(p)
        spring_tables = _spring_tables(p)
        for n, (c, i) in enumerate(zip(corners, idx)):
            consts[f'gravity_{c}'] = -m_u[n] * GRAVITY
            g.add(Sf(f'road_{c}', input_name=f'zd_{c}', unit='m/s'))
            g.add(One(f'unsprung_{c}', unit_f='m/s'))
            g.add(I(f'I_unsprung_{c}', m_u[n], state_name=f'p_unsprung_{c}',
                    state_unit='N s'))
            g.bond(f'unsprung_{c}', f'I_unsprung_{c}')
            g.add(Se(f'gravity_{c}', unit='N'))
            g.bond(f'gravity_{c}', f'unsprung_{c}')
            # tyre: road -> wheel, one-sided point contact (compression q_tire)
            g.add(Zero(f'tire_{c}'))
            g.bond(f'road_{c}', f'tire_{c}')
            g.add(One(f'tire_{c}_rel'))
            g.bond(f'tire_{c}', f'tire_{c}_rel')
            g.add(TF(f'TF_tire_{c}_b', -1.0))
            g.bond(f'unsprung_{c}', f'TF_tire_{c}_b')
            g.bond(f'TF_tire_{c}_b', f'tire_{c}')
            g.add(C(f'C_tire_{c}', 1.0 / p['tire_stiffness'][i],
                    law=OneSidedLaw(p['tire_stiffness'][i], p['tire_damping'][i],
                                    float(self.static_tyre[n])),
                    state_name=f'q_tire_{c}', state_unit='m'))
            g.bond(f'tire_{c}_rel', f'C_tire_{c}')
            # suspension: body point -> wheel (extension q_susp), body-frame transformation
            j0 = f'susp_{c}'
            g.add(Zero(j0))
            g.bond('heave', j0)
            r = (float(x[n]), float(y[n]), 0.0)
            for jn, a in axes:
                law = BodyFrameModulus(r, a, theta, phi)
                g.add(MTF(f'MTF_{c}_{a}', law))
                g.bond(jn, f'MTF_{c}_{a}')
                g.bond(f'MTF_{c}_{a}', j0)
            g.add(TF(f'TF_susp_{c}_b', -1.0))
            g.bond(f'unsprung_{c}', f'TF_susp_{c}_b')
            g.bond(f'TF_susp_{c}_b', j0)
            g.add(One(f'susp_{c}_rel'))
            g.bond(j0, f'susp_{c}_rel')
            stop_k = p['stop_stiffness'][i]
            tq, te = spring_tables[n]
            law = SpringLaw(p['spring_stiffness'][i], float(self.static_spring[n]), tq, te,
                            p['bump_stop_gap'][i] if stop_k > 0 else np.inf,
                            p['rebound_stop_gap'][i] if stop_k > 0 else np.inf, stop_k)
            g.add(C(f'C_susp_{c}', 1.0 / p['spring_stiffness'][i], law=law,
                    state_name=f'q_susp_{c}', state_unit='m'))
            g.bond(f'susp_{c}_rel', f'C_susp_{c}')
            bump, reb = tables[n]
            cd = p['damping'][i]
            if cd > 0 or bump is not None or reb is not None:
                dl = DamperLaw(cd, bump, reb) if (bump or reb) else LinearLaw(cd)
                g.add(R(f'R_susp_{c}', cd, law=dl))
                g.bond(f'susp_{c}_rel', f'R_susp_{c}')
        self.graph = g
        self.model = nonlinear_model(g, input_order=[f'zd_{c}' for c in corners],
                                     integrals=integrals, constants=consts)
        self.x, self.y = x, y
        cols = {'heave': np.ones(len(corners)), 'pitch': -x, 'roll': y}
        self.G = np.column_stack([cols[d] for d in dofs])
        self.P = np.linalg.pinv(self.G)
        ix = self.model.index
        self.i_qt = np.array([ix[f'q_tire_{c}'] for c in corners])
        self.i_qs = np.array([ix[f'q_susp_{c}'] for c in corners])
        self.i_theta = ix.get('pitch')
        self.i_phi = ix.get('roll')
        self.i_ph = ix['p_heave']
        self.i_pp = ix.get('p_pitch')
        self.i_pr = ix.get('p_roll')
        names = self.model.switching_sites
        self.tyre_sites = [names.index(f'C_tire_{c}') for c in corners]
        self.stop_sites = [names.index(f'C_susp_{c}') if f'C_susp_{c}' in names else None
                           for c in corners]

    def corner_offsets(self, theta, phi):
        """Vertical displacement of each corner point by the rotation, (k, n_c) (m)."""
        th = np.zeros(1) if theta is None else np.asarray(theta)
        ph = np.zeros_like(th) if phi is None else np.asarray(phi)
        return (-self.x[None, :] * np.sin(th)[:, None]
                + self.y[None, :] * (np.cos(th) * np.sin(ph))[:, None])

    def body_outputs(self, X, D, Z):
        """Body-motion columns (k, 9) from states ``X``, derivatives ``D`` and elevations
        ``Z`` (k, n_c): heave (m, of the CG), pitch/roll (rad, Euler), their rates, the
        heave acceleration and the body-frame angular accelerations (rad/s^2).
        """
        k = X.shape[0]
        out = np.zeros((k, 9))
        th = X[:, self.i_theta] if self.i_theta is not None else None
        ph = X[:, self.i_phi] if self.i_phi is not None else None
        zc = Z - X[:, self.i_qt] + X[:, self.i_qs]
        off = self.corner_offsets(th if th is not None else np.zeros(k), ph)
        out[:, 0] = (zc - off) @ self.P[0]
        out[:, 3] = X[:, self.i_ph] / self.mass
        out[:, 6] = D[:, self.i_ph] / self.mass
        if th is not None:
            out[:, 1] = th
            out[:, 4] = D[:, self.i_theta]
            out[:, 7] = D[:, self.i_pp] / self.inertia[1]
        if ph is not None:
            out[:, 2] = ph
            out[:, 5] = D[:, self.i_phi]
            out[:, 8] = D[:, self.i_pr] / self.inertia[0]
        return out

    def initial_state(self, z0):
        """Rest state on a road at elevations ``z0``: zero deflections, the angles of the
        rigid-body fit of the corners (Gauss-Newton on ``z_i = z + dz_i(theta, phi)``).
        """
        x = np.zeros(self.model.n_states)
        z0 = np.asarray(z0, dtype=float)
        if self.i_theta is None:
            return x
        q = self.P @ z0
        th = q[1]
        ph = q[2] if self.i_phi is not None else 0.0
        for _ in range(20):
            off = self.corner_offsets(np.array([th]), np.array([ph]))[0]
            res = z0 - q[0] - off
            Jt = -self.x * np.cos(th) - self.y * np.sin(th) * np.sin(ph)
            cols = [np.ones_like(self.x), Jt]
            if self.i_phi is not None:
                cols.append(self.y * np.cos(th) * np.cos(ph))
            Jm = np.column_stack(cols)
            step = np.linalg.lstsq(Jm, res, rcond=None)[0]
            q = q.copy()
            q[0] += step[0]
            th += step[1]
            if self.i_phi is not None:
                ph += step[2]
            if np.abs(step).max() < 1e-15:
                break
        x[self.i_theta] = th
        if self.i_phi is not None:
            x[self.i_phi] = ph
        return x


def _damper_tables(p):
    v = tuple(p['damper_table_speed'])
    out = []
    for c in range(4):
        axle = 'front' if c < 2 else 'rear'
        bump = tuple(p[f'damper_{axle}_bump_force'])
        reb = tuple(p[f'damper_{axle}_rebound_force'])
        for name, t in ((f'damper_{axle}_bump_force', bump),
                        (f'damper_{axle}_rebound_force', reb)):
            if t and len(t) != len(v):
                raise ParameterError(f'{_N}.{name}', f'{len(v)} forces (one per '
                                     f'damper_table_speed) or none', list(t))
        out.append(((v, bump) if bump else None, (v, reb) if reb else None))
    return out


def _spring_tables(p):
    q = tuple(p['spring_table_deflection'])
    out = []
    for c in range(4):
        axle = 'front' if c < 2 else 'rear'
        e = tuple(p[f'spring_{axle}_table_force'])
        if e and len(e) != len(q):
            raise ParameterError(f'{_N}.spring_{axle}_table_force', f'{len(q)} forces (one '
                                 f'per spring_table_deflection) or none', list(e))
        out.append((q, e) if e else (None, None))
    return out


# -- simulation ----------------------------------------------------------------------------
_ONE = np.array([1.0])
#: Largest eigenvector condition number for the diagonal scan (else the Schur scan).
MODAL_MAX_COND = 1e6


class _Regime:
    """The exact step of one regime's affine model, with the remainder linear in the step."""

    def __init__(self, model, regime, dt):
        A, B, c = model.affine(regime)
        n = A.shape[0]
        self.A, self.B, self.c = A, B, c
        self.dt = dt
        self.n = n
        self.taylor = _taylor_matrices(A, dt, model.state_units)
        Phi, Gs, G1, G2 = _discretise(A, np.column_stack([B, c]), dt, model.state_units)
        self.PhiT = np.ascontiguousarray(Phi.T)
        self.GsT = np.ascontiguousarray(Gs.T)
        self.G0T = np.ascontiguousarray((G1 - G2).T)
        self.G1T = np.ascontiguousarray(G2.T)
        self._schur = None
        # diagonal form when well conditioned: all modes in one scaled prefix sum
        lam, V = np.linalg.eig(Phi)
        self.modal = None
        rate = np.abs(np.log(lam)).max() if np.all(lam != 0) else np.inf
        if rate * NonlinearSimulator.MAX_WINDOW < 300.0:
            try:
                W = np.linalg.inv(V)
            except np.linalg.LinAlgError:
                W = None
            # the condition number (1-norm) from the inverse made anyway
            cond = np.abs(V).sum(axis=0).max() * np.abs(W).sum(axis=0).max() \
                if W is not None else np.inf
            if np.isfinite(cond) and cond < MODAL_MAX_COND:
                self.modal = (np.ascontiguousarray(W.T), np.ascontiguousarray(V.T))
                self._log_lam = np.log(lam)
                self._pw = np.empty((0, n), dtype=complex)
                self._ipw = self._pw
        self._Phi = Phi

    def schur(self):
        """The complex Schur form ``Phi = Z T Z^H`` (made on first use): the recurrence
        ``x[j] = Phi x[j-1] + d[j]`` as n first-order filters run from the last Schur
        coordinate up (always exists, stable).
        """
        if self._schur is None:
            T, Z = scipy.linalg.schur(self._Phi, output='complex')
            self._schur = (T, np.ascontiguousarray(Z.conj()), np.ascontiguousarray(Z.T),
                           [np.array([1.0, -T[i, i]]) for i in range(self.n)])
        return self._schur

    def scan(self, x0, drive):
        """States ``x[1..L]`` of ``x[j] = Phi x[j-1] + drive[j-1]`` from ``x0``, (L, n)."""
        L, n = drive.shape
        if self.modal is not None:
            WT, VT = self.modal
            if self._pw.shape[0] < L:
                # lam^j, lam^-j for j = 1..L as exponentials (a complex power is ten times
                # slower), made as far as the windows reach
                K = min(max(L, 2 * self._pw.shape[0], 32), NonlinearSimulator.MAX_WINDOW)
                jl = np.arange(1, K + 1)[:, None] * self._log_lam
                self._pw, self._ipw = np.exp(jl), np.exp(-jl)
            pw, ipw = self._pw, self._ipw
            e = drive @ WT
            e *= ipw[:L]
            np.cumsum(e, axis=0, out=e)
            e += x0 @ WT
            e *= pw[:L]
            return (e @ VT).real
        T, Zc, ZT, den = self.schur()
        e = drive @ Zc
        xi0 = x0 @ Zc
        Xi = np.empty((L + 1, n), dtype=complex)
        Xi[0] = xi0
        for i in range(n - 1, -1, -1):
            inp = e[:, i]
            if i < n - 1:
                inp = inp + Xi[:-1, i + 1:] @ T[i, i + 1:]
            Xi[1:, i], _ = scipy.signal.lfilter(_ONE, den[i], inp, zi=[T[i, i] * xi0[i]])
        return (Xi[1:] @ ZT).real

    def affine_rate(self, X, S):
        return X @ self.A.T + S @ self.B.T + self.c

    def series(self, x, b, span, b1=None):
        """``(U, span)``: the Taylor coefficient vectors of ``y' = A y + b + b1 t`` from ``x``
        over ``span <= dt`` (:func:`_taylor`), from the matrices made once for the regime
        (``P_k = dt^k / k! A^(k-1)``; the ``b1`` terms ``dt^k / k! A^(k-2) b1 = P_(k-1) b1
        dt / k``).
        """
        if self.taylor is None:
            return _taylor(self.A, x, b, span, b1)
        P, k = self.taylor
        U = (P @ (self.A @ x + b)).reshape(k.size, -1)
        if b1 is not None:
            V = (P @ b1).reshape(k.size, -1)
            U[1:] += V[:-1] * (self.dt / k[1:])[:, None]
        if span != self.dt:
            U *= ((span / self.dt) ** k)[:, None]
        return U, span


class NonlinearSimulator:
    """Streaming simulation of a :class:`NonlinearVehicle` driven by road elevations.

    Parameters
    ----------
    vehicle : NonlinearVehicle
    dt : float
        Sample step [s].
    rtol : float
        Waveform-relaxation tolerance: iterate until no state changes by more than
        ``rtol`` times its largest magnitude in the window (plus ``atol`` = ``rtol`` times
        the state's static scale).
    """

    STATE_VERSION = 1
    MAX_WINDOW = 256
    EVENT_LOG = 1000
    MAX_ITER = 12
    #: samples kept past a regime change seen in an iterate (it may move by a sample or two)
    EVENT_MARGIN = 16
    #: velocity (m/s) a damper must pass beyond zero to change its side (rounding at rest)
    DAMPER_DEADBAND = 1e-10

    def __init__(self, vehicle: NonlinearVehicle, dt: float, rtol: float = 1e-9):
        self.v = vehicle
        self.m = vehicle.model
        self.dt = float(dt)
        self.rtol = float(rtol)
        self._regimes = {}
        self._dfuncs = {}
        self._gridp = {}
        #: bracketing grid of an event piece (fractions of its span)
        self._grid = np.linspace(0.0, 1.0, 33)
        self._sw = switch_affine(self.m)
        self._switch_tables()
        n = self.m.n_states
        scale = np.ones(n)
        for i, u in enumerate(self.m.state_units):
            scale[i] = {'m': 1e-3, 'rad': 1e-3, 'N s': 1.0, 'kg m^2/s': 1.0}.get(u, 1.0)
        self._atol = scale * self.rtol
        units = list(self.m.state_units)
        kinds = sorted(set(units))
        group = np.array([kinds.index(u) for u in units])
        self._unit_order = np.argsort(group, kind='stable')
        self._unit_starts = np.searchsorted(group[self._unit_order], np.arange(len(kinds)))
        self._unit_group = group
        self.x = None          # state at the last sample
        self.z = None          # elevations at the last sample
        self.regime = None
        self.events = 0        # tyre and stop events
        self.side_switches = 0  # damper side switches (tables: bump <-> rebound)
        self.k = -1            # index of the last sample
        self._r_prev = None    # (regime, remainder at the sample before the last)
        self._r_last = None    # (regime, remainder at the last sample)
        self._ahead = None     # (regime, guessed remainders after the last event)
        self._pending = None   # the last event state's rates are left to the next window
        self._regular = False  # the last step was a regular one (not an event step)
        #: the last EVENT_LOG events: (time s, switching site index, new regime)
        self.event_log = []
        #: the last EVENT_LOG damper side switches, as :attr:`event_log`
        self.side_log = []
        self.trace = None      # a list to record (window start, iteration, change / tol)

    # -- regimes -----------------------------------------------------------------------------
    def _disc(self, regime):
        d = self._regimes.get(regime)
        if d is None:
            d = self._regimes[regime] = _Regime(self.m, regime, self.dt)
        return d

    def _switch_tables(self):
        """The switching functions as one affine map ``V = X Ax + S Au + c (+ G Ag)`` (the
        contact force before clipping and the stop deflections are exactly affine in the
        states; a damper side's switching function, its velocity, is the rate of a state:
        the affine model's row, the same in every regime, plus that row of the remainder
        ``G``), and per site: sign site (tyre or damper: 1 when positive) or stop, the stop
        gaps, damper or not.
        """
        n, m = self.m.n_states, self.m.n_inputs
        k = len(self._sw)
        Ax, Au, c = np.zeros((n, k)), np.zeros((m, k)), np.zeros(k)
        tyre = np.zeros(k, dtype=bool)
        damper = np.zeros(k, dtype=bool)
        bump, reb = np.full(k, np.inf), np.full(k, np.inf)
        rate_rows = []
        base = None
        for j, (law, qi, flow) in enumerate(self._sw):
            if isinstance(law, OneSidedLaw):
                tyre[j] = True
                Ax[qi, j], c[j] = law.stiffness, law.preload
                if flow is not None and law.damping != 0.0:
                    Ax[:, j] += law.damping * flow[0]
                    Au[:, j] += law.damping * flow[1]
                    c[j] += law.damping * flow[2]
            elif isinstance(law, DamperLaw):
                tyre[j] = damper[j] = True
                i = flow[1]
                if base is None:
                    base = self.m.affine(self._default_regime())
                Ax[:, j], Au[:, j], c[j] = base[0][i], base[1][i], base[2][i]
                rate_rows.append(i)
            else:
                Ax[qi, j] = 1.0
                bump[j], reb[j] = law.bump_gap, law.rebound_gap
        self._swt = (Ax, Au, c, tyre, bump, reb)
        self._all_tyres = bool(tyre.all())
        self._damper = damper
        self._dcols = np.flatnonzero(damper)
        self._drows = np.array(rate_rows, dtype=int)

    def _default_regime(self):
        """Tyres in contact, stops free, dampers in bump."""
        return tuple(1 if isinstance(law, OneSidedLaw) else 0 for law, _, _ in self._sw)

    def switch_values(self, X, S, G=None, D=None):
        """Switching functions (k, n_sw): contact force before clipping, stop clearances,
        damper velocities (the rate of their state: from the derivatives ``D`` when given,
        else the affine row plus the remainder ``G``).
        """
        Ax, Au, c = self._swt[:3]
        V = np.atleast_2d(X) @ Ax + np.atleast_2d(S) @ Au + c
        if self._dcols.size:
            if D is not None:
                V[:, self._dcols] = np.atleast_2d(D)[:, self._drows]
            elif G is not None:
                V[:, self._dcols] += np.atleast_2d(G)[:, self._drows]
            else:
                raise ModelError('nonlinear vehicle: damper side switching needs the '
                                 'remainder or the derivatives')
        return V

    def regimes_of(self, X, S, G=None, D=None, current=None):
        """Regime codes (k, n_sw) int8 (tyre 1 contact / 0 off; stop 0 free / 1 bump /
        2 rebound; damper 0 bump / 1 rebound); ``G``, ``D``: :meth:`switch_values`. With
        the ``current`` regime a damper keeps its side while its velocity is within
        ``DAMPER_DEADBAND`` of zero (at rest rounding would otherwise flip it).
        """
        V = self.switch_values(X, S, G, D)
        tyre, bump, reb = self._swt[3:]
        if self._all_tyres:
            out = (V > 0.0).astype(np.int8)
        else:
            stop = np.where(V < -bump, 1, np.where(V > reb, 2, 0))
            out = np.where(tyre, V > 0.0, stop).astype(np.int8)
        if current is not None and self._dcols.size:
            c = self._dcols
            Vd = V[:, c]
            eps = self.DAMPER_DEADBAND
            out[:, c] = np.where(Vd > eps, 1, np.where(Vd < -eps, 0,
                                                       np.asarray(current)[c][None, :]))
        return out

    # -- state -------------------------------------------------------------------------------
    def get_state(self) -> dict:
        return {'version': self.STATE_VERSION, 'dt': self.dt,
                'x': None if self.x is None else self.x.tolist(),
                'z': None if self.z is None else self.z.tolist(),
                'regime': None if self.regime is None else [int(r) for r in self.regime],
                'events': int(self.events), 'side_switches': int(self.side_switches),
                'k': int(self.k),
                'r_prev': None if self._r_prev is None else
                [list(self._r_prev[0]), self._r_prev[1].tolist()],
                'r_last': None if self._r_last is None else
                [list(self._r_last[0]), self._r_last[1].tolist()],
                'regular': bool(self._regular),
                'event_log': [list(e) for e in self.event_log],
                'side_log': [list(e) for e in self.side_log]}

    def set_state(self, state: dict) -> None:
        if not isinstance(state, dict) or state.get('version') != self.STATE_VERSION:
            raise StateError('nonlinear simulator state version '
                             f'{state.get("version") if isinstance(state, dict) else None!r}, '
                             f'expected {self.STATE_VERSION}')
        if not np.isclose(state['dt'], self.dt, rtol=1e-12, atol=0):
            raise StateError(f'nonlinear simulator state has dt={state["dt"]} s, expected '
                             f'{self.dt} s')
        if state['x'] is None:
            self.x = self.z = self.regime = self._r_prev = self._r_last = None
            self._regular = False
            self.k = -1
            return
        x = np.asarray(state['x'], dtype=float)
        z = np.asarray(state['z'], dtype=float)
        if x.shape != (self.m.n_states,) or z.shape != (len(self.v.corners),):
            raise StateError(f'nonlinear simulator state shapes {x.shape}, {z.shape}')
        self.x, self.z = x, z
        self.regime = tuple(int(r) for r in state['regime'])
        self.events = int(state['events'])
        self.k = int(state['k'])
        self.event_log = [(float(t), int(j), int(r)) for t, j, r in state['event_log']]
        self._regular = bool(state.get('regular', False))
        # absent in states written before the damper sides were regimes
        self.side_switches = int(state.get('side_switches', 0))
        self.side_log = [(float(t), int(j), int(r)) for t, j, r in state.get('side_log', [])]
        rp = state['r_prev']
        self._r_prev = None if rp is None else (tuple(int(v) for v in rp[0]),
                                                np.asarray(rp[1], dtype=float))
        rl = state.get('r_last')          # absent in states written before it was kept
        self._r_last = None if rl is None else (tuple(int(v) for v in rl[0]),
                                                np.asarray(rl[1], dtype=float))

    # -- stepping ----------------------------------------------------------------------------
    def _remainder(self, X, S, d):
        D = self.m.derivatives(X, S)
        return D - d.affine_rate(X, S), D

    def step_block(self, Z):
        """Advance over elevation samples ``Z`` (k, n_c) [m]; returns ``(X, D, R)``: states,
        derivatives ``x'`` (with the backward slope) and regimes at those samples.

        Runs with one BLAS thread (:func:`msg_tools.blas.one_blas_thread`, restored on
        return): the products here are small (at most 256 x 18), and on a loaded machine
        OpenBLAS' threads made them up to 10x slower; the same setting in every process also
        rounds alike (a replay reproduces its live run).
        """
        with one_blas_thread():
            return self._step_block(Z)

    def _step_block(self, Z):
        Z = np.asarray(Z, dtype=float)
        k = Z.shape[0]
        n = self.m.n_states
        X = np.empty((k, n))
        D = np.empty((k, n))
        RG = np.empty((k, len(self._sw)), dtype=np.int8)
        if k == 0:
            return X, D, RG
        start = 0
        if self.x is None:
            x0 = self.v.initial_state(Z[0])
            s0 = np.zeros((1, Z.shape[1]))
            D[0] = self.m.derivatives(x0[None], s0)[0]
            self.regime = tuple(int(r) for r in self.regimes_of(x0[None], s0, D=D[:1])[0])
            X[0] = x0
            RG[0] = self.regime
            self.x, self.z = x0, Z[0].copy()
            self.k = 0
            start = 1
        S = np.empty((k, Z.shape[1]))
        S[0] = (Z[0] - self.z) / self.dt
        S[1:] = np.diff(Z, axis=0) / self.dt
        i = start
        k_first = self.k + 1 - start         # sample index of row 0
        self._k0 = k_first
        while i < k:
            i = self._window(Z, S, X, D, RG, i, min(k, i + self.MAX_WINDOW))
        self._ahead = None            # a guess only: not part of the state
        self.z = Z[-1].copy()
        self.k = k_first + k - 1
        return X, D, RG

    def _window(self, Z, S, X, D, RG, i0, i1):
        """Samples ``i0 .. i1-1`` (step ``j``: from sample ``j-1`` to ``j``) by waveform
        relaxation in the current regime; stops before the first regime change, handles that
        step's event, returns the next sample index. Once an iterate shows a regime change,
        the window is cut a few samples past it (the solution before it does not depend on
        the samples after it).
        """
        d = self._disc(self.regime)
        x0 = self.x
        L = i1 - i0
        Sw = S[i0:i1]
        s_one = np.hstack([Sw, np.ones((L, 1))])
        base = s_one @ d.GsT
        if self._r_last is not None and self._r_last[0] == self.regime:
            r0 = self._r_last[1][None]          # the remainder at x0, from the last step
        else:
            r0, _ = self._remainder(x0[None], Sw[:1], d)
        # first guess: the remainder extrapolated along its last step (same regime)
        if self._r_prev is not None and self._r_prev[0] == self.regime:
            slope = r0[0] - self._r_prev[1]
            Rs = r0 + np.arange(1, L + 1)[:, None] * slope
        else:
            Rs = np.repeat(r0, L, axis=0)       # remainder at the end of each step
        ahead = self._ahead
        self._ahead = None
        if ahead is not None and ahead[0] == self.regime and ahead[1].shape[0]:
            # the last window's iterate past the event it ended on, its remainder in this
            # regime: the first samples' guess, extrapolated along its last step after it
            G = ahead[1][:L]
            k = G.shape[0]
            Rs[:k] = G
            if L > k:
                step = G[-1] - (G[-2] if k > 1 else r0[0])
                Rs[k:] = G[-1] + np.arange(1, L - k + 1)[:, None] * step
        good = L
        last = 0.0
        code = np.array(self.regime, dtype=np.int8)
        pending = self._pending
        self._pending = None

        def scan(R):
            return d.scan(x0, base[:R.shape[0]] + np.vstack([r0, R[:-1]]) @ d.G0T
                          + R @ d.G1T)

        Xn = scan(Rs)
        for it in range(self.MAX_ITER):
            reg = self.regimes_of(Xn, Sw[:L], G=Rs, current=code)
            change = np.flatnonzero((reg != code).any(axis=1))
            good = int(change[0]) if change.size else L
            if good + self.EVENT_MARGIN < L:
                L = good + self.EVENT_MARGIN
                Xn, Rs = Xn[:L], Rs[:L]
            if pending is None:
                Rn, Dn = self._remainder(Xn, Sw[:L], d)
            else:
                # x0 is the event state the last window ended on: its rates (an output) and
                # exact remainder in the same evaluation as this iterate's
                Ra, Da = self._remainder(np.vstack([x0[None], Xn]),
                                         np.vstack([S[i0 - 1:i0], Sw[:L]]), d)
                D[i0 - 1] = Da[0]
                r0 = Ra[:1]
                self._r_last = (self.regime, Ra[0].copy())
                Rn, Dn = Ra[1:], Da[1:]
                pending = None
            # the next iterate (a scan, no evaluation of f): if it moves no state by more
            # than the tolerance, it is taken, with the remainder it was scanned with
            Rs = Rn
            Xp = scan(Rs)
            g = max(good, 1)
            # per state: rtol times the largest magnitude of the states of its unit
            mag = np.abs(Xn[:g]).max(axis=0)
            tol = self.rtol * np.maximum.reduceat(mag[self._unit_order],
                                                  self._unit_starts)[self._unit_group] \
                + self._atol
            ratio = (np.abs(Xp[:g] - Xn[:g]) / tol).max(axis=0)
            change = float(ratio.max())
            if self.trace is not None:
                self.trace.append((i0, it, change, self.m.state_names[int(ratio.argmax())]))
            # the iteration converges geometrically: the distance left to the fixed point
            # is about change * rho / (1 - rho), rho = this change / the last
            rho = change / last if last else 1.0
            if change <= 1.0 or (rho < 0.5 and change * rho / (1.0 - rho) <= 0.1):
                reg = self.regimes_of(Xp, Sw[:L], G=Rs, current=code)
                first = np.flatnonzero((reg != code).any(axis=1))
                if (int(first[0]) if first.size else L) == good:
                    # the scan's own rates: the affine part at Xp plus the remainder used
                    Xn, Rn, Dn = Xp, Rs, d.affine_rate(Xp, Sw[:L]) + Rs
                # else (a sample at a boundary within the tolerance): this iterate, with
                # its evaluated remainder
                break
            last = change
            Xn = Xp
        else:
            if L > 8:
                return self._window(Z, S, X, D, RG, i0, i0 + L // 2)
            raise ModelError('nonlinear vehicle: the step iteration did not converge '
                             f'(sample {i0}); the time step is too long for the model')
        if good:
            X[i0:i0 + good] = Xn[:good]
            D[i0:i0 + good] = Dn[:good]
            RG[i0:i0 + good] = self.regime
            self.x = Xn[good - 1].copy()
            self._r_prev = (self.regime, (r0[0] if good == 1 else Rn[good - 2]).copy())
            self._r_last = (self.regime, Rn[good - 1].copy())
            self._regular = True
        if good == L:
            return i0 + L
        j = i0 + good                 # the step into sample j holds the event
        r_start = r0[0] if good == 0 else Rn[good - 1]
        x_start, d_start = self.x, d
        # the remainder's rate over the last step, for the event step: only when that step
        # was a regular one (across an earlier switch the continued remainder has a kink)
        gdot = None
        if good >= 1:
            gdot = (r_start - (Rn[good - 2] if good >= 2 else r0[0])) / self.dt
        elif self._regular and self._r_prev is not None and self._r_prev[0] == self.regime:
            gdot = (r_start - self._r_prev[1]) / self.dt
        self._regular = False
        x, g_end = self._event_step(self.x, S[j], r_start, self._k0 + j - 1, gdot)
        if L > good + 1:
            # the iterate past the event follows f (the remainder carries the switched law):
            # its remainder in the new regime guesses the next window's first samples
            Xa = Xn[good + 1:L]
            self._ahead = (self.regime, Dn[good + 1:L]
                           - self._disc(self.regime).affine_rate(Xa, S[j + 1:i0 + L]))
        # the smooth remainder is continuous across a regime change once expressed in the
        # new regime's affine model (the switched laws are exact in both; a damper side
        # changes the slope): its last step still extrapolates
        self._r_prev = (self.regime, r_start + d_start.affine_rate(x_start, S[j])
                        - self._disc(self.regime).affine_rate(x_start, S[j]))
        if j + 1 < X.shape[0]:
            # the next window evaluates the rates at x with its first iterate; until then
            # its remainder is guessed (the iterate past the event at this sample, or the
            # event step's held remainder)
            self._pending = True
            guess = g_end if L <= good else \
                Dn[good] - self._disc(self.regime).affine_rate(Xn[good], S[j])
            self._r_last = (self.regime, np.array(guess, dtype=float))
        else:
            D[j] = self.m.derivatives(x[None], S[j:j + 1])[0]
            # the remainder at the new state (the next window's start) from these rates
            self._r_last = (self.regime,
                            D[j] - self._disc(self.regime).affine_rate(x[None],
                                                                       S[j:j + 1])[0])
        X[j] = x
        RG[j] = self.regime
        self.x = x
        return j + 1

    def _event_step(self, x, s, g, k_start, gdot=None):
        """``(x, g)`` after one step with regime changes inside: each regime's affine ODE
        ``y' = A y + b`` (``b = B s + c + g``, the remainder ``g`` held at its step-start
        value, re-expressed at each switch, the ``g`` returned) solved
        exactly as its Taylor series ``y(t) = x + sum_k t^k / k! A^(k-1) (A x + b)``
        (summed to rounding); the switching functions, exactly affine in the states (a
        damper's velocity: its state's rate ``A y + b``), are then polynomials in ``t``: the
        first crossing is bracketed on a grid and refined by Newton's method to 1e-13 of the
        step, the regime switched there and the rest of the step solved in the new regime
        (again checked for crossings), with the held remainder re-expressed in the new
        regime (``g + (A_old - A_new) y + (B_old - B_new) s + c_old - c_new`` at the switch:
        the same rate ``x'`` on both sides; zero for a tyre or a stop, whose affine forms
        agree at their switch). With ``gdot`` (1/s, the remainder's rate over the last
        step) the remainder is linear in time over the step instead of held (``b + gdot t``:
        second order, like the trapezoidal steps).
        """
        t, h = 0.0, self.dt
        regime = tuple(self.regime)
        Ax, Au, c0 = self._swt[:3]
        vs = s @ Au + c0
        dcols, drows = self._dcols, self._drows
        g = np.array(g, dtype=float)
        for _ in range(64):
            if h - t <= 1e-13 * h:
                break
            d = self._disc(regime)
            U, span = d.series(x, d.B @ s + d.c + g, h - t, gdot)
            v0 = x @ Ax + vs
            Cv = U @ Ax
            if dcols.size:
                v0[dcols] += g[drows]
                if gdot is not None:
                    Cv[0, dcols] += gdot[drows] * span
            hit = self._first_crossing(v0, Cv, regime)
            if hit is None:
                x = x + U.sum(axis=0)
                if gdot is not None:
                    g = g + gdot * span
                t += span
                continue
            sig, site, code = hit
            x = x + _powers(sig, U.shape[0]) @ U
            if gdot is not None:
                g = g + gdot * (sig * span)
            t = min(t + sig * span, h)
            codes = self.regimes_of(x[None], s[None], G=g[None], current=regime)[0]
            new = [int(r) for r in codes]
            if tuple(new) == regime:
                new[site] = code              # rounding: the site is at its boundary
            side = event = False
            for j in range(len(new)):
                if new[j] != regime[j]:
                    entry = ((k_start + t / h) * h, j, int(new[j]))
                    if self._damper[j]:
                        self.side_log.append(entry)
                        side = True
                    else:
                        self.event_log.append(entry)
                        event = True
            del self.event_log[:-self.EVENT_LOG]
            del self.side_log[:-self.EVENT_LOG]
            self.events += int(event)
            self.side_switches += int(side)
            new = tuple(new)
            g = g + d.affine_rate(x, s) - self._disc(new).affine_rate(x, s)
            regime = new
        self.regime = regime
        return x, g

    def _first_crossing(self, v0, Cv, regime):
        """First ``sigma`` in (0, 1] where a switching distance of ``regime`` turns negative
        along ``v(sigma) = v0 + sum_k sigma^k Cv[k-1]``: ``(sigma, site, new code)`` just past
        the crossing, or None. Each distance is affine in ``v``: ``a v + b``.
        """
        funcs = self._distance_funcs(regime)
        a, b, site, code = funcs
        grid = self._grid_powers(Cv.shape[0])
        V = v0[None, site] + grid @ Cv[:, site]              # (n_grid + 1, n_funcs)
        dist = a * V + b
        # a distance already (rounding-)negative at the start is not a crossing
        neg = (dist[1:] < 0.0) & (dist[0] >= 0.0)
        if not neg.any():
            return None
        first = int(np.argmax(neg.any(axis=1)))              # grid interval with a crossing
        lo0, hi0 = self._grid[first], self._grid[first + 1]
        best = None
        for f in np.flatnonzero(neg[first]):
            coef = a[f] * Cv[:, site[f]]
            p0 = a[f] * v0[site[f]] + b[f]
            sig = _poly_root(p0, coef, lo0, hi0)
            if best is None or sig < best[0]:
                best = (sig, int(site[f]), int(code[f]))
        return best

    def _distance_funcs(self, regime):
        """The switching distances of ``regime`` as affine functions ``a v + b`` of the
        switching values: ``(a, b, site, new code)`` arrays (a stop free of both stops has
        two; infinite gaps none).
        """
        hit = self._dfuncs.get(regime)
        if hit is not None:
            return hit
        tyre, bump, reb = self._swt[3:]
        rows = []
        for j, r in enumerate(regime):
            if self._damper[j]:
                # the side changes once the velocity is past the dead band
                eps = self.DAMPER_DEADBAND
                rows.append((1.0, eps, j, 0) if r == 1 else (-1.0, eps, j, 1))
            elif tyre[j]:
                rows.append((1.0, 0.0, j, 0) if r == 1 else (-1.0, 0.0, j, 1))
            elif r == 1:
                rows.append((-1.0, -bump[j], j, 0))
            elif r == 2:
                rows.append((1.0, -reb[j], j, 0))
            else:
                if np.isfinite(bump[j]):
                    rows.append((1.0, bump[j], j, 1))
                if np.isfinite(reb[j]):
                    rows.append((-1.0, reb[j], j, 2))
        a, b, site, code = (np.array([r[i] for r in rows]) for i in range(4))
        hit = self._dfuncs[regime] = (a, b, site.astype(int), code.astype(int))
        return hit

    def _grid_powers(self, K):
        """``grid ** k`` (n_grid + 1, K) for k = 1..K on the bracketing grid."""
        hit = self._gridp.get(K)
        if hit is None:
            hit = self._gridp[K] = self._grid[:, None] ** np.arange(1, K + 1)[None, :]
        return hit


#: Taylor terms kept until a term is below this fraction of the state (component-wise).
_TAYLOR_TOL = 1e-17
_TAYLOR_MAX = 30


def _taylor(A, x, b, span, b1=None):
    """Coefficient vectors ``U[k-1] = span^k / k! A^(k-1) (A x + b)`` (K, n) of the exact
    solution ``y(sigma span) = x + sum_k sigma^k U[k-1]`` of ``y' = A y + b`` (plus the
    terms of ``b1 t``), and the span covered (halved until the series converges within
    ``_TAYLOR_MAX`` terms).
    """
    r = A @ x + b
    while True:
        u = r * span
        terms = [u]
        ref = np.abs(x) + np.abs(u)
        ok = False
        for k in range(2, _TAYLOR_MAX + 1):
            u = (A @ u) * (span / k)
            if k == 2 and b1 is not None:
                u = u + b1 * (span * span / 2.0)
            terms.append(u)
            if np.all(np.abs(u) <= _TAYLOR_TOL * ref):
                ok = True
                break
        if ok:
            return np.array(terms), span
        span *= 0.5


def _taylor_matrices(A, dt, units):
    """``(P, k)``: ``P`` (K n, n) stacks ``dt^k / k! A^(k-1)`` for k = 1..K, so that
    ``U = (P r).reshape(K, n)`` are the coefficient vectors of :func:`_taylor` over ``dt``
    for ``r = A x + b``; K is where the terms, in the states' scales (1e-3 m or rad, 1 for
    momenta), fall below ``_TAYLOR_TOL`` of the first. None when 30 terms do not reach it
    (:func:`_taylor` then halves the span).
    """
    n = A.shape[0]
    sc = np.array([1e-3 if u in ('m', 'rad') else 1.0 for u in units])
    rel = sc[None, :] / sc[:, None]
    P = np.eye(n) * dt
    out = [P]
    for k in range(2, _TAYLOR_MAX + 1):
        P = (P @ A) * (dt / k)
        out.append(P)
        if np.abs(P * rel).max() <= _TAYLOR_TOL * dt:
            return np.vstack(out), np.arange(1, k + 1)
    return None


#: Largest scaled norm of ``A dt`` for the power series of :func:`_discretise` (else expm).
_SERIES_MAX_NORM = 1.0


def _discretise(A, Bc, dt, units):
    """``(Phi, Gs, G1, G2)`` of the exact step of ``x' = A x + Bc [s, 1] + g(t)``, ``g``
    linear over the step: ``Phi = e^(A dt)``, ``Gs = int_0^dt e^(A t) dt Bc``, ``G1 = dt
    phi_1(A dt)``, ``G2 = dt phi_2(A dt)`` (the blocks of the exponential of the augmented
    matrix ``[[A dt, Bc dt, I dt, 0], [0, 0, 0, 0], [0, 0, 0, I], [0, 0, 0, 0]]``). By the
    power series ``phi_j(X) = sum_k X^k / (k + j)!`` in the states' scales (1e-3 m or rad,
    1 for momenta, where ``|A dt|`` is about 0.1-0.2 at 1 kHz) until the terms fall below
    1e-18; ``scipy.linalg.expm`` of the augmented matrix when the scaled norm exceeds
    ``_SERIES_MAX_NORM``.
    """
    n, ms = A.shape[0], Bc.shape[1]
    sc = np.array([1e-3 if u in ('m', 'rad') else 1.0 for u in units])
    Xs = (A * dt) * sc[None, :] / sc[:, None]          # D^-1 (A dt) D, D = diag(sc)
    if np.abs(Xs).sum(axis=0).max() > _SERIES_MAX_NORM:
        Mx = np.zeros((n + ms + 2 * n,) * 2)
        Mx[:n, :n] = A * dt
        Mx[:n, n:n + ms] = Bc * dt
        Mx[:n, n + ms:n + ms + n] = np.eye(n) * dt
        Mx[n + ms:n + ms + n, n + ms + n:] = np.eye(n)
        E = scipy.linalg.expm(Mx)
        return E[:n, :n], E[:n, n:n + ms], E[:n, n + ms:n + ms + n], E[:n, n + ms + n:]
    T = np.eye(n)
    S0, S1, S2 = np.eye(n), np.eye(n), np.eye(n) * 0.5
    f0, f1, f2 = 1.0, 1.0, 0.5                          # 1/k!, 1/(k+1)!, 1/(k+2)!
    for k in range(1, 40):
        T = T @ Xs
        f0, f1, f2 = f0 / k, f1 / (k + 1), f2 / (k + 2)
        S0 += T * f0
        S1 += T * f1
        S2 += T * f2
        if np.abs(T).max() * f0 <= 1e-18:
            break
    back = sc[:, None] / sc[None, :]                    # D S D^-1
    Phi, P1, P2 = S0 * back, S1 * back, S2 * back
    return Phi, (P1 * dt) @ Bc, P1 * dt, P2 * dt


def _powers(sig, K):
    return sig ** np.arange(1, K + 1)


def _poly_root(p0, coef, lo, hi, tol=1e-13):
    """Root of ``p(s) = p0 + sum_k coef[k-1] s^k`` in ``[lo, hi]`` (``p(lo) >= 0 > p(hi)``):
    Newton's method kept inside the bracket (bisection when it leaves it) until the bracket
    is narrower than ``tol``; returns its upper end, just past the root (``p < 0``). Scalar
    Horner evaluation in Python floats (about ten coefficients).
    """
    c = [float(v) for v in coef[::-1]]          # highest power first
    p0 = float(p0)

    def p(v):
        acc = 0.0
        for ck in c:
            acc = acc * v + ck
        return p0 + acc * v

    def dp(v):
        acc, K = 0.0, len(c)
        for i, ck in enumerate(c):
            acc = acc * v + (K - i) * ck
        return acc

    s = hi
    val = p(s)
    for _ in range(200):
        if val < 0.0:
            hi = s
        else:
            lo = s
        if hi - lo <= tol:
            break
        d = dp(s)
        nxt = s - val / d if d != 0.0 else lo - 1.0
        if not lo < nxt < hi:
            nxt = 0.5 * (lo + hi)
        elif abs(nxt - s) < 0.25 * tol:
            # Newton has converged: close the bracket on both sides of its root
            for probe in (nxt - 0.4 * tol, nxt + 0.4 * tol):
                if lo < probe < hi:
                    if p(probe) < 0.0:
                        hi = probe
                    else:
                        lo = probe
            nxt = 0.5 * (lo + hi)
        s = nxt
        val = p(s)
    return hi
