"""Streaming Palmgren-Miner damage per probe, life, and rainflow matrices (pure numpy).

For each probe ``p`` a :class:`~fatigue_node.rainflow.StreamingRainflow` counts the cycles of
the equivalent stress and the :class:`~fatigue_node.sn.SNCurve` turns each into damage
``n_i / N_i`` (thesis eq. 5.2). At any moment two damages are reported:

* closed: the cycles closed so far (never decreases, final once the stream ends);
* provisional: closed plus the open residue counted as ASTM half cycles, i.e. the damage if
  the stream ended now (for short records the residue can hold most of the damage).

At the end of the stream the residue is closed either as ASTM half cycles (``'half'``) or by
the repeated-history rule (``'repeat'``): the loading block is repeated ``B_f`` times until
``B_f * sum(n_i / N_i) = 1`` (thesis eq. 5.3), so each repetition adds the cycles the residue
closes with the next repetition (:func:`fatigue_node.rainflow.repeat_cycles`).

Life from a damage ``D`` of a record lasting ``T`` seconds at ``v`` km/h:
``B_f = 1 / D`` repetitions, ``L_h = B_f T / 3600`` hours, ``L_km = L_h v`` km. The component's
life is the minimum over its probes (thesis section 5.3.9).

The rainflow matrix (range x mean) is a sparse histogram with fixed bin widths, so it is the
same for any block split and stays small in a checkpoint.
"""
from __future__ import annotations

import math
from typing import Dict, List, Optional, Sequence

import numpy as np

from msg_tools.errors import BlockError, ParameterError, StateError

from .rainflow import RESIDUE_RULES, empty_cycles
from .rainflow_bank import RainflowBank
from .sn import SNCurve

__all__ = ['MinerDamage', 'RainflowMatrix', 'life_from_damage']

_STATE_KIND = 'fatigue_node.miner.MinerDamage'
_STATE_VERSION = 2
#: Closed cycles buffered before they are binned into the rainflow matrices.
_MAX_PENDING_CYCLES = 1 << 20


def life_from_damage(damage: float, duration_s: float, speed_kmh: float = 0.0) -> dict:
    """Life of a record of ``duration_s`` [s] that does Miner damage ``damage`` [-].

    Returns
    -------
    dict
        ``life_repetitions`` (B_f = 1/D), ``life_hours`` (B_f T / 3600), ``life_km``
        (hours x ``speed_kmh``; None when the speed is 0). ``inf`` for zero damage, 0 for
        infinite damage.
    """
    D = float(damage)
    if D <= 0.0:
        reps = math.inf
    elif math.isinf(D):
        reps = 0.0
    else:
        reps = 1.0 / D
    hours = reps * duration_s / 3600.0 if duration_s > 0 else (math.inf if reps else 0.0)
    km = hours * speed_kmh if speed_kmh > 0 else None
    return {'life_repetitions': reps, 'life_hours': hours, 'life_km': km}


def _bin_cycles(cycles: np.ndarray, range_bin_width, mean_bin_width, key=None):
    """Bin indices ``floor(range / w_r)``, ``floor(mean / w_m)`` (with an optional leading
    integer key, e.g. the matrix) and the summed counts of each distinct bin.

    Returns
    -------
    keys : ndarray of int64, shape (u, 2) or (u, 3)
        The distinct bins, sorted (lexicographically, key first).
    sums : ndarray, shape (u,)
        Their summed counts (each bin's cycles summed in order).
    """
    i = np.floor(cycles[:, 0] / range_bin_width).astype(np.int64)
    j = np.floor(cycles[:, 1] / mean_bin_width).astype(np.int64)
    cols = [i, j] if key is None else [np.asarray(key, dtype=np.int64), i, j]
    if i.size == 0:
        return np.zeros((0, len(cols)), dtype=np.int64), np.zeros(0)
    # One mixed-radix int64 code per cycle (same lexicographic order as the rows): a 1-D
    # unique is an order of magnitude faster than np.unique(axis=0) on rows.
    lo = [int(c.min()) for c in cols]
    span = [int(c.max()) - a + 1 for c, a in zip(cols, lo)]
    size = math.prod(span)
    if size < 2 ** 62:
        code = cols[0] - lo[0]
        for c, a, s in zip(cols[1:], lo[1:], span[1:]):
            code = code * s + (c - a)
        if size <= max(4 * code.size, 1 << 16):
            # Few distinct codes possible: count them densely (O(c), no sort). The counts are
            # positive, so the non-empty bins are the nonzero sums; each bin sums its cycles
            # in order, as bincount over the unique inverse does.
            dense = np.bincount(code, weights=cycles[:, 2], minlength=size)
            ucode = np.flatnonzero(dense)
            sums = dense[ucode]
            keys = np.empty((ucode.size, len(cols)), dtype=np.int64)
            for m in range(len(cols) - 1, -1, -1):
                ucode, keys[:, m] = np.divmod(ucode, span[m])
                keys[:, m] += lo[m]
            return keys, sums
        ucode, inv = np.unique(code, return_inverse=True)
        keys = np.empty((ucode.size, len(cols)), dtype=np.int64)
        for m in range(len(cols) - 1, -1, -1):
            ucode, keys[:, m] = np.divmod(ucode, span[m])
            keys[:, m] += lo[m]
    else:
        keys, inv = np.unique(np.column_stack(cols), axis=0, return_inverse=True)
    sums = np.bincount(inv.reshape(-1), weights=cycles[:, 2], minlength=len(keys))
    return keys, sums


def _add_binned(counts: dict, keys, sums) -> None:
    """Add binned counts (``keys`` (u, 2) bins, ``sums`` (u,)) into a ``{(i, j): count}``."""
    cells = zip(keys[:, 0].tolist(), keys[:, 1].tolist())
    if not counts:                      # the usual case: built in one go
        counts.update(zip(cells, sums.tolist()))
        return
    for cell, s in zip(cells, sums.tolist()):
        counts[cell] = counts.get(cell, 0.0) + s


class RainflowMatrix:
    """Sparse rainflow matrix: cycle counts in ``(range, mean)`` bins of fixed widths.

    Bin ``(i, j)`` holds ranges in ``[i w_r, (i+1) w_r)`` and means in ``[j w_m, (j+1) w_m)``
    [Pa]; half cycles count 0.5.
    """

    def __init__(self, range_bin_width: float, mean_bin_width: float):
        if not (range_bin_width > 0 and mean_bin_width > 0):
            raise ParameterError('matrix_bin_width', 'a positive bin width in Pa',
                                 (range_bin_width, mean_bin_width))
        self.range_bin_width = float(range_bin_width)
        self.mean_bin_width = float(mean_bin_width)
        self._counts: Dict[tuple, float] = {}
        self._pending: List[np.ndarray] = []     # cycles added but not binned yet

    @property
    def counts(self) -> Dict[tuple, float]:
        """``{(i, j): cycles}`` of the non-empty bins (binning any pending cycles first)."""
        if self._pending:
            self._bin()
        return self._counts

    @counts.setter
    def counts(self, value: Dict[tuple, float]) -> None:
        self._pending = []
        self._counts = value

    def add(self, cycles: np.ndarray) -> None:
        """Add cycles ``(c, >=3)`` (range, mean, count). Binning is deferred until the counts
        are read, so adding is cheap; the counts (sums of 1 and 0.5) are exact either way.
        """
        if cycles.shape[0] == 0:
            return
        self._pending.append(np.array(cycles[:, :3], dtype=float))

    def _bin(self) -> None:
        cycles = np.vstack(self._pending) if len(self._pending) > 1 else self._pending[0]
        self._pending = []
        _add_binned(self._counts, *_bin_cycles(cycles, self.range_bin_width,
                                               self.mean_bin_width))

    def copy(self) -> 'RainflowMatrix':
        m = RainflowMatrix(self.range_bin_width, self.mean_bin_width)
        m.counts = dict(self.counts)
        return m

    def cells(self) -> List[list]:
        """Non-empty cells ``[range_low, mean_low, count]`` [Pa, Pa, cycles], sorted."""
        return [[a * self.range_bin_width, b * self.mean_bin_width, c]
                for (a, b), c in sorted(self.counts.items())]

    def dense(self):
        """``(range_edges (R+1,), mean_edges (M+1,), counts (R, M))`` covering every cell."""
        if not self.counts:
            return np.zeros(1), np.zeros(1), np.zeros((0, 0))
        keys = np.array(list(self.counts))
        i0, j0 = keys.min(axis=0)
        i1, j1 = keys.max(axis=0)
        counts = np.zeros((i1 - i0 + 1, j1 - j0 + 1))
        for (a, b), c in self.counts.items():
            counts[a - i0, b - j0] = c
        re = np.arange(i0, i1 + 2) * self.range_bin_width
        me = np.arange(j0, j1 + 2) * self.mean_bin_width
        return re, me, counts

    def to_dict(self) -> dict:
        return {'range_bin_width_pa': self.range_bin_width,
                'mean_bin_width_pa': self.mean_bin_width, 'cells': self.cells()}

    def get_state(self) -> dict:
        return {'w': [self.range_bin_width, self.mean_bin_width],
                'cells': [[a, b, c] for (a, b), c in sorted(self.counts.items())]}

    def set_state(self, state: dict) -> None:
        self.range_bin_width, self.mean_bin_width = (float(v) for v in state['w'])
        self.counts = {(int(a), int(b)): float(c) for a, b, c in state['cells']}


class MinerDamage:
    """Streaming rainflow + Miner damage for ``P`` probes.

    Parameters
    ----------
    probe_names : sequence of str, length P
    sn : SNCurve
    matrix_bin_width : float
        Range and mean bin width of the rainflow matrices [Pa].
    """

    def __init__(self, probe_names: Sequence[str], sn: SNCurve, matrix_bin_width: float = 1e6):
        self.probe_names = tuple(probe_names)
        if not self.probe_names:
            raise ParameterError('probe_names', 'at least one probe', self.probe_names)
        self.sn = sn
        P = len(self.probe_names)
        self.rainflow = RainflowBank(P)
        # Closed cycles are kept as full and half (ASTM start rule) parts: the repeated-history
        # rule supersedes the half cycles.
        self.closed_full = np.zeros(P)              # damage of closed full cycles [-]
        self.closed_half = np.zeros(P)              # damage of closed half cycles [-]
        self.full_cycles = np.zeros(P)
        self.half_cycles = np.zeros(P)
        # Largest mean-corrected amplitude sigma_ar [Pa] of the closed full / half cycles
        # (a maximum: the same for any block split).
        self.max_amplitude_full = np.zeros(P)
        self.max_amplitude_half = np.zeros(P)
        self._matrices_full = [RainflowMatrix(matrix_bin_width, matrix_bin_width)
                               for _ in range(P)]
        self._matrices_half = [RainflowMatrix(matrix_bin_width, matrix_bin_width)
                               for _ in range(P)]
        # Closed cycles not binned into the matrices yet: (probe (c,), (c, 3) range, mean,
        # count) per block; binned all probes at once when a matrix is read.
        self._pending: list = []
        self._pending_rows = 0
        self.final: Optional[np.ndarray] = None     # damage after finish()
        self.residue_rule: Optional[str] = None

    @property
    def n_probes(self) -> int:
        return len(self.probe_names)

    @property
    def samples(self) -> int:
        return self.rainflow.samples

    @property
    def closed(self) -> np.ndarray:
        """Damage of the cycles closed so far (full and ASTM half cycles) [-]."""
        return self.closed_full + self.closed_half

    @property
    def matrices_full(self) -> List[RainflowMatrix]:
        """Rainflow matrices of the closed full cycles, one per probe."""
        self._flush_matrices()
        return self._matrices_full

    @property
    def matrices_half(self) -> List[RainflowMatrix]:
        """Rainflow matrices of the closed half cycles (ASTM start rule), one per probe."""
        self._flush_matrices()
        return self._matrices_half

    def _flush_matrices(self) -> None:
        """Bin the pending closed cycles of every probe in one pass."""
        if not self._pending:
            return
        owner = np.concatenate([o for o, _ in self._pending])
        cycles = np.vstack([c for _, c in self._pending])
        keys = 2 * owner + (cycles[:, 2] != 1.0)
        self._pending = []
        self._pending_rows = 0
        mats = [m for pair in zip(self._matrices_full, self._matrices_half) for m in pair]
        wr = np.array([m.range_bin_width for m in mats])
        wm = np.array([m.mean_bin_width for m in mats])
        cells, sums = _bin_cycles(cycles, wr[keys], wm[keys], keys)
        # sorted by matrix first: one slice per matrix
        bounds = np.searchsorted(cells[:, 0], np.arange(len(mats) + 1))
        for k, (a, b) in enumerate(zip(bounds[:-1].tolist(), bounds[1:].tolist())):
            if b > a:
                _add_binned(mats[k]._counts, cells[a:b, 1:], sums[a:b])

    def _account_many(self, cycles: np.ndarray, owner: np.ndarray,
                      d: Optional[np.ndarray] = None, sar: Optional[np.ndarray] = None) -> None:
        """Damage, cycle counts and matrix cells of closed cycles ``(c, >=3)`` of the probes
        ``owner (c,)``: one S-N evaluation for all probes (or their damages ``d`` and
        mean-corrected amplitudes ``sar``, when the caller has them).
        """
        if cycles.shape[0] == 0:
            return
        P2 = 2 * self.n_probes
        owner = np.asarray(owner, dtype=np.int64)
        half = cycles[:, 2] != 1.0
        key = 2 * owner + half
        if sar is None:
            sar = self.sn.equivalent_amplitude(0.5 * cycles[:, 0], cycles[:, 1])
        if d is None:
            d = self.sn.cycle_damage(cycles, sar)
        dsum = np.bincount(key, weights=d, minlength=P2)
        n = np.bincount(key, minlength=P2)
        self.closed_full += dsum[0::2]
        self.closed_half += dsum[1::2]
        self.full_cycles += n[0::2]
        self.half_cycles += n[1::2]
        self._track_amplitudes(owner, sar, half)
        self._pend(cycles, owner)

    def _track_amplitudes(self, owner: np.ndarray, sar: np.ndarray, half: np.ndarray) -> None:
        """Update the largest mean-corrected amplitudes with closed cycles (their probes
        ``owner``, amplitudes ``sar`` [Pa] and half-cycle mask ``half``).
        """
        if not half.any():
            np.maximum.at(self.max_amplitude_full, owner, sar)
            return
        full = ~half
        np.maximum.at(self.max_amplitude_full, owner[full], sar[full])
        np.maximum.at(self.max_amplitude_half, owner[half], sar[half])

    def max_amplitude(self, residue: str = 'half') -> np.ndarray:
        """Largest mean-corrected cycle amplitude ``sigma_ar`` [Pa] per probe, over the
        cycles whose damage :meth:`provisional` (``residue``) or the final damage counts.
        """
        rule = self.residue_rule if self.final is not None else residue
        out = self.max_amplitude_full.copy()
        if rule != 'repeat':
            np.maximum(out, self.max_amplitude_half, out=out)
        if self.final is None:
            if residue == 'half':               # every probe's residue at once
                c, owner = self.rainflow.provisional_half()
                if c.shape[0]:
                    np.maximum.at(out, owner,
                                  self.sn.equivalent_amplitude(0.5 * c[:, 0], c[:, 1]))
                return out
            for p in range(self.n_probes):
                c = self.residue_cycles(p, residue)
                if c.shape[0]:
                    sar = self.sn.equivalent_amplitude(0.5 * c[:, 0], c[:, 1])
                    out[p] = max(out[p], float(sar.max()))
        return out

    def _pend(self, cycles: np.ndarray, owner: np.ndarray) -> None:
        """Keep closed cycles (and their probes) for the rainflow matrices."""
        self._pending.append((np.asarray(owner, dtype=np.int64),
                              np.array(cycles[:, :3], dtype=float)))
        self._pending_rows += cycles.shape[0]
        if self._pending_rows > _MAX_PENDING_CYCLES:
            self._flush_matrices()

    def _account(self, p: int, cycles: np.ndarray) -> None:
        self._account_many(cycles, np.full(cycles.shape[0], p, dtype=np.int64))

    def process(self, stress) -> np.ndarray:
        """Count the cycles of the next samples; return the closed damage per probe.

        Parameters
        ----------
        stress : array_like, shape (n, P)
            Equivalent stress [Pa].
        """
        if self.final is not None:
            raise StateError('MinerDamage.process: the stream has been finished')
        s = np.asarray(stress, dtype=float)
        if s.ndim != 2 or s.shape[1] != self.n_probes:
            raise BlockError('stress', f'an (n, {self.n_probes}) array (one column per probe)',
                             f'shape {s.shape}')
        if not np.isfinite(s).all():
            row, col = np.argwhere(~np.isfinite(s))[0]
            raise BlockError('stress', 'finite values',
                             f'{s[row, col]} at probe {self.probe_names[col]!r}, sample {row}')
        return self.process_checked(s)

    def process_checked(self, s: np.ndarray) -> np.ndarray:
        """:meth:`process` for a finite ``(n, P)`` float array (checked by the caller)."""
        if self.final is not None:
            raise StateError('MinerDamage.process: the stream has been finished')
        if s.shape[0]:
            self._account_many(*self.rainflow.process(s))
        return self.closed

    def process_checked_provisional(self, s: np.ndarray):
        """:meth:`process` then :meth:`provisional` ``('half')`` for a stress block the caller
        has already checked (finite ``(n, P)`` float: no re-check), with one S-N evaluation for
        the closed and the residue cycles (element-wise, so the same damages).

        Returns
        -------
        closed, provisional : ndarray, shape (P,)
        """
        if self.final is not None:
            raise StateError('MinerDamage.process: the stream has been finished')
        if s.shape[0]:
            cycles, owner = self.rainflow.process(s)
        else:
            cycles, owner = empty_cycles(), np.zeros(0, dtype=np.int64)
        res, res_owner = self.rainflow.provisional_half()
        nc = cycles.shape[0]
        both = np.empty((nc + res.shape[0], 3))
        both[:nc] = cycles[:, :3]
        both[nc:] = res
        sar = self.sn.equivalent_amplitude(0.5 * both[:, 0], both[:, 1])
        d = self.sn.cycle_damage(both, sar)
        self._account_many(cycles, owner, d[:nc], sar[:nc])
        closed = self.closed
        return closed, closed + np.bincount(res_owner, weights=d[nc:], minlength=self.n_probes)

    def residue_cycles(self, p: int, residue: str = 'half') -> np.ndarray:
        """Cycles ending the stream now would add for probe ``p``."""
        if self.final is not None:
            return empty_cycles()
        return self.rainflow.counter(p).provisional(residue)

    def provisional(self, residue: str = 'half') -> np.ndarray:
        """Damage if the stream ended now, per probe [-]: closed cycles plus the residue as
        half cycles (``'half'``), or one repetition of the history (``'repeat'``).
        """
        if self.final is not None:
            return self.final.copy()
        if residue == 'half':
            cycles, owner = self.rainflow.provisional_half()
            return self.closed + np.bincount(owner, weights=self.sn.cycle_damage(cycles),
                                             minlength=self.n_probes)
        out = self.closed_full.copy() if residue == 'repeat' else self.closed
        for p in range(self.n_probes):
            out[p] += self.sn.damage(self.residue_cycles(p, residue))
        return out

    def matrix(self, p: int, residue: Optional[str] = 'half') -> RainflowMatrix:
        """Rainflow matrix of probe ``p``: closed cycles, plus the residue closed by the rule
        ``residue`` unless None (after :meth:`finish`: the final cycles).
        """
        rule = self.residue_rule if self.final is not None else residue
        m = self.matrices_full[p].copy()
        if rule != 'repeat':
            for key, c in self.matrices_half[p].counts.items():
                m.counts[key] = m.counts.get(key, 0.0) + c
        if self.final is None and residue is not None:
            m.add(self.residue_cycles(p, residue))
        return m

    def finish(self, residue: str = 'half') -> np.ndarray:
        """Close the residues (``'half'`` or ``'repeat'``); return the final damage per probe."""
        if residue not in RESIDUE_RULES:
            raise ParameterError('residue', 'one of ' + ', '.join(RESIDUE_RULES), residue)
        if self.final is not None:
            raise StateError('MinerDamage.finish: already finished')
        # All probes' end-of-stream cycles in one accounting (each probe's in its order).
        self._account_many(*self.rainflow.finish_many(residue))
        if residue == 'repeat':
            self.half_cycles[:] = 0.0       # superseded by the closed loop's full cycles
            final = self.closed_full.copy()
        else:
            final = self.closed
        self.final = final
        self.residue_rule = residue
        return final.copy()

    def get_state(self) -> dict:
        return {'kind': _STATE_KIND, 'version': _STATE_VERSION,
                'probe_names': list(self.probe_names),
                'counters': self.rainflow.get_state(),
                'closed_full': self.closed_full.tolist(),
                'closed_half': self.closed_half.tolist(),
                'full_cycles': self.full_cycles.tolist(),
                'half_cycles': self.half_cycles.tolist(),
                'max_amplitude_full': self.max_amplitude_full.tolist(),
                'max_amplitude_half': self.max_amplitude_half.tolist(),
                'matrices_full': [m.get_state() for m in self.matrices_full],
                'matrices_half': [m.get_state() for m in self.matrices_half],
                'final': None if self.final is None else self.final.tolist(),
                'residue_rule': self.residue_rule}

    def set_state(self, state: dict) -> None:
        if not isinstance(state, dict) or state.get('kind') != _STATE_KIND or \
                state.get('version') != _STATE_VERSION:
            raise StateError(f'MinerDamage.set_state: not a version-{_STATE_VERSION} Miner '
                             'damage state')
        if tuple(state['probe_names']) != self.probe_names:
            raise StateError('MinerDamage.set_state: probes ' + ','.join(state['probe_names'])
                             + ' differ from ' + ','.join(self.probe_names))
        self.rainflow.set_state(state['counters'])
        self._pending = []
        self._pending_rows = 0
        self.closed_full = np.asarray(state['closed_full'], dtype=float)
        self.closed_half = np.asarray(state['closed_half'], dtype=float)
        self.full_cycles = np.asarray(state['full_cycles'], dtype=float)
        self.half_cycles = np.asarray(state['half_cycles'], dtype=float)
        self.max_amplitude_full = np.asarray(state['max_amplitude_full'], dtype=float)
        self.max_amplitude_half = np.asarray(state['max_amplitude_half'], dtype=float)
        for m, s in zip(self._matrices_full, state['matrices_full']):
            m.set_state(s)
        for m, s in zip(self._matrices_half, state['matrices_half']):
            m.set_state(s)
        self.final = None if state['final'] is None else np.asarray(state['final'], float)
        self.residue_rule = state['residue_rule']
