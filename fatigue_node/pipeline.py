"""The fatigue stage: mount forces -> equivalent stress -> streaming rainflow -> Miner damage.

:class:`FatigueStage` is the pure code path shared by the ``fatigue`` node, the CLI and offline
replay (``docs/architecture.md``): one ``mounts/forces`` block in, one ``fatigue/damage`` row
out, explicit JSON state for checkpoints. :data:`FATIGUE_SCHEMA` declares the ``fatigue``
parameters (stress keys consumed by
:func:`fatigue_node.stress_sources.stress_model_from_params`, and the fatigue keys used here).
The end-of-run results live in :mod:`fatigue_node.summary`, the checks and files of a
checkpoint in :mod:`fatigue_node.checkpoint`.
"""
from __future__ import annotations

from typing import List, Optional

import numpy as np

from msg_tools.blocks import DT_RELATIVE_TOLERANCE, Block, StreamContinuity, _scalar_index
from msg_tools.errors import BlockError, ParameterError, StateError
from msg_tools.params import Param, ParamSchema

from . import summary as _summary
from .checkpoint import (STATE_KIND, STATE_VERSION, check_stage_state, from_jsonable,
                         to_jsonable)
from .materials import load_material
from .miner import MinerDamage
from .rainflow import RESIDUE_RULES
from .sn import MEAN_STRESS_METHODS, SN_EXTENSIONS, SNCurve
from .spectral import StreamingWelch
from .stress import StressModel

__all__ = ['FATIGUE_SCHEMA', 'FatigueStage', 'LIFE_CAP_H', 'damage_channels',
           'sn_curve_from_params']

#: Blocks carry finite numbers only: an infinite life (no damage yet) or infinite damage
#: (a mean stress above the strength) is published as this cap.
LIFE_CAP_H = 1e300

FATIGUE_SCHEMA = ParamSchema('fatigue', (
    # -- stress (consumed by fatigue_node.stress; the stress engineer's model) --------------
    Param('stress_source', 'plate_fe', 'where the unit-load influence matrix comes from',
          choices=('plate_fe', 'influence_file')),
    Param('influence_file', '', 'CSV or NPZ unit-load influence matrix (stress_source '
          'influence_file)'),
    Param('equivalent_stress', 'signed_von_mises', 'uniaxial equivalent of the plane stress',
          choices=('signed_von_mises', 'max_abs_principal', 'component')),
    Param('stress_component', 'sxx', 'component used with equivalent_stress component',
          choices=('sxx', 'syy', 'sxy')),
    Param('surfaces', 'both', 'plate surfaces whose probes are evaluated',
          choices=('both', 'top', 'bottom')),
    Param('stress_concentration', 1.0, 'stress-concentration factor Kt at the bolt holes',
          min=1.0, max=20.0),
    Param('extra_probes', (), 'extra probe points, flattened x, y relative to the component '
          'CG', 'm', element=float),
    Param('plate_youngs_modulus', 200e9, 'plate FE Young modulus', 'Pa', min=0.0,
          min_exclusive=True),
    Param('plate_poisson', 0.3, 'plate FE Poisson ratio', '', min=0.0, max=0.499),
    # (The plate's density is mount_force.component_density: one source of truth.)
    Param('plate_mesh_size', 0.01, 'plate FE element size', 'm', min=0.0, min_exclusive=True,
          max=1.0),
    # (stress dynamics: fatigue_node.modal_stress, docs/stress.md "Modal stress")
    Param('stress_dynamics', 'quasi_static', 'quasi-static stress (sigma = H F) or the modal '
          'transient model (elastic modes as states, static correction)',
          choices=('quasi_static', 'modal')),
    Param('modal_damping_ratio', 0.02, 'damping ratio of the elastic modes (modal; bolted '
          'steel assembly)', '', min=0.0, min_exclusive=True, max=1.0),
    Param('modal_cutoff_hz', 500.0, 'modes at or below this frequency are dynamic, the rest '
          'quasi-static (modal)', 'Hz', min=0.0, min_exclusive=True),
    Param('modal_max_modes', 20, 'at most this many dynamic modes (modal)', '', min=1,
          max=500),
    Param('modes_file', '', 'CSV or NPZ of the component\'s elastic modes (modal with '
          'stress_source influence_file)'),
    # -- fatigue ----------------------------------------------------------------------------
    Param('material', 'AISI1040', 'bundled material name or path of a material YAML file'),
    Param('mean_stress', 'goodman', 'mean-stress correction', choices=MEAN_STRESS_METHODS),
    Param('compressive_mean_benefit', False, 'apply the mean-stress formula to compressive '
          'means (false: a compressive mean counts as 0)'),
    Param('sn_extension', 'none', 'S-N curve below the knee: pure Basquin, endurance limit '
          'or Haibach', choices=SN_EXTENSIONS),
    Param('knee_cycles', 1e7, 'cycles N_e at the knee of the S-N curve (sn_extension)',
          'cycles', min=1.0),
    Param('n_ref', 1e6, 'reference cycles of the damage-equivalent amplitude S_eq (the fully '
          'reversed amplitude that, applied n_ref times, does the same damage)', 'cycles',
          min=0.0, min_exclusive=True, max=1e30),
    Param('residue', 'half', 'end-of-stream residue: ASTM half cycles or repeated history '
          '(life in repetitions)', choices=RESIDUE_RULES),
    Param('matrix_bin_width', 1e6, 'range and mean bin width of the rainflow matrices', 'Pa',
          min=0.0, min_exclusive=True),
    Param('spectral_nperseg', 1024, 'Welch segment length for the Dirlik cross-check '
          '(0 disables)', 'samples', min=0),
    Param('speed_kmh', 0.0, 'vehicle speed for the life in km (0: not reported)', 'km/h',
          min=0.0, max=500.0),
    Param('dt', 0.001, 'time step of the mounts/forces stream', 's', min=0.0,
          min_exclusive=True, max=1.0),
    Param('mount_params_file', '', 'params file whose mount_force section describes the '
          'component (node only; empty: the mount_force defaults or the injected section)'),
    Param('publish_stress', False, 'publish the equivalent stress on fatigue/stress'),
    Param('checkpoint_file', '', 'JSON checkpoint of the state (empty: no checkpoint); '
          'restored at start'),
    Param('checkpoint_period', 10.0, 'wall-clock period of the checkpoint', 's', min=0.0,
          min_exclusive=True),
    Param('consumed_life_warn', 0.5, 'damage (consumed life) at which diagnostics WARN', '',
          min=0.0, min_exclusive=True),
    Param('consumed_life_error', 1.0, 'damage (consumed life) at which diagnostics report '
          'ERROR', '', min=0.0, min_exclusive=True),
))

_MAX_GAP_EVENTS = 50


def sn_curve_from_params(fatigue_params: dict) -> SNCurve:
    """The S-N curve (material, mean-stress rule, extension, knee) of a ``fatigue`` section
    (validated with :data:`FATIGUE_SCHEMA`).
    """
    p = FATIGUE_SCHEMA.validate(fatigue_params)
    return SNCurve(load_material(p['material'], param='fatigue.material'), p['mean_stress'],
                   p['sn_extension'], p['knee_cycles'], p['compressive_mean_benefit'])


def damage_channels(probe_names) -> tuple:
    """Channels of a ``fatigue/damage`` block for these probes."""
    out = ['t']
    for p in probe_names:
        out += [f'{p}_damage', f'{p}_damage_provisional', f'{p}_life_h']
    return tuple(out)


def _cap(x: np.ndarray) -> np.ndarray:
    return np.nan_to_num(np.asarray(x, dtype=float), nan=LIFE_CAP_H, posinf=LIFE_CAP_H)


class FatigueStage:
    """Mount forces -> stress -> rainflow -> Miner, block by block.

    Parameters
    ----------
    fatigue_params : dict
        The ``fatigue`` section (validated here with :data:`FATIGUE_SCHEMA`).
    stress_model : fatigue_node.stress.StressModel or a stateful stress model
        Forces (N) -> equivalent stress (Pa) at each probe. A model with ``stateful = True``
        (dynamics: ``get_state``/``set_state``, ``fresh()``, ``check_dt(dt)``) is copied at
        rest with ``fresh()``, advanced block by block, and its state is part of
        :meth:`get_state`.
    duration_hint : float, optional
        Expected record length [s] (informative only; lives use the samples processed).

    Attributes
    ----------
    input_channels : tuple of str
        ``('t', *stress_model.force_channels)``.
    output_channels : tuple of str
        ``t`` then per probe ``<p>_damage``, ``<p>_damage_provisional``, ``<p>_life_h``.
    last_stress_block : Block or None
        Equivalent stress [Pa] of the last processed block (``t``, then one channel per probe).
    stress_model : stress model
        The model this stage advances (for a stateful one, its own fresh copy).
    stateful_stress : bool
        The stress model keeps state (its ``stateful`` attribute).

    Notes
    -----
    :meth:`process` does the streaming work (stress, rainflow, Miner); the end-of-run results
    are :mod:`fatigue_node.summary` (:meth:`summary` delegates) and the state's checks and
    files :mod:`fatigue_node.checkpoint`.
    """

    def __init__(self, fatigue_params: dict, stress_model, duration_hint: Optional[float] = None):
        p = FATIGUE_SCHEMA.validate(fatigue_params)
        if p['consumed_life_warn'] > p['consumed_life_error']:
            raise ParameterError('fatigue.consumed_life_warn',
                                 f'<= consumed_life_error ({p["consumed_life_error"]})',
                                 p['consumed_life_warn'])
        self.params = p
        # A stress model with dynamics keeps state (interfaces: ``stateful``, ``fresh``,
        # ``check_dt``, ``get_state``, ``set_state``): this stage advances its own copy at
        # rest (the caller's object may serve other stages), and its state is in get_state.
        self.stateful_stress = bool(getattr(stress_model, 'stateful', False))
        if self.stateful_stress:
            if hasattr(stress_model, 'fresh'):
                stress_model = stress_model.fresh()
            if hasattr(stress_model, 'check_dt'):
                stress_model.check_dt(p['dt'])         # ParameterError fatigue.dt
        self._checked_stress = self.stateful_stress or isinstance(stress_model, StressModel)
        self.stress_model = stress_model
        self.duration_hint = duration_hint
        self.material = load_material(p['material'], param='fatigue.material')
        self.sn = SNCurve(self.material, p['mean_stress'], p['sn_extension'], p['knee_cycles'],
                          p['compressive_mean_benefit'])
        self.probe_names = tuple(stress_model.probe_names)
        self.input_channels = ('t',) + tuple(stress_model.force_channels)
        self.output_channels = damage_channels(self.probe_names)
        self.dt = p['dt']
        self.miner = MinerDamage(self.probe_names, self.sn, p['matrix_bin_width'])
        self.welch = (StreamingWelch(len(self.probe_names), 1.0 / self.dt,
                                     p['spectral_nperseg'])
                      if p['spectral_nperseg'] else None)
        self.continuity = StreamContinuity(self.dt)
        self.gap_events: List[dict] = []
        self.first_t: Optional[float] = None
        self.last_t: Optional[float] = None
        self._last_stress: Optional[tuple] = None      # (forces block, stress (n, P))
        self._last_stress_block: Optional[Block] = None
        self._provisional: Optional[np.ndarray] = np.zeros(len(self.probe_names))

    # -- streaming --------------------------------------------------------------------------
    @property
    def samples(self) -> int:
        return self.miner.samples

    @property
    def duration_s(self) -> float:
        """Loading time analysed [s]: samples x dt (gaps excluded)."""
        return self.samples * self.dt

    def _check_values_and_steps(self, block: Block) -> None:
        """Finite values and the stream's time step, naming the first culprit (BlockError)."""
        s = block.samples
        if not np.isfinite(s).all():
            row, col = np.argwhere(~np.isfinite(s))[0]
            raise BlockError('data', 'finite values',
                             f'{s[row, col]} in channel {block.channels[col]!r} at sample {row}')
        t = block.t
        if t.size > 1:
            d = t[1:] - t[:-1]
            # One reduction for the common case (t is finite here); the mask names the step.
            if not np.abs(d - self.dt).max() <= DT_RELATIVE_TOLERANCE * self.dt:
                bad = np.abs(d - self.dt) > DT_RELATIVE_TOLERANCE * self.dt
                k = int(np.argmax(bad))
                raise BlockError('data[t]', f"the stream's time step {self.dt!r} s",
                                 f'step {float(d[k]):.9g} s between samples {k} and {k + 1}')

    def _check_block(self, block: Block) -> None:
        """Channels, samples, finite values, time step and overlap (BlockError; no change)."""
        if not isinstance(block, Block):
            raise BlockError('block', 'a msg_tools.blocks.Block', type(block).__name__)
        if block.channels != self.input_channels:
            raise BlockError('channels', ','.join(self.input_channels), ','.join(block.channels))
        if block.n == 0:
            raise BlockError('samples', 'at least one sample', '0')
        self._check_values_and_steps(block)
        t0 = block.t[0]
        nxt = self.continuity.next_index
        if nxt is not None and _scalar_index(t0, self.dt) < nxt:
            raise BlockError('data[t]', f'samples after t={(nxt - 1) * self.dt:.9g} s '
                                        '(already processed)',
                             f'a block starting at t={t0:.9g} s (overlap)')

    def _stress(self, block: Block) -> np.ndarray:
        """Equivalent stress (n, P) [Pa] of a checked forces block (BlockError if not finite).

        A stateful stress model advances by the block; if this raises, its state is put back.
        """
        method, component = self.params['equivalent_stress'], self.params['stress_component']
        saved = self.stress_model.get_state() if self.stateful_stress else None
        try:
            if self._checked_stress:
                # The forces were checked (finite, F channels): no re-check.
                stress = self.stress_model.equivalent_checked(block.values, method, component)
            else:
                stress = self.stress_model.equivalent(block.values, method, component)
            if not np.isfinite(stress).all():
                raise BlockError('stress', 'finite equivalent stress', 'NaN or inf')
        except BaseException:
            if saved is not None:
                self.stress_model.set_state(saved)
            raise
        return stress

    def process(self, forces_block: Block) -> Block:
        """Process one ``mounts/forces`` block: stress, rainflow counting and Miner damage;
        return one ``fatigue/damage`` row.

        Raises
        ------
        BlockError
            Wrong channels, non-finite values, wrong time step, or samples already processed
            (overlap). The state is unchanged when it raises.
        """
        return self._process(forces_block, row=True)

    def advance(self, forces_block: Block) -> None:
        """:meth:`process` without the damage row (an offline run that keeps no rows): the
        same stress, counting and Miner accounting, so the same state and summary, without the
        provisional damage of the residue at every block (:attr:`last_provisional` is then
        computed when asked).
        """
        self._process(forces_block, row=False)

    def _process(self, forces_block: Block, row: bool) -> Optional[Block]:
        self._check_block(forces_block)
        stress = self._stress(forces_block)
        event = self.continuity.check(forces_block)
        if event is not None:
            self.gap_events.append({'kind': event.kind, 'expected_t': event.expected_t,
                                    'actual_t': event.actual_t, 'missing': event.missing})
            del self.gap_events[:-_MAX_GAP_EVENTS]
        if self.first_t is None:
            self.first_t = float(forces_block.t[0])
        self.last_t = float(forces_block.t[-1])
        # finite (n, P): checked above. Closed damage, then the provisional ('half') damage.
        if row:
            closed, prov = self.miner.process_checked_provisional(stress)
        else:
            self.miner.process_checked(stress)
            prov = None
        if self.welch is not None:
            self.welch.process(stress)
        self._provisional = prov
        self._last_stress = (forces_block, stress)
        self._last_stress_block = None
        return self._row(self.last_t, closed, prov) if row else None

    @property
    def last_provisional(self) -> np.ndarray:
        """Damage per probe if the stream ended after the last block, residue as half cycles
        (the last row's provisional damage) [-].
        """
        if self._provisional is None:
            self._provisional = self.miner.provisional('half')
        return self._provisional

    @property
    def last_stress_block(self) -> Optional[Block]:
        """Equivalent stress [Pa] of the last processed block (built when first asked for)."""
        if self._last_stress_block is None and self._last_stress is not None:
            block, stress = self._last_stress
            self._last_stress_block = Block.from_columns(block.t, stress,
                                                         ('t',) + self.probe_names)
        return self._last_stress_block

    def life_hours(self, damage: np.ndarray) -> np.ndarray:
        """Life [h] of damages ``damage`` [-] over the time analysed (inf where 0)."""
        # (T / 3600) / D where D > 0, inf elsewhere (no division by zero done)
        out = np.full(damage.shape, np.inf)
        return np.divide(self.duration_s / 3600.0, damage, out=out, where=damage > 0)

    def _row(self, t: float, closed, prov) -> Block:
        row = np.empty(1 + 3 * len(self.probe_names))
        row[0] = t
        row[1::3] = closed
        row[2::3] = prov
        row[3::3] = self.life_hours(prov)
        # The cap (_cap on each part) only when something is not finite: one check per row.
        if not np.isfinite(row).all():
            row = _cap(row)
        return Block(self.output_channels, row[None, :])

    def finish(self, residue: Optional[str] = None) -> dict:
        """End of stream: close the residues (``'half'`` or ``'repeat'``, default the
        ``residue`` parameter) and return :meth:`summary`.
        """
        residue = self.params['residue'] if residue is None else residue
        self.miner.finish(residue)
        return self.summary()

    @property
    def finished(self) -> bool:
        return self.miner.final is not None

    def final_block(self) -> Block:
        """A ``fatigue/damage`` row with the final damage (after :meth:`finish`)."""
        if not self.finished:
            raise StateError('FatigueStage.final_block: call finish() first')
        d = self.miner.final
        return self._row(self.last_t if self.last_t is not None else 0.0, d, d)

    def current_damage(self) -> np.ndarray:
        """Final damage if finished, else closed + residue by the ``residue`` rule [-]."""
        if self.finished:
            return self.miner.final.copy()
        return self.miner.provisional(self.params['residue'])

    # -- results (fatigue_node.summary) -----------------------------------------------------
    #: Fraction of the stress variance below the band's upper frequency.
    BAND_ENERGY = _summary.BAND_ENERGY

    def summary(self) -> dict:
        """Per-probe damage and life, worst probe, rainflow matrices, counts and gaps
        (:func:`fatigue_node.summary.summary`).

        Before :meth:`finish` the damage is closed + residue closed by the ``residue`` rule
        (what finishing now would give); ``finished`` tells which.
        """
        return _summary.summary(self)

    def current_margins(self) -> dict:
        """The component's margin keys now, from the last row's provisional damage, with the
        ``sn_extrapolation`` flag (:func:`fatigue_node.summary.current_margins`): what
        ``/diagnostics`` publishes.
        """
        return _summary.current_margins(self)

    def quasi_static_check(self) -> dict:
        """Is the first natural frequency far above the stress band?
        (:func:`fatigue_node.summary.quasi_static_check`)
        """
        return _summary.quasi_static_check(self, self.BAND_ENERGY)

    # -- state (checks and files: fatigue_node.checkpoint) ----------------------------------
    def get_state(self) -> dict:
        """The stage's state as JSON data (with the stress model's, when it is stateful)."""
        return {'kind': STATE_KIND, 'version': STATE_VERSION,
                'probe_names': list(self.probe_names),
                'input_channels': list(self.input_channels), 'dt': self.dt,
                'miner': self.miner.get_state(),
                'welch': None if self.welch is None else self.welch.get_state(),
                'continuity': self.continuity.get_state(),
                'gap_events': list(self.gap_events), 'first_t': self.first_t,
                'last_t': self.last_t, 'last_provisional': self.last_provisional.tolist(),
                'stress_model': (to_jsonable(self.stress_model.get_state())
                                 if self.stateful_stress else None)}

    def set_state(self, state: dict) -> None:
        """Restore a state from :meth:`get_state` (StateError if it does not fit this stage:
        :func:`fatigue_node.checkpoint.check_stage_state`).
        """
        check_stage_state(state, self)
        if self.stateful_stress:
            self.stress_model.set_state(from_jsonable(state['stress_model']))
        self.miner.set_state(state['miner'])
        if self.welch is not None:
            self.welch.set_state(state['welch'])
        self.continuity.set_state(state['continuity'])
        self.gap_events = list(state['gap_events'])
        self.first_t = state['first_t']
        self.last_t = state['last_t']
        self._provisional = np.asarray(state['last_provisional'], dtype=float)
