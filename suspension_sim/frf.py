"""Frequency responses of the linear chain road -> vehicle -> component on its mounts (pure).

Every model of the chain is a continuous LTI model ``x' = A x + B u``, ``y = C x + D u``
(:class:`suspension_sim.lti.StateSpace`). Its frequency response at ``w = 2 pi f`` is

    H(j w) = C (j w I - A)^-1 B + D.

:class:`ModalFRF` evaluates it through the modal decomposition ``A = V diag(lambda) V^-1``,
computed once per model: with ``Bm = V^-1 B`` and ``Cm = C V``,

    H(j w) = Cm diag(1 / (j w - lambda)) Bm + D,

so each further frequency costs ``p n m`` multiply-adds and no solve, and any set of outputs
that are linear combinations of the model's outputs costs no more. When ``V`` is
ill-conditioned (a defective or nearly defective ``A``, cond(V) > :data:`MODAL_MAX_COND`) the
response is solved directly per frequency instead (same numbers to rounding, slower).

Road rates. The vehicle's bond graph takes the road as flow sources ``zd = dz/dt`` and the
elevations ``z`` enter the outputs only (docs/vehicle.md). For a consistent road ``zd = j w z``,
so the response to the elevations is ``H_z + j w H_zd`` (:class:`ModalFRF` with
``rate_inputs``): the same model the time domain runs in its rate-input form
(:func:`suspension_sim.lti.rate_input_form`).

The chain (one-way model, docs/mounts.md): the component's mount forces respond to the body
accelerations ``heave_acc, pitch_acc, roll_acc`` and, through the tilt of gravity, to
``pitch, roll`` (:func:`suspension_sim.component.component_model` with ``gravity_tilt``), so

    H_force/road(j w) = H_force/body(j w) H_body/road(j w)

with ``H_body/road`` the vehicle's five body channels (:data:`BODY_CHANNELS`) computed once per
vehicle and road geometry, and ``H_force/body`` the component's own 12-state model, once per
placement and mount set (:func:`one_way_force_frf`). Any body point's motion is a linear
combination of the body channels (:func:`body_point_frf`). The coupled model (the component's
reaction on the body included, :func:`suspension_sim.coupled.coupled_model`) has its own
modal decomposition per configuration (:func:`coupled_force_frf`; no gravity terms, as the
time-domain coupled stage).

Discrete time. The time-domain stages run the exact first-order-hold recurrence at the
sample time ``dt``; its response to a sampled smooth input differs from the continuous one by
``O((w dt)^2)`` (about 1 % in PSD at 47 Hz and 1 kHz, see docs/spectral.md).
:func:`foh_response_factor` gives the hold's factor for comparisons with sampled records.
"""
from __future__ import annotations

from typing import Mapping, Optional, Sequence, Tuple

import numpy as np

from msg_tools.errors import ModelError, ParameterError

from .lti import StateSpace

__all__ = ['ModalFRF', 'MODAL_MAX_COND', 'BODY_CHANNELS', 'vehicle_body_frf',
           'vehicle_output_frf', 'component_force_frf', 'component_response_frf',
           'component_input_matrix', 'one_way_force_frf',
           'coupled_force_frf', 'body_point_frf', 'foh_response_factor']

#: Above this (1-norm) condition number of the eigenvector matrix the response is solved
#: directly.
MODAL_MAX_COND = 1e8

#: The body channels the component model reads, as vehicle outputs, in the component's
#: input order (heave_acc, pitch_acc, roll_acc, then pitch and roll for the gravity tilt).
BODY_CHANNELS = ('body_heave_acc', 'body_pitch_acc', 'body_roll_acc', 'body_pitch',
                 'body_roll')


def _frequencies(f_hz) -> np.ndarray:
    f = np.atleast_1d(np.asarray(f_hz, dtype=float))
    if f.ndim != 1 or not np.isfinite(f).all() or (f < 0).any():
        raise ParameterError('f_hz', 'a 1-D array of finite frequencies >= 0 in Hz',
                             f'shape {f.shape}')
    return f


class ModalFRF:
    """Frequency response of a state-space model from its modal decomposition (built once).

    Parameters
    ----------
    model : StateSpace
    rate_inputs : (values, rates), optional
        Input names paired by position, ``rates[i] = d/dt values[i]`` (the road's ``zd_<c>``
        of ``z_<c>``): the response is then to the ``values`` alone, ``H_values + j w
        H_rates`` (a consistent input ``u' = j w u``). Without it, to every input.
    outputs : sequence of str, optional
        Only these outputs (in this order); default all.

    Attributes
    ----------
    input_names, output_names : tuple of str
        The inputs and outputs of the response, in its axis order.
    modal : bool
        True when the modal decomposition is used (well-conditioned eigenvectors).
    eigenvalues : ndarray (n,) complex
        Eigenvalues of ``A`` [1/s].
    """

    def __init__(self, model: StateSpace, rate_inputs: Optional[Tuple[Sequence[str],
                                                                      Sequence[str]]] = None,
                 outputs: Optional[Sequence[str]] = None):
        if outputs is not None:
            model = model.select_outputs(list(outputs))
        names = model.input_names
        if rate_inputs is not None:
            values, rates = (tuple(v) for v in rate_inputs)
            if len(values) != len(rates) or sorted(values + rates) != sorted(names):
                raise ModelError(f'ModalFRF: inputs {names} are not the pairs {values}, '
                                 f'{rates}')
            iv = [names.index(v) for v in values]
            ir = [names.index(r) for r in rates]
            self.input_names = values
        else:
            iv, ir = list(range(len(names))), []
            self.input_names = tuple(names)
        self.output_names = tuple(model.output_names)
        self._B0, self._D0 = model.B[:, iv], model.D[:, iv]
        self._B1 = model.B[:, ir] if ir else None
        self._D1 = model.D[:, ir] if ir else None
        self._A, self._C = model.A, model.C
        lam, V = np.linalg.eig(model.A) if model.n_states else (np.zeros(0), np.eye(0))
        self.eigenvalues = lam
        # 1-norm condition number from the inverse the modal form needs anyway (an SVD for
        # the 2-norm one costs more than the rest of a small model's evaluation)
        try:
            Vinv = np.linalg.inv(V)
            cond = np.linalg.norm(V, 1) * np.linalg.norm(Vinv, 1) if model.n_states else 1.0
        except np.linalg.LinAlgError:
            Vinv, cond = None, np.inf
        self.modal = bool(np.isfinite(cond) and cond <= MODAL_MAX_COND)
        #: ``V^-1`` (None when not modal): modal input matrices ``V^-1 B`` of other models
        #: with the same ``A`` (:func:`component_input_matrix`).
        self.eigenvector_inverse = Vinv if self.modal else None
        if self.modal:
            self._Cm = model.C @ V                          # (p, n)
            self._Bm0 = Vinv @ self._B0                     # (n, m)
            self._Bm1 = None if self._B1 is None else Vinv @ self._B1

    @property
    def modal_output_matrix(self) -> Optional[np.ndarray]:
        """``C V`` (p, n) complex (None when not modal)."""
        return self._Cm if self.modal else None

    @property
    def shape(self) -> Tuple[int, int]:
        """(outputs, inputs) of the response."""
        return len(self.output_names), len(self.input_names)

    def __call__(self, f_hz) -> np.ndarray:
        """``H(j 2 pi f)`` of shape (nf, p, m) for frequencies ``f_hz`` [Hz] (1-D, >= 0).

        Frequencies must avoid eigenvalues on the imaginary axis (0 Hz with the vehicle's
        zero warp eigenvalue: an integrator); the road's band starts above 0 Hz.
        """
        f = _frequencies(f_hz)
        jw = 2j * np.pi * f
        if self.modal:
            r = 1.0 / (jw[:, None] - self.eigenvalues[None, :])         # (nf, n)
            H = _modal_sum(r, self._Cm, self._Bm0) + self._D0[None]
            if self._Bm1 is not None:
                H1 = _modal_sum(r, self._Cm, self._Bm1) + self._D1[None]
                H = H + jw[:, None, None] * H1
            return H
        n = self._A.shape[0]
        eye = np.eye(n)
        B = self._B0 if self._B1 is None else np.hstack([self._B0, self._B1])
        m0 = self._B0.shape[1]
        out = np.empty((f.size,) + self.shape, dtype=complex)
        for i, w in enumerate(jw):
            X = np.linalg.solve(w * eye - self._A, B)
            Y = self._C @ X
            H = Y[:, :m0] + self._D0
            if self._B1 is not None:
                H = H + w * (Y[:, m0:] + self._D1)
            out[i] = H
        return out

    def factor_response(self, f_hz, factor) -> np.ndarray:
        """``H(j 2 pi f) L(f)`` of shape (p, nf, r) for an input factor ``factor`` (nf, m, r)
        (e.g. the road's, ``S_u = L L^H``), output axis first, without forming ``H``: ``Cm
        diag(1 / (j w - lambda)) (Bm L) + D L`` (the rates folded in: ``Bm = Bm0 + j w Bm1``),
        ``p n nf r + n m nf r`` multiply-adds instead of ``p n nf m``. Equal to ``H(f) @ L``
        to rounding; solved per frequency when not modal.
        """
        f = _frequencies(f_hz)
        L = np.asarray(factor)
        m = len(self.input_names)
        if L.ndim != 3 or L.shape[0] != f.size or L.shape[1] != m:
            raise ParameterError('factor', f'an input factor ({f.size}, {m}, r)',
                                 f'shape {L.shape}')
        nf, _, r = L.shape
        if not self.modal:
            return np.ascontiguousarray((self(f) @ L).transpose(1, 0, 2))
        jw = 2j * np.pi * f
        Lt = np.ascontiguousarray(L.transpose(1, 0, 2)).reshape(m, nf * r)   # (m, nf r)
        jwr = np.repeat(jw, r)

        Lv = Lt.view(np.float64)                                           # (m, 2 nf r)

        def product(B):                     # B L, a real B on the real and imaginary parts
            if np.isrealobj(B):
                return (B @ Lv).view(complex)
            return B @ Lt

        def through(B0, B1):                # (B0 + j w B1) L, (rows, nf r)
            out = product(B0)
            if B1 is not None and B1.any():
                out += product(B1) * jwr
            return out
        res = 1.0 / (jw[None, :] - self.eigenvalues[:, None])            # (n, nf)
        X = through(self._Bm0, self._Bm1).reshape(-1, nf, r)
        X *= res[:, :, None]
        Y = self._Cm @ X.reshape(X.shape[0], nf * r)
        if self._D0.any() or (self._D1 is not None and self._D1.any()):
            Y += through(self._D0, self._D1)
        return Y.reshape(-1, nf, r)


def _modal_sum(r: np.ndarray, Cm: np.ndarray, Bm: np.ndarray) -> np.ndarray:
    """``Cm diag(r_f) Bm`` for every row ``r_f`` of ``r`` (nf, n): (nf, p, m), as one matrix
    product ``r @ W`` with ``W[k, (i, j)] = Cm[i, k] Bm[k, j]``.
    """
    p, n = Cm.shape
    m = Bm.shape[1]
    W = (Cm.T[:, :, None] * Bm[:, None, :]).reshape(n, p * m)
    return (r @ W).reshape(r.shape[0], p, m)


def vehicle_output_frf(vehicle_params: Mapping, outputs: Sequence[str]) -> ModalFRF:
    """Vehicle response of ``outputs`` to the road elevations ``z_<c>`` (rates folded in).

    Parameters
    ----------
    vehicle_params : mapping
        A ``vehicle_sim`` section (validated here).
    outputs : sequence of str
        Vehicle model outputs (``body_heave_acc``, ``susp_deflection_fl``, ...).
    """
    from .vehicle import build_vehicle_model, model_corners, validate_vehicle_params
    p = validate_vehicle_params(dict(vehicle_params))
    corners = model_corners(p['model'])
    model = build_vehicle_model(p)
    return ModalFRF(model, ([f'z_{c}' for c in corners], [f'zd_{c}' for c in corners]),
                    outputs)


def vehicle_body_frf(vehicle_params: Mapping) -> ModalFRF:
    """The vehicle's :data:`BODY_CHANNELS` per road elevation (once per vehicle)."""
    return vehicle_output_frf(vehicle_params, BODY_CHANNELS)


def component_force_frf(cp) -> ModalFRF:
    """Mount forces [N] per body channel (:data:`BODY_CHANNELS` order) of the base-excited
    component with the gravity tilt (the one-way time-domain model,
    :class:`suspension_sim.mounts_stage.MountForceStage`).

    Parameters
    ----------
    cp : suspension_sim.component.ComponentParams
    """
    from .component import component_model
    return ModalFRF(component_model(cp, gravity_tilt=True))


def component_response_frf(cp) -> ModalFRF:
    """One modal model of the component for everything the spectral evaluation reads, per
    body channel (:data:`BODY_CHANNELS`): the mount forces ``fx_<m>, fy_<m>, fz_<m>`` [N]
    (:func:`component_force_frf`), the mount deflections ``dx_<m>, dy_<m>, dz_<m>`` [m]
    (``G(p_i) z``, dynamic part, as the mount-deflection monitor) and the CG's velocity
    relative to the body ``rel_vx, rel_vy, rel_vz`` [m/s].
    """
    from .component import component_model, point_matrix
    model = component_model(cp, gravity_tilt=True)
    G = np.vstack([point_matrix(p) for p in cp.mount_offsets])
    Cd = np.hstack([G, np.zeros_like(G)])
    Cv = np.zeros((3, 12))
    Cv[:, 6:9] = np.eye(3)
    C = np.vstack([model.C, Cd, Cv])
    names = model.output_names + tuple(f'd{a}_{m}' for m in cp.mount_names for a in 'xyz') + \
        ('rel_vx', 'rel_vy', 'rel_vz')
    full = StateSpace(model.A, model.B, C, np.zeros((C.shape[0], model.n_inputs)),
                      model.state_names, model.input_names, names)
    return ModalFRF(full)


def component_input_matrix(cp) -> np.ndarray:
    """Input matrix ``B`` (12, 5) of :func:`component_model` ``(cp, gravity_tilt=True)``: the
    only part of the component's model that depends on its placement (the CG's position
    ``cp.cg``); ``A`` depends on the mass, inertia and mounts alone, so one modal
    decomposition serves every placement of a mount set (``V^-1 B`` per placement:
    :attr:`ModalFRF.eigenvector_inverse`).
    """
    from .component import body_input_matrix, transport
    B = np.zeros((12, 5))
    B[6:, :3] = -transport(cp.cg) @ body_input_matrix()
    B[6, 3] = cp.gravity
    B[7, 4] = -cp.gravity
    return B


def one_way_force_frf(body: np.ndarray, component: ModalFRF, f_hz) -> np.ndarray:
    """Mount forces per road elevation, one-way: ``H_force/body(f) @ H_body/road(f)``.

    Parameters
    ----------
    body : ndarray (nf, 5, m) complex
        ``vehicle_body_frf(...)(f_hz)``.
    component : ModalFRF
        :func:`component_force_frf`.
    f_hz : array_like (nf,)

    Returns
    -------
    ndarray (nf, 3N, m) complex, N per m of road elevation.
    """
    Hc = component(f_hz)
    if Hc.shape[2] != body.shape[1] or Hc.shape[0] != body.shape[0]:
        raise ParameterError('body', f'a body response of shape ({Hc.shape[0]}, '
                             f'{Hc.shape[2]}, m)', f'shape {body.shape}')
    return Hc @ body


def coupled_force_frf(vehicle_params: Mapping, cp) -> ModalFRF:
    """Mount forces [N] per road elevation of the coupled vehicle + component model (the
    time-domain :class:`suspension_sim.coupled.CoupledStage`'s model: no gravity terms).
    """
    from .component import mount_force_channels
    from .coupled import coupled_model
    model = coupled_model(vehicle_params, cp)
    corners = ('fl', 'fr', 'rl', 'rr')
    return ModalFRF(model, ([f'z_{c}' for c in corners], [f'zd_{c}' for c in corners]),
                    mount_force_channels(cp.mount_names)[1:])


def body_point_frf(body: np.ndarray, x: float, y: float) -> np.ndarray:
    """Vertical acceleration of the body point ``(x, y)`` [m from the body CG] per road
    elevation: ``heave_acc - x pitch_acc + y roll_acc`` (small angles, ISO 8855).

    Parameters
    ----------
    body : ndarray (nf, 5, m)
        :func:`vehicle_body_frf` response (channels :data:`BODY_CHANNELS`).

    Returns
    -------
    ndarray (nf, m) complex [m/s^2 per m].
    """
    return body[:, 0] - x * body[:, 1] + y * body[:, 2]


def foh_response_factor(f_hz, dt: float) -> np.ndarray:
    """``(sin(pi f dt) / (pi f dt))^2``: the amplitude factor of a first-order hold at the
    sample time ``dt`` [s] (a piecewise-linear interpolation of samples), for comparisons
    of the continuous response with the sampled time-domain chain (docs/spectral.md).
    """
    x = np.pi * _frequencies(f_hz) * float(dt)
    return np.sinc(x / np.pi) ** 2
