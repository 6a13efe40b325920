"""Frequency responses of the chain (suspension_sim.frf) against scipy and the impulse response.

References not written here: ``scipy.signal.freqresp`` of the state space, the DFT of the
impulse response (``scipy.signal.impulse``), the hand-derived vehicle equations of
``tests/reference_models.py`` driven by the elevations.
"""
import numpy as np
import pytest
import scipy.signal as ss

from reference_models import from_params
from suspension_sim.component import component_model, component_params_from_dict
from suspension_sim.frf import (BODY_CHANNELS, ModalFRF, body_point_frf, component_force_frf,
                                component_response_frf, coupled_force_frf, foh_response_factor,
                                one_way_force_frf, vehicle_body_frf)
from suspension_sim.lti import StateSpace
from suspension_sim.vehicle import validate_vehicle_params

F = np.geomspace(0.2, 60.0, 21)


def _scipy_frf(model: StateSpace, f) -> np.ndarray:
    """(nf, p, m): ``C (j w I - A)^-1 B + D`` by ``scipy.linalg.solve`` per frequency."""
    import scipy.linalg
    out = np.empty((f.size, model.n_outputs, model.n_inputs), dtype=complex)
    eye = np.eye(model.n_states)
    for i, fk in enumerate(f):
        out[i] = model.C @ scipy.linalg.solve(2j * np.pi * fk * eye - model.A, model.B) + \
            model.D
    return out


def _freqresp_siso(model: StateSpace, f, out: int, inp: int) -> np.ndarray:
    """One output per input by ``scipy.signal.freqresp`` (transfer-function route)."""
    sys = ss.StateSpace(model.A, model.B[:, [inp]], model.C[[out]], model.D[[out]][:, [inp]])
    return ss.freqresp(sys, w=2 * np.pi * f)[1]


@pytest.mark.filterwarnings('ignore:Badly conditioned filter coefficients')
def test_component_frf_equals_scipy_freqresp():
    cp = component_params_from_dict({'location': 'corner'})
    model = component_model(cp, gravity_tilt=True)
    ours = component_force_frf(cp)(F)
    ref = _scipy_frf(model, F)
    assert np.abs(ours - ref).max() <= 1e-9 * np.abs(ref).max()
    for out, inp in ((2, 0), (0, 1), (4, 2), (9, 3)):        # fz, fx, fy by acc and tilt
        h = _freqresp_siso(model, F, out, inp)
        np.testing.assert_allclose(ours[:, out, inp], h, rtol=1e-6,
                                   atol=1e-9 * np.abs(h).max())


def test_vehicle_body_frf_equals_hand_derived_reference():
    """The bond graph's body channels with the rate inputs folded (zd = j w z) against the
    hand-written equations driven by the elevations (scipy.signal.freqresp).
    """
    p = validate_vehicle_params({})
    ours = vehicle_body_frf(p)(F)
    ref = from_params(p, elevation=True)       # (A, B, C, D) of the body outputs
    A, B, C, D = ref
    sys_outputs = ('body_heave', 'body_pitch', 'body_roll', 'body_heave_rate',
                   'body_pitch_rate', 'body_roll_rate', 'body_heave_acc', 'body_pitch_acc',
                   'body_roll_acc')
    refm = StateSpace(A, B, C, D)
    H = _scipy_frf(refm, F)
    idx = [sys_outputs.index(c) for c in BODY_CHANNELS]
    H = H[:, idx]
    assert np.abs(ours - H).max() <= 1e-8 * np.abs(H).max()


@pytest.mark.slow
def test_frf_equals_dft_of_impulse_response():
    """H(j w) = int h(t) e^(-j w t) dt for the component (strictly proper, decays in < 5 s)."""
    cp = component_params_from_dict({'location': 'cg'})
    model = component_model(cp)
    j, out = 0, 2                                   # heave_acc -> fz of the first mount
    t = np.linspace(0.0, 4.0, 40001)
    _, h = ss.impulse(ss.StateSpace(model.A, model.B[:, [j]], model.C[[out]], [[0.0]]), T=t)
    f = np.array([2.0, 10.0, 25.0, 40.0])
    dft = np.array([np.trapezoid(h * np.exp(-2j * np.pi * fk * t), t) for fk in f])
    ours = ModalFRF(model)(f)[:, out, j]
    np.testing.assert_allclose(ours, dft, rtol=2e-4, atol=2e-4 * np.abs(dft).max())


@pytest.mark.slow
def test_one_way_chain_equals_series_model_and_body_point_is_linear_combination():
    from suspension_sim.coupled import one_way_model
    cp = component_params_from_dict({'location': 'front'})
    body = vehicle_body_frf({})(F)
    ours = one_way_force_frf(body, component_force_frf(cp), F)
    # the series model of suspension_sim.coupled (no gravity tilt): the tilt's part removed
    series = one_way_model({}, cp)
    ref = _scipy_frf(series, F)
    w = 2j * np.pi * F
    ref = ref[:, :, :4] + ref[:, :, 4:] * w[:, None, None]
    no_tilt = component_force_frf(cp)(F)[:, :, :3] @ body[:, :3]
    assert np.abs(no_tilt - ref).max() <= 1e-8 * np.abs(ref).max()
    assert np.abs(ours - no_tilt).max() > 0          # the tilt of gravity contributes
    x, y = 1.3, -0.4
    pt = body_point_frf(body, x, y)
    np.testing.assert_allclose(pt, body[:, 0] - x * body[:, 1] + y * body[:, 2])
    resp = component_response_frf(cp)(F)
    np.testing.assert_allclose(resp[:, :12], component_force_frf(cp)(F), rtol=1e-12,
                               atol=1e-12 * np.abs(resp[:, :12]).max())


@pytest.mark.slow
def test_coupled_frf_and_direct_solve_fallback():
    cp = component_params_from_dict({'location': 'corner'})
    modal = coupled_force_frf({}, cp)
    H = modal(F)
    from suspension_sim.coupled import coupled_model
    model = coupled_model({}, cp).select_outputs(list(modal.output_names))
    ref = model.frequency_response(F)
    w = 2j * np.pi * F
    ref = ref[:, :, :4] + ref[:, :, 4:] * w[:, None, None]
    assert np.abs(H - ref).max() <= 1e-8 * np.abs(ref).max()
    # a defective A (double integrator) takes the direct solve, same numbers
    dbl = StateSpace([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [[1.0, 0.0]], [[0.0]])
    frf = ModalFRF(dbl)
    assert not frf.modal
    np.testing.assert_allclose(frf(F)[:, 0, 0], -1.0 / (2 * np.pi * F) ** 2, rtol=1e-12)


def test_foh_factor_and_bad_frequencies():
    np.testing.assert_allclose(foh_response_factor([0.0, 500.0], 1e-3), [1.0, (2 / np.pi) ** 2])
    with pytest.raises(Exception, match='f_hz'):
        component_force_frf(component_params_from_dict({}))(np.array([-1.0]))
