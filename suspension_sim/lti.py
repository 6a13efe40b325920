"""Linear time-invariant models as data, and their exact discrete-time simulation.

A model is data (python-control's ``StateSpace`` style): ``A, B, C, D`` plus names and units of
states, inputs and outputs. Simulation is separate: :func:`discretize_foh` turns a continuous
model into the exact recurrence for piecewise-linear (first-order-hold) inputs, and
:class:`FOHSimulator` runs it over blocks with explicit state (``lfilter(b, a, x, zi)`` style:
state in, state out), so any split of the input stream into blocks gives the same output.

Exactness: for inputs that are linear between samples (FOH, the interpolation
``scipy.signal.lsim`` uses by default), the recurrence is the exact solution of
``x' = A x + B u`` at the sample times; no integration error. (Franklin, Powell & Workman,
*Digital Control of Dynamic Systems*, 3rd ed., sec. 6.3.2.)

Fast path: when the transition matrix is well diagonalizable (:func:`modal_form`), the
recurrence runs in modal coordinates, one first-order ``scipy.signal.lfilter`` per real mode
or complex-conjugate pair; otherwise (defective or ill-conditioned eigenvectors) the general
recurrence runs. Both are exact and agree to rounding (``bench/sim.py``, ``docs/vehicle.md``).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence, Tuple

import numpy as np
import scipy.linalg
import scipy.signal

from msg_tools.errors import ModelError, ParameterError, StateError

__all__ = ['StateSpace', 'DiscreteFOH', 'discretize_foh', 'FOHSimulator', 'ModalFOH',
           'modal_form']


def _names(names, n, prefix):
    if names is None:
        return tuple(f'{prefix}{i}' for i in range(n))
    names = tuple(names)
    if len(names) != n:
        raise ModelError(f'{prefix} names: expected {n}, got {len(names)}')
    return names


@dataclass(frozen=True)
class StateSpace:
    """Continuous-time linear model ``x' = A x + B u``, ``y = C x + D u``.

    Parameters
    ----------
    A, B, C, D : ndarray, shapes (n, n), (n, m), (p, n), (p, m)
    state_names, input_names, output_names : tuple of str
        Names of the states, inputs and outputs (defaults ``x0..``, ``u0..``, ``y0..``).
    state_units, input_units, output_units : tuple of str
        SI units of each (``'m'``, ``'N s'``, ``'m/s'`` ...); empty strings when unknown.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    state_names: Tuple[str, ...] = None
    input_names: Tuple[str, ...] = None
    output_names: Tuple[str, ...] = None
    state_units: Tuple[str, ...] = None
    input_units: Tuple[str, ...] = None
    output_units: Tuple[str, ...] = None

    def __post_init__(self):
        A = np.atleast_2d(np.asarray(self.A, dtype=float))
        n = A.shape[0]
        B = np.asarray(self.B, dtype=float).reshape(n, -1) if n else np.zeros((0, 0))
        m = B.shape[1]
        C = np.asarray(self.C, dtype=float).reshape(-1, n)
        p = C.shape[0]
        D = np.asarray(self.D, dtype=float)
        if D.size == 0 and p * m == 0:
            D = np.zeros((p, m))
        D = D.reshape(p, m)
        if A.shape != (n, n):
            raise ModelError(f'A must be square, got shape {A.shape}')
        for name, mat in (('A', A), ('B', B), ('C', C), ('D', D)):
            if not np.isfinite(mat).all():
                raise ModelError(f'{name} has non-finite entries')
            mat.setflags(write=False)
            object.__setattr__(self, name, mat)
        object.__setattr__(self, 'state_names', _names(self.state_names, n, 'x'))
        object.__setattr__(self, 'input_names', _names(self.input_names, m, 'u'))
        object.__setattr__(self, 'output_names', _names(self.output_names, p, 'y'))
        for attr, k in (('state_units', n), ('input_units', m), ('output_units', p)):
            units = getattr(self, attr)
            object.__setattr__(self, attr, ('',) * k if units is None else tuple(units))
            if len(getattr(self, attr)) != k:
                raise ModelError(f'{attr}: expected {k} entries, got {len(getattr(self, attr))}')

    @property
    def n_states(self) -> int:
        return self.A.shape[0]

    @property
    def n_inputs(self) -> int:
        return self.B.shape[1]

    @property
    def n_outputs(self) -> int:
        return self.C.shape[0]

    def output_index(self, name: str) -> int:
        try:
            return self.output_names.index(name)
        except ValueError:
            raise ModelError(f'no output named {name!r}; outputs: {", ".join(self.output_names)}')

    def select_outputs(self, names: Sequence[str]) -> 'StateSpace':
        """The same model with only the named outputs, in that order."""
        idx = [self.output_index(n) for n in names]
        return StateSpace(self.A, self.B, self.C[idx], self.D[idx], self.state_names,
                          self.input_names, tuple(names), self.state_units, self.input_units,
                          tuple(self.output_units[i] for i in idx))

    def frequency_response(self, f_hz) -> np.ndarray:
        """``H(j 2 pi f) = C (j w I - A)^-1 B + D`` for frequencies ``f_hz`` [Hz]; (k, p, m)."""
        f_hz = np.atleast_1d(np.asarray(f_hz, dtype=float))
        eye = np.eye(self.n_states)
        out = np.empty((f_hz.size, self.n_outputs, self.n_inputs), dtype=complex)
        for i, f in enumerate(f_hz):
            out[i] = self.C @ np.linalg.solve(2j * np.pi * f * eye - self.A, self.B) + self.D
        return out


@dataclass(frozen=True)
class DiscreteFOH:
    """Exact FOH recurrence ``x[k+1] = Phi x[k] + G0 u[k] + G1 u[k+1]``, ``y = C x + D u``.

    ``dt`` in s. Built by :func:`discretize_foh`.
    """

    Phi: np.ndarray
    G0: np.ndarray
    G1: np.ndarray
    C: np.ndarray
    D: np.ndarray
    dt: float


def discretize_foh(model: StateSpace, dt: float) -> DiscreteFOH:
    """Exact discretization of ``model`` for inputs linear between samples ``dt`` [s] apart.

    ``expm([[A dt, B dt, 0], [0, 0, I], [0, 0, 0]]) = [[Phi, Gamma1, Gamma2], ...]`` and
    ``x[k+1] = Phi x[k] + (Gamma1 - Gamma2) u[k] + Gamma2 u[k+1]``.
    """
    if not (np.isfinite(dt) and dt > 0):
        raise ParameterError('dt', 'a positive finite time step in s', dt)
    n, m = model.n_states, model.n_inputs
    M = np.zeros((n + 2 * m, n + 2 * m))
    M[:n, :n] = model.A * dt
    M[:n, n:n + m] = model.B * dt
    M[n:n + m, n + m:] = np.eye(m)
    E = scipy.linalg.expm(M)
    Phi = E[:n, :n]
    Gamma1 = E[:n, n:n + m]
    Gamma2 = E[:n, n + m:]
    return DiscreteFOH(Phi, Gamma1 - Gamma2, Gamma2, np.array(model.C), np.array(model.D),
                       float(dt))


class FOHSimulator:
    """Stream a model's response over blocks of input samples, exactly (FOH inputs).

    The state is ``(x, u_last)``: the state vector at the last processed sample and the input
    at that sample, or ``None`` before the first sample. Any split of the input into blocks
    gives the same outputs as one call on the whole input.

    Parameters
    ----------
    model : StateSpace
    dt : float
        Sample step [s].
    x0 : ndarray, shape (n,), optional
        State at the first sample (default zeros).
    fast : bool
        Use the modal form (:func:`modal_form`, recurrence run by ``scipy.signal.lfilter``)
        when the transition matrix is well diagonalizable; otherwise, or with ``fast=False``,
        the general recurrence. Both are exact; they agree to rounding.
    """

    STATE_VERSION = 1

    def __init__(self, model: StateSpace, dt: float, x0: Optional[np.ndarray] = None,
                 fast: bool = True):
        self.model = model
        self.dt = float(dt)
        self.discrete = discretize_foh(model, dt)
        n = model.n_states
        self.x0 = np.zeros(n) if x0 is None else np.asarray(x0, dtype=float).reshape(n)
        self.x: Optional[np.ndarray] = None
        self.u_last: Optional[np.ndarray] = None
        self.modal = modal_form(self.discrete) if fast else None

    @property
    def uses_modal_form(self) -> bool:
        """True when the fast (diagonalized, lfilter) path is in use."""
        return self.modal is not None

    def reset(self) -> None:
        self.x, self.u_last = None, None

    def get_state(self) -> dict:
        """The streaming state as plain lists (JSON-serializable)."""
        return {'version': self.STATE_VERSION, 'dt': self.dt,
                'x': None if self.x is None else self.x.tolist(),
                'u_last': None if self.u_last is None else self.u_last.tolist()}

    def set_state(self, state: dict) -> None:
        if state.get('version') != self.STATE_VERSION:
            raise StateError(f'simulator state version {state.get("version")!r}, '
                             f'expected {self.STATE_VERSION}')
        if not np.isclose(state['dt'], self.dt, rtol=1e-12, atol=0):
            raise StateError(f'simulator state has dt={state["dt"]} s, expected {self.dt} s')
        if state['x'] is None:
            self.reset()
            return
        x = np.asarray(state['x'], dtype=float)
        u = np.asarray(state['u_last'], dtype=float)
        if x.shape != (self.model.n_states,) or u.shape != (self.model.n_inputs,):
            raise StateError(f'simulator state shapes {x.shape}, {u.shape}; expected '
                             f'({self.model.n_states},), ({self.model.n_inputs},)')
        self.x, self.u_last = x, u

    def step_block(self, u: np.ndarray, return_states: bool = False):
        """Advance over input samples ``u`` (shape (k, m)); return outputs (k, p).

        With ``return_states`` also return the states at those samples (k, n).
        """
        u = np.asarray(u, dtype=float)
        if u.ndim != 2 or u.shape[1] != self.model.n_inputs:
            raise ParameterError('u', f'an array of shape (k, {self.model.n_inputs})', u.shape)
        k = u.shape[0]
        d = self.discrete
        X = np.empty((k, self.model.n_states))
        if k == 0:
            Y = np.empty((0, self.model.n_outputs))
            return (Y, X) if return_states else Y
        x, u_prev = self.x, self.u_last
        if self.modal is not None:
            return self._step_modal(u, x, u_prev, return_states)
        start = 0
        if x is None:
            x = self.x0.copy()
            X[0] = x
            start = 1
            u_prev = u[0]
        # Input contribution of every step at once, then the (cheap) state recursion.
        if start < k:
            u_prev_seq = np.vstack([u_prev[None, :], u[start:k - 1]]) if k - start > 0 else None
            drive = u_prev_seq @ d.G0.T + u[start:] @ d.G1.T
            PhiT = d.Phi.T
            for i in range(start, k):
                x = x @ PhiT + drive[i - start]
                X[i] = x
        self.x = X[-1].copy()
        self.u_last = u[-1].copy()
        Y = X @ d.C.T + u @ d.D.T
        return (Y, X) if return_states else Y

    def _step_modal(self, u, x, u_prev, return_states):
        """The recurrence in modal coordinates, one first-order ``lfilter`` per mode.

        With ``xi[k] = z[k] - G1 u[k]`` the FOH recurrence becomes strictly causal,
        ``xi[k+1] = lam xi[k] + (lam G1 + G0) u[k]``, run by ``lfilter([0, 1], [1, -lam])``;
        then ``y = Re(C V xi) + (Re(C V G1) + D) u`` and ``x = Re(V xi) + Re(V G1) u``. Layouts
        avoid complex copies: a real BLAS product gives the drive with real and imaginary
        parts interleaved (viewed as complex), the responses are viewed back as reals.
        """
        md = self.modal
        k = u.shape[0]
        if x is None:
            x_first = self.x0.copy()
            rest = u[1:]
            u_prev = u[0]
        else:
            x_first = None
            rest = u
        kr = rest.shape[0]
        if kr:
            z_prev = md.W @ (x if x_first is None else x_first)   # (r,) complex
            xi0 = md.lam * (z_prev - md.G1 @ u_prev) + md.Gp @ u_prev    # xi at rest[0]
            H = (rest[:, md.active] @ md.Gpi).view(complex)      # (kr, r): g' u[k]
            XI = np.empty((kr, md.lam.size), dtype=complex)
            for i in range(md.lam.size):
                XI[:, i], _ = scipy.signal.lfilter(_B01, md.den[i], H[:, i], zi=xi0[i:i + 1])
            XX = XI.view(float)                   # (kr, 2r) interleaved re/im
            z_last = XI[-1] + md.G1 @ rest[-1]
            self.x = (md.V @ z_last).real
        else:
            self.x = x_first.copy()
        self.u_last = u[-1].copy()
        d = self.discrete
        if return_states:
            X = np.empty((k, self.model.n_states))
            off = 0 if x_first is None else 1
            if off:
                X[0] = x_first
            if kr:
                np.matmul(XX, md.Vri, out=X[off:])
                X[off:] += rest @ md.VG1.T
            Y = X @ d.C.T + u @ d.D.T
            return Y, X
        Y = np.empty((k, self.model.n_outputs))
        off = 0
        if x_first is not None:
            Y[0] = d.C @ x_first + d.D @ u[0]
            off = 1
        if kr:
            np.matmul(XX, md.CVri, out=Y[off:])
            if md.e_active.size:
                Y[off:] += rest[:, md.e_active] @ md.ET
        return Y


_B01 = np.array([0.0, 1.0])


@dataclass(frozen=True)
class ModalFOH:
    """Diagonalized FOH recurrence for the representative modes of ``Phi = V diag(lam) V^-1``.

    One mode per real eigenvalue and one per complex-conjugate pair (the partner is the complex
    conjugate for real inputs): ``z[k+1] = lam z[k] + G0 u[k] + G1 u[k+1]``, ``z = W x`` and
    ``x = Re(V z)``, where ``V`` holds each pair's eigenvector times 2.
    """

    lam: np.ndarray      # (r,) complex
    W: np.ndarray        # (r, n) complex
    V: np.ndarray        # (n, r) complex (pairs weighted 2)
    G0: np.ndarray       # (r, m) complex
    G1: np.ndarray       # (r, m) complex
    cond: float
    active: np.ndarray = None   # inputs with a nonzero column in Gp = lam G1 + G0
    Gp: np.ndarray = None       # (r, m) complex: lam G1 + G0 (strictly causal form)
    Gpi: np.ndarray = None      # (m_a, 2r) real: Gp^T, re/im interleaved per mode
    Vri: np.ndarray = None      # (2r, n) real: rows re(V^T), -im(V^T) interleaved
    CVri: np.ndarray = None     # (2r, p) real: the same for C V
    VG1: np.ndarray = None      # (n, m) real: Re(V G1)
    den: tuple = ()             # per mode, the lfilter denominator [1, -lam]
    e_active: np.ndarray = None  # inputs with a nonzero column in E = Re(C V G1) + D
    ET: np.ndarray = None       # (m_e, p): the matching rows of E^T


#: Largest eigenvector-matrix condition number for the modal form. Rounding in the modal
#: path grows like cond(V) * eps; 1e5 keeps it below ~1e-11 relative.
MODAL_MAX_COND = 1e5


def modal_form(d: 'DiscreteFOH', max_cond: float = MODAL_MAX_COND) -> Optional[ModalFOH]:
    """The modal (diagonalized) form of ``d``, or None if ``Phi`` is defective or its
    eigenvector matrix ill-conditioned (``cond(V) > max_cond``): then use the general path."""
    n = d.Phi.shape[0]
    if n == 0:
        return None
    lam, V = np.linalg.eig(d.Phi)
    cond = np.linalg.cond(V)
    if not np.isfinite(cond) or cond > max_cond:
        return None
    W = np.linalg.inv(V)
    scale = max(1.0, np.abs(lam).max())
    tol = 1e-12 * scale
    reps, used = [], np.zeros(n, dtype=bool)
    for i in range(n):
        if used[i]:
            continue
        if abs(lam[i].imag) <= tol:
            reps.append((i, 1.0))
            used[i] = True
            continue
        # partner: the unused eigenvalue closest to conj(lam[i])
        cand = [j for j in range(n) if not used[j] and j != i]
        if not cand:
            return None
        j = min(cand, key=lambda j: abs(lam[j] - np.conj(lam[i])))
        if abs(lam[j] - np.conj(lam[i])) > 1e-9 * scale:
            return None
        used[i] = used[j] = True
        reps.append((i, 2.0))
    idx = [i for i, _ in reps]
    w = np.array([wt for _, wt in reps])
    lam_r = lam[idx].astype(complex)
    real = np.array([wt == 1.0 for _, wt in reps])
    lam_r[real] = lam_r[real].real
    Wr = W[idx]
    Vr = V[:, idx] * w
    # reconstruction check: Re(V diag(lam) W) must reproduce Phi
    Phi_rec = ((Vr * lam_r) @ Wr).real
    if np.abs(Phi_rec - d.Phi).max() > 1e-10 * max(1.0, np.abs(d.Phi).max()):
        return None
    G0, G1 = Wr @ d.G0, Wr @ d.G1
    r = lam_r.size
    Gp = lam_r[:, None] * G1 + G0
    active = np.flatnonzero(np.abs(Gp).sum(axis=0) > 0)
    Gpi = np.empty((active.size, 2 * r))
    Gpi[:, 0::2], Gpi[:, 1::2] = Gp[:, active].real.T, Gp[:, active].imag.T

    def interleave_rows(Mc):          # (k, r) complex -> (2r, k) real: Re(Z Mc^T) = ZZ out
        out = np.empty((2 * r, Mc.shape[0]))
        out[0::2], out[1::2] = Mc.real.T, -Mc.imag.T
        return out

    E = (d.C @ Vr @ G1).real + d.D
    e_active = np.flatnonzero(np.abs(E).sum(axis=0) > 0)
    return ModalFOH(lam_r, Wr, Vr, G0, G1, float(cond), active, Gp, np.ascontiguousarray(Gpi),
                    interleave_rows(Vr), interleave_rows(d.C @ Vr), (Vr @ G1).real,
                    tuple(np.array([1.0, -lv]) for lv in lam_r), e_active,
                    np.ascontiguousarray(E[:, e_active].T))
