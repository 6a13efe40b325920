"""Independent equations of motion of the vehicle models (displacement form), for tests.

Derived by hand from Newton's laws (thesis ch. 3 set-up, not its appendix matrices), about the
static equilibrium, small angles, ISO 8855 (z up, pitch nose-down positive, roll left-up
positive). Coordinates: body heave ``z``, pitch ``th``, roll ``ph``, unsprung ``zu_i``, seat
``zs``. Body point i at (x_i, y_i) moves by ``z - x_i th + y_i ph``.

Forces, per corner i: suspension ``Fs_i = k_i (zu_i - zc_i) + c_i (zu_i' - zc_i')`` pushes the
body up and the wheel down; tyre ``Ft_i = kt_i (zr_i - zu_i) + ct_i (zr_i' - zu_i')`` pushes
the wheel up. Body: ``M z'' = sum Fs_i``, ``Iyy th'' = sum (-x_i) Fs_i``,
``Ixx ph'' = sum y_i Fs_i``; wheel: ``mu_i zu_i'' = Ft_i - Fs_i``.

Written as scalar sums assembled entry by entry (no shared code with the bond-graph models).
State ``[q, q']``; inputs ``[zr_1..zr_n, zr_1'..zr_n']``.
"""
from __future__ import annotations

import numpy as np


def _second_order(Mm, Kk, Cc, Kin, Cin, elevation=False):
    """``M q'' + C q' + K q = Kin zr + Cin zr'`` as ``[q, q']`` (inputs ``[zr, zr']``), or with
    ``elevation`` as ``[q, v]``, ``v = q' - M^-1 Cin zr`` (inputs ``zr`` alone: then
    ``v' = M^-1 (-K q - C q' + Kin zr)`` with ``q' = v + M^-1 Cin zr``).
    """
    nd = Mm.shape[0]
    if elevation:
        Minv = np.linalg.inv(Mm)
        S = Minv @ Cin                      # q' = v + S zr
        A = np.block([[np.zeros((nd, nd)), np.eye(nd)], [-Minv @ Kk, -Minv @ Cc]])
        B = np.vstack([S, Minv @ (Kin - Cc @ S)])
        return A, B
    Minv = np.linalg.inv(Mm)
    A = np.block([[np.zeros((nd, nd)), np.eye(nd)], [-Minv @ Kk, -Minv @ Cc]])
    B = np.vstack([np.zeros((nd, Kin.shape[1] * 2)), Minv @ np.hstack([Kin, Cin])])
    return A, B


def full_car(M, Iyy, Ixx, x, y, k, c, mu, kt, ct, seat=None, elevation=False):
    """14-state (16 with a seat ``(ms, ks, cs, xs, ys)``) full car; returns (A, B, C, D).

    Outputs: heave, pitch, roll, their rates and accelerations (9 rows). With ``elevation``
    the inputs are the road elevations ``zr_1..zr_4`` alone (see :func:`_second_order`; the
    body rows of ``M^-1 Cin`` are zero, so the body rates and accelerations read the same
    rows).
    """
    n = 7 + (1 if seat else 0)
    Mm = np.zeros((n, n))
    Kk = np.zeros((n, n))
    Cc = np.zeros((n, n))
    Kin = np.zeros((n, 4))
    Cin = np.zeros((n, 4))
    Mm[0, 0], Mm[1, 1], Mm[2, 2] = M, Iyy, Ixx
    for i in range(4):
        Mm[3 + i, 3 + i] = mu[i]
        # lever of each body coordinate at corner i: dzc/dq for q = z, th, ph
        lev = (1.0, -x[i], y[i])
        for a in range(3):
            for b in range(3):
                Kk[a, b] += k[i] * lev[a] * lev[b]
                Cc[a, b] += c[i] * lev[a] * lev[b]
            Kk[a, 3 + i] -= k[i] * lev[a]
            Kk[3 + i, a] -= k[i] * lev[a]
            Cc[a, 3 + i] -= c[i] * lev[a]
            Cc[3 + i, a] -= c[i] * lev[a]
        Kk[3 + i, 3 + i] += k[i] + kt[i]
        Cc[3 + i, 3 + i] += c[i] + ct[i]
        Kin[3 + i, i] = kt[i]
        Cin[3 + i, i] = ct[i]
    if seat:
        ms, ks, cs, xs, ys = seat
        Mm[7, 7] = ms
        lev = (1.0, -xs, ys)
        for a in range(3):
            for b in range(3):
                Kk[a, b] += ks * lev[a] * lev[b]
                Cc[a, b] += cs * lev[a] * lev[b]
            Kk[a, 7] -= ks * lev[a]
            Kk[7, a] -= ks * lev[a]
            Cc[a, 7] -= cs * lev[a]
            Cc[7, a] -= cs * lev[a]
        Kk[7, 7] += ks
        Cc[7, 7] += cs
    A, B = _second_order(Mm, Kk, Cc, Kin, Cin, elevation)
    return _body_outputs(A, B, n, (0, 1, 2))


def half_car(M, Iyy, xf, xr, kf, kr, cf, cr, muf, mur, ktf, ktr, ctf, ctr):
    """8-state pitch-plane half car (body z, th; wheels f, r); inputs ``[zf, zr, zf', zr']``."""
    # Written out term by term.
    Mm = np.diag([M, Iyy, muf, mur])
    Kk = np.array([
        [kf + kr, -kf * xf - kr * xr, -kf, -kr],
        [-kf * xf - kr * xr, kf * xf ** 2 + kr * xr ** 2, kf * xf, kr * xr],
        [-kf, kf * xf, kf + ktf, 0.0],
        [-kr, kr * xr, 0.0, kr + ktr]])
    Cc = np.array([
        [cf + cr, -cf * xf - cr * xr, -cf, -cr],
        [-cf * xf - cr * xr, cf * xf ** 2 + cr * xr ** 2, cf * xf, cr * xr],
        [-cf, cf * xf, cf + ctf, 0.0],
        [-cr, cr * xr, 0.0, cr + ctr]])
    Kin = np.array([[0, 0], [0, 0], [ktf, 0], [0, ktr]], dtype=float)
    Cin = np.array([[0, 0], [0, 0], [ctf, 0], [0, ctr]], dtype=float)
    A, B = _second_order(Mm, Kk, Cc, Kin, Cin)
    return _body_outputs(A, B, 4, (0, 1, None))


def quarter_car(ms, mu, k, c, kt, ct):
    """4-state quarter car; inputs ``[zr, zr']``."""
    Mm = np.diag([ms, mu])
    Kk = np.array([[k, -k], [-k, k + kt]])
    Cc = np.array([[c, -c], [-c, c + ct]])
    A, B = _second_order(Mm, Kk, Cc, np.array([[0.0], [kt]]), np.array([[0.0], [ct]]))
    return _body_outputs(A, B, 2, (0, None, None))


def _body_outputs(A, B, nd, dof_index):
    """Rows: heave, pitch, roll, rates, accelerations (zero rows for missing DOFs)."""
    ns, m = A.shape[0], B.shape[1]
    C = np.zeros((9, ns))
    D = np.zeros((9, m))
    for r, j in enumerate(dof_index):
        if j is None:
            continue
        C[r, j] = 1.0
        C[3 + r, nd + j] = 1.0
        C[6 + r] = A[nd + j]
        D[6 + r] = B[nd + j]
    return A, B, C, D


def from_params(p, elevation=False):
    """The reference model for a validated ``vehicle_sim`` dict ``p`` (same conventions).

    ``elevation``: full cars only, inputs the road elevations alone (FL FR RL RR).
    """
    x, y = p['corner_x'], p['corner_y']
    k, c, mu = p['spring_stiffness'], p['damping'], p['unsprung_mass']
    kt, ct = p['tire_stiffness'], p['tire_damping']
    model = p['model']
    if model == 'quarter_car':
        ms = p['body_mass'] * (-x[2]) / (x[0] - x[2]) / 2.0
        return quarter_car(ms, mu[0], k[0], c[0], kt[0], ct[0])
    if model == 'half_car':
        return half_car(p['body_mass'] / 2, p['body_pitch_inertia'] / 2, x[0], x[2], k[0], k[2],
                        c[0], c[2], mu[0], mu[2], kt[0], kt[2], ct[0], ct[2])
    seat = None
    if model == 'full_car_seat':
        seat = (p['seat_mass'], p['seat_stiffness'], p['seat_damping'], p['seat_x'],
                p['seat_y'])
    return full_car(p['body_mass'], p['body_pitch_inertia'], p['body_roll_inertia'], x, y, k, c,
                    mu, kt, ct, seat, elevation)


def simulate_elevation(p, t, z):
    """Body outputs (k, 9) of the full-car reference (:func:`from_params` with ``elevation``)
    for road elevations ``z`` (k, 4) [m] at times ``t`` [s], by ``scipy.signal.lsim`` (linear
    interpolation of ``z``), from rest at zero deflection.
    """
    import scipy.signal
    A, B, C, D = from_params(p, elevation=True)
    # from rest: q = 0 and q' = 0, so v = -M^-1 Cin z(0) = -B[:nd] z(0)
    nd = A.shape[0] // 2
    x0 = np.zeros(A.shape[0])
    x0[nd:] = -B[:nd] @ z[0]
    _, y, _ = scipy.signal.lsim((A, B, C, D), z, t, X0=x0)
    return y
