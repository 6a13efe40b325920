"""RainflowBank (streaming rainflow vectorised across probes) against the `rainflow` package."""
import json

import numpy as np
import pytest
import rainflow
from hypothesis import given, settings, strategies as st

from fatigue_node.rainflow import StreamingRainflow
from fatigue_node.rainflow_bank import RainflowBank
from msg_tools.errors import ParameterError


def reference(x):
    return np.array(list(rainflow.extract_cycles(list(x))), dtype=float).reshape(-1, 5)


def per_signal(cycles, owner, finals, p):
    return np.vstack([cycles[owner == p], finals[p]])


def canonical(c):
    return c[np.lexsort((c[:, 4], c[:, 3]))]


def sorted_rows(c):
    return c[np.lexsort(c.T[::-1])]


def signals(seed, n=4000, P=5):
    rng = np.random.default_rng(seed)
    x = np.cumsum(rng.standard_normal((n, P)), axis=0) * 0.2 + rng.standard_normal((n, P))
    x = np.round(x, 1)                      # repeated values and plateaus
    x[100:130] = x[100]                     # a long plateau on every signal
    return x


def streamed(x, edges, roundtrip=False):
    bank = RainflowBank(x.shape[1])
    cs, os_ = [], []
    for a, b in zip(edges[:-1], edges[1:]):
        c, o = bank.process(x[a:b])
        cs.append(c)
        os_.append(o)
        if roundtrip:
            state = json.loads(json.dumps(bank.get_state()))
            bank = RainflowBank(x.shape[1])
            bank.set_state(state)
    finals = bank.finish('half')
    return np.vstack(cs), np.concatenate(os_), finals


@pytest.mark.parametrize('block', [1, 3, 1000, 4000])
def test_equals_package_for_any_block(block):
    x = signals(1)
    if block == 1:
        x = x[:600]
    edges = list(range(0, x.shape[0], block)) + [x.shape[0]]
    c, o, finals = streamed(x, edges)
    for p in range(x.shape[1]):
        np.testing.assert_array_equal(canonical(per_signal(c, o, finals, p)),
                                      canonical(reference(x[:, p])))


@settings(max_examples=40, deadline=None)
@given(st.lists(st.integers(-3, 3), min_size=0, max_size=60),
       st.lists(st.integers(1, 8), min_size=1, max_size=12))
def test_random_splits_hypothesis(values, sizes):
    x = np.array(values, dtype=float).reshape(-1, 1)
    edges = [0]
    while edges[-1] < x.shape[0]:
        edges.append(min(x.shape[0], edges[-1] + sizes[len(edges) % len(sizes)]))
    if len(edges) == 1:
        edges.append(0)
    c, o, finals = streamed(x, edges)
    np.testing.assert_array_equal(canonical(per_signal(c, o, finals, 0)),
                                  canonical(reference(x[:, 0])))


def test_provisional_half_is_each_counters_provisional():
    """The bank's provisional half cycles (all probes at once) are, probe by probe, the ones a
    lone StreamingRainflow fed the same samples adds with ``provisional('half')``.
    """
    x = signals(2, n=3000)
    bank = RainflowBank(5)
    lone = [StreamingRainflow() for _ in range(5)]
    for s in range(0, 3000, 250):
        bank.process(x[s:s + 250])
        for p, rf in enumerate(lone):
            rf.process(x[s:s + 250, p])
        c, o = bank.provisional_half()
        for p, rf in enumerate(lone):
            np.testing.assert_array_equal(sorted_rows(c[o == p]),
                                          sorted_rows(rf.provisional('half')[:, :3]))


def test_state_roundtrip_any_split():
    x = signals(3, n=2500)
    edges = [0, 1, 2, 5, 700, 1300, 2500]
    c, o, finals = streamed(x, edges, roundtrip=True)
    for p in range(x.shape[1]):
        np.testing.assert_array_equal(canonical(per_signal(c, o, finals, p)),
                                      canonical(reference(x[:, p])))


def test_repeat_rule_through_bank_counter():
    x = signals(4, n=1500)
    bank = RainflowBank(5)
    bank.process(x)
    for p in range(5):
        rf = StreamingRainflow()
        rf.process(x[:, p])
        np.testing.assert_array_equal(canonical(bank.counter(p).provisional('repeat')),
                                      canonical(rf.provisional('repeat')))


def test_bad_arguments():
    with pytest.raises(ParameterError, match='n_signals'):
        RainflowBank(0)
    bank = RainflowBank(2)
    with pytest.raises(ParameterError, match='counters'):
        bank.set_state(RainflowBank(3).get_state())


def test_underflowed_slope_product_matches_package():
    """A slope product that underflows to -0.0 hides a reversal from the reference too; the
    zero-range pair it leaves must be counted as the package counts it (found by hypothesis).
    """
    x = np.array([0.0, -1.0, 0.0, -3.5890499126079693e-298, 0.0, -1.0, 0.0])[:, None]
    for cut in range(1, 7):
        c, o, finals = streamed(x, [0, cut, 7])
        got = per_signal(c, o, finals, 0)
        np.testing.assert_array_equal(canonical(got), canonical(reference(x[:, 0])))
