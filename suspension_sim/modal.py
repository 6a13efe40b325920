"""Modal analysis of the vehicle models (pure; no ROS). Thesis section 5.5.

For ``x' = A x`` the modes are the eigenpairs ``(lambda, v)`` of ``A``; a complex pair gives
the real motion ``x(t) = 2 e^(sigma t) Re(v e^(j omega t))`` (thesis eq. 5.7). For each pair:

* natural frequency ``f_n = |lambda| / (2 pi)`` [Hz] (undamped), damped
  ``f_d = Im(lambda)/(2 pi)``,
* damping ratio ``zeta = -Re(lambda) / |lambda|``,
* the shape at body points: the body displacement ``heave - x pitch + y roll`` [m] of the
  eigenvector (free vibration: road elevation zero), phase-aligned so that the largest body
  or wheel displacement is real and positive, and scaled so that it is 1,
* a label from the largest displacement participation: ``heave``, ``pitch``, ``roll`` (or a
  combination such as ``heave+pitch``), ``wheel hop <corner(s)>``, ``seat``.

Dominant-mode rule (thesis sec. 5.5, after its ref. [24]): modes whose eigenvalue magnitude
is more than 5 times that of the first (lowest) mode play no part in the overall response;
the others are *dominant*.

Zero eigenvalues (the full car's warp integrator, or the self-stress states of a component on
more mounts than it needs) have no frequency and are reported separately.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from msg_tools.errors import ModelError

from .lti import StateSpace
from .vehicle import CORNERS

__all__ = ['Mode', 'modal_analysis', 'dominant_modes', 'point_displacement', 'modes_to_json',
           'DOMINANT_FACTOR', 'plot_modes', 'modal_participation']

#: thesis sec. 5.5: eigenvalues more than 5 times the first play no part in the response
DOMINANT_FACTOR = 5.0
#: relative size under which an eigenvalue counts as zero
ZERO_TOL = 1e-8


@dataclass
class Mode:
    """One vibration mode (one per complex-conjugate pair or real eigenvalue)."""

    eigenvalue: complex
    frequency_hz: float            # undamped natural frequency |lambda| / 2 pi
    damped_frequency_hz: float     # Im(lambda) / 2 pi
    damping_ratio: float
    label: str
    body: Dict[str, float]         # modal heave (m), pitch (rad), roll (rad), normalized
    wheels: Dict[str, float]       # modal unsprung displacement per corner (m)
    shape: Dict[str, float]        # body displacement at cg and corners (m)
    dominant: bool = False
    vector: np.ndarray = field(default=None, repr=False)   # phase-aligned eigenvector


def _row(model: StateSpace, name: str) -> Optional[np.ndarray]:
    return model.C[model.output_names.index(name)] if name in model.output_names else None


def point_displacement(mode: Mode, x: float, y: float) -> float:
    """Modal vertical displacement of the body point ``(x, y)`` [m] (ISO 8855, small angles)."""
    b = mode.body
    return b['heave'] - x * b['pitch'] + y * b['roll']


def modal_analysis(model: StateSpace, corner_x: Sequence[float] = None,
                   corner_y: Sequence[float] = None,
                   points: Dict[str, Tuple[float, float]] = None) -> Tuple[List[Mode], int]:
    """Modes of a vehicle model from :func:`suspension_sim.vehicle.build_vehicle_model`.

    Parameters
    ----------
    model : StateSpace
        Needs the outputs ``body_heave``, ``body_pitch``, ``body_roll``.
    corner_x, corner_y : sequence of 4 float, optional
        Corner positions [m] relative to the body CG (FL, FR, RL, RR) for the shape and the
        label's lever arms.
    points : dict, optional
        Extra named body points ``{name: (x, y)}`` [m] whose modal displacement is reported.

    Returns
    -------
    modes : list of Mode
        Sorted by natural frequency, with the dominant flag set (:func:`dominant_modes`).
    n_zero : int
        Number of zero eigenvalues left out.
    """
    rows = {d: _row(model, f'body_{d}') for d in ('heave', 'pitch', 'roll')}
    if any(r is None for r in rows.values()):
        raise ModelError('modal analysis needs the outputs body_heave, body_pitch, body_roll')
    cx = np.zeros(4) if corner_x is None else np.asarray(corner_x, dtype=float)
    cy = np.zeros(4) if corner_y is None else np.asarray(corner_y, dtype=float)
    pts = {'cg': (0.0, 0.0)}
    pts.update({c: (cx[i], cy[i]) for i, c in enumerate(CORNERS)})
    pts.update(points or {})
    lam, V = np.linalg.eig(model.A)
    scale = max(1.0, np.abs(lam).max())
    wheel_idx = {c: model.state_names.index(f'q_tire_{c}') for c in CORNERS
                 if f'q_tire_{c}' in model.state_names}
    seat_row = _row(model, 'seat_heave')
    arm_p = max(np.abs(cx).max(), 1e-3)
    arm_r = max(np.abs(cy).max(), 1e-3)
    modes, n_zero = [], 0
    for i, lv in enumerate(lam):
        if abs(lv) <= ZERO_TOL * scale:
            n_zero += 1
            continue
        if lv.imag < -ZERO_TOL * scale:
            continue                       # the partner with Im > 0 represents the pair
        v = V[:, i]
        body = {d: complex(r @ v) for d, r in rows.items()}
        wheels = {c: complex(-v[j]) for c, j in wheel_idx.items()}   # z_u = -q_tire (road 0)
        seat = complex(seat_row @ v) if seat_row is not None else 0j
        part = {'heave': abs(body['heave']), 'pitch': abs(body['pitch']) * arm_p,
                'roll': abs(body['roll']) * arm_r}
        part.update({f'wheel_{c}': abs(w) for c, w in wheels.items()})
        if seat_row is not None:
            part['seat'] = abs(seat - body['heave'])
        cand = [body['heave'], body['pitch'] * arm_p, body['roll'] * arm_r,
                *wheels.values(), seat]
        ref = max(cand, key=abs)
        if abs(ref) == 0:
            continue
        rot = abs(ref) / ref                 # phase so that the largest is real positive
        body_r = {d: float((b * rot).real / abs(ref)) for d, b in body.items()}
        wheels_r = {c: float((w * rot).real / abs(ref)) for c, w in wheels.items()}
        m = Mode(complex(lv), float(abs(lv) / (2 * np.pi)), float(abs(lv.imag) / (2 * np.pi)),
                 float(-lv.real / abs(lv)), _label(part), body_r, wheels_r, {},
                 vector=v * rot / abs(ref))
        m.shape = {name: float(point_displacement(m, px, py)) for name, (px, py) in pts.items()}
        modes.append(m)
    modes.sort(key=lambda m: m.frequency_hz)
    for m in dominant_modes(modes):
        m.dominant = True
    return modes, n_zero


def modal_participation(modes: Sequence[Mode], body_motion: np.ndarray) -> np.ndarray:
    """Participation of each mode in a simulated body response, normalised to max 1.

    The body displacements ``body_motion`` (k, 3: heave m, pitch rad, roll rad) are resolved
    on the modes' (real, normalised) body shapes by least squares,
    ``body(t) = sum_m c_m(t) (heave_m, pitch_m, roll_m)``; the participation of mode ``m`` is
    ``rms(c_m)`` divided by the largest. A mode the road does not excite (e.g. roll under
    identical left and right tracks) gets ~0, so an indicator weighted by it does not count
    that mode's motion. Returns zeros when the body does not move.
    """
    S = np.array([[m.body['heave'], m.body['pitch'], m.body['roll']] for m in modes]).T
    b = np.asarray(body_motion, dtype=float)
    if b.ndim != 2 or b.shape[1] != 3:
        raise ModelError(f'body_motion: expected shape (k, 3), got {b.shape}')
    if S.size == 0:
        return np.zeros(0)
    # columns scaled to the response's rms so heave (m) and the angles (rad) weigh alike
    scale = np.sqrt(np.mean(b * b, axis=0))
    scale = np.where(scale > 0, scale, 1.0)
    c, *_ = np.linalg.lstsq(S / scale[:, None], (b / scale).T, rcond=None)
    w = np.sqrt(np.mean(c * c, axis=1))
    top = w.max()
    return w / top if top > 0 else np.zeros_like(w)


def _label(part: Dict[str, float]) -> str:
    top = max(part.values())
    wheels = sorted(k[6:] for k, v in part.items() if k.startswith('wheel_') and v >= 0.5 * top)
    body = [k for k in ('heave', 'pitch', 'roll') if part[k] >= 0.5 * top]
    if part.get('seat', 0.0) >= top and part['seat'] > 0:
        return 'seat'
    best = max(part, key=part.get)
    if best.startswith('wheel_'):
        return 'wheel hop ' + ' '.join(wheels)
    return '+'.join(body)


def dominant_modes(modes: Sequence[Mode], factor: float = DOMINANT_FACTOR) -> List[Mode]:
    """Thesis sec. 5.5: the modes with ``|lambda| <= factor * |lambda_first|``."""
    if not modes:
        return []
    first = min(abs(m.eigenvalue) for m in modes)
    return [m for m in modes if abs(m.eigenvalue) <= factor * first]


def modes_to_json(modes: Sequence[Mode]) -> List[dict]:
    """JSON-ready dicts: eigenvalue [re, im], frequency_hz, damping_ratio, label, shape, ..."""
    return [{'eigenvalue': [m.eigenvalue.real, m.eigenvalue.imag],
             'frequency_hz': m.frequency_hz, 'damped_frequency_hz': m.damped_frequency_hz,
             'damping_ratio': m.damping_ratio, 'label': m.label, 'dominant': m.dominant,
             'shape': dict(m.shape), 'body': dict(m.body), 'wheels': dict(m.wheels)}
            for m in modes]


def plot_modes(modes: Sequence[Mode], corner_x, corner_y, path) -> None:
    """Draw each mode's body shape (corner and CG displacements) into a PNG at ``path``."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    n = len(modes)
    cols = min(4, max(1, n))
    rows = (n + cols - 1) // cols
    fig = plt.figure(figsize=(3.9 * cols, 3.6 * rows))
    cx, cy = np.asarray(corner_x, float), np.asarray(corner_y, float)
    order = [0, 1, 3, 2, 0]             # FL FR RR RL FL outline
    for k, m in enumerate(modes):
        ax = fig.add_subplot(rows, cols, k + 1, projection='3d')
        z = np.array([point_displacement(m, cx[i], cy[i]) for i in range(4)])
        ax.plot(cx[order], cy[order], np.zeros(5), color='0.7', lw=1)
        ax.plot(cx[order], cy[order], z[order], color='C0', lw=2)
        ax.scatter([0], [0], [m.shape['cg']], color='C3')
        ax.set_title(f'mode {k + 1}: {m.label}\n{m.frequency_hz:.2f} Hz, zeta '
                     f'{m.damping_ratio:.2f}', fontsize=8)
        ax.set_xlabel('x [m] (forward +)', fontsize=7)
        ax.set_ylabel('y [m] (left +)', fontsize=7)
        # Mode shapes are normalised (dimensionless): the vertical axis is relative.
        ax.set_zlabel('z [-] (normalised)', fontsize=7)
        zmax = 1.1 * max(1.0, float(np.max(np.abs(z))), abs(float(m.shape['cg'])))
        ax.set_zlim(-zmax, zmax)
        ax.tick_params(labelsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
