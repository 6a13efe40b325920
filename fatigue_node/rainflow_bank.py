"""Many streaming rainflow counters fed together (one per stress probe).

:class:`RainflowBank` counts the cycles of ``P`` signals that advance in lockstep (the probes of
one stress stream), with exactly the semantics of :class:`~fatigue_node.rainflow.StreamingRainflow`
(ASTM E1049-85 5.4.4, cycle for cycle equal to the ``rainflow`` package for any block split).

Two back ends give the same cycles:

* ``'compiled'`` (default when the C extension ``fatigue_node._kernels`` is built, which the
  install does when a C compiler is present): the state lives in flat arrays (pending point,
  last slope, residue values and indices per probe) and one C kernel runs the sequential
  algorithm on the whole block; cycles come out in the reference's order.
* ``'numpy'``: the vectorised numpy path of :mod:`fatigue_node.rainflow` on a list of
  :class:`StreamingRainflow` counters (same cycle multiset, another emission order).

The state (:meth:`get_state`) is the list of the per-probe :class:`StreamingRainflow` states,
whichever the back end, so checkpoints move freely between them.
"""
from __future__ import annotations

from typing import List, Optional

import numpy as np

from msg_tools.errors import ParameterError

from . import compiled
from .rainflow import StreamingRainflow, _process_many, _provisional_half_many, empty_cycles

__all__ = ['RainflowBank', 'BACKENDS', 'default_backend']

#: Back ends of :class:`RainflowBank`.
BACKENDS = ('auto', 'compiled', 'numpy')


def default_backend() -> str:
    """``'compiled'`` when the C kernels are built, else ``'numpy'``."""
    return 'numpy' if compiled.kernels() is None else 'compiled'


class RainflowBank:
    """``P`` streaming rainflow counters fed with the columns of ``(m, P)`` blocks.

    Parameters
    ----------
    n_signals : int
        Number of signals ``P`` (>= 1).
    backend : {'auto', 'compiled', 'numpy'}
        ``'auto'``: the C kernels when built, else numpy.
    """

    def __init__(self, n_signals: int, backend: str = 'auto'):
        if int(n_signals) < 1:
            raise ParameterError('n_signals', 'at least one signal', n_signals)
        if backend not in BACKENDS:
            raise ParameterError('rainflow_backend', 'one of ' + ', '.join(BACKENDS), backend)
        if backend == 'auto':
            backend = default_backend()
        elif backend == 'compiled' and default_backend() != 'compiled':
            raise ParameterError('rainflow_backend',
                                 "'auto' or 'numpy' (the C kernels fatigue_node._kernels are "
                                 "not built)", backend)
        self.backend = backend
        self.P = int(n_signals)
        if backend == 'compiled':
            self._k = compiled.kernels()
            self._reset_arrays(16)
        else:
            self._counters = [StreamingRainflow() for _ in range(self.P)]
            self._cache: dict = {}

    # -- flat state (compiled) -------------------------------------------------------------------
    def _reset_arrays(self, cap: int) -> None:
        self.n = 0
        self._x = np.zeros(self.P)
        self._d = np.zeros(self.P)
        self._rv = np.zeros((self.P, cap))
        self._ri = np.zeros((self.P, cap), dtype=np.int64)
        self._rlen = np.zeros(self.P, dtype=np.int64)
        self._head: List[list] = [[] for _ in range(self.P)]
        self._out: Optional[tuple] = None

    def _reserve(self, extra: int) -> None:
        need = int(self._rlen.max()) + extra + 1
        cap = self._rv.shape[1]
        if need > cap:
            cap = max(need, 2 * cap)
            rv = np.zeros((self.P, cap))
            ri = np.zeros((self.P, cap), dtype=np.int64)
            w = self._rv.shape[1]
            rv[:, :w] = self._rv
            ri[:, :w] = self._ri
            self._rv, self._ri = rv, ri

    @property
    def samples(self) -> int:
        """Samples seen per signal."""
        return self.n if self.backend == 'compiled' else self._counters[0].n

    # -- streaming ----------------------------------------------------------------------------
    def process(self, x: np.ndarray):
        """Feed the columns of ``x`` (shape (m, P), finite floats, checked by the caller).

        Returns
        -------
        cycles : ndarray, shape (c, 5)
            Closed cycles (:data:`fatigue_node.rainflow.CYCLE_COLUMNS`).
        owner : ndarray of int, shape (c,)
            The signal of each cycle.
        """
        if self.backend == 'numpy':
            return _process_many(self._counters, x, self._cache)
        m = x.shape[0]
        if m == 0:
            return empty_cycles(), np.zeros(0, dtype=np.int64)
        start = 0
        if self.n < 2:
            # The first sample is a reversal; the second sets the first slope (maybe 0).
            if self.n == 0:
                self._rv[:, 0] = x[0]
                self._ri[:, 0] = 0
                self._rlen[:] = 1
                self._x[:] = x[0]
                start = 1
            if self.n + start == 1 and start < m:
                self._d[:] = x[start] - self._x
                self._x[:] = x[start]
                start += 1
        k0 = self.n + start
        self.n += m
        if start >= m:
            return empty_cycles(), np.zeros(0, dtype=np.int64)
        xs = x[start:] if start else x
        if not xs.flags.c_contiguous or xs.dtype != np.float64:
            xs = np.ascontiguousarray(xs, dtype=float)
        ms = xs.shape[0]
        self._reserve(ms)
        # Each reversal closes at most as many cycles as points it removes: every point
        # pushed (<= ms) or already in a residue closes at most one cycle.
        ncap = self.P * ms + int(self._rlen.sum()) + 1
        cyc, own, head_v = self._outputs(ncap)
        nc = self._k.rainflow_block(xs, ms, self.P, k0, self._x, self._d, self._rv, self._ri,
                                    self._rlen, self._rv.shape[1], cyc, ncap, own, head_v)
        cyc = cyc[:nc].copy()
        own = own[:nc].copy()
        half = np.flatnonzero(cyc[:, 2] == 0.5)
        for j in half.tolist():
            self._head[int(own[j])].append((int(cyc[j, 3]), float(head_v[j])))
        return cyc, own

    def _outputs(self, ncap: int):
        """The kernel's output buffers for up to ``ncap`` cycles, reused from block to block
        (fresh megabyte arrays cost page faults every block); callers get copies."""
        out = self._out
        if out is None or out[0].shape[0] < ncap:
            out = self._out = (np.empty((ncap, 5)), np.empty(ncap, dtype=np.int64),
                               np.empty(ncap))
        return out

    def provisional_half(self):
        """Cycles that ending every stream now would add, residue as ASTM half cycles.

        Returns
        -------
        cycles : ndarray, shape (c, 3)
            Range, mean and count (index columns omitted: for damage only).
        owner : ndarray of int, shape (c,)
        """
        if self.backend == 'numpy':
            return _provisional_half_many(self._counters)
        ncap = int(self._rlen.sum()) + 2 * self.P + 1
        out = np.empty((ncap, 3))
        own = np.empty(ncap, dtype=np.int64)
        nc = self._k.provisional_half(self.n, self.P, self._x, self._rv, self._rlen,
                                      self._rv.shape[1], out, own, ncap)
        return out[:nc], own[:nc]

    # -- per-signal views ---------------------------------------------------------------------
    def counter(self, p: int) -> StreamingRainflow:
        """A :class:`StreamingRainflow` holding signal ``p``'s state (a copy with 'compiled')."""
        if self.backend == 'numpy':
            return self._counters[p]
        rf = StreamingRainflow()
        rf.set_state(self._counter_state(p))
        return rf

    def _counter_state(self, p: int) -> dict:
        rf = StreamingRainflow()
        st = rf.get_state()
        k = int(self._rlen[p])
        st.update(n=self.n, x=float(self._x[p]) if self.n else None,
                  d_last=float(self._d[p]),
                  residue_index=self._ri[p, :k].tolist(), residue_value=self._rv[p, :k].tolist(),
                  head=[[int(i), float(v)] for i, v in self._head[p]])
        return st

    def get_state(self) -> List[dict]:
        """Per-signal :class:`StreamingRainflow` states (JSON-serialisable)."""
        if self.backend == 'numpy':
            return [rf.get_state() for rf in self._counters]
        return [self._counter_state(p) for p in range(self.P)]

    def set_state(self, states: List[dict]) -> None:
        """Restore from :meth:`get_state` (of either back end)."""
        counters = []
        for s in states:
            rf = StreamingRainflow()
            rf.set_state(s)
            counters.append(rf)
        if len(counters) != self.P:
            raise ParameterError('counters', f'{self.P} rainflow states', len(counters))
        if len({rf.n for rf in counters}) > 1:
            raise ParameterError('counters', 'states with one sample count', 'several')
        if self.backend == 'numpy':
            self._counters = counters
            self._cache.clear()
            return
        cap = max(16, max(len(rf._pv) for rf in counters) + 1)
        self._reset_arrays(cap)
        self.n = counters[0].n
        for p, rf in enumerate(counters):
            k = len(rf._pv)
            self._x[p] = 0.0 if rf._x is None else rf._x
            self._d[p] = rf._d_last
            self._rv[p, :k] = rf._pv
            self._ri[p, :k] = rf._pi
            self._rlen[p] = k
            self._head[p] = list(rf._head)

    def finish(self, residue: str) -> List[np.ndarray]:
        """End every stream; the cycles each one's end-of-stream step and residue rule add."""
        return [self.counter(p).finish(residue) for p in range(self.P)]

    def finish_many(self, residue: str):
        """:meth:`finish` as one cycle array of all signals (columns range, mean, count).

        Returns
        -------
        cycles : ndarray, shape (c, >=3)
        owner : ndarray of int, shape (c,)

        With ``'half'`` and the compiled back end these are :meth:`provisional_half`'s cycles
        (the same cycles in the same order per signal as :meth:`finish`, in one call).
        """
        if residue == 'half' and self.backend == 'compiled':
            return self.provisional_half()
        parts = self.finish(residue)
        owner = np.repeat(np.arange(self.P, dtype=np.int64), [c.shape[0] for c in parts])
        return (np.vstack([c[:, :3] for c in parts]) if parts else empty_cycles()), owner
