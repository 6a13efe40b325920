"""``imu_motion`` node: sensor_msgs/Imu in, the body-motion stream of ``mount_force`` out.

Thin adapter around :class:`suspension_sim.imu.ImuMotionStage` (frames, resampling with a
linear-phase anti-alias FIR, the rigid-body kinematics to the component, gravity and bias:
``docs/imu.md``), the code offline replay runs too (``suspension-fatigue replay BAG
--imu-topic T``), so the node fed by a replayed bag publishes the offline stream.

Topics
------
``imu_topic`` (subscribed; sensor_msgs/Imu, ``imu_reliability`` (best effort by default: it
    also receives from reliable publishers), KEEP_LAST ``imu_queue_depth``)
    header.stamp = sample time; linear_acceleration = specific force [m/s^2] (gravity
    included), angular_velocity [rad/s], sensor frame; orientation used as the gravity
    reference when ``orientation_covariance[0] != -1`` (and ``use_orientation``).
``vehicle/body_motion`` (published; std_msgs/Float64MultiArray, RELIABLE, KEEP_LAST 64)
    ``t, heave, pitch, roll, heave_rate, pitch_rate, roll_rate, heave_acc, pitch_acc,
    roll_acc`` (m, rad, m/s, rad/s, m/s^2, rad/s^2) at step ``dt``, ``t`` = 0 at the first IMU
    sample; blocks of ``block_size`` samples aligned to multiples of it, a partial block after
    ``flush_after`` s without IMU messages.
``diagnostics`` (published; diagnostic_msgs/DiagnosticArray, RELIABLE, KEEP_LAST 50)
    Status ``imu_motion`` at 1 Hz and on each change: OK while clean; WARN once a message was
    dropped (non-finite values, a stamp not after the previous one, a message that does not
    convert), a gap seen, the orientation lost in orientation mode, or the bias window not at
    rest. Values: messages, samples_out, blocks, dropped, dropped_nonfinite,
    dropped_out_of_order, gaps, gap_time_s, longest_gap_s, imu_rate_hz, fir_taps, latency_s,
    gravity_reference, bias_m_s2, rest_rms_m_s2, reference_point_m, last_error,
    matched_vehicle/body_motion.

Parameters
----------
:data:`suspension_sim.imu.IMU_MOTION_SCHEMA` (docs/parameters.md, section ``imu_motion``):
imu_topic, imu_position [m], imu_orientation [rad], use_orientation, gravity [m/s^2],
reference_point [m] (empty: the component CG of the ``mount_force`` section of
``mount_params_file``, else the body CG), bias_init_time, bias_time_constant [s],
rest_threshold [m/s^2], rate_cutoff_hz, yaw_rate_cutoff_hz, heave_cutoff_hz, imu_rate_hz [Hz],
gap_factor, dt [s], block_size, imu_reliability, imu_queue_depth, flush_after [s].
"""
from __future__ import annotations

import sys
import time
from typing import List, Optional

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu
from std_msgs.msg import Float64MultiArray

from msg_tools.blocks import to_block
from msg_tools.nodes.common import DIAGNOSTICS_PERIOD, DIAGNOSTICS_QOS, LOG_THROTTLE, PIPELINE_QOS
from msg_tools.nodes.ros_params import declare_schema
from suspension_sim.imu import IMU_MOTION_SCHEMA, ImuMotionStage, imu_message_rows

NODE_NAME = 'imu_motion'
#: IMU messages converted and fed to the stage at once (or at the next timer tick).
BATCH = 64
#: Period of the timer that feeds a partial batch and checks the idle flush [s].
TICK = 0.02


class ImuMotionNode(Node):
    """Body motion from an IMU (see the module docstring for topics and parameters).

    Parameters
    ----------
    context : rclpy.context.Context, optional
    parameter_overrides : list of rclpy.parameter.Parameter, optional
    component_cg : sequence of 3 float, optional
        The reference point [m] (tests, a runner); by default ``reference_point``, else the
        component CG of ``mount_params_file``, else the body CG.
    """

    def __init__(self, context=None, parameter_overrides=None, component_cg=None):
        super().__init__(NODE_NAME, context=context, parameter_overrides=parameter_overrides)
        self.params = declare_schema(self, IMU_MOTION_SCHEMA)
        if component_cg is None and not self.params['reference_point'] and \
                self.params['mount_params_file']:
            from msg_tools.geometry import MOUNT_FORCE_SCHEMA
            from msg_tools.params import load_params_file, node_section, section_from_file
            from suspension_sim.component import component_params_from_dict
            path = self.params['mount_params_file']
            mounts = section_from_file(path, MOUNT_FORCE_SCHEMA)
            tree = load_params_file(path)
            vehicle = node_section(tree, 'vehicle_sim') if 'vehicle_sim' in tree else None
            component_cg = component_params_from_dict(mounts, vehicle).cg
        self.stage = ImuMotionStage(self.params, component_cg=component_cg)
        if component_cg is None and not self.params['reference_point']:
            self.get_logger().warning(
                'imu_motion: no reference_point and no mount_params_file: the motion is '
                'carried to the body CG (docs/imu.md: give the component CG for its yaw and '
                'centripetal terms)')
        self.messages = 0
        self.blocks = 0
        self.bad_messages = 0
        self.last_error = ''
        self._queue: List[Imu] = []
        self._last_rx: Optional[float] = None
        self._flushed = True
        self._reported = None
        reliability = ReliabilityPolicy.RELIABLE if self.params['imu_reliability'] == \
            'reliable' else ReliabilityPolicy.BEST_EFFORT
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=self.params['imu_queue_depth'],
                         reliability=reliability)
        self._pub = self.create_publisher(Float64MultiArray, 'vehicle/body_motion', PIPELINE_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, 'diagnostics', DIAGNOSTICS_QOS)
        self._sub = self.create_subscription(Imu, self.params['imu_topic'], self.imu_callback,
                                             qos)
        self._tick = self.create_timer(TICK, self._on_tick)
        self._diag_timer = self.create_timer(DIAGNOSTICS_PERIOD, self._publish_diagnostics)
        r = self.stage.r_ref
        self.get_logger().info(
            f'{NODE_NAME}: {self.params["imu_topic"]} -> vehicle/body_motion, IMU at '
            f'{list(self.params["imu_position"])} m, reference point ({r[0]:.4g}, {r[1]:.4g}, '
            f'{r[2]:.4g}) m, dt {self.stage.dt} s')
        self.get_logger().info(f'{NODE_NAME} ready')

    # ------------------------------------------------------------------ callbacks
    def imu_callback(self, msg: Imu) -> None:
        """Queue the message; feed the stage once a batch is full."""
        self.messages += 1
        self._last_rx = time.monotonic()
        self._queue.append(msg)
        if len(self._queue) >= BATCH:
            self._feed()

    def _on_tick(self) -> None:
        if self._queue:
            self._feed()
        if not self._flushed and self._last_rx is not None and \
                time.monotonic() - self._last_rx >= self.params['flush_after']:
            self._publish(self.stage.flush())
            self._flushed = True

    def _feed(self) -> None:
        msgs, self._queue = self._queue, []
        try:
            rows = imu_message_rows(msgs)
        except (AttributeError, TypeError, ValueError, IndexError) as exc:
            # one message does not convert: convert one by one, drop the bad ones
            good = []
            for m in msgs:
                try:
                    imu_message_rows([m])
                    good.append(m)
                except (AttributeError, TypeError, ValueError, IndexError):
                    self.bad_messages += 1
            self.last_error = f'a message does not convert: {exc}'
            self.get_logger().warning(f'dropped IMU message: {exc}',
                                      throttle_duration_sec=LOG_THROTTLE)
            if not good:
                self._update_status()
                return
            rows = imu_message_rows(good)
        before = self._dropped()
        blocks = self.stage.process_stamped(rows['stamp_ns'], rows['f'], rows['w'], rows['q'],
                                            rows['q_valid'])
        if self._dropped() > before:
            self.last_error = (f'{self._dropped() - before} sample(s) dropped (non-finite, or '
                               'a stamp not after the previous one)')
            self.get_logger().warning(self.last_error, throttle_duration_sec=LOG_THROTTLE)
        self._flushed = False
        self._publish(blocks)
        self._update_status()

    def _publish(self, blocks) -> None:
        for b in blocks:
            self._pub.publish(to_block(b, None))
            self.blocks += 1

    def _dropped(self) -> int:
        s = self.stage
        return s.dropped_nonfinite + s.dropped_out_of_order + self.bad_messages

    # ------------------------------------------------------------------ diagnostics
    def _level(self, rep) -> bytes:
        bad = self._dropped() or rep['gaps'] or rep['orientation_held'] or \
            rep['at_rest'] is False
        return DiagnosticStatus.WARN if bad else DiagnosticStatus.OK

    def _update_status(self) -> None:
        rep = self.stage.report()
        key = (self._level(rep), self._dropped(), rep['gaps'], rep['at_rest'])
        if key != self._reported:
            self._reported = key
            self._publish_diagnostics()

    def _publish_diagnostics(self) -> None:
        rep = self.stage.report()
        level = self._level(rep)
        if level == DiagnosticStatus.OK:
            message = 'running' if self.blocks else 'waiting for IMU messages'
        else:
            parts = [f'{self._dropped()} dropped', f'{rep["gaps"]} gap(s)']
            if rep['orientation_held']:
                parts.append(f'{rep["orientation_held"]} sample(s) without orientation')
            if rep['at_rest'] is False:
                parts.append(f'not at rest in the bias window (rms {rep["rest_rms_m_s2"]:.3g} '
                             'm/s^2): the bias is uncertain; start at rest')
            message = ', '.join(parts)
        status = DiagnosticStatus(level=level, name=NODE_NAME, message=message,
                                  hardware_id='imu')
        values = (
            ('messages', self.messages), ('samples_out', rep['samples_out']),
            ('blocks', self.blocks), ('dropped', self._dropped()),
            ('dropped_nonfinite', rep['dropped_nonfinite']),
            ('dropped_out_of_order', rep['dropped_out_of_order']),
            ('bad_messages', self.bad_messages), ('gaps', rep['gaps']),
            ('gap_time_s', rep['gap_time_s']), ('longest_gap_s', rep['longest_gap_s']),
            ('imu_rate_hz', rep['imu_rate_hz']), ('fir_taps', rep['fir_taps']),
            ('latency_s', rep['latency_s']), ('gravity_reference', rep['gravity_reference']),
            ('bias_m_s2', rep['bias_m_s2']), ('rest_rms_m_s2', rep['rest_rms_m_s2']),
            ('reference_point_m', rep['reference_point_m']), ('last_error', self.last_error),
            ('matched_vehicle/body_motion', self._pub.get_subscription_count()))
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(msg)


def main(args=None):
    """Run the ``imu_motion`` node (``ros2 run suspension_fatigue imu_motion``); exit code."""
    from msg_tools.nodes.main import run_node
    return run_node(ImuMotionNode, NODE_NAME, args)


if __name__ == '__main__':  # pragma: no cover
    sys.exit(main())
