"""Sequential causality assignment procedure (SCAP) for a :class:`BondGraph`.

Karnopp, Margolis & Rosenberg, *System Dynamics*, 5th ed., sec. 5.2 (Rosenberg's SCAP):

1. give every source its required causality and propagate it through junctions, transformers
   and gyrators;
2. give each storage element (C, I, fields) its preferred *integral* causality, propagate;
3. if bonds remain, give a resistor an arbitrary causality (this marks an algebraic loop),
   propagate; then junction-to-junction bonds;
4. a storage element forced into *derivative* causality makes its state dependent: rejected
   with a :class:`~msg_tools.errors.ModelError` naming the elements (this engine generates
   explicit ODEs only); a conflict at a source or junction is rejected naming the junction.

Causality is stored on each bond as ``effort_to_head`` (the causal stroke at the head end).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Dict, List, Optional

from msg_tools.errors import ModelError

__all__ = ['CausalityReport', 'assign_causality']


@dataclass
class CausalityReport:
    """Result of SCAP: which resistors closed an algebraic loop (arbitrary causality)."""

    algebraic_loop_resistors: List[str] = field(default_factory=list)
    arbitrary_bonds: List[int] = field(default_factory=list)


class _Conflict(Exception):
    def __init__(self, element: str, why: str):
        super().__init__(why)
        self.element, self.why = element, why


class _Assigner:
    """Causality propagation on a working copy ``eff`` (bond index -> effort_to_head)."""

    def __init__(self, graph):
        self.g = graph
        self.eff: Dict[int, Optional[bool]] = {b.index: None for b in graph.bonds}

    def effort_in(self, eff, name: str, port: int) -> Optional[bool]:
        b = self.g.bond_of(name, port)
        v = eff[b.index]
        if v is None:
            return None
        return v if b.head == name else not v

    def _set(self, eff, name: str, port: int, effort_in: bool, queue: list) -> None:
        b = self.g.bond_of(name, port)
        want = effort_in if b.head == name else not effort_in
        if eff[b.index] is None:
            eff[b.index] = want
            queue.append(b.tail if b.head == name else b.head)
            queue.append(name)
        elif eff[b.index] != want:
            raise _Conflict(name, f'{self.g.element(name)!r} cannot take the causality that '
                                  f'{b} already has')

    def _apply_rule(self, eff, name: str, queue: list) -> None:
        el = self.g.element(name)
        ports = sorted(self.g.ports(name))
        state = {p: self.effort_in(eff, name, p) for p in ports}
        if el.kind in ('0', '1'):
            # 0: exactly one port imposes the effort (effort_in True); 1: exactly one imposes
            # the flow (effort_in False).
            strong = el.kind == '0'
            n_strong = [p for p in ports if state[p] is strong]
            if len(n_strong) > 1:
                what = 'effort' if strong else 'flow'
                others = ', '.join(repr(self.g.element(
                    self._other(name, p))) for p in n_strong)
                raise _Conflict(name, f'{el.kind}-junction {name!r}: more than one bond imposes '
                                      f'its {what} (from {others})')
            free = [p for p in ports if state[p] is None]
            if len(n_strong) == 1:
                for p in free:
                    self._set(eff, name, p, not strong, queue)
            elif len(free) == 1:
                self._set(eff, name, free[0], strong, queue)
            elif not free:
                raise _Conflict(name, f'{el.kind}-junction {name!r}: no bond imposes its '
                                      f'{"effort" if strong else "flow"}')
        elif el.kind in ('TF', 'GY'):
            same = el.kind == 'GY'
            a, b = state.get(0), state.get(1)
            if a is not None and b is None:
                self._set(eff, name, 1, a if same else not a, queue)
            elif b is not None and a is None:
                self._set(eff, name, 0, b if same else not b, queue)
            elif a is not None and b is not None and (a == b) != same:
                raise _Conflict(name, f'{el.kind} {name!r}: inconsistent causality on its ports')
        elif el.kind == 'Se':
            self._set(eff, name, 0, False, queue)
        elif el.kind == 'Sf':
            self._set(eff, name, 0, True, queue)

    def _other(self, name: str, port: int) -> str:
        b = self.g.bond_of(name, port)
        return b.tail if b.head == name else b.head

    def propagate(self, eff, start: List[str]) -> None:
        queue = list(start)
        while queue:
            name = queue.pop()
            self._apply_rule(eff, name, queue)

    def try_assign(self, name: str, port: int, effort_in: bool) -> bool:
        """Assign and propagate on a copy; commit and return True unless it conflicts."""
        trial = dict(self.eff)
        queue: list = []
        try:
            self._set(trial, name, port, effort_in, queue)
            self.propagate(trial, queue)
        except _Conflict:
            return False
        self.eff = trial
        return True


def _preferred(el) -> Optional[bool]:
    """Integral causality: C receives flow (effort out), I and I-fields receive effort."""
    return {'C': False, 'I': True, 'IField': True}.get(el.kind)


def assign_causality(graph) -> CausalityReport:
    """Assign causality to every bond of ``graph`` (in place); return a report.

    Raises
    ------
    ModelError
        On a conflict between sources/junctions (naming the junction), on storage elements in
        derivative causality (naming them), or on bonds left without causality.
    """
    graph.check_complete()
    asg = _Assigner(graph)
    report = CausalityReport()
    # 1. sources
    for name, el in graph.elements.items():
        if el.kind in ('Se', 'Sf'):
            queue: list = []
            try:
                asg._set(asg.eff, name, 0, el.kind == 'Sf', queue)
                asg.propagate(asg.eff, queue)
            except _Conflict as exc:
                raise ModelError(f'{graph.name}: causality conflict while propagating from '
                                 f'source {el!r}: {exc.why}') from None
    # 2. storage, integral causality preferred
    derivative: List[str] = []
    for name, el in graph.elements.items():
        pref = _preferred(el)
        if pref is None:
            continue
        for port in sorted(graph.ports(name)):
            cur = asg.effort_in(asg.eff, name, port)
            if cur is None:
                if not asg.try_assign(name, port, pref):
                    if not asg.try_assign(name, port, not pref):
                        raise ModelError(f'{graph.name}: no causality possible at {el!r}')
                    derivative.append(f'{el!r}' + (f' port {port}' if el.kind == 'IField'
                                                   else ''))
            elif cur != pref:
                derivative.append(f'{el!r}' + (f' port {port}' if el.kind == 'IField' else ''))
    if derivative:
        raise ModelError(f'{graph.name}: derivative causality at {", ".join(derivative)}: these '
                         f'storage elements are not independent (e.g. two inertias rigidly '
                         f'joined, or a compliance between two flow sources); merge them or add '
                         f'a compliance/inertia between them')
    # 3. resistors left free: algebraic loops
    for name, el in graph.elements.items():
        if el.kind == 'R' and asg.effort_in(asg.eff, name, 0) is None:
            if not (asg.try_assign(name, 0, False) or asg.try_assign(name, 0, True)):
                raise ModelError(f'{graph.name}: no causality possible at {el!r}')
            report.algebraic_loop_resistors.append(name)
    # 4. junction-to-junction bonds left free (zero-order causal paths)
    for b in graph.bonds:
        if asg.eff[b.index] is None:
            if not (asg.try_assign(b.head, b.head_port, True)
                    or asg.try_assign(b.head, b.head_port, False)):
                raise ModelError(f'{graph.name}: no causality possible on {b}')
            report.arbitrary_bonds.append(b.index)
    for b in graph.bonds:
        b.effort_to_head = asg.eff[b.index]
    return report
