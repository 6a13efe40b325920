"""The imu_motion node: fed by the replay node from an IMU bag, it publishes the offline
stream (suspension_fatigue.replay's code path, the bag read through rosbags) to 1e-12, in one
process (private Context; the mount_force node downstream gives the offline forces too) and as
separate processes; bad messages are dropped and reported on /diagnostics.
"""
from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from imu_synth import simulated_run, synthetic_imu, write_project_bag

REPO = Path(__file__).resolve().parents[1]
CG = [1.8, 0.7, 0.2515]                                    # the corner component's CG
R_IMU = [1.5, 0.3, 0.2515]                                 # 0.5 m from it
RPY = [math.pi, 0.0, math.pi / 2]


@pytest.fixture(scope='module')
def imu_bag(tmp_path_factory):
    """A 2.7 s IMU bag (1.2 s at rest, then the road; offered depth 4096 for the replay node)
    and the offline body-motion stream, read through rosbags (suspension_fatigue.replay's
    functions: the code of ``replay BAG --imu-topic``).
    """
    from msg_tools.blocks import Block
    from suspension_fatigue.replay import imu_body_motion, read_imu_bag
    from suspension_sim.imu import ImuMotionStage
    _, body = simulated_run(1.5, rest=1.2)
    t, f, w = synthetic_imu(body, R_IMU, RPY, seed=3)
    bag = write_project_bag(tmp_path_factory.mktemp('imu') / 'bag', t, f, w)
    stage = ImuMotionStage(_params(), component_cg=CG)
    offline = Block.concatenate(list(imu_body_motion(stage, read_imu_bag(bag, '/imu/data'))))
    return bag, offline, len(t)


def _params():
    return {'imu_position': R_IMU, 'imu_orientation': RPY, 'reference_point': CG,
            'imu_reliability': 'reliable', 'flush_after': 0.3, 'block_size': 250}


def _collector(context):
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray

    from msg_tools.blocks import from_block
    from msg_tools.nodes.common import PIPELINE_QOS
    node = Node('collector', context=context)
    node.blocks = []
    node.create_subscription(Float64MultiArray, 'vehicle/body_motion',
                             lambda m: node.blocks.append(from_block(m)), PIPELINE_QOS)
    return node


def _samples(blocks):
    return sum(b.n for b in blocks)


def test_node_fed_by_a_replayed_bag_gives_the_offline_stream(ros_context, spin, imu_bag):
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from std_msgs.msg import Float64MultiArray

    from msg_tools.blocks import Block, from_block
    from msg_tools.nodes.common import PIPELINE_QOS
    from msg_tools.nodes.replay import Replay
    from suspension_sim.mounts_stage import MountForceStage
    from suspension_sim.nodes.imu_motion import ImuMotionNode
    from suspension_sim.nodes.mount_force import MountForceNode

    bag, offline, n_msgs = imu_bag
    node = ImuMotionNode(context=ros_context, parameter_overrides=[
        Parameter(k, value=v) for k, v in _params().items()])
    mounts = MountForceNode(context=ros_context)               # the corner, defaults
    probe = _collector(ros_context)
    forces = []
    probe.create_subscription(Float64MultiArray, 'mounts/forces',
                              lambda m: forces.append(from_block(m)), PIPELINE_QOS)
    replay = Replay(context=ros_context, parameter_overrides=[
        Parameter('bag', value=str(bag)), Parameter('rate', value=3.0),
        Parameter('wait_for_subscribers', value=1), Parameter('clock', value='none')])
    ex = SingleThreadedExecutor(context=ros_context)
    for n in (node, mounts, probe, replay):
        ex.add_node(n)
    try:
        spin(ex, lambda: replay.finished, 30.0)
        spin(ex, lambda: _samples(probe.blocks) >= offline.n, 10.0)
        assert node.messages == n_msgs
        got = Block.concatenate(probe.blocks)
        assert got.channels == offline.channels and got.n == offline.n
        np.testing.assert_allclose(got.samples, offline.samples, rtol=0, atol=1e-12)
        # and the mount_force node downstream: the offline mount stage's forces
        spin(ex, lambda: _samples(forces) >= offline.n, 10.0)
        expected = MountForceStage({}, 0.001).process(offline)
        np.testing.assert_allclose(Block.concatenate(forces).samples, expected.samples,
                                   rtol=0, atol=1e-12)
    finally:
        ex.shutdown()
        for n in (node, mounts, probe, replay):
            n.destroy_node()


def test_bad_messages_are_dropped_and_reported(ros_context, spin):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import Imu

    from msg_tools.errors import ParameterError
    from suspension_sim.nodes.imu_motion import ImuMotionNode

    with pytest.raises(ParameterError, match=r'imu_motion\.imu_position'):
        ImuMotionNode(context=ros_context,
                      parameter_overrides=[Parameter('imu_position', value=[1.0])])
    from suspension_fatigue.config import default_params_path
    node = ImuMotionNode(context=ros_context, parameter_overrides=[
        Parameter('imu_reliability', value='reliable'), Parameter('block_size', value=50),
        Parameter('mount_params_file', value=str(default_params_path()))])
    np.testing.assert_allclose(node.stage.r_ref, CG, atol=1e-12)    # the corner's CG
    probe = Node('probe', context=ros_context)
    pub = probe.create_publisher(Imu, '/imu/data', 100)
    diags = []
    probe.create_subscription(DiagnosticArray, 'diagnostics', lambda m: diags.extend(
        s for s in m.status if s.name == 'imu_motion'), 50)
    blocks = _collector(ros_context)
    ex = SingleThreadedExecutor(context=ros_context)
    for n in (node, probe, blocks):
        ex.add_node(n)

    def msg(k, az=9.80665):
        m = Imu()
        m.header.stamp.sec, m.header.stamp.nanosec = 100 + k // 400, (k % 400) * 2_500_000
        m.linear_acceleration.z = az
        m.orientation_covariance[0] = -1.0
        return m
    try:
        spin(ex, lambda: pub.get_subscription_count() > 0, 10.0)
        sent = [msg(k, float('nan') if k == 300 else 9.80665) for k in range(600)]
        sent += [msg(100)]                                  # a stamp gone back in time
        sent += [msg(k) for k in range(600, 1000)]
        for i in range(0, len(sent), 50):                   # within the writer's history
            for m in sent[i:i + 50]:
                pub.publish(m)
            spin(ex, lambda: node.messages == min(i + 50, len(sent)), 10.0)
        spin(ex, lambda: any(s.level == DiagnosticStatus.WARN for s in diags), 10.0)
        values = {kv.key: kv.value for kv in
                  [s for s in diags if s.level == DiagnosticStatus.WARN][-1].values}
        assert values['dropped_nonfinite'] == '1' and values['dropped_out_of_order'] == '1'
        spin(ex, lambda: _samples(blocks.blocks) >= 2000, 10.0)   # still streaming, at rest
        assert max(np.abs(b.column('heave_acc')).max() for b in blocks.blocks) < 1e-12
    finally:
        ex.shutdown()
        for n in (node, probe, blocks):
            n.destroy_node()


@pytest.mark.subprocess
def test_separate_processes_give_the_offline_stream(ros_env, spin, imu_bag):
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    from msg_tools.blocks import Block

    bag, offline, _ = imu_bag

    def arg(k, v):
        return ['-p', f'{k}:={v!r}' if isinstance(v, str) else f'{k}:={v}']
    node_args = sum((arg(k, v) for k, v in _params().items()), [])
    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_env['domain_id'])
    procs = []
    ex = SingleThreadedExecutor(context=ctx)
    probe = _collector(ctx)
    ex.add_node(probe)
    try:
        procs.append(subprocess.Popen(
            [sys.executable, '-m', 'suspension_sim.nodes.imu_motion', '--ros-args',
             *node_args], cwd=str(REPO), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE))
        spin(ex, lambda: probe.count_publishers('vehicle/body_motion') > 0, 30.0)
        procs.append(subprocess.Popen(
            [sys.executable, '-m', 'msg_tools.nodes.replay', '--ros-args', '-p',
             f'bag:={bag}', '-p', 'rate:=3.0', '-p', 'wait_for_subscribers:=1', '-p',
             'clock:=none'], cwd=str(REPO), stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL))
        spin(ex, lambda: _samples(probe.blocks) >= offline.n, 40.0)
        got = Block.concatenate(probe.blocks)
        assert got.n == offline.n
        np.testing.assert_allclose(got.samples, offline.samples, rtol=0, atol=1e-12)
        assert procs[1].wait(timeout=20) == 0
    finally:
        for p in procs:
            if p.poll() is None:
                p.terminate()
                p.wait(timeout=10)
        ex.shutdown()
        probe.destroy_node()
        rclpy.try_shutdown(context=ctx)
