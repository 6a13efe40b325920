"""Bond-graph vehicle models against independently derived equations of motion."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.optimize import linear_sum_assignment

from msg_tools.errors import ParameterError
from suspension_sim.vehicle import (BODY_OUTPUTS, MODELS, build_full_car_with_component,
                                    build_vehicle_model, validate_vehicle_params)

import reference_models as ref

SEAT = dict(seat_mass=80.0, seat_stiffness=25000.0, seat_damping=900.0, seat_x=0.2,
            seat_y=0.35)
BODY = [name for name, _ in BODY_OUTPUTS]


def _params(model, **kw):
    p = {'model': model}
    if model == 'full_car_seat':
        p.update(SEAT)
    p.update(kw)
    return validate_vehicle_params(p)


def _match_eigenvalues(bg, rf):
    """Max relative distance between the eigenvalues of the bond graph (with its zero
    eigenvalue removed where it has one more state) and the reference.
    """
    lb, lr = np.linalg.eigvals(bg), np.linalg.eigvals(rf)
    scale = np.abs(lr).max()
    extra = len(lb) - len(lr)
    if extra:
        zero = np.argsort(np.abs(lb))[:extra]
        assert np.abs(lb[zero]).max() < 1e-9 * scale     # the warp integrator
        lb = np.delete(lb, zero)
    cost = np.abs(lb[:, None] - lr[None, :])
    i, j = linear_sum_assignment(cost)
    return (cost[i, j] / np.abs(lr[j])).max()


def _frequency_error(model, A, B, C, D, n_corners):
    """Relative FRF difference of the body outputs for a consistent road z(t), z'(t)."""
    f = np.array([0.1, 0.7, 1.3, 2.0, 5.0, 9.0, 15.0, 40.0])
    sel = model.select_outputs(BODY)
    Hb = sel.frequency_response(f)                      # (k, 9, 2 n): inputs z then zd
    eye = np.eye(A.shape[0])
    err = 0.0
    for i, fi in enumerate(f):
        s = 2j * np.pi * fi
        Hr = C @ np.linalg.solve(s * eye - A, B) + D
        hb = Hb[i][:, :n_corners] + s * Hb[i][:, n_corners:]
        hr = Hr[:, :n_corners] + s * Hr[:, n_corners:]
        for row in range(9):
            scale = np.abs(hr[row]).max()
            if scale == 0:
                assert np.abs(hb[row]).max() == 0
                continue
            err = max(err, np.abs(hb[row] - hr[row]).max() / scale)
    return err


@pytest.mark.parametrize('model', MODELS)
def test_thesis_parameters_match_reference(model):
    p = _params(model)
    bg = build_vehicle_model(p)
    A, B, C, D = ref.from_params(p)
    assert _match_eigenvalues(bg.A, A) < 1e-9
    assert _frequency_error(bg, A, B, C, D, bg.n_inputs // 2) < 1e-9


def test_state_counts_and_zero_eigenvalue():
    counts = {m: build_vehicle_model(_params(m)).n_states for m in MODELS}
    assert counts == {'quarter_car': 4, 'half_car': 8, 'full_car': 15, 'full_car_seat': 17}
    lam = np.linalg.eigvals(build_vehicle_model(_params('full_car')).A)
    assert np.sum(np.abs(lam) < 1e-9 * np.abs(lam).max()) == 1


pos = st.floats(0.5, 2.0)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(model=st.sampled_from(MODELS), scale=st.lists(pos, min_size=12, max_size=12),
       ct=st.floats(0.0, 300.0), xf=st.floats(0.8, 1.6), xr=st.floats(-1.9, -1.0),
       yl=st.floats(0.4, 0.9))
def test_random_parameters_match_reference(model, scale, ct, xf, xr, yl):
    d = validate_vehicle_params({})
    s = iter(scale)
    p = _params(model,
                body_mass=d['body_mass'] * next(s),
                body_roll_inertia=d['body_roll_inertia'] * next(s),
                body_pitch_inertia=d['body_pitch_inertia'] * next(s),
                spring_stiffness=[v * next(s) for v in d['spring_stiffness'][:2]] * 2,
                damping=[d['damping'][0] * next(s), d['damping'][1] * next(s),
                         d['damping'][2] * next(s), d['damping'][3]],
                unsprung_mass=[v * next(s) for v in d['unsprung_mass'][:2]] * 2,
                tire_stiffness=[2e5 * next(s)] * 4,
                tire_damping=[ct, ct * 0.5, ct, 0.0],
                corner_x=[xf, xf * 1.05, xr, xr * 0.95], corner_y=[yl, -yl * 0.9, yl, -yl])
    bg = build_vehicle_model(p)
    A, B, C, D = ref.from_params(p)
    assert _match_eigenvalues(bg.A, A) < 1e-9
    # Random parameters make (sI - A) less well conditioned than the thesis' (entries up to
    # ~4e4, 40 Hz): both FRFs carry rounding of ~cond * eps, seen at 1.05e-9 (hypothesis, a
    # half car); 1e-8 still separates rounding from any modelling difference (>= 1e-3).
    assert _frequency_error(bg, A, B, C, D, bg.n_inputs // 2) < 1e-8


def test_static_road_lift_gives_exact_body_displacement():
    """Road raised by a (consistent) plane: the body follows exactly at DC (D path)."""
    p = _params('full_car')
    m = build_vehicle_model(p)
    x, y = np.array(p['corner_x']), np.array(p['corner_y'])
    heave, pitch, roll = 0.01, 0.002, -0.003
    z = heave - x * pitch + y * roll
    u = np.concatenate([z, np.zeros(4)])
    # steady state with road velocities zero: integrate x' = A x + B u from the static
    # equilibrium of the lifted road, i.e. deflections zero: x = 0 is then an equilibrium
    out = dict(zip(m.output_names, m.C @ np.zeros(m.n_states) + m.D @ u))
    assert out['body_heave'] == pytest.approx(heave, rel=1e-12)
    assert out['body_pitch'] == pytest.approx(pitch, rel=1e-12)
    assert out['body_roll'] == pytest.approx(roll, rel=1e-12)


def test_outputs_named_with_units():
    m = build_vehicle_model(_params('full_car'))
    units = dict(zip(m.output_names, m.output_units))
    assert units['body_heave'] == 'm' and units['body_pitch'] == 'rad'
    assert units['body_roll_acc'] == 'rad/s^2'
    assert m.input_names == ('z_fl', 'z_fr', 'z_rl', 'z_rr', 'zd_fl', 'zd_fr', 'zd_rl', 'zd_rr')
    assert m.input_units == ('m',) * 4 + ('m/s',) * 4


@pytest.mark.parametrize('key,value,match', [
    ('body_mass', 0.0, r'vehicle_sim\.body_mass'),
    ('body_mass', -5.0, r'vehicle_sim\.body_mass'),
    ('body_pitch_inertia', float('nan'), r'vehicle_sim\.body_pitch_inertia'),
    ('spring_stiffness', [1.0, 2.0, 3.0], r'vehicle_sim\.spring_stiffness'),
    ('unsprung_mass', [63.0, 63.0, 0.0, 60.0], r'vehicle_sim\.unsprung_mass'),
    ('tire_stiffness', [2e5, float('inf'), 2e5, 2e5], r'vehicle_sim\.tire_stiffness'),
    ('model', 'bus', r'vehicle_sim\.model'),
    ('wheel_count', 4, r'vehicle_sim\.wheel_count'),
])
def test_bad_parameters_name_the_key(key, value, match):
    with pytest.raises(ParameterError, match=match):
        build_vehicle_model({key: value})


def test_seat_model_needs_seat_mass():
    with pytest.raises(ParameterError, match=r'vehicle_sim\.seat_mass'):
        build_vehicle_model({'model': 'full_car_seat'})


def test_collinear_corners_rejected():
    with pytest.raises(ParameterError, match=r'vehicle_sim\.corner_y'):
        build_vehicle_model({'corner_y': [0.0, 0.0, 0.0, 0.0]})


def _component_args(n=4):
    pts = np.array([[0.6, 0.3, 0.2], [0.6, -0.3, 0.2], [0.2, 0.3, 0.2], [0.2, -0.3, 0.2]])[:n]
    return dict(component_mass=3.0, component_inertia=np.diag([0.03, 0.05, 0.08]),
                component_cg=np.array([0.4, 0.0, 0.2]), mount_points=pts,
                mount_stiffness=np.full((n, 3), 2e4), mount_damping=np.full((n, 3), 30.0))


def test_component_model_static_and_rigid_limits():
    """Independent checks: (1) a stiff, light component leaves the car modes unchanged;
    (2) with a car body 3e4 times heavier, the component's vertical mode on four
    identical mounts is sqrt(4 k / m); (3) static road lift: zero mount forces.
    """
    p = validate_vehicle_params({})
    args = _component_args()
    m = build_full_car_with_component(p, **args)
    names = m.output_names
    for i in range(4):
        assert {f'fx_{i}', f'fy_{i}', f'fz_{i}'} <= set(names)
    assert set(BODY) <= set(names)
    big = dict(p, body_mass=1e5, body_pitch_inertia=1e6, body_roll_inertia=1e6)
    m2 = build_full_car_with_component(big, **dict(args, mount_damping=np.zeros((4, 3))))
    lam = np.linalg.eigvals(m2.A)
    w = np.sqrt(4 * 2e4 / 3.0)
    assert np.min(np.abs(np.abs(lam.imag) - w)) / w < 1e-3    # body/component mass 3e-5
    # the car alone: eigenvalues of a light component barely move the car modes
    light = build_full_car_with_component(p, **dict(args, component_mass=1e-3,
                                                    component_inertia=np.eye(3) * 1e-6))
    car = np.linalg.eigvals(build_vehicle_model(p).A)
    lam_l = np.linalg.eigvals(light.A)
    for lv in car[np.abs(car) > 1e-6]:
        assert np.min(np.abs(lam_l - lv)) / abs(lv) < 1e-4
    z = np.full(4, 0.02)
    u = np.concatenate([z, np.zeros(4)])
    y = dict(zip(names, m.D @ u))
    assert all(abs(y[f'f{a}_{i}']) < 1e-12 for a in 'xyz' for i in range(4))
    assert y['body_heave'] == pytest.approx(0.02)


def test_component_bad_arguments():
    p = validate_vehicle_params({})
    args = _component_args()
    with pytest.raises(ParameterError, match='component_mass'):
        build_full_car_with_component(p, **dict(args, component_mass=0.0))
    with pytest.raises(ParameterError, match='mount_stiffness'):
        build_full_car_with_component(p, **dict(args, mount_stiffness=np.ones((3, 3))))
    with pytest.raises(ParameterError, match='component_inertia'):
        build_full_car_with_component(p, **dict(args, component_inertia=-np.eye(3)))
