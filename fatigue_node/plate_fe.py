"""Flat-shell finite-element model of a thin rectangular plate (pure numpy/scipy).

The thesis' component (sections 5.3.6-5.3.9) is a thin steel plate bolted at four points,
free in space apart from its mounts. This module builds, on a structured (tensor-product)
mesh of rectangular elements, graded towards the mounts,

* membrane: 4-node bilinear quadrilateral with Wilson/Taylor incompatible modes (QM6; Taylor,
  Beresford & Wilson, IJNME 10 (1976) 1211-1219), statically condensed, so in-plane bending of
  the plate is represented without parasitic shear;
* bending: MITC4 Reissner-Mindlin plate element (Bathe & Dvorkin, IJNME 21 (1985) 367-383)
  whose assumed transverse shear strains are tied at the edge midpoints, so it does not
  shear-lock for thin plates (t/L = 1e-2 ... 1e-3) and converges to Kirchhoff theory;
* consistent mass matrices (translational ``rho t`` and rotary ``rho t^3/12`` inertia with the
  elements' own interpolation);
* loads spread uniformly over the bolt-head annulus (bolt-head diameter 15 mm, bolt 10 mm,
  thesis section 5.3.8) by consistent (shape-function) integration;
* inertia relief for the free plate: the applied loads ``f`` are balanced by the rigid-body
  inertial loads ``-M Phi a`` with ``a = (Phi^T M Phi)^-1 Phi^T f`` (MSC Nastran's SUPORT /
  inertia-relief method); the balanced system is solved on a statically determinate set of
  reference supports and the rigid-body part removed (``u^T M Phi = 0``), so displacements and
  stresses do not depend on the reference supports chosen;
* plane stresses at the top (z = +t/2) and bottom (z = -t/2) surfaces,
  ``sigma = N/t +- 6 M/t^2``;
* the first elastic natural frequency of the free plate (generalised eigenproblem);
* a Heywood stress-concentration factor for a bolt hole (:func:`bolt_hole_kt`).

Conventions: x forward, y left, z up (component frame, origin at the CG = plate centre; the
mid-plane contains the CG). Membrane dofs per node ``(u, v)`` [m]; bending dofs per node
``(w, beta_x, beta_y)`` [m, rad] with the in-plane displacement through the thickness
``u(z) = u + z beta_x``, ``v(z) = v + z beta_y`` (Kirchhoff limit ``beta_x = -dw/dx``).
A flat plate loaded in its mid-plane has uncoupled membrane and bending problems, so they are
assembled and solved separately. Forces on the mounts act at the mid-plane (a bolt offset
from the mid-plane would add moments; not modelled). The bolt holes are not meshed: the
stresses are those of the plate without holes, and the hole's local raise is the user's
stress-concentration factor.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Optional, Sequence, Tuple

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from msg_tools.errors import ModelError, ParameterError
# the component's geometry: one home for both packages (MOUNT_INSET: the default mounts' inset)
from msg_tools.geometry import MOUNT_INSET, default_mount_positions

from .stress import StressModel, force_channel_names

__all__ = ['PlateModel', 'StaticSolution', 'plate_stress_model', 'plate_modal_basis',
           'default_mount_positions', 'probe_points', 'graded_grid',
           'natural_frequency_warning', 'bolt_hole_kt', 'BOLT_HEAD_DIAMETER', 'BOLT_DIAMETER',
           'PROBE_RADIUS', 'MOUNT_INSET', 'SHEAR_CORRECTION']

#: Bolt-head diameter (m), thesis section 5.3.8: the mount force acts on the head's annulus.
BOLT_HEAD_DIAMETER = 0.015
#: Nominal bolt diameter (m), thesis section 5.3.8: inner diameter of the loaded annulus.
BOLT_DIAMETER = 0.010
#: Distance (m) of the four probes of each mount from the bolt axis (one bolt-head diameter,
#: i.e. 3.75 mm outside the head's edge), at 0, 90, 180, 270 degrees from +x.
PROBE_RADIUS = 0.015
#: Reissner-Mindlin transverse shear correction factor.
SHEAR_CORRECTION = 5.0 / 6.0

_GAUSS = 1.0 / math.sqrt(3.0)
_XI = np.array([-1.0, 1.0, 1.0, -1.0])    # local node order: (-1,-1) (1,-1) (1,1) (-1,1)
_ETA = np.array([-1.0, -1.0, 1.0, 1.0])


def _shape(xi: float, eta: float):
    """Bilinear shape functions and their natural derivatives, each shape (4,)."""
    N = 0.25 * (1 + _XI * xi) * (1 + _ETA * eta)
    dN_dxi = 0.25 * _XI * (1 + _ETA * eta)
    dN_deta = 0.25 * _ETA * (1 + _XI * xi)
    return N, dN_dxi, dN_deta


def _gauss_points():
    return [(sx * _GAUSS, sy * _GAUSS) for sy in (-1, 1) for sx in (-1, 1)]


def _iso(E: float, nu: float) -> np.ndarray:
    return E / (1 - nu * nu) * np.array([[1, nu, 0], [nu, 1, 0], [0, 0, (1 - nu) / 2]])


class _Element:
    """Matrices of one rectangular element of half-sizes a (x) and b (y), in m."""

    def __init__(self, a: float, b: float, t: float, E: float, nu: float, rho: float):
        self.a, self.b = a, b
        C = _iso(E, nu)
        Dm = C * t                         # membrane stiffness N/m
        Db = C * t ** 3 / 12.0             # bending stiffness N m
        G = E / (2 * (1 + nu))
        Ds = SHEAR_CORRECTION * G * t * np.eye(2)
        J = a * b
        # membrane Q4 + incompatible modes (condensed)
        Kuu, Kua, Kaa = np.zeros((8, 8)), np.zeros((8, 4)), np.zeros((4, 4))
        Kb, Ks = np.zeros((12, 12)), np.zeros((12, 12))
        Mm, Mb = np.zeros((8, 8)), np.zeros((12, 12))
        for xi, eta in _gauss_points():
            N = _shape(xi, eta)[0]
            Bu, Ba = self.membrane_B(xi, eta)
            Kuu += J * Bu.T @ Dm @ Bu
            Kua += J * Bu.T @ Dm @ Ba
            Kaa += J * Ba.T @ Dm @ Ba
            Bb = self.curvature_B(xi, eta)
            Kb += J * Bb.T @ Db @ Bb
            Bs = self.shear_B(xi, eta)
            Ks += J * Bs.T @ Ds @ Bs
            NN = np.outer(N, N) * J
            Mm[0::2, 0::2] += rho * t * NN
            Mm[1::2, 1::2] += rho * t * NN
            Mb[0::3, 0::3] += rho * t * NN
            Mb[1::3, 1::3] += rho * t ** 3 / 12 * NN
            Mb[2::3, 2::3] += rho * t ** 3 / 12 * NN
        self.R = -np.linalg.solve(Kaa, Kua.T)          # alpha = R u   (4, 8)
        self.Km = Kuu + Kua @ self.R
        self.Kb = Kb + Ks
        self.Mm, self.Mb = Mm, Mb
        self.Dm, self.Db = Dm, Db

    def _dN(self, xi, eta):
        N, dxi, deta = _shape(xi, eta)
        return N, dxi / self.a, deta / self.b

    def membrane_B(self, xi, eta):
        """Compatible (3, 8) and incompatible-mode (3, 4) strain matrices [1/m]."""
        _, dx, dy = self._dN(xi, eta)
        Bu = np.zeros((3, 8))
        Bu[0, 0::2] = dx
        Bu[1, 1::2] = dy
        Bu[2, 0::2] = dy
        Bu[2, 1::2] = dx
        # modes (1 - xi^2), (1 - eta^2) for u (alpha 0, 1) and v (alpha 2, 3)
        p1x, p2y = -2 * xi / self.a, -2 * eta / self.b
        Ba = np.zeros((3, 4))
        Ba[0, 0] = p1x
        Ba[1, 3] = p2y
        Ba[2, 1] = p2y
        Ba[2, 2] = p1x
        return Bu, Ba

    def membrane_strain_B(self, xi, eta):
        Bu, Ba = self.membrane_B(xi, eta)
        return Bu + Ba @ self.R

    def curvature_B(self, xi, eta):
        """(3, 12): [kx, ky, kxy] = [dbx/dx, dby/dy, dbx/dy + dby/dx] [1/m]."""
        _, dx, dy = self._dN(xi, eta)
        B = np.zeros((3, 12))
        B[0, 1::3] = dx
        B[1, 2::3] = dy
        B[2, 1::3] = dy
        B[2, 2::3] = dx
        return B

    def _shear_direct(self, xi, eta):
        N, dx, dy = self._dN(xi, eta)
        B = np.zeros((2, 12))
        B[0, 0::3], B[0, 1::3] = dx, N      # gxz = dw/dx + bx
        B[1, 0::3], B[1, 2::3] = dy, N      # gyz = dw/dy + by
        return B

    def shear_B(self, xi, eta):
        """MITC4 assumed shear strains (2, 12): gxz tied at (0, -+1), gyz at (-+1, 0)."""
        B = np.zeros((2, 12))
        B[0] = (0.5 * (1 - eta) * self._shear_direct(0.0, -1.0)[0]
                + 0.5 * (1 + eta) * self._shear_direct(0.0, 1.0)[0])
        B[1] = (0.5 * (1 - xi) * self._shear_direct(-1.0, 0.0)[1]
                + 0.5 * (1 + xi) * self._shear_direct(1.0, 0.0)[1])
        return B


@dataclass(frozen=True)
class StaticSolution:
    """Result of a static or inertia-relief solve (columns = load cases).

    Attributes
    ----------
    u_membrane : ndarray (2 n_nodes, k)
        ``u, v`` per node [m].
    u_bending : ndarray (3 n_nodes, k)
        ``w, beta_x, beta_y`` per node [m, rad].
    f_membrane, f_bending : ndarray
        Loads the structure is in equilibrium with [N, N m]: applied plus inertial loads for
        inertia relief, applied loads otherwise.
    acc_membrane, acc_bending : ndarray (3, k) or None
        Rigid-body accelerations (inertia relief): membrane ``[ax, ay, alpha_z]`` [m/s^2,
        rad/s^2]; bending ``[az, alpha_x, alpha_y]`` in the basis of
        :meth:`PlateModel.rigid_modes`.
    """

    u_membrane: np.ndarray
    u_bending: np.ndarray
    f_membrane: np.ndarray
    f_bending: np.ndarray
    acc_membrane: Optional[np.ndarray] = None
    acc_bending: Optional[np.ndarray] = None


def _factor(A):
    """Sparse LU of a symmetric positive-definite matrix: SuperLU in symmetric mode (minimum
    degree on A^T + A, diagonal pivots), about 3x faster than the default column ordering.
    """
    return spla.splu(sp.csc_matrix(A), permc_spec='MMD_AT_PLUS_A', diag_pivot_thresh=0.0,
                     options={'SymmetricMode': True})


def _as_columns(f, n: int, name: str) -> np.ndarray:
    f = np.zeros((n, 1)) if f is None else np.asarray(f, dtype=float)
    if f.ndim == 1:
        f = f[:, None]
    if f.ndim != 2 or f.shape[0] != n:
        raise ParameterError(name, f'an array with {n} rows (one per dof)', f'shape {f.shape}')
    return f


class PlateModel:
    """Flat-shell model of a rectangular plate on a structured mesh of rectangles.

    The mesh is the tensor product of the node coordinates ``x_nodes`` and ``y_nodes`` (a
    uniform ``nx x ny`` grid by default, or a graded one, see :func:`graded_grid`).

    Parameters
    ----------
    length_x, width_y : float
        Plate size in m (x forward, y left).
    thickness : float
        m.
    youngs_modulus : float
        Pa.
    poisson : float
        Poisson's ratio, 0 <= nu < 0.5.
    density : float
        kg/m^3.
    nx, ny : int
        Elements along x and y of a uniform grid (ignored where ``x_nodes`` / ``y_nodes``).
    origin : (float, float), optional
        Position (m) of the corner with the smallest x and y; default centres the plate on
        the origin (the component's CG).
    x_nodes, y_nodes : array_like, optional
        Increasing node coordinates (m) from ``origin`` to ``origin + length``.
    """

    def __init__(self, length_x: float, width_y: float, thickness: float,
                 youngs_modulus: float = 200e9, poisson: float = 0.3, density: float = 7850.0,
                 nx: int = 40, ny: int = 30, origin: Optional[Tuple[float, float]] = None,
                 x_nodes=None, y_nodes=None):
        for name, v in (('length_x', length_x), ('width_y', width_y), ('thickness', thickness),
                        ('youngs_modulus', youngs_modulus), ('density', density)):
            if not (np.isfinite(v) and v > 0):
                raise ParameterError(name, 'a positive finite number', v)
        if not (0.0 <= poisson < 0.5):
            raise ParameterError('poisson', 'a number in [0, 0.5)', poisson)
        if int(nx) != nx or int(ny) != ny or nx < 1 or ny < 1:
            raise ParameterError('nx, ny', 'positive integers', (nx, ny))
        self.Lx, self.Ly, self.t = float(length_x), float(width_y), float(thickness)
        self.E, self.nu, self.rho = float(youngs_modulus), float(poisson), float(density)
        self.x0, self.y0 = ((-self.Lx / 2, -self.Ly / 2) if origin is None
                            else (float(origin[0]), float(origin[1])))
        self.xg = self._grid('x_nodes', x_nodes, self.x0, self.Lx, int(nx))
        self.yg = self._grid('y_nodes', y_nodes, self.y0, self.Ly, int(ny))
        self.nx, self.ny = len(self.xg) - 1, len(self.yg) - 1
        X, Y = np.meshgrid(self.xg, self.yg, indexing='xy')
        #: node coordinates (n_nodes, 2) m; node id = j (nx + 1) + i
        self.nodes_xy = np.column_stack([X.ravel(), Y.ravel()])
        ie, je = np.meshgrid(np.arange(self.nx), np.arange(self.ny), indexing='xy')
        n0 = (je * (self.nx + 1) + ie).ravel()
        #: element connectivity (n_elements, 4), counter-clockwise from (x-, y-)
        self.elements = np.column_stack([n0, n0 + 1, n0 + self.nx + 2, n0 + self.nx + 1])
        self.n_nodes = self.nodes_xy.shape[0]
        # one element-matrix set per distinct (dx, dy): identical rectangles share it
        dxe, dye = np.diff(self.xg), np.diff(self.yg)
        ux, ix = np.unique(np.round(dxe / self.Lx, 12), return_inverse=True)
        uy, iy = np.unique(np.round(dye / self.Ly, 12), return_inverse=True)
        self._types = {}
        etype = (iy[je.ravel()] * len(ux) + ix[ie.ravel()])
        for k in np.unique(etype):
            a = 0.5 * ux[k % len(ux)] * self.Lx
            b = 0.5 * uy[k // len(ux)] * self.Ly
            self._types[int(k)] = _Element(a, b, self.t, self.E, self.nu, self.rho)
        self._etype = etype
        #: element areas (n_elements,) m^2
        self.element_area = (dxe[ie.ravel()] * dye[je.ravel()])
        self.K_membrane = self._assemble('Km', 2)
        self.M_membrane = self._assemble('Mm', 2)
        self.K_bending = self._assemble('Kb', 3)
        self.M_bending = self._assemble('Mb', 3)

    @staticmethod
    def _grid(name, nodes, lo, length, n) -> np.ndarray:
        if nodes is None:
            return lo + length * np.arange(n + 1) / n
        g = np.asarray(nodes, dtype=float)
        if (g.ndim != 1 or len(g) < 2 or np.any(np.diff(g) <= 0)
                or abs(g[0] - lo) > 1e-12 * length or abs(g[-1] - lo - length) > 1e-9 * length):
            raise ParameterError(name, f'increasing node coordinates from {lo:g} to '
                                 f'{lo + length:g} m', g)
        g = g.copy()
        g[0], g[-1] = lo, lo + length
        return g

    def element_of(self, e: int) -> '_Element':
        return self._types[int(self._etype[e])]

    # ----------------------------------------------------------------- assembly, dofs
    def _element_dofs(self, per_node: int) -> np.ndarray:
        return (self.elements[:, :, None] * per_node
                + np.arange(per_node)[None, None, :]).reshape(len(self.elements), -1)

    def _assemble(self, which: str, per_node: int) -> sp.csc_matrix:
        dofs = self._element_dofs(per_node)
        ne, nd = dofs.shape
        rows = np.repeat(dofs, nd, axis=1).ravel()
        cols = np.tile(dofs, (1, nd)).ravel()
        keys = sorted(self._types)
        stack = np.array([getattr(self._types[k], which) for k in keys])
        data = stack[np.searchsorted(keys, self._etype)].ravel()
        n = self.n_nodes * per_node
        return sp.csc_matrix((data, (rows, cols)), shape=(n, n))

    def node_at(self, x: float, y: float) -> int:
        """Index of the node nearest to (x, y) [m]."""
        i = int(np.argmin(np.abs(self.xg - x)))
        j = int(np.argmin(np.abs(self.yg - y)))
        return j * (self.nx + 1) + i

    def rigid_modes(self) -> Tuple[np.ndarray, np.ndarray]:
        """Rigid-body modes: membrane (2 n, 3) = [x-translation, y-translation, rotation about
        z]; bending (3 n, 3) = [z-translation, rotation about x, rotation about y], about the
        origin (the CG).
        """
        x, y = self.nodes_xy[:, 0], self.nodes_xy[:, 1]
        n = self.n_nodes
        Pm = np.zeros((2 * n, 3))
        Pm[0::2, 0] = 1.0
        Pm[1::2, 1] = 1.0
        Pm[0::2, 2], Pm[1::2, 2] = -y, x
        Pb = np.zeros((3 * n, 3))
        Pb[0::3, 0] = 1.0
        Pb[0::3, 1], Pb[2::3, 1] = y, -1.0          # w = y phi, beta_y = -dw/dy
        Pb[0::3, 2], Pb[1::3, 2] = -x, 1.0          # w = -x psi, beta_x = -dw/dx
        return Pm, Pb

    # ----------------------------------------------------------------- point location
    def _check_on_plate(self, x, y, name='point'):
        tol = 1e-9
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        out = ((x < self.x0 - tol * self.Lx) | (x > self.x0 + self.Lx * (1 + tol))
               | (y < self.y0 - tol * self.Ly) | (y > self.y0 + self.Ly * (1 + tol))
               | ~np.isfinite(x) | ~np.isfinite(y))
        if np.any(out):
            k = int(np.flatnonzero(np.atleast_1d(out))[0])
            raise ParameterError(name, 'a point on the plate '
                                 f'x in [{self.x0:g}, {self.x0 + self.Lx:g}] m, '
                                 f'y in [{self.y0:g}, {self.y0 + self.Ly:g}] m',
                                 (float(np.atleast_1d(x)[k]), float(np.atleast_1d(y)[k])))

    @staticmethod
    def _cells(g, s, n):
        """Cell index and local coordinate in [-1, 1] along one grid axis."""
        i = np.clip(np.searchsorted(g, s, side='right') - 1, 0, n - 1)
        xi = np.clip(2 * (s - g[i]) / (g[i + 1] - g[i]) - 1, -1, 1)
        return i, xi

    def _locate(self, x: float, y: float):
        """Elements whose closure contains (x, y), with local coordinates (an element edge
        or node belongs to every adjacent element).
        """
        self._check_on_plate(x, y)
        out = []
        tol = 1e-9 * max(self.Lx, self.Ly)
        cand_i = {int(self._cells(self.xg, x + d, self.nx)[0]) for d in (-tol, tol)}
        cand_j = {int(self._cells(self.yg, y + d, self.ny)[0]) for d in (-tol, tol)}
        for j in sorted(cand_j):
            for i in sorted(cand_i):
                xi = float(np.clip(2 * (x - self.xg[i]) / (self.xg[i + 1] - self.xg[i]) - 1,
                                   -1, 1))
                eta = float(np.clip(2 * (y - self.yg[j]) / (self.yg[j + 1] - self.yg[j]) - 1,
                                    -1, 1))
                out.append((j * self.nx + i, xi, eta))
        return out

    def interpolation(self, points) -> sp.csr_matrix:
        """Sparse (n_points, n_nodes) bilinear interpolation of nodal values at points [m]."""
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        self._check_on_plate(pts[:, 0], pts[:, 1])
        i, xi = self._cells(self.xg, pts[:, 0], self.nx)
        j, eta = self._cells(self.yg, pts[:, 1], self.ny)
        N = 0.25 * (1 + xi[:, None] * _XI) * (1 + eta[:, None] * _ETA)       # (q, 4)
        cols = self.elements[j * self.nx + i]                                # (q, 4)
        rows = np.repeat(np.arange(len(pts)), 4)
        return sp.csr_matrix((N.ravel(), (rows, cols.ravel())), shape=(len(pts), self.n_nodes))

    # ----------------------------------------------------------------- loads
    def annulus_load(self, center, force, r_inner: float = BOLT_DIAMETER / 2,
                     r_outer: float = BOLT_HEAD_DIAMETER / 2, n_radial: int = 4,
                     n_angular: int = 64) -> Tuple[np.ndarray, np.ndarray]:
        """Consistent nodal loads of a force spread uniformly over an annulus.

        Parameters
        ----------
        center : (float, float)
            Bolt axis position (m).
        force : (fx, fy, fz)
            Total force (N) on the plate, at the mid-plane.
        r_inner, r_outer : float
            Annulus radii (m): bolt and bolt-head radii by default (thesis section 5.3.8).

        Returns
        -------
        f_membrane (2 n,), f_bending (3 n,)
            Resultant and moment about any point equal those of the applied force exactly
            (bilinear shape functions reproduce linear fields).
        """
        cx, cy = float(center[0]), float(center[1])
        fx, fy, fz = (float(v) for v in force)
        if not (0 <= r_inner < r_outer):
            raise ParameterError('annulus radii', '0 <= r_inner < r_outer in m',
                                 (r_inner, r_outer))
        g, gw = np.polynomial.legendre.leggauss(n_radial)
        r = 0.5 * (r_outer + r_inner) + 0.5 * (r_outer - r_inner) * g
        wr = 0.5 * (r_outer - r_inner) * gw * r
        th = 2 * np.pi * (np.arange(n_angular) + 0.5) / n_angular
        area = np.pi * (r_outer ** 2 - r_inner ** 2)
        pts = np.array([(cx + ri * np.cos(a), cy + ri * np.sin(a)) for ri in r for a in th])
        w = np.repeat(wr, n_angular) * (2 * np.pi / n_angular) / area
        Nmat = self.interpolation(pts)                 # (q, n)
        nodal = np.asarray(Nmat.T @ w).ravel()          # sum = 1
        f_m = np.zeros(2 * self.n_nodes)
        f_b = np.zeros(3 * self.n_nodes)
        f_m[0::2], f_m[1::2], f_b[0::3] = fx * nodal, fy * nodal, fz * nodal
        return f_m, f_b

    def pressure_load(self, q: float) -> np.ndarray:
        """Consistent bending load vector (3 n,) of a uniform pressure q [Pa] along +z."""
        f = np.zeros(3 * self.n_nodes)
        # int N_i dA = area / 4 for a bilinear rectangle
        np.add.at(f, self._element_dofs(3)[:, 0::3].ravel(),
                  np.repeat(q * self.element_area / 4.0, 4))
        return f

    # ----------------------------------------------------------------- solves
    @staticmethod
    def _solve_fixed(K, f, fixed) -> np.ndarray:
        n = K.shape[0]
        fixed = np.unique(np.asarray(fixed, dtype=int))
        free = np.setdiff1d(np.arange(n), fixed)
        u = np.zeros_like(f)
        if free.size:
            Kff = K[free][:, free]
            lu = _factor(Kff)
            rhs = np.ascontiguousarray(f[free])
            x = lu.solve(rhs)
            x += lu.solve(np.ascontiguousarray(rhs - Kff @ x))   # one step of refinement
            u[free] = x
        return u

    def solve(self, f_membrane=None, f_bending=None, fixed_membrane=(), fixed_bending=()):
        """Static solve with the listed dofs held at zero (membrane dof 2 k + {0: u, 1: v},
        bending dof 3 k + {0: w, 1: beta_x, 2: beta_y} of node k).
        """
        fm = _as_columns(f_membrane, 2 * self.n_nodes, 'f_membrane')
        fb = _as_columns(f_bending, 3 * self.n_nodes, 'f_bending')
        um = self._solve_fixed(self.K_membrane, fm, fixed_membrane)
        ub = self._solve_fixed(self.K_bending, fb, fixed_bending)
        return StaticSolution(um, ub, fm, fb)

    def default_supports(self) -> Tuple[Tuple[int, ...], Tuple[int, ...]]:
        """Statically determinate reference supports: membrane u, v at corner (x-, y-) and v
        at (x+, y-); bending w at corners (x-, y-), (x+, y-), (x-, y+).
        """
        c00, c10 = self.node_at(self.x0, self.y0), self.node_at(self.x0 + self.Lx, self.y0)
        c01 = self.node_at(self.x0, self.y0 + self.Ly)
        return (2 * c00, 2 * c00 + 1, 2 * c10 + 1), (3 * c00, 3 * c10, 3 * c01)

    def solve_inertia_relief(self, f_membrane=None, f_bending=None, supports_membrane=None,
                             supports_bending=None) -> StaticSolution:
        """Inertia-relief solve of the free plate.

        The rigid-body accelerations ``a = (Phi^T M Phi)^-1 Phi^T f`` make the applied plus
        inertial loads ``f - M Phi a`` self-equilibrated (``Phi^T (f - M Phi a) = 0``); the
        balanced system is solved on the reference supports (three membrane and three
        bending dofs that fix the rigid motion without over-constraining it) and the
        rigid-body part is removed by M-orthogonal projection.

        Parameters
        ----------
        f_membrane, f_bending : ndarray (2 n[, k]), (3 n[, k])
            Applied loads.
        supports_membrane, supports_bending : sequence of 3 int, optional
            Reference-support dofs; default :meth:`default_supports`.
        """
        fm = _as_columns(f_membrane, 2 * self.n_nodes, 'f_membrane')
        fb = _as_columns(f_bending, 3 * self.n_nodes, 'f_bending')
        dm, db = self.default_supports()
        sm = dm if supports_membrane is None else tuple(supports_membrane)
        sb = db if supports_bending is None else tuple(supports_bending)
        Pm, Pb = self.rigid_modes()
        out = []
        for K, M, P, f, s, name in ((self.K_membrane, self.M_membrane, Pm, fm, sm, 'membrane'),
                                    (self.K_bending, self.M_bending, Pb, fb, sb, 'bending')):
            MP = M @ P
            PMP = P.T @ MP
            acc = np.linalg.solve(PMP, P.T @ f)
            fe = f - MP @ acc
            if len(s) != 3 or np.linalg.matrix_rank(P[list(s)]) != 3:
                raise ModelError(f'{name} reference supports {s}: expected 3 dofs that fix '
                                 'the rigid-body motion (rank 3)')
            u = self._solve_fixed(K, fe, s)
            u -= P @ np.linalg.solve(PMP, MP.T @ u)
            out.append((u, fe, acc))
        (um, fme, am), (ub, fbe, ab) = out
        return StaticSolution(um, ub, fme, fbe, am, ab)

    # ----------------------------------------------------------------- results
    def _point_average(self, points, u, per_node, B_of):
        u = _as_columns(u, per_node * self.n_nodes, 'u')
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        out = np.zeros((pts.shape[0], 3, u.shape[1]))
        dofs = self._element_dofs(per_node)
        for p, (x, y) in enumerate(pts):
            hits = self._locate(x, y)
            for e, xi, eta in hits:
                out[p] += B_of(self.element_of(e), xi, eta) @ u[dofs[e]]
            out[p] /= len(hits)
        return out

    def membrane_forces(self, points, u_membrane) -> np.ndarray:
        """Membrane force resultants [Nx, Ny, Nxy] (N/m) at points, (n_points, 3, k); on an
        element edge or node, the average of the adjacent elements.
        """
        return self._point_average(points, u_membrane, 2,
                                   lambda el, xi, eta: el.Dm @ el.membrane_strain_B(xi, eta))

    def moments(self, points, u_bending) -> np.ndarray:
        """Bending moments [Mx, My, Mxy] (N m/m) at points, (n_points, 3, k), with
        ``M = int sigma z dz`` (positive M: tension at the top, z = +t/2).
        """
        return self._point_average(points, u_bending, 3,
                                   lambda el, xi, eta: el.Db @ el.curvature_B(xi, eta))

    def surface_stress(self, points, solution: StaticSolution) -> np.ndarray:
        """Plane stresses [sxx, syy, sxy] (Pa) at the top and bottom surfaces.

        Returns
        -------
        ndarray (n_points, 2, 3, k)
            Axis 1: 0 = top (z = +t/2), 1 = bottom (z = -t/2): ``N/t +- 6 M / t^2``.
        """
        N = self.membrane_forces(points, solution.u_membrane)
        Mb = self.moments(points, solution.u_bending)
        t = self.t
        return np.stack([N / t + 6 * Mb / t ** 2, N / t - 6 * Mb / t ** 2], axis=1)

    def natural_frequencies(self, count: int = 1, include_membrane: bool = True) -> np.ndarray:
        """The lowest ``count`` elastic natural frequencies (Hz) of the free plate
        (rigid-body modes excluded), from ``K phi = omega^2 M phi``.

        The in-plane (membrane) modes of a thin plate lie about L/t times above the bending
        modes; ``include_membrane=False`` skips them (what :func:`plate_stress_model` does).
        """
        freqs = []
        problems = [(self.K_bending, self.M_bending)]
        if include_membrane:
            problems.append((self.K_membrane, self.M_membrane))
        for K, M in problems:
            k = min(count + 6, K.shape[0] - 2)
            # shift-invert about a small negative shift: K - sigma M is positive definite
            scale = abs(K.diagonal()).max() / abs(M.diagonal()).max()
            sigma = -1e-6 * scale
            lu = _factor(K - sigma * M)
            op = spla.LinearOperator(K.shape, matvec=lu.solve, dtype=float)
            # a fixed start vector: ARPACK's default is random, so the last digits of the
            # frequencies (and every summary quoting them) would differ from run to run
            v0 = np.random.default_rng(0).standard_normal(K.shape[0])
            vals = spla.eigsh(K, k=k, M=M, sigma=sigma, which='LM', OPinv=op, v0=v0,
                              ncv=min(K.shape[0] - 1, max(2 * k + 1, 20)), tol=1e-10,
                              return_eigenvectors=False)
            vals = np.sort(vals)
            # drop the 3 rigid-body modes (omega^2 ~ round-off, many decades below the rest)
            vals = vals[vals > 1e-8 * vals[-1]]
            freqs.extend(np.sqrt(np.maximum(vals, 0.0)) / (2 * np.pi))
        return np.sort(np.array(freqs))[:count]

    def _eig_lowest(self, K, M, k: int):
        """The ``k`` lowest eigenpairs of ``K phi = omega^2 M phi`` (shift-invert about a small
        negative shift, fixed start vector), ascending: (omega^2 (k,), phi (n, k)).
        """
        k = min(k, K.shape[0] - 2)
        scale = abs(K.diagonal()).max() / abs(M.diagonal()).max()
        sigma = -1e-6 * scale
        lu = _factor(K - sigma * M)
        op = spla.LinearOperator(K.shape, matvec=lu.solve, dtype=float)
        v0 = np.random.default_rng(0).standard_normal(K.shape[0])
        vals, vecs = spla.eigsh(K, k=k, M=M, sigma=sigma, which='LM', OPinv=op, v0=v0,
                                ncv=min(K.shape[0] - 1, max(2 * k + 1, 20)), tol=1e-10)
        order = np.argsort(vals)
        return vals[order], vecs[:, order]

    def elastic_modes(self, max_count: int, max_frequency_hz: float,
                      include_membrane: bool = True):
        """Elastic modes of the free plate up to ``max_frequency_hz``, at most ``max_count``.

        Each mode is mass-normalised (``phi^T M phi = 1``, kg m^2 units folded into phi) and
        made exactly M-orthogonal to the rigid-body modes of :meth:`rigid_modes` (a projection
        that only removes round-off: eigenvectors of distinct eigenvalues are M-orthogonal).

        Returns
        -------
        frequencies_hz : ndarray (K,)
            Ascending.
        phi_membrane : ndarray (2 n, K)
            ``u, v`` per node (zero for bending modes; membrane and bending are uncoupled).
        phi_bending : ndarray (3 n, K)
            ``w, beta_x, beta_y`` per node (zero for membrane modes).
        """
        Pm, Pb = self.rigid_modes()
        found = []     # (omega^2, which, phi)
        problems = [('bending', self.K_bending, self.M_bending, Pb)]
        if include_membrane:
            problems.append(('membrane', self.K_membrane, self.M_membrane, Pm))
        w2_max = (2 * np.pi * max_frequency_hz) ** 2
        for which, K, M, P in problems:
            # a few modes first (membrane modes of a thin plate lie ~L/t above the bending
            # ones: one), all max_count only while every mode found is below the cut-off
            first = 1 if which == 'membrane' else min(max_count, 12)
            for k in sorted({first + 3, max_count + 3}):
                vals, vecs = self._eig_lowest(K, M, k)
                elastic = vals > 1e-8 * vals[-1]
                vals, vecs = vals[elastic], vecs[:, elastic]
                if not len(vals) or vals[-1] > w2_max or len(vals) >= max_count:
                    break
            MP = M @ P
            PMP = P.T @ MP
            for w2, phi in zip(vals, vecs.T):
                if w2 > w2_max:
                    break
                phi = phi - P @ np.linalg.solve(PMP, MP.T @ phi)
                phi = phi / math.sqrt(float(phi @ (M @ phi)))
                phi = phi * (1.0 if phi[np.argmax(np.abs(phi))] > 0 else -1.0)   # sign rule
                found.append((float(w2), which, phi))
        found.sort(key=lambda e: e[0])
        found = found[:max_count]
        n = self.n_nodes
        fm = np.zeros((2 * n, len(found)))
        fb = np.zeros((3 * n, len(found)))
        for i, (_, which, phi) in enumerate(found):
            (fm if which == 'membrane' else fb)[:, i] = phi
        freqs = np.sqrt(np.array([e[0] for e in found])) / (2 * np.pi)
        return freqs, fm, fb


# --------------------------------------------------------------------------- component model
def _mount_positions(footprint, thickness, positions, mount_names, inset) -> np.ndarray:
    n = len(mount_names)
    if len(positions):
        if len(positions) != 3 * n:
            raise ParameterError('mount_force.mount_positions',
                                 f'{3 * n} numbers (x, y, z per mount) in m', list(positions))
        return np.asarray(positions, dtype=float).reshape(n, 3)
    pos = default_mount_positions(tuple(footprint), thickness, inset)
    if pos.shape[0] != n:
        raise ParameterError('mount_force.mount_names',
                             f'{pos.shape[0]} names for the default mount layout (or give '
                             'mount_positions)', list(mount_names))
    return pos


def probe_points(mount_xy, radius: float = PROBE_RADIUS) -> np.ndarray:
    """The four probes (4, 2) [m] around a mount at ``mount_xy``: at ``radius`` from the bolt
    axis in the +x, +y, -x, -y directions (p0 .. p3).
    """
    cx, cy = mount_xy
    return np.array([[cx + radius, cy], [cx, cy + radius], [cx - radius, cy],
                     [cx, cy - radius]])


#: Element size near a mount = mesh size / MOUNT_REFINEMENT, within MOUNT_ZONE of the bolt axis.
MOUNT_REFINEMENT = 4
#: Half-width (m) of the refined band around each mount's x and y coordinate.
MOUNT_ZONE = 2 * PROBE_RADIUS


def graded_grid(lo: float, hi: float, mesh_size: float, centers=(),
                refinement: int = MOUNT_REFINEMENT, zone: float = MOUNT_ZONE) -> np.ndarray:
    """Node coordinates (m) along one axis of the plate, graded around the mount lines.

    Breakpoints at the ends, at each centre c and at c +- PROBE_RADIUS (so the probes lie
    on grid lines) and c +- zone; segments within ``zone`` of a centre get elements of
    ``mesh_size / refinement``, the others of ``mesh_size`` (equal elements per segment).
    """
    breaks = [lo, hi]
    for c in centers:
        breaks += [c, c - PROBE_RADIUS, c + PROBE_RADIUS, c - zone, c + zone]
    span = hi - lo
    b = np.unique(np.clip(np.asarray(breaks, dtype=float), lo, hi))
    b = b[np.concatenate([[True], np.diff(b) > 1e-9 * span])]
    b[-1] = hi
    centers = np.asarray(centers, dtype=float)
    nodes = [np.array([lo])]
    for s0, s1 in zip(b[:-1], b[1:]):
        mid = 0.5 * (s0 + s1)
        near = centers.size and np.min(np.abs(centers - mid)) < zone
        size = mesh_size / refinement if near else mesh_size
        n = max(1, int(math.ceil((s1 - s0) / size - 1e-9)))
        nodes.append(s0 + (s1 - s0) * np.arange(1, n + 1) / n)
    return np.concatenate(nodes)


@functools.lru_cache(maxsize=8)
def _plate_and_loads(footprint, thickness, mounts, E, nu, rho, mesh_size, bolt_d, head_d):
    """The plate FE on its graded mesh and the unit-load columns of the force channels
    (membrane (2 n, F), bending (3 n, F)): shared by the influence matrix and the modes.
    """
    Lx, Ly = footprint
    mounts = np.asarray(mounts).reshape(-1, 3)
    plate = PlateModel(Lx, Ly, thickness, E, nu, rho, origin=(-Lx / 2, -Ly / 2),
                       x_nodes=graded_grid(-Lx / 2, Lx / 2, mesh_size, mounts[:, 0]),
                       y_nodes=graded_grid(-Ly / 2, Ly / 2, mesh_size, mounts[:, 1]))
    n = plate.n_nodes
    fm_cols = np.zeros((2 * n, 3 * len(mounts)))
    fb_cols = np.zeros((3 * n, 3 * len(mounts)))
    for k, m in enumerate(mounts):
        fm, fb = plate.annulus_load(m[:2], (1.0, 1.0, 1.0), bolt_d / 2, head_d / 2)
        fm_cols[0::2, 3 * k], fm_cols[1::2, 3 * k + 1] = fm[0::2], fm[1::2]
        fb_cols[0::3, 3 * k + 2] = fb[0::3]
    return plate, fm_cols, fb_cols


def _probe_layout(mount_names, mounts, extra, kt):
    """Probe names, points (P, 2) m and Kt per probe: 4 per mount x top/bot, then the user's."""
    mounts = np.asarray(mounts).reshape(-1, 3)
    names, pts, kts = [], [], []
    for name, m in zip(mount_names, mounts):
        for k, p in enumerate(probe_points(m[:2])):
            for surf in ('top', 'bot'):
                names.append(f'{name}_p{k}_{surf}')
                pts.append(p)
                kts.append(kt)
    extra = np.asarray(extra, dtype=float).reshape(-1, 2)
    for k, p in enumerate(extra):
        for surf in ('top', 'bot'):
            names.append(f'u{k}_{surf}')
            pts.append(p)
            kts.append(1.0)
    return names, np.array(pts), np.array(kts)


@functools.lru_cache(maxsize=8)
def _plate_stress_model_cached(footprint, thickness, mounts, mount_names, E, nu, rho,
                               mesh_size, extra, kt, bolt_d, head_d) -> StressModel:
    plate, fm_cols, fb_cols = _plate_and_loads(footprint, thickness, mounts, E, nu, rho,
                                               mesh_size, bolt_d, head_d)
    sol = plate.solve_inertia_relief(fm_cols, fb_cols)
    names, pts, kts = _probe_layout(mount_names, mounts, extra, kt)
    # stresses at each distinct point once (top & bottom share it)
    uniq = pts[0::2]
    S = plate.surface_stress(uniq, sol)                 # (P/2, 2, 3, F)
    H = S.reshape(-1, 3, S.shape[-1])                   # top, bot interleaved
    f1 = float(plate.natural_frequencies(1, include_membrane=False)[0])
    return StressModel(H, names, force_channel_names(mount_names), kt=np.array(kts),
                       probe_xy=pts, natural_frequency_hz=f1, source='plate_fe')


@functools.lru_cache(maxsize=8)
def _plate_modal_basis_cached(footprint, thickness, mounts, mount_names, E, nu, rho,
                              mesh_size, extra, bolt_d, head_d, max_modes, cutoff_hz):
    from .modal_stress import ModalBasis
    plate, fm_cols, fb_cols = _plate_and_loads(footprint, thickness, mounts, E, nu, rho,
                                               mesh_size, bolt_d, head_d)
    freqs, phi_m, phi_b = plate.elastic_modes(max_modes, cutoff_hz)
    names, pts, _ = _probe_layout(mount_names, mounts, extra, 1.0)
    K = len(freqs)
    zeros_m, zeros_b = np.zeros_like(fm_cols[:, :0]), np.zeros_like(fb_cols[:, :0])
    if K:
        modal = StaticSolution(phi_m, phi_b, zeros_m, zeros_b)
        S = plate.surface_stress(pts[0::2], modal).reshape(-1, 3, K)   # Pa per unit coord.
    else:
        S = np.zeros((len(names), 3, 0))
    gamma = fm_cols.T @ phi_m + fb_cols.T @ phi_b                      # (F, K)
    return ModalBasis(frequencies_hz=freqs, mount_shapes=gamma, stress_shapes=S,
                      probe_names=tuple(names), force_channels=force_channel_names(mount_names),
                      source='plate_fe')


def _checked_args(footprint, thickness, mount_positions, mount_names, youngs_modulus,
                  poisson, density, mesh_size, extra_probes, kt, mount_inset, bolt_diameter,
                  bolt_head_diameter) -> tuple:
    """The validated, hashable arguments of :func:`_plate_stress_model_cached`."""
    footprint = tuple(float(v) for v in footprint)
    if len(footprint) != 2 or not all(np.isfinite(v) and v > 0 for v in footprint):
        raise ParameterError('mount_force.component_footprint',
                             '[length_x, width_y] positive in m', footprint)
    if not (np.isfinite(thickness) and 0 < thickness < 0.1 * min(footprint)):
        raise ParameterError('mount_force.component_thickness',
                             'a positive thickness in m, thin (< 0.1 x the footprint)',
                             thickness)
    if not (np.isfinite(mesh_size) and 0 < mesh_size <= min(footprint) / 2):
        raise ParameterError('fatigue.plate_mesh_size',
                             f'a size in m in (0, {min(footprint) / 2:g}]', mesh_size)
    if mesh_size < min(footprint) / 200:
        raise ParameterError('fatigue.plate_mesh_size',
                             f'>= {min(footprint) / 200:g} m (at most 200 coarse elements a side)',
                             mesh_size)
    mount_names = tuple(str(m) for m in mount_names)
    if not (0 < bolt_diameter < bolt_head_diameter <= 2 * PROBE_RADIUS):
        raise ParameterError('mount_force.bolt_head_diameter',
                             f'larger than bolt_diameter ({bolt_diameter:g} m) and at most '
                             f'{2 * PROBE_RADIUS:g} m (the probe circle)', bolt_head_diameter)
    mounts = _mount_positions(footprint, thickness, tuple(mount_positions), mount_names,
                              float(mount_inset))
    hx, hy = footprint[0] / 2, footprint[1] / 2
    margin = bolt_head_diameter / 2
    for name, (x, y, _z) in zip(mount_names, mounts):
        if abs(x) > hx - margin or abs(y) > hy - margin:
            raise ParameterError('mount_force.mount_positions',
                                 f'mount {name} with its bolt head (radius {margin:g} m) '
                                 f'inside the footprint |x| <= {hx:g}, |y| <= {hy:g} m',
                                 (float(x), float(y)))
    extra = tuple(float(v) for v in extra_probes)
    if len(extra) % 2:
        raise ParameterError('fatigue.extra_probes', 'an even count (x, y pairs) in m',
                             list(extra))
    for x, y in np.reshape(extra, (-1, 2)):
        if abs(x) > hx or abs(y) > hy:
            raise ParameterError('fatigue.extra_probes',
                                 f'points on the plate |x| <= {hx:g}, |y| <= {hy:g} m',
                                 (float(x), float(y)))
    # probes of each mount must lie on the plate too
    for name, (x, y, _z) in zip(mount_names, mounts):
        for px, py in probe_points((x, y)):
            if abs(px) > hx or abs(py) > hy:
                raise ParameterError('mount_force.mount_positions',
                                     f'mount {name} at least {PROBE_RADIUS:g} m (probe radius) '
                                     'from the footprint edges', (float(x), float(y)))
    for name, v, lo, hi in (('fatigue.plate_youngs_modulus', youngs_modulus, 0, np.inf),
                            ('mount_force.component_density', density, 0, np.inf)):
        if not (np.isfinite(v) and lo < v < hi):
            raise ParameterError(name, 'a positive number', v)
    if not (0 <= poisson < 0.5):
        raise ParameterError('fatigue.plate_poisson', 'a number in [0, 0.5)', poisson)
    if not (np.isfinite(kt) and kt >= 1):
        raise ParameterError('fatigue.stress_concentration', 'a factor >= 1', kt)
    return (footprint, float(thickness), tuple(map(float, mounts.ravel())), mount_names,
            float(youngs_modulus), float(poisson), float(density), float(mesh_size), extra,
            float(kt), float(bolt_diameter), float(bolt_head_diameter))


def plate_stress_model(footprint=(0.4, 0.3), thickness: float = 0.003, mount_positions=(),
                       mount_names: Sequence[str] = ('fl', 'fr', 'rl', 'rr'),
                       youngs_modulus: float = 200e9, poisson: float = 0.3,
                       density: float = 7850.0, mesh_size: float = 0.01,
                       extra_probes=(), kt: float = 1.0, mount_inset: float = MOUNT_INSET,
                       bolt_diameter: float = BOLT_DIAMETER,
                       bolt_head_diameter: float = BOLT_HEAD_DIAMETER) -> StressModel:
    """Unit-load influence matrix of the free plate by the flat-shell FE with inertia relief.

    Parameters
    ----------
    footprint : (length_x, width_y)
        Plate size in m; the plate is centred on the CG, mid-plane at the CG.
    thickness : float
        m.
    mount_positions : flattened (x, y, z) per mount, m
        Relative to the CG; empty = :func:`default_mount_positions`. z is ignored (forces act
        at the mid-plane).
    mount_names : sequence of str
    youngs_modulus, poisson, density : float
        Pa, -, kg/m^3.
    mesh_size : float
        Element size in m away from the mounts; within MOUNT_ZONE (30 mm) of a
        mount line the elements are MOUNT_REFINEMENT (4) times smaller. Default 10 mm:
        probe stresses within 0.8 % of a 5 mm mesh.
    extra_probes : flattened (x, y) per point, m
        User probes (named ``u<k>_top``, ``u<k>_bot``); no stress concentration applied.
    kt : float
        Stress-concentration factor >= 1 for the 16 bolt-hole probes.
    mount_inset : float
        m, for the default mount layout.
    bolt_diameter, bolt_head_diameter : float
        m: the mount force is spread uniformly over this annulus (thesis section 5.3.8).

    Returns
    -------
    StressModel
        Probes ``<mount>_p<k>_<top|bot>`` (k = 0..3 at +x, +y, -x, -y of the bolt, radius
        :data:`PROBE_RADIUS`) then the user probes; columns ``fx_<m>, fy_<m>, fz_<m>``;
        ``natural_frequency_hz`` = first elastic mode of the free plate. Cached per
        parameter set (the model is immutable).
    """
    args = _checked_args(footprint, thickness, mount_positions, mount_names, youngs_modulus,
                         poisson, density, mesh_size, extra_probes, kt, mount_inset,
                         bolt_diameter, bolt_head_diameter)
    return _plate_stress_model_cached(*args)


def plate_modal_basis(footprint=(0.4, 0.3), thickness: float = 0.003, mount_positions=(),
                      mount_names: Sequence[str] = ('fl', 'fr', 'rl', 'rr'),
                      youngs_modulus: float = 200e9, poisson: float = 0.3,
                      density: float = 7850.0, mesh_size: float = 0.01, extra_probes=(),
                      mount_inset: float = MOUNT_INSET, bolt_diameter: float = BOLT_DIAMETER,
                      bolt_head_diameter: float = BOLT_HEAD_DIAMETER, *, max_modes: int,
                      cutoff_hz: float):
    """The free plate's elastic modes for the modal stress model (same FE, mesh and probes as
    :func:`plate_stress_model`, same arguments apart from ``kt``).

    Parameters
    ----------
    max_modes : int
        At most this many modes (the lowest; ``fatigue.modal_max_modes``).
    cutoff_hz : float
        Only modes at or below this frequency (Hz; ``fatigue.modal_cutoff_hz``).

    Returns
    -------
    fatigue_node.modal_stress.ModalBasis
        Mass-normalised modes: frequencies (Hz), mount shapes (F, K) = the unit-load vectors
        of the force channels times the mode (m per unit modal coordinate, annulus-averaged),
        stress shapes (P, 3, K) Pa per unit modal coordinate, without stress concentration.
        Cached per parameter set.
    """
    if int(max_modes) != max_modes or max_modes < 1:
        raise ParameterError('fatigue.modal_max_modes', 'a positive integer', max_modes)
    if not (np.isfinite(cutoff_hz) and cutoff_hz > 0):
        raise ParameterError('fatigue.modal_cutoff_hz', 'a positive frequency in Hz', cutoff_hz)
    args = _checked_args(footprint, thickness, mount_positions, mount_names, youngs_modulus,
                         poisson, density, mesh_size, extra_probes, 1.0, mount_inset,
                         bolt_diameter, bolt_head_diameter)
    geometry = args[:9] + args[10:]           # without kt
    return _plate_modal_basis_cached(*geometry, int(max_modes), float(cutoff_hz))


def natural_frequency_warning(natural_frequency_hz: Optional[float], road_band_upper_hz: float,
                              factor: float = 3.0) -> Optional[str]:
    """A warning when the quasi-static assumption is doubtful, else None.

    Quasi-static superposition ``sigma = H F`` ignores the component's own dynamics; it is
    accurate when the first natural frequency is well above the excitation band (a factor of
    3 keeps the dynamic amplification of a lightly damped mode below 1 / (1 - 1/9) = 1.125).

    Parameters
    ----------
    natural_frequency_hz : float or None
        First elastic natural frequency (Hz); None (unknown, e.g. imported matrix) -> a note.
    road_band_upper_hz : float
        Upper frequency of the excitation band (Hz).
    factor : float
        Required margin (default 3).
    """
    if natural_frequency_hz is None:
        return ('first natural frequency of the component unknown (imported influence matrix): '
                'the quasi-static stress assumption is not checked')
    if natural_frequency_hz < factor * road_band_upper_hz:
        return (f'first natural frequency {natural_frequency_hz:.1f} Hz of the component is '
                f'below {factor:g} x the upper frequency {road_band_upper_hz:.1f} Hz of the '
                'loading band: quasi-static stresses may underestimate the dynamic response '
                '(docs/stress.md)')
    return None


def bolt_hole_kt(hole_diameter: float, width: float) -> float:
    """Stress-concentration factor of a central circular hole in a finite-width strip under
    tension, referred to the gross section (Heywood's formula; Pilkey & Pilkey, *Peterson's
    Stress Concentration Factors*, 3rd ed., 2008, chart 4.1):

    ``Kt_net = 2 + (1 - d/W)^3``, ``Kt_gross = Kt_net / (1 - d/W)``.

    Parameters
    ----------
    hole_diameter : float
        d in m.
    width : float
        W in m (the ligament width carrying the load around the hole), d < W.
    """
    if not (0 < hole_diameter < width):
        raise ParameterError('hole_diameter', f'0 < d < W = {width:g} m', hole_diameter)
    r = hole_diameter / width
    return (2.0 + (1.0 - r) ** 3) / (1.0 - r)
