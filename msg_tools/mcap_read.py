"""Fast reader of raw messages from a complete, uncompressed MCAP file (pure; no rclpy).

Offline replay reads one topic's raw CDR messages from our own bags; the ``mcap`` library's
``SeekingReader.iter_messages`` builds a record object per summary record, chunk and message
and orders them through a heap of Python wrappers, which costs tens of milliseconds for a
one-minute bag. This module reads the same messages straight from the bytes, following the MCAP
specification (https://mcap.dev/spec):

* the Footer (last record before the closing magic) gives the summary section's offset;
* the summary's Channel records map channel id -> topic, its ChunkIndex records give each
  chunk's log-time range, file offset, length, compression and (``message_index_offsets``
  keys) which channels it holds, so only chunks holding a wanted channel are read;
* each such chunk's records (opcode u8, length u64, body) are walked through a small read
  window (:func:`_chunk_messages`: other channels' records are skipped unread) and parsed
  with :func:`struct.unpack_from`; a Message record body is channel_id u16, sequence u32,
  log_time u64, publish_time u64, then the data.

Order
-----
Messages come in exactly the order of ``mcap.reader.SeekingReader.iter_messages(topics,
log_time_order=True)`` (mcap 1.x): that reader keeps ChunkIndex records and messages in one heap
ordered by log time, ties broken by chunk start offset, then by the record's position in its
chunk; a chunk is opened when its index reaches the top (keyed by its ``message_start_time``).
With truthful chunk indexes this is the total order of the key ``(log_time, chunk offset,
position in chunk)``. Here chunks are grouped: sorted by ``(message_start_time, offset)``, a new
group starts where no earlier chunk can hold a message that sorts after the next chunk's first
one. Each group is read, sorted by that key (skipped when already in order: the usual case of a
bag written in time order, where every chunk is its own group) and yielded before the next group
is read, so memory is bounded by the largest group.

Fallback
--------
Anything this reader does not handle is given to a ``fallback``: a callable returning the
library's iterator of ``(topic, log_time_ns, data)`` for the same selection (by default the
``mcap`` library's reader on the same file): compressed chunks (zstd, lz4), no summary (a
truncated file: the fallback reports it), no chunk indexes, an unknown channel, a chunk whose
messages lie outside its index's time range, a malformed record. A problem found in a chunk is
found before any message of its group is yielded; the fallback's iterator is then advanced past
the messages already yielded (the library yields those same messages first, in the same order),
so the sequence stays exactly the library's.
"""
from __future__ import annotations

import io
import os
import struct
from itertools import islice
from typing import IO, Callable, Dict, Iterable, Iterator, List, Optional, Tuple

__all__ = ['RawMessage', 'iter_raw_messages', 'library_raw_messages', 'MAGIC']

#: ``(topic, log_time_ns, data)`` as yielded.
RawMessage = Tuple[str, int, bytes]

#: MCAP magic bytes (file start and end).
MAGIC = b'\x89MCAP0\r\n'

_OP_FOOTER = 0x02
_OP_CHANNEL = 0x04
_OP_MESSAGE = 0x05
_OP_CHUNK = 0x06
_OP_CHUNK_INDEX = 0x08
#: Footer record: opcode u8, length u64, summary_start u64, summary_offset_start u64, crc u32.
_FOOTER_BODY = 8 + 8 + 4
_FOOTER_RECORD = 1 + 8 + _FOOTER_BODY
#: Message body prefix: channel_id u16, sequence u32, log_time u64, publish_time u64.
_MESSAGE_PREFIX = 2 + 4 + 8 + 8
#: Bytes read at a record header in a chunk: small records after it come with it. [B]
_WINDOW = 8192

_REC = struct.Struct('<BQ')             # record opcode, body length
_U16 = struct.Struct('<H')
_U32 = struct.Struct('<I')
_U64 = struct.Struct('<Q')
_FOOTER = struct.Struct('<BQQQI')
_CHANNEL_HEAD = struct.Struct('<HHI')   # id, schema_id, topic length
_CHUNK_INDEX_HEAD = struct.Struct('<QQQQI')  # start, end, offset, length, map byte length
_CHUNK_HEAD = struct.Struct('<QQQII')   # start, end, uncompressed size, crc, compression length
_MESSAGE_HEAD = struct.Struct('<HIQ')   # channel_id, sequence, log_time


class _Unsupported(Exception):
    """Internal: the file needs the library reader (unsupported or inconsistent content)."""


def library_raw_messages(f: IO[bytes], topics: Optional[List[str]]) -> Iterator[RawMessage]:
    """The ``mcap`` library's ``iter_messages(topics, log_time_order=True)`` as raw tuples.

    The reference (and default fallback) of :func:`iter_raw_messages`.
    """
    from mcap.reader import make_reader

    f.seek(0)
    reader = make_reader(f)
    for _schema, channel, message in reader.iter_messages(topics=topics, log_time_order=True):
        yield channel.topic, int(message.log_time), bytes(message.data)


def _string(mv: memoryview, pos: int, end: int) -> Tuple[str, int]:
    """An MCAP String (u32 byte length + UTF-8) at ``pos``; (text, position after)."""
    if pos + 4 > end:
        raise _Unsupported('string past record end')
    (n,) = _U32.unpack_from(mv, pos)
    stop = pos + 4 + n
    if stop > end:
        raise _Unsupported('string past record end')
    try:
        return str(mv[pos + 4:stop], 'utf-8'), stop
    except UnicodeDecodeError:
        raise _Unsupported('string not UTF-8') from None


_ChunkIndexRow = Tuple[int, int, int, int, str, Tuple[int, ...]]


def _summary(f: IO[bytes], read_at: Callable[[int, int], bytes]
             ) -> Tuple[Dict[int, str], List[_ChunkIndexRow]]:
    """Channels ``{id: topic}`` and chunk indexes of a complete file's summary section.

    Each chunk index is ``(message_start_time, message_end_time, chunk_start_offset,
    chunk_length, compression, channel ids of message_index_offsets)``, in file order.
    """
    f.seek(0)
    if f.read(len(MAGIC)) != MAGIC:
        raise _Unsupported('bad magic')
    size = f.seek(0, io.SEEK_END)
    footer_at = size - len(MAGIC) - _FOOTER_RECORD
    if footer_at < len(MAGIC):
        raise _Unsupported('too short')
    tail = read_at(footer_at, _FOOTER_RECORD + len(MAGIC))
    if tail[_FOOTER_RECORD:] != MAGIC:
        raise _Unsupported('no closing magic')
    opcode, length, summary_start, _offset_start, _crc = _FOOTER.unpack_from(tail, 0)
    if opcode != _OP_FOOTER or length != _FOOTER_BODY:
        raise _Unsupported('no footer')
    if not len(MAGIC) <= summary_start < footer_at:
        raise _Unsupported('no summary section')
    buf = read_at(summary_start, footer_at - summary_start)
    mv = memoryview(buf)
    end = len(buf)
    channels: Dict[int, str] = {}
    chunks = []
    pos = 0
    rec = _REC.unpack_from
    while pos < end:
        if pos + 9 > end:
            raise _Unsupported('summary record past its section')
        opcode, length = rec(mv, pos)
        body = pos + 9
        stop = body + length
        if stop > end:
            raise _Unsupported('summary record past its section')
        if opcode == _OP_CHANNEL:
            if body + _CHANNEL_HEAD.size > stop:
                raise _Unsupported('short channel record')
            cid = _U16.unpack_from(mv, body)[0]
            topic, _ = _string(mv, body + 4, stop)
            channels[cid] = topic
        elif opcode == _OP_CHUNK_INDEX:
            if body + _CHUNK_INDEX_HEAD.size > stop:
                raise _Unsupported('short chunk index record')
            start, finish, offset, chunk_length, map_len = _CHUNK_INDEX_HEAD.unpack_from(mv, body)
            p = body + _CHUNK_INDEX_HEAD.size
            if map_len % 10 or p + map_len + 8 > stop:
                raise _Unsupported('bad message index offsets')
            ids = tuple(_U16.unpack_from(mv, q)[0] for q in range(p, p + map_len, 10))
            compression, _ = _string(mv, p + map_len + 8, stop)
            chunks.append((start, finish, offset, chunk_length, compression, ids))
        pos = stop
    return channels, chunks


def _select(channels: Dict[int, str], chunks, topics: Optional[List[str]]):
    """Chunks the library would open for ``topics`` (same rule as its chunk filter)."""
    out = []
    seen = set()
    for start, finish, offset, length, compression, ids in chunks:
        if topics is not None and ids:
            for cid in ids:
                if cid not in channels:
                    raise _Unsupported('chunk index names an unknown channel')
            if not any(channels[cid] in topics for cid in ids):
                continue
        if compression:
            raise _Unsupported(f'{compression} chunk')
        if offset in seen:
            raise _Unsupported('two chunk indexes of one chunk')
        seen.add(offset)
        out.append((start, finish, offset, length))
    return out


def _groups(chunks) -> List[List[Tuple[int, int, int, int]]]:
    """Chunks in ``(start, offset)`` order, cut where earlier chunks all sort before the next."""
    groups: List[list] = []
    max_end = max_offset = -1
    for chunk in sorted(chunks, key=lambda c: (c[0], c[2])):
        start, finish, offset, _ = chunk
        if groups and (max_end > start or (max_end == start and max_offset > offset)):
            groups[-1].append(chunk)
        else:
            groups.append([chunk])
        max_end = max(max_end, finish)
        max_offset = max(max_offset, offset)
    return groups


def _reader_at(f: IO[bytes]) -> Callable[[int, int], bytes]:
    """``read_at(offset, length) -> bytes`` on ``f``: ``os.pread`` on a real file, else
    seek + read; a short read is :class:`_Unsupported`."""
    pread = getattr(os, 'pread', None)
    try:
        fd = f.fileno()
    except (AttributeError, OSError, ValueError):
        fd = None
    if pread is not None and fd is not None:
        def read_at(offset: int, length: int) -> bytes:
            data = pread(fd, length, offset)
            if len(data) != length:
                raise _Unsupported('short read')
            return data
    else:
        def read_at(offset: int, length: int) -> bytes:
            f.seek(offset)
            data = f.read(length)
            if len(data) != length:
                raise _Unsupported('short read')
            return data
    return read_at


def _chunk_messages(read_at: Callable[[int, int], bytes], chunk, channels: Dict[int, str],
                    wanted, out: list) -> None:
    """Append ``(log_time, offset, position, topic, data)`` of ``chunk``'s wanted messages.

    Every record header of the chunk is visited (as the library does), but through a small
    window read at the current record: records of other channels are skipped without being
    read, a wanted message's data is read on its own when it does not fit the window. A
    bag's chunks are mostly large messages of other topics, so this reads ~the wanted bytes
    instead of the whole chunk (reading is then no longer the cost; parsing stays the same).
    """
    start, finish, offset, length = chunk
    head_len = 9 + _CHUNK_HEAD.size + 8
    if length < head_len:
        raise _Unsupported('short chunk')
    win = read_at(offset, min(length, _WINDOW))
    wpos = 0                                    # chunk-relative offset of win[0]
    opcode, body_len = _REC.unpack_from(win, 0)
    if opcode != _OP_CHUNK or 9 + body_len > length:
        raise _Unsupported('no chunk record at the indexed offset')
    _start, _end, _size, _crc, comp_len = _CHUNK_HEAD.unpack_from(win, 9)
    if comp_len:
        raise _Unsupported('compressed chunk')
    (records_len,) = _U64.unpack_from(win, head_len - 8)
    pos = head_len
    end = pos + records_len
    if end > 9 + body_len:
        raise _Unsupported('chunk records past the chunk record')
    rec = _REC.unpack_from
    head = _MESSAGE_HEAD.unpack_from
    get_topic = channels.get
    need_max = 9 + _MESSAGE_HEAD.size
    while pos < end:
        if end - pos < 9:
            raise _Unsupported('torn record in chunk')
        need = min(need_max, end - pos)
        if pos + need > wpos + len(win):
            wpos = pos
            win = read_at(offset + pos, min(_WINDOW, end - pos))
        opcode, n = rec(win, pos - wpos)
        stop = pos + 9 + n
        if stop > end:
            raise _Unsupported('record past chunk end')
        if opcode == _OP_MESSAGE:
            if n < _MESSAGE_PREFIX:
                raise _Unsupported('short message record')
            cid, _seq, log_time = head(win, pos - wpos + 9)
            topic = get_topic(cid)
            if topic is None:
                raise _Unsupported('message on a channel not in the summary')
            if wanted is None or cid in wanted:
                if not start <= log_time <= finish:
                    raise _Unsupported('message outside its chunk index time range')
                first = pos + 9 + _MESSAGE_PREFIX
                if stop <= wpos + len(win):
                    data = win[first - wpos:stop - wpos]
                else:
                    data = read_at(offset + first, stop - first)
                out.append((log_time, offset, pos, topic, data))
        pos = stop


def _sorted_group(messages: list) -> list:
    previous = None
    for item in messages:
        key = item[:3]
        if previous is not None and key < previous:
            return sorted(messages, key=lambda m: m[:3])
        previous = key
    return messages


def iter_raw_messages(f: IO[bytes], topics: Optional[Iterable[str]] = None,
                      fallback: Optional[Callable[[], Iterator[RawMessage]]] = None
                      ) -> Iterator[RawMessage]:
    """Raw messages of a complete MCAP file in log-time order, as the ``mcap`` library gives.

    Parameters
    ----------
    f : binary file
        Seekable, opened for reading; must stay open while iterating.
    topics : iterable of str, optional
        Topic names to read; all by default (an empty selection reads nothing).
    fallback : callable, optional
        Returns an iterator of ``(topic, log_time_ns, data)`` for the same file and selection in
        the library's order; used for whatever this reader does not handle (see the module
        docstring); ``f`` is at its start when it is called. Default:
        :func:`library_raw_messages` on ``f``.

    Yields
    ------
    tuple of (str, int, bytes)
        Topic, log time [ns], raw message data (CDR for a ROS 2 bag).
    """
    selected = None if topics is None else list(topics)
    if fallback is None:
        def fallback() -> Iterator[RawMessage]:
            return library_raw_messages(f, selected)
    read_at = _reader_at(f)
    try:
        channels, index = _summary(f, read_at)
        if not index:
            raise _Unsupported('no chunk indexes')
        groups = _groups(_select(channels, index, selected))
    except _Unsupported:
        f.seek(0)
        yield from fallback()
        return
    if selected is None:
        wanted = None
    else:
        names = set(selected)
        wanted = frozenset(cid for cid, topic in channels.items() if topic in names)
    done = 0
    for group in groups:
        messages: list = []
        try:
            for chunk in group:
                _chunk_messages(read_at, chunk, channels, wanted, messages)
        except _Unsupported:
            f.seek(0)
            yield from islice(fallback(), done, None)
            return
        if len(group) > 1 or len(messages) > 1:
            messages = _sorted_group(messages)
        for log_time, _offset, _pos, topic, data in messages:
            yield topic, log_time, data
        done += len(messages)
