"""Streaming rainflow against the ASTM E1049-85 worked example and the `rainflow` package."""
import json

import numpy as np
import pytest
import rainflow
from hypothesis import given, settings, strategies as st

from fatigue_node.rainflow import StreamingRainflow, extract_cycles, repeat_cycles
from msg_tools.errors import BlockError, ParameterError, StateError

# ASTM E1049-85 (2011) Fig. 6 / Table 4 example: ranges 3 (0.5), 4 (1.5), 6 (0.5), 8 (1.0),
# 9 (0.5).
ASTM = [-2.0, 1.0, -3.0, 5.0, -1.0, 3.0, -4.0, 4.0, -2.0]


def reference(x):
    return np.array(list(rainflow.extract_cycles(list(x))), dtype=float).reshape(-1, 5)


def canonical(c):
    """Sort by (start, end) index: every cycle has a unique pair of points."""
    c = np.asarray(c, dtype=float).reshape(-1, 5)
    return c[np.lexsort((c[:, 4], c[:, 3]))]


def streamed(x, cuts, state_roundtrip=False):
    rf = StreamingRainflow()
    parts = []
    edges = [0] + sorted(cuts) + [len(x)]
    for a, b in zip(edges[:-1], edges[1:]):
        parts.append(rf.process(x[a:b]))
        if state_roundtrip:
            state = json.loads(json.dumps(rf.get_state()))
            rf = StreamingRainflow()
            rf.set_state(state)
    parts.append(rf.finish('half'))
    return np.vstack(parts)


def test_astm_example_counts():
    c = extract_cycles(ASTM)
    counts = {}
    for rng, _, n, _, _ in c:
        counts[rng] = counts.get(rng, 0.0) + n
    assert counts == {3.0: 0.5, 4.0: 1.5, 6.0: 0.5, 8.0: 1.0, 9.0: 0.5}


def test_whole_signal_equals_package_in_order():
    x = np.random.default_rng(3).standard_normal(20000)
    np.testing.assert_array_equal(canonical(extract_cycles(x)), canonical(reference(x)))


@pytest.mark.parametrize('block', [1, 2, 3, 7, 100])
def test_astm_example_any_fixed_block(block):
    x = np.array(ASTM)
    cuts = list(range(block, len(x), block))
    np.testing.assert_array_equal(canonical(streamed(x, cuts)), canonical(reference(x)))


def test_long_random_random_blocks_with_state_roundtrip():
    rng = np.random.default_rng(7)
    x = np.round(rng.standard_normal(30000) * 3)      # many plateaus and repeated values
    cuts = sorted(set(rng.integers(1, len(x), 400).tolist()))
    np.testing.assert_array_equal(canonical(streamed(x, cuts, state_roundtrip=True)),
                                  canonical(reference(x)))


signals = st.lists(st.one_of(st.integers(-4, 4).map(float),
                             st.floats(-1e6, 1e6, allow_nan=False, allow_subnormal=False)),
                   min_size=0, max_size=60)


@settings(max_examples=300, deadline=None)
@given(x=signals, data=st.data())
def test_property_any_split_equals_package(x, data):
    x = np.array(x, dtype=float)
    cuts = data.draw(st.lists(st.integers(1, max(len(x) - 1, 1)), max_size=12)) \
        if len(x) > 1 else []
    got = canonical(streamed(x, [c for c in cuts if 0 < c < len(x)]))
    np.testing.assert_array_equal(got, canonical(reference(x)))


@settings(max_examples=100, deadline=None)
@given(x=st.lists(st.integers(-3, 3).map(float), min_size=0, max_size=40))
def test_property_one_sample_blocks(x):
    x = np.array(x, dtype=float)
    got = canonical(streamed(x, list(range(1, len(x)))))
    np.testing.assert_array_equal(got, canonical(reference(x)))


@pytest.mark.parametrize('x', [[], [1.0], [1.0, 2.0], [5.0, 5.0, 5.0], [0.0, 1.0, 2.0, 3.0],
                               [3.0, 2.0, 1.0, 1.0], [0.0, 0.0, 1.0, 1.0, 0.0, 0.0]])
def test_edge_cases_match_package(x):
    np.testing.assert_array_equal(canonical(extract_cycles(x)), canonical(reference(x)))


def test_provisional_equals_finishing_now_and_does_not_change_state():
    x = np.random.default_rng(1).standard_normal(500)
    rf = StreamingRainflow()
    closed = rf.process(x[:300])
    prov = rf.provisional('half')
    np.testing.assert_array_equal(canonical(np.vstack([closed, prov])),
                                  canonical(reference(x[:300])))
    rest = rf.process(x[300:])
    np.testing.assert_array_equal(canonical(np.vstack([closed, rest, rf.finish()])),
                                  canonical(reference(x)))


def _damage(c, k=5.0):
    return float(np.sum(c[:, 2] * c[:, 0] ** k))


def test_repeat_rule_equals_steady_state_of_repeated_history():
    # Independent check with the package: D(x x x) - D(x x) is the damage one more repetition
    # adds in steady state; it equals closed(x) + the residue's repeat closure.
    x = np.random.default_rng(5).standard_normal(400)
    rf = StreamingRainflow()
    closed = rf.process(x)
    per_rep = np.vstack([closed[closed[:, 2] == 1.0], rf.finish('repeat')])
    assert np.all(per_rep[:, 2] == 1.0)
    d3 = _damage(reference(np.tile(x, 3)))
    d2 = _damage(reference(np.tile(x, 2)))
    assert _damage(per_rep) == pytest.approx(d3 - d2, rel=1e-9)


def test_repeat_cycles_of_simple_residue():
    # residue 0, 4, 1, 3 repeated: 0 4 1 3 0 4 1 3 -> cycles (1,3) range 2 and (0,4) range 4
    c = repeat_cycles([0.0, 4.0, 1.0, 3.0])
    assert sorted(c[:, 0].tolist()) == [2.0, 4.0]


def test_bad_input_and_state():
    rf = StreamingRainflow()
    with pytest.raises(BlockError, match='finite values'):
        rf.process([1.0, np.nan])
    with pytest.raises(ParameterError, match='residue'):
        rf.provisional('third')
    with pytest.raises(StateError, match='not a rainflow state'):
        rf.set_state({'kind': 'other'})
    rf.finish()
    with pytest.raises(StateError, match='finished'):
        rf.process([1.0])


@settings(max_examples=300, deadline=None)
@given(x=signals, data=st.data())
def test_property_vectorised_prepass_on_tiny_inputs(x, data):
    # Force the vectorised local-cycle pre-pass on every block, however small, so that the
    # property test exercises it too (by default it only runs on >= 256 reversals).
    import fatigue_node.rainflow as mod
    original = mod._remove_local_cycles
    mod._remove_local_cycles = lambda si, sv: original(si, sv, min_fraction=0.0, min_points=4)
    try:
        x = np.array(x, dtype=float)
        cuts = data.draw(st.lists(st.integers(1, max(len(x) - 1, 1)), max_size=6)) \
            if len(x) > 1 else []
        got = canonical(streamed(x, [c for c in cuts if 0 < c < len(x)]))
    finally:
        mod._remove_local_cycles = original
    np.testing.assert_array_equal(got, canonical(reference(x)))


def test_long_random_large_blocks_use_prepass():
    x = np.round(np.random.default_rng(9).standard_normal(60000) * 4)
    np.testing.assert_array_equal(canonical(streamed(x, [7000, 7001, 23456, 40000])),
                                  canonical(reference(x)))
