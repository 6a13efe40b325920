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
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional, Sequence, Tuple

import numpy as np
import scipy.linalg

from msg_tools.errors import ModelError, ParameterError, StateError

__all__ = ['StateSpace', 'DiscreteFOH', 'discretize_foh', 'FOHSimulator']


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
    """

    STATE_VERSION = 1

    def __init__(self, model: StateSpace, dt: float, x0: Optional[np.ndarray] = None):
        self.model = model
        self.dt = float(dt)
        self.discrete = discretize_foh(model, dt)
        n = model.n_states
        self.x0 = np.zeros(n) if x0 is None else np.asarray(x0, dtype=float).reshape(n)
        self.x: Optional[np.ndarray] = None
        self.u_last: Optional[np.ndarray] = None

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
