"""Signal-block convention: bit-exact round trips, strict validation, continuity tracking."""
from __future__ import annotations

import array

import numpy as np
import pytest
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from msg_tools.blocks import Block, BlockError, StreamContinuity, from_block, to_block

CH = ('t', 'a', 'b', 'c')
DT = 0.001


def _samples(n=100, k0=0, seed=0):
    rng = np.random.default_rng(seed)
    t = (k0 + np.arange(n)) * DT
    return np.column_stack([t, rng.standard_normal((n, len(CH) - 1)) * 1e3])


def _msg(labels=('sample', 't,a,b,c'), sizes=None, data=None, n=4):
    s = _samples(n)
    msg = Float64MultiArray()
    sizes = sizes or (n, len(CH))
    msg.layout.dim = [MultiArrayDimension(label=labels[0], size=sizes[0], stride=0),
                      MultiArrayDimension(label=labels[1], size=sizes[1], stride=0)]
    msg.data = array.array('d', (s if data is None else data).ravel().tobytes()) \
        if not isinstance(data, list) else data
    return msg


def test_round_trip_bit_exact():
    s = _samples(1000)
    s[5, 2] = np.nextafter(1.0, 2.0)      # values whose last bit matters
    s[6, 3] = -0.0
    s[7, 1] = 5e-324                      # subnormal
    msg = to_block(s, CH, dt=DT)
    assert msg.layout.dim[0].label == 'sample' and msg.layout.dim[0].size == 1000
    assert msg.layout.dim[1].label == 't,a,b,c' and msg.layout.dim[1].size == 4
    assert msg.layout.dim[0].stride == 4000 and msg.layout.dim[1].stride == 4
    back = from_block(msg, CH, dt=DT)
    assert back.channels == CH
    assert back.samples.tobytes() == s.tobytes()


def test_round_trip_through_cdr_serialization():
    from rclpy.serialization import deserialize_message, serialize_message
    s = _samples(257)
    raw = serialize_message(to_block(s, CH))
    back = from_block(deserialize_message(raw, Float64MultiArray), CH)
    assert back.samples.tobytes() == s.tobytes()


def test_from_block_accepts_decoded_mcap_like_objects():
    class Dim:
        def __init__(self, label, size):
            self.label, self.size, self.stride = label, size, 0

    class Layout:
        def __init__(self, dims):
            self.dim, self.data_offset = dims, 0

    class Msg:
        pass
    s = _samples(10)
    m = Msg()
    m.layout = Layout([Dim('sample', 10), Dim('t,a,b,c', 4)])
    m.data = s.ravel().tolist()
    assert from_block(m, CH).samples.tobytes() == s.tobytes()


def test_block_accepts_block_object():
    b = Block(CH, _samples(3))
    assert from_block(to_block(b, None)).samples.tobytes() == b.samples.tobytes()
    assert np.array_equal(b.column('b'), b.samples[:, 2])


@pytest.mark.parametrize('msg, match', [
    (_msg(labels=('rows', 't,a,b,c')), r"dim\[0\]\.label: expected 'sample'"),
    (_msg(labels=('sample', 'x,a,b,c')), r"dim\[1\]\.label: expected channel names starting"),
    (_msg(labels=('sample', 't,a,b')), r"dim\[1\]\.size: expected 3"),
    (_msg(sizes=(5, 4)), r'data: expected 5 x 4 = 20 values'),
    (_msg(sizes=(0, 4), data=np.zeros((0, 4))), r'dim\[0\]\.size: expected at least one'),
])
def test_malformed_layouts_rejected(msg, match):
    with pytest.raises(BlockError, match=match):
        from_block(msg)


def test_wrong_channels_rejected():
    msg = to_block(_samples(4), CH)
    with pytest.raises(BlockError, match=r'dim\[1\]\.label: expected t,x,y,z, got t,a,b,c'):
        from_block(msg, ('t', 'x', 'y', 'z'))


def test_one_dimension_rejected():
    msg = _msg()
    msg.layout.dim = msg.layout.dim[:1]
    with pytest.raises(BlockError, match=r'layout\.dim: expected 2 dimensions'):
        from_block(msg)


@pytest.mark.parametrize('bad', [np.nan, np.inf, -np.inf])
def test_non_finite_rejected_with_channel_and_sample(bad):
    s = _samples(6)
    s[4, 2] = bad
    with pytest.raises(BlockError, match=r"data: expected finite values.*channel 'b' at sample 4"):
        to_block(s, CH)
    with pytest.raises(BlockError, match=r"channel 'b' at sample 4"):
        from_block(_msg(data=s, n=6))


def test_non_increasing_time_rejected():
    s = _samples(6)
    s[3, 0] = s[2, 0]
    with pytest.raises(BlockError, match=r'data\[t\]: expected strictly increasing time'):
        from_block(_msg(data=s, n=6))


def test_time_step_mismatch_rejected():
    s = _samples(6)
    with pytest.raises(BlockError, match=r"expected the stream's time step 0.002 s"):
        from_block(to_block(s, CH), CH, dt=0.002)
    s2 = s.copy()
    s2[4:, 0] += 0.0004
    with pytest.raises(BlockError, match=r'expected a uniform time step'):
        from_block(_msg(data=s2, n=6))


def test_long_time_base_is_uniform_within_tolerance():
    # t = k * dt for k ~ 1e8 (27 h at 1 kHz): float spacing noise stays far below tolerance.
    k = 100_000_000 + np.arange(1000)
    s = np.column_stack([k * DT, np.zeros(1000)])
    assert from_block(to_block(s, ('t', 'x')), dt=DT).n == 1000


@pytest.mark.parametrize('channels, match', [
    (('t', 'a,b', 'c', 'd'), 'without commas'),
    (('t', 'a', 'a', 'd'), 'unique names'),
    (('time', 'a', 'b', 'c'), "channel 0 named 't'"),
    (('t', 'a', 'b'), '3 columns'),
])
def test_bad_channel_lists_rejected(channels, match):
    with pytest.raises(BlockError, match=match):
        to_block(_samples(3), channels)


def test_continuity_tracker_detects_gap_and_overlap():
    tr = StreamContinuity(DT)
    assert tr.check(Block(CH, _samples(10, 0))) is None
    assert tr.check(Block(CH, _samples(10, 10))) is None
    gap = tr.check(Block(CH, _samples(10, 25)))
    assert gap.kind == 'gap' and gap.missing == 5
    assert '5 sample(s) missing' in str(gap)
    ov = tr.check(Block(CH, _samples(10, 30)))
    assert ov.kind == 'overlap' and ov.missing == -5
    assert (tr.gaps, tr.missing_samples, tr.overlaps, tr.blocks, tr.samples) == (1, 5, 1, 4, 40)
    state = tr.get_state()
    tr2 = StreamContinuity(DT)
    tr2.set_state(state)
    assert tr2.check(Block(CH, _samples(5, 40))) is None


def test_continuity_rejects_bad_dt():
    with pytest.raises(BlockError, match='dt: expected a positive finite'):
        StreamContinuity(0.0)
