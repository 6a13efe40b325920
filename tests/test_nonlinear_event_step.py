"""The nonlinear simulator's event step (issue 17): the Taylor series of a regime's affine ODE
against the matrix exponential (scipy), the polynomial crossing against a closed-form root,
and the remainder kept at the last sample across a state round trip.
"""
from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.linalg

from suspension_sim.nonlinear import _poly_root, _taylor
from suspension_sim.vehicle import VehicleStage

DT = 1e-3


@pytest.fixture(scope='module')
def sim():
    return VehicleStage({'dynamics': 'nonlinear'}, DT)._sim


@pytest.mark.parametrize('regime', [(1, 1, 1, 1), (1, 0, 0, 1), (0, 0, 0, 0)])
def test_taylor_series_equals_matrix_exponential(sim, regime):
    """``y(h) = x + sum_k U[k]`` of ``y' = A y + b`` against ``expm([[A, b], [0, 0]] h)``,
    also for the regimes with a defective ``A`` (two or four wheels off the road).
    """
    d = sim._disc(regime)
    rng = np.random.default_rng(3)
    n = d.A.shape[0]
    x = rng.normal(size=n) * 1e-2
    b = d.B @ rng.normal(size=d.B.shape[1]) + d.c
    M = np.zeros((n + 1, n + 1))
    M[:n, :n], M[:n, n] = d.A, b
    assert d.taylor is not None                 # the regime's matrices, made once
    for span in (DT, 0.37 * DT):
        exact = (scipy.linalg.expm(M * span) @ np.append(x, 1.0))[:n]
        for U, got_span in (_taylor(d.A, x, b, span), d.series(x, b, span)):
            assert got_span == span
            err = np.abs(x + U.sum(axis=0) - exact)
            assert (err <= 1e-12 * (np.abs(exact) + np.abs(exact).max() * 1e-6)).all()


def test_polynomial_root_is_bracketed_just_past_the_root():
    # p(s) = 1 - 3 s + s^3: the root in [0, 1] is 2 sin(10 deg) (trigonometric form)
    root = 2.0 * np.sin(np.radians(10.0))
    got = _poly_root(1.0, np.array([-3.0, 0.0, 1.0]), 0.0, 1.0)
    assert 0.0 <= got - root <= 1e-13
    assert 1.0 - 3.0 * got + got ** 3 < 0.0


def test_first_crossing_of_a_tyre_and_a_stop(sim):
    """A tyre in contact whose force falls linearly to zero at 0.25 of the step, and a
    quadratic one crossing at 0.5: the first crossing is the tyre at 0.25, off the road.
    """
    nsw = len(sim._sw)
    v0 = np.full(nsw, 1000.0)
    Cv = np.zeros((2, nsw))
    Cv[0, 0] = -4000.0                        # FL: 1000 - 4000 s
    Cv[1, 1] = -4000.0                        # FR: 1000 - 4000 s^2
    sig, site, code = sim._first_crossing(v0, Cv, (1, 1, 1, 1))
    assert site == 0 and code == 0
    assert 0.0 <= sig - 0.25 <= 1e-13


def test_remainder_at_the_last_sample_survives_a_state_round_trip():
    from msg_tools.blocks import Block
    from suspension_sim.road import RoadProfileSource
    src = RoadProfileSource({'input': 'bump', 'amplitude': 0.08, 'event_length': 0.5,
                             'speed_kmh': 60.0, 'event_position': 3.0, 'duration': 0.4})
    road = np.vstack([b.samples for b in iter(src.next_block, None)])
    ch = RoadProfileSource.channels
    a = VehicleStage({'dynamics': 'nonlinear'}, DT)
    a.process(Block(ch, road[:213]))
    state = json.loads(json.dumps(a.get_state()))
    assert state['simulator']['r_last'] is not None
    b = VehicleStage({'dynamics': 'nonlinear'}, DT)
    b.set_state(state)
    assert np.array_equal(a.process(Block(ch, road[213:])).samples,
                          b.process(Block(ch, road[213:])).samples)
    assert a.nonlinear_report()['events'] >= 2
