"""PNG reports of a run (pure: matplotlib with the Agg backend, no ROS).

From a bag (``write_report``) or from blocks kept in memory by an offline run
(``write_report_from_blocks``): the road under the front wheels and (at a constant speed) its
displacement PSD against the ISO 8608 class means over the analysed band ``[n_min, n_max]``
(class letters at the band's right end, spread apart), the body motion, the mount forces (one
panel per mount and axis, a shared scale per axis), the stress at the worst probe, the damage
over time, and the rainflow matrix (range x mean) of the worst probe. Every axis carries a
label with its unit.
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
    fig = _road_figure(plt, road, params)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _road_band(params):
    """``(speed [m/s], n_min, n_max [cycles/m])`` of the road section, or None without a
    constant speed (the PSD in spatial frequency needs one).
    """
    if params is None:
        return None
    section = params['road_profile']
    speed = section.get('speed_kmh')
    if not speed or section.get('speed_profile'):
        return None
    from suspension_sim.road import ISO8608_BAND
    return (float(speed) / 3.6, float(section.get('n_min') or ISO8608_BAND[0]),
            float(section.get('n_max') or ISO8608_BAND[1]))


def _spread(positions, gap: float):
    """Positions (axes fraction, any order) moved apart to at least ``gap``, as little as
    possible, kept in [0, 1]: label placement without overlap.
    """
    order = np.argsort(positions)
    y = np.asarray(positions, dtype=float)[order].copy()
    for i in range(1, len(y)):
        y[i] = max(y[i], y[i - 1] + gap)
    if len(y) and y[-1] > 1.0:                      # pushed off the top: shift down
        y[-1] = 1.0
        for i in range(len(y) - 2, -1, -1):
            y[i] = min(y[i], y[i + 1] - gap)
    out = np.empty_like(y)
    out[order] = y
    return out


def _road_figure(plt, road: Block, params):
    """The road figure: elevation under the front wheels and, with a constant speed, the
    measured displacement PSD against the ISO 8608 class means over the analysed band
    ``[n_min, n_max]``, class letters at the band's right end, apart.
    """
    from scipy.signal import welch

    from suspension_sim.road import ISO8608_CLASSES, displacement_psd
    t, z = road.t, road.column('z_fl')
    dt = float(t[1] - t[0]) if road.n > 1 else 1.0
    band = _road_band(params) if road.n > 256 else None
    if band is None:
        fig, a1 = plt.subplots(1, 1, figsize=(8, 4.2))
    else:
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(12.5, 4.4))
    a1.plot(t, z * 1e3, lw=0.6, label='FL')
    if 'z_fr' in road.channels:
        a1.plot(t, road.column('z_fr') * 1e3, lw=0.6, alpha=0.7, label='FR')
    a1.set(xlabel='t [s]', ylabel='elevation [mm]', title='Road under the front wheels')
    a1.legend(loc='upper right')
    if band is not None:
        v, n_lo, n_hi = band
        f, G = welch(z, fs=1.0 / dt, nperseg=min(road.n, 2 ** 16))
        n = f / v                       # spatial frequency [cycles/m]
        Gn = G * v                      # displacement PSD [m^3]
        inside = (n >= n_lo) & (n <= n_hi) & (Gn > 0)
        a2.loglog(n[inside], Gn[inside], lw=0.8, label='measured (Welch), FL')
        ng = np.logspace(np.log10(n_lo), np.log10(n_hi), 50)
        lows, highs = [], []
        for gd in ISO8608_CLASSES.values():
            line = displacement_psd(ng, gd)
            a2.loglog(ng, line, 'k--', lw=0.5, alpha=0.6)
            lows.append(line.min())
            highs.append(line.max())
        data = Gn[inside]
        y_lo = min([min(lows)] + ([float(data.min())] if data.size else [])) / 3.0
        y_hi = max([max(highs)] + ([float(data.max())] if data.size else [])) * 3.0
        a2.set_xlim(n_lo, n_hi)
        a2.set_ylim(y_lo, y_hi)
        # Class letters just right of the band, at each line's end, spread apart.
        span = np.log10(y_hi) - np.log10(y_lo)
        at = [(np.log10(displacement_psd(np.array([n_hi]), gd)[0]) - np.log10(y_lo)) / span
              for gd in ISO8608_CLASSES.values()]
        for cls, y in zip(ISO8608_CLASSES, _spread(at, 0.055)):
            a2.text(1.01, y, cls, transform=a2.transAxes, fontsize=8, va='center',
                    ha='left', clip_on=False)
        a2.set(xlabel='spatial frequency n [cycles/m]', ylabel='Gd(n) [m^3]',
               title=f'Displacement PSD vs ISO 8608 class means ({n_lo:g}..{n_hi:g} '
                     'cycles/m)')
        a2.legend(loc='lower left')
    fig.tight_layout()
    return fig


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
    fig = _forces_figure(plt, forces)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _forces_figure(plt, forces: Block):
    """Mount forces, one panel per mount (columns) and axis (rows: fx, fy, fz), each axis
    row on a shared scale so that the mounts compare at a glance.
    """
    mounts = [ch[3:] for ch in forces.channels[1:] if ch.startswith('fx_')]
    cols = max(1, len(mounts))
    fig, axes = plt.subplots(3, cols, figsize=(max(6.0, 3.2 * cols), 6.6), sharex=True,
                             sharey='row', squeeze=False)
    for j, m in enumerate(mounts):
        for i, axis in enumerate('xyz'):
            ax = axes[i, j]
            ch = f'f{axis}_{m}'
            if ch in forces.channels:
                ax.plot(forces.t, forces.column(ch), lw=0.5, color=f'C{i}')
            if j == 0:
                ax.set_ylabel(f'f{axis} [N]')
            if i == 0:
                ax.set_title(f'mount {m}')
            if i == 2:
                ax.set_xlabel('t [s]')
    fig.suptitle('Force each mount applies on the component (component frame)')
    fig.tight_layout()
    return fig


def _stress_from_forces(forces: Block, params, probe: str) -> Optional[Block]:
    from fatigue_node.stress_sources import stress_model_from_params
    model = stress_model_from_params(params['fatigue'], params['mount_force'])
    if probe not in model.probe_names:
        return None
    model = model.for_channels(forces.channels)
    method = params['fatigue']['equivalent_stress']          # validated: the schema's default
    component = params['fatigue']['stress_component']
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
