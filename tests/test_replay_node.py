"""replay node: raw republishing paced by recorded log times (fake wall clock), rate 0, topic
selection, /clock modes, credit-based flow control.
"""
from __future__ import annotations

import numpy as np
import pytest
from rclpy.serialization import serialize_message

from msg_tools.bag_write import BagWriter, qos_profile
from msg_tools.blocks import to_block
from msg_tools.errors import ParameterError

pytestmark = pytest.mark.dds      # in-process nodes on a private Context

F64 = 'std_msgs/msg/Float64MultiArray'
T0 = 1_700_000_000_000_000_000
STEP = 20_000_000           # 20 ms between recorded blocks


def _block(i, n=10, dt=1e-3):
    k = np.arange(i * n, (i + 1) * n)
    return to_block(np.column_stack([k * dt, np.full(n, float(i))]), ['t', 'z'])


@pytest.fixture
def bag(tmp_path):
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import String

    path = tmp_path / 'bag'
    raws = []
    with BagWriter(path) as w:
        w.add_topic('/road/profile', F64, [qos_profile(depth=64)])
        w.add_topic('/clock', 'rosgraph_msgs/msg/Clock',
                    [qos_profile(reliability='best_effort', depth=1)])
        w.add_topic('/chatter', 'std_msgs/msg/String', [qos_profile(depth=10)])
        for i in range(10):
            raw = bytes(serialize_message(_block(i)))
            w.write('/road/profile', raw, T0 + i * STEP)
            raws.append(raw)
            c = Clock()
            c.clock.nanosec = (i + 1) * 10_000_000
            w.write('/clock', bytes(serialize_message(c)), T0 + i * STEP + 1)
        w.write('/chatter', bytes(serialize_message(String(data='bye'))), T0 + 10 * STEP)
    return path, raws


class FakeWall:
    def __init__(self):
        self.ns = 0

    def __call__(self):
        return self.ns


@pytest.fixture
def graph(ros_context):
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    executor = SingleThreadedExecutor(context=ros_context)
    nodes = []

    def add(node):
        nodes.append(node)
        executor.add_node(node)
        return node

    def listener(topics):
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        from std_msgs.msg import Float64MultiArray, String

        node = add(Node('listener', context=ros_context))
        got = {t: [] for t in topics}
        types = {'/road/profile': Float64MultiArray, '/clock': Clock, '/chatter': String}
        for t in topics:
            qos = QoSProfile(depth=64, reliability=ReliabilityPolicy.BEST_EFFORT) \
                if t == '/clock' else QoSProfile(depth=64)
            node.create_subscription(types[t], t, lambda m, t=t: got[t].append(m), qos,
                                     raw=(t == '/road/profile'))
        return node, got

    yield executor, add, listener
    for node in reversed(nodes):
        executor.remove_node(node)
        node.destroy_node()
    executor.shutdown()


def _replay(ros_context, bag_path, wall=None, **params):
    from rclpy.parameter import Parameter

    from msg_tools.nodes.replay import Replay

    overrides = [Parameter('bag', value=str(bag_path)), Parameter('wait_for_subscribers',
                                                                  value=1)]
    overrides += [Parameter(k, value=v) for k, v in params.items()]
    return Replay(context=ros_context, parameter_overrides=overrides, wall_clock=wall)


def test_paced_by_recorded_times(ros_context, graph, bag, spin):
    executor, add, listener = graph
    path, raws = bag
    _, got = listener(['/road/profile', '/clock', '/chatter'])
    wall = FakeWall()
    rep = add(_replay(ros_context, path, wall=wall, rate=2.0))
    spin(executor, lambda: rep.published >= 1, 10.0)        # starts once subscribers match
    for _ in range(20):
        executor.spin_once(timeout_sec=0.01)
    assert rep.published == 2          # only what is due at t0: block 0 and its /clock (+1 ns)
    wall.ns += 45_000_000                                   # 45 ms wall = 90 ms bag at rate 2
    spin(executor, lambda: rep.published_per_topic['/road/profile'] == 5, 5.0)
    for _ in range(20):
        executor.spin_once(timeout_sec=0.01)
    # Blocks at 0, 20, 40, 60, 80 ms are due; the /clock after the 80 ms block is too (+1 ns).
    assert rep.published_per_topic['/road/profile'] == 5
    wall.ns += 10 ** 9
    spin(executor, lambda: rep.finished, 5.0)
    spin(executor, lambda: len(got['/road/profile']) == 10 and got['/chatter'], 5.0)
    assert [bytes(m) for m in got['/road/profile']] == raws    # bytes as recorded, in order
    assert got['/chatter'][0].data == 'bye'


def test_rate_zero_topic_selection_and_recorded_clock(ros_context, graph, bag, spin):
    executor, add, listener = graph
    path, raws = bag
    _, got = listener(['/road/profile', '/clock', '/chatter'])
    rep = add(_replay(ros_context, path, rate=0.0, topics=['road/profile']))
    spin(executor, lambda: rep.finished, 10.0)
    assert set(rep.published_per_topic) == {'/road/profile', '/clock'}   # clock follows
    spin(executor, lambda: len(got['/road/profile']) == 10, 5.0)
    assert [bytes(m) for m in got['/road/profile']] == raws
    assert got['/chatter'] == []


def test_bag_time_clock(ros_context, graph, bag, spin):
    executor, add, listener = graph
    path, _ = bag
    _, got = listener(['/road/profile', '/clock'])
    rep = add(_replay(ros_context, path, rate=0.0, clock='bag_time',
                      topics=['/road/profile']))
    spin(executor, lambda: rep.finished, 10.0)
    spin(executor, lambda: len(got['/clock']) >= 1, 5.0)
    stamps = [m.clock.sec * 10 ** 9 + m.clock.nanosec for m in got['/clock']]
    assert set(stamps) <= {T0 + i * STEP for i in range(11)}       # recorded log times


def test_flow_control_bounds_blocks_in_flight(ros_context, graph, bag, spin):
    from diagnostic_msgs.msg import KeyValue
    from rclpy.node import Node

    executor, add, listener = graph
    path, _ = bag
    listener(['/road/profile'])
    consumer = add(Node('fake_fatigue', context=ros_context))
    ack = consumer.create_publisher(KeyValue, 'pipeline/ack', 64)
    rep = add(_replay(ros_context, path, rate=0.0, topics=['/road/profile'],
                      flow_consumers=['fatigue'], max_blocks_in_flight=3, clock='none'))
    spin(executor, lambda: rep.published_per_topic['/road/profile'] == 3, 10.0)
    for _ in range(30):
        executor.spin_once(timeout_sec=0.01)
    assert rep.published_per_topic['/road/profile'] == 3      # window full: waits for acks
    spin(executor, lambda: ack.get_subscription_count() > 0, 10.0)
    ack.publish(KeyValue(key='fatigue', value=repr(19e-3)))   # blocks 0 and 1 processed
    spin(executor, lambda: rep.published_per_topic['/road/profile'] == 5, 5.0)
    # The consumer keeps up from now on (its ack covers every block sent so far).
    spin(executor, lambda: ack.publish(KeyValue(key='fatigue', value=repr(99e-3)))
         or rep.finished, 5.0)
    assert rep.published_per_topic['/road/profile'] == 10


def test_bad_parameters(ros_context, bag, tmp_path):
    path, _ = bag
    with pytest.raises(ParameterError, match='replay.bag'):
        _replay(ros_context, '')
    with pytest.raises(ParameterError, match='replay.topics'):
        _replay(ros_context, path, topics=['/not/recorded'])
