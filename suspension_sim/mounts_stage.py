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
                        mount_force_channels, static_mount_forces)
from .lti import FOHSimulator, _compiled_block_check

__all__ = ['MountForceStage', 'BODY_MOTION_CHANNELS']

#: Channels of ``/vehicle/body_motion`` (docs/architecture.md), body CG, ISO 8855.
BODY_MOTION_CHANNELS = ('t', 'heave', 'pitch', 'roll', 'heave_rate', 'pitch_rate', 'roll_rate',
                        'heave_acc', 'pitch_acc', 'roll_acc')

_ACC = ('heave_acc', 'pitch_acc', 'roll_acc')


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
        :data:`BODY_MOTION_CHANNELS`. Only the accelerations drive the model (the component
        starts at rest relative to the body); the other channels are accepted as recorded.
    output_channels : tuple of str
        ``('t', 'fx_<m>', 'fy_<m>', 'fz_<m>', ...)`` [N]: the force of each mount on the
        component, component frame, including the static preload under ``gravity``.
    """

    STATE_VERSION = 1
    input_channels = BODY_MOTION_CHANNELS

    def __init__(self, mount_params, dt: float, vehicle_params: Optional[Mapping[str, Any]] = None):
        if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not np.isfinite(dt) \
                or dt <= 0:
            raise ParameterError('mount_force.dt', 'a positive finite time step in s', dt)
        if isinstance(mount_params, ComponentParams):
            self.component = mount_params
        else:
            self.component = component_params_from_dict(mount_params, vehicle_params)
        self.dt = float(dt)
        self.model = component_model(self.component)
        self.simulator = FOHSimulator(self.model, self.dt)
        self.static_forces = static_mount_forces(self.component).reshape(-1)
        self.output_channels = mount_force_channels(self.component.mount_names)
        self._next_index: Optional[int] = None
        self._acc_columns = tuple(self.input_channels.index(c) for c in _ACC)
        self._check_columns = np.array((0,) + self._acc_columns, dtype=np.int64)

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
        # Cheap checks first (exactly equivalent when they pass); the exact ones below decide
        # and name the channel and sample when they do not.
        if not self._quick_check(samples):
            self._check(samples)
        out = np.empty((k, 1 + self.static_forces.size))
        out[:, 0] = samples[:, 0]
        # inputs read in place from the body-motion columns, preload added, written into out
        self.simulator.step_block(samples, columns=self._acc_columns, out=out[:, 1:],
                                  offset=self.static_forces)
        if k:
            self._next_index = int(round(float(samples[-1, 0]) / self.dt)) + 1
        return Block(self.output_channels, out)

    def _quick_check(self, samples: np.ndarray) -> bool:
        """True when :meth:`_check` passes, in one compiled pass (``block_check``: the same
        floating-point tests); False when it may not (or without the extension)."""
        check = _compiled_block_check()
        return check is not None and check(samples, self._check_columns, self.dt,
                                           DT_RELATIVE_TOLERANCE * self.dt)

    def _check(self, samples: np.ndarray) -> None:
        """Finite time and accelerations, time step ``dt``; BlockError naming the channel and
        sample otherwise."""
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
                                 f'step {d[k]!r} s between samples {k} and {k + 1}')

    def reset(self) -> None:
        """Forget the stream: the next block starts at rest relative to the body."""
        self.simulator.reset()
        self._next_index = None

    def get_state(self) -> dict:
        """JSON-serialisable streaming state."""
        return {'version': self.STATE_VERSION, 'kind': 'MountForceStage',
                'mounts': list(self.component.mount_names),
                'simulator': self.simulator.get_state(), 'next_index': self._next_index}

    def set_state(self, state: dict) -> None:
        """Restore a state from :meth:`get_state` (raises StateError on a mismatch)."""
        if not isinstance(state, dict) or state.get('kind') != 'MountForceStage' or \
                state.get('version') != self.STATE_VERSION:
            raise StateError('not a MountForceStage state of version '
                             f'{self.STATE_VERSION}')
        if tuple(state['mounts']) != self.component.mount_names:
            raise StateError(f'state for mounts {state["mounts"]}, stage has '
                             f'{list(self.component.mount_names)}')
        self.simulator.set_state(state['simulator'])
        self._next_index = state['next_index']
