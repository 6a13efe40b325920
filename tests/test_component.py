"""The component on its mounts: parameters, locations, quasi-statics, transmissibility,
streaming (tests against closed forms, scipy.signal.lsim and independent kinematics).
"""
import json

import numpy as np
import pytest
import scipy.signal

from msg_tools.blocks import Block
from msg_tools.errors import BlockError, ParameterError, StateError
from suspension_sim.component import (MOUNT_FORCE_SCHEMA, component_model,
                                      component_params_from_dict, default_mount_positions,
                                      static_mount_forces)
from suspension_sim.mounts_stage import BODY_MOTION_CHANNELS, MountForceStage

# An asymmetric layout: 5 mounts, per-mount stiffness, CG off-centre and above the body CG.
ASYM = {
    'location': 'custom', 'location_xyz': [0.9, -0.3, 0.42],
    'component_mass': 7.5, 'component_inertia': [0.11, 0.19, 0.27],
    'component_footprint': [0.5, 0.4],
    'mount_names': ['a', 'b', 'c', 'd', 'e'],
    'mount_positions': [0.22, 0.17, -0.03, 0.2, -0.18, -0.05, -0.21, 0.15, -0.02,
                        -0.19, -0.16, -0.04, 0.0, 0.05, -0.06],
    'mount_stiffness': [9e3, 8e3, 2.1e4, 7e3, 7.5e3, 1.8e4, 8e3, 9e3, 2.4e4, 6e3, 7e3, 1.9e4,
                        5e3, 5e3, 1e4],
    'mount_damping': [20, 18, 40, 15, 16, 35, 18, 20, 45, 14, 15, 38, 10, 10, 20],
    'gravity': 0.0,
}


def _body_block(t, acc, dt):
    """Body-motion block with the accelerations (n, 3) and zeros elsewhere."""
    n = t.size
    vals = np.zeros((n, 9))
    vals[:, 6:] = acc
    return Block.from_columns(t, vals, BODY_MOTION_CHANNELS)


def test_defaults_plate_and_mounts():
    cp = component_params_from_dict({})
    assert cp.mass == pytest.approx(7850 * 0.4 * 0.3 * 0.003, rel=1e-12)
    assert cp.inertia[0, 0] == pytest.approx(cp.mass * (0.3 ** 2 + 0.003 ** 2) / 12)
    np.testing.assert_allclose(cp.mount_offsets, default_mount_positions([0.4, 0.3], 0.003))
    np.testing.assert_allclose(cp.mount_offsets[0], [0.175, 0.125, -0.0015])
    assert cp.mount_names == ('fl', 'fr', 'rl', 'rr')
    # vertical mount frequency in the documented 20-30 Hz band
    f_z = np.sqrt(cp.mount_stiffness[:, 2].sum() / cp.mass) / (2 * np.pi)
    assert 20 < f_z < 30


@pytest.mark.parametrize('location,expected', [
    # front axle 1.15 + overhang 0.85 = front edge 2.0 m; width 1.7; length 4.3; plate 0.4x0.3
    ('corner', [2.0 - 0.2, 0.85 - 0.15]),
    ('front', [2.0 - 0.2, 0.0]),
    ('cg', [0.0, 0.0]),
    ('center', [2.0 - 4.3 / 2, 0.0]),
])
def test_location_presets(location, expected):
    cp = component_params_from_dict({'location': location})
    np.testing.assert_allclose(cp.cg[:2], expected, atol=1e-12)
    # the mounts sit on the mounting surface, attachment_height above the body CG
    np.testing.assert_allclose(cp.mount_points[:, 2], 0.25, atol=1e-12)


def test_outline_follows_vehicle_front_axle():
    cp = component_params_from_dict({'location': 'front'},
                                    {'corner_x': [1.3, 1.3, -1.5, -1.5]})
    assert cp.cg[0] == pytest.approx(1.3 + 0.85 - 0.2)


def test_pad_and_bolt_in_parallel():
    split = component_params_from_dict({'mount_stiffness': [5e3, 5e3, 15e3],
                                        'mount_bolt_stiffness': [2e3, 2e3, 2.5e3],
                                        'mount_damping': [10, 10, 20],
                                        'mount_bolt_damping': [4, 4, 2]})
    whole = component_params_from_dict({})
    np.testing.assert_allclose(split.mount_stiffness, whole.mount_stiffness)
    np.testing.assert_allclose(split.mount_damping, whole.mount_damping)


def test_quasi_static_inertial_force_and_moment():
    """Constant body acceleration and angular acceleration: the mount forces carry exactly the
    component's inertial force m a_c and moment J alpha (a_c from independent kinematics).
    """
    dt = 1e-3
    stage = MountForceStage(ASYM, dt)
    cp = stage.component
    a_heave, a_pitch, a_roll = 2.0, 0.7, -1.3
    t = np.arange(6000) * dt
    out = stage.process(_body_block(t, np.tile([a_heave, a_pitch, a_roll], (t.size, 1)), dt))
    F = out.values[-1].reshape(-1, 3)
    alpha = np.array([a_roll, a_pitch, 0.0])              # rotation vector rates about x, y, z
    a_c = np.array([0.0, 0.0, a_heave]) + np.cross(alpha, cp.cg)
    m_force = cp.mass * a_c
    m_moment = cp.inertia @ alpha
    np.testing.assert_allclose(F.sum(axis=0), m_force, rtol=1e-9,
                               atol=1e-9 * np.abs(m_force).max())
    moment = np.cross(cp.mount_offsets, F).sum(axis=0)
    np.testing.assert_allclose(moment, m_moment, rtol=1e-9, atol=1e-9 * np.abs(m_moment).max())
    # the DC gain of the model gives the same
    model = component_model(cp)
    dc = -model.C @ np.linalg.solve(model.A, model.B) @ np.array([a_heave, a_pitch, a_roll])
    np.testing.assert_allclose(dc.reshape(-1, 3).sum(axis=0), m_force, rtol=1e-12,
                               atol=1e-12 * np.abs(m_force).max())


def test_static_preload_carries_the_weight():
    cp = component_params_from_dict(dict(ASYM, gravity=9.81))
    F = static_mount_forces(cp)
    np.testing.assert_allclose(F.sum(axis=0), [0, 0, cp.mass * 9.81], atol=1e-10)
    np.testing.assert_allclose(np.cross(cp.mount_offsets, F).sum(axis=0), 0, atol=1e-10)
    stage = MountForceStage(dict(ASYM, gravity=9.81), 1e-3)
    out = stage.process(_body_block(np.arange(3) * 1e-3, np.zeros((3, 3)), 1e-3))
    np.testing.assert_allclose(out.values, np.tile(F.reshape(-1), (3, 1)), atol=1e-12)


def _single_axis_params(kx, kz, cx, cz, h=0.3):
    # four equal mounts in the plane of the CG (z offset 0): x and z decouple from rotations
    return {'location': 'custom', 'location_xyz': [0.0, 0.0, h], 'gravity': 0.0,
            'mount_positions': [0.15, 0.1, 0.0, 0.15, -0.1, 0.0, -0.15, 0.1, 0.0,
                                -0.15, -0.1, 0.0],
            'mount_stiffness': [kx, kx, kz], 'mount_damping': [cx, cx, cz]}


def _closed_form_transmissibility(f, m, k, c):
    """Base excitation: force on the mass / (m * base acceleration) = (k + j w c) /
    (k - m w^2 + j w c); its modulus is the textbook sqrt(1 + (2 zeta r)^2) /
    sqrt((1 - r^2)^2 + (2 zeta r)^2).
    """
    w = 2 * np.pi * f
    return (k + 1j * w * c) / (k - m * w ** 2 + 1j * w * c)


def test_single_axis_transmissibility_closed_form():
    f = np.logspace(-1, 2, 200)
    kx, kz, cx, cz, h = 6e3, 1.6e4, 12.0, 25.0, 0.3
    cp = component_params_from_dict(_single_axis_params(kx, kz, cx, cz, h))
    model = component_model(cp)
    H = model.frequency_response(f)                # (k, 12 outputs, 3 inputs)
    # vertical: heave acceleration -> sum of fz
    Tz = H[:, 2::3, 0].sum(axis=1) / cp.mass
    ref_z = _closed_form_transmissibility(f, cp.mass, 4 * kz, 4 * cz)
    np.testing.assert_allclose(Tz, ref_z, rtol=1e-6)
    r = f / (np.sqrt(4 * kz / cp.mass) / (2 * np.pi))
    zeta = 4 * cz / (2 * np.sqrt(4 * kz * cp.mass))
    textbook = np.sqrt(1 + (2 * zeta * r) ** 2) / np.sqrt((1 - r ** 2) ** 2 + (2 * zeta * r) ** 2)
    np.testing.assert_allclose(np.abs(Tz), textbook, rtol=1e-6)
    # fore-aft through the lever arm: pitch acceleration alpha moves the CG by h * alpha in x
    Tx = H[:, 0::3, 1].sum(axis=1) / (cp.mass * h)
    np.testing.assert_allclose(Tx, _closed_form_transmissibility(f, cp.mass, 4 * kx, 4 * cx),
                               rtol=1e-6)


def test_stage_equals_scipy_lsim():
    dt = 1e-3
    rng = np.random.default_rng(3)
    n = 1500
    acc = rng.normal(size=(n, 3)) * [3.0, 1.0, 1.5]
    t = np.arange(n) * dt
    stage = MountForceStage(ASYM, dt)
    ours = stage.process(_body_block(t, acc, dt)).values
    m = stage.model
    u = np.hstack([acc, np.zeros((n, 2))])          # pitch, roll (gravity tilt) zero here
    _, ref, _ = scipy.signal.lsim((m.A, m.B, m.C, m.D), u, t)   # linear interpolation = FOH
    np.testing.assert_allclose(ours, ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())


def test_block_split_invariance_with_state_roundtrip():
    dt = 1e-3
    rng = np.random.default_rng(7)
    n = 1000
    t = np.arange(n) * dt
    acc = rng.normal(size=(n, 3))
    whole = MountForceStage({}, dt).process(_body_block(t, acc, dt)).values
    cuts = np.sort(rng.choice(np.arange(1, n), size=12, replace=False))
    stage = MountForceStage({}, dt)
    parts = []
    for lo, hi in zip(np.r_[0, cuts], np.r_[cuts, n]):
        parts.append(stage.process(_body_block(t[lo:hi], acc[lo:hi], dt)).values)
        state = json.loads(json.dumps(stage.get_state()))
        stage = MountForceStage({}, dt)           # a fresh stage restored from the state
        stage.set_state(state)
    np.testing.assert_allclose(np.vstack(parts), whole, rtol=0, atol=1e-12 * np.abs(whole).max())
    single = MountForceStage({}, dt)
    one = np.vstack([single.process(_body_block(t[i:i + 1], acc[i:i + 1], dt)).values
                     for i in range(50)])
    np.testing.assert_allclose(one, whole[:50], atol=1e-12 * np.abs(whole).max())


def test_output_channels_and_bad_blocks():
    stage = MountForceStage({}, 1e-3)
    assert stage.input_channels == ('t', 'heave', 'pitch', 'roll', 'heave_rate', 'pitch_rate',
                                    'roll_rate', 'heave_acc', 'pitch_acc', 'roll_acc')
    assert stage.output_channels[:4] == ('t', 'fx_fl', 'fy_fl', 'fz_fl')
    assert len(stage.output_channels) == 13
    bad = Block.from_columns(np.arange(3) * 1e-3, np.zeros((3, 2)), ('t', 'heave', 'pitch'))
    with pytest.raises(BlockError, match='channels'):
        stage.process(bad)
    with pytest.raises(BlockError, match='time step'):
        stage.process(_body_block(np.arange(3) * 2e-3, np.zeros((3, 3)), 2e-3))
    with pytest.raises(StateError, match='MountForceStage'):
        stage.set_state({'kind': 'other'})
    with pytest.raises(ParameterError, match='mount_force.dt'):
        MountForceStage({}, 0.0)


@pytest.mark.parametrize('override,key', [
    ({'mount_positions': [0.1, 0.1, 0, -0.1, 0.1, 0], 'mount_names': ['a', 'b']},
     'mount_force.mount_positions'),                               # N < 3
    ({'mount_stiffness': [7e3, -7e3, 1e4]}, 'mount_force.mount_stiffness'),   # negative
    ({'mount_stiffness': [7e3, 7e3, 1e4, 1.0]}, 'mount_force.mount_stiffness'),  # length
    ({'component_footprint': [0.4, 0.3, 0.1]}, 'mount_force.component_footprint'),
    ({'mount_damping': [1.0, 2.0]}, 'mount_force.mount_damping'),
    ({'mount_positions': [0.1, 0.1, 0.0, 0.1]}, 'mount_force.mount_positions'),
    ({'location': 'custom', 'location_xyz': [2.0, 0.0, 0.3]}, 'mount_force.location'),
    ({'location': 'corner', 'body_width': 0.2}, 'mount_force.location'),
    ({'location': 'roof'}, 'mount_force.location'),
    ({'mount_names': ['fl', 'fr', 'rl']}, 'mount_force.mount_names'),
    ({'component_mass': -1.0}, 'mount_force.component_mass'),
    ({'component_inertia': [1.0, 1.0, 5.0]}, 'mount_force.component_inertia'),
    ({'mount_stiffness': [0.0, 0.0, 1e4]}, 'mount_force.mount_stiffness'),   # x free
    ({'mount_positions': [0.1, 0.0, 0.0, 0.0, 0.0, 0.0, -0.1, 0.0, 0.0],
      'mount_names': ['a', 'b', 'c']}, 'mount_force.mount_stiffness'),     # collinear
    ({'mount_positions': [0.3, 0.1, 0.0, 0.1, -0.1, 0.0, -0.1, 0.1, 0.0],
      'mount_names': ['a', 'b', 'c']}, 'mount_force.mount_positions'),     # off the plate
    ({'stiffness': 1.0}, 'mount_force.stiffness'),                         # unknown key
])
def test_bad_parameters_name_the_key(override, key):
    with pytest.raises(ParameterError, match=key.replace('.', r'\.')):
        component_params_from_dict(override)


def test_schema_documents_every_key():
    table = MOUNT_FORCE_SCHEMA.markdown()
    for name in ('location', 'location_xyz', 'component_mass', 'component_inertia',
                 'component_footprint', 'component_thickness', 'mount_positions',
                 'mount_stiffness', 'mount_damping', 'mount_names', 'body_length',
                 'body_width', 'body_front_overhang', 'attachment_height', 'dt'):
        assert f'`{name}`' in table


def test_config_section_is_the_schema_defaults():
    from pathlib import Path
    from msg_tools.params import load_params_file
    tree = load_params_file(Path(__file__).resolve().parents[1] / 'config' /
                            'thesis_vehicle.yaml')
    assert MOUNT_FORCE_SCHEMA.validate(tree['mount_force']) == MOUNT_FORCE_SCHEMA.validate({})


@pytest.mark.parametrize('location', ['cg', 'corner'])
def test_gravity_tilt_static_pitch_and_roll(location):
    """A static front-up body pitch of 2 degrees: the mounts hold the component against the
    rearward component of gravity in the body frame, sum of fx = m g sin(2 deg) (forward,
    ISO 8855 x forward); a static left-up roll of 2 degrees: sum of fy = m g sin(2 deg)
    (leftward); the vertical sum stays the weight (to second order).
    """
    dt, n = 1e-3, 2000
    stage = MountForceStage({'location': location}, dt)
    cp = stage.component
    ang = np.deg2rad(2.0)
    weight = cp.mass * cp.gravity
    for col, axis, value in ((2, 0, -ang), (3, 1, ang)):
        stage.reset()
        vals = np.zeros((n, 9))
        vals[:, col - 1] = value                     # pitch (col 2) or roll (col 3)
        body = Block.from_columns(np.arange(n) * dt, vals, BODY_MOTION_CHANNELS)
        F = stage.process(body).values
        total = F[:, axis::3].sum(axis=1)
        assert total.mean() == pytest.approx(weight * np.sin(ang), rel=1e-2)
        # the stream starts at the tilted rest state: constant to rounding
        assert np.ptp(total) < 1e-9 * weight
        assert F[:, 2::3].sum(axis=1).mean() == pytest.approx(weight, rel=1e-3)


def test_pitch_and_roll_drive_the_stage_and_are_checked():
    dt, n = 1e-3, 20
    vals = np.zeros((n, 9))
    vals[5, 1] = np.nan                                  # pitch
    with pytest.raises(BlockError, match="'pitch' at sample 5"):
        MountForceStage({}, dt).process(Block.from_columns(np.arange(n) * dt, vals,
                                                           BODY_MOTION_CHANNELS))
