"""Modal analysis: frequencies, damping, labels, shapes, the thesis' dominant-mode rule."""
from __future__ import annotations

import numpy as np
import pytest

from suspension_sim.lti import StateSpace
from suspension_sim.modal import (dominant_modes, modal_analysis, modes_to_json,
                                  point_displacement)
from suspension_sim.vehicle import build_vehicle_model, validate_vehicle_params

import reference_models as ref


@pytest.fixture(scope='module')
def default_modes():
    p = validate_vehicle_params({})
    return modal_analysis(build_vehicle_model(p), p['corner_x'], p['corner_y']), p


def test_frequencies_in_usual_ranges_and_match_reference(default_modes):
    (modes, n_zero), p = default_modes
    assert n_zero == 1                       # warp integrator
    f = np.array([m.frequency_hz for m in modes])
    assert len(modes) == 7 and np.all(np.diff(f) >= 0)
    body = [m for m in modes if 'wheel' not in m.label]
    wheel = [m for m in modes if 'wheel' in m.label]
    assert len(body) == 3 and len(wheel) == 4
    assert all(1.0 <= m.frequency_hz <= 1.8 for m in body)
    assert all(8.0 <= m.frequency_hz <= 12.0 for m in wheel)
    # independent reference: undamped-frequency of each pair from the 14-state EOM
    A = ref.from_params(p)[0]
    lam = np.linalg.eigvals(A)
    f_ref = np.sort(np.abs(lam[lam.imag > 0])) / (2 * np.pi)
    np.testing.assert_allclose(f, f_ref, rtol=1e-9)


def test_labels_and_shapes_match_thesis_description(default_modes):
    """Thesis sec. 5.5: a pure roll mode (CG still, left and right opposite) and two
    heave+pitch modes, one front-dominated, one rear-dominated; three dominant modes.
    """
    (modes, _), p = default_modes
    roll = modes[0]
    assert roll.label == 'roll'
    assert abs(roll.shape['cg']) < 1e-9
    assert roll.shape['fl'] == pytest.approx(-roll.shape['fr'], rel=1e-9)
    hp = [m for m in modes[:3] if m.label == 'heave+pitch']
    assert len(hp) == 2
    dom = dominant_modes(modes)
    assert [m.dominant for m in modes] == [True] * 3 + [False] * 4
    assert dom == modes[:3]
    front = max(hp, key=lambda m: abs(m.shape['fl']))
    assert abs(front.shape['rl']) < 0.05 * abs(front.shape['fl'])
    rear = max(hp, key=lambda m: abs(m.shape['rl']))
    assert abs(rear.shape['fl']) < 0.05 * abs(rear.shape['rl'])


def test_point_displacement_is_rigid_body_plane(default_modes):
    (modes, _), p = default_modes
    for m in modes:
        for i, c in enumerate(('fl', 'fr', 'rl', 'rr')):
            assert point_displacement(m, p['corner_x'][i], p['corner_y'][i]) == \
                pytest.approx(m.shape[c], abs=1e-12)


def test_single_dof_oscillator_closed_form():
    """Oscillator m x'' + c x' + k x = 0: f_n = sqrt(k/m)/2pi, zeta = c / (2 sqrt(k m))."""
    mass, k, c = 4.0, 1600.0, 16.0
    A = [[0, 1], [-k / mass, -c / mass]]
    m = StateSpace(A, np.zeros((2, 1)), [[1, 0], [0, 0], [0, 0]], np.zeros((3, 1)),
                   output_names=('body_heave', 'body_pitch', 'body_roll'))
    modes, n_zero = modal_analysis(m)
    assert n_zero == 0 and len(modes) == 1
    assert modes[0].frequency_hz == pytest.approx(np.sqrt(k / mass) / (2 * np.pi), rel=1e-12)
    assert modes[0].damping_ratio == pytest.approx(c / (2 * np.sqrt(k * mass)), rel=1e-12)
    assert modes[0].label == 'heave'
    js = modes_to_json(modes)[0]
    assert set(js) >= {'eigenvalue', 'frequency_hz', 'damping_ratio', 'label', 'shape'}


# ---------------------------------------------------------------------------- CLI
def _params_file(tmp_path, section, extra=''):
    import yaml
    path = tmp_path / 'p.yaml'
    path.write_text(yaml.safe_dump({'vehicle_sim': {'ros__parameters': section}}) + extra)
    return str(path)


def test_modes_cli_json_and_plot(tmp_path, capsys):
    import json

    from suspension_fatigue.cli import main
    png = tmp_path / 'modes.png'
    rc = main(['modes', '--params', _params_file(tmp_path, {'model': 'full_car'}), '--json',
               '--plot', str(png)])
    assert rc == 0
    doc = json.loads(capsys.readouterr().out)
    f = [m['frequency_hz'] for m in doc['modes']]
    assert f == sorted(f) and len(f) == 7
    assert doc['modes'][0]['label'] == 'roll'
    assert set(doc['modes'][0]['shape']) >= {'cg', 'fl', 'fr', 'rl', 'rr'}
    assert 'component_modes' not in doc
    assert png.stat().st_size > 1000


def test_modes_cli_bad_parameter_one_line(tmp_path, capsys):
    from suspension_fatigue.cli import main
    rc = main(['modes', '--params', _params_file(tmp_path, {'unsprung_mass': [1.0, 2.0]})])
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'vehicle_sim.unsprung_mass' in err[0]


def test_model_cli_json(tmp_path, capsys):
    import json

    from suspension_fatigue.cli import main
    rc = main(['model', '--params', _params_file(tmp_path, {'model': 'half_car'}), '--json'])
    assert rc == 0
    doc = json.loads(capsys.readouterr().out)
    outs = {o['name']: o['unit'] for o in doc['outputs']}
    assert outs['body_heave'] == 'm' and outs['body_pitch'] == 'rad' and outs['body_roll'] == 'rad'
    A = np.array(doc['A'])
    assert A.shape == (8, 8) and len(doc['states']) == 8
    assert np.array(doc['D']).shape == (len(doc['outputs']), len(doc['inputs']))
    rc = main(['model', '--params', _params_file(tmp_path, {'model': 'truck'})])
    assert rc == 2
    assert 'vehicle_sim.model' in capsys.readouterr().err
