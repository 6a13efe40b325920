"""Nonlinear bond-graph elements and the nonlinear state equations ``x' = f(x, u)``.

Elements (data, like the linear ones; the linear generator
:func:`~suspension_sim.bondgraph.equations.state_space` sees each as its linear limit):

* :class:`MTF` -- modulated transformer, ``f1 = m(x) f0``, ``e0 = m(x) e1``; its modulus law
  (:class:`BodyFrameModulus`: the vertical velocity of a body point per body-frame angular
  velocity, ``(r x g_b(theta, phi))_a``) has a small-angle value ``value0`` that the linear
  generator uses.
* :class:`MGY` -- modulated gyrator (``e0 = r(x) f1``, ``e1 = r(x) f0``); with
  :class:`StateModulus` (``r = h_a``, an angular momentum) three of them form the Euler
  junction structure ``-omega x h`` of a rigid body in its own frame; ``value0 = 0``.
* Laws of one-ports: :class:`OneSidedLaw` (point-contact tyre, ``e = max(0, F0 + k q + c f)``),
  :class:`SpringLaw` (preload, linear or tabulated spring, bump and rebound stops with
  their gaps), :class:`DamperLaw` (separate bump and rebound force-velocity tables, each
  side a regime switched at zero velocity).
* Integrated states: :meth:`NonlinearModel` takes ``integrals`` ``(state, unit, terms)``
  with ``q' = sum c_j(x) f_j`` (Euler-angle rates from the body angular velocities).

Method (:func:`nonlinear_model`). SCAP (:mod:`.causality`) assigns causality on the graph; the
bond relations are the linear ones at the linearisation point (moduli ``value0``; nonlinear
one-port efforts as unknown *pseudo-inputs* ``n``), ``M w = N_x x + N_u u + N_n n``, solved
once: ``w = W_x x + W_u u + W_n n``. Each pseudo-input is a law evaluated on the bond
variable it reads (``n = (m(x) - m0) e1`` at an MTF, ``n = law(q, f)`` at a one-port); their
dependencies (``W_n``) are ordered once (a cycle is an algebraic loop through nonlinear
elements: :class:`~msg_tools.errors.ModelError`), so ``f`` is evaluated exactly, level by
level, for many samples at once. Piecewise-linear laws define *regimes* (contact or not,
stop engaged or not, a tabled damper's bump or rebound side); :meth:`NonlinearModel.affine`
gives each regime's exact affine model ``x' = A x + B u + c`` (the small-angle, in-regime
linearisation; a table enters with its regime's line: a damper side's :func:`table_slope`,
a spring's slope at 0).
"""
from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from msg_tools.errors import ModelError

from .elements import GY, TF
from .equations import effort_index, flow_index, junction_rows

__all__ = ['MTF', 'MGY', 'BodyFrameModulus', 'StateModulus', 'EulerRateLaw', 'OneSidedLaw',
           'SpringLaw', 'DamperLaw', 'NonlinearModel', 'nonlinear_model', 'body_vertical',
           'switch_affine', 'table_slope']


# -- modulus laws --------------------------------------------------------------------------
def body_vertical(theta, phi):
    """The world vertical in the body frame, ``g_b = R^T e_z``, for ``R = Ry(theta) Rx(phi)``.

    ISO 8855 angles (pitch ``theta`` nose-down positive, roll ``phi`` left-up positive, yaw
    does not enter): ``g_b = (-sin theta, cos theta sin phi, cos theta cos phi)``; arrays.
    """
    ct = np.cos(theta)
    return -np.sin(theta), ct * np.sin(phi), ct * np.cos(phi)


class _Ctx:
    """Columns of a state array ``X`` (k, n) by name, with cached trigonometry."""

    def __init__(self, X, index):
        self.X, self.index, self._memo = X, index, {}

    def col(self, name):
        i = self.index.get(name)
        return 0.0 if i is None else self.X[:, i]

    def trig(self, name):
        hit = self._memo.get(name)
        if hit is None:
            a = self.col(name)
            hit = self._memo[name] = (np.cos(a), np.sin(a))
        return hit

    def vertical(self, theta, phi):
        key = ('g', theta, phi)
        hit = self._memo.get(key)
        if hit is None:
            ct, st = self.trig(theta) if theta else (1.0, 0.0)
            cp, sp = self.trig(phi) if phi else (1.0, 0.0)
            hit = self._memo[key] = (-st, ct * sp, ct * cp)
        return hit

    def vertical_matrix(self, theta, phi):
        """:meth:`vertical` as one array (k, 3), made once."""
        key = ('G', theta, phi)
        hit = self._memo.get(key)
        if hit is None:
            hit = np.empty((self.X.shape[0], 3))
            hit[:, 0], hit[:, 1], hit[:, 2] = self.vertical(theta, phi)
            self._memo[key] = hit
        return hit


@dataclass(frozen=True)
class BodyFrameModulus:
    """Modulus ``(r x g_b)_axis`` of a body point ``r`` (body frame, m) for body-frame angular
    velocity component ``axis`` (0, 1, 2 = x, y, z) to the point's vertical velocity (m/s per
    rad/s). Small-angle value ``value0 = (r x e_z)_axis`` = ``(y, -x, 0)``. ``theta``/``phi``:
    the names of the pitch and roll states ('' when the model lacks the DOF).
    """

    r: Tuple[float, float, float]
    axis: int
    theta: str = 'theta'
    phi: str = 'phi'

    @property
    def value0(self) -> float:
        x, y, _ = self.r
        return (y, -x, 0.0)[self.axis]

    def value(self, ctx):
        gx, gy, gz = ctx.vertical(self.theta, self.phi)
        x, y, h = self.r
        return ((y * gz - h * gy), (h * gx - x * gz), (x * gy - y * gx))[self.axis]

    @staticmethod
    def batch_matrix(laws):
        """``Mg`` (3, S) with ``value = g_b @ Mg`` for laws sharing the angle states:
        ``Mg[c, s] = eps_{a_s b c} r_{s, b}`` (the cross product is linear in ``g_b``).
        """
        Mg = np.zeros((3, len(laws)))
        for s, law in enumerate(laws):
            a = law.axis
            b, c = (a + 1) % 3, (a + 2) % 3
            Mg[c, s] += law.r[b]
            Mg[b, s] -= law.r[c]
        return Mg

    @staticmethod
    def batch(laws, ctx, Mg):
        """``value`` of many laws sharing the angle states, (k, len(laws))."""
        return ctx.vertical_matrix(laws[0].theta, laws[0].phi) @ Mg


@dataclass(frozen=True)
class StateModulus:
    """Modulus ``coef * x[state]`` (a gyrator of the Euler junction structure: ``r = h_a``)."""

    state: str
    coef: float = 1.0
    value0: float = 0.0

    def value(self, ctx):
        return self.coef * ctx.col(self.state)

    @staticmethod
    def batch_matrix(laws):
        """``(state names, coefficients)`` of many laws, for :meth:`batch`."""
        return tuple(law.state for law in laws), np.array([law.coef for law in laws])

    @staticmethod
    def batch(laws, ctx, Mg):
        """``value`` of many laws at once, (k, len(laws)) (every state in the model)."""
        names, coef = Mg
        return ctx.X[:, [ctx.index[n] for n in names]] * coef


@dataclass(frozen=True)
class EulerRateLaw:
    """Coefficient of a body-frame rate ``omega_axis`` in the rate of Euler angle ``angle``
    (``'theta'``: ``theta' = w_y cos phi - w_z sin phi``; ``'phi'``:
    ``phi' = w_x + (w_y sin phi + w_z cos phi) tan theta``).
    """

    angle: str
    axis: int
    theta: str = 'theta'
    phi: str = 'phi'

    @property
    def value0(self) -> float:
        return 1.0 if (self.angle, self.axis) in (('theta', 1), ('phi', 0)) else 0.0

    @staticmethod
    def batch_rates(ctx, theta, phi, w, rates, D):
        """The Euler angle rates ``D[:, i]`` of ``rates`` ``(i, angle, (cx, cy, cz))`` (the
        columns of ``w_x, w_y, w_z`` in ``w``), sharing ``theta``/``phi``: the same operations
        as summing :meth:`value` times the rates (the zero terms dropped).
        """
        cp, sp = ctx.trig(phi) if phi else (1.0, 0.0)
        tt = None
        for i, angle, (cx, cy, cz) in rates:
            if angle == 'theta':
                D[:, i] = cp * w[:, cy] - sp * w[:, cz]
                continue
            if tt is None:
                ct, st = ctx.trig(theta) if theta else (1.0, 0.0)
                tt = st / ct
            D[:, i] = w[:, cx] + (sp * tt) * w[:, cy] + (cp * tt) * w[:, cz]

    def value(self, ctx):
        cp, sp = ctx.trig(self.phi) if self.phi else (1.0, 0.0)
        if self.angle == 'theta':
            return (0.0 * cp, cp, -sp)[self.axis]
        ct, st = ctx.trig(self.theta) if self.theta else (1.0, 0.0)
        tt = st / ct
        return (1.0 + 0.0 * tt, sp * tt, cp * tt)[self.axis]


class MTF(TF):
    """Modulated transformer: ``f1 = m(x) f0``, ``e0 = m(x) e1`` (``law.value``); the linear
    generator uses ``m = law.value0`` (its small-angle limit).
    """

    def __init__(self, name: str, law, **kw):
        super().__init__(name, float(law.value0), **kw)
        self.mlaw = law


class MGY(GY):
    """Modulated gyrator: ``e0 = r(x) f1``, ``e1 = r(x) f0``; linear limit ``r = law.value0``."""

    def __init__(self, name: str, law, **kw):
        super().__init__(name, float(law.value0), **kw)
        self.mlaw = law


# -- one-port laws -------------------------------------------------------------------------
@functools.lru_cache(maxsize=256)
def _law_arrays(laws, fields):
    """Parameters ``fields`` of the (frozen, hashable) ``laws`` as arrays, made once per set
    (``table_q``: whether the law has a table).
    """
    out = []
    for f in fields:
        if f == 'table_q':
            out.append(np.array([law.table_q is not None for law in laws]))
        else:
            out.append(np.array([float(getattr(law, f)) for law in laws]))
    return tuple(out)


def _table(x, y, what):
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if x.ndim != 1 or x.shape != y.shape or x.size < 2 or not np.all(np.diff(x) > 0) \
            or not (np.isfinite(x).all() and np.isfinite(y).all()):
        raise ModelError(f'{what}: a table of >= 2 points with strictly increasing abscissae '
                         f'and finite values expected')
    return x, y


#: Extension of a table past each end, in table spans (:func:`_extended`).
_FAR = 1e3


def _extended(x, y):
    """The table with one more point past each end on its end slope, ``_FAR`` spans out, so
    that one ``np.interp`` call is :func:`_interp` (the same line to rounding; beyond those
    points, a thousand table spans out, it would be constant).
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    far = _FAR * (x[-1] - x[0])
    lo = y[0] - far * (y[1] - y[0]) / (x[1] - x[0])
    hi = y[-1] + far * (y[-1] - y[-2]) / (x[-1] - x[-2])
    return (np.concatenate([[x[0] - far], x, [x[-1] + far]]),
            np.concatenate([[lo], y, [hi]]))


def _interp(v, x, y):
    """Piecewise-linear ``y(v)`` through the table, extrapolated with the end slopes."""
    out = np.interp(v, x, y)
    lo, hi = v < x[0], v > x[-1]
    if np.any(lo):
        out = np.where(lo, y[0] + (v - x[0]) * (y[1] - y[0]) / (x[1] - x[0]), out)
    if np.any(hi):
        out = np.where(hi, y[-1] + (v - x[-1]) * (y[-1] - y[-2]) / (x[-1] - x[-2]), out)
    return out


@dataclass(frozen=True)
class OneSidedLaw:
    """Point contact that transmits no tension: ``e = max(0, F0 + k q + c f)`` (N) for the
    compression ``q`` (m, from the static state) and its rate ``f`` (m/s). Regimes: 1 in
    contact, 0 off. ``gain`` (``k``) is the linear generator's coefficient.
    """

    stiffness: float
    damping: float = 0.0
    preload: float = 0.0
    switching = True

    @property
    def reads_flow(self) -> bool:
        return self.damping != 0.0

    @property
    def gain(self) -> float:
        return self.stiffness

    def unclipped(self, q, f):
        e = self.preload + self.stiffness * q
        return e if f is None or self.damping == 0.0 else e + self.damping * f

    def effort(self, q, f):
        return np.maximum(self.unclipped(q, f), 0.0)

    @staticmethod
    def batch_arrays(laws):
        """The parameters :meth:`batch_effort` reads, as arrays (made once per set)."""
        return _law_arrays(tuple(laws), ('preload', 'stiffness', 'damping'))

    @staticmethod
    def batch_effort(laws, Q, F, arrays=None):
        """``effort`` of many contacts at once: ``Q``, ``F`` (k, S) (``F`` None: no damping);
        ``arrays``: :meth:`batch_arrays` of ``laws`` (made here when None).
        """
        if arrays is None:
            arrays = OneSidedLaw.batch_arrays(laws)
        preload, stiffness, damping = arrays
        e = preload + Q * stiffness
        if F is not None:
            e += F * damping
        return np.maximum(e, 0.0, out=e)

    def regime(self, q, f):
        return (self.unclipped(q, f) > 0.0).astype(np.int8)

    def switch(self, q, f, regime):
        """Switching function (sign change = regime change) of the current regime."""
        return self.unclipped(q, f)

    def affine(self, regime):
        """``(dq, df, e0)``: ``e = dq q + df f + e0`` in ``regime`` (the exact law there)."""
        if regime:
            return self.stiffness, self.damping, self.preload
        return 0.0, 0.0, 0.0


@dataclass(frozen=True)
class SpringLaw:
    """Suspension spring (tension positive, ``q`` extension from the static state, m):
    ``e = -F0 + s(q) + stops`` with ``s = k q`` or a table ``table_q`` (m) -> ``table_e`` (N,
    through 0 at 0; extrapolated with the end slopes), a bump stop engaging at ``q <
    -bump_gap`` and a rebound stop at ``q > rebound_gap`` (stiffness ``stop_stiffness``
    N/m each). Regimes: 0 free, 1 bump stop, 2 rebound stop; the table is a smooth
    remainder, not a regime: the regimes' affine models use the table's slope at 0
    (:attr:`regime_stiffness`), so the remainder is only its departure from that line.
    """

    stiffness: float
    preload: float = 0.0
    table_q: Optional[Tuple[float, ...]] = None
    table_e: Optional[Tuple[float, ...]] = None
    bump_gap: float = np.inf
    rebound_gap: float = np.inf
    stop_stiffness: float = 0.0
    reads_flow = False

    def __post_init__(self):
        if (self.table_q is None) != (self.table_e is None):
            raise ModelError('SpringLaw: give both table_q and table_e or neither')
        if self.table_q is not None:
            _table(self.table_q, self.table_e, 'SpringLaw table')

    @property
    def switching(self) -> bool:
        return self.stop_stiffness > 0 and (np.isfinite(self.bump_gap)
                                            or np.isfinite(self.rebound_gap))

    @property
    def gain(self) -> float:
        return self.stiffness

    @functools.cached_property
    def _ext(self):
        return _extended(self.table_q, self.table_e)

    def spring(self, q):
        if self.table_q is None:
            return self.stiffness * q
        return np.interp(q, *self._ext)

    def effort(self, q, f=None):
        e = -self.preload + self.spring(q)
        if self.stop_stiffness > 0:
            e = e + self.stop_stiffness * (np.minimum(q + self.bump_gap, 0.0)
                                           + np.maximum(q - self.rebound_gap, 0.0))
        return e

    @staticmethod
    def batch_arrays(laws):
        """The parameters :meth:`batch_effort` reads (made once per set): ``-F0``, ``k``,
        the stopped springs' indices with their bump gaps, rebound gaps and stop
        stiffnesses, the tabled springs' indices.
        """
        laws = tuple(laws)
        F0, k, bump, reb, ks, tabled = _law_arrays(
            laws, ('preload', 'stiffness', 'bump_gap', 'rebound_gap', 'stop_stiffness',
                   'table_q'))
        stops = np.flatnonzero(ks > 0)
        return (-F0, k, stops, bump[stops], reb[stops], ks[stops],
                tuple(np.flatnonzero(tabled).tolist()))

    @staticmethod
    def batch_effort(laws, Q, F, arrays=None):
        """``effort`` of many springs at once (``Q`` (k, S)): the linear ones as one array
        expression (the same operations as :meth:`effort`), tables by one ``np.interp`` per
        spring, then the stops; ``arrays``:
        :meth:`batch_arrays` of ``laws`` (made here when None).
        """
        if arrays is None:
            arrays = SpringLaw.batch_arrays(laws)
        mF0, k, stops, bump, reb, ks, tabled = arrays
        out = mF0 + k * Q
        for j in tabled:
            out[:, j] = mF0[j] + np.interp(Q[:, j], *laws[j]._ext)
        if stops.size:
            Qs = Q[:, stops]
            out[:, stops] = out[:, stops] + ks * (np.minimum(Qs + bump, 0.0)
                                                  + np.maximum(Qs - reb, 0.0))
        return out

    def regime(self, q, f=None):
        q = np.asarray(q)
        out = np.zeros(q.shape, dtype=np.int8)
        if self.switching:
            out[q < -self.bump_gap] = 1
            out[q > self.rebound_gap] = 2
        return out

    def switch(self, q, f, regime):
        if regime == 1:
            return -(q + self.bump_gap)
        if regime == 2:
            return q - self.rebound_gap
        return np.minimum(q + self.bump_gap, self.rebound_gap - q)

    @functools.cached_property
    def regime_stiffness(self) -> float:
        """The regimes' spring slope (N/m): ``stiffness``, or with a table its slope at 0
        (the mean of the slopes on either side when 0 is a table point).
        """
        if self.table_q is None:
            return self.stiffness
        x, y = self._ext
        i = int(np.searchsorted(x, 0.0, side='right'))    # x[i-1] <= 0 < x[i]
        right = (y[i] - y[i - 1]) / (x[i] - x[i - 1])
        if x[i - 1] < 0.0:
            return float(right)
        left = (y[i - 1] - y[i - 2]) / (x[i - 1] - x[i - 2])
        return float(0.5 * (left + right))

    def affine(self, regime):
        k, e0 = self.regime_stiffness, -self.preload
        if regime == 1:
            return k + self.stop_stiffness, 0.0, e0 + self.stop_stiffness * self.bump_gap
        if regime == 2:
            return k + self.stop_stiffness, 0.0, e0 - self.stop_stiffness * self.rebound_gap
        return k, 0.0, e0


@dataclass(frozen=True)
class DamperLaw:
    """Damper ``e(f)`` (N, tension positive; ``f`` extension rate m/s): rebound ``f > 0``
    ``e = F_reb(f)``, bump ``f < 0`` ``e = -F_bump(-f)``; tables of speed (m/s, from 0) and
    force (N, >= 0) as suppliers publish them, extrapolated with the end slopes; ``damping``
    (N s/m) is the linear coefficient (used for a side without a table).

    With a table the side is a regime (0 bump, ``f <= 0``; 1 rebound, ``f > 0``; switched at
    zero velocity): each regime's affine model uses that side's own slope
    (:meth:`side_slopes`), so the smooth remainder is only the table's departure from that
    side's line, zero near zero velocity on both sides.
    """

    damping: float
    bump: Optional[Tuple[Tuple[float, ...], Tuple[float, ...]]] = None
    rebound: Optional[Tuple[Tuple[float, ...], Tuple[float, ...]]] = None
    reads_flow = True

    def __post_init__(self):
        for side in (self.bump, self.rebound):
            if side is not None:
                v, F = _table(side[0], side[1], 'DamperLaw table')
                if v[0] != 0.0 or F[0] != 0.0 or (F < 0).any():
                    raise ModelError('DamperLaw table: speeds from 0 m/s, forces >= 0 N '
                                     'starting at 0')

    @property
    def switching(self) -> bool:
        """Whether the sides are regimes: a table given and the two sides' slopes more than
        :data:`DAMPER_SIDE_RTOL` apart (else the kink at zero velocity is left in the
        remainder, too small to locate).
        """
        if self.bump is None and self.rebound is None:
            return False
        b, r = self.side_slopes()
        return abs(b - r) > DAMPER_SIDE_RTOL * max(abs(b), abs(r))

    @property
    def gain(self) -> float:
        return self.damping

    def side_slopes(self) -> Tuple[float, float]:
        """``(bump, rebound)`` slopes (N s/m) of the regimes' affine models: per table
        :func:`table_slope`, ``damping`` for a side without one (made once).
        """
        return self._slopes

    @functools.cached_property
    def _slopes(self):
        return tuple(self.damping if side is None else table_slope(*side)
                     for side in (self.bump, self.rebound))

    @functools.cached_property
    def signed_table(self):
        """``(f, e)``: both sides as one table over the signed velocity (bump mirrored,
        through 0 at 0; a side without a table on ``damping``), extended past its ends
        (:func:`_extended`), for one ``np.interp``.
        """
        sides = []
        for side in (self.bump, self.rebound):
            v, F = (side if side is not None else ((0.0, 1.0), (0.0, self.damping)))
            sides.append(_extended(v, F))
        (vb, Fb), (vr, Fr) = sides
        # the extension below 0 of each side is not used (the other side is there)
        return (np.concatenate([-vb[:0:-1], vr[2:]]),
                np.concatenate([-Fb[:0:-1], Fr[2:]]))

    def effort(self, q, f):
        return np.interp(np.asarray(f, dtype=float), *self.signed_table)

    @staticmethod
    def batch_arrays(laws):
        """The signed tables of ``laws`` (made once per set, for :meth:`batch_effort`)."""
        return tuple(law.signed_table for law in laws)

    @staticmethod
    def batch_effort(laws, Q, F, arrays=None):
        """``effort`` of many dampers at once (``F`` (k, S)), one ``np.interp`` each."""
        if arrays is None:
            arrays = DamperLaw.batch_arrays(laws)
        out = np.empty(F.shape)
        for j, (x, y) in enumerate(arrays):
            out[:, j] = np.interp(F[:, j], x, y)
        return out

    def regime(self, q, f):
        return (np.asarray(f) > 0.0).astype(np.int8)

    def switch(self, q, f, regime):
        """Switching function: the velocity itself (its sign change switches the side)."""
        return np.asarray(f, dtype=float)

    def affine(self, regime):
        """``(0, slope, 0)``: ``e = slope f`` in ``regime`` (its side's slope; the table's
        departure from it is the remainder; sides that are not regimes: their mean slope).
        """
        if self.bump is None and self.rebound is None:
            return 0.0, self.damping, 0.0
        b, r = self.side_slopes()
        if not self.switching:
            return 0.0, 0.5 * (b + r), 0.0          # sides within DAMPER_SIDE_RTOL
        return 0.0, (r if regime else b), 0.0


#: Relative difference of a damper's side slopes below which its sides are not regimes.
DAMPER_SIDE_RTOL = 0.01

#: Velocity (m/s) up to which :func:`table_slope` fits a damper table's line: rough roads
#: drive suspension velocities to 1-1.5 m/s (class D, 60 km/h; rms about 0.3 m/s); on the
#: digressive cases of docs/vehicle.md this fit left the smallest remainder to iterate on
#: (fewer relaxation scans than the tangent at 0 or a fit to 0.3 m/s).
DAMPER_SLOPE_SPEED = 0.6


def table_slope(v, F, upto: float = None) -> float:
    """The slope (N s/m) of a damper table side's regime line through the origin: the least
    squares fit of the piecewise-linear ``F(v)`` over ``0 <= v <= upto`` (default
    :data:`DAMPER_SLOPE_SPEED`, the speeds a rough road excites), in closed form per table
    segment (the table's end slope beyond its last speed).
    """
    upto = DAMPER_SLOPE_SPEED if upto is None else float(upto)
    v = np.asarray(v, dtype=float)
    F = np.asarray(F, dtype=float)
    # knots up to ``upto`` (the table interpolated there, extrapolated past its end)
    knots = np.union1d(v[v < upto], [upto])
    Fk = _interp(knots, v, F)
    num = den = 0.0
    for a, b, fa, fb in zip(knots[:-1], knots[1:], Fk[:-1], Fk[1:]):
        m = (fb - fa) / (b - a)
        # int_a^b v (fa + m (v - a)) dv and int_a^b v^2 dv
        num += (fa - m * a) * (b * b - a * a) / 2.0 + m * (b ** 3 - a ** 3) / 3.0
        den += (b ** 3 - a ** 3) / 3.0
    return float(num / den)


# -- the generator -------------------------------------------------------------------------
@dataclass
class _Site:
    kind: str           # 'mtf', 'mgy', 'C', 'R'
    name: str
    law: object
    rows: Tuple[int, ...]           # pseudo-input indices
    reads: Tuple[int, ...]          # bond variable index read by each pseudo-input
    state: Optional[int] = None     # state column (C)


class NonlinearModel:
    """``x' = f(x, u)`` of a bond graph with nonlinear elements; see the module docstring.

    Attributes
    ----------
    state_names, state_units, input_names, input_units : tuple of str
    constants : dict
        Constant sources (name -> value) folded into ``f``.
    switching_sites : tuple of str
        Names of the elements whose laws have regimes (in the regime tuple's order).
    """

    def __init__(self, graph, states, state_units, inputs, input_units, W, site_list,
                 state_src, integrals, const_u, levels, n_pseudo):
        self.graph = graph
        self.state_names, self.state_units = tuple(states), tuple(state_units)
        self.input_names, self.input_units = tuple(inputs), tuple(input_units)
        self.n_states, self.n_inputs = len(states), len(inputs)
        self._W = W                      # (2nb, n + m + npseudo + 1): last column constants
        self._sites = site_list
        self._state_src = state_src      # (kind, bond) per state, or ('int', k)
        self._integrals = integrals      # [(state index, [(bond flow var, law)])]
        self._const = const_u
        self._levels = levels
        self._np = n_pseudo
        self.index = {s: i for i, s in enumerate(states)}
        self._switch = [s for s in site_list if s.kind in ('C', 'R')
                        and getattr(s.law, 'switching', False)]
        self.switching_sites = tuple(s.name for s in self._switch)
        n, m = self.n_states, self.n_inputs
        self._Wx, self._Wu = W[:, :n], W[:, n:n + m]
        self._Wn, self._W1 = W[:, n + m:n + m + n_pseudo], W[:, -1]
        rows = []
        for kind, b in state_src:
            rows.append(2 * b if kind == 'e' else 2 * b + 1 if kind == 'f' else -1)
        self._srow = np.array(rows)
        # the bond variables the derivatives need, as contiguous products
        need = sorted(set(self._srow[self._srow >= 0].tolist())
                      | {var for _, terms in integrals for var, _ in terms})
        self._need = {v: i for i, v in enumerate(need)}
        self._Ws = tuple(np.ascontiguousarray(Wp[need].T) for Wp in
                         (self._Wx, self._Wu, self._Wn))
        self._W1s = self._W1[need].copy()
        self._vars = {}
        self._plan_cache = None
        self._dcols = None
        self._aplan = None

    # -- evaluation ------------------------------------------------------------------------
    def _var(self, v, X, U, Npseudo):
        vec = self._vars.get(v)
        if vec is None:
            nz = np.flatnonzero(self._Wn[v])
            vec = self._vars[v] = (self._Wx[v].copy(), self._Wu[v].copy(), nz,
                                   self._Wn[v][nz].copy(), float(self._W1[v]))
        out = X @ vec[0] + U @ vec[1] + vec[4]
        if vec[2].size:
            out += Npseudo[:, vec[2]] @ vec[3]
        return out

    def _plan(self):
        """Per level: the read variables as one product, the modulated units in groups."""
        plan = []
        for level in self._levels:
            reads = [s.reads[j] if s.reads else -1 for s, j in level]
            cols = [v for v in reads if v >= 0]
            Wx = np.ascontiguousarray(self._Wx[cols].T)
            Wu = np.ascontiguousarray(self._Wu[cols].T)
            Wn = self._Wn[cols]
            nzn = np.flatnonzero(np.abs(Wn).sum(axis=0))
            Wn = np.ascontiguousarray(Wn[:, nzn].T)
            W1 = self._W1[cols].copy()
            pos = {}
            c = 0
            for u, v in enumerate(reads):
                if v >= 0:
                    pos[u] = c
                    c += 1
            groups = {}
            ports = []
            for u, (s, j) in enumerate(level):
                if s.kind in ('mtf', 'mgy'):
                    key = type(s.law) if hasattr(type(s.law), 'batch') else (s.law,)
                    groups.setdefault(key, []).append((s.law, s.rows[j], pos[u]))
                else:
                    ports.append((s, pos.get(u)))
            # one-ports of one law class evaluated together
            pgroups = {}
            for s, c in ports:
                key = (type(s.law), c is None, s.state is None)
                pgroups.setdefault(key, []).append((s, c))
            plist = []
            for (cls, no_flow, no_state), items in pgroups.items():
                laws = [s.law for s, _ in items]
                rows = np.array([s.rows[0] for s, _ in items])
                cols = None if no_flow else np.array([c for _, c in items])
                states = None if no_state else np.array([s.state for s, _ in items])
                batch = getattr(cls, 'batch_effort', None) if len(items) > 1 else None
                arrays = cls.batch_arrays(laws) if batch is not None and hasattr(
                    cls, 'batch_arrays') else None
                plist.append((laws, rows, cols, states, batch, arrays, items))
            glist = []
            for key, items in groups.items():
                laws = [it[0] for it in items]
                Mg = type(laws[0]).batch_matrix(laws) if hasattr(type(laws[0]), 'batch') \
                    else None
                glist.append((laws, np.array([it[1] for it in items]),
                              np.array([it[2] for it in items]),
                              np.array([law.value0 for law in laws]), Mg))
            # the affine part of the reads as one product with [X, U, 1]
            plan.append((np.vstack([Wx, Wu, W1[None]]), nzn, Wn, glist, plist))
        return plan

    @staticmethod
    def _xu1(X, U):
        """``[X, U, 1]`` (k, n + m + 1): the affine parts as one product each."""
        n = X.shape[1]
        XU1 = np.empty((X.shape[0], n + U.shape[1] + 1))
        XU1[:, :n] = X
        XU1[:, n:-1] = U
        XU1[:, -1] = 1.0
        return XU1

    def pseudo(self, X, U):
        """Pseudo-inputs ``n`` (k, n_pseudo) at states ``X`` (k, n) and inputs ``U`` (k, m)."""
        return self._pseudo(X, self._xu1(X, U))

    def _pseudo(self, X, XU1):
        if self._plan_cache is None:
            self._plan_cache = self._plan()
        k = X.shape[0]
        N = np.zeros((k, self._np))
        ctx = _Ctx(X, self.index)
        for W, nzn, Wn, groups, ports in self._plan_cache:
            V = XU1 @ W
            if nzn.size:
                V += N[:, nzn] @ Wn
            for laws, rows, cols, v0, Mg in groups:
                if Mg is not None:
                    mod = type(laws[0]).batch(laws, ctx, Mg)
                else:
                    mod = np.reshape(laws[0].value(ctx), (-1, 1))
                N[:, rows] = (mod - v0) * V[:, cols]
            for laws, rows, cols, states, batch, arrays, items in ports:
                if batch is not None:
                    Q = None if states is None else X[:, states]
                    F = None if cols is None else V[:, cols]
                    N[:, rows] = batch(laws, Q, F) if arrays is None else \
                        batch(laws, Q, F, arrays)
                    continue
                for s, c in items:
                    f = V[:, c] if c is not None else None
                    q = X[:, s.state] if s.state is not None else None
                    N[:, s.rows[0]] = s.law.effort(q, f)
        return N, ctx

    def bond_variables(self, X, U, N=None):
        """All bond efforts and flows ``w`` (k, 2 nb): ``e`` of bond b at ``2b``, ``f`` at
        ``2b + 1``.
        """
        if N is None:
            N, _ = self.pseudo(X, U)
        return X @ self._Wx.T + U @ self._Wu.T + N @ self._Wn.T + self._W1

    def derivatives(self, X, U):
        """``x'`` (k, n) at states ``X`` (k, n) and inputs ``U`` (k, m) (SI units)."""
        X = np.atleast_2d(X)
        U = np.atleast_2d(U)
        XU1 = self._xu1(X, U)
        N, ctx = self._pseudo(X, XU1)
        if self._dcols is None:
            self._dcols = self._derivative_plan()
        have, take, W, Wn, euler, generic = self._dcols
        w = XU1 @ W
        w += N @ Wn
        D = np.empty(X.shape, dtype=float)
        D[:, have] = w[:, take]
        need = self._need
        for i, terms in generic:
            acc = 0.0
            for var, law in terms:
                acc = acc + law.value(ctx) * w[:, need[var]]
            D[:, i] = acc
        for theta, phi, rates in euler:
            EulerRateLaw.batch_rates(ctx, theta, phi, w, rates, D)
        return D

    def _derivative_plan(self):
        """Columns of ``D`` read directly, the products, the integrals of Euler angle rates
        evaluated together (:meth:`EulerRateLaw.batch_rates`) and the other integrals.
        """
        need = self._need
        have = np.flatnonzero(self._srow >= 0)
        take = np.array([need[r] for r in self._srow[have]])
        Wx, Wu, Wn = self._Ws
        W = np.vstack([Wx, Wu, self._W1s[None]])
        euler, generic = {}, []
        for i, terms in self._integrals:
            laws = [law for _, law in terms]
            if all(type(law) is EulerRateLaw for law in laws) \
                    and len({(law.angle, law.theta, law.phi) for law in laws}) == 1 \
                    and sorted(law.axis for law in laws) == [0, 1, 2]:
                cols = [None] * 3
                for var, law in terms:
                    cols[law.axis] = need[var]
                euler.setdefault((laws[0].theta, laws[0].phi), []).append(
                    (i, laws[0].angle, tuple(cols)))
            else:
                generic.append((i, terms))
        euler = [(th, ph, tuple(r)) for (th, ph), r in euler.items()]
        return have, take, W, Wn, euler, generic

    def regimes(self, X, U):
        """Regime of every switching site at each sample, (k, n_switch) int8."""
        X, U = np.atleast_2d(X), np.atleast_2d(U)
        out = np.zeros((X.shape[0], len(self._switch)), dtype=np.int8)
        if not self._switch:
            return out
        N, _ = self.pseudo(X, U)
        for j, s in enumerate(self._switch):
            f = self._var(s.reads[0], X, U, N) if s.reads else None
            out[:, j] = s.law.regime(None if s.state is None else X[:, s.state], f)
        return out

    def switch_values(self, X, U, regime):
        """Switching functions (k, n_switch) of ``regime``: a sign change marks an event."""
        X, U = np.atleast_2d(X), np.atleast_2d(U)
        out = np.zeros((X.shape[0], len(self._switch)))
        N, _ = self.pseudo(X, U)
        for j, s in enumerate(self._switch):
            f = self._var(s.reads[0], X, U, N) if s.reads else None
            out[:, j] = s.law.switch(None if s.state is None else X[:, s.state], f,
                                     regime[j])
        return out

    def site_efforts(self, X, U, name):
        """The effort of switching site ``name`` (e.g. a tyre's contact force, N)."""
        X, U = np.atleast_2d(X), np.atleast_2d(U)
        N, _ = self.pseudo(X, U)
        for s in self._sites:
            if s.name == name:
                return N[:, s.rows[0]]
        raise ModelError(f'no nonlinear element {name!r}')

    # -- regime models ---------------------------------------------------------------------
    def affine(self, regime: Sequence[int] = None):
        """``(A, B, c)`` of ``x' = A x + B u + c``: the exact model in ``regime`` (a tuple,
        one entry per :attr:`switching_sites`; default all 1 = in contact, free of stops...
        given explicitly by callers) at the linearisation point (moduli ``value0``, laws
        replaced by their in-regime affine form).
        """
        n, m, npn = self.n_states, self.n_inputs, self._np
        regime = tuple(regime) if regime is not None else tuple(
            1 if isinstance(s.law, OneSidedLaw) else 0 for s in self._switch)
        reg = {s.name: r for s, r in zip(self._switch, regime)}
        if self._aplan is None:
            self._aplan = self._affine_plan()
        ports, rows, reads, states, W, Wn, SelW, SelWn = self._aplan
        coef = np.array([s.law.affine(reg.get(s.name, 0)) for s in ports]).reshape(-1, 3)
        dq, df, e0 = coef[:, 0], coef[:, 1], coef[:, 2]
        # n = S v + T x + c0 for the read variables v; S W and S Wn by rows
        SW = np.zeros((npn, W.shape[1]))
        SWn = np.zeros((npn, npn))
        has = reads >= 0
        SW[rows[has]] = df[has, None] * W[reads[has]]
        SWn[rows[has]] = df[has, None] * Wn[reads[has]]
        st = states >= 0
        SW[rows[st], states[st]] += dq[st]
        SW[rows, -1] += e0
        Nall = np.linalg.solve(np.eye(npn) - SWn, SW)
        ABc = SelW + SelWn @ Nall
        return ABc[:, :n].copy(), ABc[:, n:n + m].copy(), ABc[:, -1].copy()

    def _affine_plan(self):
        """The one-port sites with their rows, read variables and states, and the selection
        of the state rates from the bond variables (``Sel``: the rate of each state, the
        small-angle moduli of the integrals), so that ``[A B c] = Sel [Wx Wu W1] + Sel Wn N``.
        """
        ports = [s for s in self._sites if s.kind not in ('mtf', 'mgy')]
        rows = np.array([s.rows[0] for s in ports], dtype=int)
        reads = np.array([s.reads[0] if s.reads else -1 for s in ports], dtype=int)
        states = np.array([-1 if s.state is None else s.state for s in ports], dtype=int)
        W = np.column_stack([self._Wx, self._Wu, self._W1])
        Sel = np.zeros((self.n_states, W.shape[0]))
        for i, row in enumerate(self._srow):
            if row >= 0:
                Sel[i, row] = 1.0
        for i, terms in self._integrals:
            for var, law in terms:
                Sel[i, var] += law.value0
        return ports, rows, reads, states, W, self._Wn, Sel @ W, Sel @ self._Wn


def nonlinear_model(graph, input_order: Optional[Sequence[str]] = None,
                    integrals: Sequence[Tuple[str, str, Sequence]] = (),
                    constants: Optional[Dict[str, float]] = None) -> NonlinearModel:
    """Causality (SCAP) and the nonlinear state equations of ``graph``.

    Parameters
    ----------
    graph : BondGraph
        May hold :class:`MTF`, :class:`MGY` and one-ports with nonlinear laws.
    input_order : sequence of str, optional
        The order of the (non-constant) inputs.
    integrals : sequence of (state_name, unit, terms)
        Extra states ``q' = sum law_j(x) f_j`` with ``terms = [(element, port, law)]``
        (``law.value(ctx)``, ``law.value0``), e.g. Euler angles from body-frame rates.
    constants : dict, optional
        Inputs held constant (e.g. gravity efforts ``Se``), name -> value (SI).

    Returns
    -------
    NonlinearModel
    """
    graph.assign_causality()
    constants = dict(constants or {})
    nb = len(graph.bonds)
    states, units, src, inputs, in_units = [], [], [], [], []
    sidx = {}
    for name, el in graph.elements.items():
        if el.kind in ('C', 'I'):
            sidx[name] = len(states)
            states.append(el.state_name)
            units.append(el.state_unit)
            src.append(('f' if el.kind == 'C' else 'e', graph.bond_of(name, 0).index))
        elif el.kind == 'IField':
            for port in range(el.fixed_ports):
                states.append(el.state_names[port])
                units.append(el.state_unit)
                src.append(('e', graph.bond_of(name, port).index))
        elif el.kind in ('Se', 'Sf') and el.input_name not in constants:
            inputs.append(el.input_name)
            in_units.append(el.input_unit)
    for name, unit in graph.extra_inputs:
        inputs.append(name)
        in_units.append(unit)
    for sname, unit, _ in integrals:
        states.append(sname)
        units.append(unit)
        src.append(('int', len(states) - 1))
    if len(set(states)) != len(states) or len(set(inputs)) != len(inputs):
        raise ModelError(f'{graph.name}: duplicate state or input names')
    if input_order is not None:
        if sorted(input_order) != sorted(inputs):
            raise ModelError(f'{graph.name}: input_order {list(input_order)} does not match '
                             f'inputs {inputs}')
        in_units = [in_units[inputs.index(i)] for i in input_order]
        inputs = list(input_order)
    n, m = len(states), len(inputs)
    iin = {v: i for i, v in enumerate(inputs)}

    E, F = effort_index, flow_index

    # pseudo-inputs: count first
    sites: List[_Site] = []
    npn = 0
    M = np.zeros((2 * nb, 2 * nb))
    rhs_rows = []                      # (row, column kind, index, coef)
    row = 0
    for name, el in graph.elements.items():
        ports = graph.ports(name)
        if el.kind in ('Se', 'Sf'):
            b = ports[0]
            M[row, E(b) if el.kind == 'Se' else F(b)] = 1.0
            if el.input_name in constants:
                rhs_rows.append((row, 'c', 0, constants[el.input_name]))
            else:
                rhs_rows.append((row, 'u', iin[el.input_name], 1.0))
            row += 1
        elif el.kind in ('C', 'R'):
            b = ports[0]
            M[row, E(b)] = 1.0
            law = el.law
            linear = type(law).__name__ == 'LinearLaw'
            if linear and el.kind == 'C':
                rhs_rows.append((row, 'x', sidx[name], law.gain))
            elif linear:
                M[row, F(b)] = -law.gain
            else:
                reads = (F(b),) if getattr(law, 'reads_flow', el.kind == 'R') else ()
                sites.append(_Site(el.kind, name, law, (npn,), reads,
                                   sidx.get(name) if el.kind == 'C' else None))
                rhs_rows.append((row, 'n', npn, 1.0))
                npn += 1
            row += 1
        elif el.kind == 'I':
            b = ports[0]
            M[row, F(b)] = 1.0
            rhs_rows.append((row, 'x', sidx[name], el.law.gain))
            row += 1
        elif el.kind == 'IField':
            G = el.law.gain
            base = states.index(el.state_names[0])
            for i in range(el.fixed_ports):
                M[row, F(ports[i])] = 1.0
                for j in range(el.fixed_ports):
                    rhs_rows.append((row, 'x', base + j, G[i, j]))
                row += 1
        elif el.kind in ('TF', 'GY'):
            b0, b1 = ports[0], ports[1]
            mod = el.modulus
            if el.kind == 'TF':          # e0 = m e1, f1 = m f0
                M[row, E(b0)], M[row, E(b1)] = 1.0, -mod
                M[row + 1, F(b1)], M[row + 1, F(b0)] = 1.0, -mod
                reads = (E(b1), F(b0))
            else:                        # e0 = r f1, e1 = r f0
                M[row, E(b0)], M[row, F(b1)] = 1.0, -mod
                M[row + 1, E(b1)], M[row + 1, F(b0)] = 1.0, -mod
                reads = (F(b1), F(b0))
            law = getattr(el, 'mlaw', None)
            if law is not None:
                sites.append(_Site('mtf' if el.kind == 'TF' else 'mgy', name, law,
                                   (npn, npn + 1), reads))
                rhs_rows.append((row, 'n', npn, 1.0))
                rhs_rows.append((row + 1, 'n', npn + 1, 1.0))
                npn += 2
            row += 2
        elif el.kind in ('0', '1'):
            row = junction_rows(M, row, graph, name, el.kind, ports)
        else:
            raise ModelError(f'{graph.name}: unsupported element {el!r}')
    N = np.zeros((2 * nb, n + m + npn + 1))
    for r, kind, i, coef in rhs_rows:
        col = {'x': i, 'u': n + i, 'n': n + m + i, 'c': n + m + npn}[kind]
        N[r, col] += coef
    if not np.isfinite(np.linalg.cond(M)) or np.linalg.cond(M) > 1e13:
        raise ModelError(f'{graph.name}: unresolved algebraic loop: the bond relations are '
                         f'singular')
    W = np.linalg.solve(M, N)
    W[np.abs(W) < 1e-14 * max(1.0, np.abs(W).max())] = 0.0
    Wn = W[:, n + m:n + m + npn]
    # dependency levels of the pseudo-inputs (each row on its own: an MTF's effort row and
    # flow row read different variables)
    punits = [(s, j) for s in sites for j in range(len(s.rows))]
    deps = [set(np.flatnonzero(Wn[s.reads[j]]).tolist()) if s.reads else set()
            for s, j in punits]
    done: set = set()
    levels = []
    remaining = list(range(len(punits)))
    while remaining:
        ready = [u for u in remaining if all(r in done for r in deps[u])]
        if not ready:
            names = ', '.join(sorted({punits[u][0].name for u in remaining}))
            raise ModelError(f'{graph.name}: algebraic loop through nonlinear elements '
                             f'{names}')
        levels.append([punits[u] for u in ready])
        for u in ready:
            done.add(punits[u][0].rows[punits[u][1]])
        remaining = [u for u in remaining if u not in ready]
    ints = []
    for sname, _, terms in integrals:
        tt = []
        for el, port, law in terms:
            tt.append((F(graph.bond_of(el, port).index), law))
        ints.append((states.index(sname), tt))
    return NonlinearModel(graph, states, units, inputs, in_units, W, sites, src, ints,
                          constants, levels, npn)


def switch_affine(model: NonlinearModel):
    """Per switching site: ``(law, q column, flow)`` with ``flow = (fx (n,), fu (m,), f1)``
    the exact affine flow the law reads (None when it reads none). A switching resistor (a
    damper with tables: its side switches at zero velocity) has ``q column`` None and
    ``flow = ('rate', i)``: its flow is the rate of state ``i`` (a C on the same 1-junction),
    which may depend on nonlinear efforts (the body-frame kinematics). Any other flow that
    depends on nonlinear efforts is a :class:`~msg_tools.errors.ModelError` (not supported).
    """
    out = []
    for s in model._switch:
        flow = None
        if s.reads:
            v = s.reads[0]
            if s.kind == 'R':
                tol = 1e-12 * max(1.0, float(np.abs(model._W[v]).max()))
                rows = [i for i, r in enumerate(model._srow)
                        if r >= 0 and np.abs(model._W[r] - model._W[v]).max() <= tol]
                if not rows:
                    raise ModelError(f'{model.graph.name}: the flow of {s.name!r} is not the '
                                     f'rate of a state (a damper with tables must share a '
                                     f'1-junction with a spring)')
                out.append((s.law, None, ('rate', rows[0])))
                continue
            if np.any(model._Wn[v] != 0):
                raise ModelError(f'{model.graph.name}: the flow of {s.name!r} depends on '
                                 f'nonlinear elements')
            flow = (model._Wx[v].copy(), model._Wu[v].copy(), float(model._W1[v]))
        out.append((s.law, s.state, flow))
    return out
