"""``road_profile.input: file``: a measured longitudinal profile drives the vehicle.

References are the CSV's own numbers interpolated by numpy (not the code under test), the
rear axle's delay by the wheelbase, block-split invariance, one-line errors naming the row,
and the profile driving ``run`` (a live graph, recorded) and ``study``.
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from msg_tools.errors import InputFileError, ParameterError
from suspension_fatigue import cli
from suspension_sim.road import RoadProfileSource

L = 2.8          # the default wheelbase [m]
V = 60.0 / 3.6   # the default speed [m/s]


def _write(path, d, left, right=None, header='distance_m,left_m,right_m', comment=True):
    cols = [d, left] if right is None else [d, left, right]
    hdr = header if right is not None else ','.join(header.split(',')[:2])
    lines = (['# measured by a test'] if comment else []) + [hdr]
    lines += [','.join(repr(float(v)) for v in row) for row in zip(*cols)]
    path.write_text('\n'.join(lines) + '\n')
    return path


@pytest.fixture
def profile(tmp_path):
    """A two-track profile 600 m long, 0.05 m spacing, starting at 100 m (odd datum)."""
    rng = np.random.default_rng(7)
    d = 100.0 + 0.05 * np.arange(12001)
    left = 0.01 * np.sin(2 * np.pi * d / 7.3) + 0.002 * rng.standard_normal(d.size)
    right = 0.008 * np.cos(2 * np.pi * d / 3.1) + 0.002 * rng.standard_normal(d.size)
    return _write(tmp_path / 'profile.csv', d, left, right), d, left, right


def _source(path, **kw):
    p = {'input': 'file', 'profile_file': str(path), 'profile_detrend': 'none',
         'duration': 20.0}
    p.update(kw)
    return RoadProfileSource(p)


def test_wheels_follow_the_file_rear_delayed_by_the_wheelbase(profile):
    path, d, left, right = profile
    src = _source(path)
    b = src.next_block(src.total_samples)
    t = b.t
    s = V * t
    # The rear axle starts on the first row, the front axle a wheelbase further on.
    for col, xi, track in (('z_fl', d[0] + L + s, left), ('z_fr', d[0] + L + s, right),
                           ('z_rl', d[0] + s, left), ('z_rr', d[0] + s, right)):
        np.testing.assert_allclose(b.column(col), np.interp(xi, d, track), rtol=0,
                                   atol=1e-13)
    # Rates: the slope of the row interval times the speed.
    i = np.searchsorted(d, d[0] + L + s, side='right') - 1
    np.testing.assert_allclose(b.column('zd_fl'),
                               (left[i + 1] - left[i]) / (d[i + 1] - d[i]) * V, rtol=1e-9)
    # The rear sees the front's elevation L / v later (exactly, at the sample times).
    lag = L / V
    rear_at = np.interp(t[t >= lag] - lag, t, b.column('z_fl'))
    assert np.abs(b.column('z_rl')[t >= lag] - rear_at).max() < 0.02 * np.abs(left).max()


def test_one_track_file_speed_profile_and_detrend(tmp_path):
    d = np.linspace(0.0, 500.0, 5001)
    grade = 5.0 + 0.03 * d                           # a datum and a 3 % grade
    z = grade + 0.01 * np.sin(2 * np.pi * d / 4.0)
    path = _write(tmp_path / 'one.csv', d, z)
    flat = [0.0, 20.0, 10.0, 80.0]                   # 20 -> 80 km/h over 10 s
    src = _source(path, speed_profile=flat, duration=12.0, profile_detrend='linear')
    b = src.next_block(src.total_samples)
    # the same track on both sides
    assert np.array_equal(b.column('z_fl'), b.column('z_fr'))
    # distance from the exact integral of the speed profile, here by a fine trapezoid
    t = b.t
    v = np.interp(t, [0.0, 10.0], [20 / 3.6, 80 / 3.6])
    s = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])
    zl = z - np.polyval(np.polyfit(d, z, 1), d)      # least-squares line removed
    np.testing.assert_allclose(b.column('z_rl'), np.interp(s, d, zl), atol=1e-9)
    np.testing.assert_allclose(b.column('z_fl'), np.interp(L + s, d, zl), atol=1e-9)
    mean = _source(path, duration=2.0, profile_detrend='mean').next_block(10)
    np.testing.assert_allclose(mean.column('z_rl')[0], z[0] - z.mean(), atol=1e-12)


def test_any_block_split_gives_the_same_samples_and_state_restores(profile):
    path = profile[0]
    whole = _source(path).next_block(20000).samples
    rng = np.random.default_rng(3)
    src = _source(path)
    parts = []
    while (b := src.next_block(int(rng.integers(1, 3000)))) is not None:
        parts.append(b.samples)
    assert np.array_equal(np.vstack(parts), whole)
    first = _source(path)
    first.next_block(7777)
    again = _source(path)
    again.set_state(json.loads(json.dumps(first.get_state())))
    assert np.array_equal(again.next_block(5000).samples, whole[7777:12777])


def test_state_fingerprint_is_the_file_content(profile, tmp_path):
    path, d, left, right = profile
    state = _source(path).get_state()
    other = _write(tmp_path / 'other.csv', d, left + 1e-3, right)
    from msg_tools.errors import StateError
    with pytest.raises(StateError, match='fingerprint'):
        _source(other).set_state(dict(state))


def test_synthetic_road_state_unchanged_by_the_file_parameters():
    # the fingerprint of a synthetic road ignores the file-only keys (states saved before
    # the file input existed still restore)
    a = RoadProfileSource({'duration': 1.0})
    b = RoadProfileSource({'duration': 1.0, 'profile_file': 'ignored.csv',
                           'profile_detrend': 'mean'})
    assert a.get_state() == b.get_state()


@pytest.mark.parametrize('case, match', [
    ('short', r'row 12001 \(line 12003\), the last, is at 700 m: the profile covers 600 m'),
    ('repeat', r'row 41 \(line 43\): distance .* m is not greater than the previous row'),
    ('decrease', r'row 41 \(line 43\): distance 101.9 m is not greater than the previous '
                 r'row.s 101.9'),
    ('nan', r'row 500 \(line 502\): left_m is not finite'),
    ('fields', r'row 3 \(line 5\): expected 3 fields'),
    ('text', r'row 3 \(line 5\): expected numbers'),
    ('header', r'line 2: expected the header'),
])
def test_bad_files_one_error_naming_the_row(profile, tmp_path, case, match):
    path, d, left, right = profile
    lines = path.read_text().splitlines()        # line 1 comment, 2 header, 3.. rows
    if case == 'short':
        bad = path
        kw = {'duration': 40.0}                  # 2.8 m + 666 m > 600 m
    else:
        kw = {}
        if case == 'repeat':
            lines[42] = f'{float(d[39])!r},0.0,0.0'
        elif case == 'decrease':
            lines[42] = f'{float(d[38])!r},0.0,0.0'
        elif case == 'nan':
            lines[501] = f'{float(d[499])!r},nan,0.0'
        elif case == 'fields':
            lines[4] = '1.0,2.0'
        elif case == 'text':
            lines[4] = '1.0,abc,2.0'
        elif case == 'header':
            del lines[1]
        bad = tmp_path / f'{case}.csv'
        bad.write_text('\n'.join(lines) + '\n')
    with pytest.raises(InputFileError, match=match) as info:
        _source(bad, **kw)
    assert str(bad) in str(info.value) and '\n' not in str(info.value)


def test_missing_file_parameter_and_endless_duration(profile):
    with pytest.raises(ParameterError, match='road_profile.profile_file'):
        RoadProfileSource({'input': 'file'})
    with pytest.raises(ParameterError, match='road_profile.duration'):
        _source(profile[0], duration=0.0)


@pytest.mark.slow
def test_cli_bad_file_is_one_line_exit_2(profile, tmp_path, capsys):
    path, d, left, right = profile
    lines = path.read_text().splitlines()
    lines[501] = f'{float(d[499])!r},nan,0.0'
    bad = tmp_path / 'nan.csv'
    bad.write_text('\n'.join(lines) + '\n')
    rc = cli.main(['road', '--input', 'file', '--profile-file', str(bad), '--duration', '2',
                   '--out', str(tmp_path / 'r.csv')])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and 'row 500 (line 502)' in err[0]


@pytest.mark.slow
def test_a_measured_profile_drives_study(profile, tmp_path, capsys):
    path = profile[0]
    out = tmp_path / 'study'
    rc = cli.main(['study', '--set', 'road_profile.input=file', '--set',
                   f'road_profile.profile_file={path}', '--set',
                   'road_profile.profile_detrend=none', '--duration', '3', '--locations',
                   'corner,cg', '--workers', '1', '--out', str(out), '--json',
                   '--no-progress'])
    assert rc == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc['parameters']['road_profile']['input'] == 'file'
    assert {r['placement'] for r in doc['table']} == {'corner', 'cg'}
    assert all(r['damage'] > 0 for r in doc['rows'])
    # the table names the input, not the params file's road class
    assert {r['road_class'] for r in doc['table'] + doc['rows']} == {'file'}
    # the same damage as the offline pipeline fed by the file's road
    from suspension_fatigue.config import load_pipeline_params
    from suspension_fatigue.pipeline import OfflinePipeline
    params = load_pipeline_params(None, ['road_profile.input=file',
                                         f'road_profile.profile_file={path}',
                                         'road_profile.profile_detrend=none',
                                         'mount_force.location=cg'], 3.0)
    src = RoadProfileSource(params['road_profile'])
    blocks = []
    while (b := src.next_block()) is not None:
        blocks.append(b)
    pipe = OfflinePipeline(params, 'road')
    pipe.run(blocks)
    row = next(r for r in doc['rows'] if r['placement'] == 'cg')
    assert row['damage'] == pytest.approx(pipe.fatigue.summary()['damage'], rel=1e-9)


def test_a_measured_profile_drives_run(ros_env, profile, tmp_path, capsys):
    from msg_tools.bag_read import read_bag
    from msg_tools.cdr import decode_float64_multi_array

    path = profile[0]
    out = tmp_path / 'run'
    rc = cli.main(['run', '--set', 'road_profile.input=file', '--set',
                   f'road_profile.profile_file={path}', '--set',
                   'road_profile.profile_detrend=none', '--duration', '2', '--out', str(out),
                   '--json', '--no-progress'])
    assert rc == 0
    doc = json.loads((out / 'summary.json').read_text())
    assert doc['summary']['samples'] == 2000 and doc['summary']['damage'] > 0
    # the recorded road is the file's, under each wheel
    rows = []
    for m in read_bag(out, ['/road/profile']):
        msg = decode_float64_multi_array(m.data)
        n, c = msg.layout.dim[0].size, msg.layout.dim[1].size
        rows.append(np.asarray(msg.data[:n * c]).reshape(n, c))
    recorded = np.vstack(rows)
    assert np.array_equal(recorded, _source(path, duration=2.0).next_block(2000).samples)
    capsys.readouterr()
    assert cli.main(['replay', str(out), '--from', 'road', '--json', '--no-progress']) == 0
    assert json.loads(capsys.readouterr().out)['matches_live_run'] is True


@pytest.mark.parametrize('option, name', [
    (['--seeds', '3'], '--seeds'), (['--road-classes', 'A,B'], '--road-classes'),
    (['--method', 'spectral'], '--method'), (['--method', 'both'], '--method')])
def test_study_options_that_need_a_random_road_are_refused(profile, tmp_path, capsys, option,
                                                           name):
    """A measured profile is one road: seeds, classes and the spectral path are refused."""
    rc = cli.main(['study', '--set', 'road_profile.input=file', '--set',
                   f'road_profile.profile_file={profile[0]}', '--duration', '3',
                   '--locations', 'corner', '--workers', '1', '--out', str(tmp_path / 's'),
                   '--no-progress'] + option)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and name in err[0] and 'road_profile.input file' in err[0]
    assert not (tmp_path / 's').exists()
