"""Nonlinear full car at 1 kHz: real-time factor, and against scipy's LSODA on the same
equations at the same accuracy, side by side in one process (issue 17).

Usage: ``.venv/bin/python bench/nonlinear.py [--duration 60] [--check 2] [--road-class D]
[--also A,C] [--tables]``

* ours: :class:`suspension_sim.vehicle.NonlinearVehicleStage` over ``--duration`` s of the
  road (1000-sample blocks, 60 km/h, seed 1), wall time -> real-time factor, for
  ``--road-class`` and then each class of ``--also`` (in the same process);
* the same equations ``x' = f(x, s)`` (:meth:`NonlinearModel.derivatives`, the road slope
  ``s`` constant between samples) by ``scipy.integrate.solve_ivp(method='LSODA')`` over the
  first ``--check`` s, at the loosest ``rtol`` of 1e-3 .. 1e-9 whose error against a tight
  reference (LSODA, rtol 1e-11, restarted at every sample: the slope changes there) is no
  larger than ours (error: the largest rms over the states, relative to the rms of the
  largest state of the same unit);
* the ratio of wall time per simulated second;
* ``--tables``: the two damper-table cases of docs/vehicle.md (:data:`TABLE_CASES`: bump and
  rebound tables, progressive springs, bump stops; class D, 60 km/h, seed 1,
  ``--tables-duration`` s, default 5), real-time factor each, side switches and events
  (JSON key ``tables``: ``{case: {real_time_factor, events, side_switches}}``).

Last line: one JSON object.
"""
from __future__ import annotations

import argparse
import json
import time

import numpy as np
from scipy.integrate import solve_ivp

from msg_tools.blocks import Block
from suspension_sim.road import RoadProfileSource
from suspension_sim.vehicle import VehicleStage


def _side(c, f, v, knee=0.1):
    """A digressive side: slope ``f c`` up to ``knee`` m/s, 0.6 of it above."""
    return [f * c * x * (1.0 if x <= knee else 0.6 + 0.4 * knee / x) for x in v]


_V = [0.0, 0.05, 0.1, 0.3, 0.6, 1.0]
_Q = [-0.1, -0.05, 0.0, 0.05, 0.1]
_VA = [0.0, 0.026, 0.052, 0.13, 0.26, 0.52, 1.04]
_FA = [0.0, 80.0, 150.0, 300.0, 450.0, 650.0, 950.0]
#: the damper-table cases of docs/vehicle.md ("Speed"): ``supplier``: a supplier-style
#: curve (7 speeds to 1.04 m/s, strongly digressive, rebound 2.3x bump, front 1.3x rear),
#: springs ``k q (1 + 6 |q| / m)``, bump stops 1.5e5 N/m at 2.5 cm; ``digressive``: tables
#: of 0.6x and 1.38x the linear damping, digressive above 0.1 m/s, springs
#: ``k q (1 + 4 |q| / m)``, bump stops 2e5 N/m at 3 cm.
TABLE_CASES = {
    'supplier': {'damper_table_speed': _VA,
                 'damper_front_bump_force': [1.3 * f for f in _FA],
                 'damper_front_rebound_force': [1.3 * 2.3 * f for f in _FA],
                 'damper_rear_bump_force': _FA,
                 'damper_rear_rebound_force': [2.3 * f for f in _FA],
                 'spring_table_deflection': _Q,
                 'spring_front_table_force': [36297.0 * x * (1 + 6 * abs(x)) for x in _Q],
                 'spring_rear_table_force': [19620.0 * x * (1 + 6 * abs(x)) for x in _Q],
                 'stop_stiffness': [1.5e5] * 4, 'bump_stop_gap': [0.025] * 4},
    'digressive': {'damper_table_speed': _V,
                   'damper_front_bump_force': _side(3924.0, 0.6, _V),
                   'damper_front_rebound_force': _side(3924.0, 1.38, _V),
                   'damper_rear_bump_force': _side(2943.0, 0.6, _V),
                   'damper_rear_rebound_force': _side(2943.0, 1.38, _V),
                   'spring_table_deflection': _Q,
                   'spring_front_table_force': [36297.0 * x * (1 + 4 * abs(x)) for x in _Q],
                   'spring_rear_table_force': [19620.0 * x * (1 + 4 * abs(x)) for x in _Q],
                   'stop_stiffness': [2e5] * 4, 'bump_stop_gap': [0.03] * 4},
}


def _road(road_class, duration):
    src = RoadProfileSource({'road_class': road_class, 'speed_kmh': 60.0, 'seed': 1,
                             'duration': duration})
    return np.vstack([b.samples for b in iter(src.next_block, None)])


def _ours(samples, extra=None):
    stage = VehicleStage(dict({'dynamics': 'nonlinear'}, **(extra or {})), 1e-3)
    t0 = time.perf_counter()
    X = []
    for i in range(0, samples.shape[0], 1000):
        X.append(stage.process_with_state(Block(RoadProfileSource.channels,
                                                samples[i:i + 1000]))[1].samples[:, 1:])
    return time.perf_counter() - t0, np.vstack(X), stage


def _lsoda(model, x0, t, Z, rtol, restart=False):
    S = np.diff(Z, axis=0) / (t[1] - t[0])
    dt = t[1] - t[0]

    def f(tt, x):
        k = min(int(tt / dt), S.shape[0] - 1)
        return model.derivatives(x[None], S[k][None])[0]

    atol = rtol * 1e-3
    t0 = time.perf_counter()
    if not restart:
        sol = solve_ivp(f, (t[0], t[-1]), x0, method='LSODA', t_eval=t, rtol=rtol, atol=atol)
        out = sol.y.T
    else:
        out = np.empty((t.size, x0.size))
        out[0] = x0
        x = x0
        for k in range(t.size - 1):
            def fk(tt, y, k=k):
                return model.derivatives(y[None], S[k][None])[0]
            sol = solve_ivp(fk, (t[k], t[k + 1]), x, method='LSODA', rtol=rtol, atol=atol)
            x = sol.y[:, -1]
            out[k + 1] = x
    return time.perf_counter() - t0, out


def _scales(model, ref):
    """Per state: the rms of the largest state of its unit (momenta, deflections, angles)."""
    rms = np.sqrt(np.mean(ref ** 2, axis=0))
    units = np.array(model.state_units)
    return np.array([rms[units == u].max() for u in units]) + 1e-300


def _err(X, ref, scale):
    """Largest rms error over the states, relative to the rms of their unit's largest."""
    return float(np.max(np.sqrt(np.mean((X - ref) ** 2, axis=0)) / scale))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--duration', type=float, default=60.0)
    ap.add_argument('--check', type=float, default=2.0)
    ap.add_argument('--road-class', default='D')
    ap.add_argument('--json', action='store_true', help='accepted for bench/report.py')
    ap.add_argument('--also', default='',
                    help='further road classes for the real-time factor, comma separated')
    ap.add_argument('--tables', action='store_true',
                    help='also the damper-table cases (TABLE_CASES), class D')
    ap.add_argument('--tables-duration', type=float, default=5.0)
    a = ap.parse_args(argv)
    samples = _road(a.road_class, max(a.duration, a.check))
    factors = {}
    for cls in [a.road_class] + [c for c in a.also.split(',') if c]:
        road = samples if cls == a.road_class else _road(cls, a.duration)
        w, _, st = _ours(road[:int(round(a.duration * 1000)) + 1])
        rep = st.nonlinear_report()
        factors[cls] = a.duration / w
        off = {k: round(v, 4) for k, v in rep['tyre_off_road_fraction'].items()}
        print(f'ours: {a.duration:g} s of class {cls} at 60 km/h in {w:.3f} s: '
              f'{factors[cls]:.1f}x real time; {rep["events"]} events, off road {off}')
        if cls == a.road_class:
            wall, stage = w, st
    tables = {}
    if a.tables:
        road = _road('D', a.tables_duration)
        for name, extra in TABLE_CASES.items():
            w, _, st = _ours(road, extra)
            rep = st.nonlinear_report()
            tables[name] = {'real_time_factor': a.tables_duration / w,
                            'events': rep['events'], 'side_switches': st._sim.side_switches}
            print(f'tables {name}: {a.tables_duration:g} s of class D at 60 km/h in {w:.3f} s: '
                  f'{a.tables_duration / w:.2f}x real time; {rep["events"]} events, '
                  f'{st._sim.side_switches} damper side switches')
    rt = factors[a.road_class]
    n = int(round(a.check * 1000)) + 1
    t, Z = samples[:n, 0], samples[:n, 1:5]
    model = stage.model
    w_c, Xc, _ = _ours(samples[:n])
    x0 = Xc[0]
    _, ref = _lsoda(model, x0, t, Z, 1e-11, restart=True)
    scale = _scales(model, ref)
    e_ours = _err(Xc, ref, scale)
    print(f'ours over {a.check:g} s: {w_c:.3f} s, error vs reference {e_ours:.2e} '
          f'(largest rms error over the states, relative to their unit\'s largest rms)')
    chosen = None
    for rtol in (1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9):
        w, Xl = _lsoda(model, x0, t, Z, rtol)
        e = _err(Xl, ref, scale)
        print(f'LSODA rtol {rtol:g}: {w:.3f} s, error {e:.2e}')
        if e <= e_ours:
            chosen = (rtol, w, e)
            break
    if chosen is None:
        chosen = (rtol, w, e)
        print('LSODA did not reach our accuracy; ratio at its tightest setting tried')
    ratio = chosen[1] / w_c
    print(f'ratio LSODA / ours at the same accuracy: {ratio:.1f}x (LSODA rtol {chosen[0]:g})')
    print(json.dumps({'real_time_factor': rt, 'real_time_factors': factors,
                      'duration_s': a.duration, 'wall_s': wall,
                      'check_s': a.check, 'ours_check_wall_s': w_c, 'ours_error': e_ours,
                      'lsoda_rtol': chosen[0], 'lsoda_wall_s': chosen[1],
                      'lsoda_error': chosen[2], 'ratio_vs_lsoda': ratio,
                      **({'tables': tables} if a.tables else {})}))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
