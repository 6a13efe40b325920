"""Simulation speed: the streaming FOH simulator (modal fast path) against scipy.signal.lsim.

Same 14-state full-car model (the displacement-form equations of motion of
tests/reference_models.py, thesis Table 3-2 parameters) and the same input: a random road
(four elevations + rates, 1 kHz, 60 s). lsim (FOH interpolation, its default) runs the whole
signal in one call; ours streams it in blocks of BLOCK samples with explicit state. Both
return the 9 body outputs. The 15-state bond-graph model (with state outputs) is timed too.
Single-threaded BLAS for both (the machine is shared). Last line: one JSON object.
"""
from __future__ import annotations

import os

os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')     # before numpy is imported

import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import scipy.signal  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'tests'))

import reference_models  # noqa: E402

from suspension_sim.lti import FOHSimulator, StateSpace  # noqa: E402
from suspension_sim.vehicle import (BODY_OUTPUTS, build_vehicle_model,  # noqa: E402
                                    validate_vehicle_params)

DT = 0.001
DURATION = 60.0
BLOCK = 10000
REPEATS = 15          # ours is fast: many repeats make its minimum stable on a shared machine


def road(n: int) -> np.ndarray:
    rng = np.random.default_rng(7)
    z = np.cumsum(rng.normal(size=(n, 4)), axis=0) * 1e-4
    return np.hstack([z, np.gradient(z, DT, axis=0)])


def best(fn, repeats=REPEATS, cpu=False):
    """Fastest of ``repeats`` runs [s]: wall clock, or with ``cpu`` (wall, process CPU)."""
    wall, proc = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t0)
        proc.append(time.process_time() - c0)
    return (min(wall), min(proc)) if cpu else min(wall)


def main() -> dict:
    p = validate_vehicle_params({})
    A, B, C, D = reference_models.from_params(p)
    ref = StateSpace(A, B, C, D)
    n = int(DURATION / DT)
    U = road(n)
    T = np.arange(n) * DT

    def ours(model, states=False, block=BLOCK):
        sim = FOHSimulator(model, DT)
        out = [sim.step_block(U[i:i + block], return_states=states) for i in range(0, n, block)]
        return sim, out

    sim, out = ours(ref)
    y = np.vstack(out)
    _, y_lsim, _ = scipy.signal.lsim((A, B, C, D), U, T)
    err = float(np.abs(y - y_lsim).max() / np.abs(y_lsim).max())
    t_lsim, c_lsim = best(lambda: scipy.signal.lsim((A, B, C, D), U, T), repeats=3, cpu=True)
    t_ours, c_ours = best(lambda: ours(ref), cpu=True)
    bg = build_vehicle_model(p).select_outputs([name for name, _ in BODY_OUTPUTS])
    t_bg = best(lambda: ours(bg, states=True))
    t_500 = best(lambda: ours(ref, block=500))       # the road node's default block size
    t_general = best(lambda: [FOHSimulator(ref, DT, fast=False).step_block(U[:20000])],
                     repeats=1) * n / 20000
    figures = {
        'samples': n, 'states': ref.n_states, 'block': BLOCK,
        'lsim_s': round(t_lsim, 4), 'ours_s': round(t_ours, 4),
        'ratio_vs_lsim': round(t_lsim / t_ours, 1),
        'ratio_vs_lsim_cpu_time': round(c_lsim / c_ours, 1),
        'ours_samples_per_s': round(n / t_ours),
        'ours_block_500_s': round(t_500, 4), 'ratio_block_500_vs_lsim': round(t_lsim / t_500, 1),
        'bond_graph_15_states_with_states_s': round(t_bg, 4),
        'ratio_bond_graph_vs_lsim': round(t_lsim / t_bg, 1),
        'general_path_s_estimate': round(t_general, 3),
        'modal_path': sim.uses_modal_form,
        'max_rel_diff_vs_lsim': err,
    }
    print(f'lsim {t_lsim:.3f} s, ours {t_ours:.4f} s (modal={sim.uses_modal_form}): '
          f'{t_lsim / t_ours:.1f}x; bond graph 15 states + states {t_bg:.4f} s; '
          f'max rel diff {err:.2e}')
    print(json.dumps(figures))
    return figures


if __name__ == '__main__':
    from _cli import run
    run(main, takes_args=False, usage='usage: python bench/sim.py [--json]')
