"""The bond graph as data: elements, bonds with power direction, named outputs.

A :class:`BondGraph` is built once (topology and parameter values are data), then
:func:`~suspension_sim.bondgraph.causality.assign_causality` (SCAP) and
:func:`~suspension_sim.bondgraph.equations.state_space` turn it into ``x' = A x + B u``,
``y = C x + D u``.

Example: mass-spring-damper driven by a force, ``m x'' + c x' + k x = F``::

    g = BondGraph('msd')
    F, j = g.add(Se('F', unit='N')), g.add(One('v'))
    g.add(I('m', 2.0)); g.add(C('k', 1 / 50.0)); g.add(R('c', 3.0))
    g.bond('F', 'v'); g.bond('v', 'm'); g.bond('v', 'k'); g.bond('v', 'c')
    g.output('velocity', 'm', 'f', unit='m/s')
    model = g.state_space()
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, List, Optional, Sequence, Tuple

from msg_tools.errors import ModelError

from .elements import Element

__all__ = ['Bond', 'Output', 'BondGraph']


@dataclass
class Bond:
    """A bond from ``tail`` (port ``tail_port``) to ``head`` (port ``head_port``).

    Positive power flows tail -> head. ``effort_to_head`` is the causality after SCAP: True
    when the head element receives the effort (causal stroke at the head), None before.
    """

    index: int
    tail: str
    tail_port: int
    head: str
    head_port: int
    effort_to_head: Optional[bool] = None

    def __str__(self) -> str:
        return f'bond {self.index} ({self.tail} -> {self.head})'


@dataclass(frozen=True)
class Output:
    """A named output ``y = sum(coef * variable)``.

    ``terms`` is a tuple of ``(kind, ref, coef)``: kind ``'e'``/``'f'`` with ref = bond index,
    ``'x'`` with ref = state name, ``'u'`` with ref = input name.
    """

    name: str
    unit: str
    terms: Tuple[Tuple[str, object, float], ...]


class BondGraph:
    """A bond graph: named elements joined by directed bonds.

    Parameters
    ----------
    name : str
        For messages.
    """

    def __init__(self, name: str = 'bond graph'):
        self.name = name
        self.elements: Dict[str, Element] = {}
        self.bonds: List[Bond] = []
        # element name -> list of bond indices, by port
        self._ports: Dict[str, Dict[int, int]] = {}
        self.outputs: List[Output] = []
        self.extra_inputs: List[Tuple[str, str]] = []

    # -- construction -------------------------------------------------------------------------
    def add(self, element: Element) -> Element:
        """Add ``element``; its name must be new. Returns the element."""
        if element.name in self.elements:
            raise ModelError(f'{self.name}: duplicate element name {element.name!r}')
        self.elements[element.name] = element
        self._ports[element.name] = {}
        return element

    def element(self, name: str) -> Element:
        try:
            return self.elements[name]
        except KeyError:
            raise ModelError(f'{self.name}: no element named {name!r}') from None

    def _next_port(self, name: str, as_head: bool) -> int:
        el = self.element(name)
        used = self._ports[name]
        if el.kind in ('TF', 'GY'):
            port = 0 if as_head else 1
            if port in used:
                raise ModelError(f'{self.name}: {el!r} already has its '
                                 f'{"input" if as_head else "output"} bond (port {port})')
            return port
        port = len(used)
        if el.fixed_ports is not None and port >= el.fixed_ports:
            raise ModelError(f'{self.name}: {el!r} has only {el.fixed_ports} port(s)')
        return port

    def bond(self, tail: str, head: str) -> int:
        """Join ``tail`` -> ``head`` (positive power from tail to head); returns the bond index.

        Transformers and gyrators: their port 0 is the bond pointing into them, port 1 the bond
        leaving them. Storage, resistor and field elements must be at the head (power in), and
        sources at the tail (power out), the usual sign convention.
        """
        te, he = self.element(tail), self.element(head)
        if te.kind in ('C', 'I', 'R', 'IField'):
            raise ModelError(f'{self.name}: {te!r} must be at the head of its bond (power in)')
        if he.kind in ('Se', 'Sf'):
            raise ModelError(f'{self.name}: source {he!r} must be at the tail of its bond')
        tp = self._next_port(tail, as_head=False)
        hp = self._next_port(head, as_head=True)
        b = Bond(len(self.bonds), tail, tp, head, hp)
        self.bonds.append(b)
        self._ports[tail][tp] = b.index
        self._ports[head][hp] = b.index
        return b.index

    def bond_of(self, name: str, port: int = 0) -> Bond:
        """The bond at ``port`` of element ``name``."""
        try:
            return self.bonds[self._ports[name][port]]
        except KeyError:
            raise ModelError(f'{self.name}: {self.element(name)!r} has no bond at port {port}') \
                from None

    def ports(self, name: str) -> Dict[int, int]:
        """``{port: bond index}`` of element ``name``."""
        return dict(self._ports[name])

    def add_input(self, name: str, unit: str = '') -> None:
        """An input that enters only outputs (through ``D``), e.g. a road elevation."""
        self.extra_inputs.append((name, unit))

    def output(self, name: str, element: str, variable: str, unit: str = '',
               port: int = 0, coef: float = 1.0) -> None:
        """Output the effort (``'e'``), flow (``'f'``) or state (``'x'``) of an element's port."""
        self.output_terms(name, [(variable, element, port, coef)], unit)

    def output_terms(self, name: str, terms: Sequence[Tuple], unit: str = '') -> None:
        """Output a linear combination. Each term is one of ``('e'|'f', element, port, coef)``,
        ``('x', state_name, coef)`` or ``('u', input_name, coef)``.
        """
        if any(o.name == name for o in self.outputs):
            raise ModelError(f'{self.name}: duplicate output name {name!r}')
        out = []
        for term in terms:
            kind = term[0]
            if kind in ('e', 'f'):
                _, el, port, coef = term
                out.append((kind, self.bond_of(el, port).index, float(coef)))
            elif kind in ('x', 'u'):
                _, ref, coef = term
                out.append((kind, ref, float(coef)))
            else:
                raise ModelError(f'{self.name}: output {name!r}: unknown term kind {kind!r}')
        self.outputs.append(Output(name, unit, tuple(out)))

    # -- analysis -----------------------------------------------------------------------------
    def check_complete(self) -> None:
        """Every element has all its ports bonded (junctions at least one)."""
        for name, el in self.elements.items():
            used = self._ports[name]
            need = el.fixed_ports if el.fixed_ports is not None else 1
            if len(used) < need:
                raise ModelError(f'{self.name}: {el!r} has {len(used)} bond(s), needs {need}')

    def assign_causality(self):
        """Run SCAP; see :func:`~suspension_sim.bondgraph.causality.assign_causality`."""
        from .causality import assign_causality
        return assign_causality(self)

    def state_space(self, input_order: Optional[Sequence[str]] = None):
        """The linear state equations (:func:`.equations.state_space`)."""
        from .equations import state_space
        return state_space(self, input_order)
