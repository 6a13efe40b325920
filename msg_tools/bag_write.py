r"""Writing rosbag2-layout MCAP bags (pure; no rclpy): :class:`BagWriter` on ``mcap.Writer``,
the interface definitions and type hashes it stores, QoS profiles, ``metadata.yaml`` and the
recorder's parameter schema.

A bag is a directory holding ``metadata.yaml`` (rosbag2 format version 9) and one ``.mcap``
file laid out as rosbag2's MCAP storage plugin writes it, so that standard ROS 2 tooling
(``ros2 bag``, Foxglove, the ``mcap`` CLI, the independent ``rosbags`` package) reads it:

* MCAP header profile ``ros2``;
* one schema per message type, named ``pkg/msg/Type``, encoding ``ros2msg``, whose data is the
  full definition text: the root ``.msg`` text, then each dependency once, sorted, each as
  ``"\n" + "=" * 80 + "\nMSG: pkg/Type\n" + text`` (how rosbag2 builds it);
* one channel per topic with message encoding ``cdr`` and metadata ``offered_qos_profiles``
  (YAML, rosbag2 version 9 spelling) and ``topic_type_hash`` (RIHS01, read from the ``.json``
  that ships beside each ``.msg``);
* messages are the raw CDR bytes as received, with integer-nanosecond log and publish times.

Crash safety
------------
The writer closes its current chunk and flushes it to the operating system at least every
``flush_period`` seconds (default 0.5 s): a process killed with SIGKILL loses at most the data
since the last flush. Such a file has no summary or footer, so indexed readers refuse it;
:func:`msg_tools.bag_recover.recover_bag` reads it as a stream and rewrites a valid bag.

One source for message definitions and type hashes: the installed interface files,
``<prefix>/share/<pkg>/msg/<Type>.msg`` (:func:`message_definition`) and ``<Type>.json``
(:func:`type_hash`), where ``<prefix>`` is found from the Python message package's location,
then ``AMENT_PREFIX_PATH``, then ``sys.prefix``.
"""
from __future__ import annotations

import functools
import importlib.util
import json
import os
import re
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple

import yaml
from mcap.writer import CompressionType, Writer

from .errors import InputFileError, ParameterError
from .outdir import PRE_RECORD_FILES, final_name
from .params import _SAFE_LOADER, Param, ParamSchema

__all__ = [
    'BagWriter', 'TopicInfo', 'message_definition', 'type_hash', 'normalize_type_name',
    'qos_profile', 'find_interface_file', 'METADATA_VERSION', 'DEFAULT_FLUSH_PERIOD',
    'DEFAULT_CHUNK_SIZE', 'PIPELINE_TOPICS', 'BEST_EFFORT_TOPICS', 'DAMAGE_TOPIC',
    'RECORDER_SCHEMA', 'known_topic_type', 'parse_topic_entry', 'MAGIC',
]

#: MCAP magic bytes (file start and end).
MAGIC = b'\x89MCAP0\r\n'
#: libyaml's C emitter when PyYAML has it (same YAML, ~10x faster than the Python emitter:
#: the recorder writes metadata.yaml and one offered-QoS document per topic).
_YAML_DUMPER = getattr(yaml, 'CSafeDumper', yaml.SafeDumper)

#: rosbag2 metadata.yaml format version written (Jazzy and later).
METADATA_VERSION = 9
#: Seconds between forced flushes: SIGKILL loses at most this much data (plus one write).
DEFAULT_FLUSH_PERIOD = 0.5
#: Chunk size limit in bytes (rosbag2's MCAP default is 768 KiB); a flush closes a chunk sooner.
DEFAULT_CHUNK_SIZE = 768 * 1024
PROFILE = 'ros2'
SCHEMA_ENCODING = 'ros2msg'
MESSAGE_ENCODING = 'cdr'
LIBRARY = 'suspension_fatigue msg_tools.bag'
_SEPARATOR = '=' * 80
_PRIMITIVES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16', 'int32',
    'uint32', 'int64', 'uint64', 'string', 'wstring'})
#: rmw's "infinite" duration as rosbag2 writes it in QoS profiles (sec, nsec).
_INFINITE = (9223372036, 854775807)


# --------------------------------------------------------------------------------------------
# Interface definitions
# --------------------------------------------------------------------------------------------

def normalize_type_name(type_name: str) -> str:
    """``pkg/Type`` or ``pkg/msg/Type`` -> ``pkg/msg/Type``; ParameterError otherwise."""
    parts = str(type_name).strip().split('/')
    if len(parts) == 2 and all(parts):
        return f'{parts[0]}/msg/{parts[1]}'
    if len(parts) == 3 and all(parts) and parts[1] == 'msg':
        return '/'.join(parts)
    raise ParameterError('type', "a message type 'pkg/msg/Type'", type_name)


def _share_dirs(package: str) -> List[Path]:
    """Candidate ``<prefix>/share/<package>`` directories, most specific first (looked up once
    per package and ``AMENT_PREFIX_PATH``: a recorder registers a dozen topics at start-up).
    """
    return list(_share_dirs_cached(package, os.environ.get('AMENT_PREFIX_PATH', ''),
                                   sys.prefix))


@functools.lru_cache(maxsize=256)
def _share_dirs_cached(package: str, ament_prefix_path: str, sys_prefix: str) -> tuple:
    prefixes: List[Path] = []
    try:
        spec = importlib.util.find_spec(package)
    except (ImportError, ValueError):
        spec = None
    if spec is not None and spec.origin:
        # <prefix>/lib/pythonX.Y/site-packages/<package>/__init__.py -> walk up to <prefix>.
        for parent in Path(spec.origin).resolve().parents:
            prefixes.append(parent)
            if len(prefixes) > 6:
                break
    for entry in ament_prefix_path.split(os.pathsep):
        if entry:
            prefixes.append(Path(entry))
    prefixes.append(Path(sys_prefix))
    out, seen = [], set()
    for prefix in prefixes:
        cand = prefix / 'share' / package
        if cand not in seen and cand.is_dir():
            seen.add(cand)
            out.append(cand)
    return tuple(out)


def find_interface_file(type_name: str, suffix: str = '.msg') -> Path:
    """The installed interface file (``.msg`` or ``.json``) of ``pkg/msg/Type``.

    Raises
    ------
    InputFileError
        If no ``share/<pkg>/msg/<Type><suffix>`` is found in any prefix.
    """
    pkg, _, name = normalize_type_name(type_name).split('/')
    for share in _share_dirs(pkg):
        cand = share / 'msg' / f'{name}{suffix}'
        if cand.is_file():
            return cand
    raise InputFileError(f'share/{pkg}/msg/{name}{suffix}',
                         f'interface file of {type_name} not found (searched the package '
                         'location, AMENT_PREFIX_PATH and sys.prefix)')


def _dependencies(text: str, package: str) -> List[str]:
    """Non-primitive field types of a ``.msg`` text as ``pkg/Type``."""
    deps = []
    for line in text.splitlines():
        line = line.strip()
        if not line or line.startswith('#'):
            continue
        token = line.split()[0]
        base = re.sub(r'\[[^\]]*\]$', '', token).split('<=')[0]
        if base in _PRIMITIVES:
            continue
        parts = base.split('/')
        if len(parts) == 3:
            deps.append(f'{parts[0]}/{parts[2]}')
        elif len(parts) == 2:
            deps.append(base)
        elif base == 'Header':
            deps.append('std_msgs/Header')
        else:
            deps.append(f'{package}/{base}')
    return deps


def message_definition(type_name: str) -> str:
    """Full ``ros2msg`` definition text of a message type (see :func:`_message_definition`);
    cached per type and interface search path.
    """
    return _message_definition_cached(normalize_type_name(type_name),
                                      os.environ.get('AMENT_PREFIX_PATH', ''))


@functools.lru_cache(maxsize=256)
def _message_definition_cached(type_name: str, _ament_prefix_path: str) -> str:
    return _message_definition(type_name)


def _message_definition(type_name: str) -> str:
    r"""Full ``ros2msg`` definition text of a message type, as rosbag2 stores it in MCAP.

    The root type's ``.msg`` text, then every (transitive) dependency once, sorted by name,
    each preceded by ``"\n" + "=" * 80 + "\nMSG: pkg/Type\n"``.

    Parameters
    ----------
    type_name : str
        ``pkg/msg/Type`` (or ``pkg/Type``).
    """
    root = normalize_type_name(type_name)
    pkg = root.split('/')[0]
    root_text = find_interface_file(root).read_text()
    texts: Dict[str, str] = {}
    pending = _dependencies(root_text, pkg)
    while pending:
        dep = pending.pop()
        if dep in texts:
            continue
        dep_pkg, dep_name = dep.split('/')
        text = find_interface_file(f'{dep_pkg}/msg/{dep_name}').read_text()
        texts[dep] = text
        pending.extend(_dependencies(text, dep_pkg))
    out = root_text
    for dep in sorted(texts):
        out += f'\n{_SEPARATOR}\nMSG: {dep}\n{texts[dep]}'
    return out


def type_hash(type_name: str) -> str:
    """The RIHS01 type hash of ``pkg/msg/Type`` from the installed ``.json`` description
    (cached per type and interface search path).
    """
    return _type_hash_cached(normalize_type_name(type_name),
                             os.environ.get('AMENT_PREFIX_PATH', ''))


@functools.lru_cache(maxsize=256)
def _type_hash_cached(root: str, _ament_prefix_path: str) -> str:
    path = find_interface_file(root, '.json')
    try:
        doc = json.loads(path.read_text())
        for entry in doc['type_hashes']:
            if entry['type_name'] == root:
                return str(entry['hash_string'])
    except (ValueError, KeyError, TypeError) as exc:
        raise InputFileError(path, f'malformed type description ({exc})') from None
    raise InputFileError(path, f'no type hash for {root}')


# --------------------------------------------------------------------------------------------
# QoS profiles (rosbag2 metadata version 9 spelling)
# --------------------------------------------------------------------------------------------

def _duration(ns: Optional[int]) -> Dict[str, int]:
    if ns is None:
        return {'sec': _INFINITE[0], 'nsec': _INFINITE[1]}
    ns = int(ns)
    return {'sec': ns // 1_000_000_000, 'nsec': ns % 1_000_000_000}


def qos_profile(reliability: str = 'reliable', durability: str = 'volatile',
                history: str = 'keep_last', depth: int = 64,
                deadline_ns: Optional[int] = None, lifespan_ns: Optional[int] = None,
                liveliness: str = 'automatic', liveliness_lease_duration_ns: Optional[int] = None,
                avoid_ros_namespace_conventions: bool = False) -> Dict[str, Any]:
    """One offered QoS profile as rosbag2 (metadata v9) writes it; ``None`` durations = infinite.

    Policy names are lower case (``reliable``, ``best_effort``, ``transient_local``, ...);
    durations are ``{'sec', 'nsec'}``.
    """
    return {
        'history': str(history), 'depth': int(depth), 'reliability': str(reliability),
        'durability': str(durability), 'deadline': _duration(deadline_ns),
        'lifespan': _duration(lifespan_ns), 'liveliness': str(liveliness),
        'liveliness_lease_duration': _duration(liveliness_lease_duration_ns),
        'avoid_ros_namespace_conventions': bool(avoid_ros_namespace_conventions),
    }


def _qos_yaml(profiles: Sequence[Mapping[str, Any]]) -> str:
    """rosbag2's YAML text of offered QoS profiles (cached: a recorder's topics share a few)."""
    return _qos_yaml_cached(json.dumps([dict(p) for p in profiles]))


@functools.lru_cache(maxsize=64)
def _qos_yaml_cached(key: str) -> str:
    return _qos_yaml_text(json.loads(key))


def _qos_yaml_text(profiles: Sequence[Mapping[str, Any]]) -> str:
    if not profiles:
        return ''
    return yaml.dump([dict(p) for p in profiles], Dumper=_YAML_DUMPER, sort_keys=False,
                     default_flow_style=False).strip()


def _parse_qos_yaml(text: str) -> List[Dict[str, Any]]:
    if not text:
        return []
    try:
        value = yaml.load(text, Loader=_SAFE_LOADER)
    except yaml.YAMLError:
        return []
    return list(value) if isinstance(value, list) else []


# --------------------------------------------------------------------------------------------
# Writer
# --------------------------------------------------------------------------------------------

@dataclass
class TopicInfo:
    """One topic of a bag (``name`` fully qualified, ``type`` ``pkg/msg/Type``)."""

    name: str
    type: str
    offered_qos_profiles: List[Dict[str, Any]] = field(default_factory=list)
    type_hash: str = ''
    message_count: int = 0
    first_ns: Optional[int] = None
    last_ns: Optional[int] = None

    def as_dict(self) -> Dict[str, Any]:
        return {'name': self.name, 'type': self.type, 'message_count': self.message_count,
                'offered_qos_profiles': self.offered_qos_profiles, 'type_hash': self.type_hash}


def _ros_distro() -> str:
    # The rclpy wheels of this project are Kilted; a sourced ROS 2 install sets ROS_DISTRO.
    return os.environ.get('ROS_DISTRO') or 'kilted'


def _metadata_document(mcap_name: str, topics: Sequence[TopicInfo]) -> Dict[str, Any]:
    counted = [t for t in topics]
    firsts = [t.first_ns for t in counted if t.first_ns is not None]
    lasts = [t.last_ns for t in counted if t.last_ns is not None]
    start = min(firsts) if firsts else 0
    duration = (max(lasts) - start) if lasts else 0
    total = sum(t.message_count for t in counted)
    return {'rosbag2_bagfile_information': {
        'version': METADATA_VERSION,
        'storage_identifier': 'mcap',
        'duration': {'nanoseconds': int(duration)},
        'starting_time': {'nanoseconds_since_epoch': int(start)},
        'message_count': int(total),
        'topics_with_message_count': [
            {'topic_metadata': {'name': t.name, 'type': t.type,
                                'serialization_format': MESSAGE_ENCODING,
                                'offered_qos_profiles': t.offered_qos_profiles,
                                'type_description_hash': t.type_hash},
             'message_count': int(t.message_count)} for t in counted],
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [mcap_name],
        'files': [{'path': mcap_name,
                   'starting_time': {'nanoseconds_since_epoch': int(start)},
                   'duration': {'nanoseconds': int(duration)},
                   'message_count': int(total)}],
        'custom_data': {},
        'ros_distro': _ros_distro(),
    }}


def _write_metadata(directory: Path, mcap_name: str, topics: Sequence[TopicInfo]) -> None:
    tmp = directory / 'metadata.yaml.tmp'
    tmp.write_text(yaml.dump(_metadata_document(mcap_name, topics), Dumper=_YAML_DUMPER,
                             sort_keys=False))
    os.replace(tmp, directory / 'metadata.yaml')


class BagWriter:
    """Write a rosbag2-layout MCAP bag from raw CDR messages, crash-safely.

    Parameters
    ----------
    path : str or Path
        Bag directory to create (must not exist, or be empty but for a ``params.yaml``). The
        MCAP file is ``<path>/<dirname>_0.mcap``, as rosbag2 names it (``<dirname>`` without
        a staging suffix ``.partial-<pid>``, :func:`msg_tools.outdir.final_name`).
    flush_period : float
        Maximum time [s] between flushes to the operating system, 0 < flush_period <= 1. A
        write after the period has elapsed flushes; call :meth:`flush_if_due` from a timer when
        writes may pause.
    chunk_size : int
        MCAP chunk size limit [bytes].
    clock : callable, optional
        Monotonic clock [s] for the flush period (injected by tests).

    Examples
    --------
    >>> with BagWriter(tmp / 'bag') as bag:                              # doctest: +SKIP
    ...     bag.add_topic('/road/profile', 'std_msgs/msg/Float64MultiArray')
    ...     bag.write('/road/profile', cdr_bytes, log_time_ns=1_000)
    """

    def __init__(self, path, flush_period: float = DEFAULT_FLUSH_PERIOD,
                 chunk_size: int = DEFAULT_CHUNK_SIZE,
                 clock: Optional[Callable[[], float]] = None):
        if not (isinstance(flush_period, (int, float)) and 0 < flush_period <= 1.0):
            raise ParameterError('flush_period', 'a period in s, > 0 and <= 1', flush_period)
        if not (isinstance(chunk_size, int) and chunk_size > 0):
            raise ParameterError('chunk_size', 'a positive number of bytes', chunk_size)
        self.path = Path(path)
        # A run writes params.yaml into the bag directory before the recorder opens it there.
        if self.path.exists() and (not self.path.is_dir() or any(
                p.name not in PRE_RECORD_FILES for p in self.path.iterdir())):
            raise InputFileError(self.path, 'already exists and is not an empty directory; '
                                 'choose another bag path')
        self.path.mkdir(parents=True, exist_ok=True)
        # Named after the final directory: a staging 'corner.partial-42' writes corner_0.mcap.
        self.mcap_name = f'{final_name(self.path.name)}_0.mcap'
        self.mcap_path = self.path / self.mcap_name
        self.flush_period = float(flush_period)
        self._clock = clock or time.monotonic
        self._file = open(self.mcap_path, 'wb')
        self._writer = Writer(self._file, chunk_size=chunk_size,
                              compression=CompressionType.NONE)
        self._writer.start(profile=PROFILE, library=LIBRARY)
        self._writer.add_metadata('rosbag2', {'ROS_DISTRO': _ros_distro()})
        self._schemas: Dict[str, int] = {}
        self._channels: Dict[str, int] = {}
        self._sequence: Dict[str, int] = {}
        self.topics: Dict[str, TopicInfo] = {}
        self.message_count = 0
        self.flush_count = 0
        self._last_flush = self._clock()
        self._closed = False
        self._writer.flush()     # header on disk at once: even an early kill leaves a bag

    # -- topics ---------------------------------------------------------------------------
    def add_topic(self, name: str, type_name: str,
                  offered_qos_profiles: Sequence[Mapping[str, Any]] = (),
                  definition: Optional[str] = None, hash_rihs01: Optional[str] = None) -> None:
        """Register a topic (fully qualified ``name``) of message type ``type_name``.

        ``definition`` and ``hash_rihs01`` default to the installed interface files.
        Registering a topic again with the same type is a no-op; another type is an error.
        """
        self._check_open()
        type_name = normalize_type_name(type_name)
        if name in self.topics:
            if self.topics[name].type != type_name:
                raise ParameterError(f'topic {name}', f'type {self.topics[name].type}',
                                     type_name)
            return
        if type_name not in self._schemas:
            text = message_definition(type_name) if definition is None else definition
            self._schemas[type_name] = self._writer.register_schema(
                type_name, SCHEMA_ENCODING, text.encode('utf-8'))
        digest = type_hash(type_name) if hash_rihs01 is None else hash_rihs01
        profiles = [dict(p) for p in offered_qos_profiles]
        self._channels[name] = self._writer.register_channel(
            name, MESSAGE_ENCODING, self._schemas[type_name],
            {'offered_qos_profiles': _qos_yaml(profiles), 'topic_type_hash': digest})
        self._sequence[name] = 0
        self.topics[name] = TopicInfo(name, type_name, profiles, digest)

    # -- messages -------------------------------------------------------------------------
    def write(self, topic: str, data: bytes, log_time_ns: int,
              publish_time_ns: Optional[int] = None) -> None:
        """Append one raw CDR message; times are integer nanoseconds."""
        self.write_many(topic, (data,), (log_time_ns,), publish_time_ns)

    def write_many(self, topic: str, datas: Sequence[bytes], log_times_ns: Sequence[int],
                   publish_time_ns: Optional[int] = None) -> None:
        """Append several raw CDR messages of one topic, in order (what :meth:`write` does
        for each, with one topic lookup and one flush check): ``log_times_ns`` [ns] one per
        message; ``publish_time_ns`` [ns] for all (default: each message's log time).
        """
        self._check_open()
        channel = self._channels.get(topic)
        if channel is None:
            raise ParameterError('topic', 'a topic registered with add_topic', topic)
        if len(datas) != len(log_times_ns):
            raise ParameterError('log_times_ns', f'{len(datas)} log times (one per message)',
                                 len(log_times_ns))
        if not len(datas):
            return
        times = [int(t) for t in log_times_ns]
        seq = self._sequence[topic]
        add = self._writer.add_message
        for data, log_ns in zip(datas, times):
            seq += 1
            add(channel, log_ns, bytes(data),
                log_ns if publish_time_ns is None else int(publish_time_ns), seq)
        self._sequence[topic] = seq
        info = self.topics[topic]
        info.message_count += len(times)
        lo, hi = min(times), max(times)
        if info.first_ns is None or lo < info.first_ns:
            info.first_ns = lo
        if info.last_ns is None or hi > info.last_ns:
            info.last_ns = hi
        self.message_count += len(times)
        self.flush_if_due()

    def flush(self) -> None:
        """Close the current chunk and hand everything to the operating system."""
        self._check_open()
        self._writer.flush()
        self.flush_count += 1
        self._last_flush = self._clock()

    def flush_if_due(self) -> bool:
        """Flush if ``flush_period`` has elapsed since the last flush; True if it did."""
        if self._closed or self._clock() - self._last_flush < self.flush_period:
            return False
        self.flush()
        return True

    def close(self) -> None:
        """Write the summary and footer, close the file and write ``metadata.yaml``."""
        if self._closed:
            return
        self._closed = True
        try:
            self._writer.finish()
        finally:
            self._file.close()
        _write_metadata(self.path, self.mcap_name, list(self.topics.values()))

    @property
    def closed(self) -> bool:
        return self._closed

    def _check_open(self) -> None:
        if self._closed:
            raise ValueError(f'bag {self.path} is closed')

    def __enter__(self) -> 'BagWriter':
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# --------------------------------------------------------------------------------------------
# Recording configuration (the recorder's parameter schema)
# --------------------------------------------------------------------------------------------
F64_BLOCK = 'std_msgs/msg/Float64MultiArray'

#: Every topic of docs/architecture.md with its type, as (name, type). Relative names resolve
#: in the recorder's namespace; /clock and /diagnostics are absolute by convention.
PIPELINE_TOPICS: Tuple[Tuple[str, str], ...] = (
    ('/clock', 'rosgraph_msgs/msg/Clock'),
    ('road/profile', F64_BLOCK),
    ('vehicle/body_motion', F64_BLOCK),
    ('vehicle/state', F64_BLOCK),
    ('vehicle/odometry', 'nav_msgs/msg/Odometry'),
    ('mounts/forces', F64_BLOCK),
    ('mounts/wrench/fl', 'geometry_msgs/msg/WrenchStamped'),
    ('mounts/wrench/fr', 'geometry_msgs/msg/WrenchStamped'),
    ('mounts/wrench/rl', 'geometry_msgs/msg/WrenchStamped'),
    ('mounts/wrench/rr', 'geometry_msgs/msg/WrenchStamped'),
    ('fatigue/stress', F64_BLOCK),
    ('fatigue/damage', F64_BLOCK),
    ('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray'),
    ('viewer/markers', 'visualization_msgs/msg/MarkerArray'),
)

#: Topics whose publishers are best effort by contract (viewers, clock); the rest are reliable.
BEST_EFFORT_TOPICS = frozenset({'clock', 'vehicle/odometry', 'mounts/wrench/fl',
                                'mounts/wrench/fr', 'mounts/wrench/rl', 'mounts/wrench/rr'})

#: Latched topics (transient-local publishers: the 3D scene, msg_tools.markers): the recorder
#: subscribes transient local, so it gets the scene even when it was published before.
LATCHED_TOPICS = frozenset({'viewer/markers'})

#: The block stream the recorder acknowledges on pipeline/ack (it is the tail of the graph).
DAMAGE_TOPIC = 'fatigue/damage'


def known_topic_type(name: str) -> Optional[str]:
    """The contract type of a pipeline topic (``'road/profile'`` or ``'/road/profile'``)."""
    key = name.lstrip('/')
    for topic, type_name in PIPELINE_TOPICS:
        if topic.lstrip('/') == key:
            return type_name
    if key.startswith('mounts/wrench/'):
        return 'geometry_msgs/msg/WrenchStamped'
    return None


def parse_topic_entry(entry: str) -> Tuple[str, Optional[str]]:
    """``'name'`` or ``'name:pkg/msg/Type'`` -> ``(name, type or None)``.

    Without an explicit type, the contract type of a pipeline topic is used, else ``None``
    (the recorder then takes the type from the first publisher it discovers).
    """
    text = str(entry).strip()
    name, sep, type_name = text.partition(':')
    name = name.strip()
    if not name or ' ' in name:
        raise ParameterError('recorder.topics', "entries 'name' or 'name:pkg/msg/Type'", entry)
    if sep:
        try:
            return name, normalize_type_name(type_name)
        except ParameterError:
            raise ParameterError('recorder.topics', "entries 'name' or 'name:pkg/msg/Type'",
                                 entry) from None
    return name, known_topic_type(name)


RECORDER_SCHEMA = ParamSchema('recorder', (
    Param('message_info', True, 'record each message\'s publish time from its message info; '
          'false: publish time = receive time (needed with rclpy\'s EventsExecutor)'),
    Param('output_dir', '', 'Bag directory to create (must not exist or be empty); empty: '
          'rosbag2_<YYYY_MM_DD-HH_MM_SS> in the working directory'),
    Param('flush_period', DEFAULT_FLUSH_PERIOD, 'Maximum time between flushes to disk: a '
          'SIGKILL loses at most this much data', unit='s', min=0.0, min_exclusive=True,
          max=1.0),
    Param('chunk_size', DEFAULT_CHUNK_SIZE, 'MCAP chunk size limit (a flush closes a chunk '
          'sooner)', unit='B', min=1024),
    Param('topics', tuple(name for name, _ in PIPELINE_TOPICS),
          "Topics to record, 'name' or 'name:pkg/msg/Type' (type of a pipeline topic from the "
          'contract, of another topic from its first discovered publisher)', element=str),
    Param('log_time', 'sim', "Log time of each message: 'sim' = its simulation time (a block's "
          'last sample, a stamp, else the latest /clock or block time seen; strictly increasing '
          "per topic), as ros2 bag record --use-sim-time; 'receive' = the recorder's wall clock "
          'at reception', choices=('sim', 'receive')),
    Param('viewer_rate_hz', 50.0, 'Rate of the viewer topics in the bag (vehicle/odometry, '
          'mounts/wrench/<m>), in messages per second of simulation time, written by the '
          'recorder from vehicle/body_motion and mounts/forces; 0: record the live, wall-capped '
          'viewer topics as received', unit='Hz', min=0.0, max=10000.0),
))
