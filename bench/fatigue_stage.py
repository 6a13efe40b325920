"""Fatigue stage throughput on realistic mount forces, beside the `rainflow` package.

The default thesis configuration (``load_pipeline_params(duration=60)``: 16 bolt-hole probes x
top/bottom = 32 probes, 12 force channels, dt = 1 ms) is driven with the mount forces of the real
chain ``road -> VehicleStage -> MountForceStage`` (60 s of road, generated once). The
:class:`fatigue_node.pipeline.FatigueStage` processes them in blocks of 500, 1000 (the product
default) and 5000 samples (stress, streaming rainflow, Miner, provisional damage, Welch PSD:
everything ``process`` does); the best of a few repeats gives samples/s and the real-time
factor at 1 kHz.

Side by side (the peer): the `rainflow` package counting each probe's whole equivalent stress
record (no streaming, no stress model, no Welch), with the same S-N curve; the final damages are
checked equal (relative 1e-12) and the ratio of the two times is printed. The load is reported
as rainflow reversals per second per probe. Last line: one JSON object with the figures
(``--json``: only that object on stdout).
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

# Keep `import rainflow` pointing at the package, not at bench/rainflow.py.
sys.path[:] = [p for p in sys.path if Path(p or '.').resolve() != Path(__file__).resolve().parent]

import numpy as np  # noqa: E402
import rainflow  # noqa: E402

from fatigue_node.pipeline import FatigueStage  # noqa: E402
from fatigue_node.stress_sources import stress_model_from_params  # noqa: E402
from msg_tools.blocks import Block  # noqa: E402
from suspension_fatigue.config import load_pipeline_params  # noqa: E402
from suspension_fatigue.pipeline import road_blocks  # noqa: E402
from suspension_sim.mounts_stage import MountForceStage  # noqa: E402
from suspension_sim.vehicle import VehicleStage  # noqa: E402

DURATION_S = 60.0
BLOCK_SIZES = (500, 1000, 5000)
REPEATS = 3


def mount_force_record(params):
    """Channels and ``(n, 1 + F)`` samples of the mount forces for ``params`` [s, N]."""
    vehicle = VehicleStage(params['vehicle_sim'], params.dt)
    mounts = MountForceStage(params['mount_force'], params.dt, params['vehicle_sim'])
    blocks = [mounts.process(vehicle.process(b)) for b in road_blocks(params)]
    return blocks[0].channels, np.vstack([b.samples for b in blocks])


def run_stage(params, model, channels, data, block):
    """Feed ``data`` in blocks of ``block`` samples; return (seconds, final damage (P,))."""
    blocks = [Block(channels, data[a:a + block]) for a in range(0, data.shape[0], block)]
    stage = FatigueStage(params['fatigue'], model)
    t0 = time.perf_counter()
    for b in blocks:
        stage.process(b)
    elapsed = time.perf_counter() - t0
    stage.finish('half')
    return elapsed, stage.miner.final.copy(), stage


def peer_damage(stage, stress):
    """The `rainflow` package on each probe's whole record, same S-N curve."""
    t0 = time.perf_counter()
    out = np.empty(stress.shape[1])
    for p in range(stress.shape[1]):
        cyc = np.array([c[:3] for c in rainflow.extract_cycles(stress[:, p])], dtype=float)
        out[p] = stage.sn.damage(cyc.reshape(-1, 3))
    return time.perf_counter() - t0, out


def main() -> dict:
    # As the fatigue node's process does (msg_tools/blas.py says why).
    from msg_tools.blas import use_one_blas_thread
    use_one_blas_thread()
    params = load_pipeline_params(duration=DURATION_S)
    model = stress_model_from_params(params['fatigue'], params['mount_force'])
    channels, data = mount_force_record(params)
    n = data.shape[0]
    rate_hz = 1.0 / params.dt
    stress = model.equivalent(data[:, 1:], params['fatigue']['equivalent_stress'],
                              params['fatigue']['stress_component'])
    reversals = [sum(1 for _ in rainflow.reversals(stress[:, p])) for p in range(stress.shape[1])]
    rev_per_s = float(np.mean(reversals)) / (n * params.dt)

    result = {'samples': n, 'probes': model.n_probes, 'force_channels': len(model.force_channels),
              'dt_s': params.dt, 'reversals_per_s_per_probe': rev_per_s}
    finals = {}
    for block in BLOCK_SIZES:
        best = float('inf')
        for _ in range(REPEATS):
            elapsed, final, stage = run_stage(params, model, channels, data, block)
            best = min(best, elapsed)
        finals[block] = final
        sps = n / best
        result[f'block_{block}'] = {'seconds': best, 'ms_per_block': 1e3 * best * block / n,
                                    'samples_per_s': sps, 'realtime_factor': sps / rate_hz}
        print(f'block {block:5d}: {1e3 * best * block / n:7.3f} ms/block, {sps:10.0f} samples/s, '
              f'{sps / rate_hz:7.1f}x real time at {rate_hz:.0f} Hz')
    t_peer = min(peer_damage(stage, stress)[0] for _ in range(2))
    _, d_peer = peer_damage(stage, stress)
    rel = {b: float(np.max(np.abs(finals[b] - d_peer) / np.abs(d_peer))) for b in BLOCK_SIZES}
    same = all(r <= 1e-12 for r in rel.values())
    t_big = result[f'block_{BLOCK_SIZES[-1]}']['seconds']
    result.update({'rainflow_package_s': t_peer, 'ratio_vs_rainflow_package': t_peer / t_big,
                   'max_rel_damage_diff': max(rel.values()), 'same_damage': same,
                   'target_samples_per_s': 1e6})
    print(f'rainflow package (count + damage only, whole record): {t_peer:.3f} s; '
          f'stage ({BLOCK_SIZES[-1]}-sample blocks) is {t_peer / t_big:.1f}x faster; '
          f'damage equal: {same} (max rel diff {max(rel.values()):.1e})')
    print(f'load: {rev_per_s:.1f} rainflow reversals/s per probe, {model.n_probes} probes')
    print(json.dumps(result))
    return result


if __name__ == '__main__':
    from _cli import run
    run(main, takes_args=False, usage='usage: python bench/fatigue_stage.py [--json]')
