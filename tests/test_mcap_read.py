"""msg_tools.mcap_read: the fast raw-message reader gives exactly the (topic, log time, data)
sequence of the independent ``mcap`` library's ``iter_messages(log_time_order=True)``."""
from __future__ import annotations

import io
import random
import struct
from pathlib import Path

import pytest
from hypothesis import given, settings, strategies as st
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from msg_tools.bag import BagWriter, read_bag
from msg_tools.errors import InputFileError
from msg_tools.mcap_read import iter_raw_messages

TOPICS = ('/road/profile', '/vehicle/body_motion', '/clock')
T0 = 1_700_000_000_000_000_000


def _library(path: Path, topics=None):
    """Reference: the mcap library's reader."""
    with open(path, 'rb') as f:
        return [(c.topic, int(m.log_time), bytes(m.data)) for _s, c, m in
                make_reader(f).iter_messages(topics=topics, log_time_order=True)]


def _no_fallback():
    raise AssertionError('the fast reader fell back to the library')


def _fast(path: Path, topics=None, allow_fallback: bool = False):
    with open(path, 'rb') as f:
        if allow_fallback:
            return list(iter_raw_messages(f, topics))
        return list(iter_raw_messages(f, topics, fallback=_no_fallback))


def _payload(rng: random.Random, i: int) -> bytes:
    # Tiny, medium and larger-than-the-read-window messages.
    size = rng.choice((3, 40, 700, 9000, 20000))
    return bytes([i % 251]) * 4 + rng.randbytes(size)


def _selections():
    return [None, [], ['/nope'], [TOPICS[1]], [TOPICS[2], TOPICS[0]], list(TOPICS)]


def _our_bag(tmp_path: Path, times, chunk_size: int = 4000) -> Path:
    """A bag written by BagWriter: ``times`` is a list of (topic, log_time_ns)."""
    rng = random.Random(7)
    with BagWriter(tmp_path / 'bag', chunk_size=chunk_size) as bag:
        for topic in TOPICS:
            bag.add_topic(topic, 'std_msgs/msg/Float64MultiArray', definition='float64[] data',
                          hash_rihs01='RIHS01_' + '0' * 64)
        for i, (topic, t_ns) in enumerate(times):
            bag.write(topic, _payload(rng, i), t_ns)
    return bag.mcap_path


def _chunk_count(path: Path) -> int:
    with open(path, 'rb') as f:
        return len(make_reader(f).get_summary().chunk_indexes)


def _check_all_selections(path: Path, allow_fallback: bool = False) -> None:
    for topics in _selections():
        expected = _library(path, topics)
        assert _fast(path, topics, allow_fallback) == expected, topics
        assert [tuple(m) for m in read_bag(path, topics)] == expected, topics


def test_bagwriter_bag_several_topics_and_chunks(tmp_path):
    times = [(TOPICS[i % 3], T0 + (i // 3) * 10_000_000 + (i % 3)) for i in range(150)]
    path = _our_bag(tmp_path, times)
    assert _chunk_count(path) > 20
    _check_all_selections(path)
    assert len(_fast(path, [TOPICS[1]])) == 50
    # The bag directory too (metadata.yaml names the file).
    assert [tuple(m) for m in read_bag(tmp_path / 'bag', [TOPICS[0]])] == \
        _library(path, [TOPICS[0]])


def test_equal_log_times_across_topics_and_chunks(tmp_path):
    # Every topic at the same instants, and runs of one instant spanning several chunks.
    times = [(TOPICS[i % 3], T0 + (i // 12) * 1_000_000) for i in range(120)]
    path = _our_bag(tmp_path, times, chunk_size=3000)
    assert _chunk_count(path) > 10
    _check_all_selections(path)


def _library_writer_file(path: Path, records, chunk_size: int,
                         compression=CompressionType.NONE) -> Path:
    """An MCAP written by the mcap library's Writer; ``records`` = (channel index, log time)."""
    rng = random.Random(3)
    with open(path, 'wb') as f:
        writer = Writer(f, chunk_size=chunk_size, compression=compression)
        writer.start(profile='ros2', library='test')
        schema = writer.register_schema('std_msgs/msg/Float64MultiArray', 'ros2msg',
                                        b'float64[] data')
        channels = [writer.register_channel(t, 'cdr', schema) for t in TOPICS]
        for i, (k, t_ns) in enumerate(records):
            writer.add_message(channels[k], t_ns, _payload(rng, i), t_ns, i)
        writer.finish()
    return path


def test_out_of_order_log_times_across_chunks(tmp_path):
    rng = random.Random(11)
    # Times jump back and forth: chunks overlap in time; duplicates across topics and chunks.
    records = [(rng.randrange(3), T0 + rng.randrange(40) * 1000) for _ in range(200)]
    path = _library_writer_file(tmp_path / 'ooo.mcap', records, chunk_size=5000)
    assert _chunk_count(path) > 10
    _check_all_selections(path)


@settings(max_examples=25, deadline=None)
@given(records=st.lists(st.tuples(st.integers(0, 2), st.integers(0, 6)), max_size=40),
       chunk_size=st.sampled_from((1, 200, 3000, 10 ** 6)))
def test_matches_library_for_any_times_and_chunking(tmp_path_factory, records, chunk_size):
    path = tmp_path_factory.mktemp('h') / 'h.mcap'
    _library_writer_file(path, [(k, T0 + t) for k, t in records], chunk_size)
    for topics in (None, [TOPICS[0]], [TOPICS[1], TOPICS[2]]):
        assert _fast(path, topics, allow_fallback=not records) == _library(path, topics)


@pytest.mark.parametrize('compression', [CompressionType.ZSTD, CompressionType.LZ4])
def test_compressed_chunks_use_the_library(tmp_path, compression):
    records = [(i % 3, T0 + i * 1000) for i in range(60)]
    path = _library_writer_file(tmp_path / 'c.mcap', records, chunk_size=5000,
                                compression=compression)
    with open(path, 'rb') as f:
        with pytest.raises(AssertionError, match='fell back'):
            list(iter_raw_messages(f, None, fallback=_no_fallback))
    _check_all_selections(path, allow_fallback=True)


def _summary_records(data: bytes):
    """(opcode, body offset, body length) of the summary records of a complete MCAP."""
    summary_start = struct.unpack_from('<Q', data, len(data) - 8 - 20)[0]
    pos, out = summary_start, []
    while pos < len(data) - 8 - 29:
        opcode, length = struct.unpack_from('<BQ', data, pos)
        out.append((opcode, pos + 9, length))
        pos += 9 + length
    return out


def test_inconsistent_chunk_index_falls_back_midway_with_the_library_order(tmp_path):
    records = [(i % 3, T0 + i * 1000) for i in range(90)]
    path = _library_writer_file(tmp_path / 'x.mcap', records, chunk_size=4000)
    data = bytearray(path.read_bytes())
    indexes = [r for r in _summary_records(bytes(data)) if r[0] == 0x08]
    assert len(indexes) > 4
    # The 4th chunk's index claims an end time before its real messages.
    body = indexes[3][1]
    start = struct.unpack_from('<Q', data, body)[0]
    struct.pack_into('<Q', data, body + 8, start)
    path.write_bytes(bytes(data))
    calls = []

    def fallback():
        calls.append(1)
        yield from _library(path, None)

    with open(path, 'rb') as f:
        got = list(iter_raw_messages(f, None, fallback=fallback))
    assert calls == [1]
    assert got == _library(path, None)
    assert [tuple(m) for m in read_bag(path)] == got


def test_truncated_file_is_an_input_file_error(tmp_path):
    times = [(TOPICS[i % 3], T0 + i * 1_000_000) for i in range(30)]
    path = _our_bag(tmp_path, times)
    data = path.read_bytes()
    cut = tmp_path / 'cut.mcap'
    for size in (len(data) - 1, len(data) - 37, len(data) // 2, 60):
        cut.write_bytes(data[:size])
        with pytest.raises(InputFileError, match='no MCAP summary'):
            list(read_bag(cut, [TOPICS[1]]))


def test_file_object_without_fileno(tmp_path):
    times = [(TOPICS[i % 3], T0 + i * 1_000_000) for i in range(30)]
    path = _our_bag(tmp_path, times)
    got = list(iter_raw_messages(io.BytesIO(path.read_bytes()), [TOPICS[2]],
                                 fallback=_no_fallback))
    assert got == _library(path, [TOPICS[2]])
