"""Exact FOH simulation against scipy.signal.lsim, streaming invariance, modal fast path."""
from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.signal

from msg_tools.errors import ParameterError, StateError
from suspension_sim.lti import FOHSimulator, StateSpace, modal_form
from suspension_sim.vehicle import build_vehicle_model

DT = 1e-3


def _road(n, seed=0):
    rng = np.random.default_rng(seed)
    z = np.cumsum(rng.normal(size=(n, 4)), axis=0) * 2e-4
    zd = np.gradient(z, DT, axis=0)
    return np.hstack([z, zd])


def _rel(a, b):
    return np.abs(a - b).max() / np.abs(b).max()


@pytest.fixture(scope='module')
def car():
    return build_vehicle_model({})


@pytest.mark.parametrize('fast', [True, False])
def test_equals_lsim(car, fast):
    n = 3000
    U = _road(n)
    T = np.arange(n) * DT
    x0 = np.linspace(-1e-3, 1e-3, car.n_states)
    _, y_ref, x_ref = scipy.signal.lsim((car.A, car.B, car.C, car.D), U, T, X0=x0)
    sim = FOHSimulator(car, DT, x0=x0, fast=fast)
    assert sim.uses_modal_form is fast
    Y, X = sim.step_block(U, return_states=True)
    assert _rel(Y, y_ref) < 1e-9
    assert _rel(X, x_ref) < 1e-9
    # per output channel too (small channels must not hide behind large ones)
    for j in range(Y.shape[1]):
        if np.abs(y_ref[:, j]).max() > 0:
            assert _rel(Y[:, j], y_ref[:, j]) < 1e-9


@pytest.mark.parametrize('fast', [True, False])
def test_any_block_split_gives_the_same_output(car, fast):
    U = _road(1000, seed=3)
    whole = FOHSimulator(car, DT, fast=fast).step_block(U)
    sim = FOHSimulator(car, DT, fast=fast)
    cuts = [0, 1, 2, 7, 300, 301, 999, 1000]
    parts = []
    for a, b in zip(cuts[:-1], cuts[1:]):
        parts.append(sim.step_block(U[a:b]))
        state = json.loads(json.dumps(sim.get_state()))      # JSON round trip
        sim = FOHSimulator(car, DT, fast=fast)
        sim.set_state(state)
    np.testing.assert_allclose(np.vstack(parts), whole, rtol=0, atol=1e-13 * np.abs(whole).max())
    assert sim.step_block(np.empty((0, car.n_inputs))).shape == (0, car.n_outputs)


def test_fast_and_general_paths_agree(car):
    U = _road(2000, seed=5)
    y_fast = FOHSimulator(car, DT).step_block(U)
    y_gen = FOHSimulator(car, DT, fast=False).step_block(U)
    assert _rel(y_fast, y_gen) < 1e-10


def test_defective_matrix_falls_back_to_general_path():
    """Double integrator (Jordan block): no modal form; still equals lsim and closed form."""
    m = StateSpace([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [[1.0, 0.0]], [[0.0]])
    assert modal_form(FOHSimulator(m, 0.01, fast=False).discrete) is None
    sim = FOHSimulator(m, 0.01)
    assert not sim.uses_modal_form
    t = np.arange(500) * 0.01
    u = np.sin(3 * t)[:, None]
    y = sim.step_block(u)[:, 0]
    _, y_ref, _ = scipy.signal.lsim((m.A, m.B, m.C, m.D), u, t)
    assert _rel(y, y_ref) < 1e-9
    # unit ramp input u = t: y = t^3 / 6 exactly under FOH
    y3 = FOHSimulator(m, 0.01).step_block(t[:, None])[:, 0]
    np.testing.assert_allclose(y3, t ** 3 / 6, rtol=1e-10, atol=1e-15)


def test_closed_form_first_order_step():
    """Step of x' = -a x + a u, u = 1 from t=0: x = 1 - exp(-a t)."""
    a = 7.0
    m = StateSpace([[-a]], [[a]], [[1.0]], [[0.0]])
    t = np.arange(200) * 0.005
    y = FOHSimulator(m, 0.005).step_block(np.ones((200, 1)))[:, 0]
    np.testing.assert_allclose(y, 1 - np.exp(-a * t), rtol=0, atol=1e-14)


def test_bad_input_and_state(car):
    sim = FOHSimulator(car, DT)
    with pytest.raises(ParameterError, match='u'):
        sim.step_block(np.zeros((5, 3)))
    with pytest.raises(ParameterError, match='dt'):
        FOHSimulator(car, 0.0)
    with pytest.raises(StateError, match='version'):
        sim.set_state({'version': 99})
    with pytest.raises(StateError, match='dt'):
        sim.set_state({'version': 1, 'dt': 0.5, 'x': None, 'u_last': None})


def test_long_blocks_span_several_internal_segments(car):
    """Blocks longer than the fast path's internal segment (1024 samples) against lsim, and
    splits that cut across segment boundaries.
    """
    n = 9000
    U = _road(n, seed=11)
    T = np.arange(n) * DT
    _, y_ref, _ = scipy.signal.lsim((car.A, car.B, car.C, car.D), U, T)
    whole = FOHSimulator(car, DT).step_block(U)
    assert _rel(whole, y_ref) < 1e-9
    sim = FOHSimulator(car, DT)
    cuts = [0, 1023, 1024, 1025, 3000, 7001, 9000]
    parts = [sim.step_block(U[a:b]) for a, b in zip(cuts[:-1], cuts[1:])]
    assert _rel(np.vstack(parts), y_ref) < 1e-9


# -- rate inputs eliminated (issue 14) ----------------------------------------------------------
def test_rate_input_form_is_exact_for_piecewise_linear_values():
    """System x' = A x + B0 z + B1 z', z piecewise linear through the samples, z' its slope: FOH
    recurrence of the reduced model (x = w + B1 z) against solve_ivp of the original model,
    segment by segment with z' constant in each (tight tolerances), states and outputs
    (with the D1 z' feedthrough).
    """
    from scipy.integrate import solve_ivp
    from suspension_sim.lti import rate_input_form
    model = build_vehicle_model({'model': 'quarter_car', 'tire_damping': (800.0,) * 4})
    form = rate_input_form(model, ['z_fl'], ['zd_fl'])
    dt, n = 0.004, 120
    z = np.concatenate([[0.0], np.cumsum(np.random.default_rng(2).normal(0, 0.01, n - 1))])
    z[40:60] = 0.05                                    # a step and a plateau
    sim = FOHSimulator(form.model, dt)
    sim.x0 = -form.B1 @ z[:1]                          # physical state zero
    Y, W = sim.step_block(z[:, None], return_states=True)
    X = form.states(W, z[:, None])
    iz, izd = model.input_names.index('z_fl'), model.input_names.index('zd_fl')
    A, B = model.A, model.B
    x = np.zeros(model.n_states)
    Xr = [x]
    for k in range(n - 1):
        slope = (z[k + 1] - z[k]) / dt

        def f(t, s, k=k, slope=slope):
            u = np.zeros(model.n_inputs)
            u[iz], u[izd] = z[k] + slope * t, slope
            return A @ s + B @ u
        x = solve_ivp(f, (0.0, dt), x, rtol=1e-12, atol=1e-15, method='DOP853').y[:, -1]
        Xr.append(x)
    Xr = np.array(Xr)
    np.testing.assert_allclose(X, Xr, rtol=0, atol=1e-9 * np.abs(Xr).max())
    # outputs: y = C x + D0 z + D1 z' with z' the backward slope at each sample
    slope = np.diff(np.r_[z[0], z]) / dt
    U = np.zeros((n, model.n_inputs))
    U[:, iz], U[:, izd] = z, slope
    Yr = Xr @ model.C.T + U @ model.D.T
    np.testing.assert_allclose(Y + slope[:, None] @ form.D1.T, Yr, rtol=0,
                               atol=1e-8 * np.abs(Yr).max())
