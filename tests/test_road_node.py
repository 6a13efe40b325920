"""road_profile node in-process: blocks equal the pure stage, flow control, pacing, end."""
from __future__ import annotations

import numpy as np
import pytest

from msg_tools.blocks import Block, from_block
from msg_tools.errors import ParameterError
from suspension_sim.road import CHANNELS, RoadProfileSource

from conftest import spin_until

rclpy = pytest.importorskip('rclpy')


def _param(name, value):
    from rclpy.parameter import Parameter
    return Parameter(name, value=value)


class Probe:
    """Subscribes to the node's outputs in the same context."""

    def __init__(self, ctx, qos_depth=64):
        from diagnostic_msgs.msg import DiagnosticArray, KeyValue
        from rclpy.node import Node
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        from std_msgs.msg import Float64MultiArray

        self.node = Node('probe', context=ctx)
        rel = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=qos_depth,
                         reliability=ReliabilityPolicy.RELIABLE)
        be = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                        reliability=ReliabilityPolicy.BEST_EFFORT)
        self.blocks, self.clocks, self.status = [], [], []
        self.node.create_subscription(
            Float64MultiArray, 'road/profile',
            lambda m: self.blocks.append(from_block(m, CHANNELS, 0.001)), rel)
        self.node.create_subscription(
            Clock, '/clock', lambda m: self.clocks.append(m.clock.sec + m.clock.nanosec * 1e-9),
            be)
        self.node.create_subscription(
            DiagnosticArray, 'diagnostics',
            lambda m: self.status.extend(s.message for s in m.status
                                         if s.name == 'road_profile'), 50)
        self.ack_pub = self.node.create_publisher(KeyValue, 'pipeline/ack', rel)
        self._kv = KeyValue

    def ack(self, name, t):
        self.ack_pub.publish(self._kv(key=name, value=repr(float(t))))


def _executor(ctx, *nodes):
    from rclpy.executors import SingleThreadedExecutor
    ex = SingleThreadedExecutor(context=ctx)
    for n in nodes:
        ex.add_node(n)
    return ex


def _node(ctx, **params):
    from suspension_sim.nodes.road_profile import RoadProfileNode
    return RoadProfileNode(context=ctx, parameter_overrides=[
        _param(k, v) for k, v in params.items()])


def test_node_streams_the_pure_stage_and_finishes(ros_context):
    probe = Probe(ros_context)
    node = _node(ros_context, duration=0.5, block_size=100, seed=4, flow_consumers=['none'],
                 max_blocks_in_flight=60)
    ex = _executor(ros_context, probe.node, node)
    try:
        # Flow control with a consumer that acks everything as soon as it is published.
        def on_block():
            if probe.blocks:
                probe.ack('none', probe.blocks[-1].t[-1])
        spin_until(ex, lambda: (on_block(), 'finished' in probe.status)[1], timeout_sec=10)
        spin_until(ex, lambda: len(probe.blocks) == 5, timeout_sec=5)
        got = Block.concatenate(probe.blocks).samples
        ref = Block.concatenate(iter(RoadProfileSource(
            {'duration': 0.5, 'block_size': 100, 'seed': 4}).next_block, None)).samples
        assert got.tobytes() == ref.tobytes()
        # /clock = time of the last sample of each block (best effort: wait for the last one).
        spin_until(ex, lambda: probe.clocks and probe.clocks[-1] >= 0.4985, timeout_sec=5)
        assert probe.clocks[-1] == pytest.approx(0.499, abs=1e-9)
        assert set(np.round(probe.clocks, 6)) <= {0.099, 0.199, 0.299, 0.399, 0.499}
        assert node.finished and probe.status[-1] == 'finished'
        # Stopped: nothing more is published.
        for _ in range(10):
            ex.spin_once(timeout_sec=0.01)
        assert len(probe.blocks) == 5
    finally:
        ex.shutdown()
        node.destroy_node()
        probe.node.destroy_node()


def test_flow_window_bounds_blocks_in_flight(ros_context):
    probe = Probe(ros_context)
    node = _node(ros_context, duration=0.0, block_size=50, flow_consumers=['fatigue', 'recorder'],
                 max_blocks_in_flight=3)
    ex = _executor(ros_context, probe.node, node)
    try:
        spin_until(ex, lambda: len(probe.blocks) >= 3, timeout_sec=10)
        for _ in range(30):
            ex.spin_once(timeout_sec=0.01)
        assert len(probe.blocks) == 3 and 'waiting for acks' in probe.status
        # One consumer alone frees nothing; the slowest consumer's ack counts.
        probe.ack('fatigue', probe.blocks[1].t[-1])
        for _ in range(20):
            ex.spin_once(timeout_sec=0.01)
        assert len(probe.blocks) == 3
        probe.ack('recorder', probe.blocks[0].t[-1])
        spin_until(ex, lambda: len(probe.blocks) == 4, timeout_sec=5)
        for _ in range(20):
            ex.spin_once(timeout_sec=0.01)
        assert len(probe.blocks) == 4
        t = np.concatenate([b.t for b in probe.blocks])
        np.testing.assert_array_equal(t, np.arange(200) * 0.001)
    finally:
        ex.shutdown()
        node.destroy_node()
        probe.node.destroy_node()


def test_real_time_factor_paces_by_the_wall_clock(ros_context):
    wall = [100.0]
    probe = Probe(ros_context)
    from suspension_sim.nodes.road_profile import RoadProfileNode
    node = RoadProfileNode(context=ros_context, wall_clock=lambda: wall[0],
                           parameter_overrides=[_param('duration', 1.0),
                                                _param('block_size', 100),
                                                _param('real_time_factor', 2.0),
                                                _param('flow_consumers', ['x'])])
    node.flow.consumers = ()          # pacing only in this test
    ex = _executor(ros_context, probe.node, node)
    try:
        spin_until(ex, lambda: len(probe.blocks) >= 1, timeout_sec=5)
        for _ in range(20):
            ex.spin_once(timeout_sec=0.01)
        assert len(probe.blocks) == 1            # block 0 due at wall 0; block 1 at 0.05 s
        wall[0] += 0.2                           # 0.2 s wall * 2 = 0.4 s sim: blocks 1..4 due
        spin_until(ex, lambda: len(probe.blocks) >= 5, timeout_sec=5)
        for _ in range(20):
            ex.spin_once(timeout_sec=0.01)
        assert len(probe.blocks) == 5
    finally:
        ex.shutdown()
        node.destroy_node()
        probe.node.destroy_node()


def test_bad_parameter_names_it(ros_context):
    from rclpy.exceptions import InvalidParameterValueException
    # Out of the declared range: rclpy's descriptor check rejects it first, naming the key.
    with pytest.raises((ParameterError, InvalidParameterValueException), match='speed_kmh'):
        _node(ros_context, speed_kmh=-5.0)
    with pytest.raises(ParameterError, match='road_profile.speed_profile'):
        _node(ros_context, speed_profile=[0.0, 50.0, 1.0])
    with pytest.raises(ParameterError, match='road_profile.road_class'):
        _node(ros_context, road_class='K')
