"""msg_tools.bag_write / bag_read / bag_recover: rosbag2-layout MCAP bags read back by mcap
and by the independent rosbags package; crash safety (SIGKILL of a writer process) and stream
recovery.
"""
from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Reader as Rosbag2Reader
from rosbags.typesys import Stores, get_typestore

from msg_tools.bag_read import bag_info, read_bag
from msg_tools.bag_recover import recover_bag
from msg_tools.bag_write import BagWriter, message_definition, parse_topic_entry, qos_profile, \
    type_hash
from msg_tools.blocks import from_block, to_block
from msg_tools.errors import InputFileError, ParameterError

F64 = 'std_msgs/msg/Float64MultiArray'
TYPES = [F64, 'diagnostic_msgs/msg/DiagnosticArray', 'rosgraph_msgs/msg/Clock',
         'geometry_msgs/msg/WrenchStamped', 'nav_msgs/msg/Odometry']
KILTED = get_typestore(Stores.ROS2_KILTED)


def _block_bytes(i: int, n: int = 50, dt: float = 1e-3) -> bytes:
    from rclpy.serialization import serialize_message
    k = np.arange(i * n, (i + 1) * n)
    samples = np.column_stack([k * dt, np.sin(k * dt), np.cos(k * dt)])
    return bytes(serialize_message(to_block(samples, ['t', 'z', 'zd'])))


class FakeClock:
    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


def _write_sample_bag(path: Path, blocks: int = 20):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock

    written = []
    with BagWriter(path) as bag:
        bag.add_topic('/road/profile', F64, [qos_profile()])
        bag.add_topic('/clock', 'rosgraph_msgs/msg/Clock',
                      [qos_profile(reliability='best_effort', depth=1)])
        bag.add_topic('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray',
                      [qos_profile(depth=50)])
        for i in range(blocks):
            t_ns = 1_700_000_000_000_000_000 + i * 50_000_000
            raw = _block_bytes(i)
            bag.write('/road/profile', raw, t_ns, t_ns - 1000)
            written.append(('/road/profile', t_ns, raw))
            clock = Clock()
            clock.clock.sec, clock.clock.nanosec = 0, (i + 1) * 50_000_000
            raw = bytes(serialize_message(clock))
            bag.write('/clock', raw, t_ns + 1)
            written.append(('/clock', t_ns + 1, raw))
        diag = DiagnosticArray(status=[DiagnosticStatus(
            name='road_profile', level=DiagnosticStatus.WARN, message='gap',
            values=[KeyValue(key='gaps', value='1')])])
        raw = bytes(serialize_message(diag))
        bag.write('/diagnostics', raw, t_ns + 2)
        written.append(('/diagnostics', t_ns + 2, raw))
    return written


# -- definitions and hashes (against rosbags' own Kilted type store) ----------------------

@pytest.mark.parametrize('type_name', TYPES)
def test_type_hash_matches_independent_typestore(type_name):
    assert type_hash(type_name) == KILTED.hash_rihs01(type_name)


@pytest.mark.parametrize('type_name', TYPES)
def test_definition_text_hashes_to_the_type_hash(type_name):
    # rosbags parses our full definition text and computes RIHS01 from it: equal only if every
    # dependency is present and correctly named.
    from rosbags.typesys import get_types_from_msg
    store = get_typestore(Stores.EMPTY)
    text = message_definition(type_name)
    store.register(get_types_from_msg(text, type_name))
    assert store.hash_rihs01(type_name) == type_hash(type_name)


def test_definition_layout_like_rosbag2():
    text = message_definition(F64)
    sep = '\n' + '=' * 80 + '\nMSG: '
    parts = text.split(sep)
    assert [p.split('\n', 1)[0] for p in parts[1:]] == ['std_msgs/MultiArrayDimension',
                                                        'std_msgs/MultiArrayLayout']
    assert 'float64[]' in parts[0]


def test_bad_type_and_missing_interface():
    with pytest.raises(ParameterError, match="pkg/msg/Type"):
        message_definition('Float64MultiArray')
    with pytest.raises(InputFileError, match='not found'):
        message_definition('std_msgs/msg/NoSuchType')


def test_parse_topic_entry():
    assert parse_topic_entry('road/profile') == ('road/profile', F64)
    assert parse_topic_entry('/chatter:std_msgs/String') == ('/chatter', 'std_msgs/msg/String')
    assert parse_topic_entry('/unknown') == ('/unknown', None)
    with pytest.raises(ParameterError, match='recorder.topics'):
        parse_topic_entry(':std_msgs/msg/String')


# -- round trip -------------------------------------------------------------------------

def test_round_trip_mcap_and_rosbags_identical(tmp_path):
    written = _write_sample_bag(tmp_path / 'bag')
    ours = [tuple(m) for m in read_bag(tmp_path / 'bag')]
    assert ours == written
    # mcap directly: profile, schemas, channels, integer-ns times.
    mcap_file = tmp_path / 'bag' / 'bag_0.mcap'
    with open(mcap_file, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        assert {s.encoding for s in summary.schemas.values()} == {'ros2msg'}
        for ch in summary.channels.values():
            assert ch.message_encoding == 'cdr'
            assert set(ch.metadata) >= {'offered_qos_profiles', 'topic_type_hash'}
        decoded = [(c.topic, m.log_time, d) for _, c, m, d in reader.iter_decoded_messages()]
    for (topic, t, raw), (topic2, t2, msg) in zip(written, decoded):
        assert (topic, t) == (topic2, t2)
    road = [d for topic, _, d in decoded if topic == '/road/profile']
    block = from_block(road[3])
    np.testing.assert_array_equal(block.t, np.arange(150, 200) * 1e-3)
    # rosbags: rosbag2 directory reader (metadata.yaml v9), raw bytes and times identical.
    with Rosbag2Reader(tmp_path / 'bag') as reader:
        assert reader.message_count == len(written)
        theirs = [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()]
    assert sorted(theirs) == sorted(written)
    # rosbags AnyReader checks the type hashes against our definitions and deserialises.
    with AnyReader([tmp_path / 'bag']) as reader:
        got = [(c.topic, t, reader.deserialize(raw, c.msgtype)) for c, t, raw in
               reader.messages()]
    road_theirs = [m for topic, _, m in got if topic == '/road/profile']
    assert road_theirs[3].layout.dim[1].label == 't,z,zd'
    np.testing.assert_array_equal(np.asarray(road_theirs[3].data), np.asarray(road[3].data))
    diag = [m for topic, _, m in got if topic == '/diagnostics'][0]
    assert diag.status[0].values[0].value == '1'


def test_metadata_yaml_v9(tmp_path):
    written = _write_sample_bag(tmp_path / 'bag', blocks=5)
    doc = yaml.safe_load((tmp_path / 'bag' / 'metadata.yaml').read_text())
    info = doc['rosbag2_bagfile_information']
    assert info['version'] == 9
    assert info['storage_identifier'] == 'mcap'
    assert info['relative_file_paths'] == ['bag_0.mcap']
    assert info['message_count'] == len(written)
    times = [t for _, t, _ in written]
    assert info['starting_time']['nanoseconds_since_epoch'] == min(times)
    assert info['duration']['nanoseconds'] == max(times) - min(times)
    topics = {t['topic_metadata']['name']: t for t in info['topics_with_message_count']}
    assert topics['/road/profile']['message_count'] == 5
    meta = topics['/road/profile']['topic_metadata']
    assert meta['serialization_format'] == 'cdr'
    assert meta['type_description_hash'] == KILTED.hash_rihs01(F64)
    assert meta['offered_qos_profiles'][0]['reliability'] == 'reliable'


def test_bag_info(tmp_path):
    written = _write_sample_bag(tmp_path / 'bag', blocks=4)
    info = bag_info(tmp_path / 'bag')
    assert info['message_count'] == len(written)
    assert {t['name']: t['message_count'] for t in info['topics']} == {
        '/clock': 4, '/diagnostics': 1, '/road/profile': 4}
    assert info['duration_s'] == pytest.approx((written[-1][1] - written[0][1]) * 1e-9)


def test_writer_errors(tmp_path):
    (tmp_path / 'full').mkdir()
    (tmp_path / 'full' / 'x').write_text('x')
    with pytest.raises(InputFileError, match='not an empty directory'):
        BagWriter(tmp_path / 'full')
    with pytest.raises(ParameterError, match='flush_period'):
        BagWriter(tmp_path / 'a', flush_period=0.0)
    with pytest.raises(ParameterError, match='flush_period'):
        BagWriter(tmp_path / 'b', flush_period=2.0)
    with BagWriter(tmp_path / 'c') as bag:
        with pytest.raises(ParameterError, match='add_topic'):
            bag.write('/nope', b'', 0)
        bag.add_topic('/x', F64)
        with pytest.raises(ParameterError, match='topic /x'):
            bag.add_topic('/x', 'std_msgs/msg/String')


def test_write_many_equals_write_one_by_one(tmp_path):
    """BagWriter.write_many: the same file contents (read back by rosbags) and topic
    statistics as one write per message; a length mismatch is one ParameterError.
    """
    datas = [bytes([i]) * (i + 4) for i in range(7)]
    times = [5, 9, 9, 12, 30, 31, 40]
    with BagWriter(tmp_path / 'one') as bag:
        bag.add_topic('/x', F64)
        for d, t in zip(datas, times):
            bag.write('/x', d, t, 99)
    with BagWriter(tmp_path / 'many') as bag:
        bag.add_topic('/x', F64)
        bag.write_many('/x', datas[:3], times[:3], 99)
        bag.write_many('/x', [], [], 99)
        bag.write_many('/x', datas[3:], times[3:], 99)
        with pytest.raises(ParameterError, match='log_times_ns'):
            bag.write_many('/x', datas[:2], times[:1])

    def contents(path):
        with AnyReader([path]) as reader:
            return [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()]
    assert contents(tmp_path / 'many') == contents(tmp_path / 'one')
    assert bag_info(tmp_path / 'many')['topics'] == bag_info(tmp_path / 'one')['topics']


# -- crash safety and recovery ------------------------------------------------------------

def _truncated_copy(src_bag: Path, dst: Path, size: int) -> Path:
    dst.mkdir()
    data = (src_bag / f'{src_bag.name}_0.mcap').read_bytes()
    (dst / f'{src_bag.name}_0.mcap').write_bytes(data[:size])
    return dst


def test_periodic_flush_bounds_the_loss(tmp_path):
    clock = FakeClock()
    bag = BagWriter(tmp_path / 'bag', flush_period=0.5, clock=clock)
    bag.add_topic('/road/profile', F64)
    raws = []
    for i in range(40):                 # 40 blocks, 0.1 s apart on the fake clock
        clock.now = 0.1 * i
        raws.append(_block_bytes(i))
        bag.write('/road/profile', raws[-1], 1000 + i)
    assert bag.flush_count == 7          # flushed at 0.5, 1.0, ... 3.5 s
    # Without closing: what is on disk now is what a SIGKILL would leave.
    crashed = tmp_path / 'crashed'
    shutil.copytree(tmp_path / 'bag', crashed)
    with pytest.raises(InputFileError, match='recover'):
        list(read_bag(crashed))
    report = recover_bag(crashed, in_place=True)
    assert not report.complete
    got = [m.data for m in read_bag(crashed)]
    assert got == raws[:36]              # everything up to the flush at 3.5 s
    bag.close()


def test_recover_every_truncation_point_gives_a_prefix(tmp_path):
    clock = FakeClock()
    raws = []
    with BagWriter(tmp_path / 'bag', flush_period=0.5, clock=clock) as bag:
        bag.add_topic('/road/profile', F64)
        for i in range(30):
            clock.now = 0.25 * i
            raws.append(_block_bytes(i))
            bag.write('/road/profile', raws[-1], 1000 + i)
    size = (tmp_path / 'bag' / 'bag_0.mcap').stat().st_size
    last = -1
    for k, cut in enumerate(np.linspace(30, size - 1, 25).astype(int)):
        bag_k = _truncated_copy(tmp_path / 'bag', tmp_path / f'cut{k}', int(cut))
        report = recover_bag(bag_k, in_place=True)
        got = [m.data for m in read_bag(bag_k)]
        assert got == raws[:len(got)]                    # a prefix, nothing altered
        assert len(got) >= last                          # more file, never fewer messages
        last = len(got)
        with Rosbag2Reader(bag_k) as reader:             # the independent reader agrees
            assert [bytes(r) for _, _, r in reader.messages()] == got
        assert report.message_count == len(got)
    assert last >= 28


def test_recover_complete_bag_and_out_dir(tmp_path):
    written = _write_sample_bag(tmp_path / 'bag', blocks=3)
    before = (tmp_path / 'bag' / 'bag_0.mcap').read_bytes()
    report = recover_bag(tmp_path / 'bag', out=tmp_path / 'fixed')
    assert report.complete and report.dropped_bytes == 0
    assert report.message_count == len(written)
    assert (tmp_path / 'bag' / 'bag_0.mcap').read_bytes() == before
    assert [tuple(m) for m in read_bag(tmp_path / 'fixed')] == written
    with pytest.raises(ParameterError, match='is not empty'):    # never over a result
        recover_bag(tmp_path / 'bag', out=tmp_path / 'fixed')


def test_recover_not_mcap(tmp_path):
    (tmp_path / 'b').mkdir()
    (tmp_path / 'b' / 'b_0.mcap').write_bytes(b'not an mcap file at all')
    with pytest.raises(InputFileError, match='not an MCAP'):
        recover_bag(tmp_path / 'b')


WRITER_SCRIPT = '''
import sys, time
import numpy as np
from rclpy.serialization import serialize_message
from msg_tools.bag_write import BagWriter
from msg_tools.blocks import to_block
bag = BagWriter(sys.argv[1], flush_period=float(sys.argv[2]))
bag.add_topic('/road/profile', 'std_msgs/msg/Float64MultiArray')
print('started', flush=True)
i = 0
while True:
    k = np.arange(i * 20, (i + 1) * 20)
    msg = to_block(np.column_stack([k * 1e-3, np.full(20, float(i))]), ['t', 'z'])
    bag.write('/road/profile', serialize_message(msg), time.time_ns())
    i += 1
    time.sleep(0.002)   # synthetic load: about 400 blocks/s
'''


@pytest.mark.timeout(60)
@pytest.mark.subprocess
def test_sigkill_writer_then_recover(tmp_path):
    script = tmp_path / 'writer.py'
    script.write_text(WRITER_SCRIPT)
    bag_dir = tmp_path / 'bag'
    proc = subprocess.Popen([sys.executable, str(script), str(bag_dir), '0.5'],
                            stdout=subprocess.PIPE, text=True,
                            cwd=str(Path(__file__).resolve().parents[1]))
    try:
        assert proc.stdout.readline().strip() == 'started'
        with pytest.raises(subprocess.TimeoutExpired):
            proc.wait(timeout=2.0)              # let it write for 2 s
        t_kill = time.time_ns()
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stdout.close()
    assert proc.returncode == -signal.SIGKILL
    from suspension_fatigue.cli import main
    assert main(['recover', str(bag_dir), '--in-place']) == 0
    msgs = list(read_bag(bag_dir, decode=True))
    idx = [int(m.data.data[1]) for m in msgs]
    assert idx == list(range(len(idx)))         # contiguous from the first block
    loss_s = (t_kill - msgs[-1].log_time_ns) * 1e-9
    assert loss_s < 1.0, f'lost {loss_s:.3f} s before the kill'
    with AnyReader([bag_dir]) as reader:
        theirs = [(t, int(reader.deserialize(raw, c.msgtype).data[1]))
                  for c, t, raw in reader.messages()]
    assert theirs == [(m.log_time_ns, i) for m, i in zip(msgs, idx)]
