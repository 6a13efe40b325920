"""Read and write the elastic modes of a component exported from any FE tool (pure numpy).

With ``fatigue.stress_dynamics: modal`` and ``stress_source: influence_file`` the modal stress
model (:mod:`fatigue_node.modal_stress`) takes the component's modes from ``fatigue.modes_file``
beside the quasi-static influence matrix (:mod:`fatigue_node.influence_io`). Export the
**elastic modes of the free component** (free-free, rigid-body modes left out; they are the
component-on-mounts model's) up to a frequency well above the loading band, with, per mode:

* its natural frequency (Hz, > 0),
* its modal (generalised) mass ``phi^T M phi`` in kg for the shape as exported (1 for
  mass-normalised shapes, what most FE tools write),
* its displacement at each mount along each force channel's axis (``fx_<m>``: x at mount m,
  ...; m per unit modal coordinate; the average over the bolt-head area if the load is spread),
* its stresses ``sxx, syy, sxy`` at every probe of the influence matrix (Pa per unit modal
  coordinate, same probes, surfaces and frame as the influence matrix; no stress
  concentration: ``fatigue.stress_concentration`` applies to both).

Two formats (``docs/stress.md`` has an example):

CSV (``.csv``)
    Lines starting with ``#`` are comments. Header ``kind,name,component,<mode>,<mode>,...``
    (mode labels: any text). Rows: one ``frequency_hz`` and one ``modal_mass_kg`` row (name
    and component empty); one ``mount`` row per force channel (name = channel, component
    empty); one ``stress`` row per probe and component (name = probe, component = ``sxx``,
    ``syy`` or ``sxy``; all three per probe).

NPZ (``.npz``; read with ``allow_pickle=False``)
    ``frequencies_hz`` (K,), ``modal_masses_kg`` (K,), ``force_channels`` str (F,),
    ``mount_shapes`` (F, K), ``probe_names`` str (P,), ``components`` str (3,) naming axis 1 of
    ``stress_shapes`` (P, 3, K); optional ``mode_names`` str (K,), ``format_version`` (1).

:func:`read_modes` returns a mass-normalised :class:`~fatigue_node.modal_stress.ModalBasis`
(shapes divided by the square root of the modal mass).
"""
from __future__ import annotations

import csv
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from msg_tools.errors import InputFileError, ParameterError

from .modal_stress import ModalBasis
from .stress import STRESS_COMPONENTS
from .table_io import component_order, load_npz, parse_float, read_by_suffix, read_csv_records

__all__ = ['read_modes', 'write_modes', 'FORMAT_VERSION']

FORMAT_VERSION = 1
_KINDS = ('frequency_hz', 'modal_mass_kg', 'mount', 'stress')


def _basis(path, freqs, masses, mount_shapes, channels, stress_shapes, probes) -> ModalBasis:
    """Check the arrays (one InputFileError naming the field) and mass-normalise."""
    freqs = np.asarray(freqs, dtype=float)
    if freqs.ndim != 1 or freqs.size == 0:
        raise InputFileError(path, f'frequency_hz: expected one value per mode, got shape '
                                   f'{freqs.shape}')
    K = freqs.size
    if not np.all(np.isfinite(freqs)) or np.any(freqs <= 0):
        raise InputFileError(path, 'frequency_hz: expected positive finite frequencies in Hz '
                                   '(elastic modes only, no rigid-body modes)')
    masses = np.asarray(masses, dtype=float)
    if masses.shape != (K,):
        raise InputFileError(path, f'modal_mass_kg: expected {K} values, got shape '
                                   f'{masses.shape}')
    if not np.all(np.isfinite(masses)) or np.any(masses <= 0):
        raise InputFileError(path, 'modal_mass_kg: expected positive finite modal masses in kg')
    mount_shapes = np.asarray(mount_shapes, dtype=float)
    channels = tuple(str(c) for c in channels)
    if not channels or mount_shapes.shape != (len(channels), K):
        raise InputFileError(path, f'mount shapes: expected ({len(channels)}, {K}) values '
                                   f'(force channels x modes), got {mount_shapes.shape}')
    if len(set(channels)) != len(channels):
        raise InputFileError(path, 'mount: a force channel is given twice')
    if not np.all(np.isfinite(mount_shapes)):
        raise InputFileError(path, 'mount: expected finite displacements in m')
    stress_shapes = np.asarray(stress_shapes, dtype=float)
    probes = tuple(str(p) for p in probes)
    if not probes or stress_shapes.shape != (len(probes), 3, K):
        raise InputFileError(path, f'stress shapes: expected ({len(probes)}, 3, {K}) values '
                                   f'(probes x sxx, syy, sxy x modes), got {stress_shapes.shape}')
    if len(set(probes)) != len(probes):
        raise InputFileError(path, 'stress: a probe is given twice')
    if not np.all(np.isfinite(stress_shapes)):
        raise InputFileError(path, 'stress: expected finite stresses in Pa')
    scale = 1.0 / np.sqrt(masses)
    order = np.argsort(freqs, kind='stable')
    return ModalBasis(freqs[order], (mount_shapes * scale)[:, order],
                      (stress_shapes * scale)[:, :, order], probes, channels, str(path))


def write_modes(path, frequencies_hz, modal_masses_kg, mount_shapes,
                force_channels: Sequence[str], stress_shapes, probe_names: Sequence[str],
                mode_names: Optional[Sequence[str]] = None) -> Path:
    """Write a modes file as CSV or NPZ (by the suffix of ``path``).

    Parameters
    ----------
    path : str or Path
        ``*.csv`` or ``*.npz``.
    frequencies_hz, modal_masses_kg : array_like (K,)
        Hz, kg.
    mount_shapes : array_like (F, K)
        m per unit modal coordinate, one row per force channel.
    force_channels : sequence of str (F,)
    stress_shapes : array_like (P, 3, K)
        Pa per unit modal coordinate, axis 1 ``sxx, syy, sxy``.
    probe_names : sequence of str (P,)
    mode_names : sequence of str (K,), optional
        Column labels (default ``mode_1`` ...).
    """
    path = Path(path)
    b = _basis(path, frequencies_hz, modal_masses_kg, mount_shapes, force_channels,
               stress_shapes, probe_names)       # checks only; the raw values are written
    K = b.n_modes
    names = [f'mode_{i + 1}' for i in range(K)] if mode_names is None else \
        [str(n) for n in mode_names]
    if len(names) != K:
        raise ParameterError('mode_names', f'{K} labels', len(names))
    for name in list(b.probe_names) + list(b.force_channels) + names:
        if ',' in name or '\n' in name:
            raise ParameterError('probe_names/force_channels/mode_names', 'names without commas',
                                 name)
    freqs = np.asarray(frequencies_hz, dtype=float)
    masses = np.asarray(modal_masses_kg, dtype=float)
    gam = np.asarray(mount_shapes, dtype=float)
    S = np.asarray(stress_shapes, dtype=float)
    suffix = path.suffix.lower()
    if suffix == '.npz':
        with open(path, 'wb') as fh:
            np.savez(fh, frequencies_hz=freqs, modal_masses_kg=masses,
                     force_channels=np.array(b.force_channels), mount_shapes=gam,
                     probe_names=np.array(b.probe_names),
                     components=np.array(STRESS_COMPONENTS), stress_shapes=S,
                     mode_names=np.array(names), format_version=np.array(FORMAT_VERSION))
    elif suffix == '.csv':
        with open(path, 'w', newline='') as fh:
            fh.write(f'# suspension_fatigue component modes, format {FORMAT_VERSION}: elastic '
                     'modes of the free component; frequency Hz, modal mass kg, mount '
                     'displacement m and stress Pa per unit modal coordinate\n')
            w = csv.writer(fh, lineterminator='\n')
            w.writerow(['kind', 'name', 'component'] + names)
            w.writerow(['frequency_hz', '', ''] + [repr(float(v)) for v in freqs])
            w.writerow(['modal_mass_kg', '', ''] + [repr(float(v)) for v in masses])
            for j, c in enumerate(b.force_channels):
                w.writerow(['mount', c, ''] + [repr(float(v)) for v in gam[j]])
            for p, name in enumerate(b.probe_names):
                for k, comp in enumerate(STRESS_COMPONENTS):
                    w.writerow(['stress', name, comp] + [repr(float(v)) for v in S[p, k]])
    else:
        raise ParameterError('path', 'a file name ending in .csv or .npz', str(path))
    return path


def _read_npz(path: Path) -> ModalBasis:
    need = ('frequencies_hz', 'modal_masses_kg', 'force_channels', 'mount_shapes',
            'probe_names', 'components', 'stress_shapes')
    data = load_npz(path, need, ', '.join(need), FORMAT_VERSION)
    order = component_order(path, data['components'])
    S = np.asarray(data['stress_shapes'])
    if S.ndim != 3 or S.shape[1] != 3:
        raise InputFileError(path, f'stress_shapes: expected shape (P, 3, K), got {S.shape}')
    S = S[:, order, :]
    return _basis(path, data['frequencies_hz'], data['modal_masses_kg'], data['mount_shapes'],
                  data['force_channels'], S, data['probe_names'])


def _read_csv(path: Path) -> ModalBasis:
    header, records = read_csv_records(path, ('kind', 'name', 'component'))
    K = len(header) - 3
    if K == 0:
        raise InputFileError(path, 'no mode columns after kind,name,component')
    scalars, mounts, stresses, probes = {}, {}, {}, []
    for lineno, row in records:
        kind, name, comp = row[:3]
        if kind not in _KINDS:
            raise InputFileError(path, f'line {lineno}: kind must be one of '
                                       f'{", ".join(_KINDS)}, got {kind!r}')
        vals = [parse_float(path, v, f'line {lineno} column {header[3 + k]}')
                for k, v in enumerate(row[3:])]
        if kind in ('frequency_hz', 'modal_mass_kg'):
            if kind in scalars:
                raise InputFileError(path, f'line {lineno}: {kind} given twice')
            scalars[kind] = vals
        elif kind == 'mount':
            if not name:
                raise InputFileError(path, f'line {lineno}: mount row without a force channel '
                                           'name')
            if name in mounts:
                raise InputFileError(path, f'line {lineno}: mount {name!r} given twice')
            mounts[name] = vals
        else:
            if comp not in STRESS_COMPONENTS:
                raise InputFileError(path, f'line {lineno}: component must be sxx, syy or sxy, '
                                           f'got {comp!r}')
            if name not in stresses:
                probes.append(name)
                stresses[name] = {}
            if comp in stresses[name]:
                raise InputFileError(path, f'line {lineno}: probe {name!r} {comp} given twice')
            stresses[name][comp] = vals
    for kind in ('frequency_hz', 'modal_mass_kg'):
        if kind not in scalars:
            raise InputFileError(path, f'no {kind} row')
    if not mounts:
        raise InputFileError(path, 'no mount rows (one per force channel)')
    if not probes:
        raise InputFileError(path, 'no stress rows (one per probe and component)')
    for name in probes:
        missing = [c for c in STRESS_COMPONENTS if c not in stresses[name]]
        if missing:
            raise InputFileError(path, f'probe {name!r}: missing stress rows for {missing}')
    channels = list(mounts)
    S = np.array([[stresses[n][c] for c in STRESS_COMPONENTS] for n in probes])
    return _basis(path, scalars['frequency_hz'], scalars['modal_mass_kg'],
                  np.array([mounts[c] for c in channels]), channels, S, probes)


def read_modes(path) -> ModalBasis:
    """Read a modes file (``*.csv`` or ``*.npz``, formats in the module docstring) as a
    mass-normalised :class:`~fatigue_node.modal_stress.ModalBasis`, modes by frequency.

    Raises
    ------
    InputFileError
        Missing, unreadable or malformed file (the message names the line, row kind or array).
    """
    return read_by_suffix(path, 'modes', _read_npz, _read_csv)
