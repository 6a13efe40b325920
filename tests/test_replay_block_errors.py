"""A bag whose garbage decodes until a block check stops it: one line naming the bag, the topic
and the message, with plain numbers (never ``np.float64(...)``). Issue 13 leftover.
"""
import numpy as np
import pytest

from msg_tools.bag import BagWriter
from msg_tools.blocks import from_block, to_block
from msg_tools.errors import BlockError, InputFileError
from suspension_fatigue.cli import main
from suspension_fatigue.config import default_params_path, load_pipeline_params
from suspension_fatigue.pipeline import TOPIC_OF
from suspension_fatigue.replay import replay_bag
from suspension_sim.vehicle import VehicleStage

TOPIC = TOPIC_OF['body_motion']
CHANNELS = VehicleStage.output_channels          # t, heave, ..., roll_acc
F64 = 'std_msgs/msg/Float64MultiArray'


def _blocks(n_blocks=5, n=50, dt=1e-3):
    """Body-motion blocks (small sinusoids) on the default time step 1 ms."""
    k = np.arange(n_blocks * n)
    s = np.column_stack([k * dt] + [1e-3 * np.sin(k * 0.01 * (j + 1))
                                    for j in range(len(CHANNELS) - 1)])
    return [s[i * n:(i + 1) * n].copy() for i in range(n_blocks)]


def _message(samples):
    """A Float64MultiArray block of ``samples`` (CHANNELS), written as is (unchecked)."""
    good = samples.copy()
    good[:, 0] = np.arange(len(samples)) * 1e-3
    msg = to_block(good, CHANNELS)
    msg.data = samples.ravel().tolist()
    return msg


def _bag(tmp_path, blocks):
    from rclpy.serialization import serialize_message

    with BagWriter(tmp_path / 'bag') as bag:
        bag.add_topic(TOPIC, F64, definition='float64[] data')
        for i, samples in enumerate(blocks):
            bag.write(TOPIC, serialize_message(_message(samples)),
                      1_700_000_000_000_000_000 + i * 50_000_000)
    return tmp_path / 'bag'


@pytest.mark.parametrize('kind, expected', [
    ('backwards', 'expected strictly increasing time, got t[9]=0.109 then t[10]=0.1'),
    ('step', 'step 0.0013 s between samples 19 and 20'),
    ('garbage', 'expected strictly increasing time, got t[4]=5.63239834e+217 then t[5]=0.105'),
])
def test_block_error_plain_numbers(kind, expected):
    s = _blocks()[2]
    if kind == 'backwards':
        s[10, 0] = s[9, 0] - 0.009
    elif kind == 'step':
        s[20:, 0] += 3e-4
    else:
        s[4, 0] = 5.63239834e+217
    with pytest.raises(BlockError) as err:
        from_block(_message(s))
    assert expected in str(err.value)
    assert 'np.' not in str(err.value) and 'float64' not in str(err.value)


def test_replay_names_the_bag_topic_and_message(tmp_path, capsys):
    blocks = _blocks()
    blocks[2][4, 0] = 5.63239834e+217          # what garbage inside a chunk decodes to
    bag = _bag(tmp_path, blocks)
    with pytest.raises(InputFileError) as err:
        replay_bag(bag, load_pipeline_params())
    msg = str(err.value)
    assert msg.startswith(f'{bag}: {TOPIC} message 3: block field data[t]: expected strictly '
                          'increasing time, got t[4]=5.63239834e+217 then t[5]=0.105'), msg
    assert 'np.' not in msg
    # the command: one line, exit 2
    assert main(['replay', str(bag), '--params', str(default_params_path()),
                 '--no-progress']) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and f'{bag}: {TOPIC} message 3: block field' in err, err


def test_replay_stage_check_names_the_bag(tmp_path):
    """A block that passes the reading check but not a stage's (here: samples repeated)."""
    blocks = _blocks()
    blocks[2] = blocks[1].copy()
    bag = _bag(tmp_path, blocks)
    with pytest.raises(InputFileError) as err:
        replay_bag(bag, load_pipeline_params())
    msg = str(err.value)
    assert msg.startswith(f'{bag}: replaying {TOPIC}: block field'), msg
    assert 'np.' not in msg
