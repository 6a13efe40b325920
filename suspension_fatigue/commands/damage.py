"""Fatigue damage of a measured stress history (CSV, MPa): rainflow + Miner + Dirlik.

Input: a CSV file (UTF-8 text, comma separated) with one header row naming the columns, then
one row per sample, every row with one value per column. The stress column is in MPa
(``--column``, default the only column that is not ``t``/``time``/``time_s``). The time step
comes from ``--dt`` or from a ``t``/``time`` column [s], which must then increase uniformly
(the step is the median of its first 1024 steps; every step within 1e-6 of it).

Bad rows are errors naming the line: a blank line between data rows (a trailing blank line at
the end of the file is allowed), a row with more or fewer values than the header, text or a
non-finite value in a number field.

The file is read in blocks of ``--block-size`` rows, each counted by the streaming rainflow
counter of the fatigue node and summed into the damage at once, so the memory is bounded by
the block size (not the file), unless ``--cycles`` asks for the cycle list. The result does not
depend on ``--block-size``, to the last bit: the counter closes the same cycles for any split,
each cycle's damage is computed on its own, and the damages are summed exactly (one rounding at
the end, whatever the order), the Welch PSD is fed in fixed chunks of its own.

S-N curve and margins, as the fatigue node (its ``fatigue`` parameters, defaults and ranges):
``--sn-extension`` none|endurance_limit|haibach below the knee at ``--knee-cycles`` N_e;
``--stress-concentration`` K: the local history is K times the CSV's (every result, the peak
and the PSD included, is of the local history); ``--n-ref``: reference cycles of the
damage-equivalent amplitude S_eq (``fatigue_node.margins``; S_eq from the exact total damage,
the largest corrected amplitude a running maximum: both independent of ``--block-size``).

Static failure: when the peak |stress| or a cycle's mean-stress corrected amplitude reaches
the ultimate strength S_u of the material, ``static_failure`` is true with the reason and the
value, and the lives are 0 (the damage is still Miner's sum). ``yield_exceeded`` says whether
the peak reaches the yield strength S_y when the material gives one (else null).

Output (``--json``): one object, ``{"damage": D, "life_repetitions": 1/D, "life_hours": ...,
"dirlik_damage": ..., "narrow_band_damage": ..., "spectral_note": ..., "static_failure": ...,
"static_failure_reason": ..., "peak_stress_mpa": ..., "equivalent_amplitude": S_eq,
"n_ref": ..., "max_amplitude": ..., "knee_amplitude": ..., "margin": ..., "verdict": ...,
...}`` (amplitudes in MPa); with ``--cycles`` also
``"cycles": [[range_MPa, mean_MPa, count], ...]`` (sorted by start sample). Infinite or
undefined values are ``null``.
"""
from __future__ import annotations

import csv
import itertools
import json
import math
from pathlib import Path
from typing import Iterator, List, Optional, Tuple

import numpy as np

from fatigue_node import margins
from fatigue_node.materials import DEFAULT_MATERIAL, load_material
from fatigue_node.miner import life_from_damage
from fatigue_node.pipeline import FATIGUE_SCHEMA
from fatigue_node.rainflow import RESIDUE_RULES, StreamingRainflow
from fatigue_node.sn import MEAN_STRESS_METHODS, SN_EXTENSIONS, SNCurve
from fatigue_node.spectral import StreamingWelch, spectral_cross_check
from msg_tools.errors import InputFileError, ParameterError

NAME = 'damage'
HELP = 'fatigue damage and life of a stress history CSV (MPa): rainflow, Miner, Dirlik'
ORDER = 50

MPA = 1e6
TIME_COLUMNS = ('t', 'time', 'time_s')
#: Rows of the time column whose steps give dt (their median), independent of --block-size.
DT_HEAD_ROWS = 1025
#: Rows per call of the Welch estimator (fixed, so the PSD does not depend on --block-size).
WELCH_FEED_ROWS = 8192
#: Relative tolerance of a time step against dt.
DT_TOLERANCE = 1e-6
#: The S-N and margin options with the fatigue node's defaults and ranges (FATIGUE_SCHEMA).
SN_OPTIONS = {'sn_extension': '--sn-extension', 'knee_cycles': '--knee-cycles',
              'stress_concentration': '--stress-concentration', 'n_ref': '--n-ref'}
_DEFAULTS = {k: FATIGUE_SCHEMA[k].default for k in SN_OPTIONS}


def check_sn_options(sn_extension=_DEFAULTS['sn_extension'],
                     knee_cycles=_DEFAULTS['knee_cycles'],
                     stress_concentration=_DEFAULTS['stress_concentration'],
                     n_ref=_DEFAULTS['n_ref']) -> dict:
    """The S-N options checked against the fatigue node's ranges (FATIGUE_SCHEMA), or a
    ParameterError naming the option (``--knee-cycles``...).
    """
    given = {'sn_extension': sn_extension, 'knee_cycles': knee_cycles,
             'stress_concentration': stress_concentration, 'n_ref': n_ref}
    return {k: FATIGUE_SCHEMA[k].check(opt, given[k]) for k, opt in SN_OPTIONS.items()}


def add_arguments(parser) -> None:
    parser.add_argument('csv', metavar='STRESS.csv', help='CSV with a header row, stress in MPa')
    parser.add_argument('--column', metavar='NAME', help='stress column (default: the only '
                        'non-time column)')
    parser.add_argument('--dt', type=float, metavar='S', help='time step in s, > 0 (default: '
                        'from a t/time column)')
    parser.add_argument('--block-size', type=int, default=65536, metavar='N',
                        help='rows read and counted per block, >= 1 (default 65536); bounds '
                             'the memory; the result does not depend on it (bit for bit)')
    parser.add_argument('--material', default=DEFAULT_MATERIAL, metavar='NAME|FILE',
                        help=f'bundled material or YAML file (default {DEFAULT_MATERIAL})')
    parser.add_argument('--mean-stress', default='goodman', choices=MEAN_STRESS_METHODS,
                        help='mean-stress correction (default goodman)')
    parser.add_argument('--sn-extension', default=_DEFAULTS['sn_extension'],
                        choices=SN_EXTENSIONS,
                        help='S-N curve below the knee: pure Basquin, endurance limit or '
                             f"Haibach's slope 2k-1 (default {_DEFAULTS['sn_extension']}, as "
                             'the fatigue node)')
    parser.add_argument('--knee-cycles', type=float, default=_DEFAULTS['knee_cycles'],
                        metavar='N', help='cycles N_e at the knee of the S-N curve, >= 1 '
                        f"(default {_DEFAULTS['knee_cycles']:g})")
    parser.add_argument('--stress-concentration', type=float,
                        default=_DEFAULTS['stress_concentration'], metavar='K',
                        help='stress-concentration factor: the local history is K times the '
                             "CSV's, 1 <= K <= 20 "
                             f"(default {_DEFAULTS['stress_concentration']:g})")
    parser.add_argument('--n-ref', type=float, default=_DEFAULTS['n_ref'], metavar='N',
                        help='reference cycles of the damage-equivalent amplitude S_eq, '
                             f"0 < N <= 1e30 (default {_DEFAULTS['n_ref']:g})")
    parser.add_argument('--residue', default='half', choices=RESIDUE_RULES,
                        help='residue at the end: ASTM half cycles or repeated history '
                             '(default half)')
    parser.add_argument('--cycles', action='store_true',
                        help='also output the cycle list (held in memory: not bounded by '
                             '--block-size)')
    parser.add_argument('--json', action='store_true', help='print one JSON object')


# --------------------------------------------------------------------------------------------
# Exact summation
# --------------------------------------------------------------------------------------------

class ExactSum:
    """The exact sum of floats added in any order and any grouping, rounded once at the end.

    Each finite value ``v = M 2^(e - 53)`` (``np.frexp``; ``M`` an integer of at most 53 bits)
    is added as the integer ``M`` to the bucket of its exponent ``e`` (Python integers, no
    overflow), so the state is the exact sum whatever the order; :meth:`value` rounds it once
    (Python's correctly rounded integer division). Equal to ``math.fsum`` of all the values.
    """

    _HALF = 26                      # M = hi 2^26 + lo: int64 sums of up to 2^36 values

    def __init__(self):
        self._buckets: dict = {}
        self._pos_inf = self._neg_inf = self._nan = False

    def add(self, values) -> None:
        """Add every element of ``values``."""
        v = np.asarray(values, dtype=float).ravel()
        if v.size == 0:
            return
        finite = np.isfinite(v)
        if not finite.all():
            bad = v[~finite]
            self._nan |= bool(np.isnan(bad).any())
            self._pos_inf |= bool((bad == math.inf).any())
            self._neg_inf |= bool((bad == -math.inf).any())
            v = v[finite]
        v = v[v != 0.0]
        if v.size == 0:
            return
        m, e = np.frexp(v)
        mant = np.ldexp(m, 53).astype(np.int64)                  # exact
        order = np.argsort(e, kind='stable')
        e, mant = e[order], mant[order]
        exps, starts = np.unique(e, return_index=True)
        hi = np.add.reduceat(mant >> self._HALF, starts)
        lo = np.add.reduceat(mant & ((1 << self._HALF) - 1), starts)
        buckets = self._buckets
        for ex, h, lw in zip(exps.tolist(), hi.tolist(), lo.tolist()):
            buckets[ex] = buckets.get(ex, 0) + (h << self._HALF) + lw

    def value(self) -> float:
        """The sum, correctly rounded (inf/nan as IEEE addition would give)."""
        if self._nan or (self._pos_inf and self._neg_inf):
            return math.nan
        if self._pos_inf:
            return math.inf
        if self._neg_inf:
            return -math.inf
        if not self._buckets:
            return 0.0
        emin = min(self._buckets)
        total = sum(m << (ex - emin) for ex, m in self._buckets.items())
        shift = emin - 53
        try:
            return float(total << shift) if shift >= 0 else total / (1 << -shift)
        except OverflowError:
            return math.inf if total > 0 else -math.inf


# --------------------------------------------------------------------------------------------
# Reading the CSV in blocks
# --------------------------------------------------------------------------------------------

class StressCSV:
    """A stress CSV read block by block (see the module docstring for the format).

    Parameters
    ----------
    path : str or Path
    column : str, optional
        The stress column [MPa]; default the only column that is not a time column.

    Attributes
    ----------
    header : list of str
    column : str
        The stress column.
    time_column : str or None
        The ``t``/``time``/``time_s`` column, if any.
    """

    def __init__(self, path, column: Optional[str] = None):
        self.path = Path(path)
        try:
            self._file = open(self.path, newline='', encoding='utf-8-sig')
        except FileNotFoundError:
            raise InputFileError(self.path, 'no such CSV file') from None
        except IsADirectoryError:
            raise InputFileError(self.path, 'is a directory, expected a CSV file') from None
        except OSError as exc:
            raise InputFileError(self.path, f'cannot read CSV ({exc.strerror})') from None
        try:
            self._reader = csv.reader(self._file)
            header = self._next_row()
            if header is None or not any(c.strip() for c in header):
                raise InputFileError(self.path, 'line 1: expected a header row naming the '
                                                'columns, got ' +
                                     ('an empty file' if header is None else 'a blank line'))
            self.header = [h.strip() for h in header]
            dup = sorted({h for h in self.header if self.header.count(h) > 1})
            if dup or '' in self.header:
                raise InputFileError(self.path, 'line 1: expected distinct, non-empty column '
                                                f'names, got {", ".join(self.header)}')
            self.time_column = next((h for h in self.header if h.lower() in TIME_COLUMNS),
                                    None)
            if column is None:
                others = [h for h in self.header if h != self.time_column]
                if len(others) != 1:
                    raise ParameterError('--column', 'the stress column to use (the CSV has ' +
                                         (', '.join(others) or 'no column besides the time '
                                          f'column {self.time_column}') + ')', None)
                column = others[0]
            if column not in self.header:
                raise ParameterError('--column', 'one of the CSV columns ' +
                                     ', '.join(self.header), column)
        except BaseException:
            self._file.close()
            raise
        self.column = column
        self._j = self.header.index(column)
        self._jt = (self.header.index(self.time_column)
                    if self.time_column and self.time_column != column else None)

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> 'StressCSV':
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _error(self, line: int, problem: str) -> InputFileError:
        return InputFileError(self.path, f'line {line}: {problem}')

    def _read(self, n: Optional[int]):
        """The next row (``n`` None; None at the end) or the next ``n`` rows (a list), with
        undecodable bytes and CSV syntax errors as one line naming the line.
        """
        try:
            if n is None:
                return next(self._reader, None)
            return list(itertools.islice(self._reader, n))
        except UnicodeDecodeError as exc:
            raise self._error(self._reader.line_num + 1,
                              f'not text (byte 0x{exc.object[exc.start]:02x} is not UTF-8); '
                              'expected a CSV text file') from None
        except csv.Error as exc:
            raise self._error(self._reader.line_num, f'{exc}; expected a CSV text file') \
                from None

    def _next_row(self):
        return self._read(None)

    def _rows(self, n: int) -> Tuple[int, List[list]]:
        """The next ``n`` rows and the line number of the first."""
        first = self._reader.line_num + 1
        rows = self._read(n)
        if rows and self._reader.line_num != first + len(rows) - 1:
            raise self._error(first, 'a quoted field spans lines; expected one row per line')
        return first, rows

    def blocks(self, block_size: int) -> Iterator[Tuple[int, np.ndarray, Optional[np.ndarray]]]:
        """Yield ``(first line number, stress [MPa], time [s] or None)`` per block of at most
        ``block_size`` rows; raise InputFileError naming the line of a bad row.
        """
        ncol = len(self.header)
        blank_line = None                  # first of the blank lines seen after the last row
        any_row = False
        while True:
            first, rows = self._rows(block_size)
            if not rows:
                break
            # (a one-column file's blank line may be read as one field of spaces)
            bad = [i for i, r in enumerate(rows)
                   if len(r) != ncol or (ncol == 1 and not r[0].strip())]
            if bad or blank_line is not None:
                # blank rows: allowed only at the end of the file
                blank = [not any(c.strip() for c in r) for r in rows]
                if blank_line is not None and not all(blank):
                    raise self._blank(blank_line, ncol)
                if bad:
                    i = bad[0]
                    if blank[i]:
                        nxt = next((k for k in range(i, len(rows)) if not blank[k]), None)
                        if nxt is not None:
                            raise self._blank(first + i, ncol)
                        if blank_line is None:
                            blank_line = first + i
                        rows = rows[:i]
                    else:
                        raise self._error(first + i, f'expected {self._values()}, got '
                                                     f'{len(rows[i])}')
                else:
                    rows = []
            if not rows:
                continue
            any_row = True
            s = self._numbers(rows, self._j, first)
            t = self._numbers(rows, self._jt, first) if self._jt is not None else None
            yield first, s, t
        if not any_row:
            raise InputFileError(self.path, 'expected at least one data row after the header')

    def _values(self) -> str:
        n = len(self.header)
        return f'{n} value{"s" if n != 1 else ""} ({", ".join(self.header)})'

    def _blank(self, line: int, ncol: int) -> InputFileError:
        return self._error(line, f'blank line between data rows; expected {self._values()}')

    def _numbers(self, rows: List[list], j: int, first: int) -> np.ndarray:
        cells = [r[j] for r in rows]
        try:
            x = np.fromiter(map(float, cells), dtype=float, count=len(cells))
        except ValueError:
            for i, c in enumerate(cells):
                try:
                    float(c)
                except ValueError:
                    if '\x00' in c:
                        raise self._error(first + i, 'a NUL byte; expected a CSV text '
                                                     'file') from None
                    raise self._error(first + i, f'column {self.header[j]!r}: expected a '
                                                 f'number, got {c!r}') from None
            raise
        finite = np.isfinite(x)
        if not finite.all():
            i = int(np.argmin(finite))
            raise self._error(first + i, f'column {self.header[j]!r}: expected a finite '
                                         f'number, got {cells[i].strip()!r}')
        return x


# --------------------------------------------------------------------------------------------
# The analysis
# --------------------------------------------------------------------------------------------

def _finite_or_none(x):
    if x is None:
        return None
    return float(x) if math.isfinite(x) else None


class DamageAnalysis:
    """Rainflow, Miner damage, static check and Dirlik of a stress stream fed in blocks.

    Parameters
    ----------
    dt : float or None
        Time step [s]; None: from the time values given to :meth:`add` (median of the first
        :data:`DT_HEAD_ROWS` - 1 steps).
    material, mean_stress, residue : str
        As the command's options.
    keep_cycles : bool
        Keep the cycle list for :meth:`result` (memory grows with the history).
    path : str or Path, optional
        The CSV, for messages.
    sn_extension : {'none', 'endurance_limit', 'haibach'}
        S-N curve below the knee (as the fatigue node's ``sn_extension``).
    knee_cycles : float
        Cycles ``N_e`` at the knee [cycles], >= 1.
    stress_concentration : float
        Factor ``K`` (1 to 20): the local stress is ``K`` times the one fed to :meth:`add`
        (everything, the peak and the PSD included, is computed on the local stress).
    n_ref : float
        Reference cycles of the damage-equivalent amplitude ``S_eq`` [cycles].
    """

    def __init__(self, dt: Optional[float] = None, material: str = DEFAULT_MATERIAL,
                 mean_stress: str = 'goodman', residue: str = 'half',
                 keep_cycles: bool = False, path=None,
                 sn_extension: str = _DEFAULTS['sn_extension'],
                 knee_cycles: float = _DEFAULTS['knee_cycles'],
                 stress_concentration: float = _DEFAULTS['stress_concentration'],
                 n_ref: float = _DEFAULTS['n_ref']):
        if dt is not None and not (math.isfinite(dt) and dt > 0):
            raise ParameterError('--dt', 'a positive time step in s', dt)
        if residue not in RESIDUE_RULES:
            raise ParameterError('--residue', 'one of ' + ', '.join(RESIDUE_RULES), residue)
        o = check_sn_options(sn_extension, knee_cycles, stress_concentration, n_ref)
        self.mat = load_material(material, param='--material')
        self.sn = SNCurve(self.mat, mean_stress, o['sn_extension'], o['knee_cycles'])
        self.kt = o['stress_concentration']
        self.n_ref = o['n_ref']
        self.mean_stress, self.residue, self.keep = mean_stress, residue, keep_cycles
        self.path = path
        self.dt = dt
        self.dt_from_time = dt is None
        self.n = 0
        self.rf = StreamingRainflow()
        self.damage_sum = ExactSum()
        self.full = 0.0
        self.half = 0.0
        self.cycle_rows = 0
        self.peak = 0.0                     # max |stress| [MPa]
        self.peak_line: Optional[int] = None
        self.max_sar = 0.0                  # max corrected amplitude [Pa]
        self._cycles: list = []
        self._t_head: list = []             # (line, t) before dt is known
        self._t_last: Optional[float] = None
        self._welch: Optional[StreamingWelch] = None
        self._welch_off = False
        self._wbuf: list = []
        self._wbuf_rows = 0

    # -- feeding ----------------------------------------------------------------------------
    def add(self, stress_mpa: np.ndarray, t: Optional[np.ndarray] = None,
            first_line: Optional[int] = None) -> None:
        """Add the next samples (stress [MPa], before the stress concentration; their time
        [s] when dt comes from it).
        """
        s_mpa = np.asarray(stress_mpa, dtype=float)
        if self.kt != 1.0:
            s_mpa = self.kt * s_mpa                 # the local stress
        if s_mpa.size == 0:
            return
        a = np.abs(s_mpa)
        k = int(np.argmax(a))
        if a[k] > self.peak or self.peak_line is None:
            self.peak = float(a[k])
            self.peak_line = (first_line + k) if first_line is not None else self.n + k
        if self.dt_from_time:
            if t is None:
                raise ParameterError('--dt', 'a time step in s (the CSV has no t/time column)',
                                     None)
            self._times(np.asarray(t, dtype=float), first_line)
        s = s_mpa * MPA
        self.n += s.size
        cyc = self.rf.process(s)
        if self.residue == 'repeat':
            cyc = cyc[cyc[:, 2] == 1.0]     # one repetition: full cycles only, then finish()
        self._account(cyc)
        self._wbuf.append(s)
        self._wbuf_rows += s.size
        self._feed_welch(final=False)

    def _times(self, t: np.ndarray, first_line: Optional[int]) -> None:
        line0 = first_line if first_line is not None else self.n
        if self.dt is None:
            self._t_head.extend(zip(range(line0, line0 + t.size), t.tolist()))
            if len(self._t_head) >= DT_HEAD_ROWS:
                self._settle_dt()
            return
        self._check_steps(t, line0)

    def _settle_dt(self) -> None:
        head = self._t_head
        self._t_head = []
        lines = [h[0] for h in head]
        t = np.array([h[1] for h in head])
        if t.size < 2:
            raise ParameterError('--dt', 'a time step in s (the time column has one sample)',
                                 None)
        steps = np.diff(t[:DT_HEAD_ROWS])
        self.dt = float(np.median(steps))
        if not (self.dt > 0 and math.isfinite(self.dt)):
            raise InputFileError(self.path or 'time', 'the time column is not increasing; '
                                 'resample or give --dt')
        self._t_last = None
        self._check_steps(t, lines[0])

    def _check_steps(self, t: np.ndarray, line0: int) -> None:
        ts = t if self._t_last is None else np.concatenate(([self._t_last], t))
        off = 0 if self._t_last is None else 1
        d = np.diff(ts)
        bad = np.flatnonzero(~(np.abs(d - self.dt) <= DT_TOLERANCE * self.dt))
        if bad.size:
            i = int(bad[0])
            line = line0 + i + 1 - off
            raise InputFileError(self.path or 'time', f'line {line}: time step {d[i]:.9g} s, '
                                 f'expected {self.dt:.9g} s (the time column is not uniformly '
                                 'increasing; resample or give --dt)')
        self._t_last = float(ts[-1])

    def _account(self, cyc: np.ndarray) -> None:
        if cyc.shape[0] == 0:
            return
        self.damage_sum.add(self.sn.cycle_damage(cyc))
        sar = self.sn.equivalent_amplitude(0.5 * cyc[:, 0], cyc[:, 1])
        self.max_sar = max(self.max_sar, float(np.max(sar)))
        full = cyc[:, 2] == 1.0
        self.full += float(np.count_nonzero(full))
        self.half += float(np.count_nonzero(~full))
        self.cycle_rows += cyc.shape[0]
        if self.keep:
            self._cycles.append(cyc[:, :5].copy())

    def _feed_welch(self, final: bool) -> None:
        if self._welch is None and not self._welch_off:
            if self.dt is None or (self._wbuf_rows < 1024 and not final):
                return
            n = self._wbuf_rows                 # all samples so far (none fed yet)
            nperseg = 1 << min(10, int(math.log2(n))) if n >= 8 else 0
            if not nperseg:
                self._welch_off = True
                self._wbuf, self._wbuf_rows = [], 0
                return
            self._welch = StreamingWelch(1, 1.0 / self.dt, nperseg)
        if self._welch is None:
            self._wbuf, self._wbuf_rows = [], 0
            return
        if self._wbuf_rows < WELCH_FEED_ROWS and not final:
            return
        buf = np.concatenate(self._wbuf) if len(self._wbuf) > 1 else self._wbuf[0]
        a = 0
        while buf.size - a >= WELCH_FEED_ROWS:
            self._welch.process(buf[a:a + WELCH_FEED_ROWS, None])
            a += WELCH_FEED_ROWS
        if final and buf.size > a:
            self._welch.process(buf[a:, None])
            a = buf.size
        rest = buf[a:]
        self._wbuf = [rest] if rest.size else []
        self._wbuf_rows = rest.size

    # -- result -----------------------------------------------------------------------------
    def result(self) -> dict:
        """End the stream; the result dict (the command's JSON, without ``column``)."""
        if self.n == 0:
            raise InputFileError(self.path or 'stress', 'expected at least one sample')
        if self.dt is None:
            self._settle_dt()
        self._account(self.rf.finish(self.residue))
        self._feed_welch(final=True)
        D = self.damage_sum.value()
        T = self.n * self.dt
        Su = self.mat.ultimate_strength / MPA
        Sy = None if self.mat.yield_strength is None else self.mat.yield_strength / MPA
        reasons = []
        if self.peak >= Su:
            where = 'line' if self.path is not None else 'sample'
            reasons.append(f'peak |stress| {self.peak:.6g} MPa at {where} {self.peak_line} >= '
                           f'ultimate strength {Su:.6g} MPa')
        if math.isinf(self.max_sar):
            reasons.append(f'mean-stress corrected amplitude ({self.mean_stress}) infinite: '
                           f'a cycle\'s mean reaches the ultimate strength {Su:.6g} MPa')
        elif self.max_sar / MPA >= Su:
            reasons.append(f'mean-stress corrected amplitude ({self.mean_stress}) '
                           f'{self.max_sar / MPA:.6g} MPa >= ultimate strength {Su:.6g} MPa')
        static = bool(reasons)
        life = life_from_damage(math.inf if static else D, T)
        sn = self.sn
        knee = sn.knee_amplitude
        if static:
            text = f"static failure: {'; '.join(reasons)} (life 0)"
        else:
            text = margins.verdict(sn, D, self.max_sar, life['life_hours'])
        out = {
            'damage': _finite_or_none(D),
            'life_repetitions': _finite_or_none(life['life_repetitions']),
            'life_hours': _finite_or_none(life['life_hours']),
            'dirlik_damage': None, 'narrow_band_damage': None, 'rainflow_to_dirlik': None,
            'spectral_note': 'not applicable: fewer than 8 samples',
            'samples': self.n, 'dt': self.dt, 'duration_s': T, 'material': self.mat.name,
            'mean_stress': self.mean_stress, 'residue': self.residue,
            'cycle_count': self.cycle_rows, 'full_cycles': self.full,
            'half_cycles': self.half,
            'peak_stress_mpa': self.peak, 'peak_line': self.peak_line,
            'max_equivalent_amplitude_mpa': _finite_or_none(self.max_sar / MPA),
            'ultimate_strength_mpa': Su, 'yield_strength_mpa': Sy,
            'static_failure': static,
            'static_failure_reason': '; '.join(reasons) if reasons else None,
            'yield_exceeded': None if Sy is None else bool(self.peak >= Sy),
            'sn_extension': sn.extension, 'knee_cycles': sn.knee_cycles,
            'stress_concentration': self.kt,
            'equivalent_amplitude': _finite_or_none(
                margins.equivalent_amplitude_of_damage(sn, D, self.n_ref) / MPA),
            'n_ref': self.n_ref,
            'max_amplitude': _finite_or_none(self.max_sar / MPA),
            'knee_amplitude': knee / MPA,
            'margin': _finite_or_none(margins.margin_of(knee, self.max_sar)),
            'sn_extrapolated': margins.sn_extrapolated(sn, self.max_sar),
            'verdict': text,
        }
        w = self._welch
        if w is not None and w.psd() is not None:
            f, G, mean = w.frequencies, w.psd()[:, 0], float(w.mean()[0])
            sc = spectral_cross_check(f, G, T, self.mat, mean)
            out.update(sc)
            dd = sc['dirlik_damage']
            out['dirlik_damage'] = _finite_or_none(dd)
            out['narrow_band_damage'] = _finite_or_none(sc['narrow_band_damage'])
            out['rainflow_to_dirlik'] = _finite_or_none(D / dd) if dd else None
        elif w is not None:
            out['spectral_note'] = 'not applicable: shorter than one Welch segment'
        if self.keep:
            cycles = np.vstack(self._cycles) if self._cycles else np.zeros((0, 5))
            order = np.lexsort((cycles[:, 4], cycles[:, 3]))
            out['cycles'] = [[r / MPA, m / MPA, c] for r, m, c in
                             cycles[order, :3].tolist()]
        return out


def _check_block_size(block_size) -> None:
    if isinstance(block_size, bool) or not isinstance(block_size, int) or block_size < 1:
        raise ParameterError('--block-size', 'an integer >= 1', block_size)


def analyse(stress_mpa, dt, block_size=65536, material=DEFAULT_MATERIAL,
            mean_stress='goodman', residue='half', keep_cycles=True, **sn_options) -> dict:
    """Damage, cycles and lives of a stress history (MPa, an array) sampled every ``dt`` s;
    ``sn_options``: ``sn_extension``, ``knee_cycles``, ``stress_concentration``, ``n_ref``
    (:class:`DamageAnalysis`).
    """
    _check_block_size(block_size)
    if not (dt is not None and math.isfinite(dt) and dt > 0):
        raise ParameterError('--dt', 'a positive time step in s', dt)
    an = DamageAnalysis(dt, material, mean_stress, residue, keep_cycles, **sn_options)
    s = np.asarray(stress_mpa, dtype=float).reshape(-1)
    for a in range(0, s.size, block_size):
        an.add(s[a:a + block_size])
    return an.result()


def analyse_csv(path, column=None, dt=None, block_size=65536, material=DEFAULT_MATERIAL,
                mean_stress='goodman', residue='half', keep_cycles=False,
                **sn_options) -> dict:
    """:func:`analyse` of a stress CSV read in blocks of ``block_size`` rows."""
    _check_block_size(block_size)
    an = DamageAnalysis(dt, material, mean_stress, residue, keep_cycles, path, **sn_options)
    with StressCSV(path, column) as src:
        if dt is None and src.time_column is None:
            raise ParameterError('--dt', 'a time step in s (the CSV has no t/time column)',
                                 None)
        if dt is None and src.time_column == src.column:
            raise ParameterError('--dt', 'a time step in s (the stress column is the time '
                                 'column)', None)
        for first, s, t in src.blocks(block_size):
            an.add(s, t if dt is None else None, first)
        out = an.result()
        out['column'] = src.column
    return out


def _num(x, unit='') -> str:
    if x is None:
        return 'n/a'
    return f'{x:.4g}{unit}'


def margin_lines(out: dict) -> List[str]:
    """The S-N curve, ``S_eq``, the largest amplitude, the margin and the verdict in words
    (text output; no ``None``, no bare ``inf``).
    """
    ext = {'none': 'Basquin extrapolated below it', 'endurance_limit':
           'no damage below it (endurance limit)',
           'haibach': "Haibach's slope 2k-1 below it"}[out['sn_extension']]
    if out['equivalent_amplitude'] is None:
        seq = 'infinite (static failure)'
    elif out['damage'] == 0.0:
        seq = '0 MPa (no damage)'
    else:
        seq = f"{out['equivalent_amplitude']:.4g} MPa"
    if out['max_amplitude'] is None:
        smax, margin = 'infinite (a mean at or above the strength)', '0'
    elif out['margin'] is None:
        smax, margin = '0 MPa (no cycle amplitude)', 'infinite (no cycle amplitude)'
    else:
        smax, margin = f"{out['max_amplitude']:.4g} MPa", f"{out['margin']:.4g}"
    return [f"S-N curve: knee {out['knee_amplitude']:.4g} MPa at {out['knee_cycles']:.4g} "
            f"cycles, {ext}; stress concentration "
            f"{out['stress_concentration']:g}",
            f"equivalent amplitude S_eq {seq} at n_ref {out['n_ref']:.4g} cycles; largest "
            f"corrected amplitude {smax}; margin (knee / largest) {margin}",
            f"verdict: {out['verdict']}"]


def run(args) -> int:
    out = analyse_csv(args.csv, args.column, args.dt, args.block_size, args.material,
                      args.mean_stress, args.residue, keep_cycles=args.cycles,
                      sn_extension=args.sn_extension, knee_cycles=args.knee_cycles,
                      stress_concentration=args.stress_concentration, n_ref=args.n_ref)
    if args.json:
        print(json.dumps(out))
        return 0
    if out['static_failure']:
        life = '0 (static failure)'
    elif out['life_repetitions'] is None:
        life = 'no damage (infinite)'
    else:
        life = f"{out['life_repetitions']:.4g} repetitions = {out['life_hours']:.4g} h"
    print(f"{args.csv} [{out['column']}]: {out['samples']} samples, dt {out['dt']:g} s, "
          f"{out['cycle_count']} cycles ({out['full_cycles']:g} full, "
          f"{out['half_cycles']:g} half), {out['material']}, {out['mean_stress']}")
    print(f"damage {'infinite' if out['damage'] is None else _num(out['damage'])}, "
          f"life {life}")
    for line in margin_lines(out):
        print(line)
    spectral = ', '.join(
        [f"Dirlik {_num(out['dirlik_damage'])}"] * (out['dirlik_damage'] is not None) +
        [f"narrow band {_num(out['narrow_band_damage'])}"] *
        (out['narrow_band_damage'] is not None) +
        [out['spectral_note']] * (out['spectral_note'] is not None))
    print(f"spectral cross-check: {spectral}")
    print(f"peak |stress| {out['peak_stress_mpa']:.6g} MPa (line {out['peak_line']}), "
          f"ultimate strength {out['ultimate_strength_mpa']:.6g} MPa" +
          ('' if out['yield_exceeded'] is None else
           f", yield {out['yield_strength_mpa']:.6g} MPa "
           f"{'exceeded' if out['yield_exceeded'] else 'not exceeded'}"))
    if out['static_failure']:
        print(f"STATIC FAILURE: {out['static_failure_reason']}")
    if args.cycles:
        print('range_MPa,mean_MPa,count')
        for r, m, c in out['cycles']:
            print(f'{r:.9g},{m:.9g},{c:g}')
    return 0
