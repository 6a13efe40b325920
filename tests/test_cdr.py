"""The pure CDR decoder against rclpy's own serializer (an independent implementation)."""
import numpy as np
import pytest
from rclpy.serialization import serialize_message

from msg_tools.blocks import BlockError, from_block, to_block
from msg_tools.cdr import decode_float64_multi_array


@pytest.mark.parametrize('n, channels', [(1, ('t',)), (7, ('t', 'a', 'bb')),
                                         (500, ('t', 'z_fl', 'z_fr', 'z_rl', 'z_rr'))])
def test_decode_matches_rclpy_serializer(n, channels):
    rng = np.random.default_rng(n)
    s = np.column_stack([np.arange(n) * 0.001, rng.standard_normal((n, len(channels) - 1))])
    raw = serialize_message(to_block(s, channels))
    block = from_block(decode_float64_multi_array(raw), channels)
    assert block.samples.tobytes() == s.tobytes()


def test_truncated_bytes_rejected():
    s = np.column_stack([np.arange(10) * 0.001, np.ones(10)])
    raw = serialize_message(to_block(s, ('t', 'x')))
    with pytest.raises(BlockError, match='data'):
        decode_float64_multi_array(raw[:-16])
    with pytest.raises(BlockError, match='cdr'):
        decode_float64_multi_array(b'\x00\x01\x00')
    with pytest.raises(BlockError, match='encapsulation'):
        decode_float64_multi_array(b'\x07\x07' + raw[2:])
