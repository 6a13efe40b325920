"""RainflowBank (C kernels and numpy) against the `rainflow` package and against each other."""
import json

import numpy as np
import pytest
import rainflow
from hypothesis import given, settings, strategies as st

from fatigue_node import compiled
from fatigue_node.rainflow_bank import RainflowBank

compiled_kernels = compiled.kernels
from msg_tools.errors import ParameterError

needs_c = pytest.mark.skipif(compiled_kernels() is None, reason='C kernels not built')
BACKENDS = ['numpy', pytest.param('compiled', marks=needs_c)]


def reference(x):
    return np.array(list(rainflow.extract_cycles(list(x))), dtype=float).reshape(-1, 5)


def per_signal(cycles, owner, finals, p):
    return np.vstack([cycles[owner == p], finals[p]])


def canonical(c):
    return c[np.lexsort((c[:, 4], c[:, 3]))]


def signals(seed, n=4000, P=5):
    rng = np.random.default_rng(seed)
    x = np.cumsum(rng.standard_normal((n, P)), axis=0) * 0.2 + rng.standard_normal((n, P))
    x = np.round(x, 1)                      # repeated values and plateaus
    x[100:130] = x[100]                     # a long plateau on every signal
    return x


def streamed(backend, x, edges, roundtrip=False):
    bank = RainflowBank(x.shape[1], backend)
    cs, os_ = [], []
    for a, b in zip(edges[:-1], edges[1:]):
        c, o = bank.process(x[a:b])
        cs.append(c)
        os_.append(o)
        if roundtrip:
            state = json.loads(json.dumps(bank.get_state()))
            other = 'numpy' if backend == 'compiled' else backend
            bank = RainflowBank(x.shape[1], other if roundtrip == 'swap' else backend)
            bank.set_state(state)
    finals = bank.finish('half')
    return np.vstack(cs), np.concatenate(os_), finals


@pytest.mark.parametrize('backend', BACKENDS)
@pytest.mark.parametrize('block', [1, 3, 1000, 4000])
def test_equals_package_for_any_block(backend, block):
    x = signals(1)
    if block == 1:
        x = x[:600]
    edges = list(range(0, x.shape[0], block)) + [x.shape[0]]
    c, o, finals = streamed(backend, x, edges)
    for p in range(x.shape[1]):
        got = per_signal(c, o, finals, p)
        if backend == 'compiled':          # the sequential kernel emits in the package's order
            np.testing.assert_array_equal(got, reference(x[:, p]))
        else:
            np.testing.assert_array_equal(canonical(got), canonical(reference(x[:, p])))


@needs_c
@settings(max_examples=40, deadline=None)
@given(st.lists(st.integers(-3, 3), min_size=0, max_size=60),
       st.lists(st.integers(1, 8), min_size=1, max_size=12))
def test_compiled_random_splits_hypothesis(values, sizes):
    x = np.array(values, dtype=float).reshape(-1, 1)
    edges = [0]
    while edges[-1] < x.shape[0]:
        edges.append(min(x.shape[0], edges[-1] + sizes[len(edges) % len(sizes)]))
    if len(edges) == 1:
        edges.append(0)
    c, o, finals = streamed('compiled', x, edges)
    np.testing.assert_array_equal(per_signal(c, o, finals, 0), reference(x[:, 0]))


@needs_c
def test_provisional_half_same_multiset_in_both_backends():
    x = signals(2, n=3000)
    a, b = RainflowBank(5, 'compiled'), RainflowBank(5, 'numpy')
    for s in range(0, 3000, 250):
        a.process(x[s:s + 250])
        b.process(x[s:s + 250])
        pa, oa = a.provisional_half()
        pb, ob = b.provisional_half()
        for p in range(5):
            A, B = pa[oa == p], pb[ob == p]
            np.testing.assert_array_equal(A[np.lexsort(A.T[::-1])], B[np.lexsort(B.T[::-1])])


@needs_c
@pytest.mark.parametrize('roundtrip', [True, 'swap'])
def test_state_roundtrip_and_between_backends(roundtrip):
    x = signals(3, n=2500)
    edges = [0, 1, 2, 5, 700, 1300, 2500]
    c, o, finals = streamed('compiled', x, edges, roundtrip=roundtrip)
    for p in range(x.shape[1]):
        np.testing.assert_array_equal(canonical(per_signal(c, o, finals, p)),
                                      canonical(reference(x[:, p])))


def test_repeat_rule_through_bank_counter():
    x = signals(4, n=1500)
    for backend in [b if isinstance(b, str) else b.values[0] for b in BACKENDS]:
        if backend == 'compiled' and compiled_kernels() is None:
            continue
        bank = RainflowBank(5, backend)
        bank.process(x)
        from fatigue_node.rainflow import StreamingRainflow
        for p in range(5):
            rf = StreamingRainflow()
            rf.process(x[:, p])
            np.testing.assert_array_equal(canonical(bank.counter(p).provisional('repeat')),
                                          canonical(rf.provisional('repeat')))


def test_bad_arguments():
    with pytest.raises(ParameterError, match='rainflow_backend'):
        RainflowBank(3, 'fortran')
    with pytest.raises(ParameterError, match='n_signals'):
        RainflowBank(0)


def test_compiled_unavailable_is_a_clear_error(monkeypatch):
    monkeypatch.setattr(compiled, 'kernels', lambda: None)
    assert RainflowBank(2).backend == 'numpy'
    with pytest.raises(ParameterError, match='not built'):
        RainflowBank(2, 'compiled')


@needs_c
def test_kernel_checks_its_buffers():
    k = compiled_kernels()
    x = np.zeros((4, 2))
    good = dict(x_last=np.zeros(2), d_last=np.zeros(2), rv=np.zeros((2, 8)),
                ri=np.zeros((2, 8), dtype=np.int64), rlen=np.ones(2, dtype=np.int64))
    cyc, own, hv = np.empty((8, 5)), np.empty(8, dtype=np.int64), np.empty(8)
    with pytest.raises(ValueError, match='ri: expected int64'):
        k.rainflow_block(x, 4, 2, 2, good['x_last'], good['d_last'], good['rv'],
                         np.zeros((2, 8)), good['rlen'], 8, cyc, 8, own, hv)
    with pytest.raises(ValueError, match='x: expected a C-contiguous'):
        k.rainflow_block(np.zeros((2, 4)).T, 4, 2, 2, good['x_last'], good['d_last'],
                         good['rv'], good['ri'], good['rlen'], 8, cyc, 8, own, hv)
    with pytest.raises(ValueError, match='cyc: expected at least'):
        k.rainflow_block(x, 4, 2, 2, good['x_last'], good['d_last'], good['rv'], good['ri'],
                         good['rlen'], 8, cyc, 100, own, hv)


@pytest.mark.parametrize('backend', BACKENDS)
def test_underflowed_slope_product_matches_package(backend):
    """A slope product that underflows to -0.0 hides a reversal from the reference too; the
    zero-range pair it leaves must be counted as the package counts it (found by hypothesis)."""
    x = np.array([0.0, -1.0, 0.0, -3.5890499126079693e-298, 0.0, -1.0, 0.0])[:, None]
    for cut in range(1, 7):
        c, o, finals = streamed(backend, x, [0, cut, 7])
        got = per_signal(c, o, finals, 0)
        np.testing.assert_array_equal(canonical(got), canonical(reference(x[:, 0])))


@needs_c
@pytest.mark.parametrize('P', [1, 5, 32, 70])
def test_vector_and_plain_kernels_give_the_same_cycles(P):
    """The AVX2 build of the kernel (four signals per vector, turning signals from a bit mask,
    64 per word) and the plain loop give the same cycles in the same order, plateaus and
    signals beyond the vector width included."""
    from fatigue_node import compiled
    k = compiled.kernels()
    rng = np.random.default_rng(P)
    x = np.round(rng.standard_normal((3000, P)).cumsum(axis=0), 1)     # plateaus
    out = []
    for simd in (True, False):
        previous = k._simd(simd)
        try:
            bank = RainflowBank(P, 'compiled')
            parts = [bank.process(x[a:a + 700]) for a in range(0, 3000, 700)]
            out.append((np.vstack([c for c, _ in parts]), np.concatenate([o for _, o in parts]),
                        bank.get_state()))
        finally:
            k._simd(previous)
    np.testing.assert_array_equal(out[0][0], out[1][0])
    np.testing.assert_array_equal(out[0][1], out[1][1])
    assert out[0][2] == out[1][2]
