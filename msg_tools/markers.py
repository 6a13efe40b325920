"""The 3D scene as plain marker data and ``visualization_msgs/MarkerArray`` CDR bytes (pure).

What Foxglove's 3D panel (or RViz) shows, in the body frame ``body`` (ISO 8855: x forward,
y left, z up, origin the body CG; docs/foxglove.md):

* ``body``: the body's plan outline (a closed line at the mounting surface's height
  ``attachment_height``), a translucent plate over it, the body CG (white sphere) and,
  when the vehicle's corners are given, the four wheel corners (black spheres at the corner
  x, y and z = 0);
* ``component``: the component plate (a box footprint x thickness at its CG, steel blue);
* ``mounts``: the mount centres (orange spheres) with their names;
* ``life_map``: a study's life per grid point, one square cell per point on the mounting
  surface, coloured by **viridis on log10 of the life [h]** between the map's shortest
  (dark purple) and longest (yellow) finite life (matplotlib's viridis at 0, 0.25, 0.5,
  0.75 and 1, linear in between: the colours of the study's ``life_map.png``); a point with
  no damage (infinite life) is light grey; a text marker states the scale's ends and the
  scenario.

Each marker is a plain ``dict`` (:func:`marker`): ``ns``, ``id``, ``type``, ``frame_id``,
``position``, ``orientation`` (x, y, z, w), ``scale``, ``color`` (r, g, b, a in 0..1),
``points``, ``colors``, ``text``. :func:`marker_array_cdr` writes a list of them as the CDR
bytes of a ``visualization_msgs/MarkerArray`` (``rosbags``' serialiser, little endian), so an
offline tool writes a bag Foxglove opens without ROS (:func:`write_markers_bag`); the node
adapter
(``suspension_fatigue.nodes.scene_markers``) turns the same dicts into rclpy messages, and the
tests check both give the same bytes.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

__all__ = ['MARKER_TYPE', 'MARKERS_TOPIC', 'MARKERS_TYPE', 'FRAME_ID', 'VIRIDIS',
           'LATCHED_QOS', 'marker', 'viridis', 'life_colours', 'scene_markers',
           'life_map_markers', 'marker_array_cdr', 'write_markers_bag']

#: visualization_msgs/Marker type constants used here.
MARKER_TYPE = {'cube': 1, 'sphere': 2, 'line_strip': 4, 'cube_list': 6, 'sphere_list': 7,
               'text': 9}
#: The topic of the 3D scene (relative: resolved in the node's namespace).
MARKERS_TOPIC = 'viewer/markers'
MARKERS_TYPE = 'visualization_msgs/msg/MarkerArray'
#: The frame every marker is in: the vehicle body (ISO 8855, origin the body CG).
FRAME_ID = 'body'
#: Offered QoS of the scene as a bag stores it: reliable, transient local (latched), depth 1.
LATCHED_QOS = {'reliability': 'reliable', 'durability': 'transient_local', 'depth': 1}
#: matplotlib's viridis at 0, 0.25, 0.5, 0.75, 1 (r, g, b in 0..1).
VIRIDIS = ((0.267004, 0.004874, 0.329415), (0.229739, 0.322361, 0.545706),
           (0.127568, 0.566949, 0.550556), (0.369214, 0.788888, 0.382914),
           (0.993248, 0.906157, 0.143936))
_NO_DAMAGE = (0.8, 0.8, 0.8, 1.0)

_ADD = 0
_DELETEALL = 3


def marker(ns: str, id: int, type: str, position=(0.0, 0.0, 0.0), scale=(1.0, 1.0, 1.0),
           color=(1.0, 1.0, 1.0, 1.0), points: Sequence = (), colors: Sequence = (),
           text: str = '', frame_id: str = FRAME_ID, orientation=(0.0, 0.0, 0.0, 1.0),
           action: int = _ADD) -> Dict[str, Any]:
    """One marker as a plain dict (module docstring); lengths in m, colours in 0..1."""
    return {'ns': str(ns), 'id': int(id), 'type': MARKER_TYPE[type], 'action': int(action),
            'frame_id': str(frame_id),
            'position': tuple(float(v) for v in position),
            'orientation': tuple(float(v) for v in orientation),
            'scale': tuple(float(v) for v in scale),
            'color': tuple(float(v) for v in color),
            'points': [tuple(float(v) for v in p) for p in points],
            'colors': [tuple(float(v) for v in c) for c in colors],
            'text': str(text)}


def viridis(u) -> np.ndarray:
    """Viridis colours (n, 3) at ``u`` in [0, 1] (clipped), linear between the 5 anchors."""
    u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
    knots = np.linspace(0.0, 1.0, len(VIRIDIS))
    table = np.asarray(VIRIDIS)
    return np.column_stack([np.interp(u, knots, table[:, k]) for k in range(3)])


_Colours = Tuple[List[Tuple[float, ...]], Optional[float], Optional[float]]


def life_colours(life_hours) -> _Colours:
    """Colours (r, g, b, a) of lives [h] on the viridis log10 scale: (colours, min, max).

    Finite positive lives map from the shortest (0) to the longest (1); a life that is
    infinite, zero, negative or not a number is light grey. ``min``/``max`` are None when no
    life is finite.
    """
    life = np.asarray(life_hours, dtype=float)
    ok = np.isfinite(life) & (life > 0)
    if not ok.any():
        return [_NO_DAMAGE] * life.size, None, None
    lg = np.log10(life[ok])
    lo, hi = float(lg.min()), float(lg.max())
    u = (np.log10(np.where(ok, life, 1.0)) - lo) / (hi - lo) if hi > lo else \
        np.zeros(life.size)
    rgb = viridis(u)
    out = [tuple(float(c) for c in rgb[i]) + (1.0,) if ok[i] else _NO_DAMAGE
           for i in range(life.size)]
    return out, 10.0 ** lo, 10.0 ** hi


def _rectangle(x0: float, x1: float, y0: float, y1: float, z: float) -> List[Tuple]:
    return [(x1, y1, z), (x1, y0, z), (x0, y0, z), (x0, y1, z), (x1, y1, z)]


def scene_markers(component, corners: Optional[Tuple[Sequence[float], Sequence[float]]] = None,
                  frame_id: str = FRAME_ID) -> List[Dict[str, Any]]:
    """The body, the component and its mounts as markers (module docstring).

    Parameters
    ----------
    component : object
        The resolved component (``suspension_sim.component.ComponentParams``): ``cg`` (3,)
        [m], ``footprint`` (L, W) [m], ``thickness`` [m], ``mount_offsets`` (N, 3) [m] from
        the CG, ``mount_names``, ``bolt_head_diameter`` [m], and ``outline``
        (``front_x``, ``rear_x``, ``width``, ``attachment_height`` [m]).
    corners : (corner_x, corner_y), optional
        The vehicle's wheel corners FL, FR, RL, RR [m] (``vehicle_sim``).
    frame_id : str
        Frame of every marker.
    """
    o = component.outline
    z = float(o.attachment_height)
    w2 = float(o.width) / 2.0
    out = [
        marker('body', 0, 'line_strip', scale=(0.02, 0.0, 0.0), color=(0.3, 0.3, 0.3, 1.0),
               points=_rectangle(o.rear_x, o.front_x, -w2, w2, z), frame_id=frame_id),
        marker('body', 1, 'cube', position=((o.front_x + o.rear_x) / 2.0, 0.0, z - 0.0025),
               scale=(o.front_x - o.rear_x, o.width, 0.005), color=(0.6, 0.6, 0.6, 0.25),
               frame_id=frame_id),
        marker('body', 2, 'sphere', scale=(0.06, 0.06, 0.06), frame_id=frame_id),
        marker('body', 3, 'text', position=(0.0, 0.0, 0.12), scale=(0.0, 0.0, 0.08),
               text='body CG', frame_id=frame_id),
    ]
    if corners is not None:
        cx, cy = (np.asarray(c, dtype=float).reshape(-1) for c in corners)
        out.append(marker('body', 4, 'sphere_list', scale=(0.12, 0.12, 0.12),
                          color=(0.1, 0.1, 0.1, 1.0),
                          points=[(x, y, 0.0) for x, y in zip(cx, cy)], frame_id=frame_id))
    cg = np.asarray(component.cg, dtype=float)
    length, width = (float(v) for v in component.footprint)
    out.append(marker('component', 0, 'cube', position=cg,
                      scale=(length, width, float(component.thickness)),
                      color=(0.27, 0.51, 0.71, 0.8), frame_id=frame_id))
    mounts = cg + np.asarray(component.mount_offsets, dtype=float)
    size = max(0.02, float(getattr(component, 'bolt_head_diameter', 0.02)))
    out.append(marker('mounts', 0, 'sphere_list', scale=(size, size, size),
                      color=(1.0, 0.55, 0.0, 1.0), points=mounts, frame_id=frame_id))
    for i, (name, p) in enumerate(zip(component.mount_names, mounts)):
        out.append(marker('mounts', 1 + i, 'text', position=p + (0.0, 0.0, 0.05),
                          scale=(0.0, 0.0, 0.05), color=(1.0, 0.55, 0.0, 1.0), text=name,
                          frame_id=frame_id))
    return out


def life_map_markers(xs: Sequence[float], ys: Sequence[float], life_hours, z: float,
                     title: str = '', frame_id: str = FRAME_ID) -> List[Dict[str, Any]]:
    """A study's life map on the body: one coloured square per grid point.

    Parameters
    ----------
    xs, ys : sequence of float
        Grid coordinates [m] (body frame): ``life_hours[i][j]`` is at ``(xs[i], ys[j])``.
    life_hours : array_like, shape (len(xs), len(ys))
        Life [h] per grid point (NaN: no result; inf: no damage).
    z : float
        Height of the map [m] (the mounting surface).
    title : str
        The scenario, shown with the colour scale's ends.
    """
    xs = np.asarray(xs, dtype=float)
    ys = np.asarray(ys, dtype=float)
    life = np.asarray(life_hours, dtype=float).reshape(xs.size, ys.size)
    hx = float(np.min(np.abs(np.diff(xs)))) if xs.size > 1 else 0.2
    hy = float(np.min(np.abs(np.diff(ys)))) if ys.size > 1 else 0.2
    pts, keep = [], []
    for i, x in enumerate(xs):
        for j, y in enumerate(ys):
            if not math.isnan(life[i, j]):
                pts.append((x, y, z + 0.003))
                keep.append(life[i, j])
    colours, lo, hi = life_colours(keep)
    scale = 'no finite life (no damage)' if lo is None else (
        f'colour: viridis on log10 life, dark purple {lo:.3g} h (shortest) to yellow '
        f'{hi:.3g} h (longest); grey: no damage')
    text = f'life map{": " + title if title else ""}\n{scale}'
    x_top = float(xs.max()) + hx
    return [
        marker('life_map', 0, 'cube_list', scale=(0.95 * hx, 0.95 * hy, 0.004),
               points=pts, colors=colours, frame_id=frame_id),
        marker('life_map', 1, 'text', position=(x_top, 0.0, z + 0.15), scale=(0.0, 0.0, 0.06),
               text=text, frame_id=frame_id),
    ]


# --------------------------------------------------------------------------------------------
# CDR: rosbags' serialiser with its ROS 2 Kilted type store (the installed message layout)
# --------------------------------------------------------------------------------------------

def _rosbags_marker_array(markers: Sequence[Dict[str, Any]], stamp: Tuple[int, int], store):
    """The rosbags ``visualization_msgs/msg/MarkerArray`` of marker dicts (:func:`marker`)."""
    T = store.types
    time_t = T['builtin_interfaces/msg/Time']
    duration_t = T['builtin_interfaces/msg/Duration']
    header_t = T['std_msgs/msg/Header']
    point_t = T['geometry_msgs/msg/Point']
    colour_t = T['std_msgs/msg/ColorRGBA']
    image = T['sensor_msgs/msg/CompressedImage'](header_t(time_t(0, 0), ''), '',
                                                 np.zeros(0, dtype=np.uint8))
    mesh = T['visualization_msgs/msg/MeshFile']('', np.zeros(0, dtype=np.uint8))
    out = []
    for m in markers:
        pose = T['geometry_msgs/msg/Pose'](point_t(*(float(v) for v in m['position'])),
                                           T['geometry_msgs/msg/Quaternion'](
                                               *(float(v) for v in m['orientation'])))
        out.append(T['visualization_msgs/msg/Marker'](
            header=header_t(time_t(int(stamp[0]), int(stamp[1])), m['frame_id']),
            ns=m['ns'], id=int(m['id']), type=int(m['type']), action=int(m['action']),
            pose=pose, scale=T['geometry_msgs/msg/Vector3'](*(float(v) for v in m['scale'])),
            color=colour_t(*(float(v) for v in m['color'])),
            lifetime=duration_t(0, 0), frame_locked=False,             # 0: forever
            points=[point_t(*(float(v) for v in p)) for p in m['points']],
            colors=[colour_t(*(float(v) for v in c)) for c in m['colors']],
            texture_resource='', texture=image, uv_coordinates=[], text=m['text'],
            mesh_resource='', mesh_file=mesh, mesh_use_embedded_materials=False))
    return T[MARKERS_TYPE](markers=out)


def marker_array_cdr(markers: Sequence[Dict[str, Any]], stamp: Tuple[int, int] = (0, 0),
                     delete_all_first: bool = True) -> bytes:
    """CDR bytes of a ``visualization_msgs/MarkerArray`` of ``markers`` (little endian,
    serialised by ``rosbags`` with its ROS 2 Kilted type store).

    Parameters
    ----------
    markers : sequence of dict
        From :func:`marker` (and the builders above).
    stamp : (int, int)
        ``header.stamp`` (sec, nanosec) of every marker.
    delete_all_first : bool
        Lead with a DELETEALL marker, so a viewer drops the scene it showed before.
    """
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_KILTED)
    items = list(markers)
    if delete_all_first:
        items.insert(0, marker('', 0, 'cube', action=_DELETEALL,
                               frame_id=items[0]['frame_id'] if items else FRAME_ID))
    return bytes(store.serialize_cdr(_rosbags_marker_array(items, stamp, store), MARKERS_TYPE))


def write_markers_bag(path, markers: Sequence[Dict[str, Any]], topic: str = '/' + MARKERS_TOPIC,
                      log_time_ns: int = 0) -> Path:
    """Write a rosbag2 MCAP bag holding one MarkerArray of ``markers`` on ``topic``.

    The offered QoS stored is :data:`LATCHED_QOS` (transient local), so ``ros2 bag play``
    republishes it latched; Foxglove opens the bag directly. Returns the bag directory.
    """
    from .bag_write import BagWriter, qos_profile

    with BagWriter(Path(path)) as bag:
        bag.add_topic(topic, MARKERS_TYPE, [qos_profile(**LATCHED_QOS)])
        bag.write(topic, marker_array_cdr(markers), log_time_ns, log_time_ns)
    return Path(path)
