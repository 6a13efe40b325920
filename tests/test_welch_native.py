"""Native streaming Welch worker (fatigue_node/_welch.c) vs scipy, numpy and the numpy path."""
import copy
import gc
import json
import os
import pickle

import numpy as np
import pytest
import scipy.signal as ss

from fatigue_node import spectral
from fatigue_node.spectral import StreamingWelch
from msg_tools.errors import ParameterError, StateError

native = pytest.mark.skipif(spectral.native_welch() is None, reason='_welch not built')


def _numpy_path(monkeypatch):
    monkeypatch.setattr(spectral, 'native_welch', lambda: None)


def _feed(w, x, sizes):
    i = 0
    for m in sizes:
        w.process(x[i:i + m])
        i += m
    w.process(x[i:])


def _threads():
    return len(os.listdir('/proc/self/task'))


@native
@pytest.mark.parametrize('nperseg', [8, 16, 64, 256, 1024, 4096])
@pytest.mark.parametrize('P', [1, 32])
def test_native_equals_scipy_welch_any_split(nperseg, P):
    rng = np.random.default_rng(nperseg + P)
    n = 6 * nperseg + 3 if P == 32 else 40 * nperseg + 5
    x = rng.standard_normal((n, P)) * 1e8 + 5e7
    f, G = ss.welch(x, fs=500.0, window='hann', nperseg=nperseg, noverlap=nperseg // 2,
                    detrend='constant', scaling='density', axis=0)
    splits = [[n], [1] * 50 + [nperseg // 2 + 1] * 3, list(rng.integers(0, 3 * nperseg, 30))]
    psds = []
    for sizes in splits:
        w = StreamingWelch(P, 500.0, nperseg)
        assert w._native is not None
        _feed(w, x, sizes)
        np.testing.assert_allclose(w.frequencies, f)
        np.testing.assert_allclose(w.psd(), G, rtol=1e-12, atol=1e-12 * G.max())
        assert w.n == n and w.segments == (n - nperseg) // (nperseg // 2) + 1
        psds.append(w.psd())
    # one call = one group: a single call's sum is split independent up to the grouping only
    w = StreamingWelch(P, 500.0, nperseg)
    _feed(w, x, splits[1])
    np.testing.assert_array_equal(w.psd(), psds[1])          # deterministic bits


@native
@pytest.mark.parametrize('nperseg', [8, 32, 512, 2048])
def test_native_periodogram_matches_numpy_rfft(nperseg):
    """One segment per channel: the native |X|^2 vs np.fft.rfft to ~1e-13 of the maximum."""
    P = 5
    x = np.random.default_rng(nperseg).standard_normal((nperseg, P)) * np.arange(1, P + 1)
    x[:, 2] += np.sin(2 * np.pi * 7 * np.arange(nperseg) / nperseg) * 1e3   # a dominant line
    w = StreamingWelch(P, 1.0, nperseg)
    w.process(x)
    win = 0.5 - 0.5 * np.cos(2 * np.pi * np.arange(nperseg) / nperseg)
    X = np.fft.rfft((x - x.mean(axis=0)) * win[:, None], axis=0)
    p = np.abs(X) ** 2 / np.sum(win ** 2)
    p[1:-1] *= 2
    err = np.abs(w.psd() - p).max(axis=0) / p.max(axis=0)
    assert err.max() < 1e-13


@native
@pytest.mark.parametrize('P', [1, 2, 3, 32])
def test_native_static_mean_sum_bit_equal_to_numpy(P, monkeypatch):
    rng = np.random.default_rng(P)
    x = rng.standard_normal((7000, P)) * 10.0 ** rng.uniform(-3, 9, (7000, P))
    sizes = [0, 1, 7, 8, 9, 127, 128, 129, 1000, 2500, 3]
    w = StreamingWelch(P, 100.0, 64)
    _feed(w, x, sizes)
    w.process(np.asfortranarray(x[:300]))                   # numpy's order for this layout
    w.process(x[:600:2])                                    # strided
    ref = np.zeros(P)
    i = 0
    for m in sizes + [len(x) - sum(sizes)]:
        ref += x[i:i + m].sum(axis=0)
        i += m
    ref += np.asfortranarray(x[:300]).sum(axis=0)
    ref += x[:600:2].sum(axis=0)
    np.testing.assert_array_equal(w._mean_sum(), ref)
    np.testing.assert_array_equal(w.mean(), ref / w.n)
    _numpy_path(monkeypatch)
    v = StreamingWelch(P, 100.0, 64)
    _feed(v, x, sizes)
    v.process(np.asfortranarray(x[:300]))
    v.process(x[:600:2])
    np.testing.assert_array_equal(v.mean(), w.mean())
    np.testing.assert_allclose(v.psd(), w.psd(), rtol=1e-12)


@native
def test_state_round_trip_and_moves_between_native_and_numpy(monkeypatch):
    x = np.random.default_rng(3).standard_normal((30000, 4)) * 1e6
    ref = StreamingWelch(4, 1000.0, 1024)
    _feed(ref, x, [700] * 40)
    a = StreamingWelch(4, 1000.0, 1024)
    _feed(a, x[:13000], [700] * 18)
    state = json.loads(json.dumps(a.get_state()))
    b = StreamingWelch(4, 1000.0, 1024)                      # native again
    b.set_state(state)
    _feed(b, x[13000:], [])
    np.testing.assert_allclose(b.psd(), ref.psd(), rtol=1e-12)
    assert b.get_state()['buf'] == ref.get_state()['buf']
    _numpy_path(monkeypatch)
    c = StreamingWelch(4, 1000.0, 1024)                      # numpy path from a native state
    assert c._native is None
    c.set_state(state)
    _feed(c, x[13000:20000], [300] * 10)
    state2 = json.loads(json.dumps(c.get_state()))
    monkeypatch.undo()
    d = StreamingWelch(4, 1000.0, 1024)                      # native from a numpy state
    assert d._native is not None
    d.set_state(state2)
    d.process(x[20000:])
    np.testing.assert_allclose(d.psd(), ref.psd(), rtol=1e-12)
    np.testing.assert_allclose(d.mean(), x.mean(axis=0), rtol=1e-12)
    assert d.n == ref.n and d.segments == ref.segments
    with pytest.raises(StateError, match='another PSD'):
        StreamingWelch(3, 1000.0, 1024).set_state(state)
    bad = dict(state, psd_sum=[[0.0] * 4] * 3)
    with pytest.raises(StateError, match='psd_sum of shape'):
        d.set_state(bad)


@native
def test_deepcopy_and_pickle_with_blocks_in_flight():
    x = np.random.default_rng(6).standard_normal((40000, 3))
    w = StreamingWelch(3, 1000.0, 256)
    _feed(w, x[:30000], [1000] * 29)
    ref = StreamingWelch(3, 1000.0, 256)
    _feed(ref, x, [1000] * 40)
    for other in (copy.deepcopy(w), pickle.loads(pickle.dumps(w))):
        assert other._native is not None and other._native is not w._native
        _feed(other, x[30000:], [1000] * 9)
        np.testing.assert_array_equal(other.psd(), ref.psd())
        np.testing.assert_array_equal(other.mean(), ref.mean())


@native
def test_many_estimators_and_their_threads_are_joined():
    gc.collect()
    before = _threads()
    ws = [StreamingWelch(2, 100.0, 64) for _ in range(40)]
    assert _threads() == before + 40
    x = np.random.default_rng(1).standard_normal((5000, 2))
    for w in ws:
        w.process(x)
    psds = [w.psd() for w in ws]
    for p in psds[1:]:
        np.testing.assert_array_equal(p, psds[0])
    for w in ws[::2]:                                       # die with blocks still queued
        w.process(x)
    del ws, w
    gc.collect()
    assert _threads() == before


@native
def test_non_power_of_two_falls_back_to_the_python_path():
    x = np.random.default_rng(2).standard_normal((3000, 2))
    w = StreamingWelch(2, 10.0, 100)
    assert w._native is None
    _feed(w, x, [333] * 5)
    f, G = ss.welch(x, fs=10.0, nperseg=100, axis=0)
    np.testing.assert_allclose(w.psd(), G, rtol=1e-12)


@native
def test_bad_arguments_named():
    mod = spectral.native_welch()
    win = np.ones(64)
    with pytest.raises(ValueError, match='nperseg: expected a power of two'):
        mod.Welch(2, 48, np.ones(48), 1.0)
    with pytest.raises(ValueError, match='n_channels'):
        mod.Welch(0, 64, win, 1.0)
    with pytest.raises(ValueError, match='window: expected 64 items'):
        mod.Welch(2, 64, np.ones(32), 1.0)
    with pytest.raises(ValueError, match='window: expected float64'):
        mod.Welch(2, 64, np.ones(64, dtype=np.float32), 1.0)
    with pytest.raises(ValueError, match='scale'):
        mod.Welch(2, 64, win, -1.0)
    w = mod.Welch(2, 64, win, 1.0)
    with pytest.raises(ValueError, match='x: expected a multiple of n_channels = 2'):
        w.push(np.ones(3))
    with pytest.raises(ValueError, match='x: expected a C-contiguous'):
        w.push(np.ones((4, 4))[:, ::2])
    with pytest.raises(ValueError, match='block_sum: expected n_channels = 2'):
        w.push(np.ones(4), np.ones(3))
    with pytest.raises(ValueError, match='load: psd_sum'):
        w.load(np.ones(3), np.ones(2), np.ones(0))
    with pytest.raises(ParameterError, match='spectral_nperseg'):
        StreamingWelch(2, 100.0, 4)
    with pytest.raises(ValueError, match='reshape'):
        StreamingWelch(2, 100.0, 64).process(np.ones(19))


def test_numpy_path_when_native_switched_off(monkeypatch):
    _numpy_path(monkeypatch)
    x = np.random.default_rng(5).standard_normal((5000, 2))
    w = StreamingWelch(2, 100.0, 256)
    assert w._native is None
    _feed(w, x, [700] * 6)
    f, G = ss.welch(x, fs=100.0, nperseg=256, axis=0)
    np.testing.assert_allclose(w.psd(), G, rtol=1e-10)
    other = pickle.loads(pickle.dumps(w))
    np.testing.assert_array_equal(other.psd(), w.psd())


@native
@pytest.mark.parametrize('nperseg', [8, 16, 64, 1024, 4096, 65536])
def test_native_radix4_fft_matches_numpy_rfft_and_lanes_agree(nperseg):
    """The radix-4 FFT (both parities of log2(nperseg/2)) vs np.fft.rfft to 1e-13 of the
    maximum; the same channel gives the same bits in every lane (lane-wise IEEE arithmetic)."""
    P = 6
    rng = np.random.default_rng(nperseg + 1)
    col = rng.standard_normal(nperseg) * 1e3 + 10.0
    x = np.repeat(col[:, None], P, axis=1)
    x[:, 5] = rng.standard_normal(nperseg)
    w = StreamingWelch(P, 1.0, nperseg)
    w.process(x)
    got = w.psd()
    for p in range(1, 5):                                  # lanes 1..3 and the second vector
        np.testing.assert_array_equal(got[:, p], got[:, 0])
    win = 0.5 - 0.5 * np.cos(2 * np.pi * np.arange(nperseg) / nperseg)
    X = np.fft.rfft((x - x.mean(axis=0)) * win[:, None], axis=0)
    ref = np.abs(X) ** 2 / np.sum(win ** 2)
    ref[1:-1] *= 2
    err = np.abs(got - ref).max(axis=0) / ref.max(axis=0)
    assert err.max() < 1e-13
