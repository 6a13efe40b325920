"""Plots of a study (pure; matplotlib Agg): life per location, life map, modal-displacement map.

The modal-displacement map follows thesis sec. 5.5: the dominant modes (eigenvalues within 5x
the first) of the vehicle model, each normalised as :mod:`suspension_sim.modal` does (largest
body/wheel component = 1), combined at each body point as the root sum of squares of the
modal vertical displacements ``heave - x pitch + y roll``. The thesis argues that a smaller
modal displacement means a longer life; the study reports the correlation it actually finds
between log10(life) and that indicator over the grid (and, as a physically grounded
alternative, with the simulated rms vertical acceleration of the point). Lives are the
Miner-consistent ``life_hours`` over seeds (total time over total damage), the bars' error
bars their ``CI_LEVEL`` interval (docs/study.md).
"""
from __future__ import annotations

from pathlib import Path
from typing import Dict, List, Sequence, Tuple

import numpy as np

from .study import CI_LEVEL, THESIS_LOCATIONS

__all__ = ['write_study_plots', 'modal_displacement_map', 'life_error_bars']


def _plt():
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def modal_displacement_map(vehicle_params, xs, ys, road_params=None) -> np.ndarray:
    """Dominant-mode displacement indicator [m] on the grid ``xs`` x ``ys`` (len(xs), len(ys)).

    With ``road_params`` (a ``road_profile`` section) each mode is weighted by its
    participation in the body response to that road (20 s simulated;
    :func:`suspension_sim.modal.modal_participation`), so a mode the road does not excite
    (roll under identical tracks) does not count; without, every dominant mode weighs 1.
    """
    from suspension_sim.modal import (dominant_modes, modal_analysis, modal_participation,
                                      point_displacement)
    from suspension_sim.vehicle import build_vehicle_model
    model = build_vehicle_model(dict(vehicle_params))
    modes, _ = modal_analysis(model, vehicle_params['corner_x'], vehicle_params['corner_y'])
    dom = dominant_modes(modes)
    weights = np.ones(len(dom))
    if road_params is not None:
        from suspension_sim.road import RoadProfileSource
        from suspension_sim.vehicle import VehicleStage
        src = RoadProfileSource(dict(road_params, duration=20.0))
        stage = VehicleStage(dict(vehicle_params), src.dt)
        body = np.vstack([stage.process(b).samples[:, 1:4] for b in iter(src.next_block, None)])
        weights = modal_participation(dom, body)
    out = np.zeros((len(xs), len(ys)))
    for i, x in enumerate(xs):
        for j, y in enumerate(ys):
            out[i, j] = np.sqrt(sum((w * point_displacement(m, x, y)) ** 2
                                    for w, m in zip(weights, dom)))
    return out


def life_error_bars(rows: Sequence[Dict]) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Bar heights and error bars of aggregated study rows: the Miner-consistent
    ``life_hours`` [h] and the distances down and up to its ``life_hours_ci`` ends [h]
    (0 where a row has no interval, e.g. one seed).
    """
    life = np.array([r['life_hours'] for r in rows], dtype=float)
    ci = [r.get('life_hours_ci') for r in rows]
    lo = np.array([v - c[0] if c else 0.0 for v, c in zip(life, ci)])
    hi = np.array([c[1] - v if c else 0.0 for v, c in zip(life, ci)])
    return life, lo, hi


def _corr(a, b) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    ok = np.isfinite(a) & np.isfinite(b)
    if ok.sum() < 3 or np.std(a[ok]) == 0 or np.std(b[ok]) == 0:
        return float('nan')
    return float(np.corrcoef(a[ok], b[ok])[0, 1])


def _group(r) -> Tuple:
    """(road class, speed, mount, method) of a table row: one series of the plots."""
    return (r['road_class'], r['speed_kmh'], r['mount'], r.get('method', 'time'))


def write_study_plots(table: Sequence[Dict], plan, params, out) -> Tuple[List[Path], Dict]:
    """Write the study's PNGs into ``out``; return (paths, info with correlations)."""
    plt = _plt()
    out = Path(out)
    paths, info = [], {}
    presets = [r for r in table if r['placement'] in THESIS_LOCATIONS]
    if presets:
        groups = sorted({_group(r) for r in presets})
        fig, ax = plt.subplots(figsize=(8, 4.2))
        width = 0.8 / len(groups)
        for g_i, g in enumerate(groups):
            rows = {r['placement']: r for r in presets if _group(r) == g}
            locs = [loc for loc in THESIS_LOCATIONS if loc in rows]
            x = np.array([THESIS_LOCATIONS.index(loc) for loc in locs]) + g_i * width
            life, lo, hi = life_error_bars([rows[loc] for loc in locs])
            # points with error bars: on a log axis a bar's length means nothing
            ax.errorbar(x, life, yerr=[lo, hi], ms=7, capsize=4,
                        fmt='o' if g[3] == 'time' else 's',
                        label=f'class {g[0]}, {g[1]:g} km/h, mounts {g[2]}'
                              f"{'' if g[3] == 'time' else ', ' + g[3]}")
        ax.set_xticks(np.arange(len(THESIS_LOCATIONS)) + 0.4 - width / 2)
        ax.set_xticklabels(THESIS_LOCATIONS)
        ax.set_yscale('log')
        ax.set(xlabel='mounting location (preset)',
               ylabel=f'fatigue life [h] (Miner over seeds, {CI_LEVEL * 100:g} % interval)',
               title='Life per mounting location (the four locations of thesis sec. 5.2)')
        ax.grid(True, axis='y', alpha=0.3)
        ax.legend(fontsize=7)
        fig.tight_layout()
        p = out / 'life_per_location.png'
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)
    grid_rows = [r for r in table if r['grid_i'] is not None]
    if grid_rows and plan.grid_x:
        key = _group(grid_rows[0])
        sel = [r for r in grid_rows if _group(r) == key]
        xs, ys = np.array(plan.grid_x), np.array(plan.grid_y)
        life = np.full((len(xs), len(ys)), np.nan)
        acc = np.full_like(life, np.nan)
        for r in sel:
            life[r['grid_i'], r['grid_j']] = r['life_hours']
            if r.get('rms_point_acceleration_m_s2') is not None:
                acc[r['grid_i'], r['grid_j']] = r['rms_point_acceleration_m_s2']
        road = dict(params['road_profile'], road_class=key[0], speed_kmh=key[1])
        modal = modal_displacement_map(params['vehicle_sim'], xs, ys, road)
        loglife = np.log10(np.where(life > 0, life, np.nan))
        info['modal_correlation'] = {
            'grid_of': {'road_class': key[0], 'speed_kmh': key[1], 'mount': key[2],
                        'method': key[3]},
            'pearson_log10_life_vs_modal_displacement': _corr(loglife.ravel(), modal.ravel()),
            'pearson_log10_life_vs_rms_point_acceleration': _corr(loglife.ravel(),
                                                                  acc.ravel()),
        }
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(13, 4.6))
        # Plan view: x forward up the page, y (left +) to the left (ISO 8855 seen from above);
        # row i = xs[i] (front first) from the top, column j = ys[j] (left first).
        hx = abs(xs[1] - xs[0]) / 2 if len(xs) > 1 else 0.1
        hy = abs(ys[1] - ys[0]) / 2 if len(ys) > 1 else 0.1
        ext = [ys.max() + hy, ys.min() - hy, xs.min() - hx, xs.max() + hx]  # cell edges
        im = a1.imshow(loglife, origin='upper', aspect='auto', extent=ext, cmap='viridis')
        fig.colorbar(im, ax=a1, label='log10 life [h]')
        a1.set(xlabel='y [m] (left +)', ylabel='x [m] (forward +)',
               title=f'Life map, class {key[0]}, {key[1]:g} km/h'
                     f"{'' if key[3] == 'time' else ' (' + key[3] + ')'}")
        from suspension_sim.component import component_params_from_dict
        for loc in THESIS_LOCATIONS:
            try:
                cp = component_params_from_dict(dict(params['mount_force'], location=loc),
                                                params['vehicle_sim'])
            except ValueError:
                continue
            a1.plot(cp.cg[1], cp.cg[0], 'r*', ms=11)
            a1.annotate(loc, (cp.cg[1], cp.cg[0]), color='r', fontsize=8,
                        xytext=(4, 4), textcoords='offset points')
        im2 = a2.imshow(modal, origin='upper', aspect='auto', extent=ext, cmap='magma')
        fig.colorbar(im2, ax=a2, label='dominant-mode displacement [m] (normalised modes)')
        c = info['modal_correlation']['pearson_log10_life_vs_modal_displacement']
        a2.set(xlabel='y [m] (left +)', ylabel='x [m] (forward +)',
               title=f'Modal displacement (thesis 5.5); corr. with log life {c:+.2f}')
        fig.tight_layout()
        p = out / 'life_map.png'
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)
    return paths, info
