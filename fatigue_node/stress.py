r"""Stress at probe points from mount forces by quasi-static superposition (pure numpy).

The component is stiff compared with the road band (its first natural frequency lies far above
it, checked by :func:`fatigue_node.plate_fe.natural_frequency_warning`), so the stress at each
probe is the superposition of unit-load stress fields (thesis sections 5.3-5.4):

.. math::

    \sigma_{pc}(t) = \sum_j H_{pcj} F_j(t)

with ``p`` the probe, ``c`` the in-plane stress component ``[sxx, syy, sxy]`` (plane stress at a
surface of the thin component) and ``j`` the force channel ``fx_<m>, fy_<m>, fz_<m>`` (N, force
the mount ``m`` applies on the component, component frame x forward, y left, z up).

``H`` comes either from the built-in flat-shell plate FE (:mod:`fatigue_node.plate_fe`) or from
a unit-load influence matrix exported from any FE tool (:mod:`fatigue_node.influence_io`);
:func:`fatigue_node.stress_sources.stress_model_from_params` picks one from the ``fatigue``
parameters (a module of its own: the sources import this one, not the reverse).

Equivalent stress for uniaxial fatigue (see ``docs/stress.md``):

* ``signed_von_mises`` (default): von Mises stress with the sign of the principal stress of
  largest magnitude. For plane stress this is the sign of the trace ``sxx + syy`` (first
  invariant), because with ``s1 >= s2``, ``|s1| >= |s2|`` iff ``s1 + s2 >= 0``; so the two
  common definitions (absolute-maximum principal, e.g. nCode DesignLife; hydrostatic stress,
  e.g. Bishop & Sherratt, *Finite Element Based Fatigue Calculations*, NAFEMS 2000) coincide
  here. A zero trace (pure shear) is given the + sign.
* ``max_abs_principal``: the principal stress of largest magnitude, with its sign.
* ``component``: one named component, ``sxx``, ``syy`` or ``sxy``.
"""
from __future__ import annotations

from typing import Optional, Sequence, Tuple

import numpy as np

from msg_tools.blas import chunked_product
from msg_tools.errors import ParameterError

__all__ = ['StressModel', 'STRESS_COMPONENTS', 'EQUIVALENT_METHODS', 'equivalent_stress',
           'force_channel_names', 'equivalent_from_components', 'chunked_product']

#: Order of the stress-tensor components along axis 1 of ``H`` (plane stress, Pa).
STRESS_COMPONENTS = ('sxx', 'syy', 'sxy')

#: Equivalent-stress methods accepted by :meth:`StressModel.equivalent`.
EQUIVALENT_METHODS = ('signed_von_mises', 'max_abs_principal', 'component')


def force_channel_names(mount_names: Sequence[str]) -> Tuple[str, ...]:
    """``('fx_<m>', 'fy_<m>', 'fz_<m>')`` for each mount name, in mount order."""
    return tuple(f'f{axis}_{m}' for m in mount_names for axis in 'xyz')


def equivalent_stress(tensor, method: str = 'signed_von_mises',
                      component: Optional[str] = None) -> np.ndarray:
    """Equivalent uniaxial stress from plane-stress tensors.

    Parameters
    ----------
    tensor : array_like, shape (..., 3)
        ``[sxx, syy, sxy]`` in Pa.
    method : {'signed_von_mises', 'max_abs_principal', 'component'}
        See the module docstring.
    component : {'sxx', 'syy', 'sxy'}, optional
        Required with ``method='component'``.

    Returns
    -------
    ndarray, shape (...)
        Equivalent stress in Pa.
    """
    s = np.asarray(tensor, dtype=float)
    if s.shape[-1:] != (3,):
        raise ParameterError('tensor', 'an array whose last axis is [sxx, syy, sxy]',
                             f'shape {s.shape}')
    if method not in EQUIVALENT_METHODS:
        raise ParameterError('equivalent_stress', 'one of ' + ', '.join(EQUIVALENT_METHODS),
                             method)
    if method == 'component':
        if component not in STRESS_COMPONENTS:
            raise ParameterError('stress_component', 'one of ' + ', '.join(STRESS_COMPONENTS),
                                 component)
        return s[..., STRESS_COMPONENTS.index(component)].copy()
    if s.ndim == 1:
        return equivalent_from_components(s[None, 0], s[None, 1], s[None, 2], method)[0]
    return equivalent_from_components(s[..., 0], s[..., 1], s[..., 2], method)


def equivalent_from_components(sxx, syy, sxy, method: str) -> np.ndarray:
    """Signed von Mises or absolute-maximum principal stress from the components [Pa].

    The same floating-point operations, in the same order, as the textbook expressions
    ``sign * sqrt(max(sxx^2 - sxx syy + syy^2 + 3 sxy^2, 0))`` and
    ``trace / 2 + sign * hypot((sxx - syy) / 2, sxy)`` with ``sign = +1 if trace >= 0 else -1``,
    done in place; the sign is applied with ``copysign`` on ``trace + 0.0`` (which turns a
    ``-0.0`` trace into ``+0.0``, so a zero trace still gets the + sign).
    """
    trace = sxx + syy
    trace += 0.0
    if method == 'signed_von_mises':
        vm = sxx * sxx
        t = sxx * syy
        vm -= t
        np.multiply(syy, syy, out=t)
        vm += t
        np.multiply(3.0, sxy, out=t)
        t *= sxy
        vm += t
        np.maximum(vm, 0.0, out=vm)
        np.sqrt(vm, out=vm)
        return np.copysign(vm, trace, out=vm)
    radius = np.hypot(0.5 * (sxx - syy), sxy)
    np.copysign(radius, trace, out=radius)
    radius += 0.5 * trace                   # s1 if trace >= 0 else s2
    return radius


class StressModel:
    """Linear map from mount forces to plane-stress tensors at probe points.

    Build with :meth:`from_matrix` or
    :func:`fatigue_node.stress_sources.stress_model_from_params`.

    Attributes
    ----------
    force_channels : tuple of str, length F
        ``fx_<m>, fy_<m>, fz_<m>`` per mount, in mount order (the columns of ``H``).
    probe_names : tuple of str, length P
        e.g. ``'fl_p0_top'``.
    probe_xy : ndarray, shape (P, 2)
        Probe positions in m, component frame relative to the CG (NaN when unknown).
    H : ndarray, shape (P, 3, F)
        Influence coefficients in Pa/N for ``[sxx, syy, sxy]``, stress concentration included.
    kt : ndarray, shape (P,)
        Stress-concentration factor applied to each probe (already in ``H``).
    natural_frequency_hz : float or None
        First elastic natural frequency of the free component, when known (Hz).
    source : str
        Where ``H`` came from (``'plate_fe'``, a file path, ``'matrix'``).
    stateful : bool
        False: quasi-static, no state (a model with dynamics sets it True and keeps
        ``get_state``/``set_state``; :class:`fatigue_node.pipeline.FatigueStage`).
    """

    #: Quasi-static: the stress of a sample depends on that sample's forces only.
    stateful = False

    def __init__(self, H, probe_names, force_channels, kt=1.0, probe_xy=None,
                 natural_frequency_hz: Optional[float] = None, source: str = 'matrix'):
        H = np.array(H, dtype=float)
        if H.ndim != 3 or H.shape[1] != 3:
            raise ParameterError('H', 'an array of shape (P, 3, F) for [sxx, syy, sxy]',
                                 f'shape {H.shape}')
        P, _, F = H.shape
        if P == 0 or F == 0:
            raise ParameterError('H', 'at least one probe and one force channel',
                                 f'shape {H.shape}')
        if not np.all(np.isfinite(H)):
            raise ParameterError('H', 'finite influence coefficients in Pa/N', 'NaN or inf')
        probe_names = tuple(str(p) for p in probe_names)
        force_channels = tuple(str(c) for c in force_channels)
        if len(probe_names) != P or len(set(probe_names)) != P:
            raise ParameterError('probe_names', f'{P} unique names (one per row of H)',
                                 probe_names)
        if len(force_channels) != F or len(set(force_channels)) != F:
            raise ParameterError('force_channels', f'{F} unique names (one per column of H)',
                                 force_channels)
        kt = np.broadcast_to(np.asarray(kt, dtype=float), (P,)).copy() if np.ndim(kt) == 0 \
            else np.asarray(kt, dtype=float)
        if kt.shape != (P,) or not np.all(np.isfinite(kt)) or np.any(kt < 1.0):
            raise ParameterError('stress_concentration',
                                 f'a factor >= 1 (scalar or one per probe, {P})', kt)
        if probe_xy is None:
            probe_xy = np.full((P, 2), np.nan)
        probe_xy = np.array(probe_xy, dtype=float)
        if probe_xy.shape != (P, 2):
            raise ParameterError('probe_xy', f'an array of shape ({P}, 2) in m',
                                 f'shape {probe_xy.shape}')
        self.H = kt[:, None, None] * H
        self.H.setflags(write=False)
        self.kt = kt
        self.kt.setflags(write=False)
        self.probe_xy = probe_xy
        self.probe_xy.setflags(write=False)
        self.probe_names = probe_names
        self.force_channels = force_channels
        self.natural_frequency_hz = (None if natural_frequency_hz is None
                                     else float(natural_frequency_hz))
        self.source = str(source)
        # (F, 3P) for one BLAS call in tensor()
        self._HT = np.ascontiguousarray(self.H.reshape(P * 3, F).T)
        # (3, F, P): one contiguous (F, P) matrix per component, so each component's product
        # is written straight into a contiguous (n, P) block.
        self._H3 = np.ascontiguousarray(self.H.transpose(1, 2, 0))

    @classmethod
    def from_matrix(cls, H, probe_names, force_channels, kt=1.0, probe_xy=None,
                    natural_frequency_hz: Optional[float] = None) -> 'StressModel':
        """Model from an influence matrix.

        Parameters
        ----------
        H : array_like, shape (P, 3, F)
            Unit-load stresses in Pa/N, ``[sxx, syy, sxy]`` per probe and force channel,
            *without* stress concentration.
        probe_names : sequence of str, length P
        force_channels : sequence of str, length F
        kt : float or array_like (P,)
            Stress-concentration factor(s) >= 1 multiplying the probe stresses.
        probe_xy : array_like (P, 2), optional
            Probe positions in m (component frame, relative to the CG).
        """
        return cls(H, probe_names, force_channels, kt=kt, probe_xy=probe_xy,
                   natural_frequency_hz=natural_frequency_hz, source='matrix')

    @property
    def n_probes(self) -> int:
        return len(self.probe_names)

    def _forces(self, forces) -> np.ndarray:
        f = np.asarray(forces, dtype=float)
        if f.ndim == 1 and f.shape[0] == len(self.force_channels):
            f = f[None, :]
        if f.ndim != 2 or f.shape[1] != len(self.force_channels):
            raise ParameterError('forces', f'an array (n, {len(self.force_channels)}) in N for '
                                 + ', '.join(self.force_channels), f'shape {f.shape}')
        if not np.all(np.isfinite(f)):
            raise ParameterError('forces', 'finite forces in N', 'NaN or inf')
        return f

    def tensor(self, forces) -> np.ndarray:
        """Stress tensors ``(n, P, 3)`` in Pa from forces ``(n, F)`` in N (column order =
        :attr:`force_channels`).
        """
        f = self._forces(forces)
        return chunked_product(f, self._HT).reshape(f.shape[0], self.n_probes, 3)

    def equivalent(self, forces, method: str = 'signed_von_mises',
                   component: Optional[str] = None) -> np.ndarray:
        """Equivalent stress ``(n, P)`` in Pa; see :func:`equivalent_stress`."""
        if method not in EQUIVALENT_METHODS:
            raise ParameterError('equivalent_stress', 'one of ' + ', '.join(EQUIVALENT_METHODS),
                                 method)
        if method == 'component' and component not in STRESS_COMPONENTS:
            raise ParameterError('stress_component', 'one of ' + ', '.join(STRESS_COMPONENTS),
                                 component)
        return self.equivalent_checked(self._forces(forces), method, component)

    def equivalent_checked(self, f: np.ndarray, method: str,
                           component: Optional[str]) -> np.ndarray:
        """:meth:`equivalent` for forces the caller has already checked (finite float
        ``f (n, F)``: no re-check): one matrix product per stress
        component into a contiguous (n, P) block, then the element-wise expression on those
        blocks (single loops, no per-row strides).
        """
        if method == 'component':
            return chunked_product(f, self._H3[STRESS_COMPONENTS.index(component)])
        comp = np.empty((3, f.shape[0], self.n_probes))
        for k in range(3):
            chunked_product(f, self._H3[k], out=comp[k])
        return equivalent_from_components(comp[0], comp[1], comp[2], method)

    def select_probes(self, keep) -> 'StressModel':
        """A model with only the probes where ``keep`` (bool mask or names) is true."""
        if all(isinstance(k, str) for k in keep) and len(keep) and not isinstance(
                keep, np.ndarray):
            missing = [k for k in keep if k not in self.probe_names]
            if missing:
                raise ParameterError('probes', 'names among ' + ', '.join(self.probe_names),
                                     missing)
            idx = [self.probe_names.index(k) for k in keep]
        else:
            mask = np.asarray(keep, dtype=bool)
            if mask.shape != (self.n_probes,):
                raise ParameterError('probes', f'a mask of {self.n_probes} booleans',
                                     f'shape {mask.shape}')
            idx = list(np.flatnonzero(mask))
        if not idx:
            raise ParameterError('probes', 'at least one probe selected', 'none')
        out = StressModel(self.H[idx] / self.kt[idx, None, None],
                          [self.probe_names[i] for i in idx], self.force_channels,
                          kt=self.kt[idx], probe_xy=self.probe_xy[idx],
                          natural_frequency_hz=self.natural_frequency_hz, source=self.source)
        return out

    def for_channels(self, channels: Sequence[str]) -> 'StressModel':
        """A model whose columns follow ``channels`` (every channel of this model must appear;
        extra channels get zero influence).
        """
        channels = tuple(channels)
        missing = [c for c in self.force_channels if c not in channels]
        if missing:
            raise ParameterError('force_channels', 'channels including ' +
                                 ', '.join(self.force_channels), f'missing {missing}')
        H = np.zeros((self.n_probes, 3, len(channels)))
        for j, c in enumerate(self.force_channels):
            H[:, :, channels.index(c)] = self.H[:, :, j] / self.kt[:, None]
        return StressModel(H, self.probe_names, channels, kt=self.kt, probe_xy=self.probe_xy,
                           natural_frequency_hz=self.natural_frequency_hz, source=self.source)

    def __repr__(self) -> str:
        return (f'StressModel({self.n_probes} probes, {len(self.force_channels)} force '
                f'channels, source={self.source!r})')
