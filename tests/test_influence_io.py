"""Influence-matrix CSV / NPZ round trips, a hand-written CSV (as another FE tool would export
it), and malformed files.
"""
from __future__ import annotations

import numpy as np
import pytest

from fatigue_node.influence_io import read_influence, write_influence
from msg_tools.errors import InputFileError, ParameterError

CH = ('fx_fl', 'fy_fl', 'fz_fl')


def _matrix():
    rng = np.random.default_rng(5)
    return rng.normal(scale=1e4, size=(2, 3, 3)), ('p_top', 'p_bot'), np.array([[0.1, 0.2],
                                                                                [0.1, 0.2]])


@pytest.mark.parametrize('suffix', ['.csv', '.npz'])
def test_round_trip_exact(tmp_path, suffix):
    H, names, xy = _matrix()
    path = write_influence(tmp_path / f'h{suffix}', H, names, CH, probe_xy=xy)
    m = read_influence(path)
    np.testing.assert_array_equal(m.H, H)            # repr() floats round-trip exactly
    assert m.probe_names == names and m.force_channels == CH
    np.testing.assert_array_equal(m.probe_xy, xy)


def test_hand_written_csv(tmp_path):
    path = tmp_path / 'ansys.csv'
    path.write_text('# exported by hand\n'
                    'probe,component,fz_fl,fx_fl\n'
                    'A,syy,2.0,20\n'
                    'A,sxx,1.0,10\n'
                    'A,sxy,3.0,30\n')
    m = read_influence(path)
    assert m.force_channels == ('fz_fl', 'fx_fl') and m.probe_names == ('A',)
    np.testing.assert_array_equal(m.H[0], [[1, 10], [2, 20], [3, 30]])
    assert np.isnan(m.probe_xy).all()


def test_npz_component_order_is_honoured(tmp_path):
    H, names, _ = _matrix()
    path = tmp_path / 'h.npz'
    np.savez(path, H=H[:, [2, 0, 1]], probe_names=np.array(names), force_channels=np.array(CH),
             components=np.array(['sxy', 'sxx', 'syy']))
    np.testing.assert_array_equal(read_influence(path).H, H)


@pytest.mark.parametrize('text, match', [
    ('probe,comp,fx\n', 'header must start with probe,component'),
    ('probe,component\nA,sxx\n', 'no force channel'),
    ('probe,component,fx\nA,szz,1\n', 'component must be sxx, syy or sxy'),
    ('probe,component,fx\nA,sxx,abc\nA,syy,1\nA,sxy,1\n', 'line 2 column fx: expected a number'),
    ('probe,component,fx\nA,sxx,1\nA,syy,1\n', "missing rows for \\['sxy'\\]"),
    ('probe,component,fx\nA,sxx,1\nA,sxx,1\n', 'given twice'),
    ('probe,component,fx\nA,sxx,1,2\n', 'expected 3 fields'),
    ('probe,component,fx\nA,sxx,nan\nA,syy,1\nA,sxy,1\n', 'finite'),
])
def test_malformed_csv(tmp_path, text, match):
    path = tmp_path / 'bad.csv'
    path.write_text(text)
    with pytest.raises(InputFileError, match=match):
        read_influence(path)


def test_malformed_npz_and_paths(tmp_path):
    path = tmp_path / 'bad.npz'
    np.savez(path, H=np.zeros((1, 3, 1)), probe_names=np.array(['a']))
    with pytest.raises(InputFileError, match="missing array 'force_channels'"):
        read_influence(path)
    with pytest.raises(InputFileError, match='no such influence file'):
        read_influence(tmp_path / 'none.npz')
    (tmp_path / 'h.txt').write_text('x')
    with pytest.raises(InputFileError, match='expected a .csv or .npz'):
        read_influence(tmp_path / 'h.txt')
    with pytest.raises(ParameterError, match='path'):
        write_influence(tmp_path / 'h.mat', np.zeros((1, 3, 1)), ['a'], ['fx_fl'])
