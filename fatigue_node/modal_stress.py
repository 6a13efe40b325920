r"""Transient (modal) stress of the flexible component: mode acceleration method (pure numpy).

The quasi-static model (:mod:`fatigue_node.stress`) takes ``sigma = H F``: the component's
elastic modes follow the mount forces without dynamic amplification. When the first elastic
mode is not far above the loading band, the modes' dynamics matter. This model keeps the
lowest elastic modes of the free component as extra states, driven by the mount forces, and
adds their dynamic response to the quasi-static stress (``docs/stress.md``, "Modal stress"):

.. math::

    \ddot q_i + 2 \zeta \omega_i \dot q_i + \omega_i^2 q_i = p_i(t) = \Gamma_i^T F(t)

    \sigma(t) = H F(t) + \sum_{i \le K} S_i \left(q_i(t) - p_i(t) / \omega_i^2\right)

with the mass-normalised elastic modes ``phi_i`` of the free component, ``Gamma_i`` (F,) the
unit-load vectors of the force channels times ``phi_i`` (the mode's displacement at the mounts,
m per unit modal coordinate), ``S_i`` (P, 3) the stresses of ``phi_i`` and ``H`` the
quasi-static (inertia relief) influence matrix, which equals
``sum over all elastic modes of S_i Gamma_i^T / omega_i^2``. So the kept modes respond
dynamically and the truncated ones quasi-statically (mode acceleration method: the static
correction carries every mode above the cut-off exactly in the static limit), and far below
the first mode ``sigma -> H F``.

Discretisation: the forces are taken piecewise linear between samples (first-order hold),
for which the modal oscillator has an exact discrete form; each mode's ``r_i = q_i - p_i /
omega_i^2`` is a second-order recursion (a direct-form II transposed filter,
``scipy.signal.lfilter`` with its state carried between blocks), so any split of a stream into
blocks gives the same stresses, and the state is two numbers per mode. The stream starts in
quasi-static equilibrium with its first sample (the force held constant before it: a static
preload gives no start-up transient).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Sequence, Tuple

import numpy as np
import scipy.linalg

from msg_tools.errors import ParameterError, StateError

from .stress import STRESS_COMPONENTS, StressModel, equivalent_from_components, chunked_product

__all__ = ['ModalBasis', 'ModalStressModel', 'foh_modal_filter']

_STATE_KIND = 'fatigue_node.modal_stress.ModalStressModel'
_STATE_VERSION = 1
#: Relative tolerance on the sample period of a block against the model's.
_DT_TOLERANCE = 1e-9


@dataclass(frozen=True)
class ModalBasis:
    """Mass-normalised elastic modes of the free component, as the stress model needs them.

    Attributes
    ----------
    frequencies_hz : ndarray (K,)
        Natural frequencies, Hz (> 0).
    mount_shapes : ndarray (F, K)
        ``Gamma``: the generalised force of mode i per N on channel j, i.e. the mode's
        displacement along the channel's direction at the mount (averaged over the loaded
        area), in m per unit modal coordinate (modal coordinate in m sqrt(kg)).
    stress_shapes : ndarray (P, 3, K)
        ``S``: ``[sxx, syy, sxy]`` of each mode at each probe, Pa per unit modal coordinate,
        without stress concentration.
    probe_names : tuple of str (P,)
    force_channels : tuple of str (F,)
    source : str
    """

    frequencies_hz: np.ndarray
    mount_shapes: np.ndarray
    stress_shapes: np.ndarray
    probe_names: Tuple[str, ...]
    force_channels: Tuple[str, ...]
    source: str = 'matrix'

    @property
    def n_modes(self) -> int:
        return len(self.frequencies_hz)

    def truncated(self, max_modes: int, cutoff_hz: float) -> 'ModalBasis':
        """The lowest ``max_modes`` modes at or below ``cutoff_hz`` (Hz)."""
        keep = np.flatnonzero(np.asarray(self.frequencies_hz) <= cutoff_hz)[:int(max_modes)]
        return ModalBasis(self.frequencies_hz[keep], self.mount_shapes[:, keep],
                          self.stress_shapes[:, :, keep], self.probe_names, self.force_channels,
                          self.source)

    def for_model(self, probe_names: Sequence[str], force_channels: Sequence[str],
                  where: str = 'modes') -> 'ModalBasis':
        """The basis reordered to these probes and channels (every one must be present;
        extra ones are dropped), else ParameterError naming ``where``.
        """
        missing_p = [p for p in probe_names if p not in self.probe_names]
        if missing_p:
            raise ParameterError(where, 'a stress shape for every probe of the influence '
                                 'matrix', f'missing probes {missing_p}')
        missing_c = [c for c in force_channels if c not in self.force_channels]
        if missing_c:
            raise ParameterError(where, 'a mount shape for every force channel',
                                 f'missing channels {missing_c}')
        ip = [self.probe_names.index(p) for p in probe_names]
        ic = [self.force_channels.index(c) for c in force_channels]
        return ModalBasis(self.frequencies_hz, self.mount_shapes[ic], self.stress_shapes[ip],
                          tuple(probe_names), tuple(force_channels), self.source)


def foh_modal_filter(frequency_hz: float, damping_ratio: float, dt: float
                     ) -> Tuple[np.ndarray, np.ndarray]:
    """Exact discrete-time recursion of one mode for a piecewise-linear modal force.

    The oscillator ``q'' + 2 zeta w q' + w^2 q = p(t)`` with ``p`` linear between samples
    (first-order hold) has the exact discrete form ``x[k+1] = Phi x[k] + (G0 - G1) p[k] +
    G1 p[k+1]`` (``x = (q, q')``, ``Phi = e^{A dt}``, ``G0 = int_0^dt e^{A(dt - s)} b ds``,
    ``G1 = int_0^dt e^{A(dt - s)} b s / dt ds``, from one matrix exponential of the augmented
    system); its transfer function from ``p`` to ``r = q - p / w^2`` is returned.

    Parameters
    ----------
    frequency_hz : float
        Natural frequency f = w / (2 pi), Hz.
    damping_ratio : float
        zeta (fraction of critical), > 0.
    dt : float
        Sample period, s.

    Returns
    -------
    b, a : ndarray (3,)
        ``scipy.signal.lfilter`` coefficients (``a[0] = 1``) of ``r`` per unit ``p``
        (``p`` in N per unit modal coordinate, ``r`` in modal coordinate units).
    """
    w = 2 * math.pi * frequency_hz
    A = np.array([[0.0, 1.0], [-w * w, -2 * damping_ratio * w]])
    Z = np.zeros((4, 4))
    Z[:2, :2] = A * dt
    Z[1, 2] = dt                   # b = (0, 1)
    Z[2, 3] = 1.0                  # p' = (p[k+1] - p[k]) / dt
    E = scipy.linalg.expm(Z)
    Phi, G0, G1 = E[:2, :2], E[:2, 2], E[:2, 3]
    g0 = G0 - G1
    # q / p = c adj(zI - Phi) (G1 z + g0) / det(zI - Phi),  c = (1, 0)
    num = np.array([G1[0],
                    g0[0] - Phi[1, 1] * G1[0] + Phi[0, 1] * G1[1],
                    -Phi[1, 1] * g0[0] + Phi[0, 1] * g0[1]])
    a = np.array([1.0, -(Phi[0, 0] + Phi[1, 1]), Phi[0, 0] * Phi[1, 1] - Phi[0, 1] * Phi[1, 0]])
    return num - a / (w * w), a


class ModalStressModel(StressModel):
    """Mount forces -> plane stresses with the component's lowest elastic modes as states.

    A :class:`~fatigue_node.stress.StressModel` (``H`` is the quasi-static influence matrix)
    whose :meth:`equivalent_checked`, :meth:`equivalent` and :meth:`tensor` advance an explicit
    state: feed the blocks of one stream in order. See the module docstring for the equations.

    Parameters
    ----------
    H : array_like (P, 3, F)
        Quasi-static (inertia relief) influence matrix, Pa/N, without stress concentration.
    probe_names, force_channels : sequences of str
    basis : ModalBasis
        Elastic modes; reordered to ``probe_names`` / ``force_channels`` by name.
    damping_ratio : float
        Modal damping ratio zeta of every mode, 0 < zeta <= 1 (``fatigue.modal_damping_ratio``;
        its default and reason: the schema and docs/stress.md).
    dt : float
        Sample period of the force stream, s (``fatigue.dt``).
    kt, probe_xy, natural_frequency_hz, source
        As :class:`~fatigue_node.stress.StressModel` (``kt`` scales the modal stresses too).

    Attributes
    ----------
    stateful : bool
        True: the stress of a block depends on the blocks before it.
    stress_dynamics : str
        ``'modal'``.
    frequencies_hz : ndarray (K,)
        The modes kept dynamically.
    """

    stateful = True
    stress_dynamics = 'modal'

    def __init__(self, H, probe_names, force_channels, basis: ModalBasis, *,
                 damping_ratio: float, dt: float, kt=1.0, probe_xy=None,
                 natural_frequency_hz: Optional[float] = None, source: str = 'matrix'):
        # scipy.signal (lfilter) imported with the model, not at the module's import (~1 s of
        # every command's start-up) nor inside the first block's callback
        import scipy.signal  # noqa: F401
        super().__init__(H, probe_names, force_channels, kt=kt, probe_xy=probe_xy,
                         natural_frequency_hz=natural_frequency_hz, source=source)
        if not (np.isfinite(damping_ratio) and 0 < damping_ratio <= 1):
            raise ParameterError('fatigue.modal_damping_ratio', 'a ratio in (0, 1]',
                                 damping_ratio)
        if not (np.isfinite(dt) and dt > 0):
            raise ParameterError('fatigue.dt', 'a positive sample period in s', dt)
        basis = basis.for_model(self.probe_names, self.force_channels)
        f = np.asarray(basis.frequencies_hz, dtype=float)
        if f.ndim != 1 or not np.all(np.isfinite(f)) or np.any(f <= 0):
            raise ParameterError('modes.frequencies_hz', 'positive finite frequencies in Hz', f)
        self.basis = basis
        self.damping_ratio = float(damping_ratio)
        self.dt = float(dt)
        self.frequencies_hz = f.copy()
        self.frequencies_hz.setflags(write=False)
        K = len(f)
        P = self.n_probes
        S = self.kt[:, None, None] * np.asarray(basis.stress_shapes, dtype=float)
        # (F, K) modal forces; stacked (3, F + K, P): [F, r] @ [H_c; S_c] per component c
        self._gamma = np.ascontiguousarray(basis.mount_shapes, dtype=float)
        self._HS3 = np.ascontiguousarray(np.concatenate(
            [self._H3, S.transpose(1, 2, 0).reshape(3, K, P)], axis=1))
        self._filters = [foh_modal_filter(fi, self.damping_ratio, self.dt) for fi in f]
        self._zi = None          # (K, 2) filter states; None before the first sample

    # -- construction helpers ---------------------------------------------------------------
    def fresh(self) -> 'ModalStressModel':
        """A new model at rest (no sample seen) sharing this one's data."""
        new = object.__new__(type(self))
        new.__dict__.update(self.__dict__)
        new._zi = None
        return new

    def reset(self) -> None:
        """Back to "no sample seen": the next block starts in quasi-static equilibrium."""
        self._zi = None

    def select_probes(self, keep) -> 'ModalStressModel':
        qs = StressModel.select_probes(self, keep)
        return ModalStressModel(qs.H / qs.kt[:, None, None], qs.probe_names, self.force_channels,
                                self.basis, damping_ratio=self.damping_ratio, dt=self.dt,
                                kt=qs.kt,
                                probe_xy=qs.probe_xy,
                                natural_frequency_hz=self.natural_frequency_hz,
                                source=self.source)

    def for_channels(self, channels: Sequence[str]) -> 'ModalStressModel':
        qs = StressModel.for_channels(self, channels)
        channels = tuple(channels)
        gamma = np.zeros((len(channels), self.basis.n_modes))
        for j, c in enumerate(self.force_channels):
            gamma[channels.index(c)] = self.basis.mount_shapes[j]
        basis = ModalBasis(self.basis.frequencies_hz, gamma, self.basis.stress_shapes,
                           self.basis.probe_names, channels, self.basis.source)
        return ModalStressModel(qs.H / qs.kt[:, None, None], self.probe_names, channels, basis,
                                damping_ratio=self.damping_ratio, dt=self.dt, kt=self.kt,
                                probe_xy=self.probe_xy,
                                natural_frequency_hz=self.natural_frequency_hz,
                                source=self.source)

    # -- streaming --------------------------------------------------------------------------
    @property
    def dt_s(self) -> float:
        """Sample period of the force stream, s (the interface's name for :attr:`dt`)."""
        return self.dt

    @property
    def n_modes(self) -> int:
        return len(self.frequencies_hz)

    def check_dt(self, dt: float) -> None:
        """Check that ``dt`` (s) is the model's sample period (relative 1e-9), else
        ParameterError.
        """
        if not abs(float(dt) - self.dt) <= _DT_TOLERANCE * self.dt:
            raise ParameterError('fatigue.dt', f'the modal stress model\'s sample period '
                                 f'{self.dt!r} s', dt)

    def _modal_response(self, f: np.ndarray) -> np.ndarray:
        """``r = q - p / omega^2`` (n, K) for the forces ``f`` (n, F); advances the state."""
        n, K = f.shape[0], self.n_modes
        r = np.empty((n, K))
        if K == 0 or n == 0:
            return r
        import scipy.signal     # loaded by __init__: a lookup here
        p = chunked_product(f, self._gamma)                   # (n, K) modal forces
        zi = self._zi
        if zi is None:           # quasi-static equilibrium with the first sample
            zi = np.array([scipy.signal.lfilter_zi(b, a) * p[0, i]
                           for i, (b, a) in enumerate(self._filters)])
        new = np.empty_like(zi)
        for i, (b, a) in enumerate(self._filters):
            r[:, i], new[i] = scipy.signal.lfilter(b, a, p[:, i], zi=zi[i])
        self._zi = new
        return r

    def _components(self, f: np.ndarray) -> np.ndarray:
        """Stress components (3, n, P) Pa; advances the state."""
        fr = np.concatenate([f, self._modal_response(f)], axis=1)
        comp = np.empty((3, f.shape[0], self.n_probes))
        for k in range(3):
            chunked_product(fr, self._HS3[k], out=comp[k])
        return comp

    def tensor(self, forces) -> np.ndarray:
        """Stress tensors ``(n, P, 3)`` Pa of the next block of forces ``(n, F)`` N (advances
        the state).
        """
        return self._components(self._forces(forces)).transpose(1, 2, 0).copy()

    def equivalent_checked(self, f: np.ndarray, method: str, component: Optional[str],
                           dt: Optional[float] = None) -> np.ndarray:
        """Equivalent stress ``(n, P)`` Pa of the next block ``f (n, F)`` (finite, checked by
        the caller); advances the state. ``dt`` (s), when given, must be the model's.
        """
        if dt is not None:
            self.check_dt(dt)
        comp = self._components(f)
        if method == 'component':
            return comp[STRESS_COMPONENTS.index(component)]
        return equivalent_from_components(comp[0], comp[1], comp[2], method)

    def frequency_response(self, frequencies_hz) -> np.ndarray:
        """Continuous-time stress per unit harmonic force, for spectral methods.

        ``H(f) = H + sum_i S_i Gamma_i^T (1 / (omega_i^2 - omega^2 + 2 i zeta omega_i omega)
        - 1 / omega_i^2)``: the steady state of the model's equations (the time stepping
        adds only the first-order hold of the samples).

        Parameters
        ----------
        frequencies_hz : array_like (nf,)
            Hz.

        Returns
        -------
        ndarray (nf, P, 3, F) complex
            Pa per N, stress concentration included (as :attr:`H`).
        """
        f = np.atleast_1d(np.asarray(frequencies_hz, dtype=float))
        if f.ndim != 1 or not np.all(np.isfinite(f)) or np.any(f < 0):
            raise ParameterError('frequencies_hz', 'finite frequencies >= 0 in Hz', f)
        w = 2 * np.pi * f[:, None]
        wi = 2 * np.pi * self.frequencies_hz[None, :]
        h = 1.0 / (wi ** 2 - w ** 2 + 2j * self.damping_ratio * wi * w) - 1.0 / wi ** 2
        S = self.kt[:, None, None] * np.asarray(self.basis.stress_shapes)      # (P, 3, K)
        return self.H[None] + np.einsum('pck,fk,jk->fpcj', S, h, self._gamma)

    # -- state ------------------------------------------------------------------------------
    def get_state(self) -> dict:
        """Plain (JSON- and pickle-safe) state: the two filter states per mode."""
        return {'kind': _STATE_KIND, 'version': _STATE_VERSION, 'dt': self.dt,
                'damping_ratio': self.damping_ratio,
                'frequencies_hz': [float(v) for v in self.frequencies_hz],
                'force_channels': list(self.force_channels),
                'filter_state': None if self._zi is None else self._zi.tolist()}

    def set_state(self, state: dict) -> None:
        """Restore :meth:`get_state` of a model with the same modes, damping, dt, channels."""
        if not isinstance(state, dict) or state.get('kind') != _STATE_KIND:
            raise StateError('ModalStressModel.set_state: not a modal stress model state')
        if state.get('version') != _STATE_VERSION:
            raise StateError(f'ModalStressModel.set_state: version {state.get("version")!r}, '
                             f'expected {_STATE_VERSION}')
        same = (state['dt'] == self.dt and state['damping_ratio'] == self.damping_ratio
                and tuple(state['force_channels']) == self.force_channels
                and len(state['frequencies_hz']) == self.n_modes
                and np.allclose(state['frequencies_hz'], self.frequencies_hz, rtol=1e-9,
                                atol=0.0))
        if not same:
            raise StateError('ModalStressModel.set_state: the state is for other modes, '
                             'damping, dt or force channels')
        zi = state['filter_state']
        if zi is None:
            self._zi = None
            return
        zi = np.array(zi, dtype=float)
        if zi.shape != (self.n_modes, 2) or not np.all(np.isfinite(zi)):
            raise StateError(f'ModalStressModel.set_state: filter_state of shape {zi.shape}, '
                             f'expected ({self.n_modes}, 2) finite')
        self._zi = zi

    # -- validity ---------------------------------------------------------------------------
    def dynamics_check(self, band_upper_hz: Optional[float], factor: float = 3.0) -> dict:
        """The quasi-static check of a modal model.

        The kept modes respond dynamically; the truncated ones are carried by the static
        correction, exact only when they lie far above the loading: a warning when the
        highest kept mode is below ``factor`` x the band's upper frequency and modes were
        truncated (the modal model itself does not warn about the first mode).
        """
        top = float(self.frequencies_hz[-1]) if self.n_modes else None
        note = (f'modal stress model: {self.n_modes} elastic mode(s) up to '
                f'{top:.1f} Hz dynamic (damping ratio {self.damping_ratio:g}), the rest '
                'quasi-static (static correction)' if self.n_modes else
                'modal stress model with no mode below the cut-off: quasi-static stresses')
        warning = None
        f_ref = top if top is not None else self.natural_frequency_hz
        if band_upper_hz is not None and f_ref is not None and f_ref < factor * band_upper_hz:
            which = ('the highest mode kept dynamically' if top is not None else
                     'no mode kept dynamically, and the first mode')
            warning = (f'modal stress model: {which} '
                       f'({f_ref:.1f} Hz) is below {factor:g} x the upper frequency '
                       f'{band_upper_hz:.1f} Hz of the loading band: the modes above it are '
                       'taken quasi-statically; raise fatigue.modal_cutoff_hz or '
                       'fatigue.modal_max_modes (docs/stress.md)')
        return {'stress_dynamics': 'modal', 'warning': warning, 'note': note,
                'highest_dynamic_mode_hz': top,
                'modes': [float(v) for v in self.frequencies_hz]}

    def __repr__(self) -> str:
        return (f'ModalStressModel({self.n_probes} probes, {len(self.force_channels)} force '
                f'channels, {self.n_modes} modes, zeta={self.damping_ratio:g}, '
                f'dt={self.dt:g} s, source={self.source!r})')
