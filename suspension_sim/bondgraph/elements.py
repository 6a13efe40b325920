"""Bond-graph elements and their constitutive laws (pure; no ROS).

Every element has ``ports`` (one per bond end). Each port carries an effort ``e`` and a flow
``f``; a bond's half arrow gives the positive power direction ``e * f`` (Karnopp, Margolis &
Rosenberg, *System Dynamics: Modeling, Simulation and Control of Mechatronic Systems*, 5th ed.,
ch. 4-5; Borutzky, *Bond Graph Methodology*, 2010, ch. 2).

Storage elements store a state: ``C`` the generalized displacement ``q`` (``q' = f``, power
in), ``I`` the generalized momentum ``p`` (``p' = e``). Multiport fields (``IField``) store one
state per port and couple them through a symmetric matrix (a rigid body's inertia tensor).

Constitutive laws are objects (:class:`LinearLaw`, :class:`LinearFieldLaw`) so that a
nonlinear law (bump stop, progressive rubber mount) can be added as another class with the same
``output(x)`` method; the linear state-equation generator asks a law for ``gain`` and rejects
laws that have none with a :class:`~msg_tools.errors.ModelError`.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Tuple

import numpy as np

from msg_tools.errors import ModelError

__all__ = ['LinearLaw', 'LinearFieldLaw', 'Element', 'Se', 'Sf', 'MSe', 'MSf', 'C', 'I', 'R',
           'TF', 'GY', 'Zero', 'One', 'IField']


@dataclass(frozen=True)
class LinearLaw:
    """``output = gain * input`` of a one-port (``C``: e = q / C, ``I``: f = p / I, ``R``: e = R f)

    ``gain`` is the *output per input* coefficient the generator uses (``1/C``, ``1/I``, ``R``).
    """

    gain: float

    def output(self, x):
        return self.gain * x


@dataclass(frozen=True)
class LinearFieldLaw:
    """``y = G x`` of a multiport field (``IField``: flows = M^-1 momenta), ``G`` (n, n)."""

    gain: np.ndarray

    def output(self, x):
        return self.gain @ x


class Element:
    """Base of all elements. ``name`` must be unique in a graph; ``n_ports`` bond ends.

    Attributes
    ----------
    kind : str
        ``'Se'``, ``'Sf'``, ``'C'``, ``'I'``, ``'R'``, ``'TF'``, ``'GY'``, ``'0'``, ``'1'``,
        ``'IField'``.
    unit_e, unit_f : str
        SI units of the effort and flow at the element's ports (for output naming).
    """

    kind = ''
    #: fixed number of ports, or None for junctions (any number)
    fixed_ports: Optional[int] = 1

    def __init__(self, name: str, unit_e: str = '', unit_f: str = ''):
        if not isinstance(name, str) or not name:
            raise ModelError(f'element name must be a non-empty string, got {name!r}')
        self.name = name
        self.unit_e, self.unit_f = unit_e, unit_f

    def __repr__(self) -> str:
        return f'{self.kind}:{self.name}'


class _Source(Element):
    def __init__(self, name: str, input_name: Optional[str] = None, unit: str = '', **kw):
        super().__init__(name, **kw)
        self.input_name = input_name or name
        self.input_unit = unit


class Se(_Source):
    """Effort source: ``e = u`` (the input named ``input_name``, unit ``unit``)."""

    kind = 'Se'


class Sf(_Source):
    """Flow source: ``f = u`` (e.g. the road's vertical velocity under a tyre, m/s)."""

    kind = 'Sf'


class MSe(Se):
    """Modulated effort source (its value is an input signal, like :class:`Se` here)."""

    kind = 'Se'


class MSf(Sf):
    """Modulated flow source (its value is an input signal, like :class:`Sf` here)."""

    kind = 'Sf'


class _Storage(Element):
    def __init__(self, name: str, parameter: float, law=None, state_name: Optional[str] = None,
                 state_unit: str = '', **kw):
        super().__init__(name, **kw)
        parameter = float(parameter)
        if not np.isfinite(parameter) or parameter <= 0:
            raise ModelError(f'{self.kind} element {name!r}: parameter must be positive and '
                             f'finite, got {parameter!r}')
        self.parameter = parameter
        self.law = law if law is not None else LinearLaw(1.0 / parameter)
        self.state_name = state_name or (('q_' if self.kind == 'C' else 'p_') + name)
        self.state_unit = state_unit


class C(_Storage):
    """Compliance ``C`` (spring: ``C = 1/k`` m/N); state ``q`` (m), ``e = q / C``."""

    kind = 'C'


class I(_Storage):  # noqa: E742 - the bond-graph element's standard name (Karnopp et al.)
    """Inertance ``I`` (mass kg or inertia kg m^2); state ``p`` (N s), ``f = p / I``."""

    kind = 'I'


class R(Element):
    """Resistance ``R`` (damper N s/m): ``e = R f``; ``R >= 0``. Either causality."""

    kind = 'R'

    def __init__(self, name: str, resistance: float, law=None, **kw):
        super().__init__(name, **kw)
        resistance = float(resistance)
        if not np.isfinite(resistance) or resistance < 0:
            raise ModelError(f'R element {name!r}: resistance must be >= 0 and finite, '
                             f'got {resistance!r}')
        self.parameter = resistance
        self.law = law if law is not None else LinearLaw(resistance)


class TF(Element):
    """Transformer, ports 0 -> 1: ``f1 = m f0``, ``e0 = m e1`` (power conserving).

    A lever arm: body angular velocity (port 0) to a point's vertical velocity (port 1) with
    ``m`` = arm length in m.
    """

    kind = 'TF'
    fixed_ports = 2

    def __init__(self, name: str, modulus: float, **kw):
        super().__init__(name, **kw)
        modulus = float(modulus)
        if not np.isfinite(modulus):
            raise ModelError(f'TF element {name!r}: modulus must be finite, got {modulus!r}')
        self.modulus = modulus


class GY(Element):
    """Gyrator, ports 0 -> 1: ``e0 = r f1``, ``e1 = r f0``."""

    kind = 'GY'
    fixed_ports = 2

    def __init__(self, name: str, modulus: float, **kw):
        super().__init__(name, **kw)
        modulus = float(modulus)
        if not np.isfinite(modulus):
            raise ModelError(f'GY element {name!r}: modulus must be finite, got {modulus!r}')
        self.modulus = modulus


class Zero(Element):
    """0-junction: common effort; signed flows sum to zero (in = +, out = -)."""

    kind = '0'
    fixed_ports = None


class One(Element):
    """1-junction: common flow; signed efforts sum to zero (in = +, out = -)."""

    kind = '1'
    fixed_ports = None


class IField(Element):
    """Multiport inertia field: momenta ``p`` (n,), flows ``f = M^-1 p`` (a rigid body's
    rotational inertia, ``M`` the (3, 3) inertia tensor in kg m^2, symmetric positive definite).
    """

    kind = 'IField'

    def __init__(self, name: str, matrix, state_names: Tuple[str, ...] = None,
                 state_unit: str = '', **kw):
        super().__init__(name, **kw)
        M = np.asarray(matrix, dtype=float)
        if M.ndim != 2 or M.shape[0] != M.shape[1] or not np.isfinite(M).all():
            raise ModelError(f'IField {name!r}: matrix must be square and finite, '
                             f'got shape {M.shape}')
        if not np.allclose(M, M.T, rtol=1e-12, atol=1e-12 * np.abs(M).max()):
            raise ModelError(f'IField {name!r}: matrix must be symmetric')
        if np.linalg.eigvalsh(M).min() <= 0:
            raise ModelError(f'IField {name!r}: matrix must be positive definite')
        self.matrix = M
        self.fixed_ports = M.shape[0]
        self.law = LinearFieldLaw(np.linalg.inv(M))
        n = M.shape[0]
        self.state_names = tuple(state_names) if state_names else tuple(
            f'p_{name}_{i}' for i in range(n))
        if len(self.state_names) != n:
            raise ModelError(f'IField {name!r}: {n} state names expected')
        self.state_unit = state_unit
