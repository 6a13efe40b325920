"""Checkpoints of the fatigue stage (fatigue_node.checkpoint), with a stateful stress model.

The stateful model is a fake written here: a first-order low-pass over the forces (scipy's
``lfilter`` carrying its ``zi``), then a linear map. Reference: the quasi-static stage fed the
forces low-passed over the whole record in one ``lfilter`` call.
"""
import json

import numpy as np
import pytest
from scipy.signal import lfilter

from fatigue_node import checkpoint
from fatigue_node.pipeline import FatigueStage
from fatigue_node.stress import StressModel
from msg_tools.blocks import Block
from msg_tools.errors import BlockError, ParameterError, StateError

CH = ('fx_fl', 'fy_fl', 'fz_fl', 'fx_rr', 'fy_rr', 'fz_rr')
DT = 0.001
ALPHA = 0.9                      # y[k] = ALPHA y[k-1] + (1 - ALPHA) f[k]


def influence():
    rng = np.random.default_rng(5)
    H = rng.standard_normal((2, 3, len(CH))) * 2e5          # Pa/N
    return H


class LowPassStress:
    """Fake stateful stress model (interfaces.md, "Stateful stress models")."""

    stateful = True

    def __init__(self, H, dt=DT):
        self.H = H
        self.quasi_static = StressModel.from_matrix(H, ('a', 'b'), CH)
        self.probe_names = self.quasi_static.probe_names
        self.force_channels = self.quasi_static.force_channels
        self.dt = dt
        self.zi = np.zeros((1, len(CH)))

    def fresh(self):
        return LowPassStress(self.H, self.dt)

    def check_dt(self, dt):
        if dt != self.dt:
            raise ParameterError('fatigue.dt', f'the stress model sample period {self.dt} s',
                                 dt)

    def equivalent_checked(self, f, method, component):
        y, self.zi = lfilter([1.0 - ALPHA], [1.0, -ALPHA], f, axis=0, zi=self.zi)
        return self.quasi_static.equivalent_checked(np.ascontiguousarray(y), method, component)

    def get_state(self):
        return {'zi': self.zi.copy()}

    def set_state(self, state):
        zi = np.asarray(state['zi'], dtype=float)
        if zi.shape != (1, len(CH)):
            raise StateError(f'LowPassStress.set_state: zi of shape {zi.shape}')
        self.zi = zi.copy()


def forces(n, seed=0):
    return np.random.default_rng(seed).standard_normal((n, len(CH))) * 300.0 + 50.0


def blocks(F, size):
    for a in range(0, len(F), size):
        t = np.arange(a, min(a + size, len(F))) * DT
        yield Block.from_columns(t, F[a:a + size], ('t',) + CH)


def test_stateful_model_checkpoint_mid_run_resumes_to_the_same_damage(tmp_path):
    H = influence()
    F = forces(4000)
    whole = FatigueStage({}, LowPassStress(H))
    for b in blocks(F, 250):
        row = whole.process(b)
    expected = whole.finish()
    # Interrupted: checkpoint to disk after 7 blocks, a new stage and model resume from it.
    path = tmp_path / 'fatigue_state.json'
    first = FatigueStage({}, LowPassStress(H))
    parts = list(blocks(F, 250))
    for b in parts[:7]:
        first.process(b)
    checkpoint.write_checkpoint(path, first.get_state())
    assert not (tmp_path / 'fatigue_state.json.tmp').exists()
    resumed = FatigueStage({}, LowPassStress(H))
    resumed.set_state(checkpoint.read_checkpoint(path))
    for b in parts[7:]:
        got_row = resumed.process(b)
    got = resumed.finish()
    np.testing.assert_array_equal(got_row.samples, row.samples)
    for p in ('a', 'b'):
        assert got['probes'][p]['damage'] == expected['probes'][p]['damage']
        assert got['probes'][p]['dirlik_damage'] == expected['probes'][p]['dirlik_damage']
    # Without the model's state the resumed run would restart the filter from zero:
    # the reference is the quasi-static stage on the forces low-passed in one call.
    y = lfilter([1.0 - ALPHA], [1.0, -ALPHA], F, axis=0)
    ref = FatigueStage({}, StressModel.from_matrix(H, ('a', 'b'), CH))
    for b in blocks(y, 4000):
        ref.process(b)
    r = ref.finish()
    for p in ('a', 'b'):
        assert got['probes'][p]['damage'] == pytest.approx(r['probes'][p]['damage'],
                                                           rel=1e-12)


def test_stateful_and_quasi_static_checkpoints_do_not_mix():
    H = influence()
    b = next(blocks(forces(100), 100))
    stateful = FatigueStage({}, LowPassStress(H))
    stateful.process(b)
    quasi = FatigueStage({}, StressModel.from_matrix(H, ('a', 'b'), CH))
    quasi.process(b)
    with pytest.raises(StateError, match='quasi-static'):
        FatigueStage({}, StressModel.from_matrix(H, ('a', 'b'), CH)).set_state(
            stateful.get_state())
    with pytest.raises(StateError, match='stateful'):
        FatigueStage({}, LowPassStress(H)).set_state(quasi.get_state())
    # A checkpoint written before the stress-model key existed: a quasi-static state.
    old = quasi.get_state()
    del old['stress_model']
    again = FatigueStage({}, StressModel.from_matrix(H, ('a', 'b'), CH))
    again.set_state(json.loads(json.dumps(old)))
    assert again.samples == 100


@pytest.mark.filterwarnings('ignore:overflow:RuntimeWarning', 'ignore:invalid:RuntimeWarning')
def test_failed_block_leaves_the_stress_model_state_unchanged():
    H = influence()
    stage = FatigueStage({}, LowPassStress(H))
    good = list(blocks(forces(200), 100))
    stage.process(good[0])
    before = json.dumps(stage.get_state())
    huge = good[1].samples.copy()
    huge[:, 1:] = 1e306                    # finite forces, infinite stress
    with pytest.raises(BlockError, match='finite equivalent stress'):
        stage.process(Block(good[1].channels, huge))
    assert json.dumps(stage.get_state()) == before


def test_each_stage_has_its_own_model_state_and_the_sample_period_is_checked():
    model = LowPassStress(influence())
    b = next(blocks(forces(100), 100))
    one, two = FatigueStage({}, model), FatigueStage({}, model)
    np.testing.assert_array_equal(one.process(b).samples, two.process(b).samples)
    assert not model.zi.any()                    # the caller's model is untouched
    with pytest.raises(ParameterError, match='fatigue.dt'):
        FatigueStage({'dt': 0.002}, model)


@pytest.mark.parametrize('dtype', ['<f8', '<f4', '<i8', '|b1', '<c16'])
def test_arrays_round_trip_bit_for_bit_through_json(dtype):
    rng = np.random.default_rng(1)
    a = rng.standard_normal((3, 4)) * 1e10
    if dtype == '<c16':
        a = a + 1j * rng.standard_normal((3, 4))
    a = a.astype(dtype)
    if a.dtype.kind in 'fc':
        a.flat[0], a.flat[1], a.flat[2] = np.nan, np.inf, -np.inf
    state = {'x': a, 'nested': [a[0], {'s': np.float64(0.1), 'n': np.int64(3)}], 'k': (1, 2)}
    back = checkpoint.from_jsonable(json.loads(json.dumps(checkpoint.to_jsonable(state))))
    assert back['x'].dtype == a.dtype and back['x'].shape == a.shape
    assert back['x'].tobytes() == a.tobytes()
    assert back['nested'][0].tobytes() == a[0].tobytes()
    assert back['nested'][1] == {'s': 0.1, 'n': 3} and back['k'] == [1, 2]


def test_unreadable_checkpoints_are_state_errors(tmp_path):
    bad = tmp_path / 'bad.json'
    bad.write_text('{"kind": ')
    with pytest.raises(StateError, match='not JSON'):
        checkpoint.read_checkpoint(bad)
    bad.write_text('[1, 2]')
    with pytest.raises(StateError, match='JSON object'):
        checkpoint.read_checkpoint(bad)
    with pytest.raises(StateError, match='not a string'):
        checkpoint.to_jsonable({1: 2})
    with pytest.raises(StateError, match='malformed array'):
        checkpoint.from_jsonable({'__ndarray__': '<f8', 'shape': [3], 'data': [1.0]})


def test_quasi_static_check_takes_the_models_dynamics_check():
    """fatigue_node.summary: a model with dynamics_check (the modal model) replaces the
    first-mode warning with its own and adds its keys.
    """
    class WithModes(LowPassStress):
        def fresh(self):
            return WithModes(self.H, self.dt)

        def dynamics_check(self, band_upper_hz):
            return {'stress_dynamics': 'modal', 'warning': f'band {band_upper_hz:.3g} Hz',
                    'note': 'fake', 'highest_dynamic_mode_hz': 1.0, 'modes': [1.0]}

    stage = FatigueStage({'spectral_nperseg': 256}, WithModes(influence()))
    stage.process(next(blocks(forces(1000), 1000)))
    qs = stage.summary()['quasi_static_check']
    assert qs['stress_dynamics'] == 'modal' and qs['modes'] == [1.0]
    assert qs['warning'] == f'band {qs["stress_band_upper_hz"]:.3g} Hz'
