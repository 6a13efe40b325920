"""msg_tools.bag_read and the replay's block reading, against independent readers: the rosbags
package (its own MCAP reader and CDR deserializer) and the written messages themselves.
"""
from __future__ import annotations

import random
from pathlib import Path

import numpy as np
import pytest
from mcap.writer import CompressionType, Writer
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from msg_tools import bag as bag_compat
from msg_tools import bag_read, bag_recover, bag_write
from msg_tools.bag_read import bag_info, read_bag
from msg_tools.bag_write import BagWriter
from msg_tools.blocks import BlockError, from_block
from msg_tools.errors import InputFileError
from suspension_fatigue.replay import bag_blocks

TOPICS = ('/road/profile', '/vehicle/body_motion', '/clock')
T0 = 1_700_000_000_000_000_000
F64 = 'std_msgs/msg/Float64MultiArray'
KILTED = get_typestore(Stores.ROS2_KILTED)
CHANNELS = ('t', 'a', 'b')


def _rosbags(bag_dir: Path, topics=None):
    """Reference: rosbags' AnyReader (its own MCAP reader), ``(topic, log time, bytes)``."""
    with AnyReader([bag_dir]) as reader:
        conns = [c for c in reader.connections if topics is None or c.topic in topics]
        return [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages(connections=conns)]


def _cdr(samples: np.ndarray, channels=CHANNELS, little_endian: bool = True) -> bytes:
    """CDR of a Float64MultiArray block by rosbags' serializer (not ours, not rclpy's)."""
    msg_type = KILTED.types[F64]
    layout_type = KILTED.types['std_msgs/msg/MultiArrayLayout']
    dim_type = KILTED.types['std_msgs/msg/MultiArrayDimension']
    n, c = samples.shape
    msg = msg_type(layout=layout_type(dim=[dim_type('sample', n, n * c),
                                           dim_type(','.join(channels), c, c)], data_offset=0),
                   data=np.ascontiguousarray(samples, dtype=np.float64).ravel())
    return bytes(KILTED.serialize_cdr(msg, F64, little_endian=little_endian))


def _stream(i: int, n: int = 50, dt: float = 1e-3) -> np.ndarray:
    k = np.arange(i * n, (i + 1) * n)
    rng = np.random.default_rng(i)
    return np.column_stack([k * dt, rng.standard_normal((n, 2))])


def _bag(tmp_path: Path, blocks, chunk_size: int = 3000) -> Path:
    with BagWriter(tmp_path / 'bag', chunk_size=chunk_size) as bag:
        for topic in TOPICS[:2]:
            bag.add_topic(topic, F64)
        for i, samples in enumerate(blocks):
            bag.write(TOPICS[0], _cdr(samples * 2), T0 + 10 * i)
            bag.write(TOPICS[1], _cdr(samples), T0 + 10 * i + 1)
    return tmp_path / 'bag'


def test_split_modules_and_the_compatibility_names():
    assert bag_compat.BagWriter is bag_write.BagWriter
    assert bag_compat.read_bag is bag_read.read_bag
    assert bag_compat.recover_bag is bag_recover.recover_bag
    assert bag_compat.REPLAY_SCHEMA is bag_read.REPLAY_SCHEMA
    assert bag_compat.RECORDER_SCHEMA is bag_write.RECORDER_SCHEMA
    for name in bag_compat.__all__:
        assert hasattr(bag_compat, name), name


def test_log_time_order_across_chunks_equals_rosbags(tmp_path):
    """Times jump back and forth between writes (chunks overlap in time): read_bag gives
    every message once in log-time order, as rosbags does; a topic selection too.
    """
    rng = random.Random(11)
    times = rng.sample(range(0, 10 ** 6, 1000), 200)          # distinct: no tie ambiguity
    written = []
    with BagWriter(tmp_path / 'bag', chunk_size=2000) as bag:
        for topic in TOPICS:
            bag.add_topic(topic, F64)
        for i, dt_ns in enumerate(times):
            data = bytes([i % 251]) * 4 + rng.randbytes(rng.choice((3, 40, 700, 9000)))
            written.append((TOPICS[i % 3], T0 + dt_ns, data))
            bag.write(TOPICS[i % 3], data, T0 + dt_ns)
    assert bag_info(tmp_path / 'bag')['chunk_count'] > 10
    expected = sorted(written, key=lambda m: m[1])
    assert [tuple(m) for m in read_bag(tmp_path / 'bag')] == expected
    assert _rosbags(tmp_path / 'bag') == expected
    for topics in ([TOPICS[1]], [TOPICS[2], TOPICS[0]], [], ['/nope']):
        want = [m for m in expected if m[0] in topics]
        assert [tuple(m) for m in read_bag(tmp_path / 'bag', topics)] == want, topics


@pytest.mark.parametrize('compression', [CompressionType.ZSTD, CompressionType.LZ4])
def test_compressed_chunks(tmp_path, compression):
    """Bags written by other tools may compress their chunks; the library reads them."""
    path = tmp_path / 'c.mcap'
    written = []
    with open(path, 'wb') as f:
        writer = Writer(f, chunk_size=4000, compression=compression)
        writer.start(profile='ros2', library='test')
        schema = writer.register_schema(F64, 'ros2msg', b'float64[] data')
        channels = [writer.register_channel(t, 'cdr', schema) for t in TOPICS]
        for i in range(60):
            data = _cdr(_stream(i))
            writer.add_message(channels[i % 3], T0 + i * 1000, data, T0 + i * 1000, i)
            written.append((TOPICS[i % 3], T0 + i * 1000, data))
        writer.finish()
    assert [tuple(m) for m in read_bag(path)] == written
    assert [tuple(m) for m in read_bag(path, [TOPICS[1]])] == written[1::3]


def test_truncated_or_foreign_file_is_one_input_file_error(tmp_path):
    bag_dir = _bag(tmp_path, [_stream(i) for i in range(20)])
    data = next(bag_dir.glob('*.mcap')).read_bytes()
    cut = tmp_path / 'cut.mcap'
    for size in (len(data) - 1, len(data) - 37, len(data) // 2, 60):
        cut.write_bytes(data[:size])
        with pytest.raises(InputFileError, match='no MCAP summary.*recover'):
            list(read_bag(cut, [TOPICS[1]]))
        with pytest.raises(InputFileError, match='no MCAP summary'):
            bag_info(cut)
    cut.write_bytes(b'not an mcap file at all')
    with pytest.raises(InputFileError, match='not an MCAP file'):
        list(read_bag(cut))
    with pytest.raises(InputFileError, match='no such bag'):
        list(read_bag(tmp_path / 'missing'))


@pytest.mark.parametrize('little_endian', [True, False])
def test_replay_blocks_equal_rosbags_decoding(tmp_path, little_endian):
    """bag_blocks (mcap library + numpy-view decoding) against rosbags' reader and CDR
    deserializer: same channels and bit-identical samples, aligned, writable, not shared.
    """
    blocks = [_stream(i) for i in range(12)]
    with BagWriter(tmp_path / 'bag', chunk_size=3000) as bag:
        bag.add_topic(TOPICS[1], F64)
        for i, samples in enumerate(blocks):
            bag.write(TOPICS[1], _cdr(samples, little_endian=little_endian), T0 + i)
    got = list(bag_blocks(tmp_path / 'bag', TOPICS[1], CHANNELS))
    with AnyReader([tmp_path / 'bag']) as reader:
        theirs = [reader.deserialize(raw, c.msgtype) for c, _t, raw in reader.messages()]
    assert len(got) == len(theirs) == 12
    for block, msg, samples in zip(got, theirs, blocks):
        assert block.channels == tuple(msg.layout.dim[1].label.split(',')) == CHANNELS
        assert block.samples.tobytes() == np.asarray(msg.data, dtype=float).tobytes() \
            == samples.tobytes()
        assert block.samples.flags.aligned and block.samples.flags.writeable
        assert block.samples.dtype.isnative
    for a, b in zip(got, got[1:]):
        assert not np.shares_memory(a.samples, b.samples)


def _bad(kind):
    blocks = [_stream(i) for i in range(6)]
    if kind == 'nan':
        blocks[3][17, 2] = np.nan
    elif kind == 'inf_t':
        blocks[3][0, 0] = np.inf
    elif kind == 'step':
        blocks[3][30:, 0] += 2e-4
    elif kind == 'backwards':
        blocks[3][1, 0] = blocks[3][0, 0]
    elif kind == 'one_sample_nan':
        blocks[3] = blocks[3][:1].copy()
        blocks[3][0, 1] = np.nan
    return blocks


@pytest.mark.parametrize('kind', ['nan', 'inf_t', 'step', 'backwards', 'one_sample_nan'])
def test_bad_data_gives_the_block_error_of_the_rosbags_message(tmp_path, kind):
    bag_dir = _bag(tmp_path, _bad(kind))
    with AnyReader([bag_dir]) as reader:
        conns = [c for c in reader.connections if c.topic == TOPICS[1]]
        theirs = [reader.deserialize(raw, c.msgtype) for c, _t, raw in
                  reader.messages(connections=conns)]
    with pytest.raises(BlockError) as expected:
        for msg in theirs:
            from_block(msg)
    got = []
    with pytest.raises(BlockError) as error:
        for block in bag_blocks(bag_dir, TOPICS[1]):
            got.append(block)
    assert str(error.value) == str(expected.value)
    assert len(got) == 3


def test_no_messages_on_the_topic(tmp_path):
    bag_dir = _bag(tmp_path, [_stream(0)])
    with pytest.raises(InputFileError, match='no messages on /fatigue/stress'):
        list(bag_blocks(bag_dir, '/fatigue/stress'))


def _library_read(path, topics):
    """Reference: the ``mcap`` library's own ``iter_messages`` (it parses every record of
    each chunk), ``(topic, log time, bytes)``.
    """
    from mcap.reader import make_reader
    with open(path, 'rb') as f:
        return [(c.topic, int(m.log_time), m.data) for _s, c, m in
                make_reader(f).iter_messages(topics=topics, log_time_order=True)]


def test_selected_topics_through_the_message_indexes_equal_the_library(tmp_path):
    """read_bag with a topic selection parses only the selected messages (the chunks'
    message indexes): the same messages, bytes and order as the library's ``iter_messages``
    and as rosbags, with many small messages of other topics in the same chunks.
    """
    rng = np.random.default_rng(5)
    with BagWriter(tmp_path / 'bag', chunk_size=4000) as bag:
        for topic in TOPICS:
            bag.add_topic(topic, F64)
        for i in range(300):
            bag.write(TOPICS[2], rng.bytes(int(rng.integers(4, 60))), T0 + 7 * i)
            if i % 25 == 0:
                bag.write(TOPICS[1], _cdr(_stream(i)), T0 + 7 * i + 3)
    mcap_path = next((tmp_path / 'bag').glob('*.mcap'))
    assert bag_info(tmp_path / 'bag')['chunk_count'] > 3
    for topics in ([TOPICS[1]], [TOPICS[2]], [TOPICS[1], TOPICS[2]]):
        got = [tuple(m) for m in read_bag(tmp_path / 'bag', topics)]
        assert got == _library_read(mcap_path, topics) == _rosbags(tmp_path / 'bag', topics)
    assert len([m for m in read_bag(tmp_path / 'bag', [TOPICS[1]])]) == 12


def test_a_bag_without_message_indexes_is_read_by_scanning_its_chunks(tmp_path):
    from mcap.writer import IndexType
    path = tmp_path / 'noindex.mcap'
    written = []
    with open(path, 'wb') as f:
        writer = Writer(f, chunk_size=3000, index_types=IndexType.CHUNK)
        writer.start(profile='ros2', library='test')
        schema = writer.register_schema(F64, 'ros2msg', b'float64[] data')
        channels = [writer.register_channel(t, 'cdr', schema) for t in TOPICS]
        for i in range(40):
            data = _cdr(_stream(i, n=5))
            writer.add_message(channels[i % 3], T0 + i, data, T0 + i, i)
            written.append((TOPICS[i % 3], T0 + i, data))
        writer.finish()
    assert [tuple(m) for m in read_bag(path, [TOPICS[0]])] == written[0::3] == \
        _library_read(path, [TOPICS[0]])


def test_a_corrupt_message_index_is_one_input_file_error(tmp_path):
    bag_dir = _bag(tmp_path, [_stream(i) for i in range(20)])
    mcap_path = next(bag_dir.glob('*.mcap'))
    from mcap.reader import make_reader
    with open(mcap_path, 'rb') as f:
        chunk = make_reader(f).get_summary().chunk_indexes[1]
    offset = min(chunk.message_index_offsets.values())
    data = bytearray(mcap_path.read_bytes())
    # the first entry's message offset (after opcode, length, channel id, array length and
    # the entry's log time) now points beyond the chunk
    entry = offset + 1 + 8 + 2 + 4 + 8
    data[entry:entry + 8] = (10 ** 9).to_bytes(8, 'little')
    mcap_path.write_bytes(bytes(data))
    with pytest.raises(InputFileError, match='not a readable MCAP bag'):
        list(read_bag(bag_dir, [TOPICS[0], TOPICS[1]]))
