"""The study's modal-displacement indicator weights each mode by its participation in the
response (issue 14, item 6): a road that excites no roll gives roll no weight.
"""
from __future__ import annotations

import numpy as np

from suspension_fatigue.study_plots import modal_displacement_map
from suspension_sim.modal import dominant_modes, modal_analysis, modal_participation
from suspension_sim.vehicle import build_vehicle_model, validate_vehicle_params


def _dominant():
    vp = validate_vehicle_params({})
    modes, _ = modal_analysis(build_vehicle_model(vp), vp['corner_x'], vp['corner_y'])
    return vp, dominant_modes(modes)


def test_participation_recovers_a_combination_of_mode_shapes():
    _, dom = _dominant()
    rng = np.random.default_rng(0)
    amp = np.array([1.0, 0.5, 0.0][:len(dom)] + [0.2] * max(0, len(dom) - 3))
    c = rng.standard_normal((5000, len(dom))) * amp
    S = np.array([[m.body['heave'], m.body['pitch'], m.body['roll']] for m in dom])
    w = modal_participation(dom, c @ S)
    np.testing.assert_allclose(w, np.sqrt(np.mean(c * c, axis=0)) / np.sqrt(
        np.mean(c * c, axis=0)).max(), rtol=1e-9, atol=1e-12)


def test_identical_tracks_give_roll_no_weight():
    vp, dom = _dominant()
    road = {'input': 'random', 'road_class': 'C', 'speed_kmh': 60.0, 'two_track': 'identical'}
    xs, ys = np.array([1.5, 0.0]), np.array([0.6, 0.0])
    ident = modal_displacement_map(vp, xs, ys, road)
    # no roll: the indicator does not depend on y (corner = front, as the lives)
    np.testing.assert_allclose(ident[:, 0], ident[:, 1], rtol=1e-6)
    corr = modal_displacement_map(vp, xs, ys, dict(road, two_track='correlated'))
    assert corr[0, 0] > corr[0, 1] * 1.005          # roll excited: the corner moves more
    flat = modal_displacement_map(vp, xs, ys)       # unweighted (every mode 1)
    assert flat[0, 0] > flat[0, 1] * 1.1
