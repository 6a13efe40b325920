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
recurrence runs in modal coordinates, one complex mode per real eigenvalue or conjugate pair,
all modes at once as a scaled prefix sum (``xi[t] = lam^t sum lam^-s g[s]``: one matmul for
the drive, one ``cumsum``, one matmul for the outputs per segment; per-mode
``scipy.signal.lfilter`` for modes too fast for the scaling); otherwise (defective or
ill-conditioned eigenvectors) the general recurrence runs. Both are exact and agree to
rounding (``bench/sim.py``, ``docs/vehicle.md``); any split of the input into blocks gives the
same outputs to rounding, and the same blocks give the same bits (a replay of the recorded
blocks reproduces the live run).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence, Tuple

import numpy as np
import scipy.linalg

from msg_tools.errors import ModelError, ParameterError, StateError

__all__ = ['StateSpace', 'DiscreteFOH', 'discretize_foh', 'FOHSimulator', 'ModalFOH',
           'modal_form', 'RateInputForm', 'rate_input_form']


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
class RateInputForm:
    """A model whose rate inputs are eliminated: the values drive it alone (FOH-exact).

    For ``x' = A x + B0 u + B1 u'``, ``y = C x + D0 u + D1 u'`` (``u'`` the time derivative
    of the value inputs ``u``), the change of state ``w = x - B1 u`` gives
    ``w' = A w + (A B1 + B0) u`` and ``y = C w + (C B1 + D0) u + D1 u'``: no derivative of
    the input drives the states, so the exact FOH recurrence of :attr:`model` (inputs ``u``
    linear between samples, ``u'`` the hold's slope) is the exact response to the
    piecewise-linear ``u`` (a step sampled at ``dt`` is a ramp over one sample).

    Attributes
    ----------
    model : StateSpace
        ``(A, A B1 + B0, C, C B1 + D0)``: states ``w`` (named as ``x``), inputs ``u``.
    B1 : ndarray, (n, m)
        ``x = w + B1 u``.
    D1 : ndarray, (p, m)
        Direct feedthrough of the rates ``u'`` (add ``D1 u'`` to the outputs; zero for
        outputs that do not read a rate directly).
    """

    model: StateSpace
    B1: np.ndarray
    D1: np.ndarray

    def states(self, W: np.ndarray, U: np.ndarray) -> np.ndarray:
        """Physical states ``x = w + B1 u`` for rows ``W`` (k, n) and inputs ``U`` (k, m)."""
        return W + U @ self.B1.T


def rate_input_form(model: StateSpace, values: Sequence[str],
                    rates: Sequence[str]) -> RateInputForm:
    """Eliminate the rate inputs ``rates[i] = d/dt values[i]`` of ``model``.

    Parameters
    ----------
    model : StateSpace
        Inputs include ``values`` and ``rates`` (same length, paired by position); any other
        input is an error.
    values, rates : sequence of str
        Input names, e.g. ``('z_fl', ...)`` [m] and ``('zd_fl', ...)`` [m/s].

    Returns
    -------
    RateInputForm
        See there; the reduced model's inputs are ``values`` in that order.
    """
    values, rates = tuple(values), tuple(rates)
    names = model.input_names
    if len(values) != len(rates) or sorted(values + rates) != sorted(names):
        raise ModelError(f'rate_input_form: inputs {names} are not the pairs {values}, {rates}')
    iv = [names.index(v) for v in values]
    ir = [names.index(r) for r in rates]
    B0, B1 = model.B[:, iv], model.B[:, ir]
    D0, D1 = model.D[:, iv], model.D[:, ir]
    reduced = StateSpace(model.A, model.A @ B1 + B0, model.C, model.C @ B1 + D0,
                         model.state_names, values, model.output_names, model.state_units,
                         tuple(model.input_units[i] for i in iv), model.output_units)
    return RateInputForm(reduced, np.array(B1), np.array(D1))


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
        Use the modal form (:func:`modal_form`, recurrence run as a vectorized scan) when
        the transition matrix is well diagonalizable; otherwise, or with ``fast=False``, the
        general recurrence. Both are exact; they agree to rounding.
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
        if self.modal is not None and not self.modal.seg_max:
            # its per-mode lfilter path: scipy.signal imported with the simulator, not at the
            # module's import (~1 s of every command's start-up) nor inside a block's callback
            import scipy.signal  # noqa: F401
        self._columns_checked: set = set()         # (columns, width) pairs already validated
        self._pow: Optional[np.ndarray] = None     # scan tables lam^t, lam^-t (modal path)
        self._ipow: Optional[np.ndarray] = None
        self._buffers: dict = {}                  # work arrays reused across blocks

    @property
    def uses_modal_form(self) -> bool:
        """True when the fast (diagonalized, lfilter) path is in use."""
        return self.modal is not None

    def reset(self) -> None:
        self.x, self.u_last = None, None

    def get_state(self) -> dict:
        """The streaming state as plain lists (JSON-serializable): ``x`` and ``u_last``.

        Floats survive JSON exactly, so a restored stream continues with the same bits as an
        uninterrupted one fed the same blocks.
        """
        x = self.x
        return {'version': self.STATE_VERSION, 'dt': self.dt,
                'x': None if x is None else x.tolist(),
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

    def step_block(self, u: np.ndarray, return_states: bool = False, columns=None, out=None,
                   offset=None):
        """Advance over input samples ``u`` (shape (k, m)); return outputs (k, p).

        With ``return_states`` also return the states at those samples (k, n).

        Parameters
        ----------
        u : ndarray, shape (k, m), or (k, c) with ``columns``
            Input samples (SI units of the model's inputs).
        columns : sequence of int, optional
            The model's inputs are columns ``columns`` (m of them) of ``u``.
        out : ndarray, shape (k, p), float64, optional
            Write the outputs here (may be a strided view, e.g. columns of a block array) and
            return it. Not with ``return_states``.
        offset : ndarray, shape (p,), optional
            Constant added to every output row (e.g. a static preload). Not with
            ``return_states``.
        """
        u = np.asarray(u, dtype=float)
        m = self.model.n_inputs
        if columns is not None:
            columns = self._check_columns(u, columns)
        elif u.ndim != 2 or u.shape[1] != m:
            raise ParameterError('u', f'an array of shape (k, {m})', u.shape)
        k = u.shape[0]
        p = self.model.n_outputs
        if return_states and (out is not None or offset is not None):
            raise ParameterError('out', 'None with return_states=True', 'an array')
        if out is not None and (not isinstance(out, np.ndarray) or out.dtype != np.float64
                                or out.shape != (k, p)):
            raise ParameterError('out', f'a float64 array of shape ({k}, {p})',
                                 getattr(out, 'shape', type(out).__name__))
        if offset is not None:
            offset = np.asarray(offset, dtype=float)
            if offset.shape != (p,):
                raise ParameterError('offset', f'an array of shape ({p},)', offset.shape)
        if k == 0:
            Y = np.empty((0, p)) if out is None else out
            return (Y, np.empty((0, self.model.n_states))) if return_states else Y
        if columns is not None:
            u = u[:, list(columns)]
        if out is not None or offset is not None:
            Y = self._step_block(u, False)
            if out is None:
                out = Y
            if offset is None:
                out[...] = Y
            else:
                np.add(Y, offset, out=out)
            return out
        return self._step_block(u, return_states)

    def _check_columns(self, u, columns) -> tuple:
        key = columns if isinstance(columns, tuple) else tuple(columns)
        c = u.shape[1] if u.ndim == 2 else -1
        if (key, c) not in self._columns_checked:
            m = self.model.n_inputs
            ok = u.ndim == 2 and len(key) == m and all(
                isinstance(i, (int, np.integer)) and not isinstance(i, bool) and 0 <= i < c
                for i in key)
            if not ok:
                raise ParameterError('columns', f'{m} column indices into u (shape (k, c))',
                                     f'{key} for u of shape {u.shape}')
            self._columns_checked.add((key, c))
        return key

    def _step_block(self, u, return_states):
        """The numpy paths (general recurrence; modal scan / lfilter / modal_recursion)."""
        k = u.shape[0]
        d = self.discrete
        x, u_prev = self.x, self.u_last
        if self.modal is not None:
            return self._step_modal(u, x, u_prev, return_states)
        X = np.empty((k, self.model.n_states))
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

    def _tables(self, n: int):
        """``lam^t`` and ``lam^-t`` for ``t = 0..n-1`` (complex (n, r)), grown on demand.

        Built once per simulator (:func:`_power_table`); a few ulps per entry.
        """
        if self._pow is None or self._pow.shape[0] < n:
            size = min(self.modal.seg_max, max(n, 2 * (0 if self._pow is None
                                                       else self._pow.shape[0])))
            self._pow, self._ipow = _power_table(self.modal.log_lam, size), \
                _power_table(-self.modal.log_lam, size)
        return self._pow[:n], self._ipow[:n]

    def _step_modal(self, u, x, u_prev, return_states):
        """The recurrence in modal coordinates, all modes at once (scan) or one lfilter each.

        With ``xi[k] = z[k] - G1 u[k]`` the FOH recurrence becomes strictly causal,
        ``xi[k+1] = lam xi[k] + Gp u[k]`` (``Gp = lam G1 + G0``), and
        ``y = Re(C V xi) + (Re(C V G1) + D) u``, ``x = Re(V xi) + Re(V G1) u``. At the first
        sample ``xi = W x0 - G1 u[0]``; after a block ``xi = lam W x + G0 u_last``, so every
        sample of a block goes through the same code.

        Scan: over a segment of ``L`` samples starting at ``xi[0]``,
        ``xi[t] = lam^t (xi[0] + sum_{s=1..t} lam^-s Gp u[s-1])``: one matmul for the drive,
        a scale, one ``cumsum`` and an unscale, for all modes at once (vectorized, no per-mode
        calls). Rounding matches the recursion (each partial sum's error is scaled back by
        ``lam^t``); ``L`` is bounded so ``|lam|^+-L`` stays within 1e+-150 (``seg_max``).
        """
        md = self.modal
        k = u.shape[0]
        if x is None:
            xi = md.W @ self.x0 - md.G1 @ u[0]
        else:
            xi = md.LW @ x + md.G0 @ u_prev
        if return_states:
            M, cols, F = md.XYri, md.xy_cols, md.XYE    # [x | y] = XX M + u[:, cols] F
        else:
            M, cols, F = md.CVri, md.out_cols, md.ET
        out = np.empty((k, M.shape[1]))         # fresh: the caller keeps it
        if md.seg_max:
            # segment by segment, so the work arrays stay in cache between the passes
            L = min(md.seg_max, SCAN_SEGMENT)
            XI = self._scratch('xi', min(L, k), md.lam.size, complex)
            FT = None if cols is None else self._scratch('ft', min(L, k), M.shape[1], float)
            for s0 in range(0, k, L):
                n = min(L, k - s0)
                seg = XI[:n]
                seg[0] = xi
                if n > 1 and md.in_cols is not None:
                    np.matmul(u[s0:s0 + n - 1, md.in_cols], md.Gpi, out=seg.view(float)[1:])
                elif n > 1:
                    seg[1:] = 0.0
                pw, ipw = self._tables(n)
                np.multiply(seg, ipw, out=seg)
                np.cumsum(seg, axis=0, out=seg)
                np.multiply(seg, pw, out=seg)
                o = out[s0:s0 + n]
                np.matmul(seg.view(float), M, out=o)
                if cols is not None:
                    o += np.matmul(u[s0:s0 + n, cols], F, out=FT[:n])
                if s0 + n < k:
                    xi = md.lam * seg[-1] + md.Gp @ u[s0 + n - 1]
            xi_last = seg[-1]
        else:
            import scipy.signal     # loaded by __init__ for this path: a lookup here
            XI = np.empty((k, md.lam.size), dtype=complex)
            H = (u[:-1, md.in_cols] @ md.Gpi).view(complex) if md.in_cols is not None \
                else np.zeros((k - 1, md.lam.size), dtype=complex)
            for i in range(md.lam.size):
                XI[:, i], _ = scipy.signal.lfilter(_B01, md.den[i], np.r_[H[:, i], 0.0],
                                                   zi=xi[i:i + 1])
            np.matmul(XI.view(float), M, out=out)
            if cols is not None:
                out += u[:, cols] @ F
            xi_last = XI[-1]
        self.x = (md.V @ (xi_last + md.G1 @ u[-1])).real
        self.u_last = u[-1].copy()
        if return_states:
            n = self.model.n_states
            return out[:, n:], out[:, :n]
        return out

    def _scratch(self, name: str, k: int, width: int, dtype) -> np.ndarray:
        """A reused (k, width) work array: fresh large arrays cost page faults on every block
        (about as much as the arithmetic); blocks longer than ``SCRATCH_MAX_ROWS`` samples get a
        temporary instead, so one long call does not pin its memory.
        """
        if k > SCRATCH_MAX_ROWS:
            return np.empty((k, width), dtype=dtype)
        key = (name, width, np.dtype(dtype).char)
        buf = self._buffers.get(key)
        if buf is None or buf.shape[0] < k:
            buf = self._buffers[key] = np.empty((k, width), dtype=dtype)
        return buf[:k]


_B01 = np.array([0.0, 1.0])


def _power_table(log_lam: np.ndarray, size: int) -> np.ndarray:
    """``exp(t log_lam)`` for ``t = 0..size-1``, shape (size, r), by doubling:
    rows ``[n, 2n)`` are rows ``[0, n)`` times ``exp(n log_lam)`` (each entry a product of at
    most ``log2(size)`` correctly rounded exponentials, against ``size * r`` complex ``exp``).
    """
    out = np.empty((size, log_lam.size), dtype=complex)
    out[0] = 1.0
    n = 1
    while n < size:
        w = min(n, size - n)
        np.multiply(out[:w], np.exp(n * log_lam), out=out[n:n + w])
        n += w
    return out


@dataclass(frozen=True)
class ModalFOH:
    """Diagonalized FOH recurrence for the representative modes of ``Phi = V diag(lam) V^-1``.

    One mode per real eigenvalue and one per complex-conjugate pair (the partner is the complex
    conjugate for real inputs): ``z[k+1] = lam z[k] + G0 u[k] + G1 u[k+1]``, ``z = W x`` and
    ``x = Re(V z)``, where ``V`` holds each pair's eigenvector times 2. The products the
    simulator needs per block are folded here once (``C V``, ``V G1``, ``D``; real matrices
    with re/im interleaved per mode, so a complex array viewed as real multiplies them).
    """

    lam: np.ndarray      # (r,) complex
    W: np.ndarray        # (r, n) complex
    V: np.ndarray        # (n, r) complex (pairs weighted 2)
    G0: np.ndarray       # (r, m) complex
    G1: np.ndarray       # (r, m) complex
    cond: float
    LW: np.ndarray = None       # (r, n) complex: diag(lam) W
    Gp: np.ndarray = None       # (r, m) complex: lam G1 + G0 (strictly causal form)
    in_cols: object = None      # slice / index array of the inputs with a nonzero Gp column
    Gpi: np.ndarray = None      # (m_a, 2r) real: Gp^T for in_cols, re/im interleaved per mode
    CVri: np.ndarray = None     # (2r, p) real: Re(Z (C V)^T) = Z.view(float) @ CVri
    out_cols: object = None     # inputs with a nonzero column in E = Re(C V G1) + D
    ET: np.ndarray = None       # (m_e, p): the matching rows of E^T
    XYri: np.ndarray = None     # (2r, n + p) real: [V | C V] interleaved the same way
    xy_cols: object = None      # inputs with a nonzero column in [Re(V G1); E]
    XYE: np.ndarray = None      # (m_xy, n + p): the matching rows of [Re(V G1); E]^T
    den: tuple = ()             # per mode, the lfilter denominator [1, -lam]
    log_lam: np.ndarray = None  # (r,) complex: log(lam)
    seg_max: int = 0            # scan segment length bound (0: per-mode lfilter instead)


#: Largest eigenvector-matrix condition number for the modal form. Rounding in the modal
#: path grows like cond(V) * eps; 1e5 keeps it below ~1e-11 relative.
MODAL_MAX_COND = 1e5
#: Scan segments keep ``|lam|^+-L`` within ``exp(+-SCAN_LOG_RANGE)`` (1e+-150, far from
#: overflow and from subnormals) and at most ``SCAN_MAX_SEGMENT`` samples (table size); modes
#: decaying so fast that fewer than ``SCAN_MIN_SEGMENT`` samples fit run one lfilter each.
SCAN_LOG_RANGE = 150 * np.log(10.0)
SCAN_MAX_SEGMENT = 2048
SCAN_MIN_SEGMENT = 256
#: Samples per scan segment (the work arrays of one segment fit in a core's L2 cache).
SCAN_SEGMENT = 1024
#: Longest block whose work arrays a simulator keeps for the next block.
SCRATCH_MAX_ROWS = 65536


def _columns(mask):
    """``mask`` (bool per input) as a slice when its True entries are contiguous, an index
    array otherwise, or None when none is True (indexing by a slice makes no copy).
    """
    idx = np.flatnonzero(mask)
    if idx.size == 0:
        return None
    if idx[-1] - idx[0] + 1 == idx.size:
        return slice(int(idx[0]), int(idx[-1]) + 1)
    return idx


def modal_form(d: 'DiscreteFOH', max_cond: float = MODAL_MAX_COND) -> Optional[ModalFOH]:
    """The modal (diagonalized) form of ``d``, or None if ``Phi`` is defective or its
    eigenvector matrix ill-conditioned (``cond(V) > max_cond``): then use the general path.
    """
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
    # one representative per real eigenvalue and per complex-conjugate pair (the member with
    # positive imaginary part; its partner must be the conjugate of another eigenvalue)
    pos, neg = np.flatnonzero(lam.imag > tol), np.flatnonzero(lam.imag < -tol)
    if pos.size != neg.size:
        return None
    if pos.size:
        dist = np.abs(lam[neg][None, :] - np.conj(lam[pos])[:, None])
        partner = dist.argmin(axis=1)
        if np.unique(partner).size != pos.size or \
                dist[np.arange(pos.size), partner].max() > 1e-9 * scale:
            return None
    real = np.abs(lam.imag) <= tol
    idx = np.flatnonzero(real | (lam.imag > tol))
    real = real[idx]
    w = np.where(real, 1.0, 2.0)
    lam_r = lam[idx].astype(complex)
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

    def interleave_cols(Mc):          # (r, k) complex -> (k, 2r) real, re/im per mode
        out = np.empty((Mc.shape[1], 2 * r))
        out[:, 0::2], out[:, 1::2] = Mc.real.T, Mc.imag.T
        return out

    def interleave_rows(Mc):          # (k, r) complex -> (2r, k) real: Re(Z Mc^T) = ZZ out
        out = np.empty((2 * r, Mc.shape[0]))
        out[0::2], out[1::2] = Mc.real.T, -Mc.imag.T
        return out

    in_cols = _columns(np.abs(Gp).sum(axis=0) > 0)
    Gpi = None if in_cols is None else np.ascontiguousarray(interleave_cols(Gp)[in_cols])
    CV = d.C @ Vr
    E = (CV @ G1).real + d.D                      # (p, m)
    out_cols = _columns(np.abs(E).sum(axis=0) > 0)
    ET = None if out_cols is None else np.ascontiguousarray(E.T[out_cols])
    XE = np.vstack([(Vr @ G1).real, E])           # (n + p, m)
    xy_cols = _columns(np.abs(XE).sum(axis=0) > 0)
    XYE = None if xy_cols is None else np.ascontiguousarray(XE.T[xy_cols])
    with np.errstate(divide='ignore'):
        log_lam = np.log(lam_r)
    rate = np.abs(log_lam.real).max()             # fastest decay or growth per sample
    seg_max = SCAN_MAX_SEGMENT if rate == 0 else int(min(SCAN_MAX_SEGMENT,
                                                         SCAN_LOG_RANGE / rate))
    if not np.isfinite(log_lam).all() or seg_max < SCAN_MIN_SEGMENT:
        seg_max = 0
    return ModalFOH(lam_r, Wr, Vr, G0, G1, float(cond), lam_r[:, None] * Wr, Gp, in_cols,
                    Gpi, np.ascontiguousarray(interleave_rows(CV)), out_cols, ET,
                    np.ascontiguousarray(np.hstack([interleave_rows(Vr), interleave_rows(CV)])),
                    xy_cols, XYE, tuple(np.array([1.0, -lv]) for lv in lam_r), log_lam,
                    seg_max)
