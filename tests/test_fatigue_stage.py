"""FatigueStage: forces blocks -> damage rows; equal to an independent reference for any split."""
import json
import math

import numpy as np
import pytest
import rainflow

from fatigue_node.pipeline import FATIGUE_SCHEMA, FatigueStage, damage_channels
from fatigue_node.stress import StressModel
from msg_tools.blocks import Block
from msg_tools.errors import BlockError, ParameterError, StateError

CH = ('fx_fl', 'fy_fl', 'fz_fl', 'fx_rr', 'fy_rr', 'fz_rr')
DT = 0.001


def model():
    rng = np.random.default_rng(11)
    H = rng.standard_normal((2, 3, len(CH))) * 2e5          # Pa/N
    H[:, 2, :] = 0.0
    H[1, 1, :] = 0.0
    return StressModel.from_matrix(H, ('a', 'b'), CH), H


def forces(n, seed=0):
    rng = np.random.default_rng(seed)
    return rng.standard_normal((n, len(CH))) * 300.0 + 100.0


def blocks(F, cuts, k0=0):
    edges = [0] + sorted(cuts) + [len(F)]
    for a, b in zip(edges[:-1], edges[1:]):
        t = (np.arange(a, b) + k0) * DT
        yield Block.from_columns(t, F[a:b], ('t',) + CH)


def ref_damage(x):
    SU, SF, B = 931e6, 1240e6, -0.07
    d = 0.0
    for rng_, mean, count, _, _ in rainflow.extract_cycles(list(x)):
        sar = (rng_ / 2) / (1 - max(mean, 0.0) / SU)
        d += count * 2 * (sar / SF) ** (-1 / B)
    return d


def test_channels_and_reference_damage_any_split():
    sm, H = model()
    F = forces(6000)
    stage = FatigueStage({}, sm)
    assert stage.input_channels == ('t',) + CH
    assert stage.output_channels == damage_channels(('a', 'b'))
    rng = np.random.default_rng(1)
    cuts = sorted(set(rng.integers(1, len(F), 60).tolist()))
    for blk in blocks(F, cuts):
        out = stage.process(blk)
        assert out.channels == stage.output_channels and out.n == 1
        state = json.loads(json.dumps(stage.get_state()))
        stage = FatigueStage({}, sm)
        stage.set_state(state)
    # Independent stress: von Mises of (sxx, syy) with the sign of the trace (signed VM)
    s = np.einsum('pcf,nf->npc', H, F)
    vm = np.sqrt(s[..., 0] ** 2 - s[..., 0] * s[..., 1] + s[..., 1] ** 2) * \
        np.where(s[..., 0] + s[..., 1] >= 0, 1, -1)
    prov = out.samples[0, 2::3]
    summary = stage.finish()
    for i, p in enumerate(('a', 'b')):
        D = ref_damage(vm[:, i])
        assert prov[i] == pytest.approx(D, rel=1e-12)
        assert summary['probes'][p]['damage'] == pytest.approx(D, rel=1e-12)
        assert summary['probes'][p]['life_hours'] == pytest.approx(6.0 / 3600 / D, rel=1e-12)
    worst = int(np.argmax([ref_damage(vm[:, i]) for i in range(2)]))
    assert summary['worst_probe'] == ('a', 'b')[worst]
    assert summary['samples'] == 6000 and summary['duration_s'] == pytest.approx(6.0)
    assert summary['gaps']['count'] == 0 and not summary['gap_flag']
    assert set(summary['rainflow_matrices']) == {'a', 'b'}
    assert summary['probes']['a']['dirlik_damage'] > 0
    json.dumps(summary)


def test_live_rows_and_last_stress_block():
    sm, _ = model()
    stage = FatigueStage({'speed_kmh': 72.0}, sm)
    out = stage.process(next(blocks(forces(50), [])))
    assert stage.last_stress_block.channels == ('t', 'a', 'b')
    assert stage.last_stress_block.n == 50
    assert np.all(out.samples[0, 1::3] <= out.samples[0, 2::3])     # closed <= provisional
    assert np.all(np.isfinite(out.samples))
    s = stage.summary()
    assert s['min_life_km'] == pytest.approx(s['min_life_hours'] * 72.0)


def test_gap_detected_and_flagged():
    sm, _ = model()
    stage = FatigueStage({}, sm)
    F = forces(300)
    b = list(blocks(F, [100, 200]))
    stage.process(b[0])
    stage.process(b[2])            # skips samples 100..199
    s = stage.summary()
    assert s['gap_flag'] and s['gaps']['count'] == 1 and s['gaps']['missing_samples'] == 100


def test_bad_blocks_leave_state_unchanged():
    sm, _ = model()
    stage = FatigueStage({}, sm)
    F = forces(200)
    b = list(blocks(F, [100]))
    stage.process(b[0])
    before = json.dumps(stage.get_state())
    bad = b[1].samples.copy()
    bad[5, 3] = np.nan
    with pytest.raises(BlockError, match='finite values'):
        stage.process(Block(b[1].channels, bad))
    with pytest.raises(BlockError, match='fx_fl'):
        stage.process(Block(('t', 'x'), b[1].samples[:, :2]))
    with pytest.raises(BlockError, match='overlap'):
        stage.process(b[0])
    wrong_dt = b[1].samples.copy()
    wrong_dt[:, 0] *= 2
    with pytest.raises(BlockError, match='time step'):
        stage.process(Block(b[1].channels, wrong_dt))
    assert json.dumps(stage.get_state()) == before


def test_params_and_state_errors(tmp_path):
    sm, _ = model()
    with pytest.raises(ParameterError, match='fatigue.mean_stress'):
        FatigueStage({'mean_stress': 'soderberg'}, sm)
    with pytest.raises(ParameterError, match='fatigue.bogus'):
        FatigueStage({'bogus': 1}, sm)
    with pytest.raises(ParameterError, match='consumed_life_warn'):
        FatigueStage({'consumed_life_warn': 2.0, 'consumed_life_error': 1.0}, sm)
    bad = tmp_path / 'm.yaml'
    bad.write_text('ultimate_strength: 1.0e+9\n')
    with pytest.raises(Exception, match='missing constant'):
        FatigueStage({'material': str(bad)}, sm)
    stage = FatigueStage({}, sm)
    with pytest.raises(StateError):
        stage.set_state({'kind': 'x'})
    other = FatigueStage({'dt': 0.002}, sm)
    with pytest.raises(StateError, match='dt'):
        other.set_state(stage.get_state())


def test_schema_has_the_stress_keys():
    d = FATIGUE_SCHEMA.defaults()
    for key in ('stress_source', 'influence_file', 'equivalent_stress', 'stress_component',
                'surfaces', 'stress_concentration', 'extra_probes', 'plate_youngs_modulus',
                'plate_poisson', 'plate_mesh_size', 'material', 'residue'):
        assert key in d
    assert d['material'] == 'AISI1040' and d['mean_stress'] == 'goodman'


def test_finish_repeat_and_static_failure():
    sm, _ = model()
    stage = FatigueStage({'residue': 'repeat'}, sm)
    for blk in blocks(forces(1000), [400]):
        stage.process(blk)
    s = stage.finish()
    assert s['finished'] and s['residue'] == 'repeat'
    assert s['min_life_repetitions'] == pytest.approx(1 / s['damage'])
    H = np.zeros((1, 3, len(CH)))
    H[0, 0, 2] = 1e7            # 1 N -> 10 MPa in sxx
    hot = FatigueStage({}, StressModel.from_matrix(H, ('hot',), CH))
    F = np.zeros((10, len(CH)))
    F[:, 2] = 100.0 + np.arange(10)     # >= 1000 MPa mean: above Su
    out = hot.process(next(blocks(F, [])))
    assert np.all(np.isfinite(out.samples))
    s = hot.finish()
    assert s['static_failure'] == ['hot'] and math.isinf(s['damage'])


def test_quasi_static_check_compares_first_mode_with_the_stress_band():
    """The stress band's upper frequency is measured on the stress (99 % of its variance):
    a 10 Hz sine load gives ~10 Hz; a plate mode at 20 Hz (< 3 x 10) is flagged, 100 Hz not.
    """
    import numpy as np

    from fatigue_node.pipeline import FATIGUE_SCHEMA, FatigueStage
    from fatigue_node.stress import StressModel
    from msg_tools.blocks import Block

    params = FATIGUE_SCHEMA.validate({'spectral_nperseg': 1024})
    t = np.arange(8192) * 1e-3
    forces = np.sin(2 * np.pi * 10.0 * t)[:, None] * 100.0
    for f1, flagged in ((20.0, True), (100.0, False)):
        model = StressModel.from_matrix(np.ones((1, 3, 1)) * 1e5, ['p'], ['fz_a'],
                                        natural_frequency_hz=f1)
        stage = FatigueStage(params, model)
        stage.process(Block.from_columns(t, forces, ('t', 'fz_a')))
        check = stage.finish()['quasi_static_check']
        assert 9.0 < check['stress_band_upper_hz'] < 11.5
        assert (check['warning'] is not None) is flagged


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_tiny_blocks_equal_one_block(seed):
    """Blocks of 1, 2, 3 ... samples (the first-samples rule of the rainflow counter included):
    the final damage and PSD of one whole block to 1e-12, the cycle counts exactly.
    """
    sm, _ = model()
    F = forces(900, seed=10 + seed)
    rng = np.random.default_rng(seed)
    cuts = sorted(set([1, 2, 3] + rng.integers(4, 900, 25).tolist()))
    whole = FatigueStage({'spectral_nperseg': 64}, sm)
    for b in blocks(F, []):
        whole.process(b)
    split = FatigueStage({'spectral_nperseg': 64}, sm)
    for b in blocks(F, cuts):
        split.process(b)
    a, b = whole.finish(), split.finish()
    for p in ('a', 'b'):
        assert b['probes'][p]['damage'] == pytest.approx(a['probes'][p]['damage'], rel=1e-12)
        assert b['probes'][p]['full_cycles'] == a['probes'][p]['full_cycles']
        assert b['probes'][p]['half_cycles'] == a['probes'][p]['half_cycles']
    np.testing.assert_allclose(split.welch.psd(), whole.welch.psd(), rtol=1e-12)


def test_non_finite_stress_is_refused_with_state_unchanged():
    """A stress model that returns NaN (e.g. a user's model): one clear BlockError, no state
    change.
    """
    sm, _ = model()

    class Bad:
        probe_names, force_channels = sm.probe_names, sm.force_channels

        def equivalent(self, f, method, component):
            out = sm.equivalent(f, method, component)
            out[3, 1] = np.nan
            return out

    stage = FatigueStage({}, Bad())
    before = json.dumps(stage.get_state())
    with pytest.raises(BlockError, match='finite equivalent stress'):
        stage.process(next(blocks(forces(100), [])))
    assert json.dumps(stage.get_state()) == before
