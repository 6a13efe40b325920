"""The 3D scene of a configuration and a study's life map, as marker data (pure; no rclpy).

Resolves a params tree (the ``mount_force`` and ``vehicle_sim`` sections) to the component's
geometry (:func:`suspension_sim.component.component_params_from_dict`) and builds the markers
of :mod:`msg_tools.markers`: the body outline, the component and its mounts, and, from a
study's ``study.json`` with a grid, its life map on the body. The ``scene_markers`` node
publishes them latched; ``suspension-fatigue markers`` writes them into a bag
(docs/foxglove.md).
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Dict, List, Optional, Tuple

import numpy as np

from msg_tools.errors import InputFileError
from msg_tools.markers import FRAME_ID, life_map_markers, scene_markers

__all__ = ['load_study', 'study_life_map', 'scene_from_tree']


def load_study(path) -> Dict[str, Any]:
    """A study's ``study.json`` (``path`` is the file or the study's directory)."""
    p = Path(path)
    if p.is_dir():
        p = p / 'study.json'
    try:
        doc = json.loads(p.read_text(encoding='utf-8'))
    except FileNotFoundError:
        raise InputFileError(p, 'no study.json (run suspension-fatigue study first)') from None
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise InputFileError(p, f'not a study.json ({exc.__class__.__name__}: {exc})') \
            from None
    if not isinstance(doc, dict) or 'table' not in doc or 'parameters' not in doc:
        raise InputFileError(p, 'not a study.json (no table and parameters)')
    return doc


def study_life_map(doc: Dict[str, Any]) -> Optional[Tuple[list, list, np.ndarray, str]]:
    """``(xs, ys, life [h] (nx, ny), title)`` of a study's grid, or None without a grid.

    The first scenario of the table (road class, speed, mounts), as the study's
    ``life_map.png``; cells without a result are NaN.
    """
    grid = doc.get('grid')
    rows = [r for r in doc['table'] if r.get('grid_i') is not None]
    if not grid or not rows:
        return None
    key = (rows[0]['road_class'], rows[0]['speed_kmh'], rows[0]['mount'])
    xs, ys = list(grid['x']), list(grid['y'])
    life = np.full((len(xs), len(ys)), np.nan)
    for r in rows:
        if (r['road_class'], r['speed_kmh'], r['mount']) == key:
            value = r['life_hours']
            life[r['grid_i'], r['grid_j']] = float('inf') if value is None else float(value)
    title = f'class {key[0]}, {key[1]:g} km/h, mounts {key[2]}'
    return xs, ys, life, title


def scene_from_tree(tree: Dict[str, Dict[str, Any]], study: Optional[Dict[str, Any]] = None,
                    frame_id: str = FRAME_ID) -> List[Dict[str, Any]]:
    """Markers of the body, the component and its mounts (+ the study's life map).

    Parameters
    ----------
    tree : dict
        Params tree (``{node: {key: value}}``); ``mount_force`` and ``vehicle_sim`` are used
        (missing keys take the schema defaults).
    study : dict, optional
        A ``study.json`` (:func:`load_study`); its life map is added when it has a grid.
    frame_id : str
        Frame of every marker.
    """
    from suspension_sim.component import component_params_from_dict

    mount = dict(tree.get('mount_force', {}))
    vehicle = dict(tree.get('vehicle_sim', {}))
    cp = component_params_from_dict(mount, vehicle or None)
    corners = (vehicle['corner_x'], vehicle['corner_y']) \
        if 'corner_x' in vehicle and 'corner_y' in vehicle else None
    out = scene_markers(cp, corners, frame_id)
    if study is not None:
        life_map = study_life_map(study)
        if life_map is not None:
            xs, ys, life, title = life_map
            out += life_map_markers(xs, ys, life, float(cp.outline.attachment_height), title,
                                    frame_id)
    return out
