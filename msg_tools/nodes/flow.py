"""Credit-based flow control between the source of the pipeline and its tail consumers.

Why: RELIABLE + KEEP_LAST drops blocks once a subscriber falls behind a faster publisher, and
KEEP_ALL stalls for good once thousands of messages queue (``docs/ros2_toolchain.md``).
So the source never runs ahead: each tail consumer (the fatigue node, the recorder) reports the
time of the last sample it has fully processed on ``pipeline/ack``, and the source keeps at most
``max_blocks_in_flight`` blocks beyond the slowest consumer's ack. With a window smaller than
every topic's KEEP_LAST depth, no queue can overflow, at any real-time factor.

Protocol: ``pipeline/ack`` carries ``diagnostic_msgs/KeyValue`` with ``key`` = consumer name
and ``value`` = ``repr(t_last)`` [s]. Reliable, keep last 64 (acks are tiny and a lost ack is
superseded by the next, but losing the last one would stall the source).

Start gate (:class:`StartGate`): the source streams only once every node it waits for
(``wait_for``) reports on /diagnostics that its *writers* have matched their pipeline readers
(``matched_<topic>`` values; a reader seeing a writer does not prove the writer sees the
reader, and blocks sent before the writer matched are lost). The multi-process runner uses the
same gate before it calls ``road_profile/start``.

Foreign graphs (:func:`foreign_publisher`): a graph knows which of its nodes publish on each
pipeline topic (:data:`PIPELINE_PUBLISHERS`); any other publisher (another graph on the same
DDS domain, which has nodes of the same names) is foreign, and the graph stops.
"""
from __future__ import annotations

import math
from collections import Counter, deque
from typing import Callable, Dict, Iterable, List, Mapping, Optional, Sequence, Tuple

from diagnostic_msgs.msg import DiagnosticArray, KeyValue
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from msg_tools.errors import SuspensionFatigueError
from msg_tools.nodes.common import DIAGNOSTICS_QOS

ACK_TOPIC = 'pipeline/ack'

#: The pipeline's nodes, source first (the default ``wait_for`` of the source is the rest).
PIPELINE_NODES = ('road_profile', 'vehicle_sim', 'mount_force', 'fatigue', 'recorder')

#: Who writes each pipeline topic: {topic: {node name: publishers}} (one graph).
PIPELINE_PUBLISHERS: Dict[str, Dict[str, int]] = {
    '/road/profile': {'road_profile': 1},
    '/vehicle/body_motion': {'vehicle_sim': 1},
    '/mounts/forces': {'mount_force': 1},
    '/fatigue/damage': {'fatigue': 1},
    '/' + ACK_TOPIC: {'fatigue': 1, 'recorder': 1},
}

#: (writer, its /diagnostics key of writer-side matches or None, topic, pipeline readers).
PIPELINE_LINKS: Tuple[Tuple[str, Optional[str], str, Tuple[str, ...]], ...] = (
    ('road_profile', None, '/road/profile', ('vehicle_sim', 'recorder')),
    ('vehicle_sim', 'matched_vehicle/body_motion', '/vehicle/body_motion',
     ('mount_force', 'recorder')),
    ('mount_force', 'matched_mounts/forces', '/mounts/forces', ('fatigue', 'recorder')),
    ('fatigue', 'matched_fatigue/damage', '/fatigue/damage', ('recorder',)),
    ('fatigue', 'matched_pipeline/ack', '/' + ACK_TOPIC, ('road_profile',)),
    ('recorder', 'matched_pipeline/ack', '/' + ACK_TOPIC, ('road_profile',)),
)


#: The node name rmw reports for an endpoint whose participant's nodes are not known yet.
UNKNOWN_NODE_NAME = '_NODE_NAME_UNKNOWN_'


class ForeignGraphError(SuspensionFatigueError, RuntimeError):
    """Another graph publishes on this graph's pipeline topics (same DDS domain)."""


def required_matches(wait_for: Iterable[str], extra_readers: Optional[Mapping[str, int]] = None,
                     source: str = 'road_profile') -> Dict[Tuple[str, str], int]:
    """{(node, diagnostics key): readers its writer must have matched} for the nodes waited for.

    Readers counted: the pipeline readers among ``wait_for`` and the source, plus
    ``extra_readers`` ({topic: n}, e.g. a runner's own monitor subscriptions).
    """
    waited = tuple(wait_for)
    present = set(waited) | {source}
    extra = dict(extra_readers or {})
    need: Dict[Tuple[str, str], int] = {}
    for writer, key, topic, readers in PIPELINE_LINKS:
        if writer in waited and key is not None:
            need[(writer, key)] = sum(r in present for r in readers) + extra.get(topic, 0)
    return need


def source_readers(wait_for: Iterable[str], topic: str = '/road/profile',
                   source: str = 'road_profile') -> int:
    """Readers among ``wait_for`` that the source's own ``topic`` writer must match."""
    waited = set(wait_for)
    return sum(r in waited for w, _, t, readers in PIPELINE_LINKS if w == source and t == topic
               for r in readers)


class StartGate:
    """Wait until every node of ``wait_for`` reports its writers matched (see module doc).

    Parameters
    ----------
    node : rclpy.node.Node
        Subscribes ``/diagnostics`` (only when ``wait_for`` is non-empty).
    wait_for : sequence of str
        Node names (their /diagnostics status names). Pipeline nodes are checked for their
        ``matched_*`` values; any other name only for being alive on /diagnostics.
    extra_readers : mapping {topic: int}, optional
        Readers beyond the pipeline's that the writers must have matched.
    """

    def __init__(self, node, wait_for: Sequence[str],
                 extra_readers: Optional[Mapping[str, int]] = None):
        self.wait_for = tuple(wait_for)
        self.required = required_matches(self.wait_for, extra_readers)
        self._diag: Dict[str, Dict[str, str]] = {}
        self._sub = None
        if self.wait_for:
            self._sub = node.create_subscription(DiagnosticArray, '/diagnostics',
                                                 self._diag_callback, DIAGNOSTICS_QOS)

    def _diag_callback(self, msg: DiagnosticArray) -> None:
        for st in msg.status:
            if st.name in self.wait_for:
                self._diag[st.name] = {kv.key: kv.value for kv in st.values}

    def missing(self) -> List[str]:
        """What is still waited for, one phrase each (empty: the gate is open)."""
        out = []
        for name in self.wait_for:
            if name not in self._diag:
                out.append(f'{name} (not on /diagnostics yet)')
        for (name, key), n in self.required.items():
            values = self._diag.get(name)
            if values is None:
                continue
            try:
                got = int(values.get(key, '-1'))
            except ValueError:
                got = -1
            if got < n:
                out.append(f'{name}: {key[len("matched_"):]} matched {max(got, 0)}/{n} '
                           'reader(s)')
        return out

    @property
    def open(self) -> bool:
        return not self.missing()


def foreign_publisher(node, expected: Mapping[str, Mapping[str, int]]
                      ) -> Optional[Tuple[str, str]]:
    """(node name, topic) of a publisher this graph does not own, or None.

    ``expected`` is {topic: {node name: publishers}} of this graph (a subset of
    :data:`PIPELINE_PUBLISHERS`); a name not listed, or more publishers of a name than listed
    (another graph's nodes have the same names), is foreign. Uses the ROS graph API
    (``get_publishers_info_by_topic``): what this participant has discovered. An endpoint
    whose node is not known yet (rmw reports ``_NODE_NAME_UNKNOWN_`` until the participant's
    node list arrives, seen on this machine right after discovery) is skipped until it is
    named, so call this periodically.
    """
    for topic, owners in expected.items():
        seen: Counter = Counter()
        for info in node.get_publishers_info_by_topic(topic):
            if info.node_name == UNKNOWN_NODE_NAME:
                continue           # its participant's node names not discovered yet
            ns = info.node_namespace.rstrip('/')
            full = f'{ns}/{info.node_name}'
            seen[info.node_name] += 1
            if seen[info.node_name] > owners.get(info.node_name, 0):
                return full, topic
    return None


def foreign_message(name: str, topic: str, domain_id) -> str:
    """The one line of a graph that found a foreign publisher."""
    return (f'foreign publisher {name} on {topic} in domain {domain_id}: another graph runs '
            'on this domain; use a free --domain-id')


def graph_publishers(nodes: Iterable[str]) -> Dict[str, Dict[str, int]]:
    """:data:`PIPELINE_PUBLISHERS` restricted to the graph's ``nodes``."""
    present = set(nodes)
    return {topic: {n: k for n, k in owners.items() if n in present}
            for topic, owners in PIPELINE_PUBLISHERS.items()}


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
