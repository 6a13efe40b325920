"""Streaming rainflow cycle counting with ASTM E1049-85 semantics (pure numpy).

The counter reproduces, cycle for cycle, ``rainflow.extract_cycles`` (the ``rainflow`` package,
ASTM E1049-85 (2011) section 5.4.4, three-point method with the starting point kept in the
residue) on the concatenation of every block it has been fed, for any split of the stream into
blocks (single samples, plateaus and repeated values across block edges included).

Algorithm
---------
1. Reversals (turning points). The first sample is a reversal. A later value ``x`` (the last
   distinct value seen, plateaus collapse onto it) is a reversal when the slope before it,
   ``d_last``, and the slope after it, ``d_next``, satisfy ``d_last * d_next < 0``; its index is
   the sample just before the one that confirmed it (the last sample of a plateau). At the end
   of the stream the last sample is appended as the final point (only for streams of >= 3
   samples, as the reference does). Step 1 is vectorised per block with numpy; its state is
   ``(x, d_last)``.
2. Three-point stack. With ``X`` the most recent range and ``Y`` the one before: if ``X < Y``
   read on; else if ``Y`` contains the starting point count it as a half cycle and drop the
   starting point; else count ``Y`` as a full cycle and drop its two points. The stack (the
   *residue*) is the rest of the state; it holds a strictly decreasing sequence of ranges, so it
   stays short (tens of points for random loading).
3. End of stream: either ASTM half cycles for every residue range (``'half'``) or, for a block
   of loading that repeats (life in repetitions, thesis eq. 5.3), the cycles the residue closes
   when the history is repeated (``'repeat'``): the full cycles of ``residue + residue``.

Cycles are ``(n, 5)`` float arrays with the columns :data:`CYCLE_COLUMNS`: range [unit of the
signal], mean, count (1.0 full, 0.5 half), start and end sample index (0-based, whole stream).

References
----------
ASTM E1049-85 (2011), Standard Practices for Cycle Counting in Fatigue Analysis, 5.4.4.
Downing, S. D. and Socie, D. F. (1982), Simple rainflow counting algorithms, Int. J. Fatigue 4.
"""
from __future__ import annotations

from itertools import chain
from typing import List, Optional, Sequence

import numpy as np

from msg_tools.errors import BlockError, ParameterError, StateError

__all__ = ['StreamingRainflow', 'extract_cycles', 'repeat_cycles', 'CYCLE_COLUMNS',
           'RESIDUE_RULES', 'empty_cycles']

#: Columns of a cycle array.
CYCLE_COLUMNS = ('range', 'mean', 'count', 'i_start', 'i_end')

#: End-of-stream rules for the residue.
RESIDUE_RULES = ('half', 'repeat')

_STATE_KIND = 'fatigue_node.rainflow.StreamingRainflow'
_STATE_VERSION = 1


def empty_cycles() -> np.ndarray:
    """An empty ``(0, 5)`` cycle array."""
    return np.zeros((0, 5))


def _stack_push(pi: List[int], pv: List[float], ks, vs, out: list,
                head: Optional[list] = None) -> None:
    """Push reversal points ``(ks[j], vs[j])`` through the ASTM three-point stack.

    ``pi``/``pv`` are the residue's indices/values (modified in place); cycles are appended to
    ``out`` as ``(range, mean, count, i_start, i_end)`` tuples; starting points dropped by the
    half-cycle rule are appended to ``head`` as ``(index, value)``. Kept in plain Python lists:
    the stack is short and each point costs a few list operations.
    """
    append = out.append
    n = len(pv)
    for k, v in zip(ks, vs):
        pi.append(k)
        pv.append(v)
        n += 1
        while n >= 3:
            x2 = pv[-2]
            X = v - x2
            if X < 0.0:
                X = -X
            x1 = pv[-3]
            Y = x2 - x1
            if Y < 0.0:
                Y = -Y
            if X < Y:
                break
            if n == 3:
                # Y contains the starting point: half cycle, drop the starting point.
                append((Y, 0.5 * (x1 + x2), 0.5, pi[0], pi[1]))
                if head is not None:
                    head.append((pi[0], pv[0]))
                del pi[0]
                del pv[0]
                n = 2
            else:
                append((Y, 0.5 * (x1 + x2), 1.0, pi[-3], pi[-2]))
                del pi[-3:-1]
                del pv[-3:-1]
                n -= 2


def _remove_local_cycles(si: np.ndarray, sv: np.ndarray, min_fraction: float = 0.1,
                         min_points: int = 256):
    """Vectorised pre-pass: emit the full cycles the stack would close "locally".

    In a reversal sequence processed from scratch by the three-point stack (the residue plus
    new reversals is such a sequence: the residue's ranges decrease strictly, so it re-stacks
    without emitting anything), a pair ``(r[j], r[j+1])`` whose range ``Y = R_j`` satisfies
    ``R_{j-1} > R_j <= R_{j+1}`` (floats, as the stack compares them) and whose follower
    ``r[j+2]`` is at least as extreme as ``r[j]`` (exact comparison) is always closed as a full
    cycle when ``r[j+2]`` arrives, and the stack then behaves as if the pair had never been
    there. Such pairs never overlap, so one pass removes all of them at once; passes repeat while
    they remove at least ``min_fraction`` of the points and at least ``min_points`` remain
    (below that the plain stack is faster). The cycle multiset and the final residue are
    unchanged; only the emission order differs.

    Returns
    -------
    si, sv : ndarray
        The reduced sequence (indices, values).
    cycles : ndarray, shape (c, 5) or None
    """
    found = []
    while sv.size >= max(4, min_points):
        R = np.abs(np.diff(sv))
        Z, Y, X = R[:-2], R[1:-1], R[2:]
        a, b, c = sv[1:-2], sv[2:-1], sv[3:]
        extreme = np.where(a > b, c >= a, c <= a)
        # Y > 0: a zero range (two equal reversals in a row, only after an underflowed slope
        # product) has no direction for the extreme test; the stack handles it.
        hit = np.flatnonzero((Z > Y) & (Y <= X) & (Y > 0.0) & extreme) + 1   # pair (j, j+1)
        if hit.size == 0:
            break
        x1, x2 = sv[hit], sv[hit + 1]
        found.append(np.column_stack([np.abs(x1 - x2), 0.5 * (x1 + x2),
                                      np.ones(hit.size), si[hit], si[hit + 1]]))
        keep = np.ones(sv.size, dtype=bool)
        keep[hit] = False
        keep[hit + 1] = False
        sv, si = sv[keep], si[keep]
        if hit.size * 2 < min_fraction * sv.size:
            break
    return si, sv, (np.vstack(found) if found else None)


def _remove_local_cycles_grouped(si: np.ndarray, sv: np.ndarray, grp: np.ndarray,
                                 min_fraction: float = 0.05):
    """:func:`_remove_local_cycles` on several reversal sequences at once.

    ``grp`` (sorted, each of ``0 .. G-1`` present) tells which sequence each point belongs to;
    a pair is removed only when its four points ``r[j-1] .. r[j+2]`` lie in the same sequence,
    so every sequence is reduced exactly as it would be alone. Passes repeat while they remove
    at least ``min_fraction`` of the points left.

    Returns
    -------
    alive : ndarray of int
        Positions (into the input arrays) of the points left, increasing.
    cycles : ndarray, shape (c, 5)
        The full cycles removed.
    cycle_grp : ndarray of int, shape (c,)
        Their sequence.
    """
    T = sv.size
    if T == 0:
        return np.zeros(0, dtype=np.int64), None, None
    G = int(grp[-1]) + 1
    # The sequences are laid out one after the other with one NaN between neighbours: any
    # window of four points that contains a NaN has a NaN range, and every comparison with it
    # is false, so no pair is ever removed across two sequences (no group test per pass).
    # ``pos`` maps the working points back to the input (-1 for the separators).
    e = np.arange(T) + grp
    v = np.full(T + G - 1, np.nan)
    v[e] = sv
    pos = np.full(T + G - 1, -1, dtype=np.int64)
    pos[e] = np.arange(T)
    first, second = [], []
    n_real = T
    while n_real >= 4:
        R = np.abs(v[1:] - v[:-1])
        Z, Y, X = R[:-2], R[1:-1], R[2:]
        a, b, c = v[1:-2], v[2:-1], v[3:]
        hit = (Z > Y) & (Y <= X) & (Y > 0.0) & np.where(a > b, c >= a, c <= a)
        hit = np.flatnonzero(hit) + 1              # j of pair (j, j+1)
        if hit.size == 0:
            break
        first.append(pos[hit])
        second.append(pos[hit + 1])
        keep = np.ones(v.size, dtype=bool)
        keep[hit] = False
        keep[hit + 1] = False
        v, pos = v[keep], pos[keep]
        n_real -= 2 * hit.size
        if hit.size * 2 < min_fraction * n_real:
            break
    alive = pos[pos >= 0] if G > 1 else pos
    if not first:
        return alive, None, None
    h1 = first[0] if len(first) == 1 else np.concatenate(first)
    h2 = second[0] if len(second) == 1 else np.concatenate(second)
    x1, x2 = sv[h1], sv[h2]
    cyc = np.empty((h1.size, 5))
    cyc[:, 0] = np.abs(x1 - x2)
    cyc[:, 1] = 0.5 * (x1 + x2)
    cyc[:, 2] = 1.0
    cyc[:, 3] = si[h1]
    cyc[:, 4] = si[h2]
    return alive, cyc, grp[h1]


def _workspace(work: Optional[dict], m: int, P: int):
    """Scratch arrays of :func:`_reversals_2d` for ``(m, P)`` blocks, kept in ``work`` (a dict
    owned by the caller) between calls of the same shape: fresh arrays of this size would be
    page-faulted in on every block.
    """
    ws = None if work is None else work.get('reversals')
    if ws is None or ws[0].shape != (m + 1, P):
        ws = (np.empty((m + 1, P)), np.empty((m, P)), np.empty((m, P)),
              np.empty((P, m), dtype=bool))
        if work is not None:
            work['reversals'] = ws
    return ws


def _reversals_2d(x: np.ndarray, k0: int, x_last: np.ndarray, d_last: np.ndarray,
                  work: Optional[dict] = None):
    """Step 1 (reversals) for ``P`` signals at once.

    Parameters
    ----------
    x : ndarray, shape (m, P)
        Next samples (the stream has already seen ``k0 >= 2`` samples).
    x_last, d_last : ndarray, shape (P,)
        Pending point (last distinct value) and the slope before it, per signal.
    work : dict, optional
        Keeps the scratch arrays between calls (:func:`_workspace`).

    Returns
    -------
    row, idx, val : ndarray, shape (r,)
        Signal, sample index and value of each new confirmed reversal (sorted by signal, then
        index).
    x_new, d_new : ndarray, shape (P,)
        The updated pending point and slope.
    """
    m, P = x.shape
    L = m + 1
    # Common case first, in the samples' own (m, P) layout (no transpose): no plateau, i.e.
    # no zero difference (a - b == 0 exactly when a == b for finite floats).
    cm, d, prod, turn = _workspace(work, m, P)
    cm[0] = x_last
    cm[1:] = x
    np.subtract(cm[1:], cm[:-1], out=d)
    if d.all():
        np.multiply(d_last, d[0], out=prod[0])
        np.multiply(d[:-1], d[1:], out=prod[1:])
        # (P, m) layout: the flat positions come sorted by signal, then index.
        np.less(prod.T, 0.0, out=turn)
        row, col = np.divmod(np.flatnonzero(turn), m)
        return row, col + (k0 - 1), cm[col, row], cm[-1].copy(), d[-1].copy()
    c = np.empty((P, L))
    c[:, 0] = x_last
    c[:, 1:] = x.T
    flat = c.reshape(-1)
    same = flat[1:] == flat[:-1]
    same[L - 1::L] = False                     # the first point of each row is kept
    if not same.any():
        # No plateau: every sample is a distinct value.
        d = c[:, 1:] - c[:, :-1]
        dp = np.empty_like(d)
        dp[:, 0] = d_last
        dp[:, 1:] = d[:, :-1]
        row, col = np.nonzero(dp * d < 0.0)
        return row, col + (k0 - 1), c[row, col], c[:, -1].copy(), d[:, -1].copy()
    keep = np.empty(P * L, dtype=bool)
    keep[0] = True
    np.logical_not(same, out=keep[1:])
    pos = np.flatnonzero(keep)
    prow = pos // L
    pcol = pos - prow * L
    cv = flat[pos]
    if pos.size == P:                          # nothing but plateaus: no new slope
        e = np.zeros(0, dtype=np.int64)
        return e, e, np.zeros(0), c[:, -1].copy(), np.array(d_last, dtype=float)
    d = cv[1:] - cv[:-1]
    valid = prow[1:] == prow[:-1]              # d[q] joins two points of the same row
    first = np.empty(valid.size, dtype=bool)   # point q is the first of its row
    first[0] = True
    first[1:] = ~valid[:-1]
    dp = np.empty_like(d)
    dp[0] = 0.0
    dp[1:] = d[:-1]
    dp = np.where(first, d_last[prow[:-1]], dp)
    q = np.flatnonzero(valid & (dp * d < 0.0))
    d_new = np.array(d_last, dtype=float)
    qv = np.flatnonzero(valid)
    if qv.size:
        rv = prow[qv]
        last = qv[np.append(rv[1:] != rv[:-1], True)]
        d_new[prow[last]] = d[last]
    return prow[q], pcol[q + 1] + (k0 - 2), cv[q], c[:, -1].copy(), d_new


def _cached_residues(cache: Optional[dict], counters: Sequence['StreamingRainflow']):
    """``(values, indices, lengths)`` of the counters' residues, flat in counter order, from
    ``cache`` if it still describes them (each counter holds the very lists it was built
    from: they are replaced, never edited, outside :func:`_process_many`), else None.
    """
    if not cache or len(cache['pv']) != len(counters):
        return None
    for rf, pv, pi in zip(counters, cache['pv'], cache['pi']):
        if rf._pv is not pv or rf._pi is not pi:
            return None
    return cache['v'], cache['i'], cache['lens']


def _process_many(counters: Sequence['StreamingRainflow'], x: np.ndarray,
                  cache: Optional[dict] = None, work: Optional[dict] = None):
    """Feed the columns of ``x`` (shape (m, P), finite) to ``P`` counters that have all seen the
    same number of samples; return the closed cycles ``(c, 5)`` and their counter ``(c,)``.

    ``cache`` (a dict owned by the caller, for the same counters on every call) keeps a flat
    copy of the residues between calls, so they need not be gathered from the lists again;
    ``work`` (another such dict) keeps scratch arrays (:func:`_workspace`).

    The reversals of every signal are found at once (:func:`_reversals_2d`), the local cycles of
    every residue + new reversals sequence are removed at once
    (:func:`_remove_local_cycles_grouped`), and the three-point stack (plain Python) only sees
    the few points left. The residue's prefix that the pre-pass left untouched is already a
    valid stack (its ranges decrease strictly, it re-stacks without emitting anything), so it
    stays in place and only the points after it are pushed.
    """
    P = len(counters)
    m = x.shape[0]
    if m == 0:
        return empty_cycles(), np.zeros(0, dtype=np.int64)
    k0 = counters[0].n
    for rf in counters:
        rf.n = k0 + m
    start = 0
    if k0 < 2:
        if cache is not None:
            cache.clear()                   # the residue lists are edited in place here
        # The first sample is a reversal; the second sets the first slope (maybe 0).
        for p, rf in enumerate(counters):
            j = 0
            if k0 == 0:
                rf._pi.append(0)
                rf._pv.append(float(x[0, p]))
                rf._x = float(x[0, p])
                j = 1
            if k0 + j == 1 and j < m:
                v = float(x[j, p])
                rf._d_last = v - rf._x
                rf._x = v
        start = min(2 - k0, m)
        k0 += start
        if start >= m:
            return empty_cycles(), np.zeros(0, dtype=np.int64)
    x_last = np.array([rf._x for rf in counters])
    d_last = np.array([rf._d_last for rf in counters])
    row, idx, val, x_new, d_new = _reversals_2d(x[start:], k0, x_last, d_last, work)
    for rf, a, b in zip(counters, x_new.tolist(), d_new.tolist()):
        rf._x = a
        rf._d_last = b
    if row.size == 0:
        return empty_cycles(), np.zeros(0, dtype=np.int64)
    # Sequences (residue + new reversals) of the counters that have new reversals.
    nl_all = np.bincount(row, minlength=P)
    act = np.flatnonzero(nl_all)
    G = act.size
    nl = nl_all[act]
    rl = np.array([len(counters[r]._pv) for r in act.tolist()], dtype=np.int64)
    tot = rl + nl
    off = np.zeros(G + 1, dtype=np.int64)
    np.cumsum(tot, out=off[1:])
    T = int(off[-1])
    grp = np.repeat(np.arange(G), tot)
    rank = np.arange(T) - off[grp]
    is_new = rank >= rl[grp]
    seq_v = np.empty(T)
    seq_i = np.empty(T, dtype=np.int64)
    n_res = int(rl.sum())
    if n_res:
        old = ~is_new
        flat = _cached_residues(cache, counters)
        if flat is not None:
            fv, fi, flens = flat
            if G < P:
                sel = np.repeat(nl_all > 0, flens)
                fv, fi = fv[sel], fi[sel]
            seq_v[old] = fv
            seq_i[old] = fi
        else:
            seq_v[old] = np.fromiter(chain.from_iterable(counters[r]._pv for r in act.tolist()),
                                     float, n_res)
            seq_i[old] = np.fromiter(chain.from_iterable(counters[r]._pi for r in act.tolist()),
                                     np.int64, n_res)
    seq_v[is_new] = val                            # sorted by row, then index
    seq_i[is_new] = idx
    alive, local, local_g = _remove_local_cycles_grouped(seq_i, seq_v, grp)
    ag = grp[alive]
    gs = np.searchsorted(ag, np.arange(G + 1))          # survivors of group g: gs[g]:gs[g+1]
    # A group whose survivors have strictly decreasing ranges (X < Y at every point, compared
    # as the stack compares them) is already a valid stack: pushing it emits nothing, so it
    # becomes the residue as is, without the Python stack.
    sva = seq_v[alive]
    needs = np.zeros(G, dtype=bool)
    if sva.size >= 3:
        R = np.abs(sva[1:] - sva[:-1])
        rising = (R[1:] >= R[:-1]) & (ag[2:] == ag[:-2])
        needs[ag[2:][rising]] = True
    sia = seq_i[alive]
    si_l = sia.tolist()
    sv_l = sva.tolist()
    bounds = gs.tolist()
    for g, r in enumerate(act.tolist()):
        rf = counters[r]
        rf._pi = si_l[bounds[g]:bounds[g + 1]]
        rf._pv = sv_l[bounds[g]:bounds[g + 1]]
    out: list = []
    owner: list = []
    slow = np.flatnonzero(needs)
    if cache is not None:
        if G == P and not slow.size:
            # The survivors are every counter's new residue, in counter order.
            cache.update(pv=[rf._pv for rf in counters], pi=[rf._pi for rf in counters],
                         v=sva, i=sia, lens=gs[1:] - gs[:-1])
        else:
            cache.clear()
    if slow.size:
        # Untouched residue prefix of each sequence: the survivors of a group start with it (a
        # group's first point is never removed, so no group is empty); it ends at the first
        # survivor that is new or whose rank shows that an earlier point was removed. Only
        # the points after it go through the stack.
        j_in = np.arange(alive.size) - gs[ag]
        moved = (rank[alive] != j_in) | is_new[alive]
        kk = np.minimum.reduceat(np.where(moved, j_in, T), gs[:-1])
        kk = np.minimum(kk, gs[1:] - gs[:-1])
        for g, k in zip(slow.tolist(), kk[slow].tolist()):
            r = int(act[g])
            rf = counters[r]
            a, b = bounds[g], bounds[g + 1]
            del rf._pi[k:]
            del rf._pv[k:]
            n0 = len(out)
            _stack_push(rf._pi, rf._pv, si_l[a + k:b], sv_l[a + k:b], out, rf._head)
            if len(out) > n0:
                owner.append((r, len(out) - n0))
    parts, pparts = [], []
    if local is not None:
        parts.append(local)
        pparts.append(act[local_g])
    if out:
        parts.append(np.array(out, dtype=float))
        pparts.append(np.repeat([o[0] for o in owner], [o[1] for o in owner]))
    if not parts:
        return empty_cycles(), np.zeros(0, dtype=np.int64)
    if len(parts) == 1:
        return parts[0], pparts[0]
    return np.vstack(parts), np.concatenate(pparts)


def _provisional_half_many(counters: Sequence['StreamingRainflow']):
    """What :meth:`StreamingRainflow.provisional` ``('half')`` adds, for several counters.

    Returns
    -------
    cycles : ndarray, shape (c, 3)
        Range, mean and count of the cycles the end-of-stream step closes and of the residue's
        half cycles (index columns omitted: for damage only).
    owner : ndarray of int, shape (c,)
        The counter of each cycle.
    """
    vals: list = []
    lens: list = []
    closing: list = []
    cown: list = []
    for p, rf in enumerate(counters):
        pv = rf._pv
        lo, hi = 0, len(pv)
        if rf.n >= 3:
            # The reference appends the last sample: push it on a virtual copy of the stack
            # (the stack is pv[lo:hi] + [v]).
            v = rf._x
            n = hi + 1
            while n >= 3:
                x2 = pv[hi - 1]
                X = v - x2
                if X < 0.0:
                    X = -X
                x1 = pv[hi - 2]
                Y = x2 - x1
                if Y < 0.0:
                    Y = -Y
                if X < Y:
                    break
                cown.append(p)
                if n == 3:
                    closing.append((Y, 0.5 * (x1 + x2), 0.5))
                    lo += 1
                    n = 2
                else:
                    closing.append((Y, 0.5 * (x1 + x2), 1.0))
                    hi -= 2
                    n -= 2
            vals += pv[lo:hi]
            vals.append(v)
            lens.append(hi - lo + 1)
        else:
            vals += pv
            lens.append(hi)
    v = np.array(vals, dtype=float)
    own = np.repeat(np.arange(len(counters)), lens)
    pair = np.flatnonzero(own[1:] == own[:-1])
    a, b = v[pair], v[pair + 1]
    cyc = np.empty((pair.size + len(closing), 3))
    cyc[:pair.size, 0] = np.abs(a - b)
    cyc[:pair.size, 1] = 0.5 * (a + b)
    cyc[:pair.size, 2] = 0.5
    owner = own[pair]
    if closing:
        cyc[pair.size:] = closing
        owner = np.concatenate((owner, cown))
    return cyc, owner


def _as_cycles(out: list) -> np.ndarray:
    if not out:
        return empty_cycles()
    return np.array(out, dtype=float)


class StreamingRainflow:
    """Online ASTM E1049-85 rainflow counter for one signal.

    Feed blocks with :meth:`process` (returns the cycles they close); ask :meth:`provisional`
    at any time for the cycles the residue would add if the stream ended now; call
    :meth:`finish` once at the end. The state (:meth:`get_state`) is a small JSON-serialisable
    dict: sample count, last distinct value, last slope, residue points.

    Examples
    --------
    >>> rf = StreamingRainflow()
    >>> closed = rf.process([-2.0, 1.0, -3.0, 5.0])
    >>> closed2 = rf.process([-1.0, 3.0, -4.0, 4.0, -2.0])
    >>> everything = np.vstack([closed, closed2, rf.finish('half')])   # == extract_cycles
    """

    def __init__(self):
        self.n = 0                      # samples seen
        self._x: Optional[float] = None       # last distinct value (pending point)
        self._d_last = 0.0              # slope before the pending point
        self._pi: List[int] = []        # residue: sample indices of confirmed reversals
        self._pv: List[float] = []      # residue: values
        self._head: list = []           # starting points dropped by the half-cycle rule
        self.finished = False

    # -- streaming --------------------------------------------------------------------------
    def process(self, x) -> np.ndarray:
        """Count the cycles closed by the samples ``x``.

        Parameters
        ----------
        x : array_like, shape (m,)
            Next samples of the signal (finite).

        Returns
        -------
        ndarray, shape (c, 5)
            Cycles closed by this block (:data:`CYCLE_COLUMNS`), in the order the reference
            algorithm emits them.
        """
        if self.finished:
            raise StateError('StreamingRainflow.process: the stream has been finished')
        x = np.asarray(x, dtype=float).reshape(-1)
        if x.size == 0:
            return empty_cycles()
        if not np.isfinite(x).all():
            k = int(np.argmax(~np.isfinite(x)))
            raise BlockError('stress', 'finite values', f'{x[k]} at sample {self.n + k}')
        return _process_many([self], x[:, None])[0]

    def residue(self) -> np.ndarray:
        """The residue if the stream ended now: ``(r, 2)`` array of (sample index, value)."""
        pi, pv = self._end_points()
        return np.column_stack([np.asarray(pi, dtype=float), np.asarray(pv, dtype=float)]) \
            if pv else np.zeros((0, 2))

    def _end_points(self):
        """Residue points after the reference's end-of-stream step, and the cycles it closes."""
        pi, pv = list(self._pi), list(self._pv)
        out: list = []
        head = list(self._head)
        if self.n >= 3:
            # The reference appends the last sample (index n-1; its value is the pending x).
            _stack_push(pi, pv, [self.n - 1], [self._x], out, head)
        self._last_closing = out
        self._last_head = head
        return pi, pv

    def provisional(self, residue: str = 'half') -> np.ndarray:
        """Cycles that ending the stream now would add (closed state unchanged).

        Parameters
        ----------
        residue : {'half', 'repeat'}
            ``'half'``: ASTM half cycles for the residue; ``'repeat'``: cycles closed by
            repeating the history (see :func:`repeat_cycles`). With ``'repeat'`` the half
            cycles that :meth:`process` emitted (ASTM start rule) are superseded: one
            repetition is the *full* cycles of :meth:`process` plus these.
        """
        if residue not in RESIDUE_RULES:
            raise ParameterError('residue', 'one of ' + ', '.join(RESIDUE_RULES), residue)
        pi, pv = self._end_points()
        out = list(self._last_closing)
        if residue == 'half':
            for j in range(len(pv) - 1):
                a, b = pv[j], pv[j + 1]
                out.append((abs(a - b), 0.5 * (a + b), 0.5, pi[j], pi[j + 1]))
            return _as_cycles(out)
        # Repeated history: the loop is the whole four-point residue (starting points dropped
        # by the half-cycle rule, then the stack); half cycles are superseded by full ones.
        closing = _as_cycles([c for c in out if c[2] == 1.0])
        loop_i = [h[0] for h in self._last_head] + pi
        loop_v = [h[1] for h in self._last_head] + pv
        return np.vstack([closing, repeat_cycles(loop_v, loop_i)])

    def finish(self, residue: str = 'half') -> np.ndarray:
        """End the stream: the cycles the end-of-stream step and the residue rule add."""
        cycles = self.provisional(residue)
        self.finished = True
        return cycles

    # -- state ------------------------------------------------------------------------------
    def get_state(self) -> dict:
        return {'kind': _STATE_KIND, 'version': _STATE_VERSION, 'n': self.n, 'x': self._x,
                'd_last': self._d_last, 'residue_index': list(self._pi),
                'residue_value': list(self._pv),
                'head': [[int(k), float(v)] for k, v in self._head], 'finished': self.finished}

    def set_state(self, state: dict) -> None:
        if not isinstance(state, dict) or state.get('kind') != _STATE_KIND:
            raise StateError('StreamingRainflow.set_state: not a rainflow state')
        if state.get('version') != _STATE_VERSION:
            raise StateError(f'StreamingRainflow.set_state: version {state.get("version")!r}, '
                             f'expected {_STATE_VERSION}')
        pi, pv = list(state['residue_index']), list(state['residue_value'])
        if len(pi) != len(pv):
            raise StateError('StreamingRainflow.set_state: residue index/value lengths differ')
        self.n = int(state['n'])
        self._x = None if state['x'] is None else float(state['x'])
        self._d_last = float(state['d_last'])
        self._pi = [int(k) for k in pi]
        self._pv = [float(v) for v in pv]
        self._head = [(int(k), float(v)) for k, v in state['head']]
        self.finished = bool(state['finished'])


def repeat_cycles(values: Sequence[float], indices: Optional[Sequence[int]] = None) -> np.ndarray:
    """Full cycles closed by a residue when the loading history repeats.

    For a history repeated ``B`` times, every repetition adds the closed cycles of one pass plus
    the cycles that the residue closes with the next pass. Those are the cycles of the residue
    taken as a closed loop: rotated to start and end at its absolute extreme, it closes into
    full cycles only (Downing & Socie 1982, the start-at-the-maximum rearrangement). Used for
    the life in repetitions ``B_f`` of thesis eq. 5.3, ``B_f * sum(n_i / N_i) = 1``.

    Parameters
    ----------
    values : sequence of float
        Residue points (reversals) as left by the counter.
    indices : sequence of int, optional
        Their sample indices (kept in the cycles' index columns); default 0..r-1.

    Returns
    -------
    ndarray, shape (c, 5)
        Full cycles (count 1.0), :data:`CYCLE_COLUMNS`.
    """
    pv = [float(v) for v in values]
    if len(pv) < 2:
        return empty_cycles()
    pi = list(range(len(pv))) if indices is None else [int(k) for k in indices]
    # Start (and end) at the absolute extreme: a history repeated forever only has full
    # cycles, and counted from its largest peak or valley it closes them all in one pass.
    dev = np.abs(np.asarray(pv) - 0.5 * (max(pv) + min(pv)))
    m = int(np.argmax(dev))
    seq_v = pv[m:] + pv[:m] + [pv[m]]
    seq_i = pi[m:] + pi[:m] + [pi[m]]
    # Reversals only: drop repeated values and points that stopped being turning points at
    # the junction of the rotation.
    v = np.asarray(seq_v)
    ii = np.asarray(seq_i)
    keep = np.ones(v.size, dtype=bool)
    keep[1:] = v[1:] != v[:-1]
    v, ii = v[keep], ii[keep]
    if v.size >= 3:
        d = np.diff(v)
        turn = np.ones(v.size, dtype=bool)
        turn[1:-1] = d[:-1] * d[1:] < 0.0
        v, ii = v[turn], ii[turn]
    out: list = []
    st_i: List[int] = []
    st_v: List[float] = []
    _stack_push(st_i, st_v, ii.tolist(), v.tolist(), out)
    # What is left is extreme -> opposite extreme -> extreme: one full cycle of the largest
    # range (the half cycles the ASTM start rule produced are paired into full cycles).
    full = [c for c in out if c[2] == 1.0]
    halves = [c for c in out if c[2] == 0.5]
    for j in range(len(st_v) - 1):
        a, b = st_v[j], st_v[j + 1]
        halves.append((abs(a - b), 0.5 * (a + b), 0.5, st_i[j], st_i[j + 1]))
    halves.sort(key=lambda c: (c[0], c[1]))
    for j in range(0, len(halves) - 1, 2):
        h0, h1 = halves[j], halves[j + 1]
        if h0[0] != h1[0] or h0[1] != h1[1]:
            raise StateError('repeat_cycles: unpaired half cycles (internal error)')
        full.append((h0[0], h0[1], 1.0, min(h0[3], h0[4]), max(h0[3], h0[4])))
    if len(halves) % 2:
        raise StateError('repeat_cycles: odd number of half cycles (internal error)')
    return _as_cycles(full)


def extract_cycles(series, residue: str = 'half') -> np.ndarray:
    """All cycles of a whole signal (one-block use of :class:`StreamingRainflow`).

    With ``residue='half'`` this equals ``rainflow.extract_cycles(series)`` (same cycles, same
    order, same start/end indices).
    """
    rf = StreamingRainflow()
    closed = rf.process(series)
    return np.vstack([closed, rf.finish(residue)])
