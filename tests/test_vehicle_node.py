"""VehicleStage (pure) and the vehicle_sim node in-process."""
from __future__ import annotations

import json

import numpy as np
import pytest

from msg_tools.blocks import Block
from msg_tools.errors import BlockError, ParameterError, StateError
from suspension_sim.vehicle import VehicleStage

DT = 1e-3


def _road_block(k0, n, seed=0, z_scale=1e-3):
    rng = np.random.default_rng(seed)
    t = (k0 + np.arange(n)) * DT
    w = 2 * np.pi * np.array([1.1, 1.3, 8.0, 9.0])
    ph = rng.uniform(0, 2 * np.pi, 4)
    z = z_scale * np.sin(np.outer(t, w) + ph) * np.minimum(t, 1.0)[:, None]
    zd = z_scale * (np.cos(np.outer(t, w) + ph) * w * np.minimum(t, 1.0)[:, None]
                    + np.sin(np.outer(t, w) + ph) * (t < 1.0)[:, None])
    return Block.from_columns(t, np.hstack([z, zd]), VehicleStage.input_channels)


def test_stage_matches_lsim_and_is_split_invariant():
    road = _road_block(0, 2000)
    stage = VehicleStage({}, DT)
    assert stage.output_channels == ('t', 'heave', 'pitch', 'roll', 'heave_rate', 'pitch_rate',
                                     'roll_rate', 'heave_acc', 'pitch_acc', 'roll_acc')
    body, state = stage.process_with_state(road)
    assert state.channels[0] == 't' and len(state.channels) == 16
    np.testing.assert_array_equal(body.t, road.t)
    # the stage is driven by the elevations alone (FOH in z): the independent equations of
    # motion driven by z (tests/reference_models.py, lsim)
    import reference_models as ref
    from suspension_sim.vehicle import validate_vehicle_params
    y = ref.simulate_elevation(validate_vehicle_params({}), road.t,
                               road.columns(['z_fl', 'z_fr', 'z_rl', 'z_rr']))
    assert np.abs(body.values - y).max() / np.abs(y).max() < 1e-9
    # split into uneven blocks, state saved/restored through JSON between them
    out = []
    st = VehicleStage({}, DT)
    for a, b in ((0, 1), (1, 333), (333, 1000), (1000, 2000)):
        part = Block(road.channels, road.samples[a:b])
        out.append(st.process(part))
        saved = json.loads(json.dumps(st.get_state()))
        st = VehicleStage({}, DT)
        st.set_state(saved)
    np.testing.assert_allclose(Block.concatenate(out).samples, body.samples, rtol=0,
                               atol=1e-12 * np.abs(body.samples).max())


@pytest.mark.parametrize('model', ['quarter_car', 'half_car', 'full_car'])
def test_body_motion_alone_equals_body_motion_with_states(model):
    """process() (body outputs only, inputs read in place) gives the body motion of
    process_with_state() (the node's call) bit for bit, block after block: a replay from the
    road then reproduces the live run's body motion exactly.
    """
    road = _road_block(0, 1500)
    a, b = VehicleStage({'model': model}, DT), VehicleStage({'model': model}, DT)
    for lo, hi in ((0, 1), (1, 700), (700, 1500)):
        part = Block(road.channels, road.samples[lo:hi])
        np.testing.assert_array_equal(a.process(part).samples,
                                      b.process_with_state(part)[0].samples)
    assert a.get_state() == b.get_state()


@pytest.mark.parametrize('model,zero', [('quarter_car', ('pitch', 'roll')),
                                        ('half_car', ('roll',))])
def test_reduced_models_fill_missing_dofs_with_zero(model, zero):
    body = VehicleStage({'model': model}, DT).process(_road_block(0, 500))
    for name in zero:
        assert not body.column(name).any()
    assert body.column('heave').any()


def test_stage_errors():
    with pytest.raises(ParameterError, match=r'vehicle_sim\.unsprung_mass'):
        VehicleStage({'unsprung_mass': [63.0, 63.0, 60.0]}, DT)
    stage = VehicleStage({}, DT)
    bad = Block(('t', 'z_fl'), np.zeros((3, 2)))
    with pytest.raises(BlockError, match='z_fr'):
        stage.process(bad)
    with pytest.raises(StateError, match='model'):
        VehicleStage({'model': 'half_car'}, DT).set_state(stage.get_state())


# ---------------------------------------------------------------------------- node
def test_node_publishes_body_motion_state_odometry_and_reports_gaps(ros_context, spin):
    from diagnostic_msgs.msg import DiagnosticArray
    from nav_msgs.msg import Odometry
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64MultiArray

    from msg_tools.blocks import from_block, to_block
    from suspension_sim.nodes.vehicle_sim import VehicleSimNode

    node = VehicleSimNode(context=ros_context, parameter_overrides=[
        Parameter('odometry_decimation', value=100), Parameter('dt', value=DT)])
    peer = Node('peer', context=ros_context)
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=64,
                     reliability=ReliabilityPolicy.RELIABLE)
    got = {'body': [], 'state': [], 'odom': [], 'diag': []}
    peer.create_subscription(Float64MultiArray, 'vehicle/body_motion',
                             lambda m: got['body'].append(m), qos)
    peer.create_subscription(Float64MultiArray, 'vehicle/state',
                             lambda m: got['state'].append(m), qos)
    peer.create_subscription(Odometry, 'vehicle/odometry', lambda m: got['odom'].append(m),
                             QoSProfile(depth=50, reliability=ReliabilityPolicy.BEST_EFFORT))
    peer.create_subscription(DiagnosticArray, 'diagnostics', lambda m: got['diag'].append(m),
                             50)
    pub = peer.create_publisher(Float64MultiArray, 'road/profile', qos)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(node)
    ex.add_node(peer)
    try:
        spin(ex, lambda: pub.get_subscription_count() > 0)
        road = _road_block(0, 1000)
        pub.publish(to_block(road, None, dt=DT))
        # a gap: skip samples 1000..1099
        pub.publish(to_block(Block(road.channels, _road_block(1100, 200).samples), None))
        # wrong step: dropped
        bad = Block(road.channels, road.samples[:10].copy())
        bad.samples[:, 0] = np.arange(10) * 0.002 + 5.0
        pub.publish(to_block(bad, None))
        spin(ex, lambda: len(got['body']) >= 2 and node.dropped >= 1)
        spin(ex, lambda: any(s.level != b'\x00' for d in got['diag'] for s in d.status))
        b0 = from_block(got['body'][0], VehicleStage.output_channels, dt=DT)
        expected = VehicleStage({}, DT).process(road)
        np.testing.assert_allclose(b0.samples, expected.samples, rtol=0, atol=1e-15)
        s0 = from_block(got['state'][0])
        assert s0.channels == node.stage.state_channels
        assert node.continuity.gaps == 1 and node.continuity.missing_samples == 100
        spin(ex, lambda: len(got['odom']) >= 3)
        assert got['odom'][0].child_frame_id == 'body'
        assert got['odom'][1].pose.pose.position.z == pytest.approx(b0.column('heave')[100])

        def warned():
            return [s.message for d in got['diag'] for s in d.status
                    if s.name == 'vehicle_sim' and s.level != b'\x00']
        spin(ex, lambda: any('1 dropped, 1 gap' in m for m in warned()))
    finally:
        ex.shutdown()
        peer.destroy_node()
        node.destroy_node()


def test_node_rejects_bad_parameters(ros_context):
    from rclpy.parameter import Parameter

    from suspension_sim.nodes.vehicle_sim import VehicleSimNode

    from rclpy.exceptions import InvalidParameterValueException

    # rclpy's descriptor range check or the schema: either way the key is named
    with pytest.raises((ParameterError, InvalidParameterValueException), match='body_mass'):
        VehicleSimNode(context=ros_context,
                       parameter_overrides=[Parameter('body_mass', value=-3.0)])
    with pytest.raises(ParameterError, match=r'vehicle_sim\.spring_stiffness'):
        VehicleSimNode(context=ros_context,
                       parameter_overrides=[Parameter('spring_stiffness', value=[1.0, 2.0])])
    with pytest.raises(ParameterError, match=r'vehicle_sim\.model'):
        VehicleSimNode(context=ros_context, parameter_overrides=[Parameter('model', value='bus')])
