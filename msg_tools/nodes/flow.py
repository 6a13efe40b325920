"""Credit-based flow control between the source of the pipeline and its tail consumers.

Why: RELIABLE + KEEP_LAST drops blocks once a subscriber falls behind a faster publisher, and
KEEP_ALL stalls for good once thousands of messages queue (``../shared/ros2_toolchain.md``).
So the source never runs ahead: each tail consumer (the fatigue node, the recorder) reports the
time of the last sample it has fully processed on ``pipeline/ack``, and the source keeps at most
``max_blocks_in_flight`` blocks beyond the slowest consumer's ack. With a window smaller than
every topic's KEEP_LAST depth, no queue can overflow, at any real-time factor.

Protocol: ``pipeline/ack`` carries ``diagnostic_msgs/KeyValue`` with ``key`` = consumer name
and ``value`` = ``repr(t_last)`` [s]. Reliable, keep last 64 (acks are tiny and a lost ack is
superseded by the next, but losing the last one would stall the source).
"""
from __future__ import annotations

import math
from collections import deque
from typing import Callable, Dict, Optional, Sequence

from diagnostic_msgs.msg import KeyValue
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

ACK_TOPIC = 'pipeline/ack'

#: Acks: reliable, depth 64 (see module docstring).
ACK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=64,
                     reliability=ReliabilityPolicy.RELIABLE)


class AckPublisher:
    """Report a consumer's progress (time of the last fully processed sample, s)."""

    def __init__(self, node, consumer_name: str, topic: str = ACK_TOPIC):
        self.consumer_name = consumer_name
        self._pub = node.create_publisher(KeyValue, topic, ACK_QOS)
        self.last_t: Optional[float] = None

    @property
    def matched(self) -> int:
        """Subscriptions matched to the ack publisher (the source's flow window)."""
        return self._pub.get_subscription_count()

    def ack(self, t_last: float) -> None:
        self.last_t = float(t_last)
        self._pub.publish(KeyValue(key=self.consumer_name, value=repr(self.last_t)))


class FlowWindow:
    """The source's side: a bounded window of blocks in flight beyond the slowest ack.

    Parameters
    ----------
    node : rclpy.node.Node
    consumers : sequence of str
        Names of the consumers that must ack; empty disables flow control.
    max_blocks_in_flight : int
        Window size in blocks (>= 1). Must be smaller than the pipeline topics' KEEP_LAST depth.
    on_credit : callable, optional
        Called (from the ack callback) whenever an ack frees space in the window.
    """

    def __init__(self, node, consumers: Sequence[str], max_blocks_in_flight: int,
                 on_credit: Optional[Callable[[], None]] = None, topic: str = ACK_TOPIC):
        if max_blocks_in_flight < 1:
            raise ValueError(f'max_blocks_in_flight: expected >= 1, got {max_blocks_in_flight}')
        self.consumers = tuple(consumers)
        self.window = int(max_blocks_in_flight)
        self.on_credit = on_credit
        self._acks: Dict[str, float] = {}
        self._in_flight: deque = deque()       # t_last of each sent, unacknowledged block
        self._sub = None
        if self.consumers:
            self._sub = node.create_subscription(KeyValue, topic, self._ack_callback, ACK_QOS)

    @property
    def acked_t(self) -> Optional[float]:
        """The slowest consumer's acknowledged time [s], or None until every one has acked."""
        if not self.consumers or any(c not in self._acks for c in self.consumers):
            return None
        return min(self._acks[c] for c in self.consumers)

    @property
    def in_flight(self) -> int:
        return len(self._in_flight)

    def may_send(self) -> bool:
        return not self.consumers or len(self._in_flight) < self.window

    def sent(self, t_last: float) -> None:
        if self.consumers:
            self._in_flight.append(float(t_last))

    def all_acked(self) -> bool:
        """True when every sent block has been acknowledged by every consumer."""
        return not self._in_flight

    def _ack_callback(self, msg: KeyValue) -> None:
        if msg.key not in self.consumers:
            return
        try:
            t = float(msg.value)
        except ValueError:
            return
        if not math.isfinite(t):
            return
        self._acks[msg.key] = max(t, self._acks.get(msg.key, -math.inf))
        acked = self.acked_t
        if acked is None:
            return
        freed = False
        # A block is done once every consumer has processed its last sample (half a step of
        # slack is irrelevant: times are k*dt exactly on both sides).
        while self._in_flight and self._in_flight[0] <= acked:
            self._in_flight.popleft()
            freed = True
        if freed and self.on_credit is not None:
            self.on_credit()
