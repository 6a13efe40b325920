"""The modal block step (``FOHSimulator.step_block``: columns, out, offset, short blocks, state
round trip) against ``scipy.signal.lsim`` (FOH) and the general recurrence, block-split
invariance (to rounding), and the mount-force stage's block checks.
"""
from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.signal

from msg_tools.blocks import Block
from msg_tools.errors import BlockError, ParameterError
from suspension_sim.lti import FOHSimulator, StateSpace
from suspension_sim.vehicle import build_vehicle_model

DT = 1e-3


def _rel(a, b):
    return np.abs(a - b).max() / np.abs(b).max()


def _road(n, seed=0):
    rng = np.random.default_rng(seed)
    z = np.cumsum(rng.normal(size=(n, 4)), axis=0) * 2e-4
    return np.hstack([z, np.gradient(z, DT, axis=0)])


@pytest.fixture(scope='module')
def car():
    return build_vehicle_model({})


@pytest.fixture(scope='module')
def small():
    """Two-mass oscillator (4 states, 2 inputs, 3 outputs, D nonzero)."""
    A = np.array([[0, 1, 0, 0], [-400, -4, 200, 2], [0, 0, 0, 1], [100, 1, -300, -3.0]])
    B = np.array([[0, 0], [1, 0], [0, 0], [0, 2.0]])
    C = np.array([[1, 0, 0, 0], [0, 0, 1, 1], [-400, -4, 200, 2.0]])
    D = np.array([[0, 0], [0, 0], [1, 0.0]])
    return StateSpace(A, B, C, D)


def test_modal_step_equals_lsim(small):
    """An independent reference: lsim's FOH (linear interpolation) response, x0 nonzero."""
    n = 2000
    rng = np.random.default_rng(5)
    U = np.cumsum(rng.normal(size=(n, 2)), axis=0)
    T = np.arange(n) * DT
    x0 = np.array([1e-3, 0.0, -2e-3, 0.1])
    _, y_ref, x_ref = scipy.signal.lsim((small.A, small.B, small.C, small.D), U, T, X0=x0)
    sim = FOHSimulator(small, DT, x0=x0)
    assert sim.uses_modal_form
    Y, X = sim.step_block(U, return_states=True)
    assert _rel(Y, y_ref) < 1e-10
    assert _rel(X, x_ref) < 1e-10


@pytest.mark.parametrize('states', [False, True])
def test_any_split_gives_the_same_outputs(car, states):
    """Any split of the stream into blocks: the outputs (and states) of one call, to
    rounding (1e-12 relative).
    """
    U = _road(2500, seed=9)
    whole = FOHSimulator(car, DT).step_block(U, return_states=states)
    rng = np.random.default_rng(1)
    for _ in range(3):
        cuts = np.unique(np.r_[0, rng.integers(0, 2500, 12), 1, 2, 2500])
        sim = FOHSimulator(car, DT)
        parts = [sim.step_block(U[a:b], return_states=states) for a, b in zip(cuts[:-1], cuts[1:])]
        if states:
            assert _rel(np.vstack([p[0] for p in parts]), whole[0]) < 1e-12
            assert _rel(np.vstack([p[1] for p in parts]), whole[1]) < 1e-12
        else:
            assert _rel(np.vstack(parts), whole) < 1e-12


def test_state_round_trip_keeps_the_bits(car):
    """get_state / JSON / set_state mid-stream continues with the bits of the uninterrupted
    stream fed the same blocks (floats survive JSON exactly), and to rounding the output of
    one call on the whole input.
    """
    U = _road(1500, seed=4)
    whole = FOHSimulator(car, DT).step_block(U)
    same = FOHSimulator(car, DT)
    uninterrupted = np.vstack([same.step_block(U[:600]), same.step_block(U[600:])])
    a = FOHSimulator(car, DT)
    first = a.step_block(U[:600])
    state = json.loads(json.dumps(a.get_state()))
    b = FOHSimulator(car, DT)
    b.set_state(state)
    resumed = np.vstack([first, b.step_block(U[600:])])
    assert np.array_equal(resumed, uninterrupted)
    assert _rel(resumed, whole) < 1e-12


@pytest.mark.parametrize('fast', [True, False])
def test_short_blocks_and_first_block(small, fast):
    """Blocks k = 0 and k = 1 blocks, and the first block (no state yet) with x0, on the modal and
    the general path; the same as lsim.
    """
    U = np.random.default_rng(2).normal(size=(40, 2))
    x0 = np.array([1e-3, 0.0, 0.0, 0.0])

    def run():
        sim = FOHSimulator(small, DT, x0=x0, fast=fast)
        assert sim.uses_modal_form == fast
        assert sim.step_block(U[:0]).shape == (0, 3)
        y0, x_0 = sim.step_block(U[:1], return_states=True)
        np.testing.assert_allclose(x_0[0], x0, rtol=0, atol=1e-15)
        np.testing.assert_allclose(y0[0], small.C @ x0 + small.D @ U[0], rtol=1e-12, atol=1e-15)
        parts = [y0] + [sim.step_block(U[i:i + 1]) for i in range(1, 40)]
        assert sim.step_block(U[:0], return_states=True)[1].shape == (0, 4)
        return np.vstack(parts)

    _, y_ref, _ = scipy.signal.lsim((small.A, small.B, small.C, small.D), U,
                                    np.arange(40) * DT, X0=x0)
    assert _rel(run(), y_ref) < 1e-10


@pytest.mark.parametrize('fast', [True, False])
def test_columns_out_offset(small, fast):
    """Inputs read from columns of a wider array, outputs written into a strided view with
    a constant row added: the same as the plain call, on both paths.
    """
    rng = np.random.default_rng(8)
    S = rng.normal(size=(300, 6))
    offset = np.array([1.0, -2.0, 3.0])

    def run():
        plain = FOHSimulator(small, DT, fast=fast).step_block(
            np.ascontiguousarray(S[:, [4, 1]]))
        sim = FOHSimulator(small, DT, fast=fast)
        block = np.zeros((300, 4))
        got = sim.step_block(S, columns=(4, 1), out=block[:, 1:], offset=offset)
        assert np.shares_memory(got, block) and np.all(block[:, 0] == 0)
        np.testing.assert_allclose(block[:, 1:], plain + offset, rtol=1e-13, atol=1e-12)
        return block

    run()


def test_bad_arguments(small):
    sim = FOHSimulator(small, DT)
    with pytest.raises(ParameterError, match='columns'):
        sim.step_block(np.zeros((5, 3)), columns=(0, 3))
    with pytest.raises(ParameterError, match='out'):
        sim.step_block(np.zeros((5, 2)), out=np.zeros((5, 2)))
    with pytest.raises(ParameterError, match='offset'):
        sim.step_block(np.zeros((5, 2)), offset=np.zeros(2))
    with pytest.raises(ParameterError, match='return_states'):
        sim.step_block(np.zeros((5, 2)), return_states=True, offset=np.zeros(3))


@pytest.fixture(scope='module')
def mount_stage_and_blocks():
    from suspension_fatigue.config import load_pipeline_params
    from suspension_sim.mounts_stage import MountForceStage
    p = load_pipeline_params(None, [], duration=60.0)
    stage = MountForceStage(p['mount_force'], p.dt, p['vehicle_sim'])
    rng = np.random.default_rng(6)
    S = rng.normal(size=(1200, 10))
    S[:, 0] = np.arange(1200) * p.dt
    return stage, S, p


@pytest.mark.parametrize('row,col,value,match', [
    (7, 8, np.nan, "channel 'pitch_acc' at sample 7"),
    (0, 0, np.inf, "channel 't' at sample 0"),
    (3, 0, 0.5, 'between samples 2 and 3'),
])
def test_mount_stage_errors_name_channel_and_sample(mount_stage_and_blocks, row, col, value,
                                                    match):
    stage, S, _ = mount_stage_and_blocks
    bad = S[:20].copy()
    bad[row, col] = value
    before = stage.get_state()
    with pytest.raises(BlockError, match=match):
        stage.process(Block(stage.input_channels, bad))
    assert stage.get_state() == before
    one = S[:1].copy()
    one[0, 0] = np.nan
    with pytest.raises(BlockError, match="channel 't' at sample 0"):
        stage.process(Block(stage.input_channels, one))


def test_mount_stage_ignores_unused_channels(mount_stage_and_blocks):
    """Non-finite values in channels that do not drive the model are accepted as recorded
    (heave and the rates; pitch and roll drive it through the tilt of gravity).
    """
    from suspension_sim.mounts_stage import MountForceStage
    _, S, p = mount_stage_and_blocks
    st = MountForceStage(p['mount_force'], p.dt, p['vehicle_sim'])
    ref = st.process(Block(st.input_channels, S[:50])).samples
    bad = S[:50].copy()
    bad[:, [1, 4, 5, 6]] = np.nan
    st.reset()
    assert np.array_equal(st.process(Block(st.input_channels, bad)).samples, ref)
