"""A synthetic IMU on a simulated run, and IMU files written by independent writers (tests).

The simulated run: the vehicle stands at rest and level for ``rest`` s, then drives the road
(each wheel's profile shifted to start at 0, so the start is continuous). The IMU signal is
what that run's own small-motion kinematics gives at the IMU point, written here without the
project's IMU code: specific force ``R^T (0, 0, g)`` (gravity rotated exactly by the body's
pitch and roll) ``+ (0, 0, heave_acc) + alpha x r`` in body axes, angular rate ``(roll_rate,
pitch_rate, 0)``, both rotated into the sensor frame ``v_s = R_bs^T v_b``; sampled at jittered
times, with white noise of given densities and constant biases. The second-order products a
real IMU senses besides (centripetal ``omega x (omega x r)``, ``pitch * heave_acc``) are absent
from the linear simulation, so they are left out of its IMU (``exact=True`` adds them).
"""
from __future__ import annotations

import math

import numpy as np

G = 9.80665

#: An industrial MEMS IMU (docs/imu.md, "Accuracy"): noise densities and constant biases
#: (the gyro of the VectorNav VN-100 class, 0.0035 deg/s/sqrt(Hz); a 60 ug/sqrt(Hz)
#: accelerometer: the accelerometer's noise is a floor of the horizontal forces, see there).
ACCEL_NOISE_DENSITY = 60e-6 * G                    # m/s^2/sqrt(Hz) (60 ug/sqrt(Hz))
GYRO_NOISE_DENSITY = math.radians(0.0035)          # rad/s/sqrt(Hz) (0.0035 deg/s/sqrt(Hz))
ACCEL_BIAS = (0.05, -0.04, 0.08)                   # m/s^2 (5 to 8 mg)
GYRO_BIAS = (0.002, -0.003, 0.001)                 # rad/s (0.06 to 0.17 deg/s)


def rpy_matrix(roll, pitch, yaw):
    """Rz(yaw) Ry(pitch) Rx(roll), written out independently of suspension_sim.imu."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr]])


def simulated_run(duration=10.0, rest=2.0, overrides=()):
    """(params, body-motion Block) of the simulated run (vehicle stage on the road)."""
    from msg_tools.blocks import Block
    from suspension_fatigue.config import load_pipeline_params
    from suspension_fatigue.pipeline import road_blocks
    from suspension_sim.vehicle import VehicleStage

    p = load_pipeline_params(None, [f'road_profile.duration={duration}', *overrides])
    road = Block.concatenate(list(road_blocks(p)))
    s = road.samples.copy()
    s[:, 1:5] -= s[0, 1:5]
    s = np.vstack([np.zeros((int(round(rest / p.dt)), s.shape[1])), s])
    s[:, 0] = np.arange(s.shape[0]) * p.dt
    return p, VehicleStage(p['vehicle_sim'], p.dt).process(Block(road.channels, s))


def synthetic_imu(body, r_imu, rpy=(0.0, 0.0, 0.0), rate=400.0, jitter=0.1, seed=1,
                  accel_noise=ACCEL_NOISE_DENSITY, gyro_noise=GYRO_NOISE_DENSITY,
                  accel_bias=ACCEL_BIAS, gyro_bias=GYRO_BIAS, exact=False):
    """(t [s], f_s (n, 3) [m/s^2], w_s (n, 3) [rad/s]) of an IMU at ``r_imu`` (body frame from
    the body CG) with sensor orientation ``rpy`` in the body: samples at ``k / rate`` plus a
    uniform jitter of +-``jitter`` steps (the first at 0), white noise of the given densities
    over the Nyquist band, constant biases.
    """
    rng = np.random.default_rng(seed)
    t = body.t
    n = int(t[-1] * rate)
    ts = np.arange(n) / rate + rng.uniform(-jitter, jitter, n) / rate
    ts[0] = 0.0
    ts = ts[(ts >= 0) & (ts <= t[-1])]
    c = {k: np.interp(ts, t, body.column(k)) for k in body.channels[1:]}
    sp, cp = np.sin(c['pitch']), np.cos(c['pitch'])
    sr, cr = np.sin(c['roll']), np.cos(c['roll'])
    up = np.column_stack([-sp, sr * cp, cr * cp])          # world up in body axes
    zero = np.zeros_like(ts)
    w = np.column_stack([c['roll_rate'], c['pitch_rate'], zero])
    alpha = np.column_stack([c['roll_acc'], c['pitch_acc'], zero])
    r = np.asarray(r_imu, dtype=float)
    f = G * up + np.cross(alpha, r)
    if exact:
        f += up * c['heave_acc'][:, None] + np.cross(w, np.cross(w, r))
    else:
        f[:, 2] += c['heave_acc']
    R = rpy_matrix(*rpy)
    band = math.sqrt(rate / 2)
    f_s = f @ R + rng.normal(0.0, accel_noise * band, f.shape) + np.asarray(accel_bias)
    w_s = w @ R + rng.normal(0.0, gyro_noise * band, w.shape) + np.asarray(gyro_bias)
    return ts, f_s, w_s


T0_NS = 1_765_000_000_000_000_000


def _imu_msg(store, ns, f, w, frame='imu_link', ros1=False):
    Imu = store.types['sensor_msgs/msg/Imu']
    Header = store.types['std_msgs/msg/Header']
    Time = store.types['builtin_interfaces/msg/Time']
    Vector3 = store.types['geometry_msgs/msg/Vector3']
    Quaternion = store.types['geometry_msgs/msg/Quaternion']
    stamp = Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))
    header = Header(seq=0, stamp=stamp, frame_id=frame) if ros1 else \
        Header(stamp=stamp, frame_id=frame)
    cov = np.zeros(9)
    ocov = cov.copy()
    ocov[0] = -1.0                                          # no orientation
    return Imu(header=header, orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0),
               orientation_covariance=ocov,
               angular_velocity=Vector3(x=float(w[0]), y=float(w[1]), z=float(w[2])),
               angular_velocity_covariance=cov,
               linear_acceleration=Vector3(x=float(f[0]), y=float(f[1]), z=float(f[2])),
               linear_acceleration_covariance=cov)


def stamps_ns(t):
    """Header stamps [ns] of sample times ``t`` [s] (rounded to the ns)."""
    return T0_NS + np.rint(np.asarray(t) * 1e9).astype(np.int64)


def write_rosbag2(path, t, f, w, storage='mcap', topic='/imu/data'):
    """A rosbag2 bag written by ``rosbags`` (not the project): sensor_msgs/Imu on ``topic``."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_HUMBLE)
    plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        conn = writer.add_connection(topic, 'sensor_msgs/msg/Imu', typestore=store)
        for ns, fi, wi in zip(stamps_ns(t), f, w):
            raw = store.serialize_cdr(_imu_msg(store, ns, fi, wi), 'sensor_msgs/msg/Imu')
            writer.write(conn, int(ns), bytes(raw))
    return path


def write_rosbag1(path, t, f, w, topic='/imu/data'):
    """A ROS 1 bag written by ``rosbags.rosbag1.Writer``."""
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS1_NOETIC)
    with Writer(path) as writer:
        conn = writer.add_connection(topic, 'sensor_msgs/msg/Imu', typestore=store)
        for ns, fi, wi in zip(stamps_ns(t), f, w):
            raw = store.serialize_ros1(_imu_msg(store, ns, fi, wi, ros1=True),
                                       'sensor_msgs/msg/Imu')
            writer.write(conn, int(ns), bytes(raw))
    return path


def write_csv(path, t, f, w):
    """An IMU logger CSV (header t,ax,ay,az,wx,wy,wz), full float precision."""
    rows = ['t,ax,ay,az,wx,wy,wz']
    rows += [','.join(repr(float(v)) for v in (ti, *fi, *wi)) for ti, fi, wi in zip(t, f, w)]
    path.write_text('\n'.join(rows) + '\n')
    return path


def write_project_bag(path, t, f, w, depth=4096, topic='/imu/data'):
    """The same IMU messages in an MCAP bag of the project's own writer, with an offered
    KEEP_LAST ``depth`` (the replay node's publisher depth: a replay at speed within one busy
    executor must not overrun a 64-deep writer history).
    """
    from rosbags.typesys import Stores, get_typestore

    from msg_tools.bag_write import BagWriter, qos_profile
    store = get_typestore(Stores.ROS2_HUMBLE)
    with BagWriter(path) as writer:
        writer.add_topic(topic, 'sensor_msgs/msg/Imu', [qos_profile(depth=depth)])
        for ns, fi, wi in zip(stamps_ns(t), f, w):
            raw = store.serialize_cdr(_imu_msg(store, ns, fi, wi), 'sensor_msgs/msg/Imu')
            writer.write(topic, bytes(raw), int(ns))
    return path
