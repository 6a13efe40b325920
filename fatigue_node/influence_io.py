"""Read and write unit-load influence matrices exported from any FE tool (pure numpy).

An influence matrix holds, for each probe ``p`` and plane-stress component ``c`` (``sxx``,
``syy``, ``sxy`` at the probe's surface, component frame), the stress in Pa caused by a unit
force (1 N) on force channel ``j`` (``fx_<m>``, ``fy_<m>``, ``fz_<m>``: force the mount ``m``
applies on the component, component frame x forward, y left, z up). Run one static unit-load
case per channel in your FE tool (inertia relief or an equivalent free-body treatment) and
export the probe stresses. Two formats (``docs/stress.md`` has examples):

CSV (``.csv``)
    Lines starting with ``#`` are comments. The first other line is the header:
    ``probe,component,x,y,<channel 1>,<channel 2>,...``. ``probe`` is the probe id (any text
    without a comma), ``component`` one of ``sxx, syy, sxy``, ``x`` and ``y`` the probe
    position in m relative to the component CG (may be empty, and the two columns may be left
    out altogether), then one column per force channel with the stress in Pa per N. Every
    probe has exactly one row per component; x, y must agree between a probe's rows.

NPZ (``.npz``, ``numpy.savez``; read with ``allow_pickle=False``)
    ``H`` float (P, 3, F) Pa/N; ``probe_names`` str (P,); ``force_channels`` str (F,);
    ``components`` str (3,) naming axis 1 (any order of ``sxx, syy, sxy``); optional
    ``probe_xy`` float (P, 2) m; optional ``format_version`` int (1).

Column (channel) order is free: :func:`fatigue_node.stress_sources.stress_model_from_params` maps
columns to the mounts by name, and ignores channels it does not use.
"""
from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence, Tuple

import numpy as np

from msg_tools.errors import InputFileError, ParameterError

from .stress import STRESS_COMPONENTS
from .table_io import component_order, load_npz, parse_float, read_by_suffix, read_csv_records

__all__ = ['InfluenceMatrix', 'read_influence', 'write_influence', 'FORMAT_VERSION']

FORMAT_VERSION = 1


@dataclass(frozen=True)
class InfluenceMatrix:
    """Unit-load influence matrix.

    Attributes
    ----------
    H : ndarray (P, 3, F)
        Pa/N, axis 1 ordered ``sxx, syy, sxy``.
    probe_names : tuple of str (P,)
    force_channels : tuple of str (F,)
    probe_xy : ndarray (P, 2)
        m, NaN where unknown.
    """

    H: np.ndarray
    probe_names: Tuple[str, ...]
    force_channels: Tuple[str, ...]
    probe_xy: np.ndarray


def _check(path, H, probe_names, force_channels, probe_xy) -> InfluenceMatrix:
    H = np.asarray(H, dtype=float)
    if H.ndim != 3 or H.shape[1] != 3:
        raise InputFileError(path, f'H: expected shape (P, 3, F), got {H.shape}')
    P, _, F = H.shape
    probe_names = tuple(str(p) for p in probe_names)
    force_channels = tuple(str(c) for c in force_channels)
    if len(probe_names) != P or len(set(probe_names)) != P:
        raise InputFileError(path, f'expected {P} unique probe ids, got {len(set(probe_names))}')
    if len(force_channels) != F or len(set(force_channels)) != F or F == 0:
        raise InputFileError(path, f'expected {F} unique force channel names')
    if not np.all(np.isfinite(H)):
        raise InputFileError(path, 'influence coefficients must be finite numbers (Pa/N)')
    probe_xy = (np.full((P, 2), np.nan) if probe_xy is None
                else np.asarray(probe_xy, dtype=float))
    if probe_xy.shape != (P, 2):
        raise InputFileError(path, f'probe_xy: expected shape ({P}, 2), got {probe_xy.shape}')
    return InfluenceMatrix(H, probe_names, force_channels, probe_xy)


def write_influence(path, H, probe_names: Sequence[str], force_channels: Sequence[str],
                    probe_xy=None) -> Path:
    """Write an influence matrix as CSV or NPZ (chosen by the suffix of ``path``).

    Parameters
    ----------
    path : str or Path
        ``*.csv`` or ``*.npz``.
    H : array_like (P, 3, F)
        Pa/N, axis 1 ``sxx, syy, sxy``.
    probe_names, force_channels : sequences of str
    probe_xy : array_like (P, 2), optional
        m.
    """
    path = Path(path)
    m = _check(path, H, probe_names, force_channels, probe_xy)
    for name in m.probe_names + m.force_channels:
        if ',' in name or '\n' in name:
            raise ParameterError('probe_names/force_channels', 'names without commas', name)
    suffix = path.suffix.lower()
    if suffix == '.npz':
        with open(path, 'wb') as fh:
            np.savez(fh, H=m.H, probe_names=np.array(m.probe_names),
                     force_channels=np.array(m.force_channels),
                     components=np.array(STRESS_COMPONENTS), probe_xy=m.probe_xy,
                     format_version=np.array(FORMAT_VERSION))
    elif suffix == '.csv':
        with open(path, 'w', newline='') as fh:
            fh.write(f'# suspension_fatigue influence matrix, format {FORMAT_VERSION}: stress '
                     'in Pa per N of force channel; x, y in m from the component CG\n')
            w = csv.writer(fh, lineterminator='\n')
            w.writerow(['probe', 'component', 'x', 'y'] + list(m.force_channels))
            for p, name in enumerate(m.probe_names):
                xy = ['' if np.isnan(v) else repr(float(v)) for v in m.probe_xy[p]]
                for c, comp in enumerate(STRESS_COMPONENTS):
                    w.writerow([name, comp] + xy + [repr(float(v)) for v in m.H[p, c]])
    else:
        raise ParameterError('path', 'a file name ending in .csv or .npz', str(path))
    return path


def _read_npz(path: Path) -> InfluenceMatrix:
    data = load_npz(path, ('H', 'probe_names', 'force_channels', 'components'),
                    'H, probe_names, force_channels, components[, probe_xy]', FORMAT_VERSION)
    order = component_order(path, data['components'])
    H = np.asarray(data['H'])
    if H.ndim != 3 or H.shape[1] != 3:
        raise InputFileError(path, f'H: expected shape (P, 3, F), got {H.shape}')
    H = H[:, order, :]
    return _check(path, H, data['probe_names'], data['force_channels'],
                  data['probe_xy'] if 'probe_xy' in data else None)


def _read_csv(path: Path) -> InfluenceMatrix:
    header, records = read_csv_records(path, ('probe', 'component'))
    has_xy = header[2:4] == ['x', 'y']
    first = 4 if has_xy else 2
    channels = header[first:]
    if not channels:
        raise InputFileError(path, 'no force channel columns after probe,component[,x,y]')
    probes, values, xy = [], {}, {}
    for lineno, row in records:
        name, comp = row[0], row[1]
        if comp not in STRESS_COMPONENTS:
            raise InputFileError(path, f'line {lineno}: component must be sxx, syy or sxy, '
                                       f'got {comp!r}')
        if name not in values:
            probes.append(name)
            values[name] = {}
        if comp in values[name]:
            raise InputFileError(path, f'line {lineno}: probe {name!r} {comp} given twice')
        values[name][comp] = [parse_float(path, v, f'line {lineno} column {channels[k]}')
                              for k, v in enumerate(row[first:])]
        if has_xy:
            p_xy = tuple(np.nan if v == '' else parse_float(path, v, f'line {lineno} x/y')
                         for v in row[2:4])
            if name in xy and not np.array_equal(np.array(xy[name]), np.array(p_xy),
                                                 equal_nan=True):
                raise InputFileError(path, f'line {lineno}: probe {name!r} x, y differ '
                                           'between its rows')
            xy[name] = p_xy
    if not probes:
        raise InputFileError(path, 'no data rows')
    for name in probes:
        missing = [c for c in STRESS_COMPONENTS if c not in values[name]]
        if missing:
            raise InputFileError(path, f'probe {name!r}: missing rows for {missing}')
    H = np.array([[values[n][c] for c in STRESS_COMPONENTS] for n in probes])
    probe_xy = np.array([xy[n] for n in probes]) if has_xy else None
    return _check(path, H, probes, channels, probe_xy)


def read_influence(path) -> InfluenceMatrix:
    """Read an influence matrix from ``*.csv`` or ``*.npz`` (formats in the module docstring).

    Raises
    ------
    InputFileError
        Missing, unreadable or malformed file (the message names the line or array).
    """
    return read_by_suffix(path, 'influence', _read_npz, _read_csv)
