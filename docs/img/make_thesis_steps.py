"""Make docs/img/thesis_steps_response.png: the thesis' validation run (docs/vehicle.md).

The thesis' Appendix A / Fig. 3-13 input (``road_profile.input: thesis_steps``: -0.15 m at
FL, FR for 1 <= t <= 3 s, at RL, RR for 7 <= t <= 9 s) on its Table 3-1 vehicle and seat
(:data:`suspension_sim.vehicle.THESIS_TABLE_3_1`), through the streaming VehicleStage;
body heave and pitch as in the thesis' Figs. 3-14 / 3-15 (and 3-16 / 3-17). Prints the
numbers docs/vehicle.md quotes.

Run: ``.venv/bin/python docs/img/make_thesis_steps.py [OUT.png]``.
"""
from __future__ import annotations

import os
import sys

import numpy as np


def response(vehicle=None, duration=12.0):
    """``(t, heave, pitch, z_front, z_rear)`` of the thesis-steps run [s, m, rad, m, m]."""
    from suspension_sim.road import RoadProfileSource
    from suspension_sim.vehicle import THESIS_TABLE_3_1, VehicleStage
    src = RoadProfileSource({'input': 'thesis_steps', 'duration': duration})
    stage = VehicleStage(dict(THESIS_TABLE_3_1 if vehicle is None else vehicle), src.dt)
    road = [b for b in iter(src.next_block, None)]
    body = np.vstack([stage.process(b).samples for b in road])
    z = np.vstack([b.samples for b in road])
    return body[:, 0], body[:, 1], body[:, 2], z[:, 1], z[:, 3]


def settling_time(t, y, t0, t1, band=0.02):
    """First time after ``t0`` from which ``y`` stays within ``band`` of its swing
    (max |y - y(t1)| over [t0, t1]) around its value at ``t1``, until ``t1``.
    """
    sel = (t >= t0) & (t <= t1)
    tt, yy = t[sel], y[sel]
    final = yy[-1]
    tol = band * np.abs(yy - final).max()
    outside = np.flatnonzero(np.abs(yy - final) > tol)
    return float(tt[outside[-1]] - t0) if outside.size else 0.0


def summary(t, heave, pitch):
    """The numbers of docs/vehicle.md."""
    out = {}
    for name, (t0, t1) in (('front', (1.0, 3.0)), ('rear', (7.0, 9.0))):
        sel = (t >= t0) & (t <= t1 + 2.0)
        out[name] = {
            'heave_min_m': float(heave[sel].min()), 'heave_max_m': float(heave[sel].max()),
            'heave_settled_m': float(heave[np.searchsorted(t, t1) - 1]),
            'pitch_min_deg': float(np.rad2deg(pitch[sel].min())),
            'pitch_max_deg': float(np.rad2deg(pitch[sel].max())),
            'pitch_settled_deg': float(np.rad2deg(pitch[np.searchsorted(t, t1) - 1])),
            'heave_settling_s': settling_time(t, heave, t0, t1),
            'pitch_settling_s': settling_time(t, pitch, t0, t1),
        }
    return out


def main(argv=None) -> int:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from suspension_sim.vehicle import THESIS_TABLE_3_1
    argv = sys.argv[1:] if argv is None else argv
    out = argv[0] if argv else os.path.join(os.path.dirname(__file__),
                                            'thesis_steps_response.png')
    t, heave, pitch, zf, zr = response()
    no_seat = dict(THESIS_TABLE_3_1, model='full_car')
    _, heave7, pitch7, _, _ = response(no_seat)
    fig, ax = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    ax[0].plot(t, zf, label='front wheels (FL, FR)')
    ax[0].plot(t, zr, '--', label='rear wheels (RL, RR)')
    ax[0].set_ylabel('road z [m]')
    ax[0].set_title('Thesis validation input (Fig. 3-13 / Appendix A) on its Table 3-1 vehicle')
    ax[0].legend(loc='lower right', fontsize=8)
    ax[1].plot(t, heave, label='8 DOF, with seat (Table 3-1 + App. A)')
    ax[1].plot(t, heave7, ':', label='7 DOF, seat left out')
    ax[1].set_ylabel('body heave [m]\n(cf. Figs. 3-14, 3-17)')
    ax[1].legend(loc='lower right', fontsize=8)
    ax[2].plot(t, np.rad2deg(pitch), label='8 DOF, with seat')
    ax[2].plot(t, np.rad2deg(pitch7), ':', label='7 DOF, seat left out')
    ax[2].set_ylabel('body pitch [deg]\n(nose-down +; cf. Figs. 3-15, 3-16)')
    ax[2].set_xlabel('t [s]')
    ax[2].legend(loc='lower right', fontsize=8)
    for a in ax:
        a.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    import json
    print(json.dumps(summary(t, heave, pitch), indent=1))
    print(out)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
