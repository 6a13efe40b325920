"""``scene_markers`` node: the 3D scene (body, component, mounts, a study's life map), latched.

A thin adapter: :func:`suspension_fatigue.scene.scene_from_tree` builds the marker data (pure),
:func:`to_marker_array` turns it into a ``visualization_msgs/MarkerArray``, and the node
publishes it once on ``viewer/markers``. The scene does not change while a graph runs, so
it is published once, latched (below), not per block.

Topics (published)
------------------
``viewer/markers`` (visualization_msgs/MarkerArray, RELIABLE, TRANSIENT_LOCAL, KEEP_LAST 1)
    The body outline and plate, the body CG, the wheel corners, the component plate, its
    mounts with their names, and (``study_file``) the study's life map on the body, all in
    frame ``frame_id`` (docs/foxglove.md: colour scale).

Parameters
----------
params_file : str
    A params file with the ``mount_force`` and ``vehicle_sim`` sections (a run's
    ``params.yaml``, a preset); empty: the study's parameters when ``study_file`` is set,
    else the packaged thesis scenario.
study_file : str
    A study's ``study.json`` (or its directory) whose grid is drawn as the life map; empty:
    no life map.
frame_id : str
    Frame of every marker (default ``body``).
"""
from __future__ import annotations

import sys
from typing import Any, Dict, Sequence

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from msg_tools.markers import FRAME_ID, MARKERS_TOPIC
from msg_tools.nodes.ros_params import declare_schema
from msg_tools.params import Param, ParamSchema

NODE_NAME = 'scene_markers'

#: Latched: the scene is published once and never changes, so a viewer (Foxglove's bridge)
#: or a recorder that joins later must still receive it. TRANSIENT_LOCAL keeps the last
#: message in the writer and hands it to every reader that matches later (a transient-local
#: reader; a volatile one gets only later messages); depth 1: only the current scene counts.
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)

SCENE_MARKERS_SCHEMA = ParamSchema(NODE_NAME, (
    Param('params_file', '', 'params file with the mount_force and vehicle_sim sections; '
          'empty: the study\'s parameters (study_file), else the packaged thesis scenario'),
    Param('study_file', '', 'study.json (or its directory) whose grid is drawn as the life '
          'map; empty: no life map'),
    Param('frame_id', FRAME_ID, 'frame of every marker'),
))


def to_marker_array(markers: Sequence[Dict[str, Any]], stamp=(0, 0),
                    delete_all_first: bool = True):
    """A ``visualization_msgs/MarkerArray`` of marker dicts (:mod:`msg_tools.markers`); the
    same message as :func:`msg_tools.markers.marker_array_cdr`'s bytes.
    """
    from builtin_interfaces.msg import Time
    from geometry_msgs.msg import Point
    from std_msgs.msg import ColorRGBA
    from visualization_msgs.msg import Marker, MarkerArray

    from msg_tools.markers import marker

    items = list(markers)
    if delete_all_first:
        items.insert(0, marker('', 0, 'cube', action=Marker.DELETEALL,
                               frame_id=items[0]['frame_id'] if items else FRAME_ID))
    out = MarkerArray()
    for m in items:
        msg = Marker()
        msg.header.stamp = Time(sec=int(stamp[0]), nanosec=int(stamp[1]))
        msg.header.frame_id = m['frame_id']
        msg.ns, msg.id, msg.type, msg.action = m['ns'], m['id'], m['type'], m['action']
        p, q = msg.pose.position, msg.pose.orientation
        p.x, p.y, p.z = m['position']
        q.x, q.y, q.z, q.w = m['orientation']
        msg.scale.x, msg.scale.y, msg.scale.z = m['scale']
        msg.color = ColorRGBA(r=m['color'][0], g=m['color'][1], b=m['color'][2],
                              a=m['color'][3])
        msg.points = [Point(x=x, y=y, z=z) for x, y, z in m['points']]
        msg.colors = [ColorRGBA(r=r, g=g, b=b, a=a) for r, g, b, a in m['colors']]
        msg.text = m['text']
        out.markers.append(msg)
    return out


def scene_tree(params: Dict[str, Any]):
    """``(params tree, study doc or None)`` from the node's parameters."""
    from suspension_fatigue.config import load_pipeline_params
    from suspension_fatigue.scene import load_study

    study = load_study(params['study_file']) if params['study_file'] else None
    if params['params_file'] or study is None:
        tree = load_pipeline_params(params['params_file'] or None).as_tree()
    else:
        tree = study['parameters']
    return tree, study


class SceneMarkersNode(Node):
    """Publish the scene's MarkerArray once, latched (module docstring).

    Parameters
    ----------
    context : rclpy.context.Context, optional
    parameter_overrides : list of rclpy.parameter.Parameter, optional
    """

    def __init__(self, context=None, parameter_overrides=None):
        super().__init__(NODE_NAME, context=context, parameter_overrides=parameter_overrides)
        from suspension_fatigue.scene import scene_from_tree

        self.params = declare_schema(self, SCENE_MARKERS_SCHEMA)
        tree, study = scene_tree(self.params)
        self.markers = scene_from_tree(tree, study, self.params['frame_id'])
        self._pub = self.create_publisher(type(to_marker_array([])), MARKERS_TOPIC,
                                          LATCHED_QOS)
        self.message = to_marker_array(self.markers)
        self._pub.publish(self.message)
        self.get_logger().info(
            f'{NODE_NAME}: {len(self.markers)} markers on {self._pub.topic_name} (latched), '
            f'frame {self.params["frame_id"]}'
            f'{", life map of " + self.params["study_file"] if study is not None else ""}')
        self.get_logger().info(f'{NODE_NAME} ready')


def main(args=None):
    """Run the ``scene_markers`` node; returns the exit code."""
    from msg_tools.nodes.main import run_node
    return run_node(SceneMarkersNode, NODE_NAME, args)


if __name__ == '__main__':  # pragma: no cover
    sys.exit(main())
