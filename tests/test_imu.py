"""IMU to the component (suspension_sim.imu, replay --imu-topic / --imu-csv): frames against
scipy's rotations, gravity and bias at rest and on a slope (closed form), the kinematics and
the filters against a closed-form rigid-body motion, rates 100 Hz to 4 kHz (aliases), the yaw
band (a closed-form yaw), gaps, bad samples, any block split; and the acceptance: a synthetic
IMU of a simulated run (a 0.0035 deg/s/sqrt(Hz) gyro, VN-100 class) through bags written by
rosbags (MCAP, SQLite3, ROS 1) and a CSV gives the run's mount forces and S_eq.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from imu_synth import (G, rpy_matrix, simulated_run, synthetic_imu, write_csv, write_rosbag1,
                       write_rosbag2)
from msg_tools.blocks import Block
from msg_tools.errors import InputFileError, ParameterError
from suspension_sim.imu import (IMU_MOTION_SCHEMA, ImuMotionStage, quaternion_matrix,
                                read_imu_csv, rotation_rpy)

DT = 0.001


def _stage(**kw):
    cg = kw.pop('component_cg', None)
    return ImuMotionStage({'dt': DT, **kw}, component_cg=cg)


def _run(stage, t, f, w, q=None, qv=None, chunk=None):
    n = len(t)
    chunk = chunk or n
    blocks = []
    for i in range(0, n, chunk):
        s = slice(i, i + chunk)
        blocks += stage.process(t[s], f[s], w[s], None if q is None else q[s],
                                None if qv is None else qv[s])
    return Block.concatenate(blocks + stage.flush())


def test_frames_match_scipy_rotations():
    from scipy.spatial.transform import Rotation
    rng = np.random.default_rng(3)
    for rpy in rng.uniform(-3, 3, (5, 3)):
        ref = Rotation.from_euler('ZYX', rpy[::-1]).as_matrix()
        np.testing.assert_allclose(rotation_rpy(*rpy), ref, atol=1e-14)
        np.testing.assert_allclose(rpy_matrix(*rpy), ref, atol=1e-14)
    q = rng.normal(size=(6, 4))
    np.testing.assert_allclose(quaternion_matrix(q), Rotation.from_quat(q).as_matrix(),
                               atol=1e-14)


def _at_rest(n=800, rate=400.0, f_s=(0.0, 0.0, G), w_s=(0.0, 0.0, 0.0)):
    t = np.arange(n) / rate
    return t, np.tile(f_s, (n, 1)), np.tile(w_s, (n, 1))


def test_level_rest_with_bias_gives_no_motion():
    """A sensor mounted upside down and turned (roll pi, yaw pi/2), with a constant bias, on a
    level body at rest: the bias is removed with gravity, the stream is zero.
    """
    rpy = (math.pi, 0.0, math.pi / 2)
    bias = np.array([0.05, -0.04, 0.08])
    f_s = rpy_matrix(*rpy).T @ np.array([0.0, 0.0, G]) + bias
    w_s = np.array([0.002, -0.003, 0.001])
    t, f, w = _at_rest(f_s=f_s, w_s=w_s)
    st = _stage(imu_orientation=list(rpy))
    out = _run(st, t, f, w)
    rep = st.report()
    assert rep['gravity_reference'] == 'level' and rep['at_rest']
    np.testing.assert_allclose(rep['bias_m_s2'], rpy_matrix(*rpy) @ bias, atol=1e-12)
    for c in ('heave_acc', 'pitch', 'roll', 'pitch_acc', 'roll_acc', 'heave'):
        assert np.abs(out.column(c)).max() < 1e-12, c
    w_b = rpy_matrix(*rpy) @ w_s                           # (-0.003, 0.002, -0.001)
    np.testing.assert_allclose(out.column('pitch_rate'), w_b[1], atol=1e-12)
    np.testing.assert_allclose(out.column('roll_rate'), w_b[0], atol=1e-12)
    np.testing.assert_allclose(np.diff(out.t), DT, rtol=1e-9)


def test_orientation_keeps_a_slope_that_the_level_reference_removes():
    """Parked nose-up on a 3 deg slope: with a valid orientation (an AHRS) the stream carries
    the tilt, pitch = -sin(3 deg) (ISO 8855: nose-down positive); without it the slope is
    taken as bias (the level reference) and removed.
    """
    theta = -math.radians(3.0)
    R_wb = rpy_matrix(0.0, theta, 0.4)                      # any heading
    f_body = R_wb.T @ np.array([0.0, 0.0, G])
    t, f, w = _at_rest(f_s=f_body)
    from scipy.spatial.transform import Rotation
    q = np.tile(Rotation.from_matrix(R_wb).as_quat(), (len(t), 1))
    st = _stage()
    out = _run(st, t, f, w, q, np.ones(len(t), bool))
    assert st.report()['gravity_reference'] == 'orientation'
    np.testing.assert_allclose(out.column('pitch'), math.sin(theta), rtol=1e-12)
    np.testing.assert_allclose(out.column('heave_acc'), G * math.cos(theta) - G, atol=1e-12)
    st2 = _stage()
    out2 = _run(st2, t, f, w, q, np.zeros(len(t), bool))      # covariance[0] = -1
    assert st2.report()['gravity_reference'] == 'level'
    assert np.abs(out2.column('pitch')).max() < 1e-12


def _oscillation(rate, T=4.0, f0=3.0, amp=0.02, r_imu=(0.8, -0.3, 0.4), jitter=0.2, seed=0):
    """A body pitching and rolling harmonically about its CG (exact rigid-body kinematics):
    IMU samples at r_imu and the closed-form motion (after a 1.5 s rest).
    """
    rng = np.random.default_rng(seed)
    n = int(T * rate)
    t = np.arange(n) / rate + rng.uniform(-jitter, jitter, n) / rate
    t[0] = 0.0
    t0 = 1.5
    s = np.clip(t - t0, 0.0, None)
    wn = 2 * math.pi * f0
    ramp = 1 - np.exp(-(s / 0.3) ** 2)                      # smooth start
    th = amp * ramp * np.sin(wn * s)                        # pitch angle (about y)
    # derivatives of theta (numerically exact enough: analytic for the product)
    dramp = (2 * s / 0.09) * np.exp(-(s / 0.3) ** 2)
    ddramp = (2 / 0.09 - 4 * s ** 2 / 0.09 ** 2) * np.exp(-(s / 0.3) ** 2) * (s > 0)
    thd = amp * (dramp * np.sin(wn * s) + ramp * wn * np.cos(wn * s))
    thdd = amp * (ddramp * np.sin(wn * s) + 2 * dramp * wn * np.cos(wn * s)
                  - ramp * wn ** 2 * np.sin(wn * s))
    r = np.asarray(r_imu)
    w = np.column_stack([0 * t, thd, 0 * t])
    al = np.column_stack([0 * t, thdd, 0 * t])
    up = np.column_stack([-np.sin(th), 0 * t, np.cos(th)])
    f = G * up + np.cross(al, r) + np.cross(w, np.cross(w, r))
    truth = {'t': t, 'pitch': np.sin(th), 'pitch_rate': thd, 'pitch_acc': thdd,
             'heave_acc': G * (np.cos(th) - 1)}
    return t, f, w, truth


@pytest.mark.parametrize('rate', [100.0, 400.0, 1000.0,
                                  pytest.param(4000.0, marks=pytest.mark.slow)])
def test_kinematics_and_resampling_closed_form(rate):
    """Exact rigid-body motion (3 Hz pitch, centripetal terms included) sampled with jitter at
    100 Hz .. 4 kHz: the stream at the body CG matches the closed form (alpha from the
    differentiator, the FIR's delay compensated).
    """
    t, f, w, truth = _oscillation(rate)
    st = _stage(imu_position=[0.8, -0.3, 0.4], reference_point=[0.0, 0.0, 0.0])
    out = _run(st, t, f, w, chunk=97)
    tt = out.t
    moving = tt > 1.5
    for c, tol in (('pitch', 1e-2), ('pitch_rate', 5e-3), ('pitch_acc', 5e-3)):
        ref = np.interp(tt, truth['t'], truth[c])[moving]
        err = np.sqrt(((out.column(c)[moving] - ref) ** 2).mean() / (ref ** 2).mean())
        assert err < tol, (c, rate, err)
    ref = np.interp(tt, truth['t'], truth['heave_acc'])
    assert np.sqrt(((out.column('heave_acc') - ref) ** 2).mean()) < 5e-3     # m/s^2
    assert st.report()['gaps'] == 0


def _yaw(rate, f0, T=4.0, amp=0.05, r_imu=(0.8, -0.3, 0.4), jitter=0.2, seed=2):
    """A level body yawing harmonically about its CG (exact kinematics, after a 1.5 s rest):
    IMU samples at ``r_imu`` (tangential and centripetal acceleration) and the yaw
    acceleration ``psi''`` [rad/s^2].
    """
    rng = np.random.default_rng(seed)
    n = int(T * rate)
    t = np.arange(n) / rate + rng.uniform(-jitter, jitter, n) / rate
    t[0] = 0.0
    s = np.clip(t - 1.5, 0.0, None)
    wn = 2 * math.pi * f0
    e = np.exp(-(s / 0.3) ** 2)
    ramp, dramp = 1 - e, (2 * s / 0.09) * e
    ddramp = (2 / 0.09 - 4 * s ** 2 / 0.09 ** 2) * e * (s > 0)
    psid = amp * (dramp * np.sin(wn * s) + ramp * wn * np.cos(wn * s))
    psidd = amp * (ddramp * np.sin(wn * s) + 2 * dramp * wn * np.cos(wn * s)
                   - ramp * wn ** 2 * np.sin(wn * s))
    r = np.asarray(r_imu)
    w = np.column_stack([0 * t, 0 * t, psid])
    al = np.column_stack([0 * t, 0 * t, psidd])
    f = np.array([0.0, 0.0, G]) + np.cross(al, r) + np.cross(w, np.cross(w, r))
    return t, f, w, psidd


def test_yaw_band_keeps_slow_yaw_and_removes_fast_yaw():
    """The yaw acceleration's own band (yaw_rate_cutoff_hz, 5 Hz; stop band from 15 Hz): a
    1.5 Hz yaw about the CG seen by an IMU 0.94 m away is carried to the CG (the tangential
    and centripetal acceleration removed: pitch and roll there within 1 % of the IMU's
    horizontal specific force over g); a 20 Hz yaw vibration at the IMU carried 0.5 m away
    is attenuated to below 1e-3 (60 dB) of alpha_z |d| / g.
    """
    t, f, w, _ = _yaw(400.0, 1.5)
    st = _stage(imu_position=[0.8, -0.3, 0.4], reference_point=[0.0, 0.0, 0.0])
    out = _run(st, t, f, w, chunk=97)
    rep = st.report()
    assert rep['yaw_passband_hz'] == 5.0 and rep['yaw_stopband_hz'] == 15.0
    moving = out.t > 1.5
    seen = np.sqrt((f[t > 1.5, :2] ** 2).sum(axis=1).mean()) / G
    resid = np.sqrt((out.column('pitch')[moving] ** 2 + out.column('roll')[moving] ** 2).mean())
    assert resid < 0.01 * seen, (resid, seen)
    t, f, w, psidd = _yaw(400.0, 20.0, amp=1e-3, r_imu=(0.0, 0.0, 0.0))
    out = _run(_stage(reference_point=[0.5, 0.0, 0.0]), t, f, w)
    roll = np.abs(out.column('roll')[out.t > 2.0]).max()
    assert roll < 1e-3 * 0.5 * np.abs(psidd).max() / G, roll
    # without the band (0: the rate's 50 Hz band) the 20 Hz yaw passes
    out = _run(_stage(reference_point=[0.5, 0.0, 0.0], yaw_rate_cutoff_hz=0.0), t, f, w)
    assert np.abs(out.column('roll')[out.t > 2.0]).max() > 0.9 * 0.5 * np.abs(psidd).max() / G


def test_aliases_of_a_fast_imu_are_filtered():
    """A 4 kHz IMU with a 700 Hz vibration (above the 500 Hz output Nyquist): attenuated by the
    anti-alias FIR to below 1e-3 (60 dB); a 50 Hz one passes within 0.2 %.
    """
    rate = 4000.0
    t = np.arange(int(2.5 * rate)) / rate
    for f0, lo, hi in ((700.0, 0.0, 1e-3), (50.0, 0.998, 1.002)):
        fz = G + np.where(t > 1.2, np.sin(2 * math.pi * f0 * t), 0.0)
        f = np.column_stack([0 * t, 0 * t, fz])
        out = _run(_stage(imu_rate_hz=rate), t, f, np.zeros((t.size, 3)))
        a = np.abs(out.column('heave_acc')[out.t > 1.5]).max()
        assert lo <= a <= hi, (f0, a)


def test_gaps_and_bad_samples_reported_and_bridged():
    t, f, w, _ = _oscillation(400.0, T=3.0)
    keep = ~((t > 2.0) & (t < 2.1))                         # 0.1 s lost
    t2, f2, w2 = t[keep].copy(), f[keep].copy(), w[keep].copy()
    f2[100, 1] = np.nan                                     # a non-finite sample
    t2[200] = t2[199]                                       # a stamp not after the previous
    st = _stage()
    out = _run(st, t2, f2, w2, chunk=50)
    rep = st.report()
    assert rep['gaps'] == 1 and 0.1 <= rep['longest_gap_s'] <= 0.11
    assert rep['dropped_nonfinite'] == 1 and rep['dropped_out_of_order'] == 1
    assert np.isfinite(out.samples).all()
    np.testing.assert_allclose(np.diff(out.t), DT, rtol=1e-9)


@pytest.mark.slow
def test_any_split_and_state_roundtrip_give_the_same_stream():
    p, body = simulated_run(1.5, rest=1.2)
    t, f, w = synthetic_imu(body, (1.5, 0.3, 0.25), (math.pi, 0.0, math.pi / 2))
    kw = dict(imu_position=[1.5, 0.3, 0.25], imu_orientation=[math.pi, 0.0, math.pi / 2],
              component_cg=[1.8, 0.7, 0.2515], block_size=64)
    whole = _run(_stage(**kw), t, f, w)
    rng = np.random.default_rng(5)
    cuts = np.sort(rng.choice(np.arange(1, len(t)), 40, replace=False))
    st = _stage(**kw)
    blocks = []
    for a, b in zip(np.r_[0, cuts], np.r_[cuts, len(t)]):
        blocks += st.process(t[a:b], f[a:b], w[a:b])
        if a % 3 == 0:                                      # JSON round trip of the state
            fresh = _stage(**kw)
            fresh.set_state(json.loads(json.dumps(st.get_state())))
            st = fresh
    got = Block.concatenate(blocks + st.flush())
    assert got.channels == whole.channels and got.n == whole.n
    np.testing.assert_allclose(got.samples, whole.samples, rtol=0, atol=1e-12)
    assert all(b.n == 64 for b in blocks)
    assert all(int(round(b.t[0] / DT)) % 64 == 0 for b in blocks)


def test_schema_and_csv_errors_name_the_row(tmp_path):
    with pytest.raises(ParameterError, match=r'imu_motion\.imu_position'):
        IMU_MOTION_SCHEMA.validate({'imu_position': [1.0, 2.0]})
    good = 't,ax,ay,az,wx,wy,wz\n0,0,0,9.8,0,0,0\n0.0025,0,0,9.8,0,0,0\n'
    (tmp_path / 'a.csv').write_text(good + '0.005,0,0,nan,0,0,0\n')
    with pytest.raises(InputFileError, match='row 4: a value is not finite'):
        read_imu_csv(tmp_path / 'a.csv')
    (tmp_path / 'b.csv').write_text(good + '0.0025,0,0,9.8,0,0,0\n')
    with pytest.raises(InputFileError, match='row 4: time 0.0025 s is not after'):
        read_imu_csv(tmp_path / 'b.csv')
    (tmp_path / 'c.csv').write_text(good + '0.005,0,0,x,0,0,0\n')
    with pytest.raises(InputFileError, match='row 4: expected 7 numbers'):
        read_imu_csv(tmp_path / 'c.csv')
    (tmp_path / 'd.csv').write_text('t,ax,ay,az,wx,wy\n0,0,0,9.8,0,0\n')
    with pytest.raises(InputFileError, match='row 1: .* lacks column'):
        read_imu_csv(tmp_path / 'd.csv')


# --- acceptance: a synthetic IMU on a simulated run ------------------------------------------

@pytest.fixture(scope='module')
def acceptance(tmp_path_factory):
    """The simulated run (2 s at rest, 8 s of class D road at 60 km/h, corner location), its
    mount forces and S_eq, and a 400 Hz jittered, noisy, biased IMU 0.5 m from the component
    (mounted upside down and turned 90 deg), written as rosbag2 MCAP and SQLite3 bags and a
    ROS 1 bag (rosbags' writers) and a CSV.
    """
    from suspension_fatigue.pipeline import OfflinePipeline
    from suspension_fatigue.replay import imu_params
    from suspension_sim.component import component_params_from_dict
    duration = 8.0
    p, body = simulated_run(duration, rest=2.0)
    ref = OfflinePipeline(p, start='body_motion', keep=('mount_forces',)).run(
        Block(body.channels, body.samples[i:i + 1000]) for i in range(0, body.n, 1000))
    cg = component_params_from_dict(p['mount_force'], p['vehicle_sim']).cg
    r_imu = [float(v) for v in cg + np.array([-0.3, -0.4, 0.0])]      # 0.5 m away
    rpy = (math.pi, 0.0, math.pi / 2)
    t, f, w = synthetic_imu(body, r_imu, rpy, rate=400.0, jitter=0.1, seed=7)
    d = tmp_path_factory.mktemp('imu')
    sources = {
        'mcap': {'bag': write_rosbag2(d / 'mcap', t, f, w, 'mcap'), 'topic': '/imu/data'},
        'sqlite3': {'bag': write_rosbag2(d / 'sqlite3', t, f, w, 'sqlite3'),
                    'topic': 'imu/data'},
        'ros1': {'bag': write_rosbag1(d / 'imu.bag', t, f, w), 'topic': '/imu/data'},
        'csv': {'csv': write_csv(d / 'imu.csv', t, f, w)},
    }
    sets = [f'road_profile.duration={duration}',
            'imu_motion.imu_position=[{},{},{}]'.format(*r_imu),
            'imu_motion.imu_orientation=[{},{},{}]'.format(*rpy)]
    return {'params': imu_params(None, sets), 'sets': sets, 'ref': ref, 'sources': sources,
            'n_imu': len(t)}


def _forces_error(result, ref, latency):
    F = Block.concatenate(result.blocks['mount_forces'])
    R = Block.concatenate(ref.blocks['mount_forces'])
    np.testing.assert_allclose(F.t, R.t[:F.n], rtol=0, atol=1e-9)
    A, B = F.values, R.values[:F.n]
    # the tail not produced: the stage's latency (FIRs, alpha, 2 IMU steps) only
    assert R.n - F.n <= math.ceil(latency / DT) + 3, (R.n - F.n, latency)
    return np.sqrt(((A - B) ** 2).mean(axis=0)) / np.sqrt((B ** 2).mean(axis=0))


@pytest.mark.slow
@pytest.mark.parametrize('kind', ['mcap', 'sqlite3', 'ros1', 'csv'])
def test_synthetic_imu_gives_the_simulated_forces_and_s_eq(acceptance, kind):
    from suspension_fatigue.replay import replay_imu
    result, report = replay_imu(acceptance['params'], keep=('mount_forces',),
                                **acceptance['sources'][kind])
    err = _forces_error(result, acceptance['ref'], report['latency_s'])
    s_ref = acceptance['ref'].summary['equivalent_amplitude_mpa']
    s_imu = result.summary['equivalent_amplitude_mpa']
    print(f'{kind}: rms error per channel max {err.max():.4f} {np.round(err[:3], 4)}, '
          f'S_eq {s_imu:.6g} vs {s_ref:.6g} ({s_imu / s_ref - 1:+.4f})')
    assert err.max() < 0.03
    assert abs(s_imu / s_ref - 1) < 0.03
    assert report['samples_in'] == acceptance['n_imu'] and report['gaps'] == 0
    assert report['at_rest'] and report['gravity_reference'] == 'level'


@pytest.mark.slow
def test_replay_cli_imu_topic_json_is_a_replay_summary(acceptance, capsys):
    from suspension_fatigue.cli import main
    src = acceptance['sources']['mcap']
    args = ['replay', str(src['bag']), '--imu-topic', src['topic'], '--json',
            '--no-progress']
    for s in acceptance['sets']:
        args += ['--set', s]
    assert main(args) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc['from'] == 'imu' and doc['imu']['samples_in'] == acceptance['n_imu']
    assert set(acceptance['ref'].summary) <= set(doc['summary'])
    assert main([a for a in args if a != '--json']) == 0       # the text summary
    text = capsys.readouterr().out
    assert f"replay from imu_topic {src['topic']}" in text
    assert f"IMU: {acceptance['n_imu']} samples" in text
    assert main(['replay', '--imu-csv', str(src['bag'] / 'nothing.csv'), '--no-progress']) == 2
    assert 'nothing.csv' in capsys.readouterr().err
