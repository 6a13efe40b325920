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
from typing import (IO, Callable, Dict, Iterable, Iterator, List, NamedTuple, Optional,
                    Tuple)

import numpy as np

__all__ = ['RawMessage', 'iter_raw_messages', 'iter_aligned_messages', 'library_raw_messages',
           'MAGIC']

#: ``(topic, log_time_ns, data)`` as yielded.
RawMessage = Tuple[str, int, bytes]

#: MCAP magic bytes (file start and end).
MAGIC = b'\x89MCAP0\r\n'

_OP_FOOTER = 0x02
_OP_CHANNEL = 0x04
_OP_MESSAGE = 0x05
_OP_CHUNK = 0x06
_OP_MESSAGE_INDEX = 0x07
_OP_CHUNK_INDEX = 0x08
_OP_STATISTICS = 0x0B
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
_INDEX_OFFSET = struct.Struct('<HQ')    # message_index_offsets entry: channel id, file offset
_CHANNEL_COUNT = struct.Struct('<HQ')   # channel_message_counts entry: channel id, count
#: Statistics: message_count u64, schema_count u16, channel_count u32, attachment_count u32,
#: metadata_count u32, chunk_count u32, message_start_time u64, message_end_time u64.
_STATISTICS_HEAD = struct.Struct('<QHIIIIQQ')
_MESSAGE_INDEX_HEAD = struct.Struct('<BQHI')  # opcode, length, channel id, records byte length
_INDEX_ENTRY = struct.Struct('<QQ')     # MessageIndex entry: log_time, offset in chunk records
#: Chunk record header up to its records: opcode, length, _CHUNK_HEAD, records length.
_CHUNK_RECORDS_AT = 9 + _CHUNK_HEAD.size + 8
#: Message record header up to its data: opcode, length, _MESSAGE_PREFIX.
_MESSAGE_DATA_AT = 9 + _MESSAGE_PREFIX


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


class _Summary(NamedTuple):
    """What the readers use of a summary section.

    ``chunks``: per ChunkIndex ``(message_start_time, message_end_time, chunk_start_offset,
    chunk_length, compression, channel ids of message_index_offsets)``, in file order;
    ``indexes``: per ChunkIndex ``(chunk_start_offset, chunk_length, message_index_length,
    {channel id: MessageIndex record offset})``; ``counts``: the Statistics record's
    ``channel_message_counts`` (None without a Statistics record).
    """

    channels: Dict[int, str]
    chunks: List[_ChunkIndexRow]
    indexes: List[Tuple[int, int, int, Dict[int, int]]]
    counts: Optional[Dict[int, int]]


def _summary(f: IO[bytes], read_at: Callable[[int, int], bytes]) -> _Summary:
    """Channels ``{id: topic}``, chunk indexes and statistics of a complete file's summary."""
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
    indexes = []
    stats = None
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
            pairs = tuple(_INDEX_OFFSET.unpack_from(mv, q) for q in range(p, p + map_len, 10))
            ids = tuple(cid for cid, _ in pairs)
            (index_length,) = _U64.unpack_from(mv, p + map_len)
            compression, _ = _string(mv, p + map_len + 8, stop)
            chunks.append((start, finish, offset, chunk_length, compression, ids))
            indexes.append((offset, chunk_length, index_length, dict(pairs)))
        elif opcode == _OP_STATISTICS:
            if stats is not None or body + _STATISTICS_HEAD.size + 4 > stop:
                raise _Unsupported('bad statistics record')
            p = body + _STATISTICS_HEAD.size
            (map_len,) = _U32.unpack_from(mv, p)
            p += 4
            if map_len % 10 or p + map_len > stop:
                raise _Unsupported('bad statistics channel counts')
            stats = dict(_CHANNEL_COUNT.unpack_from(mv, q) for q in range(p, p + map_len, 10))
        pos = stop
    return _Summary(channels, chunks, indexes, stats)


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


def _fileno(f: IO[bytes]) -> Optional[int]:
    """``f``'s file descriptor, or None for a file object without one (e.g. ``BytesIO``)."""
    try:
        return f.fileno()
    except (AttributeError, OSError, ValueError):
        return None


def _reader_at(f: IO[bytes]) -> Callable[[int, int], bytes]:
    """``read_at(offset, length) -> bytes`` on ``f``: ``os.pread`` on a real file, else
    seek + read; a short read is :class:`_Unsupported`."""
    pread = getattr(os, 'pread', None)
    fd = _fileno(f)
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


def _aligned_empty(size: int) -> np.ndarray:
    """A new writable uint8 array of ``size`` bytes starting at an address = 4 (mod 8).

    CDR aligns a float64 array to 8 bytes counted from the end of its 4-byte encapsulation
    header, so in message data placed this way every float64 array is 8-byte aligned and
    ``numpy.frombuffer`` gives arrays usable in place.
    """
    raw = np.empty(size + 8, dtype=np.uint8)
    shift = (4 - raw.__array_interface__['data'][0]) % 8
    return raw[shift:shift + size]


def _aligned_copy(data) -> np.ndarray:
    out = _aligned_empty(len(data))
    out[:] = np.frombuffer(data, dtype=np.uint8)
    return out


def _readv_at(f: IO[bytes]) -> Callable[[int, list], int]:
    """``readv_at(offset, buffers) -> bytes read``: fills the writable buffers in turn from
    ``offset`` (``os.preadv`` on a real file, else seek + readinto)."""
    preadv = getattr(os, 'preadv', None)
    fd = _fileno(f)
    if preadv is not None and fd is not None:
        def readv_at(offset: int, buffers: list) -> int:
            return preadv(fd, buffers, offset)
    else:
        def readv_at(offset: int, buffers: list) -> int:
            f.seek(offset)
            got = 0
            for b in buffers:
                n = f.readinto(b) or 0
                got += n
                if n < len(b):
                    break
            return got
    return readv_at


#: Message record up to its data: opcode, length, channel_id, sequence, log_time, publish_time.
_MESSAGE_RECORD = struct.Struct('<BQHIQQ')


def _bytes_reader(f: IO[bytes], read_at: Callable[[int, int], bytes]):
    """``read(pos, limit, guess) -> (channel id, log_time, data bytes)`` of the Message record
    at file offset ``pos`` (its chunk's records end at ``limit``); a record expected small
    (``guess``: the channel's previous data length) is read with its header in one call."""
    unpack = _MESSAGE_RECORD.unpack_from

    def read(pos: int, limit: int, guess: int):
        want = _MESSAGE_DATA_AT + guess if guess <= _WINDOW else _MESSAGE_DATA_AT
        head = read_at(pos, min(want, limit - pos))
        opcode, n, cid, _seq, log_time, _pub = unpack(head, 0)
        if opcode != _OP_MESSAGE or n < _MESSAGE_PREFIX or pos + 9 + n > limit:
            raise _Unsupported('message index points at no message record')
        stop = 9 + n
        if stop <= len(head):
            return cid, log_time, head[_MESSAGE_DATA_AT:stop]
        return cid, log_time, read_at(pos + _MESSAGE_DATA_AT, stop - _MESSAGE_DATA_AT)
    return read


def _aligned_reader(f: IO[bytes]):
    """As :func:`_bytes_reader`, data read straight into a new :func:`_aligned_empty` array
    (one ``preadv`` of the header and ``guess`` bytes; the rest after when it is longer)."""
    readv_at = _readv_at(f)
    unpack = _MESSAGE_RECORD.unpack_from

    def read(pos: int, limit: int, guess: int):
        head = bytearray(_MESSAGE_DATA_AT)
        buf = _aligned_empty(max(0, min(guess, limit - pos - _MESSAGE_DATA_AT)))
        got = readv_at(pos, [head, buf])
        if got < _MESSAGE_DATA_AT:
            raise _Unsupported('short read')
        opcode, n, cid, _seq, log_time, _pub = unpack(head, 0)
        if opcode != _OP_MESSAGE or n < _MESSAGE_PREFIX or pos + 9 + n > limit:
            raise _Unsupported('message index points at no message record')
        size = n - _MESSAGE_PREFIX
        if size <= len(buf):
            if got < _MESSAGE_DATA_AT + size:
                raise _Unsupported('short read')
            return cid, log_time, buf[:size]
        data = _aligned_empty(size)
        if readv_at(pos + _MESSAGE_DATA_AT, [data]) != size:
            raise _Unsupported('short read')
        return cid, log_time, data
    return read


#: Per chunk offset: (file offset where its records end, [(log_time, chunk offset, position
#: in chunk records, channel id)] of its wanted messages, as its message indexes list them).
_Located = Dict[int, Tuple[int, list]]


def _locate(read_at: Callable[[int, int], bytes], summary: _Summary, chunks,
            wanted) -> Optional[_Located]:
    """Where the wanted messages of the selected ``chunks`` are, from their MessageIndex
    records; None when those cannot be trusted to list exactly the messages the walk would
    find (no Statistics record to count them against, a count that differs, an index record
    that is missing, malformed or names a position outside its chunk, a log time outside the
    chunk's range). Reads two small records per chunk, before any message is yielded."""
    if summary.counts is None:
        return None
    index_of = {row[0]: row for row in summary.indexes}
    found: Dict[int, int] = {}
    located: _Located = {}
    try:
        for start, finish, offset, length in chunks:
            _offset, _length, index_length, offsets = index_of[offset]
            cids = [cid for cid in offsets if wanted is None or cid in wanted]
            if not cids:
                continue
            head = read_at(offset, _CHUNK_RECORDS_AT)
            opcode, body_len = _REC.unpack_from(head, 0)
            comp_len = _CHUNK_HEAD.unpack_from(head, 9)[4]
            (records_len,) = _U64.unpack_from(head, _CHUNK_RECORDS_AT - 8)
            if (opcode != _OP_CHUNK or comp_len or 9 + body_len > length
                    or _CHUNK_RECORDS_AT + records_len > 9 + body_len):
                return None
            at = offset + length
            region = read_at(at, index_length)
            entries = []
            for cid in cids:
                p = offsets[cid] - at
                if p < 0 or p + _MESSAGE_INDEX_HEAD.size > index_length:
                    return None
                opcode, n, channel, array_len = _MESSAGE_INDEX_HEAD.unpack_from(region, p)
                if (opcode != _OP_MESSAGE_INDEX or channel != cid or array_len % 16
                        or 6 + array_len > n or p + 9 + n > index_length):
                    return None
                q = p + _MESSAGE_INDEX_HEAD.size
                for log_time, position in _INDEX_ENTRY.iter_unpack(region[q:q + array_len]):
                    if (not start <= log_time <= finish
                            or position + _MESSAGE_DATA_AT > records_len):
                        return None
                    entries.append((log_time, offset, position, cid))
                found[cid] = found.get(cid, 0) + array_len // 16
            if len({e[2] for e in entries}) != len(entries):
                return None
            located[offset] = (offset + _CHUNK_RECORDS_AT + records_len, entries)
    except (_Unsupported, KeyError, struct.error):
        return None
    counts = summary.counts
    for cid in summary.channels if wanted is None else wanted:
        if found.get(cid, 0) != counts.get(cid, 0):
            return None
    return located


def _indexed_group(group, located: _Located, channels: Dict[int, str], read_message,
                   guess: Dict[int, int]) -> list:
    """The group's wanted messages as ``(log_time, offset, position, topic, data)`` in the
    walk's order, read at their indexed positions (:class:`_Unsupported` when a record does
    not match its index entry)."""
    entries = []
    for chunk in group:
        entries.extend(located.get(chunk[2], (0, ()))[1])
    if len(entries) > 1:
        entries = _sorted_group(entries)
    out = []
    for log_time, offset, position, cid in entries:
        limit = located[offset][0]
        got_cid, got_time, data = read_message(offset + _CHUNK_RECORDS_AT + position, limit,
                                               guess.get(cid, 0))
        if got_cid != cid or got_time != log_time:
            raise _Unsupported('message index entry does not match its record')
        guess[cid] = len(data)
        out.append((log_time, offset, position, channels[cid], data))
    return out


def _iter_messages(f: IO[bytes], topics, fallback, reader, convert) -> Iterator[RawMessage]:
    """The reader behind :func:`iter_raw_messages` and :func:`iter_aligned_messages`.

    ``reader(f, read_at)`` makes the indexed message reader (see :func:`_bytes_reader`);
    ``convert`` turns data bytes of the walk and of the fallback into the same kind.
    """
    selected = None if topics is None else list(topics)
    if fallback is None:
        def fallback() -> Iterator[RawMessage]:
            return library_raw_messages(f, selected)

    def from_fallback(skip: int) -> Iterator[RawMessage]:
        f.seek(0)
        for topic, log_time, data in islice(fallback(), skip, None):
            yield topic, log_time, convert(data)

    read_at = _reader_at(f)
    try:
        summary = _summary(f, read_at)
        channels = summary.channels
        if not summary.chunks:
            raise _Unsupported('no chunk indexes')
        chunks = _select(channels, summary.chunks, selected)
        groups = _groups(chunks)
    except _Unsupported:
        yield from from_fallback(0)
        return
    if selected is None:
        wanted = None
    else:
        names = set(selected)
        wanted = frozenset(cid for cid, topic in channels.items() if topic in names)
    # Indexed reading (only the wanted records are read) where the message indexes are
    # complete and consistent; the walk of every record header otherwise, group by group.
    located = _locate(read_at, summary, chunks, wanted)
    read_message = reader(f, read_at) if located is not None else None
    guess: Dict[int, int] = {}
    done = 0
    for group in groups:
        messages = None
        if located is not None:
            try:
                messages = _indexed_group(group, located, channels, read_message, guess)
            except _Unsupported:
                messages = None
        if messages is None:
            messages = []
            try:
                for chunk in group:
                    _chunk_messages(read_at, chunk, channels, wanted, messages)
            except _Unsupported:
                yield from from_fallback(done)
                return
            if len(group) > 1 or len(messages) > 1:
                messages = _sorted_group(messages)
            for log_time, _offset, _pos, topic, data in messages:
                yield topic, log_time, convert(data)
        else:
            for log_time, _offset, _pos, topic, data in messages:
                yield topic, log_time, data
        done += len(messages)


def _same(data):
    return data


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
    return _iter_messages(f, topics, fallback, _bytes_reader, _same)


def iter_aligned_messages(f: IO[bytes], topics: Optional[Iterable[str]] = None,
                          fallback: Optional[Callable[[], Iterator[RawMessage]]] = None
                          ) -> Iterator[Tuple[str, int, np.ndarray]]:
    """:func:`iter_raw_messages` with each message's data in its own aligned buffer.

    Same messages, order, fallbacks and parameters; ``data`` is a new writable ``uint8``
    array (:func:`_aligned_empty`: its first byte at an address = 4 mod 8) holding the
    message's bytes, read into it directly on the indexed path (copied from the walk's or the
    fallback's bytes otherwise). A CDR message's float64 arrays then sit 8-byte aligned, so
    :func:`msg_tools.cdr.decode_float64_multi_array` returns arrays that can be used without
    a copy: nothing else refers to the buffer.
    """
    return _iter_messages(f, topics, fallback, lambda f, _read_at: _aligned_reader(f),
                          _aligned_copy)
