"""Viewer decimation: simulation-time candidates, wall-clock cap."""
import numpy as np

from msg_tools.decimate import ViewerDecimator


class FakeClock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def test_no_cap_publishes_every_candidate():
    d = ViewerDecimator(10, 0.0)
    assert d.rows(np.arange(0, 50)).tolist() == [0, 10, 20, 30, 40]


def test_cap_limits_messages_per_wall_second_newest_first():
    clock = FakeClock()
    d = ViewerDecimator(10, 20.0, burst=10, clock=clock)
    assert d.rows(np.arange(0, 500)).tolist() == list(range(400, 500, 10))   # burst
    clock.t = 0.1                       # 0.1 s of wall time -> 2 tokens
    assert d.rows(np.arange(500, 1000)).tolist() == [480, 490]   # rows of samples 980, 990
    clock.t = 10.0                      # real time: bucket refilled, all candidates pass
    assert len(d.rows(np.arange(1000, 1050))) == 5


# ------------------------------------------------------------- simulation-time decimation
from msg_tools.decimate import SimTimeDecimator  # noqa: E402


def test_sim_time_rate_one_row_per_period_across_blocks():
    dt, rate = 1e-3, 50.0
    d = SimTimeDecimator(rate)
    picked = []
    for b in range(7):                                 # blocks of 333 samples (not aligned)
        k = np.arange(b * 333, (b + 1) * 333)
        picked += (k[d.rows(k * dt)]).tolist()
    n = 7 * 333
    # one row per 1/50 s: samples 0, 20, 40, ... (t = k dt exactly on the period starts)
    assert picked == list(range(0, n, 20))
    assert len(picked) == int(np.ceil(n * dt * rate))


def test_sim_time_rate_independent_of_block_size_and_ignores_repeats():
    dt = 1e-3
    t = np.arange(5000) * dt
    ref = SimTimeDecimator(30.0).rows(t).tolist()
    for size in (1, 7, 1000):
        d = SimTimeDecimator(30.0)
        got = []
        for s in range(0, t.size, size):
            got += (s + d.rows(t[s:s + size])).tolist()
        assert got == ref, size
    d = SimTimeDecimator(30.0)
    d.rows(t[:1000])
    assert d.rows(t[500:1000]).size == 0              # samples already covered: none again
    assert len(ref) == int(np.ceil(5.0 * 30.0))


def test_sim_time_rate_must_be_positive():
    import pytest

    from msg_tools.errors import ParameterError
    with pytest.raises(ParameterError, match='viewer_rate_hz'):
        SimTimeDecimator(0.0)


# ------------------------------------------------------------- viewer CDR and log times
def test_viewer_cdr_decodes_with_rclpy_and_rosbags():
    """Our CDR bytes against two independent decoders (rclpy's and rosbags' Kilted store)."""
    from geometry_msgs.msg import WrenchStamped
    from nav_msgs.msg import Odometry
    from rclpy.serialization import deserialize_message
    from rosbags.typesys import Stores, get_typestore

    from msg_tools.viewer import odometry_cdr, wrench_cdr
    store = get_typestore(Stores.ROS2_KILTED)
    t, heave, pitch, roll, vz, wy, wx = 12.345, 0.01, 0.02, -0.03, 0.4, 0.5, 0.6
    raw = odometry_cdr(t, heave, pitch, roll, vz, wy, wx)
    ours = deserialize_message(raw, Odometry)
    theirs = store.deserialize_cdr(raw, 'nav_msgs/msg/Odometry')
    for m in (ours, theirs):
        assert (m.header.stamp.sec, m.header.stamp.nanosec) == (12, 345_000_000)
        assert (m.header.frame_id, m.child_frame_id) == ('world', 'body')
        assert m.pose.pose.position.z == heave
        assert (m.twist.twist.linear.z, m.twist.twist.angular.x, m.twist.twist.angular.y) == \
            (vz, wx, wy)
        q = m.pose.pose.orientation
        # R = Ry(pitch) Rx(roll) from the quaternion: the body z axis (third column)
        # is (sin(pitch) cos(roll), -sin(roll), cos(pitch) cos(roll)).
        x, y, z, w = q.x, q.y, q.z, q.w
        col = (2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y))
        assert np.allclose(col, (np.sin(pitch) * np.cos(roll), -np.sin(roll),
                                 np.cos(pitch) * np.cos(roll)), atol=1e-15)
    raw = wrench_cdr(0.5, 'rear_left', 1.5, -2.5, 3.5)
    for m in (deserialize_message(raw, WrenchStamped),
              store.deserialize_cdr(raw, 'geometry_msgs/msg/WrenchStamped')):
        assert (m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id) == \
            (0, 500_000_000, 'rear_left')
        assert (m.wrench.force.x, m.wrench.force.y, m.wrench.force.z) == (1.5, -2.5, 3.5)
        assert (m.wrench.torque.x, m.wrench.torque.y, m.wrench.torque.z) == (0, 0, 0)


def test_sim_clock_log_times():
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock

    from msg_tools.blocks import to_block
    from msg_tools.sim_clock import SimClockStamper
    s = SimClockStamper()
    assert s.log_time('/diagnostics') == 0                  # before any simulation time
    assert s.log_time('/diagnostics') == 1                  # same time again: +1 ns
    block = to_block(np.column_stack([np.arange(100, 200) * 1e-3, np.zeros(100)]), ['t', 'z'])
    raw = bytes(serialize_message(block))
    assert s.stamp('/road/profile', 'std_msgs/msg/Float64MultiArray', raw) == 199_000_000
    c = Clock()
    c.clock.sec, c.clock.nanosec = 3, 250
    assert s.stamp('/clock', 'rosgraph_msgs/msg/Clock', bytes(serialize_message(c))) == \
        3_000_000_250
    assert s.log_time('/diagnostics') == 3_000_000_250      # the latest simulation time
    # a block repeated (or behind): strictly after the topic's previous log time
    assert s.stamp('/road/profile', 'std_msgs/msg/Float64MultiArray', raw) == 199_000_001
    # a damage block behind /clock keeps its own time; the clock does not go back
    assert s.log_time('/fatigue/damage', 1_000_000_000) == 1_000_000_000
    assert s.now_ns == 3_000_000_250
    # not a block: the latest simulation time
    assert s.stamp('/x', 'std_msgs/msg/Float64MultiArray', b'\x00\x01\x00\x00') == 3_000_000_250


def test_viewer_rows_equal_rosbags_serialization():
    """The row builders (what the recorder and the nodes write) byte for byte against
    rosbags' serialiser (zero padding, as ours) of messages filled field by field.
    """
    from rosbags.typesys import Stores, get_typestore

    from msg_tools.viewer import odometry_cdr_rows, wrench_cdr_rows
    store = get_typestore(Stores.ROS2_KILTED)
    T = store.types
    rng = np.random.default_rng(3)
    t = np.concatenate([np.arange(0, 3, 0.02), [1.0 - 1e-10, 7.9999999996, 12345.6789]])

    def header(ti, frame):
        sec = int(np.floor(ti))
        nanosec = min(int(round((ti - sec) * 1e9)), 999_999_999)
        return T['std_msgs/msg/Header'](T['builtin_interfaces/msg/Time'](sec, nanosec), frame)

    vec, zeros36 = T['geometry_msgs/msg/Vector3'], np.zeros(36)
    f = rng.normal(scale=200.0, size=(t.size, 3))
    for raw, ti, fi in zip(wrench_cdr_rows(t, 'rear_left', f), t, f):
        m = T['geometry_msgs/msg/WrenchStamped'](header(ti, 'rear_left'), T[
            'geometry_msgs/msg/Wrench'](vec(*(float(v) for v in fi)), vec(0.0, 0.0, 0.0)))
        assert raw == bytes(store.serialize_cdr(m, 'geometry_msgs/msg/WrenchStamped'))
    a = rng.normal(scale=0.05, size=(t.size, 6))
    for raw, ti, (heave, pitch, roll, vz, wy, wx) in zip(odometry_cdr_rows(t, *a.T), t, a):
        cr, sr, cp, sp = np.cos(roll / 2), np.sin(roll / 2), np.cos(pitch / 2), np.sin(pitch / 2)
        pose = T['geometry_msgs/msg/Pose'](
            T['geometry_msgs/msg/Point'](0.0, 0.0, float(heave)),
            T['geometry_msgs/msg/Quaternion'](float(sr * cp), float(cr * sp), float(-sr * sp),
                                              float(cr * cp)))
        twist = T['geometry_msgs/msg/Twist'](vec(0.0, 0.0, float(vz)),
                                             vec(float(wx), float(wy), 0.0))
        m = T['nav_msgs/msg/Odometry'](
            header(ti, 'world'), 'body',
            T['geometry_msgs/msg/PoseWithCovariance'](pose, zeros36),
            T['geometry_msgs/msg/TwistWithCovariance'](twist, zeros36))
        assert raw == bytes(store.serialize_cdr(m, 'nav_msgs/msg/Odometry'))


def test_sim_clock_log_times_of_many_equal_one_by_one():
    """log_times against the rule written out message by message: each log time is its own
    simulation time, or 1 ns after the topic's previous one when that is not earlier.
    """
    from msg_tools.sim_clock import SimClockStamper
    rng = np.random.default_rng(9)
    many = SimClockStamper()
    last, now = None, 0
    for _ in range(20):
        sim = np.sort(rng.integers(0, 10 ** 6, size=int(rng.integers(0, 30))))
        if rng.random() < 0.3:
            sim = sim[::-1].copy()          # behind, repeated
        expected = []
        for v in sim.tolist():
            now = max(now, v)
            last = v if last is None or v > last else last + 1
            expected.append(last)
        assert many.log_times('/x', sim).tolist() == expected
        assert many.now_ns == now
