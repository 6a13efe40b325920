"""road_profile node in-process: blocks equal the pure stage, flow control, pacing, end."""
from __future__ import annotations

import numpy as np
import pytest

from msg_tools.blocks import Block, from_block
from msg_tools.errors import ParameterError
from suspension_sim.road import CHANNELS, RoadProfileSource

from conftest import spin_until

pytestmark = pytest.mark.dds      # in-process nodes on a private Context


def _param(name, value):
    from rclpy.parameter import Parameter
    return Parameter(name, value=value)


def _no_gate():
    """``wait_for: []`` (an empty array needs its type spelled out)."""
    from rclpy.parameter import Parameter
    return Parameter('wait_for', Parameter.Type.STRING_ARRAY, [])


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
    gate = [] if 'wait_for' in params else [_no_gate()]
    return RoadProfileNode(context=ctx, parameter_overrides=gate + [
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
                                                _param('flow_consumers', ['x']),
                                                _no_gate()])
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


def _diag(name, **values):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    st = DiagnosticStatus(name=name, message='waiting')
    st.values = [KeyValue(key=k.replace('__', '/'), value=str(v)) for k, v in values.items()]
    return DiagnosticArray(status=[st])


def test_source_waits_until_every_node_waited_for_has_matched(ros_context):
    """The start gate: one subscriber is not enough; every node of wait_for must report its
    writers matched, and the source says what it still waits for.
    """
    from diagnostic_msgs.msg import DiagnosticArray
    from msg_tools.nodes.common import DIAGNOSTICS_QOS
    probe = Probe(ros_context)              # one road/profile reader (as a recorder would be)
    diag_pub = probe.node.create_publisher(DiagnosticArray, '/diagnostics', DIAGNOSTICS_QOS)
    node = _node(ros_context, duration=0.3, block_size=100, flow_consumers=['none'],
                 wait_for=['vehicle_sim', 'mount_force', 'fatigue'])
    ex = _executor(ros_context, probe.node, node)
    try:
        for _ in range(30):
            ex.spin_once(timeout_sec=0.01)
        assert probe.blocks == []
        waiting = [s for s in probe.status if s.startswith('waiting for ')]
        assert any('vehicle_sim (not on /diagnostics yet)' in s and
                   'mount_force (not on /diagnostics yet)' in s for s in waiting), waiting
        # vehicle_sim's writer has matched mount_force; mount_force has not matched fatigue.
        diag_pub.publish(_diag('vehicle_sim', matched_vehicle__body_motion=1))
        diag_pub.publish(_diag('mount_force', matched_mounts__forces=0))
        diag_pub.publish(_diag('fatigue', matched_fatigue__damage=0,
                               matched_pipeline__ack=1))
        spin_until(ex, lambda: any('mounts/forces matched 0/1 reader(s)' in s
                                   for s in probe.status), timeout_sec=5)
        assert probe.blocks == [] and not any('vehicle/body_motion' in s for s in
                                              probe.status[-1:])
        diag_pub.publish(_diag('mount_force', matched_mounts__forces=1))
        spin_until(ex, lambda: len(probe.blocks) >= 1, timeout_sec=5)
        assert node.gate.open
    finally:
        ex.shutdown()
        node.destroy_node()
        probe.node.destroy_node()


def test_source_stops_on_a_foreign_publisher(ros_context):
    """Another graph's vehicle_sim-like publisher on /vehicle/body_motion: the source stops
    with one line naming it, the topic and the domain.
    """
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray
    from msg_tools.nodes.common import PIPELINE_QOS
    intruder = Node('intruder', context=ros_context)
    intruder.create_publisher(Float64MultiArray, '/vehicle/body_motion', PIPELINE_QOS)
    node = _node(ros_context, duration=0.3, block_size=100, flow_consumers=['none'],
                 wait_for=['vehicle_sim'])
    ex = _executor(ros_context, intruder, node)
    try:
        spin_until(ex, lambda: node.error is not None, timeout_sec=5)
        domain = ros_context.get_domain_id()
        assert str(node.error) == (f'foreign publisher /intruder on /vehicle/body_motion in '
                                   f'domain {domain}: another graph runs on this domain; use '
                                   'a free --domain-id')
        assert node.finished and node.blocks_published == 0
    finally:
        ex.shutdown()
        node.destroy_node()
        intruder.destroy_node()


def test_source_process_spin_ends_when_done(ros_context):
    """exit_when_done: the node's process loop returns once the duration is published and
    acknowledged (here: no flow consumers, no gate).
    """
    from rclpy.parameter import Parameter
    from suspension_sim.nodes.road_profile import RoadProfileNode, _spin
    node = RoadProfileNode(context=ros_context, parameter_overrides=[
        _no_gate(), Parameter('flow_consumers', Parameter.Type.STRING_ARRAY, []),
        _param('min_subscribers', 0), _param('duration', 0.3), _param('block_size', 100)])
    try:
        _spin(node)
        assert node.done and node.blocks_published == 3
    finally:
        node.destroy_node()
