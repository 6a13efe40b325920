"""``fatigue`` node: mount forces in, stress -> streaming rainflow -> Miner damage out.

A thin adapter around :class:`fatigue_node.pipeline.FatigueStage` (the code path offline replay
and the CLI use too, so a live run and a replay give the same numbers), with the shared
stream-node helpers (:mod:`msg_tools.nodes.common`, :mod:`msg_tools.nodes.flow`) and the
checkpoint files of :mod:`fatigue_node.checkpoint`.

Topics (subscribed)
-------------------
``mounts/forces`` (std_msgs/Float64MultiArray, RELIABLE, KEEP_LAST 64)
    ``t`` then ``fx_<m>, fy_<m>, fz_<m>`` [N] per mount, step ``dt``.

Topics (published)
------------------
``fatigue/damage`` (std_msgs/Float64MultiArray, RELIABLE, KEEP_LAST 64)
    One row per forces block: ``t`` then per probe ``<p>_damage`` (closed cycles, -),
    ``<p>_damage_provisional`` (closed + residue as half cycles, -), ``<p>_life_h`` (life from
    the provisional damage and the time analysed, h; infinite life published as 1e300).
``fatigue/stress`` (std_msgs/Float64MultiArray, RELIABLE, KEEP_LAST 64; only with
    ``publish_stress``)
    ``t`` then the equivalent stress [Pa] of each probe.
``diagnostics`` (diagnostic_msgs/DiagnosticArray, RELIABLE, KEEP_LAST 50)
    Status ``fatigue`` at 1 Hz and on change: OK / WARN (damage >= ``consumed_life_warn``, or
    dropped messages, gaps, a checkpoint problem, or the S-N extrapolation flag: every cycle
    below the knee of a curve that still damages there) / ERROR (damage >=
    ``consumed_life_error``); values max_damage, worst_probe, min_life_h, blocks, samples,
    dropped, gaps, missing_samples, overlaps, last_t_s, checkpoint_file, resumed_from_t_s,
    last_error, and the margins of the component (``docs/fatigue.md``):
    equivalent_amplitude_mpa, n_ref, max_amplitude_mpa, knee_amplitude_mpa, margin, verdict,
    sn_extrapolated, validity_sn_extrapolation (``ok`` or ``WARN: <advice>``).
``pipeline/ack`` (diagnostic_msgs/KeyValue, RELIABLE, KEEP_LAST 64)
    ``fatigue`` = time of the last sample processed, after each block (flow control).

Services
--------
``~/snapshot`` (std_srvs/Trigger): write the state to ``checkpoint_file`` now.

Parameters
----------
Every key of :data:`fatigue_node.pipeline.FATIGUE_SCHEMA` (table in ``docs/fatigue.md``), e.g.
material, mean_stress, residue, dt [s], speed_kmh [km/h], checkpoint_file, checkpoint_period
[s] (> 0), consumed_life_warn / consumed_life_error [-], publish_stress, and the stress keys
(stress_source, equivalent_stress, stress_concentration, plate_* ...).

Checkpoints: the state (JSON) is written atomically every ``checkpoint_period`` seconds of wall
time when it changed, on ``~/snapshot`` and at a clean shutdown; it is restored at start, so a
restarted node continues the damage sums exactly. Blocks processed after the last checkpoint
and before a crash are not in it: a source that resends from ``resumed_from_t_s`` makes the
result identical to an uninterrupted run, otherwise the missing samples show up as a gap.

Bad messages (malformed block, wrong channels or step, NaN, overlapping samples) are dropped,
logged (throttled), counted and reported on /diagnostics; the node keeps running.
"""
from __future__ import annotations

import sys
from pathlib import Path
from typing import Any, Mapping, Optional

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from msg_tools.blocks import from_block, to_block
from msg_tools.errors import StateError, SuspensionFatigueError
from msg_tools.nodes.common import (DIAGNOSTICS_PERIOD, DIAGNOSTICS_QOS, LOG_THROTTLE,
                                    PIPELINE_QOS, StreamHealth, StreamNodeMixin)
from msg_tools.nodes.flow import AckPublisher
from msg_tools.nodes.ros_params import declare_schema
from fatigue_node import checkpoint
from fatigue_node.pipeline import FATIGUE_SCHEMA, FatigueStage

NODE_NAME = 'fatigue'

# QoS of every topic (and why): msg_tools.nodes.common.


def _mount_section(params: Mapping[str, Any], mount_params: Optional[Mapping[str, Any]]):
    if mount_params is not None:
        return dict(mount_params)
    from msg_tools.params import section_from_file
    from msg_tools.geometry import MOUNT_FORCE_SCHEMA
    if params['mount_params_file']:
        return section_from_file(params['mount_params_file'], MOUNT_FORCE_SCHEMA)
    return MOUNT_FORCE_SCHEMA.validate({})


class FatigueNode(StreamNodeMixin, Node):
    """Streaming fatigue damage of the component's probes from the mount forces.

    Parameters
    ----------
    context : rclpy.context.Context, optional
    parameter_overrides : list of rclpy.parameter.Parameter, optional
    stress_model : fatigue_node.stress.StressModel, optional
        Injected stress model (tests); by default built from the parameters and the
        ``mount_force`` section.
    mount_params : mapping, optional
        The validated ``mount_force`` section (else ``mount_params_file`` or its defaults).
    """

    INPUT_LABEL = 'forces block'

    def __init__(self, context=None, parameter_overrides=None, stress_model=None,
                 mount_params: Optional[Mapping[str, Any]] = None):
        super().__init__(NODE_NAME, context=context, parameter_overrides=parameter_overrides)
        # What destroy_node needs, set first: a bad parameter raises below, and the context
        # may still destroy the half-built node at shutdown (it tracks it).
        self.checkpoint_path: Optional[Path] = None
        self._dirty = False
        try:
            self._setup(stress_model, mount_params)
        except BaseException:
            # Release the half-built node now (publishers, timers, its DDS participant
            # entities) so the caller's one-line error is all that remains.
            super().destroy_node()
            raise

    def _setup(self, stress_model, mount_params) -> None:
        """The body of ``__init__`` after the rclpy Node exists (may raise a user error)."""
        self.params = declare_schema(self, FATIGUE_SCHEMA)
        if stress_model is None:
            from fatigue_node.stress_sources import stress_model_from_params
            stress_model = stress_model_from_params(self.params,
                                                    _mount_section(self.params, mount_params))
        self.stage = FatigueStage(self.params, stress_model)
        self.dt = self.params['dt']
        self.resumed_from_t: Optional[float] = None
        self.checkpoint_path = Path(self.params['checkpoint_file']) \
            if self.params['checkpoint_file'] else None
        restore_error = self._restore()
        # The stage tracks (and checkpoints) its stream's continuity and refuses overlaps
        # itself: the health reports that tracker, with counters from the restored state.
        self.health = StreamHealth(self.dt, continuity=self.stage.continuity)
        self.health.resume(self.stage.continuity.blocks, self.stage.samples, self.stage.last_t)
        self.health.last_error = restore_error
        self._pub = self.create_publisher(Float64MultiArray, 'fatigue/damage', PIPELINE_QOS)
        self._stress_pub = (self.create_publisher(Float64MultiArray, 'fatigue/stress',
                                                  PIPELINE_QOS)
                            if self.params['publish_stress'] else None)
        self._diag_pub = self.create_publisher(DiagnosticArray, 'diagnostics', DIAGNOSTICS_QOS)
        self._ack = AckPublisher(self, NODE_NAME)
        self._sub = self.create_subscription(Float64MultiArray, 'mounts/forces',
                                             self.forces_callback, PIPELINE_QOS)
        self._srv = self.create_service(Trigger, '~/snapshot', self.snapshot_callback)
        self._diag_timer = self.create_timer(DIAGNOSTICS_PERIOD, self._publish_diagnostics)
        self._ckpt_timer = (self.create_timer(self.params['checkpoint_period'],
                                              self._checkpoint_timer_callback)
                            if self.checkpoint_path else None)
        self.get_logger().info(
            f'{NODE_NAME}: {len(self.stage.probe_names)} probes, material '
            f'{self.stage.material.name}, mean stress {self.params["mean_stress"]}, dt '
            f'{self.dt} s, stress {stress_model!r}')
        self.get_logger().info(f'{NODE_NAME} ready')

    # ------------------------------------------------------------------ checkpoints
    def _restore(self) -> str:
        """Restore ``checkpoint_file`` if it exists; the problem ('' if none)."""
        if self.checkpoint_path is None or not self.checkpoint_path.exists():
            return ''
        try:
            self.stage.set_state(checkpoint.read_checkpoint(self.checkpoint_path))
        except (OSError, ValueError, KeyError, TypeError, StateError) as exc:
            # Start fresh but say so loudly: the previous damage is not included.
            error = f'checkpoint {self.checkpoint_path} not restored: {exc}'
            self.get_logger().error(error)
            self.stage = FatigueStage(self.params, self.stage.stress_model)
            return error
        self.resumed_from_t = self.stage.last_t
        self.get_logger().info(
            f'{NODE_NAME}: restored {self.checkpoint_path} ({self.stage.samples} samples, '
            f'resume after t={self.resumed_from_t} s)')
        return ''

    def write_checkpoint(self) -> Path:
        """Write the state atomically (temporary file + rename); return the path."""
        if self.checkpoint_path is None:
            raise StateError('fatigue.checkpoint_file is empty: nowhere to write the state')
        path = checkpoint.write_checkpoint(self.checkpoint_path, self.stage.get_state())
        self._dirty = False
        return path

    def _checkpoint_timer_callback(self) -> None:
        if not self._dirty:
            return
        try:
            self.write_checkpoint()
        except OSError as exc:
            self.health.last_error = f'checkpoint failed: {exc}'
            self.get_logger().error(self.last_error, throttle_duration_sec=LOG_THROTTLE)

    def snapshot_callback(self, request, response):
        """``~/snapshot``: write the state now."""
        try:
            path = self.write_checkpoint()
        except (OSError, StateError) as exc:
            response.success = False
            response.message = str(exc)
            return response
        response.success = True
        response.message = (f'state written to {path} ({self.stage.samples} samples, max '
                            f'damage {float(np.max(self.stage.last_provisional)):.6g})')
        return response

    # ------------------------------------------------------------------ stream
    def forces_callback(self, msg: Float64MultiArray) -> None:
        """Convert, run the stage, publish damage (and stress), ack."""
        try:
            block = from_block(msg, self.stage.input_channels, self.dt)
        except SuspensionFatigueError as exc:
            self._drop(str(exc))
            return
        try:
            out = self.stage.process(block)
        except SuspensionFatigueError as exc:
            # A refused block is handled too: ack it so the source's window does not stall.
            t_last = float(block.t[-1])
            if self._ack.last_t is None or t_last > self._ack.last_t:
                self._ack.ack(t_last)
            self._drop(str(exc))
            return
        self._dirty = True
        self._pub.publish(to_block(out, None))
        if self._stress_pub is not None:
            self._stress_pub.publish(to_block(self.stage.last_stress_block, None))
        self._ack.ack(float(block.t[-1]))
        self.health.processed(block)
        self._update_status()

    # ------------------------------------------------------------------ diagnostics
    def _stream_trouble(self) -> bool:
        c = self.continuity
        return bool(self.dropped or c.gaps or c.overlaps or self.last_error)

    def _level(self, margins: Optional[dict] = None) -> bytes:
        D = float(np.max(self.stage.last_provisional))
        if D >= self.params['consumed_life_error']:
            return DiagnosticStatus.ERROR
        if D >= self.params['consumed_life_warn'] or self._stream_trouble():
            return DiagnosticStatus.WARN
        if self.continuity.blocks:
            m = self.stage.current_margins() if margins is None else margins
            if not m['sn_extrapolation']['ok']:
                return DiagnosticStatus.WARN
        return DiagnosticStatus.OK

    def _update_status(self) -> None:
        # The consumed life and the S-N flag change the level too, not only the stream.
        if self.health.changed(self._level()):
            self._publish_diagnostics()

    def _message(self, level: bytes, D: float, sn_flag: dict) -> str:
        c = self.continuity
        if level == DiagnosticStatus.ERROR:
            return f'consumed life {D:.3g} >= {self.params["consumed_life_error"]:g}'
        if D >= self.params['consumed_life_warn']:
            return f'consumed life {D:.3g} >= {self.params["consumed_life_warn"]:g}'
        if level == DiagnosticStatus.WARN and not self._stream_trouble():
            return f'S-N extrapolation: {sn_flag["advice"]}'
        if level == DiagnosticStatus.WARN:
            return f'{self.dropped} dropped, {c.gaps} gap(s): {self.last_error}'
        return 'running' if c.blocks else 'waiting for mount forces'

    def _publish_diagnostics(self) -> None:
        st = self.stage
        prov = st.last_provisional
        worst = int(np.argmax(prov))
        D = float(prov[worst])
        life_h = st.duration_s / 3600.0 / D if D > 0 else float('inf')
        margins = st.current_margins()
        sn_flag = margins['sn_extrapolation']
        level = self._level(margins)
        msg = self.health.diagnostics(
            NODE_NAME, 'component', 'mount forces', self.get_clock().now().to_msg(),
            (('max_damage', D), ('worst_probe', st.probe_names[worst]), ('min_life_h', life_h),
             ('checkpoint_file', self.checkpoint_path or ''),
             ('resumed_from_t_s', self.resumed_from_t),
             *((k, margins[k]) for k in ('equivalent_amplitude_mpa', 'n_ref',
                                         'max_amplitude_mpa', 'knee_amplitude_mpa', 'margin',
                                         'verdict', 'sn_extrapolated')),
             ('validity_sn_extrapolation', 'n/a (no data yet)' if not self.continuity.blocks
              else 'ok' if sn_flag['ok'] else f'WARN: {sn_flag["advice"]}'),
             # Writer-side matching (a multi-process runner starts the source on these).
             ('matched_fatigue/damage', self._pub.get_subscription_count()),
             ('matched_pipeline/ack', self._ack.matched)))
        status = msg.status[0]
        status.level = level
        status.message = self._message(level, D, sn_flag)
        self._diag_pub.publish(msg)

    def destroy_node(self):
        # Clean shutdown: keep what was processed (a kill skips this; the timer's last
        # checkpoint is then the restart point).
        if getattr(self, 'checkpoint_path', None) is not None and getattr(self, '_dirty', False):
            try:
                self.write_checkpoint()
            except OSError as exc:
                self.get_logger().error(f'final checkpoint failed: {exc}')
        return super().destroy_node()


def main(args=None):
    """Run the ``fatigue`` node (``ros2 run suspension_fatigue fatigue``); the exit code."""
    from msg_tools.nodes.main import run_node
    return run_node(FatigueNode, 'fatigue', args)


if __name__ == '__main__':  # pragma: no cover
    sys.exit(main())
