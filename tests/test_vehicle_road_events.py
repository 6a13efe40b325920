"""The vehicle driven by the road elevations: events, random roads, tyre pull (issue 14).

The reference is the hand-written full car of tests/reference_models.py driven by the road
elevations alone (no rates), simulated by ``scipy.signal.lsim`` (linear interpolation of the
elevations); the stage is fed the road source's blocks (elevations and rates) in uneven blocks.
"""
from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.stats import norm

from msg_tools.blocks import Block
from suspension_sim.road import RoadProfileSource
from suspension_sim.vehicle import (THESIS_TABLE_3_1, VehicleStage, static_tyre_loads,
                                    validate_vehicle_params)

import reference_models as ref

EVENTS = {
    'pothole': {'input': 'pothole', 'amplitude': 0.03, 'event_length': 0.6, 'speed_kmh': 40.0,
                'event_track': 'left'},
    'bump': {'input': 'bump', 'amplitude': 0.05, 'event_length': 0.5, 'speed_kmh': 40.0,
             'event_track': 'right'},
    'thesis_steps': {'input': 'thesis_steps'},
}


def _road(road: dict, duration: float) -> np.ndarray:
    src = RoadProfileSource(dict(road, duration=duration))
    return np.vstack([b.samples for b in iter(src.next_block, None)])


def _run(samples: np.ndarray, vehicle: dict, cut: int = 997):
    stage = VehicleStage(vehicle, 1e-3)
    out = [stage.process(Block(RoadProfileSource.channels, samples[i:i + cut])).samples
           for i in range(0, samples.shape[0], cut)]
    return stage, np.vstack(out)[:, 1:]


def _rel_rms(ours, reference, scale):
    return np.sqrt(np.mean((ours - reference) ** 2)) / scale


def _check_body_motion(samples, vehicle):
    p = validate_vehicle_params(vehicle)
    _, ours = _run(samples, p)
    theirs = ref.simulate_elevation(p, samples[:, 0], samples[:, 1:5])
    errors = {}
    angle_scale = max(np.sqrt(np.mean(theirs[:, 1] ** 2)), np.sqrt(np.mean(theirs[:, 2] ** 2)))
    for j, name in enumerate(('heave', 'pitch', 'roll')):
        # relative rms; a DOF the road does not excite (roll on symmetric steps) is measured
        # against the other angle's rms
        scale = np.sqrt(np.mean(theirs[:, j] ** 2))
        if j and scale < 1e-9 * angle_scale:
            scale = angle_scale
        errors[name] = _rel_rms(ours[:, j], theirs[:, j], scale)
    assert max(errors.values()) < 1e-3, errors
    assert max(errors.values()) < 1e-8, errors        # both exact for FOH elevations
    return ours


@pytest.mark.parametrize('event', sorted(EVENTS))
def test_events_load_the_vehicle_as_the_elevation_driven_reference(event):
    samples = _road(EVENTS[event], 12.0 if event == 'thesis_steps' else 5.0)
    ours = _check_body_motion(samples, {'model': 'full_car'})
    # the body is loaded: it accelerates, and its heave does not jump with the road
    assert np.abs(ours[:, 6]).max() > 0.5
    assert np.abs(np.diff(ours[:, 0])).max() < 0.2 * np.abs(ours[:, 0]).max()


def test_thesis_steps_with_the_table_3_1_vehicle_and_seat():
    ours = _check_body_motion(_road(EVENTS['thesis_steps'], 12.0), THESIS_TABLE_3_1)
    t = np.arange(ours.shape[0]) * 1e-3
    # settled under the front steps (t in 2.5..3 s) at the static heave of a -0.15 m front
    # drop: between 0 and the drop
    settled = ours[(t > 2.5) & (t < 3.0), 0]
    assert -0.15 < settled.mean() < 0.0 and np.ptp(settled) < 5e-3


def test_random_road_class_c_equals_the_elevation_driven_reference():
    """30 s of class C at 50 km/h (correlated tracks). Both models start at rest with zero
    deflections, so the elevations are faded in over the first second (the road is then a
    road the vehicle can start from at rest).
    """
    samples = _road({'input': 'random', 'road_class': 'C', 'speed_kmh': 50.0}, 30.0)
    samples[:, 1:] *= np.clip(samples[:, :1] / 1.0, 0.0, 1.0)
    _check_body_motion(samples, {'model': 'full_car'})


def test_step_zero_rates_still_drive_the_model():
    """The rate channels are not read: a road block with rates zeroed gives the same body."""
    samples = _road(EVENTS['pothole'], 3.0)
    _, a = _run(samples, {})
    zeroed = samples.copy()
    zeroed[:, 5:] = 0.0
    _, b = _run(zeroed, {})
    np.testing.assert_array_equal(a, b)


# ------------------------------------------------------------------------------ tyre pull
def test_static_tyre_loads_carry_the_weight_by_the_lever_rule():
    p = validate_vehicle_params({})
    loads = static_tyre_loads(p)
    g = 9.80665
    total = (p['body_mass'] + sum(p['unsprung_mass'])) * g
    assert sum(loads.values()) == pytest.approx(total, rel=1e-12)
    a, b = p['corner_x'][0], -p['corner_x'][2]
    front = p['body_mass'] * g * b / (a + b) / 2 + p['unsprung_mass'][0] * g
    assert loads['fl'] == pytest.approx(front, rel=1e-12)


def _tyre_run(road_class, duration, seed=0):
    src = RoadProfileSource({'input': 'random', 'road_class': road_class, 'speed_kmh': 60.0,
                             'duration': duration, 'seed': seed})
    p = validate_vehicle_params({})
    stage = VehicleStage(p, src.dt)
    kt = np.array(p['tire_stiffness'])
    sq, n = np.zeros(4), 0
    for block in iter(src.next_block, None):
        _, state = stage.process_with_state(block)
        force = state.columns([f'q_tire_{c}' for c in ('fl', 'fr', 'rl', 'rr')]) * kt
        sq += (force ** 2).sum(axis=0)
        n += force.shape[0]
    return stage, np.sqrt(sq / n)


def test_tyre_pull_zero_on_class_a():
    stage, _ = _tyre_run('A', 20.0)
    assert stage.tyre_pull_fraction() == {'FL': 0.0, 'FR': 0.0, 'RL': 0.0, 'RR': 0.0}
    assert stage.tyre_pull_warning() is None and stage.tyre_pull_flag()['ok']


def test_tyre_pull_on_class_d_agrees_with_the_gaussian_estimate():
    stage, sigma = _tyre_run('D', 300.0)
    frac = np.array(list(stage.tyre_pull_fraction().values()))
    static = np.array(list(stage.static_tyre_loads.values()))
    gauss = norm.cdf(-static / sigma)
    ratio = frac / gauss
    assert (ratio > 1 / 1.5).all() and (ratio < 1.5).all(), (frac, gauss)
    assert frac[2:].min() > frac[:2].max()                 # rear above front
    flag = stage.tyre_pull_flag()
    assert not flag['ok'] and 'nonlinear tyre' in flag['advice']


def test_tyre_pull_is_block_invariant_and_restored():
    samples = _road({'input': 'random', 'road_class': 'E', 'speed_kmh': 60.0}, 6.0)
    whole, _ = _run(samples, {}, cut=samples.shape[0])
    stage = VehicleStage({}, 1e-3)
    for lo, hi in ((0, 1), (1, 1234), (1234, 4000), (4000, 6000)):
        stage.process(Block(RoadProfileSource.channels, samples[lo:hi]))
        saved = json.loads(json.dumps(stage.get_state()))
        stage = VehicleStage({}, 1e-3)
        stage.set_state(saved)
    assert whole.tyre_pull_fraction() == stage.tyre_pull_fraction()
    assert max(whole.tyre_pull_fraction().values()) > 0


def test_tyre_pull_counts_the_tyre_damping_force():
    """With tyre damping the total force includes c_t (z' - v_u), z' the hold's slope:
    the count from process() equals one from the states and the slope.
    """
    vp = {'tire_damping': (500.0,) * 4}
    samples = _road(EVENTS['pothole'], 3.0)
    stage = VehicleStage(vp, 1e-3)
    _, state = stage.process_with_state(Block(RoadProfileSource.channels, samples))
    p = validate_vehicle_params(vp)
    z = samples[:, 1:5]
    slope = np.diff(np.vstack([z[:1], z]), axis=0) / 1e-3
    vu = state.columns([f'p_unsprung_{c}' for c in ('fl', 'fr', 'rl', 'rr')]) / \
        np.array(p['unsprung_mass'])
    force = state.columns([f'q_tire_{c}' for c in ('fl', 'fr', 'rl', 'rr')]) * \
        np.array(p['tire_stiffness']) + 500.0 * (slope - vu)
    static = np.array(list(static_tyre_loads(p).values()))
    expected = (force + static < 0).mean(axis=0)
    np.testing.assert_array_equal(list(stage.tyre_pull_fraction().values()), expected)


# ------------------------------------------------------------------------------ pipeline
@pytest.mark.parametrize('event', ['step', 'pothole', 'ramp'])
def test_events_complete_an_offline_run_with_the_tyre_pull_in_the_summary(event):
    from suspension_fatigue.config import load_pipeline_params
    from suspension_fatigue.pipeline import OfflinePipeline, road_blocks
    p = load_pipeline_params(None, [f'road_profile.input={event}'], duration=3.0)
    s = OfflinePipeline(p, 'road').run(road_blocks(p)).summary
    assert set(s['tyre_pull_fraction']) == {'FL', 'FR', 'RL', 'RR'}
    assert s['validity']['tyre_pull']['threshold'] == 0.01
    assert np.isfinite(s['damage'])


# ------------------------------------------------------------------------------ node
def test_node_diagnostics_carry_the_tyre_pull_and_warn(ros_context):
    from rclpy.parameter import Parameter

    from msg_tools.blocks import to_block
    from suspension_sim.nodes.vehicle_sim import VehicleSimNode

    node = VehicleSimNode(context=ros_context, parameter_overrides=[Parameter('dt', value=1e-3)])
    sent = []
    node._diag_pub.publish = sent.append          # capture instead of DDS (no spinning)
    try:
        node._publish_diagnostics()
        values = {kv.key: kv.value for kv in sent[-1].status[0].values}
        assert values['tyre_pull_fraction_RL'] == '0.0' and values['tyre_pull'] == 'ok'
        # a 10 cm pothole at 40 km/h: the wheels leave the road (> 1 % of 2 s)
        samples = _road(dict(EVENTS['pothole'], amplitude=0.10), 2.0)
        node.road_profile_callback(to_block(Block(RoadProfileSource.channels, samples), None,
                                            dt=1e-3))
        node._publish_diagnostics()
        status = sent[-1].status[0]
        values = {kv.key: kv.value for kv in status.values}
        frac = node.stage.tyre_pull_fraction()
        assert float(values['tyre_pull_fraction_FL']) == frac['FL'] > 0.01
        assert status.level != b'\x00' and 'nonlinear tyre' in status.message
    finally:
        node.destroy_node()
