"""Many streaming rainflow counters fed together (one per stress probe).

:class:`RainflowBank` counts the cycles of ``P`` signals that advance in lockstep (the probes of
one stress stream), with exactly the semantics of :class:`~fatigue_node.rainflow.StreamingRainflow`
(ASTM E1049-85 5.4.4, cycle for cycle equal to the ``rainflow`` package for any block split).

The counting is vectorised across the probes (:func:`fatigue_node.rainflow._process_many`):
the reversals of every signal are found at once, the local cycles of every residue + new
reversals sequence are removed at once, and only the few points left go through the
three-point stack. The cycle multiset per probe is the package's; their emission order within a
block may differ (damage sums are order-independent to rounding; tests compare sorted cycles).

The state (:meth:`get_state`) is the list of the per-probe :class:`StreamingRainflow` states.
"""
from __future__ import annotations

from typing import List

import numpy as np

from msg_tools.errors import ParameterError

from .rainflow import StreamingRainflow, _process_many, _provisional_half_many, empty_cycles

__all__ = ['RainflowBank']


class RainflowBank:
    """``P`` streaming rainflow counters fed with the columns of ``(m, P)`` blocks.

    Parameters
    ----------
    n_signals : int
        Number of signals ``P`` (>= 1).
    """

    def __init__(self, n_signals: int):
        if int(n_signals) < 1:
            raise ParameterError('n_signals', 'at least one signal', n_signals)
        self.P = int(n_signals)
        self._counters = [StreamingRainflow() for _ in range(self.P)]
        self._cache: dict = {}
        self._work: dict = {}

    @property
    def samples(self) -> int:
        """Samples seen per signal."""
        return self._counters[0].n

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
        return _process_many(self._counters, x, self._cache, self._work)

    def provisional_half(self):
        """Cycles that ending every stream now would add, residue as ASTM half cycles.

        Returns
        -------
        cycles : ndarray, shape (c, 3)
            Range, mean and count (index columns omitted: for damage only).
        owner : ndarray of int, shape (c,)
        """
        return _provisional_half_many(self._counters)

    # -- per-signal views ---------------------------------------------------------------------
    def counter(self, p: int) -> StreamingRainflow:
        """The :class:`StreamingRainflow` of signal ``p`` (the bank's own counter)."""
        return self._counters[p]

    def get_state(self) -> List[dict]:
        """Per-signal :class:`StreamingRainflow` states (JSON-serialisable)."""
        return [rf.get_state() for rf in self._counters]

    def set_state(self, states: List[dict]) -> None:
        """Restore from :meth:`get_state`."""
        counters = []
        for s in states:
            rf = StreamingRainflow()
            rf.set_state(s)
            counters.append(rf)
        if len(counters) != self.P:
            raise ParameterError('counters', f'{self.P} rainflow states', len(counters))
        if len({rf.n for rf in counters}) > 1:
            raise ParameterError('counters', 'states with one sample count', 'several')
        self._counters = counters
        self._cache.clear()

    def finish(self, residue: str) -> List[np.ndarray]:
        """End every stream; the cycles each one's end-of-stream step and residue rule add."""
        return [rf.finish(residue) for rf in self._counters]

    def finish_many(self, residue: str):
        """:meth:`finish` as one cycle array of all signals (columns range, mean, count).

        Returns
        -------
        cycles : ndarray, shape (c, >=3)
        owner : ndarray of int, shape (c,)
        """
        parts = self.finish(residue)
        owner = np.repeat(np.arange(self.P, dtype=np.int64), [c.shape[0] for c in parts])
        return (np.vstack([c[:, :3] for c in parts]) if parts else empty_cycles()), owner
