"""Reading rosbag2-layout MCAP bags with the ``mcap`` library (pure; no rclpy).

:func:`read_bag` is ``mcap.reader.make_reader(f).iter_messages(topics, log_time_order=True)``
(raw CDR bytes) or ``iter_decoded_messages`` (``mcap_ros2``'s decoder, from the bag's own
schemas); :func:`bag_info` summarises a bag from its MCAP summary section. A bag without a
summary (a recorder killed with SIGKILL) is refused with one line that says to run
``suspension-fatigue recover`` (:mod:`msg_tools.bag_recover`) first. Also the replay node's
parameter schema.
"""
from __future__ import annotations

import io
import struct
from pathlib import Path
from typing import Any, Dict, Iterator, NamedTuple, Optional, Sequence, Tuple

import yaml
from mcap.exceptions import McapError

from .bag_write import MAGIC, TopicInfo, _parse_qos_yaml
from .errors import InputFileError
from .params import _SAFE_LOADER, Param, ParamSchema

__all__ = ['BagMessage', 'read_bag', 'bag_info', 'bag_files', 'REPLAY_SCHEMA']


class BagMessage(NamedTuple):
    """One message read back: fully qualified topic, log time [ns], raw CDR or decoded."""

    topic: str
    log_time_ns: int
    data: Any


#: What the ``mcap`` library raises on a foreign, truncated or corrupt file.
_MCAP_READ_ERRORS = (McapError, struct.error, ValueError, EOFError, UnicodeDecodeError,
                     IndexError, KeyError)


def bag_files(path) -> Tuple[Path, Path]:
    """``(bag_directory, mcap_file)`` for a bag directory or a bare ``.mcap`` path.

    The ``.mcap`` file is the one ``metadata.yaml`` names, else the directory's only one.

    Raises
    ------
    InputFileError
        If ``path`` does not exist or the directory does not hold exactly one ``.mcap`` file.
    """
    path = Path(path)
    if path.is_file():
        return path.parent, path
    if not path.is_dir():
        raise InputFileError(path, 'no such bag (expected a bag directory or an .mcap file)')
    meta = path / 'metadata.yaml'
    if meta.is_file():
        try:
            doc = yaml.load(meta.read_text(), Loader=_SAFE_LOADER)     # libyaml: ~10x faster
            names = doc['rosbag2_bagfile_information']['relative_file_paths']
        except (yaml.YAMLError, KeyError, TypeError, UnicodeDecodeError, OSError):
            names = []              # an unreadable metadata.yaml: look for the .mcap file
        mcaps = [path / Path(n).name for n in names if str(n).endswith('.mcap')]
        if len(mcaps) == 1 and mcaps[0].is_file():
            return path, mcaps[0]
    mcaps = sorted(p for p in path.glob('*.mcap'))
    if len(mcaps) != 1:
        raise InputFileError(path, f'expected one .mcap file in the bag directory, found '
                             f'{len(mcaps)}')
    return path, mcaps[0]


def _not_mcap(mcap_path: Path, exc: BaseException) -> InputFileError:
    """The one-line error for a file the ``mcap`` library cannot read."""
    detail = ' '.join(str(exc).split()) or type(exc).__name__
    return InputFileError(mcap_path, f'not a readable MCAP bag ({detail}); expected a bag '
                                     'written by ros2 bag / suspension-fatigue (a truncated '
                                     'one: run `suspension-fatigue recover` first)')


def _open_reader(mcap_path: Path, f):
    """The ``mcap`` library's reader and the file's summary; a file that does not start with
    the MCAP magic, or has no readable summary/footer, is an InputFileError naming it.
    """
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    head = f.read(len(MAGIC))
    f.seek(0)
    if head != MAGIC:
        raise InputFileError(mcap_path, 'not an MCAP file (it does not start with the MCAP '
                             'magic bytes); expected the .mcap file of a ros2 bag')
    try:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
    except _MCAP_READ_ERRORS:
        summary = None
    if summary is None:
        raise InputFileError(mcap_path, 'no MCAP summary/footer (the recorder was killed?); '
                             'run `suspension-fatigue recover` on the bag first')
    return reader, summary


def read_bag(path, topics: Optional[Sequence[str]] = None,
             decode: bool = False) -> Iterator[BagMessage]:
    """Iterate the messages of a bag in log-time order (the ``mcap`` library's reader).

    Parameters
    ----------
    path : str or Path
        Bag directory or ``.mcap`` file (complete: recover a truncated one first).
    topics : sequence of str, optional
        Fully qualified topic names to read; all by default.
    decode : bool
        False: ``data`` is the raw CDR ``bytes``; True: a message decoded by ``mcap_ros2`` from
        the bag's own schema (attribute access like an rclpy message).

    Raises
    ------
    InputFileError
        If the file is not MCAP, has no summary (truncated: run ``recover``) or is corrupt.
    """
    _, mcap_path = bag_files(path)
    selected = list(topics) if topics is not None else None
    with open(mcap_path, 'rb') as f:
        reader, summary = _open_reader(mcap_path, f)
        try:
            if decode:
                for _schema, channel, message, decoded in reader.iter_decoded_messages(
                        topics=selected, log_time_order=True):
                    yield BagMessage(channel.topic, int(message.log_time), decoded)
            else:
                indexed = _indexed_messages(f, summary, selected)
                if indexed is None:
                    indexed = ((channel.topic, int(message.log_time), message.data)
                               for _schema, channel, message in reader.iter_messages(
                                   topics=selected, log_time_order=True))
                for topic, log_time, data in indexed:
                    yield BagMessage(topic, log_time, data)
        except _MCAP_READ_ERRORS as exc:
            raise _not_mcap(mcap_path, exc) from None


def _indexed_messages(f, summary, topics: Optional[Sequence[str]]):
    """The messages of ``topics`` found through the chunks' message indexes, or None where the
    bag has none (then ``iter_messages`` scans the chunks).

    Same messages and order as ``McapReader.iter_messages(topics, log_time_order=True)``
    (log time, then position in the file), but only the selected messages are parsed: the
    library's reader parses every record of each chunk it opens, which in a recorded run is
    mostly the small viewer messages (250 per simulated second) beside the one block per
    second that replay reads. Built on the library's record parsers (``ChunkIndex``,
    ``MessageIndex``, ``Chunk``, ``Message``) and its chunk decompression.

    Yields ``(topic, log_time_ns, data)``.
    """
    from mcap.data_stream import ReadDataStream
    from mcap.opcode import Opcode
    from mcap.records import Chunk, Message, MessageIndex
    from mcap.stream_reader import get_chunk_data_stream
    if topics is None:
        return None
    wanted = {cid: ch.topic for cid, ch in summary.channels.items() if ch.topic in topics}
    chunks = summary.chunk_indexes
    if not chunks or any(not c.message_index_offsets for c in chunks):
        return None
    entries = []                    # (log time, chunk start, offset in chunk, channel id)
    remaining: Dict[int, int] = {}  # messages still to yield per chunk
    for c in chunks:
        for cid in wanted.keys() & c.message_index_offsets.keys():
            f.seek(c.message_index_offsets[cid])
            stream = ReadDataStream(f)
            if stream.read1() != Opcode.MESSAGE_INDEX:
                raise ValueError(f'no message index at offset {c.message_index_offsets[cid]}')
            stream.read8()
            index = MessageIndex.read(stream)
            entries.extend((t, c.chunk_start_offset, off, cid) for t, off in index.records)
            remaining[c.chunk_start_offset] = remaining.get(c.chunk_start_offset, 0) + \
                len(index.records)
    entries.sort()

    def generate():
        loaded: Dict[int, bytes] = {}
        for log_time, start, offset, cid in entries:
            data = loaded.get(start)
            if data is None:
                f.seek(start + 1 + 8)
                chunk = Chunk.read(ReadDataStream(f))
                stream, length = get_chunk_data_stream(chunk)
                data = loaded[start] = stream.read(length)
            body = io.BytesIO(data)
            body.seek(offset)
            stream = ReadDataStream(body)
            if stream.read1() != Opcode.MESSAGE:
                raise ValueError(f'no message at offset {offset} of the chunk at {start}')
            message = Message.read(stream, stream.read8())
            if message.channel_id != cid:
                raise ValueError(f'message index of channel {cid} points at channel '
                                 f'{message.channel_id}')
            remaining[start] -= 1
            if not remaining[start]:
                del loaded[start]
            yield wanted[cid], int(message.log_time), message.data
    return generate()


def bag_info(path) -> Dict[str, Any]:
    """Summary of a complete bag from its MCAP summary section.

    Returns
    -------
    dict
        ``path``, ``storage_file``, ``profile``, ``library``, ``message_count``, ``start_ns``,
        ``end_ns``, ``duration_s``, ``chunk_count`` and ``topics`` (list of ``name``, ``type``,
        ``message_count``, ``offered_qos_profiles``, ``type_hash``), sorted by name.
    """
    bag_dir, mcap_path = bag_files(path)
    with open(mcap_path, 'rb') as f:
        reader, summary = _open_reader(mcap_path, f)
        try:
            header = reader.get_header()
        except _MCAP_READ_ERRORS as exc:
            raise _not_mcap(mcap_path, exc) from None
    stats = summary.statistics
    counts = dict(stats.channel_message_counts) if stats else {}
    topic_list = []
    for cid, ch in summary.channels.items():
        schema = summary.schemas.get(ch.schema_id)
        topic_list.append(TopicInfo(
            ch.topic, schema.name if schema else '',
            _parse_qos_yaml(ch.metadata.get('offered_qos_profiles', '')),
            ch.metadata.get('topic_type_hash', ''), int(counts.get(cid, 0))).as_dict())
    topic_list.sort(key=lambda t: t['name'])
    count = int(stats.message_count) if stats else 0
    start = int(stats.message_start_time) if stats and count else None
    end = int(stats.message_end_time) if stats and count else None
    return {
        'path': str(bag_dir), 'storage_file': mcap_path.name, 'profile': header.profile,
        'library': header.library, 'message_count': count, 'start_ns': start, 'end_ns': end,
        'duration_s': (end - start) * 1e-9 if count else 0.0,
        'chunk_count': int(stats.chunk_count) if stats else 0, 'topics': topic_list,
    }


# --------------------------------------------------------------------------------------------
# Replay configuration (the replay node's parameter schema)
# --------------------------------------------------------------------------------------------

REPLAY_SCHEMA = ParamSchema('replay', (
    Param('bag', '', 'Bag directory (or .mcap file) to replay; required'),
    Param('rate', 1.0, 'Playback rate factor: 1 = recorded pace, 2 = twice as fast, 0 = as fast '
          'as possible', min=0.0),
    Param('topics', (), 'Topics to replay (as recorded, leading / optional); empty: all',
          element=str),
    Param('clock', 'recorded', "/clock source: 'recorded' replays the bag's /clock, 'bag_time' "
          "publishes the recorded log time (like ros2 bag play --clock), 'none' publishes no "
          '/clock', choices=('recorded', 'bag_time', 'none')),
    Param('wait_for_subscribers', 0, 'Start only once every replayed topic has this many '
          'matched subscriptions (or wait_timeout has passed)', min=0),
    Param('wait_timeout', 10.0, 'Longest wait for subscribers before playback starts anyway',
          unit='s', min=0.0),
    Param('flow_consumers', (), 'Consumers whose pipeline/ack gate the flow topic (credit-based '
          'flow control); empty: no flow control', element=str),
    Param('flow_topic', 'road/profile', 'The block stream that flow control counts'),
    Param('max_blocks_in_flight', 8, 'Flow window in blocks of flow_topic', min=1, max=63),
))
