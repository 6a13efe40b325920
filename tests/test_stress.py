"""StressModel and equivalent stress, checked against independent derivations (3-D principal
stresses from numpy.linalg.eigvalsh, the 3-D von Mises formula, textbook special cases).
"""
from __future__ import annotations

import numpy as np
import pytest

from fatigue_node.stress import (STRESS_COMPONENTS, StressModel, equivalent_stress,
                                 force_channel_names)
from fatigue_node.stress_sources import stress_model_from_params
from msg_tools.errors import InputFileError, ParameterError

CHANNELS = force_channel_names(('fl', 'fr', 'rl', 'rr'))


def _reference(s):
    """Principal stresses of the 3-D tensor with szz = sxz = syz = 0 (plane stress)."""
    T = np.zeros(s.shape[:-1] + (3, 3))
    T[..., 0, 0], T[..., 1, 1] = s[..., 0], s[..., 1]
    T[..., 0, 1] = T[..., 1, 0] = s[..., 2]
    p = np.linalg.eigvalsh(T)
    vm = np.sqrt(0.5 * ((p[..., 0] - p[..., 1]) ** 2 + (p[..., 1] - p[..., 2]) ** 2
                        + (p[..., 2] - p[..., 0]) ** 2))
    idx = np.argmax(np.abs(p), axis=-1)
    pmax = np.take_along_axis(p, idx[..., None], axis=-1)[..., 0]
    return vm, pmax


def test_channel_names_in_mount_order():
    assert CHANNELS[:4] == ('fx_fl', 'fy_fl', 'fz_fl', 'fx_fr')
    assert len(CHANNELS) == 12


def test_equivalent_against_3d_principal_stresses():
    rng = np.random.default_rng(1)
    s = rng.normal(scale=100e6, size=(500, 3))
    vm, pmax = _reference(s)
    np.testing.assert_allclose(equivalent_stress(s, 'signed_von_mises'),
                               np.sign(pmax) * vm, rtol=1e-12, atol=1e-3)
    np.testing.assert_allclose(equivalent_stress(s, 'max_abs_principal'), pmax,
                               rtol=1e-12, atol=1e-3)
    for k, c in enumerate(STRESS_COMPONENTS):
        np.testing.assert_array_equal(equivalent_stress(s, 'component', c), s[:, k])


def test_equivalent_special_cases():
    # uniaxial tension/compression: von Mises = |sigma| with the sign of sigma
    s = np.array([[100.0, 0, 0], [-100.0, 0, 0], [0, 0, 50.0], [80.0, 80.0, 0]])
    np.testing.assert_allclose(equivalent_stress(s), [100, -100, 50 * np.sqrt(3), 80])
    # pure shear: trace 0 -> sign +; principal +-tau
    np.testing.assert_allclose(equivalent_stress(s[2:3], 'max_abs_principal'), [50.0])


def test_equivalent_rejects_bad_input():
    with pytest.raises(ParameterError, match='equivalent_stress'):
        equivalent_stress(np.zeros((2, 3)), 'tresca')
    with pytest.raises(ParameterError, match='stress_component'):
        equivalent_stress(np.zeros((2, 3)), 'component', 'szz')
    with pytest.raises(ParameterError, match='tensor'):
        equivalent_stress(np.zeros((2, 4)))


def _model(kt=1.0):
    rng = np.random.default_rng(2)
    H = rng.normal(size=(3, 3, 12))
    return H, StressModel.from_matrix(H, ['a_top', 'b_top', 'a_bot'], CHANNELS, kt=kt,
                                      probe_xy=[[0, 0], [0.1, 0], [0, 0.1]])


def test_tensor_is_superposition_and_kt_scales():
    H, m = _model(kt=1.5)
    f = np.random.default_rng(3).normal(size=(7, 12))
    expected = 1.5 * np.einsum('pcj,nj->npc', H, f)
    np.testing.assert_allclose(m.tensor(f), expected, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(m.equivalent(f, 'component', 'sxy'), expected[:, :, 2],
                               rtol=1e-13, atol=1e-13)
    assert m.equivalent(f).shape == (7, 3)
    assert m.force_channels == CHANNELS and m.probe_xy.shape == (3, 2)


def test_for_channels_and_select():
    H, m = _model()
    order = ('t',) + tuple(reversed(CHANNELS))
    m2 = m.for_channels(order)
    f = np.random.default_rng(4).normal(size=(5, 12))
    f2 = np.column_stack([np.zeros(5), f[:, ::-1]])
    np.testing.assert_allclose(m2.tensor(f2), m.tensor(f), rtol=1e-13, atol=1e-13)
    sub = m.select_probes(['a_bot'])
    np.testing.assert_allclose(sub.tensor(f)[:, 0], m.tensor(f)[:, 2])
    with pytest.raises(ParameterError, match='force_channels'):
        m.for_channels(CHANNELS[:-1])


def test_bad_construction_and_forces():
    H, m = _model()
    with pytest.raises(ParameterError, match='H'):
        StressModel.from_matrix(H[:, :2], ['a', 'b', 'c'], CHANNELS)
    with pytest.raises(ParameterError, match='probe_names'):
        StressModel.from_matrix(H, ['a', 'a', 'c'], CHANNELS)
    with pytest.raises(ParameterError, match='force_channels'):
        StressModel.from_matrix(H, ['a', 'b', 'c'], CHANNELS[:11])
    with pytest.raises(ParameterError, match='stress_concentration'):
        StressModel.from_matrix(H, ['a', 'b', 'c'], CHANNELS, kt=0.5)
    bad = H.copy()
    bad[0, 0, 0] = np.nan
    with pytest.raises(ParameterError, match='H'):
        StressModel.from_matrix(bad, ['a', 'b', 'c'], CHANNELS)
    with pytest.raises(ParameterError, match='forces'):
        m.tensor(np.zeros((4, 11)))
    f = np.zeros((4, 12))
    f[1, 3] = np.nan
    with pytest.raises(ParameterError, match='forces'):
        m.tensor(f)
    with pytest.raises(ParameterError, match='stress_component'):
        m.equivalent(np.zeros((1, 12)), 'component')


def test_from_params_plate_fe_default():
    m = stress_model_from_params({}, {})
    assert m.force_channels == CHANNELS
    assert len(m.probe_names) == 32         # 4 probes x 4 mounts x 2 surfaces
    assert m.probe_names[0] == 'fl_p0_top' and m.probe_names[1] == 'fl_p0_bot'
    assert m.natural_frequency_hz > 0
    top = stress_model_from_params({'surfaces': 'top', 'stress_concentration': 2.0,
                                    'extra_probes': [0.0, 0.0]}, {})
    assert len(top.probe_names) == 17 and all(n.endswith('_top') for n in top.probe_names)
    # Kt on the bolt-hole probes only, not on the user's points
    assert np.all(top.kt[:-1] == 2.0) and top.kt[-1] == 1.0
    i = m.probe_names.index('fl_p0_top')
    np.testing.assert_allclose(top.H[0], 2.0 * m.H[i], rtol=1e-12, atol=1e-9)


def test_from_params_influence_file(tmp_path):
    from fatigue_node.influence_io import write_influence
    H, _ = _model()
    # file columns in another order, plus an extra channel: mapped by name
    cols = tuple(reversed(CHANNELS)) + ('fx_spare',)
    Hf = np.concatenate([H[:, :, ::-1], np.ones((3, 3, 1))], axis=2)
    path = tmp_path / 'h.npz'
    write_influence(path, Hf, ['a_top', 'b_top', 'a_bot'], cols)
    m = stress_model_from_params({'stress_source': 'influence_file', 'influence_file': str(path),
                                  'surfaces': 'top', 'stress_concentration': 1.2}, {})
    assert m.probe_names == ('a_top', 'b_top') and m.force_channels == CHANNELS
    np.testing.assert_allclose(m.H, 1.2 * H[:2], rtol=1e-14)
    with pytest.raises(ParameterError, match='fatigue.influence_file'):
        stress_model_from_params({'stress_source': 'influence_file', 'influence_file': str(path)},
                                 {'mount_names': ['a', 'b']})
    with pytest.raises(InputFileError, match='nope'):
        stress_model_from_params({'stress_source': 'influence_file',
                                  'influence_file': str(tmp_path / 'nope.csv')}, {})
    with pytest.raises(ParameterError, match='fatigue.stress_source'):
        stress_model_from_params({'stress_source': 'ansys'}, {})
    with pytest.raises(ParameterError, match='fatigue.surfaces'):
        stress_model_from_params({'stress_source': 'influence_file',
                                  'influence_file': str(path), 'surfaces': 'middle'}, {})


def test_from_validated_schemas_uses_mount_geometry():
    """The real schemas (fatigue, mount_force): one source of truth for the component."""
    from fatigue_node import pipeline
    from suspension_sim import component
    fp = pipeline.FATIGUE_SCHEMA.validate({'plate_mesh_size': 0.02})
    mp = component.MOUNT_FORCE_SCHEMA.validate({})
    m = stress_model_from_params(fp, mp)
    assert m.force_channels == component.mount_force_channels(mp['mount_names'])[1:]
    mp2 = component.MOUNT_FORCE_SCHEMA.validate({'component_footprint': [0.5, 0.3]})
    m2 = stress_model_from_params(fp, mp2)
    np.testing.assert_allclose(m2.probe_xy[0], [0.25 - mp['mount_inset'] + 0.015,
                                                0.15 - mp['mount_inset']])
    assert not np.allclose(m2.H, m.H)


@pytest.mark.parametrize('method', ['signed_von_mises', 'max_abs_principal'])
def test_equivalent_stress_is_the_textbook_formula_on_any_rows(method):
    """The model's equivalent stress equals the textbook formula on its tensor (1e-12), for a
    block split anywhere and for the strided force columns of a block, and keeps the +0 sign
    rule for a zero stress.
    """
    m = stress_model_from_params({}, {})
    F = len(m.force_channels)
    samples = np.random.default_rng(8).standard_normal((9000, 1 + F)) * 250.0
    samples[3, 1:] = 0.0
    view = samples[:, 1:]
    assert not view.flags.c_contiguous
    got = m.equivalent(view, method)
    assert not np.signbit(got[3]).any() and not got[3].any()
    scale = np.abs(got).max()
    np.testing.assert_allclose(got, equivalent_stress(m.tensor(view), method), rtol=1e-12,
                               atol=1e-13 * scale)
    parts = np.vstack([m.equivalent(view[a:b], method)
                       for a, b in ((0, 1), (1, 250), (250, 7000), (7000, 9000))])
    np.testing.assert_allclose(parts, got, rtol=1e-12, atol=1e-13 * scale)
