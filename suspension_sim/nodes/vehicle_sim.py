"""``vehicle_sim`` node: road profile blocks -> body motion, state and odometry.

Thin adapter around :class:`suspension_sim.vehicle.VehicleStage` (exact FOH simulation of the
bond-graph vehicle model, ``docs/vehicle.md``; with ``dynamics: nonlinear`` the stage is
:class:`suspension_sim.vehicle.NonlinearVehicleStage`).

Topics
------
``road/profile`` (subscribed; std_msgs/Float64MultiArray, RELIABLE, KEEP_LAST 64)
    channels ``t, z_fl, z_fr, z_rl, z_rr`` (m), ``zd_fl, zd_fr, zd_rl, zd_rr`` (m/s), step ``dt``.
``vehicle/body_motion`` (published; Float64MultiArray, RELIABLE, KEEP_LAST 64)
    ``t, heave`` (m), ``pitch, roll`` (rad), rates (m/s, rad/s), accelerations (m/s^2,
    rad/s^2), one block per road block, same time base.
``vehicle/state`` (published; Float64MultiArray, RELIABLE, KEEP_LAST 64)
    ``t`` then every model state by name (momenta N s / kg m^2/s, deflections m).
``vehicle/odometry`` (published; nav_msgs/Odometry, BEST_EFFORT, KEEP_LAST 10)
    every ``odometry_decimation``-th sample (by sample index): pose z = heave, orientation
    from roll and pitch (quaternion, ISO 8855 frame ``body`` in ``world``), twist z and
    angular x/y rates; header stamp = simulation time (bytes from msg_tools.viewer). Capped at
    ``viewer_max_rate_hz`` messages per wall second for live viewers; the recorder writes its
    own copy of this topic at a rate in simulation time (docs/recording.md).
``diagnostics`` (published; diagnostic_msgs/DiagnosticArray, RELIABLE, KEEP_LAST 50)
    counts of blocks, samples, dropped blocks, gaps, overlaps; on change and every 1 s; the
    fraction of samples each tyre would pull (``tyre_pull_fraction_FL`` ..; the linear tyre's
    total force below zero), WARN above 1 % with what to do (docs/vehicle.md); ``dynamics``;
    with ``dynamics: nonlinear`` the time each tyre spent off the road
    (``tyre_off_road_s_FL`` .., s; ``tyre_pull_fraction_*`` is then that time's fraction, no
    WARN), the stops' contact time (``stop_contact_s_FL`` .., s), the largest ``|pitch|``
    and ``|roll|`` (``max_abs_pitch_deg``, ``max_abs_roll_deg``), the located ``events`` and the
    tabled dampers' ``damper_side_switches``.

Parameters
----------
:data:`suspension_sim.vehicle.VEHICLE_SIM_SCHEMA` (``model``, masses kg, inertias kg m^2,
corner positions m, stiffness N/m, damping N s/m, seat, ``dt`` s (0, 1], the road step,
``odometry_decimation`` >= 1); validated at start-up (a bad value stops the node with the key
named), not changeable at run time.

Bad blocks (malformed, wrong channels or step, samples already processed) are dropped, logged
(throttled), counted and reported; a gap is reported and the block processed (the FOH
interpolates over the gap, which the diagnostics make visible).
"""
from __future__ import annotations

import sys

from typing import Optional

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from nav_msgs.msg import Odometry
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray

from msg_tools.blocks import from_block, sample_index, to_block
from msg_tools.decimate import ViewerDecimator
from msg_tools.errors import SuspensionFatigueError
from msg_tools.nodes.common import (DIAGNOSTICS_PERIOD, DIAGNOSTICS_QOS,
                                    PIPELINE_QOS, VIEWER_QOS, StreamHealth,
                                    StreamNodeMixin)
from msg_tools.nodes.ros_params import declare_schema
from msg_tools.viewer import odometry_cdr_rows
from suspension_sim.vehicle import VEHICLE_SIM_SCHEMA, VehicleStage

NODE_NAME = 'vehicle_sim'

#: QoS of every topic: msg_tools.nodes.common (pipeline reliable/64, viewers best effort).
ODOMETRY_QOS = VIEWER_QOS


class VehicleSimNode(StreamNodeMixin, Node):
    """Vehicle simulation from the road stream (see the module docstring for the topics).

    Parameters
    ----------
    context : rclpy.context.Context, optional
    parameter_overrides : list of rclpy.parameter.Parameter, optional
    stage : VehicleStage, optional
        Injected stage (tests); by default built from the declared parameters.
    """

    INPUT_LABEL = 'road block'

    def __init__(self, context=None, parameter_overrides=None,
                 stage: Optional[VehicleStage] = None):
        super().__init__(NODE_NAME, context=context, parameter_overrides=parameter_overrides)
        self.params = declare_schema(self, VEHICLE_SIM_SCHEMA)
        self.dt = self.params['dt']
        self.stage = stage if stage is not None else VehicleStage(self.params, self.dt)
        self.decimation = self.params['odometry_decimation']
        # Odometry is for viewers: capped in wall-clock rate (msg_tools.decimate).
        self._viewer = ViewerDecimator(self.decimation, self.params['viewer_max_rate_hz'])
        self.health = StreamHealth(self.dt)
        self._body_pub = self.create_publisher(Float64MultiArray, 'vehicle/body_motion',
                                               PIPELINE_QOS)
        self._state_pub = self.create_publisher(Float64MultiArray, 'vehicle/state',
                                                PIPELINE_QOS)
        self._odom_pub = self.create_publisher(Odometry, 'vehicle/odometry', ODOMETRY_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, 'diagnostics', DIAGNOSTICS_QOS)
        self._sub = self.create_subscription(Float64MultiArray, 'road/profile',
                                             self.road_profile_callback, PIPELINE_QOS)
        self._diag_timer = self.create_timer(DIAGNOSTICS_PERIOD, self._publish_diagnostics)
        self.get_logger().info(f'{NODE_NAME}: model {self.params["model"]} '
                               f'({self.params["dynamics"]}), '
                               f'{self.stage.model.n_states} states, dt {self.dt} s')
        self.get_logger().info(f'{NODE_NAME} ready')

    # ------------------------------------------------------------------ callbacks
    def road_profile_callback(self, msg: Float64MultiArray) -> None:
        try:
            block = from_block(msg, VehicleStage.input_channels, dt=self.dt)
        except SuspensionFatigueError as exc:
            self._drop(str(exc))
            return
        if not self._admit(block):
            return
        try:
            body, state = self.stage.process_with_state(block)
            body_msg = to_block(body, None)
            state_msg = to_block(state, None)
        except SuspensionFatigueError as exc:
            self._drop(str(exc))
            return
        self._body_pub.publish(body_msg)
        self._state_pub.publish(state_msg)
        self._publish_odometry(body)
        self.health.processed(body)
        self._update_status()

    def _publish_odometry(self, body) -> None:
        # The bytes the recorder writes for the bag too (msg_tools.viewer: one code path).
        rows = self._viewer.rows(sample_index(body.t, self.dt))
        if rows.size:
            for raw in odometry_cdr_rows(*body.samples[rows, :7].T):
                self._odom_pub.publish(raw)

    # ------------------------------------------------------------------ diagnostics
    def _publish_diagnostics(self) -> None:
        pull = self.stage.tyre_pull_fraction()
        warning = self.stage.tyre_pull_warning()
        msg = self.health.diagnostics(
            NODE_NAME, 'vehicle', 'road profile', self.get_clock().now().to_msg(),
            (('model', self.params['model']), ('dynamics', self.params['dynamics']),
             # Writer-side matching (a multi-process runner starts the source on it).
             ('matched_vehicle/body_motion', self._body_pub.get_subscription_count()),
             # model validity: fraction of samples each linear tyre would pull (F < 0);
             # nonlinear: the fraction each one-sided tyre spent off the road
             *((f'tyre_pull_fraction_{c}', repr(f)) for c, f in pull.items()),
             ('tyre_pull', warning or 'ok'), *self._nonlinear_values()))
        if warning is not None:
            status = msg.status[0]
            status.level = max(status.level, DiagnosticStatus.WARN)
            if status.message in ('running', 'waiting for road profile'):
                status.message = warning
        self._diag_pub.publish(msg)

    def _nonlinear_values(self):
        """Nonlinear model: time off the road per tyre, stop contact time, largest angles."""
        r = self.stage.nonlinear_report()           # None for the linear model
        if r is None:
            return ()
        return (*((f'tyre_off_road_s_{c}', repr(v)) for c, v in r['tyre_off_road_s'].items()),
                *((f'stop_contact_s_{c}', repr(v)) for c, v in r['stop_contact_s'].items()),
                ('max_abs_pitch_deg', repr(r['max_abs_pitch_deg'])),
                ('max_abs_roll_deg', repr(r['max_abs_roll_deg'])),
                ('events', str(r['events'])),
                ('damper_side_switches', str(r['damper_side_switches'])))


def main(args=None):
    """Run the ``vehicle_sim`` node (``ros2 run suspension_fatigue vehicle_sim``).

    Returns the exit code.
    """
    from msg_tools.nodes.main import run_node
    return run_node(VehicleSimNode, 'vehicle_sim', args)


if __name__ == '__main__':  # pragma: no cover
    sys.exit(main())
