"""``road_profile`` node: streams the road under the four wheels (thin adapter of the pure stage).

The maths is :class:`suspension_sim.road.RoadProfileSource`; this node declares its parameters
from :data:`suspension_sim.road.ROAD_PROFILE_SCHEMA`, publishes its blocks, paces them and
reports on /diagnostics.

Topics (published)
------------------
``road/profile`` (std_msgs/Float64MultiArray, RELIABLE, KEEP_LAST 64)
    Blocks of ``block_size`` samples, channels ``t, z_fl, z_fr, z_rl, z_rr`` [m],
    ``zd_fl, zd_fr, zd_rl, zd_rr`` [m/s]; ``t = k * dt``.
``/clock`` (rosgraph_msgs/Clock, BEST_EFFORT, KEEP_LAST 1)
    After each block: the simulation time of the block's *last* sample (the time up to which
    the road is published; nodes with ``use_sim_time`` never see a clock ahead of the data).
``diagnostics`` (diagnostic_msgs/DiagnosticArray, RELIABLE, KEEP_LAST 50)
    Status ``road_profile`` at 1 Hz and on each change: ``waiting for ~/start``,
    ``waiting for <what>`` (the start gate, below), ``waiting for subscribers``,
    ``running``, ``waiting for acks`` (flow window full), ``finished`` (final, at the end of
    ``duration``), ERROR ``foreign publisher ...``; values: blocks, samples, sim_time_s,
    acked_t_s, in_flight, waiting_for, band_hz, ...

Topics (subscribed)
-------------------
``pipeline/ack`` (diagnostic_msgs/KeyValue, RELIABLE, KEEP_LAST 64), through
:class:`msg_tools.nodes.flow.FlowWindow` when ``flow_consumers`` is non-empty.
``/diagnostics`` (when ``wait_for`` is non-empty): the start gate
(:class:`msg_tools.nodes.flow.StartGate`).

Parameters
----------
Every key of ``ROAD_PROFILE_SCHEMA`` (see docs/road.md for the table: class, custom PSD,
speed or speed profile, seed, dt [s], block_size, duration [s] (0 = endless), two_track,
input and event parameters, real_time_factor (0 = as fast as the window allows, 1 = wall
clock), wheelbase [m], track_width [m], max_blocks_in_flight, flow_consumers,
min_subscribers: publishing starts once ``road/profile`` has at least this many subscribers
(blocks sent before discovery would be lost and the flow window would stall), autostart
(false: wait for the ``~/start`` service, std_srvs/Trigger, so that a multi-process run can
first check that the whole graph has matched), wait_for (the start gate: node names; the
source streams only once each reports on /diagnostics that its pipeline writers have matched
their readers, and ``road/profile`` has matched the readers among them; it logs, throttled,
and reports on /diagnostics what it still waits for), exit_when_done (the node's process
exits with 0 at the end of ``duration`` once every flow consumer has acknowledged the last
block).

Started by hand (``ros2 run``), with the defaults the source waits for ``vehicle_sim``,
``mount_force``, ``fatigue`` and ``recorder``, so the nodes may be started in any order. It
also stops (ERROR on /diagnostics, exit code 2) when it sees a publisher of another graph on
the pipeline topics (the same DDS domain; see docs/architecture.md, "Isolation").

Pacing
------
A block is published when (1) the flow window has room (fewer than ``max_blocks_in_flight``
blocks beyond the slowest consumer's ack), and (2) with ``real_time_factor > 0``, the wall time
since the start times the factor has reached the block's start time. Acks call back into the
node, so the next block goes out at once; a timer covers the real-time schedule.
"""
from __future__ import annotations

import sys

import time
from typing import Optional

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from msg_tools.blocks import to_block
from msg_tools.nodes.common import (DIAGNOSTICS_PERIOD, DIAGNOSTICS_QOS, LOG_THROTTLE,
                                    PIPELINE_QOS)
from msg_tools.nodes.flow import (FlowWindow, ForeignGraphError, StartGate, foreign_message,
                                  foreign_publisher, graph_publishers, source_readers)
from msg_tools.nodes.ros_params import declare_schema
from suspension_sim.road import ROAD_PROFILE_SCHEMA, RoadProfileSource

NODE_NAME = 'road_profile'

#: Pipeline stream (msg_tools.nodes.common): RELIABLE, KEEP_LAST 64; the flow window (<= 60
#: blocks) keeps it from overflowing.
PROFILE_QOS = PIPELINE_QOS
#: /clock: only the latest time matters (architecture.md): best effort, depth 1.
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                       reliability=ReliabilityPolicy.BEST_EFFORT)
#: Blocks published per callback at most, so acks and timers are served in between.
MAX_BURST = 64


class RoadProfileNode(Node):
    """Publish the road profile in flow-controlled, optionally real-time paced blocks.

    Parameters
    ----------
    context : rclpy.context.Context, optional
    parameter_overrides : list of rclpy.parameter.Parameter, optional
    source : RoadProfileSource, optional
        Injected stage (tests); by default built from the declared parameters.
    wall_clock : callable, optional
        Monotonic wall time [s] for real-time pacing (default ``time.monotonic``).
    """

    def __init__(self, context=None, parameter_overrides=None,
                 source: Optional[RoadProfileSource] = None, wall_clock=time.monotonic):
        super().__init__(NODE_NAME, context=context, parameter_overrides=parameter_overrides)
        params = declare_schema(self, ROAD_PROFILE_SCHEMA)
        self.params = params
        self.source = source if source is not None else RoadProfileSource(params)
        self.dt = self.source.dt
        self.rtf = params['real_time_factor']
        self._wall = wall_clock
        self._wall_start: Optional[float] = None
        self._sim_start = self.source.next_index * self.dt
        self.blocks_published = 0
        self.samples_published = 0
        self.sim_time: Optional[float] = None
        self.finished = False
        self.started = bool(params['autostart'])
        self.error: Optional[ForeignGraphError] = None
        self._status = ''
        self._gate_open = False
        self._waiting_for = ''
        self._pub = self.create_publisher(Float64MultiArray, 'road/profile', PROFILE_QOS)
        # Absolute: use_sim_time listens on /clock whatever the node's namespace.
        self._clock_pub = self.create_publisher(Clock, '/clock', CLOCK_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, 'diagnostics', DIAGNOSTICS_QOS)
        self.flow = FlowWindow(self, params['flow_consumers'], params['max_blocks_in_flight'],
                               on_credit=self._pump)
        wait_for = tuple(params['wait_for'])
        self.gate = StartGate(self, wait_for)
        self._readers_needed = max(params['min_subscribers'], source_readers(wait_for))
        # Publishers this graph owns on the pipeline topics (the foreign-graph check).
        self._owned = {t: o for t, o in graph_publishers(wait_for + (NODE_NAME,)).items() if o} \
            if wait_for else {}
        block_time = self.source.block_size * self.dt
        # Real time: wake once per block period (capped) to publish what is due; as fast as
        # possible: a short timer that drains the window (acks also trigger _pump directly).
        # (0.02 s: acks already call _pump, so the timer only restarts a stalled window and
        # would otherwise steal the executor from the rest of a one-process graph.)
        period = min(block_time / self.rtf, 0.05) if self.rtf > 0 else 0.02
        self._timer = self.create_timer(period, self._pump)
        self._start_srv = self.create_service(Trigger, '~/start', self._start_callback)
        self._diag_timer = self.create_timer(DIAGNOSTICS_PERIOD, self._diagnostics_timer)
        lo, hi = self.source.excited_band_hz
        self.get_logger().info(
            f'{NODE_NAME}: input {params["input"]}, class {params["road_class"]}, '
            f'{params["two_track"]} tracks, band {lo:.3g}..{hi:.3g} Hz, dt {self.dt} s, '
            f'block {self.source.block_size}, duration {params["duration"]} s, '
            f'rtf {self.rtf}, flow {list(params["flow_consumers"]) or "off"}, '
            f'waits for {list(wait_for) or "no node"}')
        self.get_logger().info(f'{NODE_NAME} ready')

    # --------------------------------------------------------------------- publishing
    def _set_status(self, status: str) -> None:
        if status != self._status:
            self._status = status
            self._publish_diagnostics()

    def _due(self) -> bool:
        if self.rtf <= 0:
            return True
        now = self._wall()
        if self._wall_start is None:
            self._wall_start = now
        t_next = self.source.next_index * self.dt - self._sim_start
        return (now - self._wall_start) * self.rtf >= t_next

    def _start_callback(self, request, response):
        """``~/start``: begin streaming (with ``autostart: false``)."""
        already = self.started
        self.started = True
        response.success = True
        response.message = 'already started' if already else 'started'
        self._pump()
        return response

    @property
    def done(self) -> bool:
        """True once the whole duration is published and every consumer acknowledged it."""
        return self.finished and self.flow.all_acked()

    def _gate_missing(self):
        """What the start gate still waits for (empty once open; it stays open)."""
        if self._gate_open:
            return []
        missing = self.gate.missing()
        n = self._pub.get_subscription_count()
        if n < self._readers_needed:
            missing.append(f'road/profile matched {n}/{self._readers_needed} reader(s)')
        if not missing:
            self._gate_open = True
            self._waiting_for = ''
            self.get_logger().info(f'{NODE_NAME}: start gate open '
                                   f'({list(self.gate.wait_for) or "no node waited for"} '
                                   'matched): streaming')
        return missing

    def _check_foreign(self) -> None:
        if not self._owned or self.error is not None or self.finished:
            return
        found = foreign_publisher(self, self._owned)
        if found is not None:
            self.error = ForeignGraphError(foreign_message(*found, self.context.get_domain_id()))
            self.get_logger().error(f'{NODE_NAME}: {self.error}')
            self.finished = True
            self._timer.cancel()
            self._set_status(str(self.error))

    def _pump(self) -> None:
        """Publish every block that is due and fits in the flow window (timer and acks)."""
        if self.finished:
            return
        if not self.started:
            self._set_status('waiting for ~/start')
            return
        missing = self._gate_missing()
        if missing:
            self._waiting_for = '; '.join(missing)
            self.get_logger().info(f'{NODE_NAME}: waiting for {self._waiting_for}',
                                   throttle_duration_sec=LOG_THROTTLE)
            self._set_status(f'waiting for {self._waiting_for}')
            return
        if self._pub.get_subscription_count() < self.params['min_subscribers']:
            self._set_status('waiting for subscribers')
            return
        for _ in range(MAX_BURST):
            if not self.flow.may_send():
                self._set_status('waiting for acks')
                return
            if not self._due():
                return
            block = self.source.next_block()
            if block is None:
                self._finish()
                return
            self._pub.publish(to_block(block, None))
            t_last = float(block.t[-1])
            self.flow.sent(t_last)
            self.sim_time = t_last
            self._clock_pub.publish(Clock(clock=_time_msg(t_last)))
            self.blocks_published += 1
            self.samples_published += block.n
            self._set_status('running')
            if self.source.finished:
                self._finish()
                return

    def _finish(self) -> None:
        self.finished = True
        self._timer.cancel()
        self.get_logger().info(
            f'{NODE_NAME}: end of duration {self.params["duration"]} s: {self.blocks_published} '
            f'blocks, {self.samples_published} samples, last t {self.sim_time} s; stopped '
            'publishing')
        self._set_status('finished')

    def _diagnostics_timer(self) -> None:
        self._check_foreign()
        self._publish_diagnostics()

    def _publish_diagnostics(self) -> None:
        lo, hi = self.source.excited_band_hz
        status = DiagnosticStatus(
            level=DiagnosticStatus.OK if self.error is None else DiagnosticStatus.ERROR,
            name=NODE_NAME, message=self._status or 'starting', hardware_id='road')
        acked = self.flow.acked_t
        status.values = [KeyValue(key=k, value=str(v)) for k, v in (
            ('blocks', self.blocks_published), ('samples', self.samples_published),
            ('sim_time_s', self.sim_time), ('acked_t_s', acked),
            ('in_flight', self.flow.in_flight), ('waiting_for', self._waiting_for),
            ('band_hz', f'{lo:.6g}..{hi:.6g}'),
            ('input', self.params['input']), ('road_class', self.params['road_class']),
            ('two_track', self.params['two_track']),
            ('real_time_factor', self.rtf), ('finished', self.finished))]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(msg)


def _time_msg(t: float) -> Time:
    sec = int(t // 1)
    nanosec = int(round((t - sec) * 1e9))
    if nanosec >= 1_000_000_000:
        sec, nanosec = sec + 1, nanosec - 1_000_000_000
    return Time(sec=sec, nanosec=nanosec)


def _spin(node: RoadProfileNode) -> None:
    """Spin until shut down, or (``exit_when_done``) until the whole duration is acknowledged;
    raise the node's foreign-graph error, if any.
    """
    from msg_tools.nodes.main import spin_until
    exit_when_done = node.params['exit_when_done']
    spin_until(node, lambda: node.error is not None or (exit_when_done and node.done))
    if node.error is not None:
        raise node.error
    if exit_when_done and node.done:
        node.get_logger().info(f'{NODE_NAME}: every consumer acknowledged the last block; '
                               'exiting (exit_when_done)')


def main(args=None):
    """Run the ``road_profile`` node (``ros2 run suspension_fatigue road_profile``).

    Returns the exit code.
    """
    from msg_tools.nodes.main import run_node
    return run_node(RoadProfileNode, 'road_profile', args, spin=_spin)


if __name__ == '__main__':  # pragma: no cover
    sys.exit(main())
