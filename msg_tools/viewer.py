"""Viewer messages as CDR bytes: ``nav_msgs/Odometry`` and ``geometry_msgs/WrenchStamped`` (pure).

One code path for the viewer topics: the ``vehicle_sim`` and ``mount_force`` nodes publish these
bytes live (``publisher.publish(bytes)``, wall-capped), and the ``recorder`` writes the same
bytes into the bag for the rows :class:`msg_tools.decimate.SimTimeDecimator` picks in
simulation time. No ROS installation is needed: the CDR layout (OMG XCDR1 little endian, as
Fast DDS writes ROS 2 messages: a 4-byte encapsulation header ``00 01 00 00``, then each field
aligned to its own size relative to the end of the header; a string is a uint32 length
including the NUL, then the bytes and the NUL) is written directly, and tests/test_decimate.py
checks it byte for byte against ``rclpy.serialization.serialize_message``.

Field mapping (docs/vehicle.md, docs/mounts.md):

* Odometry (frame ``world``, child ``body``): pose z = heave [m], orientation = R_y(pitch)
  R_x(roll) as a quaternion (ISO 8855, yaw 0), twist linear z = heave rate [m/s], angular x =
  roll rate, y = pitch rate [rad/s]; covariances 0; stamp = simulation time.
* WrenchStamped (frame = the mount name): force [N] of the mount on the component, torque 0;
  stamp = simulation time.
"""
from __future__ import annotations

import struct
from typing import List, Tuple

import numpy as np

__all__ = ['quaternions', 'stamps', 'times_ns', 'odometry_cdr', 'odometry_cdr_rows',
           'wrench_cdr', 'wrench_cdr_rows']

_ENCAPSULATION = b'\x00\x01\x00\x00'
_STAMP = struct.Struct('<iI')
_U32 = struct.Struct('<I')
#: Doubles of an Odometry after its strings: pose (3 + 4), its covariance (36), twist (3 + 3)
#: and its covariance (36).
_ODOM_DOUBLES = 3 + 4 + 36 + 3 + 3 + 36


def quaternions(roll, pitch) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(x, y, z, w)`` arrays of R = R_y(pitch) R_x(roll) (yaw 0), ISO 8855 angles [rad]."""
    roll, pitch = np.asarray(roll, dtype=float), np.asarray(pitch, dtype=float)
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    return sr * cp, cr * sp, -sr * sp, cr * cp


def times_ns(t) -> np.ndarray:
    """Integer nanoseconds (int64, bag log times) of simulation times ``t`` [s]."""
    sec, nanosec = stamps(t)
    return sec * 1_000_000_000 + nanosec


def stamps(t) -> Tuple[np.ndarray, np.ndarray]:
    """``(sec, nanosec)`` int64 arrays (builtin_interfaces/Time) of simulation times ``t`` [s]:
    ``sec = floor(t)``, ``nanosec = round((t - sec) 1e9)`` capped at 999 999 999.
    """
    t = np.asarray(t, dtype=float)
    sec = np.floor(t)
    nanosec = np.minimum(np.rint((t - sec) * 1e9), 999_999_999.0)
    return sec.astype(np.int64), nanosec.astype(np.int64)


def _string(buf: bytearray, text: str) -> None:
    """Append a CDR string (aligned to 4 relative to the payload start)."""
    _align(buf, 4)
    raw = text.encode('utf-8') + b'\x00'
    buf += _U32.pack(len(raw))
    buf += raw


def _align(buf: bytearray, size: int) -> None:
    pos = len(buf) - len(_ENCAPSULATION)
    buf += b'\x00' * ((-pos) % size)


def _layout(frame_ids: Tuple[str, ...]) -> Tuple[bytes, int]:
    """The constant bytes of a message after the stamp (its strings and padding up to the
    doubles) and the offset of the doubles in the payload: the stamp is at offset 4.
    """
    buf = bytearray(_ENCAPSULATION) + _STAMP.pack(0, 0)
    for frame_id in frame_ids:
        _string(buf, frame_id)
    _align(buf, 8)
    return bytes(buf[4 + _STAMP.size:]), len(buf)


def _rows(t, frame_ids: Tuple[str, ...], doubles: np.ndarray) -> List[bytes]:
    """CDR bytes of ``len(t)`` messages ``header(stamp, frame_ids[0]), frame_ids[1:],
    doubles[i]`` built as one byte array (the layout is the same for every row).
    """
    doubles = np.ascontiguousarray(doubles, dtype='<f8')
    n, k = doubles.shape
    middle, offset = _layout(frame_ids)
    size = offset + 8 * k
    out = np.zeros((n, size), dtype=np.uint8)
    out[:, :4] = np.frombuffer(_ENCAPSULATION, dtype=np.uint8)
    sec, nanosec = stamps(t)
    out[:, 4:8] = sec.astype('<i4').view(np.uint8).reshape(n, 4)
    out[:, 8:12] = nanosec.astype('<u4').view(np.uint8).reshape(n, 4)
    out[:, 12:offset] = np.frombuffer(middle, dtype=np.uint8)
    out[:, offset:] = doubles.view(np.uint8).reshape(n, 8 * k)
    raw = out.tobytes()
    return [raw[i * size:(i + 1) * size] for i in range(n)]


def odometry_cdr_rows(t, heave, pitch, roll, heave_rate, pitch_rate,
                      roll_rate) -> List[bytes]:
    """CDR bytes of the ``nav_msgs/Odometry`` of many body-motion samples (arrays of one
    length; the fields of :func:`odometry_cdr`): one message per element, oldest first.
    """
    t = np.asarray(t, dtype=float)
    n = t.size
    d = np.zeros((n, _ODOM_DOUBLES))
    d[:, 2] = heave
    d[:, 3], d[:, 4], d[:, 5], d[:, 6] = quaternions(roll, pitch)
    twist = 3 + 4 + 36
    d[:, twist + 2] = heave_rate
    d[:, twist + 3] = roll_rate
    d[:, twist + 4] = pitch_rate
    return _rows(t, ('world', 'body'), d)


def wrench_cdr_rows(t, frame_id: str, forces) -> List[bytes]:
    """CDR bytes of the ``geometry_msgs/WrenchStamped`` of one mount at many samples.

    Parameters
    ----------
    t : array_like, shape (n,)
        Simulation times [s] (the header stamps).
    frame_id : str
        The mount name.
    forces : array_like, shape (n, 3)
        Force [N] of the mount on the component (component frame); torque is 0.
    """
    forces = np.asarray(forces, dtype=float)
    d = np.zeros((forces.shape[0], 6))
    d[:, :3] = forces
    return _rows(t, (frame_id,), d)


def odometry_cdr(t: float, heave: float, pitch: float, roll: float, heave_rate: float,
                 pitch_rate: float, roll_rate: float) -> bytes:
    """CDR bytes of the ``nav_msgs/Odometry`` of one body-motion sample.

    Parameters
    ----------
    t : float
        Simulation time [s] (the header stamp).
    heave : float
        Heave [m] (pose position z).
    pitch, roll : float
        Body angles [rad] (pose orientation).
    heave_rate : float
        [m/s] (twist linear z).
    pitch_rate, roll_rate : float
        [rad/s] (twist angular y and x).
    """
    return odometry_cdr_rows([t], [heave], [pitch], [roll], [heave_rate], [pitch_rate],
                             [roll_rate])[0]


def wrench_cdr(t: float, frame_id: str, fx: float, fy: float, fz: float) -> bytes:
    """CDR bytes of the ``geometry_msgs/WrenchStamped`` of one mount at one sample.

    Parameters
    ----------
    t : float
        Simulation time [s] (the header stamp).
    frame_id : str
        The mount name.
    fx, fy, fz : float
        Force [N] of the mount on the component (component frame); torque is 0.
    """
    return wrench_cdr_rows([t], frame_id, [[fx, fy, fz]])[0]
