"""Rainflow throughput: fatigue_node's streaming counter vs the `rainflow` package, side by side.

Wide-band signal: 10^6 samples of Gaussian white noise (about 2/3 of the samples are
reversals, the hardest case for a counter). Both count the whole signal; the cycles are
checked equal (as multisets with their start/end indices). The streaming counter is also run
in 10^4-sample blocks, alone and through :class:`~fatigue_node.rainflow_bank.RainflowBank` (what
the fatigue stage uses; vectorised across probes). Last line: one JSON object with the timings
and the ratios.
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
from fatigue_node.rainflow_bank import RainflowBank  # noqa: E402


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

    def bank():
        b = RainflowBank(1)
        parts = [b.process(x[a:a + block, None])[0] for a in range(0, n, block)]
        return np.vstack(parts + b.finish('half'))

    t_bank, ours_bank = _best(bank, 3)
    same_bank = bool(np.array_equal(r, canonical(ours_bank)))
    result.update(bank_blocks_s=t_bank, ratio_bank_blocks=t_ref / t_bank,
                  same_cycles_bank=same_bank)
    print(f'RainflowBank ({block}-sample blocks): {t_bank:.3f} s, {t_ref / t_bank:.1f}x; '
          f'identical: {same_bank}')
    print(json.dumps(result))
    return result


if __name__ == '__main__':
    from _cli import run
    run(main, takes_args=False, usage='usage: python bench/rainflow.py [--json]')
