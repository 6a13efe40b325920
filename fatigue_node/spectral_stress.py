r"""Stress cross-spectra at the probes and the equivalent uniaxial stress PSD (pure numpy).

Arrays in, arrays out: this module knows nothing of vehicles or roads (``fatigue_node``
imports nothing from ``suspension_sim``); the caller passes the frequency responses.

Chain. The plane stress ``s_p = [sxx, syy, sxy]`` at probe ``p`` follows the mount forces
quasi-statically, ``s_p = H_p F`` (``H`` (P, 3, F) Pa/N, :class:`fatigue_node.stress.StressModel`),
and the forces follow the road inputs ``Z`` linearly, ``F = H_F(j w) Z``. With the inputs'
one-sided cross-spectral matrix ``S_Z = E[Z Z^H] = L L^H`` (``L`` its factor, e.g. the road's
rank-2 factor), the stress-tensor cross-spectra are

.. math::

    S_{s,p}(f) = T_p S_Z T_p^H = K_p K_p^H, \qquad T_p = H_p H_F(j w),\; K_p = T_p L

(3 x 3 Hermitian per probe and frequency, Pa^2/Hz, :func:`stress_csd`).

Equivalent stress PSD (:func:`equivalent_psd`):

* ``signed_von_mises``: the equivalent von Mises stress of Preumont and Piefort (1994),
  ``G_vm(f) = tr(Q S_s(f))`` with ``Q`` the von Mises quadratic form of plane stress,
  ``s_vm^2 = s^T Q s`` (``Q = [[1, -1/2, 0], [-1/2, 1, 0], [0, 0, 3]]``, :data:`VON_MISES_Q`).
  It is the PSD of a Gaussian process whose variance equals the mean square of the von Mises
  stress of the dynamic part, ``E[s^T Q s] = int tr(Q S_s) df``. Relation to the time domain
  (``fatigue_node.stress.equivalent_stress``, ``signed_von_mises``): the signed von Mises
  stress has the same square, ``svm(t)^2 = s(t)^T Q s(t)``, so for a zero-mean stress the two
  have the same mean square; but ``svm`` is a non-linear (sign times root) function of a
  Gaussian vector, not Gaussian, and its spectrum is spread by the sign changes; with a
  static mean ``s0`` far larger than the dynamic part, ``svm(t) ~ svm(s0) + g^T (s - s0)``
  (``g = Q s0 / sqrt(s0^T Q s0)``) is a fixed projection of the tensor, whose PSD ``g^T S_s
  g`` is smaller than ``tr(Q S_s)`` unless the dynamic stress is proportional to ``s0``
  (:func:`linearised_von_mises_psd`). docs/spectral.md discusses where they differ.
* ``component``: one component's auto-spectrum, ``S_s[c, c]``: exact (a linear function).
* ``max_abs_principal``: not a linear or quadratic function of the tensor. Its spectral
  counterpart here is the normal stress on the critical plane of maximum variance (the
  "maximum normal stress" criterion, FLife's ``max_normal``): ``s_n = a(theta)^T s`` with
  ``a = [cos^2, sin^2, 2 sin cos](theta)``, ``theta`` maximising ``int a^T Re(S_s) a df``
  (:func:`max_normal_plane`), PSD ``a^T S_s a`` (:func:`normal_stress_psd_from_factor`),
  mean ``a^T s_0``. It equals the principal stress when the loading is proportional (the
  principal directions do not rotate); when they rotate the time domain's principal stress
  differs (docs/spectral.md).

Static mean. The gravity preload ``F_0`` gives the static tensor ``s_0 = H F_0`` and the static
equivalent stress ``sigma_m = eq(s_0)`` by the time domain's own formula
(:func:`static_equivalent`): the mean used for the mean-stress correction.
"""
from __future__ import annotations

from typing import Optional

import numpy as np

from msg_tools.errors import ParameterError

from .stress import STRESS_COMPONENTS, equivalent_stress

__all__ = ['VON_MISES_Q', 'stress_transfer', 'stress_factor', 'stress_csd',
           'equivalent_psd', 'equivalent_psd_from_factor', 'linearised_von_mises_psd',
           'static_tensor', 'static_equivalent', 'SPECTRAL_EQUIVALENT_METHODS',
           'max_normal_plane', 'normal_stress_psd_from_factor', 'normal_vector',
           'VON_MISES_CHOLESKY', 'stress_factor_from_force_factor',
           'equivalent_psd_from_force_factor', 'force_psd_weights',
           'equivalent_psd_from_force_weights']

#: Von Mises quadratic form of plane stress: ``svm^2 = s^T Q s``, ``s = [sxx, syy, sxy]``.
VON_MISES_Q = np.array([[1.0, -0.5, 0.0], [-0.5, 1.0, 0.0], [0.0, 0.0, 3.0]])
VON_MISES_Q.setflags(write=False)

#: Equivalent stresses with a closed-form PSD (``max_abs_principal``: the critical plane's
#: normal stress, :func:`max_normal_plane`).
SPECTRAL_EQUIVALENT_METHODS = ('signed_von_mises', 'component', 'max_abs_principal')


def _check_H(H) -> np.ndarray:
    H = np.asarray(H, dtype=float)
    if H.ndim != 3 or H.shape[1] != 3:
        raise ParameterError('H', 'an influence matrix of shape (P, 3, F) in Pa/N',
                             f'shape {H.shape}')
    return H


def stress_transfer(H, force_frf) -> np.ndarray:
    """Stress per input ``T = H @ H_F`` (nf, P, 3, m) [Pa per input unit].

    Parameters
    ----------
    H : array_like (P, 3, F)
        Influence matrix [Pa/N].
    force_frf : array_like (nf, F, m) complex
        Forces per input [N per input unit].
    """
    H = _check_H(H)
    HF = np.asarray(force_frf)
    if HF.ndim != 3 or HF.shape[1] != H.shape[2]:
        raise ParameterError('force_frf', f'an array (nf, {H.shape[2]}, m)', f'shape {HF.shape}')
    P, _, F = H.shape
    out = np.matmul(H.reshape(P * 3, F)[None], HF)              # (nf, 3P, m)
    return out.reshape(HF.shape[0], P, 3, HF.shape[2])


def stress_factor(H, force_frf, input_factor) -> np.ndarray:
    """``K = H H_F L`` (nf, P, 3, r) with ``S_s = K K^H``: the cheap form of the spectra.

    Parameters
    ----------
    H : array_like (P, 3, F), or (nf, P, 3, F) complex
        Influence matrix [Pa/N] (quasi-static), or the stress per harmonic force at each
        frequency (a dynamic stress model's ``frequency_response``, e.g.
        :meth:`fatigue_node.modal_stress.ModalStressModel.frequency_response`).
    force_frf : array_like (nf, F, m)
    input_factor : array_like (nf, m, r)
        A factor of the inputs' cross-spectral matrix ``S_Z = L L^H`` [unit^2/Hz].
    """
    HF = np.asarray(force_frf)
    L = np.asarray(input_factor)
    if L.ndim != 3 or L.shape[0] != HF.shape[0] or L.shape[1] != HF.shape[2]:
        raise ParameterError('input_factor', f'an array ({HF.shape[0]}, {HF.shape[2]}, r)',
                             f'shape {L.shape}')
    FL = HF @ L                                                  # (nf, F, r)
    Hd = np.asarray(H)
    if Hd.ndim == 4:
        if Hd.shape[0] != HF.shape[0] or Hd.shape[2] != 3 or Hd.shape[3] != HF.shape[1]:
            raise ParameterError('H', f'a stress response ({HF.shape[0]}, P, 3, '
                                 f'{HF.shape[1]})', f'shape {Hd.shape}')
        return np.einsum('fpcj,fjr->fpcr', Hd, FL)
    H = _check_H(H)
    P, _, F = H.shape
    out = np.matmul(H.reshape(P * 3, F)[None], FL)               # (nf, 3P, r)
    return out.reshape(HF.shape[0], P, 3, L.shape[2])


def stress_csd(K) -> np.ndarray:
    """Stress-tensor cross-spectra ``S_s = K K^H`` (nf, P, 3, 3) [Pa^2/Hz] from
    :func:`stress_factor` (``S_s[..., a, b] = E[s_a s_b^*]``, one-sided).
    """
    K = np.asarray(K)
    return np.einsum('fpar,fpbr->fpab', K, np.conj(K))


def equivalent_psd(S, method: str = 'signed_von_mises',
                   component: Optional[str] = None) -> np.ndarray:
    """Equivalent stress PSD (nf, P) [Pa^2/Hz] from tensor cross-spectra ``S`` (nf, P, 3, 3).

    ``signed_von_mises``: ``tr(Q S)`` (Preumont-Piefort); ``component``: ``S[c, c]``.
    """
    S = np.asarray(S)
    _check_method(method, component)
    if method == 'component':
        c = STRESS_COMPONENTS.index(component)
        return np.real(S[..., c, c])
    return np.real(np.einsum('ab,fpba->fp', VON_MISES_Q, S))


def equivalent_psd_from_factor(K, method: str = 'signed_von_mises',
                               component: Optional[str] = None) -> np.ndarray:
    """:func:`equivalent_psd` of ``K K^H`` without forming the 3 x 3 matrices (nf, P)."""
    K = np.asarray(K)
    _check_method(method, component)
    if method == 'component':
        c = STRESS_COMPONENTS.index(component)
        return np.sum(np.abs(K[:, :, c]) ** 2, axis=-1)
    a, b, c = K[:, :, 0], K[:, :, 1], K[:, :, 2]
    aa = a.real ** 2 + a.imag ** 2
    bb = b.real ** 2 + b.imag ** 2
    cc = c.real ** 2 + c.imag ** 2
    ab = a.real * b.real + a.imag * b.imag                       # Re(a conj(b))
    return np.sum(aa + bb - ab + 3.0 * cc, axis=-1)


def linearised_von_mises_psd(S, s0) -> np.ndarray:
    """PSD (nf, P) of the von Mises stress linearised about the static tensors ``s0`` (P, 3):
    ``g^T S g`` with ``g = Q s0 / sqrt(s0^T Q s0)`` (probes with ``s0 = 0``: NaN).
    """
    S = np.asarray(S)
    s0 = np.asarray(s0, dtype=float)
    q = s0 @ VON_MISES_Q                                         # (P, 3)
    norm = np.sqrt(np.einsum('pa,pa->p', q, s0))
    with np.errstate(divide='ignore', invalid='ignore'):
        g = q / norm[:, None]
    return np.real(np.einsum('pa,fpab,pb->fp', g, S, g))


#: Angles [rad] sampled for the critical plane (0.125 deg apart), then refined parabolically.
_PLANE_ANGLES = np.linspace(0.0, np.pi, 1440, endpoint=False)


def normal_vector(theta) -> np.ndarray:
    """``a(theta) = [cos^2, sin^2, 2 sin cos]`` (..., 3): ``s_n = a^T [sxx, syy, sxy]`` is the
    normal stress on the plane whose normal makes ``theta`` [rad] with x.
    """
    t = np.asarray(theta, dtype=float)
    c, s = np.cos(t), np.sin(t)
    return np.stack([c * c, s * s, 2.0 * s * c], axis=-1)


def max_normal_plane(K, f) -> np.ndarray:
    """Normal vectors ``a`` (P, 3) of the planes of maximum normal-stress variance.

    Parameters
    ----------
    K : array_like (nf, P, 3, r)
        :func:`stress_factor`.
    f : array_like (nf,)
        Frequencies [Hz] (for the variance ``int Re(K K^H) df``).
    """
    K = np.asarray(K)
    f = np.asarray(f, dtype=float)
    S = np.real(np.einsum('fpar,fpbr->fpab', K, np.conj(K)))
    V = np.trapezoid(S, f, axis=0)                                    # (P, 3, 3)
    A = normal_vector(_PLANE_ANGLES)                                  # (n, 3)
    var = np.einsum('na,pab,nb->pn', A, V, A)                         # (P, n)
    i = np.argmax(var, axis=1)
    n = _PLANE_ANGLES.size
    step = _PLANE_ANGLES[1]
    rows = np.arange(var.shape[0])
    y0, y1, y2 = var[rows, (i - 1) % n], var[rows, i], var[rows, (i + 1) % n]
    den = y0 - 2.0 * y1 + y2
    with np.errstate(divide='ignore', invalid='ignore'):
        shift = np.where(den < 0, 0.5 * (y0 - y2) / den, 0.0)
    theta = _PLANE_ANGLES[i] + np.clip(shift, -0.5, 0.5) * step
    return normal_vector(theta)


def normal_stress_psd_from_factor(K, a) -> np.ndarray:
    """PSD (nf, P) [Pa^2/Hz] of the normal stresses ``a_p^T s_p`` (``a`` (P, 3))."""
    K = np.asarray(K)
    a = np.asarray(a, dtype=float)
    y = np.einsum('pa,fpar->fpr', a, K)
    return np.sum(y.real ** 2 + y.imag ** 2, axis=-1)


def static_tensor(H, static_forces) -> np.ndarray:
    """Static plane stress ``s_0 = H F_0`` (P, 3) [Pa] of the preload ``F_0`` (F,) [N]."""
    H = _check_H(H)
    F0 = np.asarray(static_forces, dtype=float).reshape(-1)
    if F0.shape != (H.shape[2],):
        raise ParameterError('static_forces', f'{H.shape[2]} forces in N', f'shape {F0.shape}')
    return np.einsum('pcf,f->pc', H, F0)


def static_equivalent(H, static_forces, method: str = 'signed_von_mises',
                      component: Optional[str] = None) -> np.ndarray:
    """Static mean of the equivalent stress (P,) [Pa]: the time domain's formula
    (:func:`fatigue_node.stress.equivalent_stress`) on ``s_0 = H F_0``.
    """
    return np.atleast_1d(equivalent_stress(static_tensor(H, static_forces), method, component))


#: Upper Cholesky factor of the von Mises form, ``R^T R = Q`` (:data:`VON_MISES_Q`), so
#: ``tr(Q K K^H) = |R K|^2`` (Frobenius).
VON_MISES_CHOLESKY = np.array([[1.0, -0.5, 0.0], [0.0, np.sqrt(0.75), 0.0],
                               [0.0, 0.0, np.sqrt(3.0)]])
VON_MISES_CHOLESKY.setflags(write=False)


def _check_force_factor(FL) -> np.ndarray:
    FL = np.asarray(FL)
    if FL.ndim != 3:
        raise ParameterError('force_factor', 'an array (F, nf, r) of forces per unit input '
                             'factor', f'shape {FL.shape}')
    return FL


def stress_factor_from_force_factor(H, force_factor) -> np.ndarray:
    """``K`` (nf, P, 3, r) of :func:`stress_factor` from the force factors ``H_F L`` directly.

    Parameters
    ----------
    H : array_like (P, 3, F), or (nf, P, 3, F) complex
        Influence matrix [Pa/N], or a dynamic stress model's response (as
        :func:`stress_factor`).
    force_factor : array_like (F, nf, r) complex
        ``H_F L`` with the force axis first [N per unit input factor].
    """
    FL = _check_force_factor(force_factor)
    F, nf, r = FL.shape
    Hd = np.asarray(H)
    if Hd.ndim == 4:
        if Hd.shape[0] != nf or Hd.shape[2] != 3 or Hd.shape[3] != F:
            raise ParameterError('H', f'a stress response ({nf}, P, 3, {F})',
                                 f'shape {Hd.shape}')
        return np.einsum('fpcj,jfr->fpcr', Hd, FL)
    H = _check_H(H)
    if H.shape[2] != F:
        raise ParameterError('force_factor', f'{H.shape[2]} forces (the first axis)',
                             f'shape {FL.shape}')
    P = H.shape[0]
    K = (H.reshape(P * 3, F) @ FL.reshape(F, -1)).reshape(P, 3, nf, r)
    return K.transpose(2, 0, 1, 3)


def equivalent_psd_from_force_factor(H, force_factor, method: str = 'signed_von_mises',
                                     component: Optional[str] = None) -> np.ndarray:
    """:func:`equivalent_psd_from_factor` of the quasi-static ``H`` (P, 3, F) under the force
    factors ``force_factor`` (F, nf, r), in one matrix product (nf, P) [Pa^2/Hz]:
    ``sum |R H_p F L|^2`` with ``R`` :data:`VON_MISES_CHOLESKY` (von Mises), or ``sum |H_pc F
    L|^2`` (one component). Equal to the factor form to rounding (tested).
    """
    _check_method(method, component)
    FL = _check_force_factor(force_factor)
    H = _check_H(H)
    F, nf, r = FL.shape
    if H.shape[2] != F:
        raise ParameterError('force_factor', f'{H.shape[2]} forces (the first axis)',
                             f'shape {FL.shape}')
    if method == 'component':
        Hq = H[:, STRESS_COMPONENTS.index(component)][:, None]          # (P, 1, F)
    else:
        Hq = np.einsum('ab,pbf->paf', VON_MISES_CHOLESKY, H)
    P, q = Hq.shape[:2]
    # real and imaginary parts of the columns of L as rows (F, 2r, nf) (a real product: half
    # the work of a complex one), squared in place, summed over the rows of R, the parts and
    # the columns of L in one reduction over contiguous rows of nf
    FLv = np.ascontiguousarray(np.ascontiguousarray(FL, dtype=complex).view(np.float64).reshape(
        F, nf, 2 * r).transpose(0, 2, 1)).reshape(F, 2 * r * nf)
    K = Hq.reshape(P * q, F) @ FLv
    K *= K
    G = K.reshape(P, q * 2 * r, nf).sum(axis=1)
    return np.ascontiguousarray(G.T)


def force_psd_weights(H, method: str = 'signed_von_mises',
                      component: Optional[str] = None) -> np.ndarray:
    """Weights ``W`` (P, F (F + 1) / 2) of the equivalent stress PSD as a linear function of
    the mount forces' cross-spectra: ``G_p(f) = sum_{j <= k} W_p,jk Re S_F,jk(f)``
    (:func:`equivalent_psd_from_force_weights`), with ``W_p = H_p^T Q H_p`` (von Mises, ``Q``
    :data:`VON_MISES_Q`) or ``h_pc h_pc^T`` (one component ``c``), its off-diagonal terms
    twice (the upper triangle in ``numpy.triu_indices`` order), for a quasi-static ``H`` (P,
    3, F) [Pa/N]. Per stress model: a configuration then costs the forces' cross-spectra.
    """
    _check_method(method, component)
    H = _check_H(H)
    if method == 'component':
        Hc = H[:, STRESS_COMPONENTS.index(component)]                  # (P, F)
        Wq = Hc[:, :, None] * Hc[:, None, :]
    else:
        Wq = np.swapaxes(H, 1, 2) @ (VON_MISES_Q @ H)
    j, k = np.triu_indices(H.shape[2])
    return np.ascontiguousarray(Wq[:, j, k] * np.where(j == k, 1.0, 2.0))


def equivalent_psd_from_force_weights(weights, force_factor) -> np.ndarray:
    """:func:`equivalent_psd_from_force_factor` from :func:`force_psd_weights`, transposed:
    ``G`` (P, nf) [Pa^2/Hz] ``= W Re S_F`` with ``Re S_F,jk = sum_r Re(FL_j,r conj(FL_k,r))``
    (F (F + 1) / 2 rows, real arithmetic on the real and imaginary parts). Equal to the
    factor form to rounding of the force terms (tested): the error is a few ``1e-16`` of
    ``sum_j |H_pj F_j L|^2``, so a probe whose stress is a near-cancellation of large force
    terms has a larger relative error (``1e-16`` over the cancellation ratio squared) than
    the factor form's, on a PSD far below the probes that carry the damage.
    """
    FL = _check_force_factor(force_factor)
    F, nf, r = FL.shape
    W = np.asarray(weights, dtype=float)
    if W.ndim != 2 or W.shape[1] != F * (F + 1) // 2:
        raise ParameterError('weights', f'force_psd_weights of {F} forces '
                             f'(P, {F * (F + 1) // 2})', f'shape {W.shape}')
    # the real and imaginary parts of the r columns as rows (F, 2r, nf), then per force j
    # the products with the forces k >= j summed over the rows: the upper triangle of Re S_F
    A = np.ascontiguousarray(np.ascontiguousarray(FL, dtype=complex).view(np.float64).reshape(
        F, nf, 2 * r).transpose(0, 2, 1))
    S = np.empty((F * (F + 1) // 2, nf))
    o = 0
    for j in range(F):
        np.einsum('cf,kcf->kf', A[j], A[j:], out=S[o:o + F - j])
        o += F - j
    return W @ S


def _check_method(method: str, component: Optional[str]) -> None:
    if method not in ('signed_von_mises', 'component'):
        raise ParameterError('fatigue.equivalent_stress', 'signed_von_mises or component here '
                             '(max_abs_principal: max_normal_plane and '
                             'normal_stress_psd_from_factor)', method)
    if method == 'component' and component not in STRESS_COMPONENTS:
        raise ParameterError('fatigue.stress_component', 'one of ' + ', '.join(
            STRESS_COMPONENTS), component)
