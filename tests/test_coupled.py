"""One-way vs coupled component models; the bond-graph coupled car against an independent
Newton-Euler derivation.
"""
import numpy as np
import pytest

from suspension_sim.component import component_model, component_params_from_dict
from suspension_sim.coupled import (compare_one_way_coupled, coupled_model, one_way_model,
                                    reference_coupled_model, scaled_component, series)
from suspension_sim.vehicle import build_vehicle_model

F = np.logspace(-1, 2, 60)


def _road_to_force(model, n_forces, velocity_first=False):
    """Frequency response road elevation -> mount forces (the bond graph's road input is the
    velocity zd; its z enters displacement outputs only): H_z + j w H_zd.
    """
    H = model.frequency_response(F)[:, :n_forces]
    w = 2j * np.pi * F
    return H[:, :, :4] + H[:, :, 4:] * w[:, None, None]


@pytest.mark.parametrize('location,ratio', [('cg', 0.02), ('corner', 0.1), ('front', 0.005)])
def test_bond_graph_coupled_model_matches_newton_euler(location, ratio):
    cp = component_params_from_dict({'location': location})
    cp = scaled_component(cp, ratio * 1136.0)
    n = 3 * cp.n_mounts
    ours = _road_to_force(reference_coupled_model({}, cp), n)
    theirs = _road_to_force(coupled_model({}, cp), n)
    np.testing.assert_allclose(theirs, ours, rtol=0, atol=1e-9 * np.abs(ours).max())


def test_series_is_the_product_of_frequency_responses():
    cp = component_params_from_dict({})
    vehicle = build_vehicle_model({'model': 'full_car'})
    acc = ['body_heave_acc', 'body_pitch_acc', 'body_roll_acc']
    chain = series(vehicle, acc, component_model(cp))
    H1 = vehicle.select_outputs(acc).frequency_response(F)
    H2 = component_model(cp).frequency_response(F)
    np.testing.assert_allclose(chain.frequency_response(F), H2 @ H1, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(one_way_model({}, cp).frequency_response(F), H2 @ H1,
                               rtol=1e-9, atol=1e-12)


def test_one_way_converges_to_coupled_for_a_light_component():
    cp = scaled_component(component_params_from_dict({'location': 'corner'}), 1e-4)
    n = 3 * cp.n_mounts
    a = _road_to_force(one_way_model({}, cp), n)
    b = _road_to_force(coupled_model({}, cp), n)
    assert np.abs(a - b).max() / np.abs(b).max() < 1e-5     # mass ratio 1e-7


def test_scaled_component_keeps_mount_modes():
    from suspension_sim.component import mount_modes
    cp = component_params_from_dict({})
    f0 = [m['frequency_hz'] for m in mount_modes(cp)]
    f1 = [m['frequency_hz'] for m in mount_modes(scaled_component(cp, 113.6))]
    np.testing.assert_allclose(f1, f0, rtol=1e-12)


def test_compare_reports_errors_growing_with_mass_ratio():
    out = compare_one_way_coupled({'location': 'cg'}, {}, {'seed': 3}, duration=3.0)
    errs = [r['rms_force_error'] for r in out['results']]
    assert [r['mass_ratio'] for r in out['results']] == [0.005, 0.02, 0.10]
    assert 0 < errs[0] < errs[1] < errs[2]
    # first-order in the mass ratio: the error per unit mass ratio is of order one
    for r in out['results']:
        assert 0.2 < r['rms_force_error'] / r['mass_ratio'] < 5
        assert all(s['shift'] <= 1e-3 for s in r['body_mode_shift'][:3])   # body modes soften
    assert out['stage_sampling_error'] < 0.01
