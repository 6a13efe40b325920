"""The mount_force node in-process: forces equal the pure stage, wrenches decimated, bad
messages dropped and reported, the node keeps running.
"""
import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Float64MultiArray

from msg_tools.blocks import Block, from_block, to_block
from msg_tools.errors import ParameterError
from suspension_sim.mounts_stage import BODY_MOTION_CHANNELS, MountForceStage
from suspension_sim.nodes.mount_force import (PIPELINE_QOS, WRENCH_QOS,
                                              MountForceNode)

pytestmark = pytest.mark.dds      # in-process nodes on a private Context

DT = 0.001


def _body(k0, n, seed=0):
    rng = np.random.default_rng(seed + k0)
    t = (k0 + np.arange(n)) * DT
    vals = rng.normal(size=(n, 9)) * 0.1
    return Block.from_columns(t, vals, BODY_MOTION_CHANNELS)


class _Probe(Node):
    def __init__(self, context):
        super().__init__('probe', context=context)
        self.pub = self.create_publisher(Float64MultiArray, 'vehicle/body_motion', PIPELINE_QOS)
        self.forces, self.wrenches, self.diags = [], [], []
        self.create_subscription(Float64MultiArray, 'mounts/forces',
                                 lambda m: self.forces.append(from_block(m)), PIPELINE_QOS)
        self.create_subscription(WrenchStamped, 'mounts/wrench/a',
                                 lambda m: self.wrenches.append(m), WRENCH_QOS)
        self.create_subscription(DiagnosticArray, 'diagnostics',
                                 lambda m: self.diags.extend(
                                     s for s in m.status if s.name == 'mount_force'), 10)


def test_node_streams_forces_and_reports_bad_messages(ros_context, spin):
    overrides = [Parameter('dt', value=DT), Parameter('wrench_decimation', value=100),
                 Parameter('location', value='corner'),
                 Parameter('mount_names', value=['a', 'b', 'c', 'd'])]
    node = MountForceNode(context=ros_context, parameter_overrides=overrides)
    probe = _Probe(ros_context)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(node)
    ex.add_node(probe)
    try:
        ref = MountForceStage({'location': 'corner', 'mount_names': ['a', 'b', 'c', 'd']}, DT)
        blocks = [_body(0, 250), _body(250, 250)]
        for b in blocks:
            probe.pub.publish(to_block(b, None))
        spin(ex, lambda: len(probe.forces) >= 2)
        expected = Block.concatenate([ref.process(b) for b in blocks])
        got = Block.concatenate(probe.forces)
        assert got.channels == ('t',) + tuple(f'f{x}_{m}' for m in 'abcd' for x in 'xyz')
        np.testing.assert_allclose(got.samples, expected.samples, rtol=0, atol=1e-12)
        # wrenches at sample indices 0, 100, ..., 400 for mount a, frame_id = mount name
        spin(ex, lambda: len(probe.wrenches) >= 5)
        assert probe.wrenches[0].header.frame_id == 'a'
        w = probe.wrenches[1]
        assert w.header.stamp.sec == 0 and w.header.stamp.nanosec == 100_000_000
        assert w.wrench.force.z == pytest.approx(expected.samples[100, 3], abs=1e-12)
        # bad messages: wrong channels, an overlap; then a gap (processed, reported)
        wrong = to_block(Block.from_columns(np.arange(3) * DT, np.zeros((3, 1)), ('t', 'x')),
                         None)
        probe.pub.publish(wrong)
        probe.pub.publish(to_block(_body(400, 10), None))        # overlaps 400..499
        probe.pub.publish(to_block(_body(600, 10), None))        # gap of 100 samples
        spin(ex, lambda: node.dropped >= 2 and node.continuity.gaps >= 1)
        assert node.dropped == 2
        assert node.continuity.missing_samples == 100
        spin(ex, lambda: len(probe.forces) >= 3)
        spin(ex, lambda: any(s.level == DiagnosticStatus.WARN for s in probe.diags))
        warn = [s for s in probe.diags if s.level == DiagnosticStatus.WARN][-1]
        values = {kv.key: kv.value for kv in warn.values}
        assert values['dropped'] == '2'
        # still alive: the next block is processed
        probe.pub.publish(to_block(_body(610, 5), None))
        spin(ex, lambda: len(probe.forces) >= 4)
    finally:
        ex.shutdown()
        node.destroy_node()
        probe.destroy_node()


def test_node_rejects_bad_parameters(ros_context):
    with pytest.raises(ParameterError, match=r'mount_force\.mount_stiffness'):
        MountForceNode(context=ros_context,
                       parameter_overrides=[Parameter('mount_stiffness', value=[1.0, 2.0])])


def test_node_reports_mount_deflection_against_the_allowable(ros_context, spin):
    """/diagnostics carries the mounts' deflection (peak and 3-sigma per axis, as the stage's
    own check computes them) and WARNs, saying what to do, above mount_max_deflection.
    """
    overrides = [Parameter('dt', value=DT), Parameter('location', value='corner'),
                 Parameter('mount_max_deflection', value=1e-6)]   # 1 um: surely exceeded
    node = MountForceNode(context=ros_context, parameter_overrides=overrides)
    probe = _Probe(ros_context)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(node)
    ex.add_node(probe)
    try:
        probe.pub.publish(to_block(_body(0, 250), None))
        spin(ex, lambda: any('mount_deflection' in {kv.key for kv in s.values} and
                             s.level == DiagnosticStatus.WARN for s in probe.diags))
        status = [s for s in probe.diags if s.level == DiagnosticStatus.WARN][-1]
        values = {kv.key: kv.value for kv in status.values}
        flag = node.stage.deflection_check()
        assert not flag['ok']
        assert 'exceeds the allowable' in values['mount_deflection']
        assert float(values['mount_deflection_peak_z_m']) == flag['per_axis']['z']['peak_m']
        assert float(values['mount_deflection_3sigma_x_m']) == \
            flag['per_axis']['x']['three_sigma_m']
        assert 'exceeds the allowable' in status.message
    finally:
        ex.shutdown()
        node.destroy_node()
        probe.destroy_node()
