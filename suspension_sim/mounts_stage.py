"""``MountForceStage``: body-motion blocks in, mount-force blocks out (pure, streaming).

The stage wraps the base-excited component model of :mod:`suspension_sim.component` in the
exact first-order-hold simulator of :mod:`suspension_sim.lti` (the vehicle's machinery), so the
forces are exact for body accelerations linear between samples, and any split of the
body-motion stream into blocks gives the same forces (explicit state, ``get_state`` /
``set_state``).
"""
from __future__ import annotations

from typing import Any, Mapping, Optional

import numpy as np

from msg_tools.blocks import DT_RELATIVE_TOLERANCE, Block
from msg_tools.errors import BlockError, ParameterError, StateError

from .component import (ComponentParams, component_model, component_params_from_dict,
                        mount_force_channels, static_mount_forces, tilt_equilibrium)
from .lti import FOHSimulator

__all__ = ['MountForceStage', 'MountDeflectionMonitor', 'BODY_MOTION_CHANNELS']

#: Channels of ``/vehicle/body_motion`` (docs/architecture.md), body CG, ISO 8855.
BODY_MOTION_CHANNELS = ('t', 'heave', 'pitch', 'roll', 'heave_rate', 'pitch_rate', 'roll_rate',
                        'heave_acc', 'pitch_acc', 'roll_acc')

_ACC = ('heave_acc', 'pitch_acc', 'roll_acc')
#: the body angles that tilt gravity in the body frame (component_model gravity_tilt)
_TILT = ('pitch', 'roll')


class MountForceStage:
    """Forces of each anti-vibration mount on the component from the body motion.

    Parameters
    ----------
    mount_params : mapping
        The ``mount_force`` section (validated by ``MOUNT_FORCE_SCHEMA``), or a resolved
        :class:`~suspension_sim.component.ComponentParams`.
    dt : float
        Sample step of the body-motion stream [s].
    vehicle_params : mapping, optional
        The ``vehicle_sim`` section (front-axle position for the body outline).

    Attributes
    ----------
    input_channels : tuple of str
        :data:`BODY_MOTION_CHANNELS`. The accelerations and, through the tilt of gravity in
        the body frame (``m g (pitch, -roll, 0)`` on the component CG, scaled by ``gravity``),
        the pitch and roll drive the model; the component starts at rest relative to the body
        (at its static deflection under the first sample's tilt); the other channels are
        accepted as recorded.
    output_channels : tuple of str
        ``('t', 'fx_<m>', 'fy_<m>', 'fz_<m>', ...)`` [N]: the force of each mount on the
        component, component frame, including the static preload under ``gravity``.
    """

    STATE_VERSION = 3
    #: Older states this stage restores (version 2 kept a second simulator for the
    #: deflections, with the same state as the force simulator).
    COMPATIBLE_STATE_VERSIONS = (2, 3)
    input_channels = BODY_MOTION_CHANNELS

    def __init__(self, mount_params, dt: float,
                 vehicle_params: Optional[Mapping[str, Any]] = None):
        if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not np.isfinite(dt) \
                or dt <= 0:
            raise ParameterError('mount_force.dt', 'a positive finite time step in s', dt)
        if isinstance(mount_params, ComponentParams):
            self.component = mount_params
        else:
            self.component = component_params_from_dict(mount_params, vehicle_params)
        self.dt = float(dt)
        self.model = component_model(self.component, gravity_tilt=True)
        self.static_forces = static_mount_forces(self.component).reshape(-1)
        self.output_channels = mount_force_channels(self.component.mount_names)
        self._next_index: Optional[int] = None
        self._acc_columns = tuple(self.input_channels.index(c) for c in _ACC + _TILT)
        self.deflection = MountDeflectionMonitor(self.component, self.model, self.dt,
                                                 _allowable_deflection(mount_params))
        # One simulation for both: the forces (the model's outputs) and the deflections
        # (the monitor's outputs of the same states) are outputs of one simulator.
        self.simulator = FOHSimulator(self.deflection.with_deflection_outputs(self.model),
                                      self.dt)
        self._n_forces = self.static_forces.size

    def process(self, block: Block) -> Block:
        """Mount forces [N] for one body-motion block (same time base).

        Raises
        ------
        BlockError
            Wrong channels, a non-finite time or acceleration, a time step other than
            ``dt``. The state is unchanged when it raises.
        """
        if block.channels != self.input_channels:
            raise BlockError('channels', ','.join(self.input_channels), ','.join(block.channels))
        samples = block.samples
        k = samples.shape[0]
        self._check(samples)
        out = np.empty((k, 1 + self.static_forces.size))
        out[:, 0] = samples[:, 0]
        if k and self.simulator.x is None and self.simulator.u_last is None:
            # at rest relative to the body: the static deflection under the first tilt
            self.simulator.x0 = tilt_equilibrium(self.component, float(samples[0, 2]),
                                                 float(samples[0, 3]))
        # inputs read in place from the body-motion columns; forces then deflections
        y = self.simulator.step_block(samples, columns=self._acc_columns)
        np.add(y[:, :self._n_forces], self.static_forces, out=out[:, 1:])
        self.deflection.accumulate(y[:, self._n_forces:])
        if k:
            self._next_index = int(round(float(samples[-1, 0]) / self.dt)) + 1
        return Block(self.output_channels, out)

    def _check(self, samples: np.ndarray) -> None:
        """Finite time and accelerations, time step ``dt``; BlockError naming the channel and
        sample otherwise.
        """
        t = samples[:, 0]
        u = samples[:, self._acc_columns]
        if not (np.isfinite(u).all() and np.isfinite(t).all()):
            used = (0,) + self._acc_columns
            row, col = np.argwhere(~np.isfinite(samples[:, used]))[0]
            name = self.input_channels[used[col]]
            raise BlockError('data', 'finite values',
                             f'{samples[row, used[col]]} in channel {name!r} at sample {row}')
        if t.size > 1:
            d = t[1:] - t[:-1]
            if not np.abs(d - self.dt).max() <= DT_RELATIVE_TOLERANCE * self.dt:
                k = int(np.argmax(np.abs(d - self.dt)))
                raise BlockError('data[t]', f"the stage's time step {self.dt!r} s",
                                 f'step {float(d[k]):.9g} s between samples {k} and {k + 1}')

    def reset(self) -> None:
        """Forget the stream: the next block starts at rest relative to the body."""
        self.simulator.reset()
        self.deflection.reset()
        self._next_index = None

    def deflection_check(self) -> dict:
        """The mount-deflection validity flag (:meth:`MountDeflectionMonitor.check`)."""
        return self.deflection.check()

    def get_state(self) -> dict:
        """JSON-serialisable streaming state."""
        return {'version': self.STATE_VERSION, 'kind': 'MountForceStage',
                'mounts': list(self.component.mount_names),
                'simulator': self.simulator.get_state(), 'next_index': self._next_index,
                'deflection': self.deflection.get_state()}

    def set_state(self, state: dict) -> None:
        """Restore a state from :meth:`get_state` (raises StateError on a mismatch)."""
        if not isinstance(state, dict) or state.get('kind') != 'MountForceStage' or \
                state.get('version') not in self.COMPATIBLE_STATE_VERSIONS:
            raise StateError('not a MountForceStage state of version '
                             f'{self.STATE_VERSION}')
        if tuple(state['mounts']) != self.component.mount_names:
            raise StateError(f'state for mounts {state["mounts"]}, stage has '
                             f'{list(self.component.mount_names)}')
        self.simulator.set_state(state['simulator'])
        self.deflection.set_state(state['deflection'])
        self._next_index = state['next_index']


def _allowable_deflection(mount_params) -> Optional[float]:
    """``mount_max_deflection`` [m] of a ``mount_force`` section (None when 0 or when the
    stage is built from resolved :class:`ComponentParams`).
    """
    if isinstance(mount_params, ComponentParams):
        return None
    from .component import MOUNT_FORCE_SCHEMA
    v = MOUNT_FORCE_SCHEMA.validate(dict(mount_params))['mount_max_deflection']
    return float(v) if v > 0 else None


_AXES = ('x', 'y', 'z')


class MountDeflectionMonitor:
    """Streaming statistics of the mounts' deflections, for the validity flag.

    The deflection of mount ``i`` is the displacement of its point on the component relative
    to the body, ``G(p_i) (z_s + z)`` [m] per axis (component frame): ``z_s`` the static
    deflection under ``gravity``, ``z`` the dynamic states of the component model (outputs
    ``G(p_i) z`` added to the stage's simulator: :meth:`with_deflection_outputs`). Per
    mount and axis it keeps the sample count, sum, sum of squares and the largest magnitude;
    per axis it reports the largest over the mounts of the 3-sigma deflection ``|mean| + 3
    std`` and of the peak ``max |delta|``. The peak is the same for any block split, the
    3-sigma to rounding (1e-12 relative).

    Parameters
    ----------
    component : ComponentParams
    model : suspension_sim.lti.StateSpace
        The stage's component model (its A and B; its inputs).
    dt : float
        Sample step [s].
    allowable : float, optional
        Allowable peak deflection [m] (``mount_force.mount_max_deflection``); None: not
        checked.
    """

    STATE_VERSION = 1

    def __init__(self, component: ComponentParams, model, dt: float,
                 allowable: Optional[float] = None):
        from .component import (body_input_matrix, mass_matrix, point_matrix,
                                stiffness_matrix, transport)
        G = np.vstack([point_matrix(p) for p in component.mount_offsets])     # (3N, 6)
        #: Deflection outputs of the component model's states (3N, n_states).
        self.C = np.hstack([G, np.zeros((G.shape[0], model.A.shape[0] - G.shape[1]))])
        self.channel_names = tuple(f'{a}_{m}' for m in component.mount_names for a in _AXES)
        self.mount_names = tuple(component.mount_names)
        if component.gravity:
            rhs = -mass_matrix(component) @ transport(component.cg) @ body_input_matrix() @ \
                np.array([component.gravity, 0.0, 0.0])
            self.static = G @ np.linalg.solve(stiffness_matrix(component), rhs)
        else:
            self.static = np.zeros(G.shape[0])
        self.allowable = allowable
        self._zero()

    def with_deflection_outputs(self, model):
        """``model`` with the dynamic deflections ``G(p_i) z`` [m] appended to its outputs
        (the rows of :attr:`C`, no feed-through), for :meth:`accumulate`.
        """
        from .lti import StateSpace
        names = self.channel_names
        return StateSpace(model.A, model.B, np.vstack([model.C, self.C]),
                          np.vstack([model.D, np.zeros((self.C.shape[0], model.B.shape[1]))]),
                          model.state_names, model.input_names,
                          tuple(model.output_names) + names, model.state_units,
                          model.input_units, tuple(model.output_units) + ('m',) * len(names))

    def _zero(self) -> None:
        n = self.static.size
        self.count = 0
        self.sum = np.zeros(n)
        self.sumsq = np.zeros(n)
        self.peak = np.zeros(n)

    def reset(self) -> None:
        self._zero()

    def accumulate(self, dynamic: np.ndarray) -> None:
        """Add the dynamic deflections ``(k, 3N)`` [m] of a block (the outputs of
        :meth:`with_deflection_outputs`); the static deflection is added here.
        """
        if dynamic.shape[0] == 0:
            return
        d = dynamic + self.static
        self.count += d.shape[0]
        self.sum += d.sum(axis=0)
        self.sumsq += np.einsum('ij,ij->j', d, d)
        np.maximum(self.peak, np.abs(d).max(axis=0), out=self.peak)

    def per_axis(self) -> dict:
        """``{axis: {'three_sigma_m', 'peak_m', 'mount'}}``: the largest over the mounts [m]
        (``mount``: the mount of the peak).
        """
        n = max(self.count, 1)
        mean = self.sum / n
        var = np.maximum(self.sumsq / n - mean ** 2, 0.0)
        three = np.abs(mean) + 3.0 * np.sqrt(var)
        out = {}
        for j, a in enumerate(_AXES):
            cols = slice(j, None, 3)
            k = int(np.argmax(self.peak[cols]))
            out[a] = {'three_sigma_m': float(three[cols].max()),
                      'peak_m': float(self.peak[cols].max()), 'mount': self.mount_names[k]}
        return out

    def check(self) -> dict:
        """Validity flag ``{value, threshold, ok, advice, per_axis, samples}``: ``value`` the
        largest peak deflection [m] over the axes and mounts, ``threshold`` the allowable
        (None: not checked, ok).
        """
        axes = self.per_axis()
        worst = max(_AXES, key=lambda a: axes[a]['peak_m'])
        value = axes[worst]['peak_m']
        lim = self.allowable
        ok = lim is None or value <= lim
        if lim is None:
            advice = ('no allowable given (set mount_force.mount_max_deflection from the '
                      "mount's datasheet to check the deflections)")
        elif ok:
            advice = (f'peak deflection {value * 1e3:.3g} mm ({worst}) within the allowable '
                      f'{lim * 1e3:.3g} mm')
        else:
            advice = (f'peak mount deflection {value * 1e3:.3g} mm in {worst} (mount '
                      f"{axes[worst]['mount']}) exceeds the allowable {lim * 1e3:.3g} mm: the "
                      'linear mount model is not valid there; use stiffer mounts '
                      '(mount_force.mount_stiffness), add travel limiters, or a smoother road')
        return {'value': value, 'threshold': lim, 'ok': ok, 'advice': advice,
                'per_axis': axes, 'samples': self.count}

    def get_state(self) -> dict:
        return {'version': self.STATE_VERSION, 'count': self.count, 'sum': self.sum.tolist(),
                'sumsq': self.sumsq.tolist(),
                'peak': self.peak.tolist()}

    def set_state(self, state: dict) -> None:
        if not isinstance(state, dict) or state.get('version') != self.STATE_VERSION:
            raise StateError('not a mount-deflection monitor state of version '
                             f'{self.STATE_VERSION}')
        n = self.static.size
        arrays = [np.asarray(state[k], dtype=float) for k in ('sum', 'sumsq', 'peak')]
        if any(a.shape != (n,) for a in arrays):
            raise StateError(f'mount-deflection state for {arrays[0].shape} channels, the '
                             f'stage has {n}')
        # (a version-1 state from a MountForceStage state of version 2 also holds a
        # 'simulator': the same state as the stage's own, which it restores)
        self.count = int(state['count'])
        self.sum, self.sumsq, self.peak = arrays
