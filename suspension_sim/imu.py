"""IMU samples to the body-motion stream of the ``mount_force`` stage (pure: numpy/scipy only).

A strapdown IMU measures, in its own sensor frame, the specific force ``f = a - g_vec`` (the
acceleration of its point minus gravity: ``+g`` upwards at rest) [m/s^2] and the angular rate
``omega`` [rad/s]; some drivers add an orientation quaternion. :class:`ImuMotionStage` turns
those samples into the ``/vehicle/body_motion`` stream (:data:`BODY_MOTION_CHANNELS`, body CG,
ISO 8855 axes, uniform step ``dt``) that :class:`~suspension_sim.mounts_stage.MountForceStage`
takes, so the mount forces, stress and damage run on a real vehicle. ``docs/imu.md`` has the
derivation and the limits; in short:

1. **Frames.** ``v_body = R_bs v_sensor`` with ``R_bs = Rz(yaw) Ry(pitch) Rx(roll)`` of
   ``imu_orientation`` (the sensor frame in the body frame, roll-pitch-yaw as in ROS).
2. **Resampling.** Each channel is interpolated at the points of a uniform grid of step
   ``h = dt / L`` (``L = ceil(imu_rate dt)``, at least 1) by the local cubic through the two
   samples around the point and their outer neighbours (Lagrange on the jittered times; a
   straight line across and beside a gap), then filtered by a linear-phase FIR low-pass
   (Kaiser window, 60 dB; pass band to ``0.4 min(imu_rate, 1/dt)``, stop band from
   ``min(imu_rate - pass, 1/(2 dt))``: the images of the interpolation and the aliases of the
   decimation; the angular rate with its own pass band ``rate_cutoff_hz``, same length) whose
   group delay is compensated (the output for time ``t`` is computed once input up to ``t +
   delay`` has arrived: latency, not a time shift), and decimated by ``L``. A step longer
   than ``gap_factor`` nominal steps is a gap: bridged, counted and reported.
3. **Angular acceleration** ``alpha`` by the central difference of the filtered rate,
   ``(omega[n+1] - omega[n-1]) / (2 dt)`` (relative error ``(2 pi f dt)^2 / 6``: 0.1 % at
   12 Hz for dt = 1 ms); the yaw rate first gets its own, narrower band
   (``yaw_rate_cutoff_hz``, 5 Hz, stop band from 15 Hz; Kaiser, 60 dB, on the output grid):
   a differentiator with a matched low-pass. ``alpha_z`` times a horizontal lever arm is
   horizontal acceleration at the component, and the body's yaw lies below ~2 Hz, while
   the differentiated noise of the yaw gyro would load the horizontal mount modes. Every
   channel is delayed by the half length of that FIR (latency, not a time shift).
4. **Rigid-body kinematics** from the IMU to the reference point ``r_P`` (the component CG):
   ``f_P = f_I + alpha x d + omega x (omega x d)``, ``d = r_P - imu_position``.
5. **Gravity and bias.** The specific force of gravity at rest ``g_ref`` in body axes is
   ``R_wb^T (0, 0, g)`` from the message's orientation (``R_wb = R_ws R_bs^T``) when
   ``use_orientation`` and the first sample's orientation is valid
   (``orientation_covariance[0] != -1``, sensor_msgs/Imu), else the level body ``(0, 0, g)``.
   The stream starts at rest: the accelerometer bias ``b`` is the mean of ``f_P - g_ref``
   over the first ``bias_init_time`` (the static mean, removed with gravity); held, or
   tracked by an exponential mean (``bias_time_constant``). ``f = f_P - b``.
6. **The stream.** The mount stage's equations are relative to the body: it needs the base's
   specific force and angular acceleration only (no displacement, no double integration).
   The channels are the body motion whose linear transport to ``r_P`` (what the stage does)
   gives exactly ``f`` and ``alpha`` there: ``heave_acc = f_z - g - y_P alpha_x + x_P
   alpha_y``, ``pitch = (z_P alpha_y - f_x) / g``, ``roll = (f_y + z_P alpha_x) / g`` (the
   tilt of the gravito-inertial force, which the stage's tilt term ``m g (pitch, -roll, 0)``
   loads the component with), ``pitch_acc, roll_acc = alpha_y, alpha_x``, ``pitch_rate,
   roll_rate = omega_y, omega_x``; ``heave_rate`` and ``heave`` (unused by the mount stage)
   are high-pass integrals of ``heave_acc`` (``1 / (s + w_c)`` twice, bilinear, corner
   ``heave_cutoff_hz``): drift-free, without the motion below the corner.

Streaming with explicit state: any split of the samples into calls gives the same output
(1e-12; the output blocks are aligned to multiples of ``block_size`` sample indices).
"""
from __future__ import annotations

import math
from typing import Dict, List, Optional

import numpy as np

from msg_tools.blocks import Block
from msg_tools.errors import BlockError, ParameterError, StateError
from msg_tools.params import Param, ParamSchema

__all__ = ['IMU_MOTION_SCHEMA', 'BODY_MOTION_CHANNELS', 'ImuMotionStage', 'rotation_rpy',
           'quaternion_matrix', 'imu_message_rows', 'read_imu_csv', 'CSV_COLUMNS']

NODE = 'imu_motion'

#: The body-motion channels (``suspension_sim.mounts_stage.BODY_MOTION_CHANNELS``).
BODY_MOTION_CHANNELS = ('t', 'heave', 'pitch', 'roll', 'heave_rate', 'pitch_rate', 'roll_rate',
                        'heave_acc', 'pitch_acc', 'roll_acc')

#: Columns of an IMU logger CSV (docs/imu.md): s, m/s^2 (sensor frame, gravity included), rad/s.
CSV_COLUMNS = ('t', 'ax', 'ay', 'az', 'wx', 'wy', 'wz')

#: Samples that fix the nominal IMU rate (median step) when ``imu_rate_hz`` is 0.
RATE_SAMPLES = 17
#: Stop-band attenuation of the anti-alias FIR [dB].
FIR_ATTENUATION_DB = 60.0

IMU_MOTION_SCHEMA = ParamSchema(NODE, (
    Param('imu_topic', '/imu/data', 'sensor_msgs/Imu topic to subscribe to (node)'),
    Param('imu_position', (0.0, 0.0, 0.0), 'IMU position in the body frame from the body CG '
          '(x forward, y left, z up), as every other body point', 'm', length=3, min=-20.0,
          max=20.0),
    Param('imu_orientation', (0.0, 0.0, 0.0), '[roll, pitch, yaw] of the sensor frame in the '
          'body frame (R = Rz(yaw) Ry(pitch) Rx(roll), as ROS RPY)', 'rad', length=3,
          min=-7.0, max=7.0),
    Param('use_orientation', True, "use the message's orientation as the gravity reference "
          'when the first sample has one (orientation_covariance[0] != -1); else the level '
          'body (the static mean is removed)'),
    Param('gravity', 9.80665, 'local gravity: converts the horizontal specific force into the '
          "stream's pitch and roll (the mount stage multiplies them by mount_force.gravity)",
          'm/s^2', min=1.0, max=100.0),
    Param('reference_point', (), 'point the rigid-body kinematics carries the motion to, '
          'in the body frame from the body CG; empty = the component CG of the mount_force '
          'section (offline; the node reads it from mount_params_file, else the body CG)',
          'm', element=float, length=(0, 3), min=-20.0, max=20.0),
    Param('mount_params_file', '', 'params file whose mount_force (and vehicle_sim) section '
          'gives the component CG when reference_point is empty (node)'),
    Param('bias_init_time', 1.0, 'the stream starts at rest: the mean of the specific force '
          'minus the gravity reference over this first time is the accelerometer bias', 's',
          min=0.0, max=3600.0, min_exclusive=True),
    Param('bias_time_constant', 0.0, 'after bias_init_time, track the bias with an '
          'exponential mean of this time constant; 0 = hold the initial bias', 's', min=0.0,
          max=1e7),
    Param('rest_threshold', 0.3, 'largest rms of the specific force about its mean over the '
          'bias window that counts as at rest (else WARN: the bias is then uncertain)',
          'm/s^2', min=0.0, max=100.0),
    Param('rate_cutoff_hz', 50.0, 'pass-band edge of the angular rate (and so of alpha, its '
          'derivative: the differentiator amplifies gyro noise with frequency); the stop band '
          "starts at twice it. 50 Hz: the body's roll and pitch acceleration has content up to "
          '~30 Hz that the mount modes respond to (docs/imu.md)', 'Hz', min=1.0, max=1e5),
    Param('yaw_rate_cutoff_hz', 5.0, 'pass-band edge of the yaw rate and yaw acceleration '
          '(a low-pass differentiator after the rate filter, stop band from 3 times it). 5 Hz: '
          "the body's yaw (steering, tyre side forces) lies below ~2 Hz, while alpha_z times a "
          'horizontal lever arm is horizontal acceleration at the component, where the '
          'differentiated yaw-gyro noise would load the horizontal mount modes; 0 = no extra '
          'band (the yaw as roll and pitch)', 'Hz', min=0.0, max=1e5),
    Param('heave_cutoff_hz', 0.1, 'corner of the high-pass integration of heave_acc into '
          'heave_rate and heave (not used by the mount stage)', 'Hz', min=0.0, max=100.0,
          min_exclusive=True),
    Param('imu_rate_hz', 0.0, 'nominal IMU rate; 0 = the median step of the first 17 '
          'samples', 'Hz', min=0.0, max=1e5),
    Param('gap_factor', 2.5, 'a time step longer than this many nominal steps is a gap '
          '(bridged linearly and reported)', '', min=1.0, max=1e6, min_exclusive=True),
    Param('dt', 0.001, 'step of the published body-motion stream (the pipeline step)', 's',
          min=0.0, max=1.0, min_exclusive=True),
    Param('block_size', 100, 'samples per published body-motion block (blocks aligned to '
          'multiples of it)', '', min=1, max=10 ** 7),
    Param('imu_reliability', 'best_effort', 'reliability of the IMU subscription (best_effort '
          'also receives from reliable publishers) (node)', choices=('best_effort',
                                                                     'reliable')),
    Param('imu_queue_depth', 1000, 'depth of the IMU subscription (node)', '', min=1,
          max=100000),
    Param('flush_after', 0.5, 'wall time without IMU messages after which the samples of a '
          'partial block are published (node)', 's', min=0.0, max=3600.0, min_exclusive=True),
))


# --- rotations --------------------------------------------------------------------------------

def rotation_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """``Rz(yaw) Ry(pitch) Rx(roll)`` (3, 3): a frame rotated by roll, pitch, yaw [rad]."""
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch),
                              math.sin(pitch), math.cos(yaw), math.sin(yaw))
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return rz @ ry @ rx


def quaternion_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (n, 3, 3) of unit quaternions ``q`` (n, 4) ordered x, y, z, w."""
    q = np.asarray(q, dtype=float).reshape(-1, 4)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    x, y, z, w = q.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
    ], axis=1)


# --- message and file adapters (shared by the node and offline replay) -----------------------

def imu_message_rows(messages) -> Dict[str, np.ndarray]:
    """Arrays of a sequence of sensor_msgs/Imu messages (rclpy or rosbags objects alike).

    Returns
    -------
    dict
        ``stamp_ns`` (n,) int64 header stamps [ns]; ``f`` (n, 3) linear_acceleration
        [m/s^2]; ``w`` (n, 3) angular_velocity [rad/s]; ``q`` (n, 4) orientation x, y, z, w;
        ``q_valid`` (n,) bool: ``orientation_covariance[0] != -1`` and a non-zero quaternion.
    """
    n = len(messages)
    stamp = np.empty(n, dtype=np.int64)
    vals = np.empty((n, 10))
    valid = np.empty(n, dtype=bool)
    for i, m in enumerate(messages):
        s = m.header.stamp
        stamp[i] = int(s.sec) * 1_000_000_000 + int(s.nanosec)
        a, w, o = m.linear_acceleration, m.angular_velocity, m.orientation
        vals[i] = (a.x, a.y, a.z, w.x, w.y, w.z, o.x, o.y, o.z, o.w)
        valid[i] = float(m.orientation_covariance[0]) != -1.0
    qn = np.linalg.norm(vals[:, 6:10], axis=1)
    valid &= np.isfinite(qn) & (qn > 0.5) & (qn < 1.5)
    return {'stamp_ns': stamp, 'f': vals[:, 0:3], 'w': vals[:, 3:6], 'q': vals[:, 6:10],
            'q_valid': valid}


def read_imu_csv(path) -> Dict[str, np.ndarray]:
    """An IMU logger CSV: a header row naming the columns ``t, ax, ay, az, wx, wy, wz`` (any
    order, other columns ignored), then one row per sample: ``t`` [s] strictly increasing,
    ``ax, ay, az`` specific force [m/s^2] in the sensor frame, gravity included (+g up at
    rest), ``wx, wy, wz`` angular rate [rad/s] in the sensor frame.

    Returns ``{'t', 'f', 'w'}`` arrays. Raises InputFileError naming the row (1 = the header
    line) of the first bad row: a missing column, a value that is not a finite number, a time
    not after the previous row's.
    """
    import csv
    from pathlib import Path

    from msg_tools.errors import InputFileError
    path = Path(path)
    try:
        text = path.read_text(encoding='utf-8')
    except (OSError, UnicodeDecodeError) as exc:
        raise InputFileError(path, f'cannot read the IMU CSV ({exc})') from None
    rows = list(csv.reader(text.splitlines()))
    if not rows:
        raise InputFileError(path, 'empty; expected a header row ' + ','.join(CSV_COLUMNS))
    header = [h.strip() for h in rows[0]]
    missing = [c for c in CSV_COLUMNS if c not in header]
    if missing:
        raise InputFileError(path, f'row 1: header {",".join(header)!r} lacks column(s) '
                             f'{",".join(missing)} (expected {",".join(CSV_COLUMNS)})')
    idx = [header.index(c) for c in CSV_COLUMNS]
    out = np.empty((len(rows) - 1, len(CSV_COLUMNS)))
    n = 0
    for line, row in enumerate(rows[1:], start=2):
        if not row or all(not c.strip() for c in row):
            continue
        try:
            vals = [float(row[i]) for i in idx]
        except (IndexError, ValueError):
            raise InputFileError(path, f'row {line}: expected {len(header)} numbers '
                                 f'({",".join(header)}), got {",".join(row)!r}') from None
        if not all(math.isfinite(v) for v in vals):
            raise InputFileError(path, f'row {line}: a value is not finite: {",".join(row)!r}')
        if n and not vals[0] > out[n - 1, 0]:
            raise InputFileError(path, f'row {line}: time {vals[0]!r} s is not after the '
                                 f'previous row\'s {out[n - 1, 0]!r} s')
        out[n] = vals
        n += 1
    if n < 2:
        raise InputFileError(path, 'fewer than 2 samples')
    out = out[:n]
    return {'t': out[:, 0], 'f': out[:, 1:4], 'w': out[:, 4:7]}


# --- the stage --------------------------------------------------------------------------------

def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.stack([a[:, 1] * b[2] - a[:, 2] * b[1], a[:, 2] * b[0] - a[:, 0] * b[2],
                     a[:, 0] * b[1] - a[:, 1] * b[0]], axis=1) if b.ndim == 1 else \
        np.cross(a, b)


def _lagrange(tau: np.ndarray, tn: np.ndarray, yn: np.ndarray) -> np.ndarray:
    """Lagrange interpolation at ``tau`` (m,) through nodes ``tn`` (m, k), values ``yn``
    (m, k, c): (m, c).
    """
    k = tn.shape[1]
    out = np.zeros((tau.size, yn.shape[2]))
    for a in range(k):
        wa = np.ones(tau.size)
        for b in range(k):
            if b != a:
                wa = wa * (tau - tn[:, b]) / (tn[:, a] - tn[:, b])
        out += wa[:, None] * yn[:, a, :]
    return out


def _interpolate(tau: np.ndarray, seg: np.ndarray, gap: float, start: bool) -> np.ndarray:
    """Values (m, 9) at the grid times ``tau`` of the raw rows ``seg`` (t, 9 values): the
    cubic through the two samples around each point and their outer neighbours (local
    Lagrange, 4 nodes), the quadratic through the first three samples in the stream's first
    interval (``start``), a straight line across and next to a gap (a step > ``gap``).
    """
    t = seg[:, 0]
    i = np.searchsorted(t, tau, side='right') - 1
    i = np.clip(i, 0, t.size - 2)
    steps = np.diff(t)
    big = steps > gap
    lin = big[i] | big[np.maximum(i - 1, 0)] | big[np.minimum(i + 1, steps.size - 1)]
    head = (i == 0) & start
    cubic = ~lin & ~head
    out = np.empty((tau.size, 9))
    if cubic.any():
        idx = i[cubic][:, None] + np.arange(-1, 3)
        out[cubic] = _lagrange(tau[cubic], t[idx], seg[idx, 1:])
    quad = ~lin & head
    if quad.any():
        idx = np.tile(np.arange(3), (int(quad.sum()), 1))
        out[quad] = _lagrange(tau[quad], t[idx], seg[idx, 1:])
    if lin.any():
        idx = i[lin][:, None] + np.arange(2)
        out[lin] = _lagrange(tau[lin], t[idx], seg[idx, 1:])
    return out


class ImuMotionStage:
    """IMU samples in, body-motion blocks out (see the module docstring for the method).

    Parameters
    ----------
    params : mapping
        The ``imu_motion`` section (validated by :data:`IMU_MOTION_SCHEMA`).

    Attributes
    ----------
    output_channels : tuple of str
        :data:`BODY_MOTION_CHANNELS`.
    dt : float
        Output step [s].
    """

    STATE_VERSION = 2
    output_channels = BODY_MOTION_CHANNELS

    def __init__(self, params, component_cg=None):
        # scipy.signal (the FIR design and filters) is imported here, with the stage, not at
        # the module's import (~1 s of every command's start-up) nor at the first message
        # (a second inside the node's first callback overruns the IMU subscription's queue).
        import scipy.signal  # noqa: F401
        p = IMU_MOTION_SCHEMA.validate(dict(params))
        self.params = p
        self.dt = float(p['dt'])
        self.block_size = int(p['block_size'])
        self.g = float(p['gravity'])
        self.r = np.array(p['imu_position'], dtype=float)
        self.R_bs = rotation_rpy(*p['imu_orientation'])
        if p['reference_point']:
            self.r_ref = np.array(p['reference_point'], dtype=float)
        elif component_cg is not None:
            self.r_ref = np.array(component_cg, dtype=float).reshape(3)
        else:
            self.r_ref = np.zeros(3)
        self.n_init = max(1, int(round(p['bias_init_time'] / self.dt)))
        self.n_tau = int(round(p['bias_time_constant'] / self.dt))
        wc = 2 * math.pi * p['heave_cutoff_hz']
        k = 2.0 / self.dt
        # bilinear 1 / (s + wc): (1 + z^-1) / ((k + wc) - (k - wc) z^-1)
        self._hp_b = np.array([1.0, 1.0]) / (k + wc)
        self._hp_a = np.array([1.0, -(k - wc) / (k + wc)])
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Forget the stream."""
        self._pending_raw: List[np.ndarray] = []   # raw rows before the rate is known
        self.t0_ns: Optional[int] = None
        self.t0: Optional[float] = None
        self.rate: Optional[float] = None
        self.L = 0
        self.taps = np.zeros(0)
        self.orientation_mode: Optional[bool] = None
        self._hist: Optional[np.ndarray] = None          # the last 3 raw rows (t, 9 values)
        self._last_g: Optional[np.ndarray] = None
        self._grid_next = 0                               # next grid index to interpolate
        self._fir_buf = np.zeros((0, 9))                  # grid values from index _fir_start
        self._fir_start = 0
        self._out_next = 0                                # next output index of the FIR
        self._post_buf: Optional[np.ndarray] = None       # FIR output rows n - M .. (9)
        self._post_n = 0                                  # index of the next alpha row
        self.post_delay = 0
        self._init_rows: List[np.ndarray] = []           # rows of the bias window
        self._bias: Optional[np.ndarray] = None
        self.rest_rms: Optional[float] = None
        self._hp_zi = np.zeros((2, 1))
        self._rows: List[np.ndarray] = []                 # finished rows of the current block
        self._block_start = 0
        self.samples_in = 0
        self.dropped_nonfinite = 0
        self.dropped_out_of_order = 0
        self.orientation_held = 0
        self.gaps = 0
        self.gap_time = 0.0
        self.longest_gap = 0.0
        self.gap_list: List[List[float]] = []

    def get_state(self) -> dict:
        """JSON-serialisable streaming state."""
        def arr(a):
            return None if a is None else np.asarray(a).tolist()
        return {
            'version': self.STATE_VERSION, 'kind': 'ImuMotionStage',
            'pending_raw': [r.tolist() for r in self._pending_raw], 't0_ns': self.t0_ns,
            't0': self.t0, 'rate': self.rate, 'orientation_mode': self.orientation_mode,
            'hist': arr(self._hist), 'last_g': arr(self._last_g),
            'grid_next': self._grid_next, 'fir_buf': self._fir_buf.tolist(),
            'fir_start': self._fir_start, 'out_next': self._out_next,
            'post_buf': arr(self._post_buf), 'post_n': self._post_n,
            'init_rows': [r.tolist() for r in self._init_rows],
            'bias': arr(self._bias), 'rest_rms': self.rest_rms, 'hp_zi': self._hp_zi.tolist(),
            'rows': [r.tolist() for r in self._rows], 'block_start': self._block_start,
            'counts': [self.samples_in, self.dropped_nonfinite, self.dropped_out_of_order,
                       self.orientation_held, self.gaps, self.gap_time, self.longest_gap],
            'gap_list': self.gap_list,
        }

    def set_state(self, state: dict) -> None:
        """Restore a state from :meth:`get_state` (StateError on a mismatch)."""
        if not isinstance(state, dict) or state.get('kind') != 'ImuMotionStage' or \
                state.get('version') != self.STATE_VERSION:
            raise StateError(f'not an ImuMotionStage state of version {self.STATE_VERSION}')

        def arr(a):
            return None if a is None else np.array(a, dtype=float)
        self.reset()
        self._pending_raw = [np.array(r, dtype=float) for r in state['pending_raw']]
        self.t0_ns, self.t0 = state['t0_ns'], state['t0']
        if state['rate'] is not None:
            self._design(float(state['rate']))
        self.orientation_mode = state['orientation_mode']
        self._hist, self._last_g = arr(state['hist']), arr(state['last_g'])
        if self._hist is not None:
            self._hist = self._hist.reshape(-1, 10)
        self._grid_next = int(state['grid_next'])
        self._fir_buf = np.array(state['fir_buf'], dtype=float).reshape(-1, 9)
        self._fir_start, self._out_next = int(state['fir_start']), int(state['out_next'])
        self._post_buf = arr(state['post_buf'])
        if self._post_buf is not None:
            self._post_buf = self._post_buf.reshape(-1, 9)
        self._post_n = int(state['post_n'])
        self._init_rows = [np.array(r, dtype=float) for r in state['init_rows']]
        self._bias, self.rest_rms = arr(state['bias']), state['rest_rms']
        self._hp_zi = np.array(state['hp_zi'], dtype=float).reshape(2, 1)
        self._rows = [np.array(r, dtype=float) for r in state['rows']]
        self._block_start = int(state['block_start'])
        (self.samples_in, self.dropped_nonfinite, self.dropped_out_of_order,
         self.orientation_held, self.gaps, self.gap_time, self.longest_gap) = state['counts']
        self.gap_list = [list(g) for g in state['gap_list']]

    # ------------------------------------------------------------------ input
    def process_stamped(self, stamp_ns, f, w, q=None, q_valid=None) -> List[Block]:
        """:meth:`process` with integer stamps [ns] (message headers): times are taken
        relative to the first stamp in integer arithmetic, then converted to s.
        """
        stamp_ns = np.asarray(stamp_ns, dtype=np.int64).reshape(-1)
        if self.t0_ns is None and stamp_ns.size:
            self.t0_ns = int(stamp_ns[0])
            self.t0 = 0.0
        t = (stamp_ns - (self.t0_ns or 0)).astype(np.float64) * 1e-9
        return self.process(t, f, w, q, q_valid)

    def process(self, t, f, w, q=None, q_valid=None) -> List[Block]:
        """Feed IMU samples; return the body-motion blocks completed by them.

        Parameters
        ----------
        t : array (n,)
            Sample times [s] (any origin: the first sample's time becomes stream time 0).
        f : array (n, 3)
            Specific force [m/s^2], sensor frame, gravity included.
        w : array (n, 3)
            Angular rate [rad/s], sensor frame.
        q : array (n, 4), optional
            Orientation quaternions (x, y, z, w) of the sensor frame in a z-up world frame.
        q_valid : array (n,) of bool, optional
            Which orientations are valid (sensor_msgs/Imu: ``orientation_covariance[0] !=
            -1``); default all when ``q`` is given.

        Samples with a non-finite value, or not after the previous sample, are dropped and
        counted (:meth:`report`). Raises BlockError for arrays of the wrong shape.
        """
        t = np.asarray(t, dtype=np.float64).reshape(-1)
        n = t.size
        f = np.asarray(f, dtype=np.float64)
        w = np.asarray(w, dtype=np.float64)
        if f.shape != (n, 3) or w.shape != (n, 3):
            raise BlockError('imu samples', f'f and w of shape ({n}, 3)',
                             f'{f.shape} and {w.shape}')
        if q is None:
            q = np.zeros((n, 4))
            q_valid = np.zeros(n, dtype=bool)
        else:
            q = np.asarray(q, dtype=np.float64)
            if q.shape != (n, 4):
                raise BlockError('imu samples', f'q of shape ({n}, 4)', q.shape)
            q_valid = np.ones(n, dtype=bool) if q_valid is None else \
                np.asarray(q_valid, dtype=bool).reshape(n)
        if n == 0:
            return []
        if self.t0 is None:
            self.t0 = float(t[0])
        t = t - self.t0 if self.t0 else t
        ok = np.isfinite(t) & np.isfinite(f).all(axis=1) & np.isfinite(w).all(axis=1)
        self.dropped_nonfinite += int((~ok).sum())
        raw = np.column_stack([t, f @ self.R_bs.T, w @ self.R_bs.T])[ok]
        q, q_valid = q[ok], q_valid[ok] & np.isfinite(q[ok]).all(axis=1)
        # strictly increasing times (a late sample cannot be merged into a streaming state)
        keep = np.ones(raw.shape[0], dtype=bool)
        last = self._last_time()
        for i in range(raw.shape[0]):
            if last is not None and not raw[i, 0] > last:
                keep[i] = False
            else:
                last = raw[i, 0]
        self.dropped_out_of_order += int((~keep).sum())
        raw, q, q_valid = raw[keep], q[keep], q_valid[keep]
        if raw.shape[0] == 0:
            return []
        self.samples_in += raw.shape[0]
        if self.orientation_mode is None:
            self.orientation_mode = bool(self.params['use_orientation'] and q_valid[0])
        gref = self._gravity_reference(q, q_valid)
        rows = np.column_stack([raw, gref])              # t, f(3), w(3), g_ref(3)
        if self.rate is None:
            self._pending_raw.extend(rows)
            if len(self._pending_raw) < RATE_SAMPLES and not self.params['imu_rate_hz']:
                return []
            rows = np.array(self._pending_raw)
            self._pending_raw = []
            rate = self.params['imu_rate_hz'] or \
                1.0 / float(np.median(np.diff(rows[:RATE_SAMPLES, 0])))
            self._design(rate)
        return self._advance(rows)

    def _last_time(self) -> Optional[float]:
        if self._pending_raw:
            return float(self._pending_raw[-1][0])
        return None if self._hist is None else float(self._hist[-1, 0])

    def _gravity_reference(self, q: np.ndarray, q_valid: np.ndarray) -> np.ndarray:
        """The specific force of gravity at rest in body axes per sample (n, 3)."""
        n = q.shape[0]
        if not self.orientation_mode:
            return np.tile([0.0, 0.0, self.g], (n, 1))
        out = np.empty((n, 3))
        if q_valid.any():
            R_ws = quaternion_matrix(q[q_valid])
            R_wb = R_ws @ self.R_bs.T
            out[q_valid] = self.g * R_wb[:, 2, :]        # R_wb^T (0, 0, g)
        for i in range(n):                                # hold the last valid orientation
            if q_valid[i]:
                self._last_g = out[i].copy()
            else:
                self.orientation_held += 1
                out[i] = self._last_g if self._last_g is not None else (0.0, 0.0, self.g)
        return out

    def _design(self, rate: float) -> None:
        """The grid step and the anti-alias FIR for a nominal IMU rate [Hz]."""
        import scipy.signal     # here, not at import: ~1 s of every command's start-up
        f_out = 1.0 / self.dt
        self.rate = float(rate)
        self.L = max(1, int(math.ceil(self.rate / f_out - 1e-9)))
        fs = self.L * f_out
        self.h = self.dt / self.L
        fp = 0.4 * min(self.rate, f_out)
        fstop = min(self.rate - fp, f_out / 2)
        # angular rate: its own pass band (same length: same delay)
        wp = min(self.params['rate_cutoff_hz'], fp)
        wstop = min(2.0 * wp, fstop)
        numtaps, beta = scipy.signal.kaiserord(FIR_ATTENUATION_DB,
                                               min(fstop - fp, wstop - wp) / (fs / 2))
        numtaps |= 1
        self.taps = scipy.signal.firwin(numtaps, (fp + fstop) / 2, window=('kaiser', beta),
                                        fs=fs)
        self.taps_w = scipy.signal.firwin(numtaps, (wp + wstop) / 2, window=('kaiser', beta),
                                          fs=fs)
        self.rate_passband_hz = wp
        self.delay = (numtaps - 1) // 2
        self._design_alpha(wp)
        self.passband_hz, self.stopband_hz = fp, fstop
        self.nominal_step = 1.0 / self.rate

    def _design_alpha(self, wp: float) -> None:
        """The output-rate FIR (2 M + 1 taps per axis) that gives omega and alpha from the
        rate-filtered omega: roll and pitch as they are and their central difference; yaw
        low-passed (Kaiser, pass band to ``yaw_rate_cutoff_hz``, stop band from 3 times it)
        and the central difference of that (a differentiator with a matched low-pass). Every
        channel is delayed by ``M`` output steps to stay aligned.
        """
        import scipy.signal
        f_out = 1.0 / self.dt
        yc = self.params['yaw_rate_cutoff_hz']
        if yc and yc < wp:
            ystop = min(3.0 * yc, f_out / 2)
            nt, beta = scipy.signal.kaiserord(FIR_ATTENUATION_DB, (ystop - yc) / (f_out / 2))
            nt |= 1
            lp = scipy.signal.firwin(nt, (yc + ystop) / 2, window=('kaiser', beta), fs=f_out)
            self.yaw_passband_hz, self.yaw_stopband_hz = float(yc), float(ystop)
        else:
            lp = np.ones(1)
            self.yaw_passband_hz = self.yaw_stopband_hz = None
        K = lp.size + 2
        M = (K - 1) // 2
        c = 1.0 / (2.0 * self.dt)
        smooth, diff = np.zeros((3, K)), np.zeros((3, K))
        smooth[0:2, M] = 1.0                              # out[n] = sum_k h[k] x[n + M - k]
        diff[0:2, M - 1], diff[0:2, M + 1] = c, -c        # (x[n+1] - x[n-1]) / (2 dt)
        smooth[2, 1:K - 1] = lp
        diff[2] = c * np.convolve(lp, [1.0, 0.0, -1.0])
        # reversed for the sliding windows (x[n - M] .. x[n + M])
        self._alpha_smooth, self._alpha_diff = smooth[:, ::-1].copy(), diff[:, ::-1].copy()
        self.post_delay = M

    # ------------------------------------------------------------------ processing
    def _advance(self, rows: np.ndarray) -> List[Block]:
        hist = self._hist
        seg = rows if hist is None else np.vstack([hist, rows])
        # gaps (steps longer than gap_factor nominal steps): bridged, reported
        tt = seg[:, 0]
        lim = self.params['gap_factor'] * self.nominal_step
        first = 0 if hist is None else hist.shape[0] - 1
        steps = np.diff(tt)
        for k in np.nonzero(steps[first:] > lim)[0] + first:
            self.gaps += 1
            self.gap_time += float(steps[k])
            self.longest_gap = max(self.longest_gap, float(steps[k]))
            if len(self.gap_list) < 20:
                self.gap_list.append([float(tt[k]), float(tt[k + 1])])
        self._hist = seg[-3:].copy()
        m = seg.shape[0]
        if m < 3:
            return []
        # grid points j h in intervals [t_i, t_i+1] whose next sample t_i+2 has arrived
        t_lim = tt[m - 2]
        j_end = int(math.ceil(t_lim / self.h)) + 1
        while j_end * self.h >= t_lim:
            j_end -= 1
        if j_end < self._grid_next:
            return []
        j = np.arange(self._grid_next, j_end + 1)
        grid = _interpolate(j * self.h, seg, lim, start=hist is None or
                            self._grid_next == 0)
        if self._grid_next == 0:
            # constant extension before the first sample (D grid values)
            self._fir_buf = np.tile(grid[0], (self.delay, 1))
            self._fir_start = -self.delay
        self._fir_buf = np.vstack([self._fir_buf, grid])
        self._grid_next = j_end + 1
        return self._filter()

    def _filter(self) -> List[Block]:
        N = self.taps.size
        last_grid = self._fir_start + self._fir_buf.shape[0] - 1
        # output n needs grid values n L - D .. n L + D
        n_end = (last_grid - self.delay) // self.L
        if n_end < self._out_next:
            return []
        n = np.arange(self._out_next, n_end + 1)
        starts = n * self.L - self.delay - self._fir_start
        win = np.lib.stride_tricks.sliding_window_view(self._fir_buf, N, axis=0)
        # win[i] : (9, N) grid values i .. i+N-1 ; output = sum_k taps[k] x[nL + D - k]
        sel = win[starts]
        y = np.empty((n.size, 9))
        y[:, 0:3] = np.einsum('icn,n->ic', sel[:, 0:3], self.taps[::-1])
        y[:, 3:6] = np.einsum('icn,n->ic', sel[:, 3:6], self.taps_w[::-1])
        y[:, 6:9] = np.einsum('icn,n->ic', sel[:, 6:9], self.taps[::-1])
        self._out_next = n_end + 1
        drop = self._out_next * self.L - self.delay - self._fir_start
        if drop > 0:
            self._fir_buf = self._fir_buf[drop:]
            self._fir_start += drop
        return self._post(y)

    def _post(self, y: np.ndarray) -> List[Block]:
        """Alpha (and the yaw band), kinematics, bias, channels, blocks (rows of y in order)."""
        if y.shape[0] == 0:
            return []
        M = self.post_delay
        if self._post_buf is None:                       # the first output rows
            buf = np.vstack([np.tile(y[:1], (M, 1)), y])  # omega[n < 0] := omega[0]
        else:
            buf = np.vstack([self._post_buf, y])
        # buf[i] is output n = _post_n - M + i; row n is finished once row n + M has arrived
        done = buf.shape[0] - 2 * M
        if done <= 0:
            self._post_buf = buf
            return []
        win = np.lib.stride_tricks.sliding_window_view(buf[:, 3:6], 2 * M + 1, axis=0)
        cur = buf[M:M + done].copy()
        cur[:, 3:6] = np.einsum('ick,ck->ic', win, self._alpha_smooth)
        alpha = np.einsum('ick,ck->ic', win, self._alpha_diff)
        self._post_buf = buf[done:].copy()
        n0 = self._post_n
        self._post_n += done
        return self._channels(n0, cur, alpha)

    def _channels(self, n0: int, cur: np.ndarray, alpha: np.ndarray) -> List[Block]:
        f, w, gref = cur[:, 0:3], cur[:, 3:6], cur[:, 6:9]
        d = self.r_ref - self.r                           # from the IMU to the reference point
        f_p = f + _cross(alpha, d) + _cross(w, _cross(w, d))
        rows = np.column_stack([n0 + np.arange(cur.shape[0]), f_p, w, alpha, f_p - gref])
        if self._bias is None:                            # the bias window (at rest)
            self._init_rows.extend(rows)
            if len(self._init_rows) < self.n_init:
                return []
            rows = np.array(self._init_rows)
            self._init_rows = []
            resid = rows[:self.n_init, 10:13]
            self._bias = resid.sum(axis=0) / self.n_init
            self.rest_rms = float(np.sqrt(((resid - self._bias) ** 2).sum(axis=1).mean()))
        return self._finish(rows)

    def _finish(self, rows: np.ndarray) -> List[Block]:
        import scipy.signal
        n_idx, f_p, w, alpha, resid = (rows[:, 0], rows[:, 1:4], rows[:, 4:7], rows[:, 7:10],
                                       rows[:, 10:13])
        k = rows.shape[0]
        bias = np.tile(self._bias, (k, 1))
        if self.n_tau:
            track = n_idx >= self.n_init
            if track.any():
                a = 1.0 / max(self.n_tau, 1)
                zi = ((1.0 - a) * self._bias)[None, :]
                bias[track], _ = scipy.signal.lfilter([a], [1.0, -(1.0 - a)], resid[track],
                                                      axis=0, zi=zi)
                self._bias = bias[-1].copy()
        fc = f_p - bias
        xc, yc, zc = self.r_ref
        g = self.g
        # the channels whose linear transport (mount stage) to r_ref gives fc and alpha there
        heave_acc = fc[:, 2] - g - yc * alpha[:, 0] + xc * alpha[:, 1]
        pitch = (zc * alpha[:, 1] - fc[:, 0]) / g
        roll = (fc[:, 1] + zc * alpha[:, 0]) / g
        # heave_rate, heave: two high-pass integrators 1 / (s + wc) (bilinear), state zi
        rate, zr = scipy.signal.lfilter(self._hp_b, self._hp_a, heave_acc, zi=self._hp_zi[0])
        heave, zh = scipy.signal.lfilter(self._hp_b, self._hp_a, rate, zi=self._hp_zi[1])
        self._hp_zi = np.array([zr, zh]).reshape(2, 1)
        out = np.column_stack([n_idx * self.dt, heave, pitch, roll, rate, w[:, 1], w[:, 0],
                               heave_acc, alpha[:, 1], alpha[:, 0]])
        return self._blocks(out)

    def _blocks(self, out: np.ndarray) -> List[Block]:
        blocks = []
        B = self.block_size
        self._rows.extend(out)
        while len(self._rows) >= B - (self._block_start % B):
            take = B - (self._block_start % B)
            blocks.append(Block(self.output_channels, np.array(self._rows[:take])))
            self._rows = self._rows[take:]
            self._block_start += take
        return blocks

    def flush(self) -> List[Block]:
        """The finished samples of the current, partial block (0 or 1 block); the stream goes
        on (the next block continues the sample indices).
        """
        if not self._rows:
            return []
        block = Block(self.output_channels, np.array(self._rows))
        self._block_start += len(self._rows)
        self._rows = []
        return [block]

    # ------------------------------------------------------------------ report
    @property
    def latency(self) -> float:
        """Time [s] from an IMU sample to the output sample at its time, without blocking: the
        FIR's group delay, the alpha FIR's ``M`` output steps (1 for the central difference
        alone; half the yaw low-pass otherwise) and two IMU steps (the cubic interpolation's
        next sample).
        """
        return 0.0 if self.rate is None else \
            self.delay * self.h + self.post_delay * self.dt + 2 * self.nominal_step

    def report(self) -> dict:
        """What the stage saw and how it resampled (JSON-serialisable)."""
        return {
            'samples_in': self.samples_in, 'samples_out': self._block_start + len(self._rows),
            'dropped_nonfinite': self.dropped_nonfinite,
            'dropped_out_of_order': self.dropped_out_of_order,
            'gravity_reference': (None if self.orientation_mode is None else
                                  'orientation' if self.orientation_mode else 'level'),
            'orientation_held': self.orientation_held,
            'imu_rate_hz': self.rate, 'oversampling': self.L or None,
            'fir_taps': int(self.taps.size) or None,
            'passband_hz': getattr(self, 'passband_hz', None),
            'rate_passband_hz': getattr(self, 'rate_passband_hz', None),
            'yaw_passband_hz': getattr(self, 'yaw_passband_hz', None),
            'yaw_stopband_hz': getattr(self, 'yaw_stopband_hz', None),
            'alpha_taps': 2 * self.post_delay + 1 if self.post_delay else None,
            'stopband_hz': getattr(self, 'stopband_hz', None),
            'latency_s': self.latency, 'gaps': self.gaps, 'gap_time_s': self.gap_time,
            'longest_gap_s': self.longest_gap, 'gap_list_s': list(self.gap_list),
            'bias_m_s2': None if self._bias is None else self._bias.tolist(),
            'rest_rms_m_s2': self.rest_rms,
            'at_rest': None if self.rest_rms is None else
            self.rest_rms <= self.params['rest_threshold'],
            'reference_point_m': self.r_ref.tolist(), 't0_stamp_ns': self.t0_ns,
        }


def check_dt(params, dt: float) -> None:
    """``imu_motion.dt`` must be the pipeline step ``dt`` [s]."""
    if abs(params['dt'] - dt) > 1e-9 * dt:
        raise ParameterError('imu_motion.dt', f'the pipeline step {dt} s', params['dt'])
