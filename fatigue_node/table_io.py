"""Shared file handling of the imported-FE readers (pure): influence matrices and modes.

:mod:`fatigue_node.influence_io` and :mod:`fatigue_node.modes_io` read the same two kinds of
file, a CSV with a fixed header start and one record per line, and an NPZ of named arrays
with a ``format_version`` and a ``components`` order of the stress components. What they share
lives here; every error is one :class:`~msg_tools.errors.InputFileError` line naming the file
and the line, column or array.
"""
from __future__ import annotations

import csv
from pathlib import Path
from typing import Callable, Dict, List, Sequence, Tuple

import numpy as np

from msg_tools.errors import InputFileError

from .stress import STRESS_COMPONENTS

__all__ = ['parse_float', 'read_csv_records', 'load_npz', 'component_order', 'read_by_suffix']


def parse_float(path, text: str, where: str) -> float:
    """``float(text)``, else an :class:`InputFileError` naming ``where`` (e.g. the line)."""
    try:
        return float(text)
    except ValueError:
        raise InputFileError(path, f'{where}: expected a number, got {text!r}') from None


def read_csv_records(path: Path, header_start: Sequence[str]
                     ) -> Tuple[List[str], List[Tuple[int, List[str]]]]:
    """Header and records of a CSV whose header starts with ``header_start``.

    Blank lines and ``#`` comments are skipped; fields are stripped. Returns the header and
    ``(line number, fields)`` per record, each record checked to have the header's length.
    """
    hint = ','.join(header_start)
    try:
        with open(path, newline='') as fh:
            lines = [(i + 1, ln) for i, ln in enumerate(fh)
                     if ln.strip() and not ln.lstrip().startswith('#')]
    except (OSError, UnicodeDecodeError) as exc:
        raise InputFileError(path, f'cannot read CSV ({exc})') from None
    if not lines:
        raise InputFileError(path, f'no header line ({hint},...)')
    rows = list(csv.reader([ln for _, ln in lines]))
    header = [h.strip() for h in rows[0]]
    n = len(header_start)
    if header[:n] != list(header_start):
        raise InputFileError(path, f'header must start with {hint}; got {header[:n]}')
    records = []
    for (lineno, _), row in zip(lines[1:], rows[1:]):
        row = [r.strip() for r in row]
        if len(row) != len(header):
            raise InputFileError(path, f'line {lineno}: expected {len(header)} fields, '
                                       f'got {len(row)}')
        records.append((lineno, row))
    return header, records


def load_npz(path: Path, required: Sequence[str], expected: str,
             format_version: int) -> Dict[str, np.ndarray]:
    """The arrays of an NPZ file (no pickles), with ``required`` present and the version checked.

    ``expected`` lists the arrays for the message of a missing one.
    """
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except (OSError, ValueError) as exc:
        raise InputFileError(path, f'not a readable NPZ file ({exc})') from None
    for key in required:
        if key not in data:
            raise InputFileError(path, f'missing array {key!r} (expected {expected})')
    version = int(data['format_version']) if 'format_version' in data else format_version
    if version != format_version:
        raise InputFileError(path, f'format_version {version} not supported '
                                   f'(expected {format_version})')
    return data


def component_order(path, components) -> List[int]:
    """Indices that put a file's ``components`` into :data:`STRESS_COMPONENTS` order."""
    comps = [str(c) for c in components]
    if sorted(comps) != sorted(STRESS_COMPONENTS):
        raise InputFileError(path, f'components: expected sxx, syy, sxy, got {comps}')
    return [comps.index(c) for c in STRESS_COMPONENTS]


def read_by_suffix(path, what: str, read_npz: Callable, read_csv: Callable):
    """Dispatch on ``*.npz`` / ``*.csv`` after checking the file exists (``what``: its kind)."""
    path = Path(path)
    if not path.is_file():
        raise InputFileError(path, f'no such {what} file')
    suffix = path.suffix.lower()
    if suffix == '.npz':
        return read_npz(path)
    if suffix == '.csv':
        return read_csv(path)
    raise InputFileError(path, f'expected a .csv or .npz {what} file')
