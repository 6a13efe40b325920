"""``recorder`` node: raw subscriptions to the pipeline topics -> a crash-safe rosbag2 MCAP bag.

Subscribes (raw CDR, no deserialisation) to every topic of ``topics`` and writes each message
as received through :class:`msg_tools.bag_write.BagWriter`: a rosbag2-layout bag (``metadata.yaml``
v9 + one ``.mcap``, profile ros2, ros2msg schemas, cdr, offered QoS, type hashes) that standard
ROS 2 tooling and the ``rosbags`` package read. The bag is flushed at least every
``flush_period`` s, so a SIGKILL loses at most that much; ``suspension-fatigue recover BAG``
makes such a bag valid again. On a normal shutdown the bag is closed (summary, footer,
``metadata.yaml``).

Simulation clock
----------------
With ``log_time`` ``sim`` (default) each message's log time is its simulation time
(:mod:`msg_tools.sim_clock`: a block at its last sample's time, /clock and stamped viewer
messages at their stamp, anything else at the latest simulation time seen; strictly increasing
per topic), as ``ros2 bag record --use-sim-time`` writes them: ``info`` reports the simulated
duration and Foxglove plots against simulation time. The publish time stays the DDS source
(wall) timestamp.

Viewer topics
-------------
With ``viewer_rate_hz`` > 0 (default 50) the recorder does not record the live viewer topics
(``vehicle/odometry``, ``mounts/wrench/<m>``: wall-capped for live viewers, so a fast run would
leave a handful of messages). It writes them itself from the ``vehicle/body_motion`` and
``mounts/forces`` blocks it receives: one message per ``1 / viewer_rate_hz`` s of simulation
time (:class:`msg_tools.decimate.SimTimeDecimator`), the same bytes the nodes publish
(:mod:`msg_tools.viewer`), logged at their sample's simulation time. Only the viewer topics
listed in ``topics`` are written; their source blocks are subscribed even when not recorded.

Topics
------
Subscribed (``topics`` parameter; default every topic of docs/architecture.md):
    pipeline block streams (std_msgs/Float64MultiArray) and /diagnostics: RELIABLE, KEEP_LAST 64;
    /clock, vehicle/odometry, mounts/wrench/*: BEST_EFFORT, KEEP_LAST 64;
    viewer/markers (the latched 3D scene, docs/foxglove.md): RELIABLE, TRANSIENT_LOCAL.
    The QoS is then adapted to the publishers actually present (a best-effort publisher on a
    contract-reliable topic, transient-local publishers), and the publishers' offered QoS is
    stored in the bag. A topic of unknown type is subscribed once a publisher is discovered.
Published:
    ``pipeline/ack`` (diagnostic_msgs/KeyValue, key ``recorder``, RELIABLE, KEEP_LAST 64):
    after each ``fatigue/damage`` block is written, the time [s] of its last sample.
    ``/diagnostics`` (diagnostic_msgs/DiagnosticArray, RELIABLE, KEEP_LAST 50), 1 Hz: messages
    written, flushes, bad damage blocks dropped from acknowledgement.

Parameters
----------
output_dir : str
    Bag directory to create (empty: ``rosbag2_<date-time>`` in the working directory).
flush_period : float, s, (0, 1]
    Maximum time between flushes (default 0.5 s).
chunk_size : int, bytes, >= 1024
    MCAP chunk size limit.
topics : str[]
    ``'name'`` or ``'name:pkg/msg/Type'``.
log_time : {'sim', 'receive'}
    Log times on the simulation clock (default) or the recorder's wall clock at reception.
viewer_rate_hz : float, Hz of simulation time, >= 0
    Rate of the viewer topics in the bag (default 50); 0 records the live ones as received.
"""
from __future__ import annotations

import sys

import datetime
import time
import importlib
from pathlib import Path
from typing import Callable, Dict, List, Optional, Sequence

import numpy as np

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from std_msgs.msg import Float64MultiArray

from msg_tools.bag_write import BEST_EFFORT_TOPICS, DAMAGE_TOPIC, LATCHED_TOPICS, \
    RECORDER_SCHEMA, BagWriter, parse_topic_entry, qos_profile
from msg_tools.bag_write import qos_profile as _qos_profile
from msg_tools.blocks import from_block
from msg_tools.cdr import decode_float64_multi_array
from msg_tools.decimate import SimTimeDecimator
from msg_tools.errors import BlockError, ParameterError
from msg_tools.sim_clock import SimClockStamper
from msg_tools.viewer import odometry_cdr_rows, times_ns, wrench_cdr_rows
from msg_tools.nodes.flow import AckPublisher
from msg_tools.nodes.ros_params import declare_schema

NODE_NAME = 'recorder'
#: Subscription depth: a recorder must keep up, and 64 matches the pipeline streams' depth.
SUBSCRIPTION_DEPTH = 64
#: /diagnostics: reliable, depth 50 (the contract for /diagnostics).
DIAGNOSTICS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50,
                             reliability=ReliabilityPolicy.RELIABLE)
GRAPH_PERIOD = 0.5      # s between graph checks (QoS adaptation, topics of unknown type)
DIAGNOSTICS_PERIOD = 1.0
ODOMETRY_TOPIC = 'vehicle/odometry'
WRENCH_PREFIX = 'mounts/wrench/'
BODY_MOTION_TOPIC = 'vehicle/body_motion'
FORCES_TOPIC = 'mounts/forces'
ODOMETRY_TYPE = 'nav_msgs/msg/Odometry'
WRENCH_TYPE = 'geometry_msgs/msg/WrenchStamped'
#: Offered QoS stored for a viewer topic the recorder writes while no live publisher is seen
#: (the nodes' viewer QoS: best effort, KEEP_LAST 10).
VIEWER_OFFERED_QOS = (_qos_profile(reliability='best_effort', depth=10),)
ODOMETRY_CHANNELS = ('heave', 'pitch', 'roll', 'heave_rate', 'pitch_rate', 'roll_rate')


def is_viewer_topic(name: str) -> bool:
    """True for ``vehicle/odometry`` and ``mounts/wrench/<m>`` (any namespace)."""
    key = name.lstrip('/')
    return key.endswith(ODOMETRY_TOPIC) or WRENCH_PREFIX in key


def message_class(type_name: str, parameter: str = 'recorder.topics'):
    """The Python message class of ``pkg/msg/Type``; ParameterError if it is not installed."""
    pkg, _, name = type_name.split('/')
    try:
        return getattr(importlib.import_module(f'{pkg}.msg'), name)
    except (ImportError, AttributeError):
        raise ParameterError(parameter, 'an installed message type', type_name) from None


def qos_to_dict(qos) -> dict:
    """An rclpy QoSProfile (as offered by a discovered publisher) -> rosbag2 v9 dict."""
    def ns(duration):
        value = int(duration.nanoseconds)
        return None if value >= 2 ** 63 - 1 else value
    return qos_profile(
        reliability=qos.reliability.name.lower(), durability=qos.durability.name.lower(),
        history=qos.history.name.lower(), depth=int(qos.depth), deadline_ns=ns(qos.deadline),
        lifespan_ns=ns(qos.lifespan), liveliness=qos.liveliness.name.lower(),
        liveliness_lease_duration_ns=ns(qos.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(qos.avoid_ros_namespace_conventions))


def contract_qos(name: str) -> QoSProfile:
    """Subscription QoS of a topic by contract (see module docstring)."""
    best_effort = name.lstrip('/') in BEST_EFFORT_TOPICS
    latched = name.lstrip('/') in LATCHED_TOPICS
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=SUBSCRIPTION_DEPTH,
                      reliability=ReliabilityPolicy.BEST_EFFORT if best_effort
                      else ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched
                      else DurabilityPolicy.VOLATILE)


def adapted_qos(publisher_qos: List[QoSProfile]) -> QoSProfile:
    """A subscription QoS compatible with every publisher (how rosbag2 adapts).

    Reliable only if every publisher is reliable; transient-local only if every publisher is.
    """
    reliable = all(q.reliability == ReliabilityPolicy.RELIABLE for q in publisher_qos)
    latched = all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in publisher_qos)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=SUBSCRIPTION_DEPTH,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def _compatible(sub: QoSProfile, publisher_qos: List[QoSProfile]) -> bool:
    # Only a publisher known to be incompatible counts: right after discovery the graph can
    # report a policy as UNKNOWN, and re-subscribing then would lose (or duplicate) messages.
    for q in publisher_qos:
        if sub.reliability == ReliabilityPolicy.RELIABLE and \
                q.reliability == ReliabilityPolicy.BEST_EFFORT:
            return False
        if sub.durability == DurabilityPolicy.TRANSIENT_LOCAL and \
                q.durability == DurabilityPolicy.VOLATILE:
            return False
    return True


def default_output_dir() -> str:
    """``rosbag2_YYYY_MM_DD-HH_MM_SS`` (rosbag2's default bag name)."""
    return datetime.datetime.now().strftime('rosbag2_%Y_%m_%d-%H_%M_%S')


class Recorder(Node):
    """Record the pipeline topics into a crash-safe rosbag2 MCAP bag (see module docstring).

    Parameters
    ----------
    context : rclpy.context.Context, optional
    parameter_overrides : list of rclpy.parameter.Parameter, optional
    bag_factory : callable, optional
        ``bag_factory(path, flush_period, chunk_size) -> BagWriter`` (injected by tests).
    """

    def __init__(self, context=None, parameter_overrides=None,
                 bag_factory: Optional[Callable[..., BagWriter]] = None):
        self.bag: Optional[BagWriter] = None     # destroy_node may run if construction fails
        super().__init__(NODE_NAME, context=context, parameter_overrides=parameter_overrides)
        self.params = declare_schema(self, RECORDER_SCHEMA)
        self._types: Dict[str, Optional[str]] = {}
        contract: Dict[str, QoSProfile] = {}
        for name, type_name in (parse_topic_entry(e) for e in self.params['topics']):
            if type_name is not None:
                message_class(type_name)         # fail before the bag exists
            resolved = self.resolve_topic_name(name)
            self._types[resolved] = type_name
            contract[resolved] = contract_qos(name)
        self._sim_clock = SimClockStamper() if self.params['log_time'] == 'sim' else None
        # Viewer topics written by the recorder in simulation time (module docstring).
        self._viewer_rate = float(self.params['viewer_rate_hz'])
        self._viewer_topics: Dict[str, str] = {}         # resolved viewer topic -> type
        self._viewer_decimators: Dict[str, SimTimeDecimator] = {}
        self.viewer_errors = 0
        if self._viewer_rate > 0:
            for resolved in [r for r in self._types if is_viewer_topic(r)]:
                self._viewer_topics[resolved] = self._types.pop(resolved) or (
                    ODOMETRY_TYPE if resolved.endswith(ODOMETRY_TOPIC) else WRENCH_TYPE)
            self._odometry_topic = self.resolve_topic_name(ODOMETRY_TOPIC)
            self._wrench_prefix = self.resolve_topic_name(WRENCH_PREFIX + 'x')[:-1]
            self._sources: Dict[str, str] = {}
            if self._odometry_topic in self._viewer_topics:
                self._sources[self.resolve_topic_name(BODY_MOTION_TOPIC)] = 'odometry'
            if any(t.startswith(self._wrench_prefix) for t in self._viewer_topics):
                self._sources[self.resolve_topic_name(FORCES_TOPIC)] = 'wrench'
        else:
            self._sources = {}
        out = self.params['output_dir'] or default_output_dir()
        factory = bag_factory or BagWriter
        self.bag = factory(Path(out), flush_period=self.params['flush_period'],
                           chunk_size=self.params['chunk_size'])
        self.bag_path = self.bag.path
        self._subs: Dict[str, object] = {}
        self._sub_qos: Dict[str, QoSProfile] = {}
        self._damage_topic = self.resolve_topic_name(DAMAGE_TOPIC)
        self.ack = AckPublisher(self, NODE_NAME)
        self.bad_damage_blocks = 0
        self.write_errors = 0
        self._block_types = dict(self._types)    # what each subscription delivers
        for source in self._sources:
            self._block_types.setdefault(source, 'std_msgs/msg/Float64MultiArray')
        for resolved, type_name in self._block_types.items():
            if type_name is not None:
                self._subscribe(resolved, contract.get(resolved) or contract_qos(resolved))
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', DIAGNOSTICS_QOS)
        # Flushing from a timer bounds the loss after SIGKILL even when no message arrives.
        self.create_timer(self.params['flush_period'] / 2.0, self.flush_callback)
        self.create_timer(GRAPH_PERIOD, self.graph_callback)
        self.create_timer(DIAGNOSTICS_PERIOD, self.diagnostics_callback)
        self.get_logger().info(f'{NODE_NAME} ready')
        self.get_logger().info(f'recording {len(self._types)} topic(s) to {self.bag_path}')

    # -- subscriptions --------------------------------------------------------------------
    def _subscribe(self, topic: str, qos: QoSProfile) -> None:
        old = self._subs.pop(topic, None)
        if old is not None:
            self.destroy_subscription(old)
        self._subs[topic] = self.create_subscription(
            message_class(self._block_types[topic]), topic, self._make_callback(topic), qos,
            raw=True)
        self._sub_qos[topic] = qos

    def _make_callback(self, topic: str):
        if not self.params['message_info']:
            # rclpy's EventsExecutor cannot pass message info (Kilted: SystemError); the
            # publish time is then the receive time.
            def message_callback_no_info(data):
                self._on_message(topic, data, None)
            return message_callback_no_info

        def message_callback(data, info):
            self._on_message(topic, data, info)
        return message_callback

    def _on_message(self, topic: str, data: bytes, info) -> None:
        wall_ns = time.time_ns()
        publish_ns = (int(info['source_timestamp']) if info else 0) or wall_ns
        if topic in self._types:
            if self._sim_clock is None:
                log_ns = wall_ns
            else:
                log_ns = self._sim_clock.stamp(topic, self._types[topic], data)
            if not self._write(topic, self._types[topic], data, log_ns, publish_ns):
                return
        source = self._sources.get(topic)
        if source is not None:
            self._write_viewer(topic, source, data, wall_ns, publish_ns)
        if topic == self._damage_topic:
            self._ack_damage(data)

    def _write(self, topic: str, type_name: str, data: bytes, log_ns: int,
               publish_ns: int) -> bool:
        return self._write_many(topic, type_name, (data,), (log_ns,), publish_ns)

    def _write_many(self, topic: str, type_name: str, datas: Sequence[bytes],
                    log_ns: Sequence[int], publish_ns: int) -> bool:
        try:
            if topic not in self.bag.topics:
                offered = self._offered_qos(topic)
                if not offered and topic in self._viewer_topics:
                    offered = list(VIEWER_OFFERED_QOS)
                self.bag.add_topic(topic, type_name, offered)
            self.bag.write_many(topic, datas, log_ns, publish_ns)
        except (OSError, ValueError) as exc:
            self.write_errors += 1
            self.get_logger().error(f'cannot write {topic}: {exc}', throttle_duration_sec=5.0)
            return False
        return True

    def _viewer_log_times(self, topic: str, t: np.ndarray, wall_ns: int) -> np.ndarray:
        if self._sim_clock is None:
            return np.full(t.size, wall_ns, dtype=np.int64)
        return self._sim_clock.log_times(topic, times_ns(t))

    def _write_viewer(self, topic: str, source: str, data: bytes, wall_ns: int,
                      publish_ns: int) -> None:
        """Write the viewer messages of one body-motion or mount-force block (module
        docstring): the rows one per 1 / viewer_rate_hz s of simulation time, built and
        written for the whole block at once (msg_tools.viewer's row builders).
        """
        try:
            msg = decode_float64_multi_array(data)
            dims = msg.layout.dim
            channels = dims[1].label.split(',') if len(dims) == 2 else []
            n, c = (dims[0].size, dims[1].size) if len(dims) == 2 else (0, 0)
            if not channels or len(channels) != c or channels[0] != 't' or \
                    msg.data.size < n * c:
                raise BlockError(topic, 'a block (t first)', ','.join(channels))
            samples = msg.data[:n * c].reshape(n, c)
            decimator = self._viewer_decimators.setdefault(
                topic, SimTimeDecimator(self._viewer_rate))
            rows = decimator.rows(samples[:, 0])
            if source == 'odometry':
                try:
                    cols = [channels.index(name) for name in ODOMETRY_CHANNELS]
                except ValueError:
                    raise BlockError(topic, 'channels ' + ','.join(ODOMETRY_CHANNELS),
                                     ','.join(channels)) from None
                if rows.size:
                    picked = samples[rows]
                    t = picked[:, 0]
                    self._write_many(self._odometry_topic, ODOMETRY_TYPE,
                                     odometry_cdr_rows(t, *(picked[:, j] for j in cols)),
                                     self._viewer_log_times(self._odometry_topic, t, wall_ns),
                                     publish_ns)
                return
            mounts = []
            for j, name in enumerate(channels):
                if name.startswith('fx_'):
                    m = name[3:]
                    wrench_topic = self._wrench_prefix + m
                    if wrench_topic in self._viewer_topics and \
                            channels[j + 1:j + 3] == [f'fy_{m}', f'fz_{m}']:
                        mounts.append((wrench_topic, m, j))
            if rows.size:
                picked = samples[rows]
                t = picked[:, 0]
                for wrench_topic, m, j in mounts:
                    self._write_many(wrench_topic, WRENCH_TYPE,
                                     wrench_cdr_rows(t, m, picked[:, j:j + 3]),
                                     self._viewer_log_times(wrench_topic, t, wall_ns),
                                     publish_ns)
        except BlockError as exc:
            self.viewer_errors += 1
            self.get_logger().warning(f'no viewer messages from {topic}: {exc}',
                                      throttle_duration_sec=5.0)

    def _ack_damage(self, data: bytes) -> None:
        try:
            block = from_block(deserialize_message(data, Float64MultiArray))
        except BlockError as exc:
            self.bad_damage_blocks += 1
            self.get_logger().warning(f'damage block not acknowledged: {exc}',
                                      throttle_duration_sec=5.0)
            return
        self.ack.ack(float(block.t[-1]))

    def _offered_qos(self, topic: str) -> list:
        return [qos_to_dict(i.qos_profile) for i in self.get_publishers_info_by_topic(topic)]

    # -- timers ---------------------------------------------------------------------------
    def flush_callback(self) -> None:
        try:
            self.bag.flush_if_due()
        except (OSError, ValueError) as exc:
            self.write_errors += 1
            self.get_logger().error(f'cannot flush the bag: {exc}', throttle_duration_sec=5.0)

    def graph_callback(self) -> None:
        """Subscribe topics of unknown type once published; adapt QoS to the publishers."""
        for topic, type_name in list(self._block_types.items()):
            infos = self.get_publishers_info_by_topic(topic)
            if not infos:
                continue
            if type_name is None:
                self._types[topic] = self._block_types[topic] = infos[0].topic_type
                self._subscribe(topic, adapted_qos([i.qos_profile for i in infos]))
                self.get_logger().info(f'recording {topic} ({infos[0].topic_type})')
            elif not _compatible(self._sub_qos[topic], [i.qos_profile for i in infos]):
                self._subscribe(topic, adapted_qos([i.qos_profile for i in infos]))
                self.get_logger().info(f'{topic}: subscription QoS adapted to its publishers')

    def diagnostics_callback(self) -> None:
        status = DiagnosticStatus(
            name=f'{self.get_name()}', hardware_id='',
            level=DiagnosticStatus.OK if not (self.bad_damage_blocks or self.write_errors)
            else DiagnosticStatus.WARN,
            message='recording' if not self.write_errors else 'write errors')
        status.values = [
            KeyValue(key='bag', value=str(self.bag_path)),
            KeyValue(key='messages_written', value=str(self.bag.message_count)),
            KeyValue(key='flushes', value=str(self.bag.flush_count)),
            KeyValue(key='bad_damage_blocks', value=str(self.bad_damage_blocks)),
            KeyValue(key='write_errors', value=str(self.write_errors)),
            KeyValue(key='viewer_errors', value=str(self.viewer_errors)),
            KeyValue(key='sim_time_s', value=repr(self._sim_clock.now_ns * 1e-9)
                     if self._sim_clock is not None else ''),
            # Writer-side matching of the ack (a multi-process runner starts the source on it).
            KeyValue(key='matched_pipeline/ack', value=str(self.ack.matched)),
        ]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(msg)

    # -- shutdown -------------------------------------------------------------------------
    def close_bag(self) -> None:
        """Write the summary, footer and metadata.yaml (idempotent)."""
        if self.bag is not None and not self.bag.closed:
            self.bag.close()
            self.get_logger().info(f'{self.bag.message_count} message(s) written to '
                                   f'{self.bag_path}')

    def destroy_node(self):
        self.close_bag()
        return super().destroy_node()


def main(args=None):
    """Run the ``recorder`` node (``ros2 run suspension_fatigue recorder``).

    Returns the exit code.
    """
    from msg_tools.nodes.main import run_node
    return run_node(Recorder, 'recorder', args)


if __name__ == '__main__':  # pragma: no cover
    sys.exit(main())
