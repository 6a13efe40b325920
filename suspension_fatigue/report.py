"""PNG reports of a run (pure: matplotlib with the Agg backend, no ROS).

From a bag (``write_report``) or from blocks kept in memory by an offline run
(``write_report_from_blocks``): the road under the front-left wheel and its PSD against the
ISO 8608 classes, the body motion, the mount forces, the stress at the worst probe, the damage
over time, and the rainflow matrix (range x mean) of the worst probe.
"""
from __future__ import annotations

from pathlib import Path
from typing import Dict, List, Optional

import numpy as np

from msg_tools.blocks import Block

__all__ = ['write_report', 'write_report_from_blocks']

_TOPICS = {'road': '/road/profile', 'body_motion': '/vehicle/body_motion',
           'mount_forces': '/mounts/forces', 'damage': '/fatigue/damage',
           'stress': '/fatigue/stress'}


def _plt():
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def _cat(blocks: List[Block]) -> Optional[Block]:
    return Block.concatenate(blocks) if blocks else None


def write_report(bag, out_dir, params=None, summary: Optional[dict] = None) -> List[Path]:
    """Read ``bag`` and write the report PNGs to ``out_dir``; return their paths."""
    import json

    from msg_tools.bag import read_bag
    from msg_tools.blocks import from_block
    from msg_tools.cdr import decode_float64_multi_array

    bag = Path(bag)
    streams: Dict[str, List[Block]] = {k: [] for k in _TOPICS}
    by_topic = {v: k for k, v in _TOPICS.items()}
    for msg in read_bag(bag, topics=list(_TOPICS.values())):
        streams[by_topic[msg.topic]].append(from_block(decode_float64_multi_array(msg.data)))
    if summary is None and (bag / 'summary.json').exists():
        summary = json.loads((bag / 'summary.json').read_text()).get('summary')
    if params is None and (bag / 'params.yaml').exists():
        from .config import load_pipeline_params
        params = load_pipeline_params(str(bag / 'params.yaml'))
    return write_report_from_blocks(streams, summary or {}, out_dir, params)


def write_report_from_blocks(streams: Dict[str, List[Block]], summary: dict, out_dir,
                             params=None) -> List[Path]:
    """Write the report PNGs for the streams available; return their paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    plt = _plt()
    paths = []
    road = _cat(streams.get('road', []))
    if road is not None:
        paths.append(_road_plot(plt, road, params, out / 'road.png'))
    body = _cat(streams.get('body_motion', []))
    if body is not None:
        paths.append(_multi_plot(plt, body, [('heave', 'heave [m]'), ('pitch', 'pitch [rad]'),
                                             ('roll', 'roll [rad]')],
                                 'Body motion at the CG (ISO 8855)', out / 'body_motion.png'))
    forces = _cat(streams.get('mount_forces', []))
    if forces is not None:
        paths.append(_forces_plot(plt, forces, out / 'mount_forces.png'))
    worst = summary.get('worst_probe')
    stress = _cat(streams.get('stress', []))
    if stress is None and forces is not None and params is not None and worst:
        stress = _stress_from_forces(forces, params, worst)
    if stress is not None and worst and worst in stress.channels:
        paths.append(_stress_plot(plt, stress, worst, out / 'stress_worst_probe.png'))
    damage = _cat(streams.get('damage', []))
    if damage is not None:
        paths.append(_damage_plot(plt, damage, worst, out / 'damage.png'))
    matrices = summary.get('rainflow_matrices') or {}
    if worst and worst in matrices:
        paths.append(_rainflow_plot(plt, matrices[worst], worst, out / 'rainflow_matrix.png'))
    return paths


def _road_plot(plt, road: Block, params, path: Path) -> Path:
    from scipy.signal import welch

    from suspension_sim.road import ISO8608_CLASSES, displacement_psd
    t, z = road.t, road.column('z_fl')
    dt = float(t[1] - t[0]) if road.n > 1 else 1.0
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 4.2))
    a1.plot(t, z * 1e3, lw=0.6, label='FL')
    if 'z_fr' in road.channels:
        a1.plot(t, road.column('z_fr') * 1e3, lw=0.6, alpha=0.7, label='FR')
    a1.set(xlabel='t [s]', ylabel='elevation [mm]', title='Road under the front wheels')
    a1.legend(loc='upper right')
    speed = None
    if params is not None:
        speed = params['road_profile'].get('speed_kmh')
    if speed and road.n > 256:
        v = speed / 3.6
        f, G = welch(z, fs=1.0 / dt, nperseg=min(road.n, 2 ** 16))
        keep = f > 0
        n = f[keep] / v                 # spatial frequency [cycles/m]
        Gn = G[keep] * v                # displacement PSD [m^3]
        a2.loglog(n, Gn, lw=0.8, label='measured (Welch), FL')
        ng = np.logspace(np.log10(max(n.min(), 0.005)), np.log10(n.max()), 50)
        for cls, gd in ISO8608_CLASSES.items():
            a2.loglog(ng, displacement_psd(ng, gd), 'k--', lw=0.5, alpha=0.6)
            a2.text(ng[0], displacement_psd(ng[:1], gd)[0], cls, fontsize=7)
        a2.set(xlabel='spatial frequency n [cycles/m]', ylabel='Gd(n) [m^3]',
               title='Displacement PSD vs ISO 8608 class means')
        a2.legend(loc='lower left')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _multi_plot(plt, block: Block, channels, title, path: Path) -> Path:
    fig, axes = plt.subplots(len(channels), 1, figsize=(10, 2.2 * len(channels)), sharex=True)
    for ax, (ch, label) in zip(np.atleast_1d(axes), channels):
        ax.plot(block.t, block.column(ch), lw=0.6)
        ax.set_ylabel(label)
    np.atleast_1d(axes)[0].set_title(title)
    np.atleast_1d(axes)[-1].set_xlabel('t [s]')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _forces_plot(plt, forces: Block, path: Path) -> Path:
    fig, axes = plt.subplots(3, 1, figsize=(10, 6.6), sharex=True)
    for ax, axis in zip(axes, 'xyz'):
        for ch in forces.channels[1:]:
            if ch.startswith(f'f{axis}_'):
                ax.plot(forces.t, forces.column(ch), lw=0.5, label=ch.split('_', 1)[1])
        ax.set_ylabel(f'f{axis} [N]')
        ax.legend(loc='upper right', ncol=4, fontsize=7)
    axes[0].set_title('Force each mount applies on the component (component frame)')
    axes[-1].set_xlabel('t [s]')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _stress_from_forces(forces: Block, params, probe: str) -> Optional[Block]:
    from fatigue_node.stress import stress_model_from_params
    model = stress_model_from_params(params['fatigue'], params['mount_force'])
    if probe not in model.probe_names:
        return None
    model = model.for_channels(forces.channels)
    method = params['fatigue'].get('equivalent_stress', 'signed_von_mises')
    component = params['fatigue'].get('stress_component')
    s = model.equivalent(forces.samples, method=method, component=component)
    return Block.from_columns(forces.t, s, ('t',) + tuple(model.probe_names))


def _stress_plot(plt, stress: Block, probe: str, path: Path) -> Path:
    fig, ax = plt.subplots(figsize=(10, 3.4))
    ax.plot(stress.t, stress.column(probe) / 1e6, lw=0.6)
    ax.set(xlabel='t [s]', ylabel='equivalent stress [MPa]',
           title=f'Stress at the worst probe {probe}')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _damage_plot(plt, damage: Block, worst: Optional[str], path: Path) -> Path:
    fig, ax = plt.subplots(figsize=(10, 3.6))
    closed = [c for c in damage.channels if c.endswith('_damage')]
    for ch in closed:
        probe = ch[:-len('_damage')]
        lw, alpha = (1.6, 1.0) if probe == worst else (0.5, 0.5)
        ax.plot(damage.t, damage.column(ch), lw=lw, alpha=alpha,
                label=f'{probe} (closed)' if probe == worst else None)
        prov = f'{probe}_damage_provisional'
        if probe == worst and prov in damage.channels:
            ax.plot(damage.t, damage.column(prov), '--', lw=1.2,
                    label=f'{probe} (provisional: + residue as half cycles)')
    ax.set(xlabel='t [s]', ylabel='Miner damage [-]', title='Damage over time (all probes)')
    if worst:
        ax.legend(loc='upper left')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _rainflow_plot(plt, matrix: dict, probe: str, path: Path) -> Path:
    cells = np.asarray(matrix.get('cells') or [], dtype=float).reshape(-1, 3)
    fig, ax = plt.subplots(figsize=(6.4, 5))
    if len(cells):
        wr, wm = matrix['range_bin_width_pa'], matrix['mean_bin_width_pa']
        i = np.rint(cells[:, 0] / wr).astype(int)
        j = np.rint(cells[:, 1] / wm).astype(int)
        counts = np.full((i.max() - i.min() + 1, j.max() - j.min() + 1), np.nan)
        counts[i - i.min(), j - j.min()] = cells[:, 2]
        r_edges = (np.arange(i.min(), i.max() + 2) * wr) / 1e6
        m_edges = (np.arange(j.min(), j.max() + 2) * wm) / 1e6
        mesh = ax.pcolormesh(m_edges, r_edges, np.log10(counts), cmap='viridis')
        fig.colorbar(mesh, ax=ax, label='log10 cycles per cell')
    ax.set(xlabel='mean [MPa]', ylabel='range [MPa]',
           title=f'Rainflow matrix (range x mean), {probe}')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
