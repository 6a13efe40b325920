"""Road generation speed: the streaming RoadProfileSource against the thesis' one-shot IFFT.

Peer: the method of the thesis' Appendix C (Inamdar): one inverse FFT of N = 2^k points on the
*temporal* grid with random phases, a single track, rear = front shifted by a rounded number
of samples, not streamable. Ours: four wheels + rates, two correlated tracks, exact delay,
streamed in blocks. Figures in samples/s (one sample = one time step, all channels).
Last line: one JSON object.
"""
from __future__ import annotations

import json
import math
import time

import numpy as np

from suspension_sim.road import ISO8608_CLASSES, RoadProfileSource, displacement_psd

DURATION = 120.0
DT = 0.001
V = 60 / 3.6


def thesis_ifft(n_samples: int, dt: float, seed: int) -> np.ndarray:
    """Appendix C: U(f_k) = sqrt(G(f_k) N H / 2) e^{i theta}, u = real(ifft(U)) / H."""
    N = 1 << math.ceil(math.log2(n_samples))
    f = np.arange(N // 2 + 1) / (N * dt)
    G = np.zeros_like(f)
    G[1:] = displacement_psd(f[1:] / V, ISO8608_CLASSES['D']) / V     # temporal PSD [m^2/Hz]
    theta = np.random.default_rng(seed).uniform(0, 2 * np.pi, f.size)
    U = np.sqrt(G * N * dt / 2) * np.exp(1j * theta)
    U[0] = 0
    u = np.fft.irfft(U, n=N) * N / dt / N          # ifft's 1/N is inside irfft
    lag = int(round(2.8 / V / dt))
    front = u[:n_samples]
    rear = np.concatenate([np.zeros(lag), u[:n_samples - lag]])
    return np.column_stack([np.arange(n_samples) * dt, front, front, rear, rear])


def bench_source(block_size: int) -> float:
    src = RoadProfileSource({'duration': DURATION, 'dt': DT, 'block_size': block_size})
    t0 = time.perf_counter()
    n = 0
    while (b := src.next_block()) is not None:
        n += b.n
    return n / (time.perf_counter() - t0)


def main():
    n = int(round(DURATION / DT))
    res = {'duration_s': DURATION, 'dt_s': DT, 'samples': n}
    for bs in (500, 20_000):
        res[f'stream_block_{bs}_samples_per_s'] = max(bench_source(bs) for _ in range(2))
    t0 = time.perf_counter()
    thesis_ifft(n, DT, 1)
    res['thesis_ifft_samples_per_s'] = n / (time.perf_counter() - t0)
    res['ratio_stream500_vs_thesis_ifft'] = (res['stream_block_500_samples_per_s'] /
                                             res['thesis_ifft_samples_per_s'])
    res['real_time_factor_at_block_500'] = res['stream_block_500_samples_per_s'] * DT
    for k, v in res.items():
        print(f'{k:40s} {v:.4g}' if isinstance(v, float) else f'{k:40s} {v}')
    print(json.dumps(res))
    return res


if __name__ == '__main__':
    from _cli import run
    run(main, takes_args=False, usage='usage: python bench/road.py [--json]')
