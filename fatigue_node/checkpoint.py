"""Checkpoints of the fatigue stage: its state as JSON on disk and back, and the checks a loaded
state must pass before a stage takes it (pure Python; no rclpy).

The state of :class:`fatigue_node.pipeline.FatigueStage` (``get_state()``) is plain JSON data:
numbers, strings, lists and dicts. A stateful stress model (``stateful = True``, e.g. a modal
stress model with its modal coordinates; ``docs/fatigue.md``) returns numpy arrays from its
``get_state()``; :func:`to_jsonable` turns them into tagged lists (``{"__ndarray__": dtype,
"shape": [...], "data": [...]}``) and :func:`from_jsonable` back into the same arrays, bit for
bit (JSON writes a float with the shortest repr that reads back to the same double, NaN and
infinities included).

:func:`write_checkpoint` writes atomically (a temporary file, fsync, rename: a crash leaves the
previous checkpoint or the new one, never a torn file); :func:`read_checkpoint` reads one back.
"""
from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Union

import numpy as np

from msg_tools.errors import StateError

__all__ = ['STATE_KIND', 'STATE_VERSION', 'check_stage_state', 'from_jsonable',
           'read_checkpoint', 'to_jsonable', 'write_checkpoint']

#: ``kind`` and ``version`` of a fatigue stage state.
STATE_KIND = 'fatigue_node.pipeline.FatigueStage'
STATE_VERSION = 1

_ARRAY_TAG = '__ndarray__'


def to_jsonable(obj: Any) -> Any:
    """``obj`` with every numpy array and scalar made JSON data (tuples become lists).

    Arrays become ``{"__ndarray__": dtype, "shape": [...], "data": [...]}`` (complex arrays as
    ``[re, im]`` pairs); :func:`from_jsonable` restores them exactly.

    Raises
    ------
    StateError
        A dict key that is not a string, or an object JSON cannot carry.
    """
    if isinstance(obj, np.ndarray):
        a = np.ascontiguousarray(obj)
        if a.dtype.kind not in 'biufc':
            raise StateError(f'checkpoint: cannot store an array of dtype {a.dtype}')
        data = np.stack([a.real, a.imag], axis=-1) if a.dtype.kind == 'c' else a
        return {_ARRAY_TAG: a.dtype.str, 'shape': list(a.shape), 'data': data.ravel().tolist()}
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, dict):
        out = {}
        for k, v in obj.items():
            if not isinstance(k, str):
                raise StateError(f'checkpoint: state key {k!r} is not a string')
            out[k] = to_jsonable(v)
        return out
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if obj is None or isinstance(obj, (bool, int, float, str)):
        return obj
    raise StateError(f'checkpoint: cannot store a {type(obj).__name__} in a state')


def from_jsonable(obj: Any) -> Any:
    """The inverse of :func:`to_jsonable` (tagged lists become numpy arrays again)."""
    if isinstance(obj, dict):
        if _ARRAY_TAG in obj:
            try:
                dtype = np.dtype(obj[_ARRAY_TAG])
                shape = tuple(int(n) for n in obj['shape'])
                if dtype.kind == 'c':
                    parts = np.asarray(obj['data'], dtype=dtype.type(0).real.dtype)
                    pairs = parts.reshape(shape + (2,))
                    a = (pairs[..., 0] + 1j * pairs[..., 1]).astype(dtype)
                else:
                    a = np.asarray(obj['data'], dtype=dtype).reshape(shape)
            except (KeyError, TypeError, ValueError) as exc:
                raise StateError(f'checkpoint: malformed array in the state ({exc})') from None
            return a
        return {k: from_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [from_jsonable(v) for v in obj]
    return obj


def check_stage_state(state: Any, stage) -> None:
    """Check that ``state`` is a fatigue stage state that ``stage`` can take.

    Parameters
    ----------
    state : object
        A loaded state (from ``FatigueStage.get_state`` or :func:`read_checkpoint`).
    stage : fatigue_node.pipeline.FatigueStage
        The stage to restore (its ``probe_names``, ``input_channels``, ``dt`` [s], ``welch``
        and ``stateful_stress``).

    Raises
    ------
    StateError
        Not a fatigue stage state, another version, other probes or force channels, another
        time step, another spectral setting, or a stress-model state missing (stateful model)
        or present (quasi-static model).
    """
    if not isinstance(state, dict) or state.get('kind') != STATE_KIND:
        raise StateError('FatigueStage.set_state: not a fatigue stage state')
    if state.get('version') != STATE_VERSION:
        raise StateError(f'FatigueStage.set_state: version {state.get("version")!r}, '
                         f'expected {STATE_VERSION}')
    if tuple(state['probe_names']) != tuple(stage.probe_names) or \
            tuple(state['input_channels']) != tuple(stage.input_channels):
        raise StateError('FatigueStage.set_state: the state is for other probes or force '
                         'channels')
    if state['dt'] != stage.dt:
        raise StateError(f'FatigueStage.set_state: state dt {state["dt"]} s differs from '
                         f'{stage.dt} s')
    if (state['welch'] is None) != (stage.welch is None):
        raise StateError('FatigueStage.set_state: spectral_nperseg differs from the state')
    # Checkpoints written before stateful stress models existed have no 'stress_model' key:
    # they are states of a quasi-static model (None).
    model_state = state.get('stress_model')
    if stage.stateful_stress and model_state is None:
        raise StateError('FatigueStage.set_state: the state has no stress-model state, but the '
                         'stress model is stateful (a checkpoint of a quasi-static model)')
    if not stage.stateful_stress and model_state is not None:
        raise StateError('FatigueStage.set_state: the state carries a stress-model state, but '
                         'the stress model is quasi-static (a checkpoint of a stateful model)')


def write_checkpoint(path: Union[str, Path], state: dict) -> Path:
    """Write ``state`` (JSON data, see :func:`to_jsonable`) to ``path`` atomically.

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    OSError
        The file cannot be written (the previous checkpoint, if any, is left in place).
    """
    path = Path(path)
    tmp = path.with_name(path.name + '.tmp')
    text = json.dumps(state)
    with open(tmp, 'w') as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    return path


def read_checkpoint(path: Union[str, Path]) -> dict:
    """The state stored in the checkpoint ``path`` (not yet checked: ``set_state`` does).

    Raises
    ------
    OSError
        The file cannot be read.
    StateError
        The file is not JSON, or not a JSON object.
    """
    path = Path(path)
    text = path.read_text()
    try:
        state = json.loads(text)
    except ValueError as exc:
        raise StateError(f'checkpoint {path}: not JSON ({exc})') from None
    if not isinstance(state, dict):
        raise StateError(f'checkpoint {path}: expected a JSON object, got '
                         f'{type(state).__name__}')
    return state
