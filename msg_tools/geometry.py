"""The component's geometry and its parameter schema: the ground floor both packages use.

``suspension_sim`` (the component on its mounts) and ``fatigue_node`` (the plate FE and the
stress model) read the same ``mount_force`` section: the component's footprint, thickness and
density, the mount names and positions. This module is their one home, so neither package
reaches into the other for them (pure: numpy and :mod:`msg_tools` only, no rclpy).
Thesis sections 3.6, 5.2 and 5.3.8 (see ``suspension_sim.component`` for the model).
"""
from __future__ import annotations

from typing import Sequence, Tuple

import numpy as np

from .errors import ParameterError
from .params import Param, ParamSchema

__all__ = ['NODE', 'LOCATIONS', 'MOUNT_FORCE_SCHEMA', 'PLATE_FOOTPRINT', 'PLATE_THICKNESS',
           'PLATE_DENSITY', 'MOUNT_INSET', 'MOUNT_STIFFNESS', 'MOUNT_DAMPING',
           'mount_force_channels', 'default_mount_positions']

#: The parameter section (and node) the component's parameters live in.
NODE = 'mount_force'

#: Mounting-location presets of thesis section 5.2, plus ``custom`` (``location_xyz``).
LOCATIONS = ('corner', 'front', 'cg', 'center', 'custom')

# --- default component: a thin structural-steel plate (thesis sections 3.6, 5.3.8) ----------
PLATE_FOOTPRINT = (0.4, 0.3)      # m, length (x) x width (y)
PLATE_THICKNESS = 0.003           # m
PLATE_DENSITY = 7850.0            # kg/m^3, structural steel / AISI 1040
MOUNT_INSET = 0.025               # m, mount centre from each plate edge
# Rubber mounts: 4 mounts carry the 2.83 kg plate; kz = 17.5 kN/m per mount puts the vertical
# mount mode at 25.0 Hz (2.5 x the ~10 Hz wheel hop: isolation above 35 Hz), shear stiffness
# 0.4 x the compression stiffness (typical of bonded rubber), damping ratio ~0.1 in each axis
# (rubber loss factor ~0.2): c = 2 * 0.1 * sqrt(k * m / 4).
MOUNT_STIFFNESS = (7000.0, 7000.0, 17500.0)    # N/m
MOUNT_DAMPING = (14.0, 14.0, 22.0)             # N s/m

MOUNT_FORCE_SCHEMA = ParamSchema(NODE, (
    Param('location', 'corner', 'mounting location on the body (thesis sec. 5.2): corner, front, '
          'cg, center, or custom (location_xyz)', choices=LOCATIONS),
    Param('location_xyz', (0.0, 0.0, 0.2515), 'component CG in the body frame relative to the '
          'body CG (x forward, y left, z up); used when location is custom', 'm', length=3,
          min=-10.0, max=10.0),
    Param('component_mass', 0.0, 'component mass; 0 = the plate: density x length x width x '
          'thickness', 'kg', min=0.0, max=1e5),
    Param('component_inertia', (0.0, 0.0, 0.0), '[Ixx, Iyy, Izz] about the component CG; all 0 '
          '= uniform plate of component_mass', 'kg m^2', length=3, min=0.0, max=1e5),
    Param('component_density', PLATE_DENSITY, 'plate material density (used when component_mass '
          'is 0, and by the plate FE)', 'kg/m^3', min=0.0, max=1e5, min_exclusive=True),
    Param('component_footprint', PLATE_FOOTPRINT, '[length (x), width (y)] of the component '
          'plate', 'm', length=2, min=0.0, max=10.0, min_exclusive=True),
    Param('component_thickness', PLATE_THICKNESS, 'plate thickness', 'm', min=0.0, max=1.0,
          min_exclusive=True),
    Param('mount_names', ('fl', 'fr', 'rl', 'rr'), 'one name per mount (channel and frame_id '
          'suffix)', element=str),
    Param('mount_positions', (), 'flattened x, y, z per mount relative to the component CG; '
          'empty = the footprint corners inset by mount_inset, at the plate bottom face (z = '
          '-thickness/2), ordered fl, fr, rl, rr', 'm', element=float, min=-10.0, max=10.0),
    Param('mount_inset', MOUNT_INSET, 'default mounts: distance of the mount centre from the '
          'plate edges', 'm', min=0.0, max=5.0),
    Param('mount_stiffness', MOUNT_STIFFNESS, '[kx, ky, kz] of every mount, or 3 per mount '
          '(rubber pad, K_pad of eq. 3.2)', 'N/m', element=float, min=0.0, max=1e10),
    Param('mount_damping', MOUNT_DAMPING, '[cx, cy, cz] of every mount, or 3 per mount (R_pad of '
          'eq. 3.1)', 'N s/m', element=float, min=0.0, max=1e8),
    Param('mount_bolt_stiffness', (0.0, 0.0, 0.0), 'bolt stiffness in parallel with the pad '
          '(K_bolt, eq. 3.2), 3 or 3 per mount', 'N/m', element=float, min=0.0, max=1e10),
    Param('mount_bolt_damping', (0.0, 0.0, 0.0), 'bolt damping in parallel with the pad '
          '(R_bolt, eq. 3.1), 3 or 3 per mount', 'N s/m', element=float, min=0.0, max=1e8),
    Param('bolt_diameter', 0.010, 'nominal bolt diameter (thesis sec. 5.3.8)', 'm', min=0.0,
          max=1.0, min_exclusive=True),
    Param('bolt_head_diameter', 0.015, 'bolt head diameter: the area the mount force acts on '
          '(thesis sec. 5.3.8)', 'm', min=0.0, max=1.0, min_exclusive=True),
    Param('body_length', 4.3, 'length of the body outline', 'm', min=0.0, max=50.0,
          min_exclusive=True),
    Param('body_width', 1.7, 'width of the body outline (centred on y = 0)', 'm', min=0.0,
          max=10.0, min_exclusive=True),
    Param('body_front_overhang', 0.85, 'front edge of the body outline ahead of the front axle '
          '(front axle x = mean of vehicle_sim.corner_x FL, FR)', 'm', min=-10.0, max=10.0),
    Param('attachment_height', 0.25, 'height of the mounting surface (the mounts) above the '
          'body CG, for the presets', 'm', min=-5.0, max=5.0),
    Param('gravity', 9.80665, 'gravitational acceleration for the static preload of the '
          'mounts; 0 = dynamic forces only', 'm/s^2', min=0.0, max=100.0),
    Param('mount_max_deflection', 0.0, 'allowable mount deflection (peak, any axis) for the '
          'validity flag; 0 = none given (deflections reported, not checked)', 'm', min=0.0,
          max=1.0),
    Param('dt', 0.001, 'sample step of the body-motion stream', 's', min=0.0, max=1.0,
          min_exclusive=True),
    Param('vehicle_params_file', '', 'node only: params file whose vehicle_sim section gives '
          'the corner geometry (front axle) for the body outline; empty: the vehicle_sim '
          'defaults (one-process runs and replay pass the section directly)'),
    Param('viewer_max_rate_hz', 30.0, 'node: most WrenchStamped messages per mount per wall '
          'second (viewers; 0 = no cap)', 'Hz', min=0.0, max=1e4),
    Param('wrench_decimation', 50, 'publish a WrenchStamped per mount every this many samples',
          '', min=1, max=1000000),
))


def _key(name: str) -> str:
    return f'{NODE}.{name}'


def mount_force_channels(mount_names: Sequence[str]) -> Tuple[str, ...]:
    """``('t', fx_<m>, fy_<m>, fz_<m> for each mount m)`` of ``/mounts/forces``."""
    return ('t',) + tuple(f'f{a}_{m}' for m in mount_names for a in 'xyz')


def default_mount_positions(footprint, thickness: float = 0.0,
                            inset: float = MOUNT_INSET) -> np.ndarray:
    """Mount centres at the plate's corners, relative to the plate's CG.

    Parameters
    ----------
    footprint : (2,) array_like
        Plate length along x and width along y [m].
    thickness : float
        Plate thickness [m]; the mounts sit on the bottom face, ``z = -thickness / 2``.
    inset : float
        Distance of each mount centre from the two nearest plate edges [m].

    Returns
    -------
    ndarray, shape (4, 3)
        Rows fl, fr, rl, rr: ``(+-(L/2 - inset), +-(W/2 - inset), -thickness/2)`` [m].
    """
    L, W = (float(v) for v in footprint)
    a, b = L / 2 - inset, W / 2 - inset
    if a <= 0 or b <= 0:
        raise ParameterError(_key('mount_inset'), f'less than half the footprint ({L}, {W}) m',
                             inset)
    h = -float(thickness) / 2
    return np.array([[a, b, h], [a, -b, h], [-a, b, h], [-a, -b, h]])
