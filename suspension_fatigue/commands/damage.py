"""Fatigue damage of a measured stress history (CSV, MPa): rainflow + Miner + Dirlik.

The CSV has a header row; the stress column is in MPa (``--column``, default the only column
that is not ``t``/``time``). The time step comes from ``--dt`` or from a ``t``/``time`` column
(s). The history is streamed through the same counter the fatigue node uses, in blocks of
``--block-size`` samples (the result does not depend on it).

Output (``--json``): ``{"damage": D, "cycles": [[range_MPa, mean_MPa, count], ...],
"life_repetitions": 1/D, "life_hours": ..., "dirlik_damage": ..., ...}``; an infinite life
(no damage) is ``null``.
"""
from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np

from fatigue_node.materials import DEFAULT_MATERIAL, load_material
from fatigue_node.miner import life_from_damage
from fatigue_node.rainflow import RESIDUE_RULES, StreamingRainflow
from fatigue_node.sn import MEAN_STRESS_METHODS, SNCurve
from fatigue_node.spectral import StreamingWelch, dirlik_damage, narrow_band_damage
from msg_tools.errors import InputFileError, ParameterError

NAME = 'damage'
HELP = 'fatigue damage and life of a stress history CSV (MPa): rainflow, Miner, Dirlik'
ORDER = 50

MPA = 1e6
TIME_COLUMNS = ('t', 'time', 'time_s')


def add_arguments(parser) -> None:
    parser.add_argument('csv', metavar='STRESS.csv', help='CSV with a header row, stress in MPa')
    parser.add_argument('--column', metavar='NAME', help='stress column (default: the only '
                        'non-time column)')
    parser.add_argument('--dt', type=float, metavar='S', help='time step in s (default: from '
                        'a t/time column)')
    parser.add_argument('--block-size', type=int, default=65536, metavar='N',
                        help='samples per streamed block (default 65536)')
    parser.add_argument('--material', default=DEFAULT_MATERIAL, metavar='NAME|FILE',
                        help=f'bundled material or YAML file (default {DEFAULT_MATERIAL})')
    parser.add_argument('--mean-stress', default='goodman', choices=MEAN_STRESS_METHODS,
                        help='mean-stress correction (default goodman)')
    parser.add_argument('--residue', default='half', choices=RESIDUE_RULES,
                        help='residue at the end: ASTM half cycles or repeated history '
                             '(default half)')
    parser.add_argument('--json', action='store_true', help='print one JSON object')


def read_stress_csv(path, column=None):
    """``(stress MPa (n,), time s (n,) or None, column name)`` from a CSV with a header."""
    path = Path(path)
    try:
        with open(path, newline='') as f:
            rows = list(csv.reader(f))
    except FileNotFoundError:
        raise InputFileError(path, 'no such CSV file') from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputFileError(path, f'cannot read CSV ({exc})') from None
    rows = [r for r in rows if r and any(c.strip() for c in r)]
    if len(rows) < 2:
        raise InputFileError(path, 'expected a header row and at least one data row')
    header = [h.strip() for h in rows[0]]
    tcol = next((h for h in header if h.lower() in TIME_COLUMNS), None)
    if column is None:
        others = [h for h in header if h != tcol]
        if len(others) != 1:
            raise ParameterError('--column', 'the stress column to use (the CSV has ' +
                                 ', '.join(others) + ')', None)
        column = others[0]
    if column not in header:
        raise ParameterError('--column', 'one of the CSV columns ' + ', '.join(header), column)

    def col(name):
        j = header.index(name)
        out = np.empty(len(rows) - 1)
        for i, r in enumerate(rows[1:]):
            try:
                out[i] = float(r[j])
            except (IndexError, ValueError):
                raise InputFileError(path, f'row {i + 2}, column {name!r}: expected a number, '
                                           f'got {r[j] if j < len(r) else "nothing"!r}') from None
            if not math.isfinite(out[i]):
                raise InputFileError(path, f'row {i + 2}, column {name!r}: expected a finite '
                                           f'number, got {r[j]!r}')
        return out

    return col(column), (col(tcol) if tcol and tcol != column else None), column


def _finite_or_none(x):
    if x is None:
        return None
    return float(x) if math.isfinite(x) else None


def analyse(stress_mpa, dt, block_size=65536, material=DEFAULT_MATERIAL,
            mean_stress='goodman', residue='half') -> dict:
    """Damage, cycles and lives of a stress history (MPa) sampled every ``dt`` s."""
    if block_size < 1:
        raise ParameterError('--block-size', 'an integer >= 1', block_size)
    if not (dt is not None and math.isfinite(dt) and dt > 0):
        raise ParameterError('--dt', 'a positive time step in s', dt)
    mat = load_material(material)
    sn = SNCurve(mat, mean_stress)
    s = np.asarray(stress_mpa, dtype=float) * MPA
    rf = StreamingRainflow()
    n = s.size
    nperseg = 1 << min(10, int(math.log2(n))) if n >= 8 else 0
    welch = StreamingWelch(1, 1.0 / dt, nperseg) if nperseg else None
    parts = []
    for a in range(0, n, block_size):
        parts.append(rf.process(s[a:a + block_size]))
        if welch is not None:
            welch.process(s[a:a + block_size, None])
    end = rf.finish(residue)
    if residue == 'repeat':
        parts = [c[c[:, 2] == 1.0] for c in parts]      # one repetition: full cycles only
    cycles = np.vstack(parts + [end])
    D = sn.damage(cycles)
    T = n * dt
    life = life_from_damage(D, T)
    dd = nb = None
    if welch is not None and welch.psd() is not None:
        f, G, mean = welch.frequencies, welch.psd()[:, 0], float(welch.mean()[0])
        dd = dirlik_damage(f, G, T, mat, mean)
        nb = narrow_band_damage(f, G, T, mat, mean)
    order = np.lexsort((cycles[:, 4], cycles[:, 3]))
    return {
        'damage': _finite_or_none(D),
        'cycles': [[r / MPA, m / MPA, c] for r, m, c in cycles[order, :3].tolist()],
        'life_repetitions': _finite_or_none(life['life_repetitions']),
        'life_hours': _finite_or_none(life['life_hours']),
        'dirlik_damage': dd,
        'narrow_band_damage': nb,
        'rainflow_to_dirlik': (D / dd) if dd else None,
        'samples': n, 'dt': dt, 'duration_s': T, 'material': mat.name,
        'mean_stress': mean_stress, 'residue': residue,
        'static_failure': math.isinf(D),
    }


def run(args) -> int:
    stress, t, column = read_stress_csv(args.csv, args.column)
    dt = args.dt
    if dt is None:
        if t is None or t.size < 2:
            raise ParameterError('--dt', 'a time step in s (the CSV has no t/time column)',
                                 None)
        d = np.diff(t)
        dt = float(np.median(d))
        if not dt > 0 or np.any(np.abs(d - dt) > 1e-6 * dt):
            raise InputFileError(args.csv, 'the time column is not uniformly increasing; '
                                           'resample or give --dt')
    out = analyse(stress, dt, args.block_size, args.material, args.mean_stress, args.residue)
    out['column'] = column
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"{args.csv} [{column}]: {out['samples']} samples, dt {dt:g} s, "
          f"{len(out['cycles'])} cycles, {out['material']}, {out['mean_stress']}")
    print(f"damage {out['damage']}, life {out['life_repetitions']} repetitions = "
          f"{out['life_hours']} h; Dirlik damage {out['dirlik_damage']}")
    return 0
