"""Mount-deflection monitor of the mount stage: against the component model's states and the
static closed form; any block split; the validity flag and its WARN advice.
"""
import json

import numpy as np
import pytest

from msg_tools.blocks import Block
from msg_tools.errors import StateError
from suspension_sim.component import MOUNT_FORCE_SCHEMA, point_matrix
from suspension_sim.lti import FOHSimulator
from suspension_sim.mounts_stage import BODY_MOTION_CHANNELS, MountForceStage

DT = 0.001


def body_motion(n, seed=0):
    rng = np.random.default_rng(seed)
    v = np.zeros((n, len(BODY_MOTION_CHANNELS) - 1))
    ch = BODY_MOTION_CHANNELS[1:]
    # smooth random accelerations (a moving average of white noise)
    for name, scale in (('heave_acc', 3.0), ('pitch_acc', 2.0), ('roll_acc', 4.0)):
        w = rng.standard_normal(n + 20)
        v[:, ch.index(name)] = scale * np.convolve(w, np.ones(20) / 20, 'valid')[:n]
    return v


def blocks(v, cuts):
    edges = [0] + sorted(cuts) + [len(v)]
    for a, b in zip(edges[:-1], edges[1:]):
        yield Block.from_columns(np.arange(a, b) * DT, v[a:b], BODY_MOTION_CHANNELS)


def test_static_deflection_closed_form():
    p = MOUNT_FORCE_SCHEMA.validate({'location': 'cg'})
    stage = MountForceStage(p, DT)
    stage.process(next(blocks(np.zeros((200, 9)), [])))
    cp = stage.component
    expected = cp.mass * cp.gravity / (4 * cp.mount_stiffness[0][2])   # m g / (4 k_z)
    ax = stage.deflection_check()['per_axis']
    assert ax['z']['peak_m'] == pytest.approx(expected, rel=1e-9)
    assert ax['z']['three_sigma_m'] == pytest.approx(expected, rel=1e-6)
    assert ax['x']['peak_m'] < 1e-12 and ax['y']['peak_m'] < 1e-12


def test_deflection_equals_model_states_and_any_split():
    p = MOUNT_FORCE_SCHEMA.validate({'location': 'corner', 'mount_max_deflection': 1e-4})
    v = body_motion(3000)
    ref_stage = MountForceStage(p, DT)
    cp = ref_stage.component
    # independent route: the force model's own states, G(p_i) (z_s + z)
    sim = FOHSimulator(ref_stage.model, DT)
    sim.x0 = np.zeros(12)
    full = np.column_stack([np.arange(3000) * DT, v])
    _, X = sim.step_block(full[:, list(ref_stage._acc_columns)], return_states=True)
    G = np.vstack([point_matrix(q) for q in cp.mount_offsets])
    d = (X[:, :6] @ G.T) + ref_stage.deflection.static
    results = []
    for cuts in ([], [1, 17, 999, 1000, 2500]):
        stage = MountForceStage(p, DT)
        for blk in blocks(v, cuts):
            stage.process(blk)
            state = json.loads(json.dumps(stage.get_state()))
            stage = MountForceStage(p, DT)
            stage.set_state(state)
        flag = stage.deflection_check()
        for j, a in enumerate('xyz'):
            col = d[:, j::3]
            three = np.max(np.abs(col.mean(axis=0)) + 3 * col.std(axis=0))
            assert flag['per_axis'][a]['peak_m'] == pytest.approx(np.abs(col).max(), rel=1e-9)
            assert flag['per_axis'][a]['three_sigma_m'] == pytest.approx(three, rel=1e-9)
        assert flag['threshold'] == 1e-4 and flag['samples'] == 3000
        assert flag['value'] == max(flag['per_axis'][a]['peak_m'] for a in 'xyz')
        results.append(flag)
    # the peak: any split, to rounding (the same blocks give the same bits)
    assert results[0]['value'] == pytest.approx(results[1]['value'], rel=1e-12)
    for a in 'xyz':
        assert results[0]['per_axis'][a]['three_sigma_m'] == pytest.approx(
            results[1]['per_axis'][a]['three_sigma_m'], rel=1e-12)
    assert not results[0]['ok'] and 'exceeds the allowable' in results[0]['advice']
    assert set(results[0]) >= {'value', 'threshold', 'ok', 'advice'}


def test_no_allowable_is_ok_and_says_so():
    stage = MountForceStage(MOUNT_FORCE_SCHEMA.validate({}), DT)
    stage.process(next(blocks(body_motion(500), [])))
    flag = stage.deflection_check()
    assert flag['ok'] and flag['threshold'] is None
    assert 'mount_max_deflection' in flag['advice']


def test_a_state_of_the_previous_version_restores():
    """A checkpoint written before the deflections became outputs of the force simulator
    (stage state version 2: a second simulator, in the same state) restores and continues
    with the same forces and deflection statistics.
    """
    p = MOUNT_FORCE_SCHEMA.validate({'location': 'corner'})
    v = body_motion(2000)
    parts = list(blocks(v, [1200]))
    ref = MountForceStage(p, DT)
    ref.process(parts[0])
    state = json.loads(json.dumps(ref.get_state()))
    old = dict(state, version=2)
    old['deflection'] = dict(state['deflection'], simulator=state['simulator'])
    stage = MountForceStage(p, DT)
    stage.set_state(old)
    assert np.array_equal(stage.process(parts[1]).samples, ref.process(parts[1]).samples)
    assert stage.deflection_check() == ref.deflection_check()
    with pytest.raises(StateError, match='version 3'):
        MountForceStage(p, DT).set_state(dict(state, version=1))
