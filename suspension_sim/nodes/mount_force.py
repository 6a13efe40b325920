"""``mount_force`` node: body motion in, forces of the anti-vibration mounts out (thin adapter).

The maths is :class:`suspension_sim.mounts_stage.MountForceStage` (the component on its mounts,
base-excited by the body motion, exact FOH simulation). The node needs nothing but the body
motion, so it serves live ``vehicle_sim`` output as well as recorded or measured body motion:
re-analysis of other mounting locations or mounts without re-running the vehicle.

Topics (subscribed)
-------------------
``vehicle/body_motion`` (std_msgs/Float64MultiArray, RELIABLE, KEEP_LAST 64)
    Channels ``t, heave, pitch, roll, heave_rate, pitch_rate, roll_rate, heave_acc, pitch_acc,
    roll_acc`` (m, rad, m/s, rad/s, m/s^2, rad/s^2) at step ``dt``.

Topics (published)
------------------
``mounts/forces`` (std_msgs/Float64MultiArray, RELIABLE, KEEP_LAST 64)
    One block per body-motion block, same time base: ``t`` then ``fx_<m>, fy_<m>, fz_<m>`` [N]
    for each mount ``<m>`` of ``mount_names``: the force the mount applies on the component,
    component frame, static preload under ``gravity`` included.
``mounts/wrench/<m>`` (geometry_msgs/WrenchStamped, BEST_EFFORT, KEEP_LAST 10)
    Every ``wrench_decimation``-th sample (sample index multiple of it): force [N] of mount
    ``<m>``, torque 0, ``header.frame_id`` = the mount name, stamp = simulation time (bytes
    from msg_tools.viewer). Capped at ``viewer_max_rate_hz`` messages per wall second for live
    viewers; the recorder writes its own copy at a rate in simulation time
    (docs/recording.md).
``diagnostics`` (diagnostic_msgs/DiagnosticArray, RELIABLE, KEEP_LAST 50)
    Status ``mount_force`` at 1 Hz and on each change: OK while the stream is clean, WARN once
    a message was dropped or a gap seen, or a mount deflects more than
    ``mount_max_deflection`` (the message then says what to do); values blocks, samples,
    dropped, gaps, missing_samples, overlaps, last_t_s, max_abs_force_n, last_error, and the
    model-validity check of the mounts (docs/mounts.md): ``mount_deflection_peak_<x|y|z>_m``,
    ``mount_deflection_3sigma_<x|y|z>_m`` [m] (the largest over the mounts),
    ``mount_max_deflection_m`` and ``mount_deflection`` (``ok`` or the advice).

Parameters
----------
Every key of ``suspension_sim.component.MOUNT_FORCE_SCHEMA`` (table in docs/mounts.md):
location (corner | front | cg | center | custom), location_xyz [m], component_mass [kg],
component_inertia [kg m^2], component_footprint [m], component_thickness [m],
component_density [kg/m^3], mount_names, mount_positions [m], mount_inset [m],
mount_stiffness [N/m], mount_damping [N s/m], mount_bolt_stiffness, mount_bolt_damping,
bolt_diameter, bolt_head_diameter [m], body_length, body_width, body_front_overhang,
attachment_height [m], gravity [m/s^2], dt [s] (> 0, default 0.001), wrench_decimation (>= 1).
The body outline's front edge is ``body_front_overhang`` ahead of the front axle, taken from
the injected ``vehicle_params['corner_x']`` or else the thesis vehicle's 1.15 m.

Bad messages (malformed block, wrong channels or step, a block overlapping samples already
processed) are dropped, logged (throttled), counted and reported; a gap (missing samples) is
reported and the block processed (the component state carries over the gap).
"""
from __future__ import annotations

import sys
from typing import Any, Mapping, Optional

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray

from msg_tools.blocks import from_block, sample_index, to_block
from msg_tools.decimate import ViewerDecimator
from msg_tools.errors import SuspensionFatigueError
from msg_tools.nodes.common import (DIAGNOSTICS_PERIOD, DIAGNOSTICS_QOS,
                                    PIPELINE_QOS, VIEWER_QOS, StreamHealth,
                                    StreamNodeMixin)
from msg_tools.nodes.ros_params import declare_schema
from msg_tools.viewer import wrench_cdr_rows
from suspension_sim.component import MOUNT_FORCE_SCHEMA
from suspension_sim.mounts_stage import MountForceStage

NODE_NAME = 'mount_force'

#: QoS of every topic: msg_tools.nodes.common (pipeline reliable/64, viewers best effort).
WRENCH_QOS = VIEWER_QOS


class MountForceNode(StreamNodeMixin, Node):
    """Mount forces of the component from the body-motion stream.

    Parameters
    ----------
    context : rclpy.context.Context, optional
    parameter_overrides : list of rclpy.parameter.Parameter, optional
    vehicle_params : mapping, optional
        The ``vehicle_sim`` section (front-axle position of the body outline).
    stage : MountForceStage, optional
        Injected stage (tests); by default built from the declared parameters.
    """

    INPUT_LABEL = 'body-motion block'

    def __init__(self, context=None, parameter_overrides=None,
                 vehicle_params: Optional[Mapping[str, Any]] = None,
                 stage: Optional[MountForceStage] = None):
        super().__init__(NODE_NAME, context=context, parameter_overrides=parameter_overrides)
        self.params = declare_schema(self, MOUNT_FORCE_SCHEMA)
        if vehicle_params is None and self.params['vehicle_params_file']:
            from msg_tools.params import section_from_file
            from suspension_sim.vehicle import VEHICLE_SIM_SCHEMA
            vehicle_params = section_from_file(self.params['vehicle_params_file'],
                                               VEHICLE_SIM_SCHEMA)
        self.stage = stage if stage is not None else MountForceStage(
            self.params, self.params['dt'], vehicle_params)
        self.dt = self.stage.dt
        self.mounts = self.stage.component.mount_names
        self.decimation = self.params['wrench_decimation']
        # Wrenches are for viewers: capped in wall-clock rate (msg_tools.decimate).
        self._viewer = ViewerDecimator(self.decimation, self.params['viewer_max_rate_hz'])
        self.health = StreamHealth(self.dt)
        self.max_abs_force = 0.0
        self._pub = self.create_publisher(Float64MultiArray, 'mounts/forces', PIPELINE_QOS)
        self._wrench_pubs = {m: self.create_publisher(WrenchStamped, f'mounts/wrench/{m}',
                                                      WRENCH_QOS) for m in self.mounts}
        self._diag_pub = self.create_publisher(DiagnosticArray, 'diagnostics', DIAGNOSTICS_QOS)
        self._sub = self.create_subscription(Float64MultiArray, 'vehicle/body_motion',
                                             self.body_motion_callback, PIPELINE_QOS)
        self._diag_timer = self.create_timer(DIAGNOSTICS_PERIOD, self._publish_diagnostics)
        cp = self.stage.component
        self.get_logger().info(
            f'{NODE_NAME}: location {cp.location} CG ({cp.cg[0]:.4g}, {cp.cg[1]:.4g}, '
            f'{cp.cg[2]:.4g}) m, mass {cp.mass:.4g} kg, {cp.n_mounts} mounts '
            f'{",".join(self.mounts)}, dt {self.dt} s')
        self.get_logger().info(f'{NODE_NAME} ready')

    # ------------------------------------------------------------------ callbacks
    def body_motion_callback(self, msg: Float64MultiArray) -> None:
        """Convert, check continuity, compute the forces, publish."""
        try:
            block = from_block(msg, self.stage.input_channels, self.dt)
        except SuspensionFatigueError as exc:
            self._drop(str(exc))
            return
        if not self._admit(block):
            return
        try:
            out = self.stage.process(block)
        except SuspensionFatigueError as exc:
            self._drop(str(exc))
            return
        self._pub.publish(to_block(out, None))
        self.health.processed(out)
        self.max_abs_force = max(self.max_abs_force, float(np.abs(out.values).max()))
        self._publish_wrenches(out)
        self._update_status()

    def _publish_wrenches(self, out) -> None:
        # The bytes the recorder writes for the bag too (msg_tools.viewer: one code path).
        rows = self._viewer.rows(sample_index(out.t, self.dt))
        if rows.size:
            picked = out.samples[rows]
            per_mount = [wrench_cdr_rows(picked[:, 0], m, picked[:, 1 + 3 * j:4 + 3 * j])
                         for j, m in enumerate(self.mounts)]
            for r in range(rows.size):
                for m, raws in zip(self.mounts, per_mount):
                    self._wrench_pubs[m].publish(raws[r])

    # ------------------------------------------------------------------ diagnostics
    def _publish_diagnostics(self) -> None:
        # model validity: mount deflections against mount_max_deflection (docs/mounts.md)
        flag = self.stage.deflection_check()
        axes = flag['per_axis']
        msg = self.health.diagnostics(
            NODE_NAME, 'mounts', 'body motion', self.get_clock().now().to_msg(),
            (('max_abs_force_n', self.max_abs_force),
             ('location', self.stage.component.location), ('mounts', ','.join(self.mounts)),
             # Writer-side matching (a multi-process runner starts the source on it).
             ('matched_mounts/forces', self._pub.get_subscription_count()),
             *((f'mount_deflection_peak_{a}_m', repr(v['peak_m'])) for a, v in axes.items()),
             *((f'mount_deflection_3sigma_{a}_m', repr(v['three_sigma_m']))
               for a, v in axes.items()),
             ('mount_max_deflection_m', flag['threshold']),
             ('mount_deflection', 'ok' if flag['ok'] else flag['advice'])))
        if not flag['ok']:
            status = msg.status[0]
            status.level = max(status.level, DiagnosticStatus.WARN)
            if status.message in ('running', 'waiting for body motion'):
                status.message = flag['advice']
        self._diag_pub.publish(msg)


def main(args=None):
    """Run the ``mount_force`` node (``ros2 run suspension_fatigue mount_force``).

    Returns the exit code.
    """
    from msg_tools.nodes.main import run_node
    return run_node(MountForceNode, 'mount_force', args)


if __name__ == '__main__':  # pragma: no cover
    sys.exit(main())
