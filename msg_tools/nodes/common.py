"""What the stream nodes share: QoS per kind of topic, and the health of one input stream.

QoS (the reason is the contract of docs/architecture.md):

* ``PIPELINE_QOS`` — pipeline blocks: a lost block changes every downstream rainflow cycle,
  so RELIABLE; KEEP_LAST 64, never KEEP_ALL (``docs/ros2_toolchain.md``: it stalls); the
  source's flow window (8 blocks) keeps every queue far below 64.
* ``VIEWER_QOS`` — one-sample viewer messages (Odometry, WrenchStamped): best effort, depth 10
  (a late pose is worthless, a lost one costs nothing).
* ``DIAGNOSTICS_QOS`` — /diagnostics: reliable, depth 50.
"""
from __future__ import annotations

from typing import Iterable, Optional, Tuple

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from msg_tools.blocks import Block, ContinuityEvent, StreamContinuity, sample_index

PIPELINE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=64,
                          reliability=ReliabilityPolicy.RELIABLE)
VIEWER_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                        reliability=ReliabilityPolicy.BEST_EFFORT)
DIAGNOSTICS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50,
                             reliability=ReliabilityPolicy.RELIABLE)
DIAGNOSTICS_PERIOD = 1.0        # s between periodic diagnostics
LOG_THROTTLE = 5.0              # s between repeated warnings


class StreamHealth:
    """Counters, continuity and the diagnostic status of a node's one input stream.

    Blocks that go back in time (samples already processed: a streaming state cannot rewind)
    are refused; gaps are accepted and counted (the block is processed, the gap reported).

    Parameters
    ----------
    dt : float
        Time step [s] of the stream.
    continuity : StreamContinuity, optional
        The tracker to report; default a new one, which :meth:`admit` keeps. A stage that
        tracks its own input's continuity (and checkpoints it, e.g. the fatigue stage) passes
        its tracker and refuses overlaps itself; the node then skips :meth:`admit`.
    """

    def __init__(self, dt: float, continuity: Optional[StreamContinuity] = None):
        self.continuity = StreamContinuity(dt) if continuity is None else continuity
        self.dt = dt
        self.blocks = 0
        self.samples = 0
        self.dropped = 0
        self.last_t: Optional[float] = None
        self.last_error = ''
        self._reported = None

    def admit(self, block: Block) -> Tuple[bool, Optional[ContinuityEvent]]:
        """(accepted, continuity event); a refused block is not counted as processed."""
        nxt = self.continuity.next_index
        if nxt is not None and int(sample_index(block.t[0], self.dt)) < nxt:
            self.continuity.overlaps += 1
            self.drop(f'overlap: block starts at t={block.t[0]:.9g} s, before the next '
                      f'expected sample t={nxt * self.dt:.9g} s')
            return False, None
        event = self.continuity.check(block)
        if event is not None:
            self.last_error = str(event)
        return True, event

    def drop(self, reason: str) -> None:
        self.dropped += 1
        self.last_error = reason

    def processed(self, block: Block) -> None:
        self.blocks += 1
        self.samples += block.n
        self.last_t = float(block.t[-1])

    @property
    def level(self) -> bytes:
        c = self.continuity
        return DiagnosticStatus.WARN if (self.dropped or c.gaps or c.overlaps) else \
            DiagnosticStatus.OK

    def resume(self, blocks: int, samples: int, last_t: Optional[float]) -> None:
        """Start the counters from a restored state (blocks and samples already processed)."""
        self.blocks = int(blocks)
        self.samples = int(samples)
        self.last_t = last_t

    def changed(self, level: Optional[bytes] = None) -> bool:
        """True once per change of (level, dropped, gaps): time to publish diagnostics.

        ``level`` is the node's own level when it has more to report than the stream's
        (default :attr:`level`).
        """
        key = (self.level if level is None else level, self.dropped, self.continuity.gaps)
        if key == self._reported:
            return False
        self._reported = key
        return True

    def diagnostics(self, name: str, hardware_id: str, waiting_for: str, stamp,
                    extra: Iterable[Tuple[str, object]] = ()) -> DiagnosticArray:
        """The DiagnosticArray of this stream's status (values as strings)."""
        c = self.continuity
        level = self.level
        if level == DiagnosticStatus.OK:
            message = 'running' if self.blocks else f'waiting for {waiting_for}'
        else:
            message = f'{self.dropped} dropped, {c.gaps} gap(s), {c.overlaps} overlap(s)'
        status = DiagnosticStatus(level=level, name=name, message=message,
                                  hardware_id=hardware_id)
        status.values = [KeyValue(key=k, value=str(v)) for k, v in (
            ('blocks', self.blocks), ('samples', self.samples), ('dropped', self.dropped),
            ('gaps', c.gaps), ('missing_samples', c.missing_samples),
            ('overlaps', c.overlaps), ('last_t_s', self.last_t),
            ('last_error', self.last_error), *extra)]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = stamp
        return msg


class StreamNodeMixin:
    """Drop/admit/status plumbing of a node that consumes one block stream.

    The node sets ``self.health`` (:class:`StreamHealth`), ``INPUT_LABEL`` (for log lines, e.g.
    ``'road block'``) and defines ``_publish_diagnostics()``.
    """

    INPUT_LABEL = 'block'

    @property
    def continuity(self):
        """The input stream's :class:`~msg_tools.blocks.StreamContinuity`."""
        return self.health.continuity

    @property
    def dropped(self) -> int:
        return self.health.dropped

    @property
    def last_error(self) -> str:
        """The last problem reported (a dropped message, a gap, ...; '' if none)."""
        return self.health.last_error

    def _drop(self, reason: str) -> None:
        """Count, log (throttled) and report a dropped input message."""
        self.health.drop(reason)
        self.get_logger().warning(f'dropped {self.INPUT_LABEL}: {reason}',
                                  throttle_duration_sec=LOG_THROTTLE)
        self._update_status()

    def _admit(self, block) -> bool:
        """Continuity bookkeeping; False (and reported) for a block that goes back in time."""
        accepted, event = self.health.admit(block)
        if not accepted:            # samples already processed: a stream state cannot rewind
            self.get_logger().warning(f'dropped {self.INPUT_LABEL}: {self.health.last_error}',
                                      throttle_duration_sec=LOG_THROTTLE)
            self._update_status()
        elif event is not None:
            self.get_logger().warning(f'{self.INPUT_LABEL} stream {event}',
                                      throttle_duration_sec=LOG_THROTTLE)
        return accepted

    def _update_status(self) -> None:
        if self.health.changed():
            self._publish_diagnostics()
