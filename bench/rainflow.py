"""Rainflow throughput: fatigue_node's streaming counter vs the `rainflow` package, side by side.

Wide-band signal: 10^6 samples of Gaussian white noise (about 2/3 of the samples are
reversals, the hardest case for a counter). Both count the whole signal; the cycles are
checked equal (as multisets with their start/end indices). The streaming counter is also run
in 10^4-sample blocks. Last line: one JSON object with the timings and the ratio.
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

# This script is itself named rainflow.py: drop its directory from the path so that
# `import rainflow` finds the package, not this file.
sys.path[:] = [p for p in sys.path if Path(p or '.').resolve() != Path(__file__).resolve().parent]

import numpy as np  # noqa: E402
import rainflow  # noqa: E402

from fatigue_node.rainflow import StreamingRainflow, extract_cycles  # noqa: E402
from fatigue_node.rainflow_bank import RainflowBank, default_backend  # noqa: E402


def _best(fn, repeat):
    best, out = float('inf'), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def canonical(c):
    c = np.asarray(c, dtype=float).reshape(-1, 5)
    return c[np.lexsort((c[:, 4], c[:, 3]))]


def main(n: int = 1_000_000, block: int = 10_000) -> dict:
    x = np.random.default_rng(2024).standard_normal(n)
    t_ref, ref = _best(lambda: list(rainflow.extract_cycles(x)), 2)
    t_ours, ours = _best(lambda: extract_cycles(x), 3)

    def blocks():
        rf = StreamingRainflow()
        parts = [rf.process(x[a:a + block]) for a in range(0, n, block)]
        return np.vstack(parts + [rf.finish()])

    t_blocks, ours_b = _best(blocks, 3)
    r = canonical(ref)
    same = bool(np.array_equal(r, canonical(ours)) and np.array_equal(r, canonical(ours_b)))
    result = {'samples': n, 'cycles': len(ref), 'rainflow_package_s': t_ref,
              'fatigue_node_s': t_ours, 'fatigue_node_blocks_s': t_blocks, 'block': block,
              'ratio': t_ref / t_ours, 'ratio_blocks': t_ref / t_blocks, 'same_cycles': same}
    print(f'rainflow {rainflow.__version__}: {t_ref:.3f} s; fatigue_node numpy: {t_ours:.3f} s '
          f'(whole), {t_blocks:.3f} s ({block}-sample blocks); {len(ref)} cycles, '
          f'identical: {same}')
    print(f'numpy path: {t_ref / t_ours:.1f}x (whole), {t_ref / t_blocks:.1f}x (blocks)')
    if default_backend() == 'compiled':
        # The back end the fatigue stage uses: the C kernel (RainflowBank), in the same blocks.
        def bank():
            b = RainflowBank(1, 'compiled')
            parts = [b.process(x[a:a + block, None])[0] for a in range(0, n, block)]
            return np.vstack(parts + b.finish('half'))

        t_c, ours_c = _best(bank, 3)
        same_c = bool(np.array_equal(np.asarray(ref, dtype=float), ours_c))   # same order too
        result.update(compiled_blocks_s=t_c, ratio_compiled_blocks=t_ref / t_c,
                      same_cycles_compiled=same_c)
        print(f'C kernel ({block}-sample blocks): {t_c:.3f} s, {t_ref / t_c:.1f}x; identical '
              f'cycles in the same order: {same_c}')
    print(json.dumps(result))
    return result


if __name__ == '__main__':
    main()
