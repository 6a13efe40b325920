"""The 3D scene: marker data, its MarkerArray CDR (read back by ``rosbags`` and rclpy), the
colour scale, the ``markers`` bag, and the latched ``scene_markers`` node recorded by the
recorder even when the recorder starts after the scene was published.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from msg_tools.markers import (LATCHED_QOS, MARKER_TYPE, VIRIDIS, life_colours,
                               life_map_markers, marker_array_cdr, viridis, write_markers_bag)
from suspension_fatigue.scene import scene_from_tree, study_life_map


def _tree():
    from suspension_fatigue.config import load_pipeline_params
    return load_pipeline_params(None).as_tree()


def _read_markers(bag):
    with AnyReader([Path(bag)]) as reader:
        conns = [c for c in reader.connections if c.topic == '/viewer/markers']
        assert conns and conns[0].msgtype == 'visualization_msgs/msg/MarkerArray'
        msgs = [reader.deserialize(raw, c.msgtype)
                for c, _, raw in reader.messages(connections=conns)]
    return conns[0], msgs


def test_viridis_scale_ends_and_order():
    np.testing.assert_allclose(viridis([0.0, 0.25, 1.0]), np.asarray(VIRIDIS)[[0, 1, 4]])
    colours, lo, hi = life_colours([1e3, 1e5, 1e4, math.inf, 0.0])
    assert (lo, hi) == pytest.approx((1e3, 1e5))
    assert colours[0][:3] == pytest.approx(VIRIDIS[0])          # shortest: dark purple
    assert colours[1][:3] == pytest.approx(VIRIDIS[4])          # longest: yellow
    assert colours[2][:3] == pytest.approx(VIRIDIS[2])          # log-midway: the middle
    assert colours[3] == colours[4] == (0.8, 0.8, 0.8, 1.0)     # no damage / no result
    assert life_colours([math.inf])[1:] == (None, None)


def test_scene_geometry_is_the_component_on_the_body():
    from suspension_sim.component import component_params_from_dict

    tree = _tree()
    cp = component_params_from_dict(tree['mount_force'], tree['vehicle_sim'])
    by = {(m['ns'], m['id']): m for m in scene_from_tree(tree)}
    o = cp.outline
    outline = np.asarray(by['body', 0]['points'])
    assert outline[:, 0].min() == pytest.approx(o.rear_x)
    assert outline[:, 0].max() == pytest.approx(o.front_x)
    assert np.abs(outline[:, 1]).max() == pytest.approx(o.width / 2)
    assert np.all(outline[:, 2] == o.attachment_height)
    comp = by['component', 0]
    assert comp['type'] == MARKER_TYPE['cube']
    np.testing.assert_allclose(comp['position'], cp.cg)
    assert comp['scale'] == pytest.approx((*cp.footprint, cp.thickness))
    np.testing.assert_allclose(by['mounts', 0]['points'], cp.cg + cp.mount_offsets)
    assert [by['mounts', 1 + i]['text'] for i in range(4)] == list(cp.mount_names)
    np.testing.assert_allclose(np.asarray(by['body', 4]['points'])[:, :2],
                               np.column_stack([tree['vehicle_sim']['corner_x'],
                                                tree['vehicle_sim']['corner_y']]))


def _fake_study(tree):
    xs, ys = [1.0, 0.0, -1.0], [0.5, -0.5]
    table = []
    for i, x in enumerate(xs):
        for j, y in enumerate(ys):
            table.append({'road_class': 'D', 'speed_kmh': 60.0, 'mount': 'default',
                          'grid_i': i, 'grid_j': j, 'life_hours': 10.0 ** (2 + 2 * i + j)})
    table.append({'road_class': 'C', 'speed_kmh': 60.0, 'mount': 'default', 'grid_i': 0,
                  'grid_j': 0, 'life_hours': 1.0})            # another scenario: not drawn
    return {'table': table, 'parameters': tree,
            'grid': {'nx': 3, 'ny': 2, 'x': xs, 'y': ys}}


def test_bag_reads_back_with_rosbags(tmp_path):
    tree = _tree()
    study = _fake_study(tree)
    markers = scene_from_tree(tree, study)
    bag = write_markers_bag(tmp_path / 'scene', markers)
    conn, msgs = _read_markers(bag)
    assert len(msgs) == 1
    assert 'transient_local' in str(conn.ext.offered_qos_profiles).lower()
    assert LATCHED_QOS['durability'] == 'transient_local'
    got = msgs[0].markers
    assert got[0].action == 3                                  # DELETEALL first
    assert len(got) == len(markers) + 1
    for m, g in zip(markers, got[1:]):
        assert (g.ns, g.id, g.type, g.header.frame_id, g.text) == \
            (m['ns'], m['id'], m['type'], m['frame_id'], m['text'])
        np.testing.assert_allclose([g.pose.position.x, g.pose.position.y, g.pose.position.z],
                                   m['position'])
        np.testing.assert_allclose([g.scale.x, g.scale.y, g.scale.z], m['scale'])
        np.testing.assert_allclose(np.reshape([[p.x, p.y, p.z] for p in g.points], (-1, 3)),
                                   np.reshape(m['points'], (-1, 3)))
        np.testing.assert_allclose(np.reshape([[c.r, c.g, c.b, c.a] for c in g.colors],
                                              (-1, 4)),
                                   np.reshape(m['colors'], (-1, 4)), rtol=1e-6)
    # the life map: first scenario only, one cell per grid point, life order = colour order
    cells = next(g for g in got if g.ns == 'life_map' and g.type == MARKER_TYPE['cube_list'])
    assert len(cells.points) == 6
    xs, ys, life, _ = study_life_map(study)
    ranks = np.argsort(life.ravel())
    green = np.array([c.g for c in cells.colors])             # viridis green rises with u
    assert np.all(np.diff(green[ranks]) > 0)
    assert cells.points[0].z > tree['mount_force']['attachment_height']


def test_life_map_without_a_grid_and_with_no_damage():
    assert study_life_map({'table': [{'grid_i': None}], 'grid': None}) is None
    ms = life_map_markers([0.0, 1.0], [0.0], [[math.inf], [math.nan]], z=0.25)
    assert len(ms[0]['points']) == 1 and 'no finite life' in ms[1]['text']


@pytest.mark.dds
def test_cdr_equals_the_rclpy_message():
    from rclpy.serialization import deserialize_message, serialize_message
    from visualization_msgs.msg import MarkerArray

    from suspension_fatigue.nodes.scene_markers import to_marker_array

    tree = _tree()
    markers = scene_from_tree(tree, _fake_study(tree))
    ours = marker_array_cdr(markers, stamp=(12, 345))
    msg = to_marker_array(markers, stamp=(12, 345))
    theirs = serialize_message(msg)
    # same layout (padding bytes may differ: rmw leaves them uninitialised)
    assert len(ours) == len(theirs)
    assert deserialize_message(ours, MarkerArray) == deserialize_message(theirs, MarkerArray)


@pytest.mark.slow
def test_markers_command_from_a_study(tmp_path, capsys):
    from suspension_fatigue import cli

    study = tmp_path / 'study'
    assert cli.main(['study', '--duration', '1', '--grid', '2,2', '--locations', '',
                     '--workers', '1', '--out', str(study), '--no-progress']) == 0
    out = tmp_path / 'scene'
    assert cli.main(['markers', '--study', str(study), '--out', str(out)]) == 0
    assert 'life map' in capsys.readouterr().out
    _, msgs = _read_markers(out)
    ns = {g.ns for g in msgs[0].markers}
    assert {'body', 'component', 'mounts', 'life_map'} <= ns
    assert cli.main(['markers', '--study', str(study), '--out', str(out)]) == 2   # exists
    assert cli.main(['markers', '--study', str(tmp_path / 'nothing'), '--out',
                     str(tmp_path / 'x')]) == 2


def test_latched_scene_is_recorded_by_a_recorder_started_later(ros_context, tmp_path, spin):
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from msg_tools.nodes.recorder import Recorder
    from suspension_fatigue.nodes.scene_markers import SceneMarkersNode

    tree = _tree()
    (tmp_path / 'study').mkdir()
    (tmp_path / 'study' / 'study.json').write_text(json.dumps(_fake_study(tree)))
    executor = SingleThreadedExecutor(context=ros_context)
    scene = SceneMarkersNode(context=ros_context, parameter_overrides=[
        Parameter('study_file', value=str(tmp_path / 'study'))])
    executor.add_node(scene)
    executor.spin_once(timeout_sec=0.05)            # published before any reader exists
    rec = Recorder(context=ros_context, parameter_overrides=[
        Parameter('output_dir', value=str(tmp_path / 'bag')),
        Parameter('message_info', value=False)])    # the default topics include the scene
    executor.add_node(rec)
    try:
        spin(executor, lambda: '/viewer/markers' in rec.bag.topics, 10.0)
    finally:
        rec.close_bag()
        for node in (rec, scene):
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()
    conn, msgs = _read_markers(tmp_path / 'bag')
    assert len(msgs) == 1 and len(msgs[0].markers) == len(scene.markers) + 1
    assert 'transient_local' in str(conn.ext.offered_qos_profiles).lower()
    assert {g.ns for g in msgs[0].markers} >= {'body', 'component', 'mounts', 'life_map'}
