"""recorder node: in-process recording with acks and QoS adaptation; SIGKILL of a recorder
process mid-run -> recover -> every block up to at most 1 s before the kill reads back.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from msg_tools.bag import read_bag
from msg_tools.blocks import to_block
from msg_tools.errors import ParameterError

REPO = Path(__file__).resolve().parents[1]


def _block(i, n=10, dt=1e-3, channels=('t', 'd')):
    k = np.arange(i * n, (i + 1) * n)
    return to_block(np.column_stack([k * dt] + [np.full(n, float(i))] * (len(channels) - 1)),
                    list(channels))


@pytest.fixture
def graph(ros_context):
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    nodes = []
    executor = SingleThreadedExecutor(context=ros_context)

    def add(node):
        nodes.append(node)
        executor.add_node(node)
        return node

    def make_node(name):
        return add(Node(name, context=ros_context))

    yield executor, add, make_node
    for node in reversed(nodes):
        executor.remove_node(node)
        node.destroy_node()
    executor.shutdown()


def _recorder(ros_context, tmp_path, topics, **extra):
    from rclpy.parameter import Parameter

    from msg_tools.nodes.recorder import Recorder

    overrides = [Parameter('output_dir', value=str(tmp_path / 'bag')),
                 Parameter('topics', value=list(topics))]
    overrides += [Parameter(k, value=v) for k, v in extra.items()]
    return Recorder(context=ros_context, parameter_overrides=overrides)


def test_records_pipeline_blocks_and_acks_damage(ros_context, graph, tmp_path, spin):
    from diagnostic_msgs.msg import KeyValue
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64MultiArray

    executor, add, make_node = graph
    rec = add(_recorder(ros_context, tmp_path, ['/clock', 'road/profile', 'fatigue/damage']))
    src = make_node('source')
    road = src.create_publisher(Float64MultiArray, 'road/profile', 64)
    damage = src.create_publisher(Float64MultiArray, 'fatigue/damage', 64)
    clock = src.create_publisher(Clock, '/clock', QoSProfile(
        depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
    acks = []
    ack_sub = src.create_subscription(KeyValue, 'pipeline/ack', lambda m: acks.append(m), 64)
    spin(executor, lambda: road.get_subscription_count() > 0 and
         damage.get_subscription_count() > 0 and clock.get_subscription_count() > 0 and
         ack_sub.get_publisher_count() > 0, 10.0)
    sent = []
    for i in range(12):
        msg = _block(i, channels=('t', 'z'))
        road.publish(msg)
        sent.append(('/road/profile', bytes(serialize_message(msg))))
        c = Clock()
        c.clock.nanosec = (i + 1) * 10_000_000
        clock.publish(c)
        d = _block(i, n=1, channels=('t', 'damage_p0'))
        damage.publish(d)
        sent.append(('/fatigue/damage', bytes(serialize_message(d))))
        executor.spin_once(timeout_sec=0.0)
    spin(executor, lambda: len([a for a in acks if a.key == 'recorder']) >= 12, 10.0)
    assert float(acks[-1].value) == 11 * 1e-3     # t of the last (only) sample of block 11
    assert rec.bag.topics['/road/profile'].message_count == 12
    rec_path = rec.bag_path
    rec.close_bag()
    ours = [(m.topic, m.data) for m in read_bag(rec_path)
            if m.topic in ('/road/profile', '/fatigue/damage')]
    counts = {t: [x for x, _ in ours].count(t) for t in ('/road/profile', '/fatigue/damage')}
    assert counts == {'/road/profile': 12, '/fatigue/damage': 12}, counts
    assert sorted(ours) == sorted(sent)
    with AnyReader([rec_path]) as reader:       # checks type hashes, parses definitions
        theirs = sorted((c.topic, bytes(raw)) for c, _, raw in reader.messages()
                        if c.topic != '/clock')
        qos = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}
    assert theirs == sorted(sent)
    assert qos['/road/profile'][0].reliability.name == 'RELIABLE'
    assert qos['/clock'][0].reliability.name == 'BEST_EFFORT'


def test_adapts_qos_and_discovers_types(ros_context, graph, tmp_path, spin):
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64MultiArray, String

    executor, add, make_node = graph
    rec = add(_recorder(ros_context, tmp_path, ['fatigue/stress', '/chatter']))
    src = make_node('source')
    # fatigue/stress is reliable by contract; a best-effort publisher forces an adaptation.
    stress = src.create_publisher(Float64MultiArray, 'fatigue/stress', QoSProfile(
        depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
    chatter = src.create_publisher(String, '/chatter', 10)
    spin(executor, lambda: stress.get_subscription_count() > 0 and
         chatter.get_subscription_count() > 0, 10.0)
    # Discovery done: keep publishing until both topics are in the bag.
    state = {'i': 0}

    def publish():
        stress.publish(_block(state['i']))
        chatter.publish(String(data=f'hello {state["i"]}'))
        state['i'] += 1
    src.create_timer(0.02, publish)
    spin(executor, lambda: {'/fatigue/stress', '/chatter'} <= set(rec.bag.topics) and
         all(t.message_count >= 3 for t in rec.bag.topics.values()), 10.0)
    path = rec.bag_path
    rec.close_bag()
    with AnyReader([path]) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        words = [reader.deserialize(raw, c.msgtype).data for c, _, raw in reader.messages()
                 if c.topic == '/chatter']
    assert types == {'/fatigue/stress': 'std_msgs/msg/Float64MultiArray',
                     '/chatter': 'std_msgs/msg/String'}
    assert words[0].startswith('hello')


def test_bad_damage_block_recorded_not_acked(ros_context, graph, tmp_path, spin):
    from diagnostic_msgs.msg import DiagnosticArray
    from std_msgs.msg import Float64MultiArray

    executor, add, make_node = graph
    rec = add(_recorder(ros_context, tmp_path, ['fatigue/damage']))
    src = make_node('source')
    damage = src.create_publisher(Float64MultiArray, 'fatigue/damage', 64)
    diags = []
    src.create_subscription(DiagnosticArray, '/diagnostics', diags.append, 50)
    spin(executor, lambda: damage.get_subscription_count() > 0, 10.0)
    damage.publish(Float64MultiArray(data=[1.0, 2.0]))       # no layout: malformed
    damage.publish(_block(0, n=1))
    spin(executor, lambda: rec.ack.last_t is not None, 10.0)
    assert rec.bad_damage_blocks == 1
    assert rec.bag.topics['/fatigue/damage'].message_count == 2
    spin(executor, lambda: any(s.name == 'recorder' for d in diags for s in d.status), 5.0)
    status = [s for d in diags for s in d.status if s.name == 'recorder'][-1]
    assert {kv.key: kv.value for kv in status.values}['bad_damage_blocks'] == '1'


def test_bad_parameters(ros_context, tmp_path):
    from rclpy.exceptions import InvalidParameterValueException

    # The descriptor's range (rclpy) or the schema rejects it, both naming the parameter.
    with pytest.raises((ParameterError, InvalidParameterValueException), match='flush_period'):
        _recorder(ros_context, tmp_path, ['road/profile'], flush_period=5.0)
    with pytest.raises(ParameterError, match='recorder.topics'):
        _recorder(ros_context, tmp_path, ['road/profile:nonsense'])
    with pytest.raises(ParameterError, match='an installed message type'):
        _recorder(ros_context, tmp_path, ['/x:no_such_pkg/msg/Thing'])


@pytest.mark.timeout(90)
@pytest.mark.subprocess
def test_sigkill_recorder_process_then_recover(ros_context, graph, tmp_path, spin):
    """Acceptance: SIGKILL mid-run -> recover -> every block up to <= 1 s before the kill."""
    from std_msgs.msg import Float64MultiArray

    from suspension_fatigue.cli import main

    executor, add, make_node = graph
    bag_dir = tmp_path / 'killed'
    proc = subprocess.Popen(
        [sys.executable, '-m', 'msg_tools.nodes.recorder', '--ros-args',
         '-p', f'output_dir:={bag_dir}', '-p', "topics:=['road/profile']",
         '-p', 'flush_period:=0.5'],
        cwd=str(REPO), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        src = make_node('source')
        road = src.create_publisher(Float64MultiArray, 'road/profile', 64)
        spin(executor, lambda: road.get_subscription_count() > 0, 20.0)
        published = []             # wall time [ns] at which block i was published

        def publish():
            road.publish(_block(len(published), n=20))
            published.append(time.time_ns())
        # 100 blocks/s: the recorder's 64-deep reader queue covers a 0.6 s stall of the
        # recorder process on a loaded machine, so no block is dropped before the kill.
        src.create_timer(0.01, publish)
        spin(executor, lambda: len(published) >= 200, 30.0)   # about 2 s of blocks
        t_kill = time.time_ns()
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == -signal.SIGKILL
    assert not (bag_dir / 'metadata.yaml').exists()
    assert main(['recover', str(bag_dir), '--in-place']) == 0
    got = [int(m.data.data[1]) for m in read_bag(bag_dir, decode=True)]
    # a contiguous prefix, nothing altered
    assert got == list(range(len(got))), f'{len(got)} blocks: {got[:5]} ... {got[-5:]}'

    must_have = sum(1 for t in published if t <= t_kill - 1_000_000_000)
    assert len(got) >= must_have > 0
    with AnyReader([bag_dir]) as reader:
        theirs = [int(reader.deserialize(raw, c.msgtype).data[1])
                  for c, _, raw in reader.messages()]
    assert theirs == got


@pytest.mark.timeout(60)
@pytest.mark.subprocess
def test_sigint_closes_the_bag(ros_context, graph, tmp_path, spin):
    """A recorder process started with the project's params file closes its bag on SIGINT."""
    from diagnostic_msgs.msg import KeyValue
    from std_msgs.msg import Float64MultiArray

    executor, add, make_node = graph
    bag_dir = tmp_path / 'clean'
    proc = subprocess.Popen(
        [sys.executable, '-m', 'msg_tools.nodes.recorder', '--ros-args',
         '--params-file', str(REPO / 'config' / 'thesis_vehicle.yaml'),
         '-p', f'output_dir:={bag_dir}'],
        cwd=str(REPO), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        src = make_node('source')
        damage = src.create_publisher(Float64MultiArray, 'fatigue/damage', 64)
        acks = []
        src.create_subscription(KeyValue, 'pipeline/ack', acks.append, 64)
        spin(executor, lambda: damage.get_subscription_count() > 0, 20.0)
        for i in range(5):
            damage.publish(_block(i, n=1))
        # The recorder's ack of the last block proves it has written all five.
        spin(executor, lambda: any(a.value == repr(4e-3) for a in acks), 20.0)
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=20) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert (bag_dir / 'metadata.yaml').is_file()
    with AnyReader([bag_dir]) as reader:
        got = [int(reader.deserialize(raw, c.msgtype).data[1]) for c, _, raw in
               reader.messages() if c.topic == '/fatigue/damage']
    assert got == [0, 1, 2, 3, 4]


# ------------------------------------------------------------- simulation clock, viewer topics
def _log_times_by_topic(bag_dir):
    """{topic: [log_time_ns, ...]} in file (write) order, read by the mcap library."""
    from mcap.reader import make_reader
    out = {}
    with open(next(Path(bag_dir).glob('*.mcap')), 'rb') as f:
        for _schema, channel, message in make_reader(f).iter_messages(log_time_order=False):
            out.setdefault(channel.topic, []).append(message.log_time)
    return out


BODY_CHANNELS = ('t', 'heave', 'pitch', 'roll', 'heave_rate', 'pitch_rate', 'roll_rate')


def test_sim_clock_log_times_and_viewer_topics_in_sim_time(ros_context, graph, tmp_path,
                                                           spin):
    """2 s of simulation in blocks of 100 samples: the bag spans 2 s (not the ~0.1 s of wall
    time), viewer topics hold 50 Hz x 2 s = 100 messages each, log times strictly increase
    per topic, and a live (wall-capped) viewer publisher is not what is recorded.
    """
    from diagnostic_msgs.msg import DiagnosticArray
    from nav_msgs.msg import Odometry
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64MultiArray

    from msg_tools.bag import bag_info

    executor, add, make_node = graph
    rec = add(_recorder(ros_context, tmp_path, [
        '/clock', 'vehicle/body_motion', 'vehicle/odometry', 'mounts/forces',
        'mounts/wrench/fl', 'mounts/wrench/rr', 'fatigue/damage', '/diagnostics']))
    src = make_node('source')
    body = src.create_publisher(Float64MultiArray, 'vehicle/body_motion', 64)
    forces = src.create_publisher(Float64MultiArray, 'mounts/forces', 64)
    damage = src.create_publisher(Float64MultiArray, 'fatigue/damage', 64)
    diag = src.create_publisher(DiagnosticArray, '/diagnostics', 50)
    best_effort = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
    clock = src.create_publisher(Clock, '/clock', best_effort)
    live_odom = src.create_publisher(Odometry, 'vehicle/odometry', best_effort)
    spin(executor, lambda: all(p.get_subscription_count() > 0 for p in
                               (body, forces, damage, diag, clock)), 10.0)
    dt, n, blocks = 1e-3, 100, 20
    rows = {}
    for b in range(blocks):
        k = np.arange(b * n, (b + 1) * n)
        t = k * dt
        motion = np.column_stack([t] + [np.sin(t * (j + 1)) * 1e-2 for j in range(6)])
        rows.update({int(kk): motion[i] for i, kk in enumerate(k)})
        body.publish(to_block(motion, list(BODY_CHANNELS)))
        f = np.column_stack([t] + [np.cos(t * (j + 1)) for j in range(6)])
        forces.publish(to_block(f, ['t', 'fx_fl', 'fy_fl', 'fz_fl', 'fx_rr', 'fy_rr', 'fz_rr']))
        damage.publish(to_block(np.array([[t[-1], 1e-9 * b]]), ['t', 'p0_damage']))
        c = Clock()
        c.clock.sec, c.clock.nanosec = int(t[-1]), int(round((t[-1] % 1) * 1e9))
        clock.publish(c)
        for _ in range(2):                                   # two at one simulation time
            diag.publish(DiagnosticArray())
        live = Odometry()
        live.header.frame_id = 'live'
        live_odom.publish(live)
        executor.spin_once(timeout_sec=0.0)
    spin(executor, lambda: rec.ack.last_t is not None and
         rec.ack.last_t >= (blocks * n - 1) * dt - 1e-9, 10.0)
    path = rec.bag_path
    rec.close_bag()

    info = bag_info(path)
    assert info['duration_s'] == pytest.approx(blocks * n * dt, rel=0.01)
    counts = {t['name']: t['message_count'] for t in info['topics']}
    assert counts['/vehicle/odometry'] == 100 == counts['/mounts/wrench/fl'] == \
        counts['/mounts/wrench/rr']
    assert counts['/vehicle/body_motion'] == blocks
    assert '/mounts/wrench/fr' not in counts                 # not in mounts/forces
    for topic, times in _log_times_by_topic(path).items():
        assert all(b > a for a, b in zip(times, times[1:])), topic
    with AnyReader([path]) as reader:
        conns = {c.topic: c for c in reader.connections}
        odo = [(ts, reader.deserialize(raw, c.msgtype)) for c, ts, raw in
               reader.messages(connections=[conns['/vehicle/odometry']])]
        blocks_at = [ts for _, ts, _ in
                     reader.messages(connections=[conns['/vehicle/body_motion']])]
        wr = [reader.deserialize(raw, c.msgtype) for c, _, raw in
              reader.messages(connections=[conns['/mounts/wrench/rr']])]
    assert blocks_at == [round(((b + 1) * n - 1) * dt * 1e9) for b in range(blocks)]
    assert all(m.header.frame_id == 'world' for _, m in odo)  # ours, not the live ones
    for i, (ts, m) in enumerate(odo):
        k = 20 * i                                            # 50 Hz of 1 kHz samples
        assert ts == m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
        assert ts == pytest.approx(k * dt * 1e9, abs=1)
        assert m.pose.pose.position.z == rows[k][1]
        assert m.twist.twist.linear.z == rows[k][4]
    assert [m.header.frame_id for m in wr[:2]] == ['rr', 'rr']
    assert wr[1].wrench.force.x == pytest.approx(np.cos(0.02 * 4))


@pytest.mark.timeout(120)
def test_recorded_run_spans_the_simulated_duration(ros_env, tmp_path):
    """Acceptance: a recorded one-process run's bag_info duration is the simulated duration
    (1 %), its viewer topics hold viewer_rate_hz messages per simulated second, and log times
    strictly increase per topic.
    """
    from msg_tools.bag import bag_info
    from suspension_fatigue.config import load_pipeline_params
    from suspension_fatigue.nodes.graph import run_one_process

    duration, rate = 3.0, 20.0
    params = load_pipeline_params(None, [f'recorder.viewer_rate_hz={rate}'], duration=duration)
    run_one_process(params, tmp_path / 'bag')
    info = bag_info(tmp_path / 'bag')
    assert info['duration_s'] == pytest.approx(duration, rel=0.01)
    counts = {t['name']: t['message_count'] for t in info['topics']}
    for topic in ('/vehicle/odometry', '/mounts/wrench/fl', '/mounts/wrench/fr',
                  '/mounts/wrench/rl', '/mounts/wrench/rr'):
        assert counts[topic] == duration * rate, topic
    for topic, times in _log_times_by_topic(tmp_path / 'bag').items():
        assert all(b > a for a, b in zip(times, times[1:])), topic
