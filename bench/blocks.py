"""Conversion speed of signal blocks: to_block / from_block (and through CDR serialization).

Measures 10^6 samples x 9 channels (the /road/profile layout) in blocks of 1000 samples, and,
side by side, the naive per-element path (assigning a Python list to the message, reading it
back with a list comprehension) as the baseline. Last line: one JSON object.
"""
from __future__ import annotations

import json
import time

import numpy as np


def main() -> dict:
    from rclpy.serialization import deserialize_message, serialize_message
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension

    from msg_tools.blocks import from_block, to_block

    n_total, block, c = 1_000_000, 1000, 9
    dt = 0.001
    channels = ('t', 'z_fl', 'z_fr', 'z_rl', 'z_rr', 'zd_fl', 'zd_fr', 'zd_rl', 'zd_rr')
    rng = np.random.default_rng(1)
    data = rng.standard_normal((n_total, c))
    data[:, 0] = np.arange(n_total) * dt
    blocks = [data[i:i + block] for i in range(0, n_total, block)]

    t0 = time.perf_counter()
    msgs = [to_block(b, channels, dt=dt) for b in blocks]
    t_to = time.perf_counter() - t0
    t0 = time.perf_counter()
    back = [from_block(m, channels, dt=dt) for m in msgs]
    t_from = time.perf_counter() - t0
    exact = all(b.samples.tobytes() == o.tobytes() for b, o in zip(back, blocks))
    t0 = time.perf_counter()
    raws = [serialize_message(m) for m in msgs]
    back2 = [from_block(deserialize_message(r, Float64MultiArray), channels, dt=dt)
             for r in raws]
    t_cdr = time.perf_counter() - t0
    exact = exact and all(b.samples.tobytes() == o.tobytes() for b, o in zip(back2, blocks))

    # Baseline: the per-element path a naive node would take, on a tenth of the data.
    sub = blocks[:100]
    t0 = time.perf_counter()
    for b in sub:
        m = Float64MultiArray()
        m.layout.dim = [MultiArrayDimension(label='sample', size=block, stride=block * c),
                        MultiArrayDimension(label=','.join(channels), size=c, stride=c)]
        m.data = [float(v) for v in b.ravel()]
        _ = np.array([v for v in m.data]).reshape(block, c)
    t_naive = (time.perf_counter() - t0) * (len(blocks) / len(sub))

    result = {
        'samples': n_total, 'channels': c, 'block_size': block,
        'to_block_samples_per_s': n_total / t_to,
        'from_block_samples_per_s': n_total / t_from,
        'round_trip_samples_per_s': n_total / (t_to + t_from),
        'cdr_round_trip_samples_per_s': n_total / t_cdr,
        'naive_round_trip_samples_per_s': n_total / t_naive,
        'ratio_vs_naive': t_naive / (t_to + t_from),
        'bit_exact': bool(exact),
    }
    print(f'to_block   {result["to_block_samples_per_s"]:.3e} samples/s')
    print(f'from_block {result["from_block_samples_per_s"]:.3e} samples/s')
    print(f'via CDR    {result["cdr_round_trip_samples_per_s"]:.3e} samples/s (serialize + '
          f'deserialize + convert)')
    print(f'naive      {result["naive_round_trip_samples_per_s"]:.3e} samples/s -> '
          f'{result["ratio_vs_naive"]:.0f}x faster')
    print(json.dumps(result))
    return result


if __name__ == '__main__':
    from _cli import run
    run(main, takes_args=False, usage='usage: python bench/blocks.py [--json]')
