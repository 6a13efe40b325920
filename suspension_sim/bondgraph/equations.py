"""Linear state equations from a causal bond graph.

States are the energy variables of the storage elements in integral causality: momenta ``p``
on ``I`` (and I-field ports), displacements ``q`` on ``C``; inputs are the source values.

Method. Every bond has two unknowns (its effort ``e`` and flow ``f``) and every element port
contributes one linear relation (constitutive law with the states and inputs as knowns,
junction equalities and signed sums, transformer/gyrator relations), so the ``2 B`` relations
determine the ``2 B`` bond variables::

    M w = N_x x + N_u u,      w = (e_1, f_1, ..., e_B, f_B)

With all storage elements in integral causality (checked by SCAP before) ``M`` is
non-singular: the relations are what the causal strokes order sequentially (Karnopp et al.,
*System Dynamics*, 5th ed., sec. 5.3), solved here in one LU step, which also resolves the
algebraic loops SCAP reports (resistor fields closed by arbitrary causality). Then
``q' = f`` at each C, ``p' = e`` at each I, and every output is a row of ``M^-1 [N_x N_u]``.
"""
from __future__ import annotations

from typing import Optional, Sequence

import numpy as np

from msg_tools.errors import ModelError

from ..lti import StateSpace

__all__ = ['state_space']


def _gain(el):
    gain = getattr(el.law, 'gain', None)
    if gain is None:
        raise ModelError(f'{el!r} has a nonlinear law ({type(el.law).__name__}); linear state '
                         f'equations need a linear law')
    return gain


def effort_index(b: int) -> int:
    """Column of bond ``b``'s effort among the bond variables (e0, f0, e1, f1, ...)."""
    return 2 * b


def flow_index(b: int) -> int:
    """Column of bond ``b``'s flow among the bond variables (e0, f0, e1, f1, ...)."""
    return 2 * b + 1


def junction_rows(M: np.ndarray, row: int, graph, name: str, kind: str, ports) -> int:
    """Write the relations of a ``0`` or ``1`` junction into ``M`` from ``row``; return the
    next row.

    A 0-junction has one effort on all its bonds and its flows sum to zero (signed by the
    half-arrows); a 1-junction the same with effort and flow exchanged. ``ports`` maps the
    junction's port numbers to bond indices. Shared by the linear generator and
    :func:`suspension_sim.bondgraph.nonlinear.nonlinear_model`.
    """
    common, summed = (effort_index, flow_index) if kind == '0' else (flow_index, effort_index)
    idx = [ports[p] for p in sorted(ports)]
    for b in idx[1:]:
        M[row, common(idx[0])], M[row, common(b)] = 1.0, -1.0
        row += 1
    for b in idx:
        M[row, summed(b)] = 1.0 if graph.bonds[b].head == name else -1.0
    return row + 1


def state_space(graph, input_order: Optional[Sequence[str]] = None) -> StateSpace:
    """Assign causality (SCAP) and generate ``x' = A x + B u``, ``y = C x + D u``.

    Parameters
    ----------
    graph : BondGraph
    input_order : sequence of str, optional
        Input names in the wanted order (default: sources in insertion order, then the
        graph's extra inputs).

    Returns
    -------
    StateSpace
        With state, input and output names and units.

    Raises
    ------
    ModelError
        Causality conflicts, derivative causality, or singular relations (an algebraic loop
        that cannot be resolved, e.g. a junction cycle without resistance).
    """
    report = graph.assign_causality()
    nb = len(graph.bonds)
    # --- states and inputs, in insertion order --------------------------------------------
    states, state_units, state_src = [], [], []     # state_src: (kind 'e'|'f', bond)
    inputs, input_units = [], []
    state_index = {}
    for name, el in graph.elements.items():
        if el.kind in ('C', 'I'):
            state_index[(name, 0)] = len(states)
            states.append(el.state_name)
            state_units.append(el.state_unit)
            state_src.append(('f' if el.kind == 'C' else 'e', graph.bond_of(name, 0).index))
        elif el.kind == 'IField':
            for port in range(el.fixed_ports):
                state_index[(name, port)] = len(states)
                states.append(el.state_names[port])
                state_units.append(el.state_unit)
                state_src.append(('e', graph.bond_of(name, port).index))
        elif el.kind in ('Se', 'Sf'):
            if el.input_name in inputs:
                raise ModelError(f'{graph.name}: duplicate input name {el.input_name!r}')
            inputs.append(el.input_name)
            input_units.append(el.input_unit)
    for name, unit in graph.extra_inputs:
        if name in inputs:
            raise ModelError(f'{graph.name}: duplicate input name {name!r}')
        inputs.append(name)
        input_units.append(unit)
    if len(set(states)) != len(states):
        raise ModelError(f'{graph.name}: duplicate state names')
    n, m = len(states), len(inputs)
    in_index = {name: i for i, name in enumerate(inputs)}

    E, F = effort_index, flow_index

    M = np.zeros((2 * nb, 2 * nb))
    Nx = np.zeros((2 * nb, n))
    Nu = np.zeros((2 * nb, m))
    row = 0
    for name, el in graph.elements.items():
        ports = graph.ports(name)
        if el.kind == 'Se':
            b = ports[0]
            M[row, E(b)] = 1.0
            Nu[row, in_index[el.input_name]] = 1.0
            row += 1
        elif el.kind == 'Sf':
            b = ports[0]
            M[row, F(b)] = 1.0
            Nu[row, in_index[el.input_name]] = 1.0
            row += 1
        elif el.kind == 'C':          # e = q / C
            b = ports[0]
            M[row, E(b)] = 1.0
            Nx[row, state_index[(name, 0)]] = _gain(el)
            row += 1
        elif el.kind == 'I':          # f = p / I
            b = ports[0]
            M[row, F(b)] = 1.0
            Nx[row, state_index[(name, 0)]] = _gain(el)
            row += 1
        elif el.kind == 'IField':     # f_i = sum_j (M^-1)_ij p_j
            G = _gain(el)
            for i in range(el.fixed_ports):
                M[row, F(ports[i])] = 1.0
                for j in range(el.fixed_ports):
                    Nx[row, state_index[(name, j)]] = G[i, j]
                row += 1
        elif el.kind == 'R':          # e = R f
            b = ports[0]
            M[row, E(b)] = 1.0
            M[row, F(b)] = -_gain(el)
            row += 1
        elif el.kind == 'TF':         # e0 = m e1, f1 = m f0
            b0, b1 = ports[0], ports[1]
            M[row, E(b0)], M[row, E(b1)] = 1.0, -el.modulus
            M[row + 1, F(b1)], M[row + 1, F(b0)] = 1.0, -el.modulus
            row += 2
        elif el.kind == 'GY':         # e0 = r f1, e1 = r f0
            b0, b1 = ports[0], ports[1]
            M[row, E(b0)], M[row, F(b1)] = 1.0, -el.modulus
            M[row + 1, E(b1)], M[row + 1, F(b0)] = 1.0, -el.modulus
            row += 2
        elif el.kind in ('0', '1'):
            row = junction_rows(M, row, graph, name, el.kind, ports)
        else:  # pragma: no cover - every element kind is handled above
            raise ModelError(f'{graph.name}: unsupported element {el!r}')
    if row != 2 * nb:  # pragma: no cover - each bond end gives one relation
        raise ModelError(f'{graph.name}: {row} relations for {2 * nb} bond variables')
    try:
        lu = np.linalg.solve(M, np.hstack([Nx, Nu]))
        cond = np.linalg.cond(M)
    except np.linalg.LinAlgError:
        cond = np.inf
    if not np.isfinite(cond) or cond > 1e13:
        loop = ', '.join(report.algebraic_loop_resistors) or 'junction/transformer cycles'
        raise ModelError(f'{graph.name}: unresolved algebraic loop: the bond relations are '
                         f'singular (involving {loop})')
    W = lu                      # (2 nb, n + m): bond variables as functions of x and u
    A = np.zeros((n, n))
    B = np.zeros((n, m))
    for i, (kind, b) in enumerate(state_src):
        r = W[E(b)] if kind == 'e' else W[F(b)]
        A[i], B[i] = r[:n], r[n:]
    out_names, out_units, Crows, Drows = [], [], [], []
    for o in graph.outputs:
        c, d = np.zeros(n), np.zeros(m)
        for kind, ref, coef in o.terms:
            if kind in ('e', 'f'):
                r = W[E(ref)] if kind == 'e' else W[F(ref)]
                c += coef * r[:n]
                d += coef * r[n:]
            elif kind == 'x':
                if ref not in states:
                    raise ModelError(f'{graph.name}: output {o.name!r}: no state {ref!r}')
                c[states.index(ref)] += coef
            else:
                if ref not in in_index:
                    raise ModelError(f'{graph.name}: output {o.name!r}: no input {ref!r}')
                d[in_index[ref]] += coef
        out_names.append(o.name)
        out_units.append(o.unit)
        Crows.append(c)
        Drows.append(d)
    Cm = np.array(Crows).reshape(-1, n)
    Dm = np.array(Drows).reshape(-1, m)
    if input_order is not None:
        order = list(input_order)
        if sorted(order) != sorted(inputs):
            raise ModelError(f'{graph.name}: input_order {order} does not match inputs {inputs}')
        perm = [in_index[name] for name in order]
        B, Dm = B[:, perm], Dm[:, perm]
        input_units = [input_units[i] for i in perm]
        inputs = order
    return StateSpace(A, B, Cm, Dm, tuple(states), tuple(inputs), tuple(out_names),
                      tuple(state_units), tuple(input_units), tuple(out_units))
