"""The fatigue stage: mount forces -> equivalent stress -> streaming rainflow -> Miner damage.

:class:`FatigueStage` is the pure code path shared by the ``fatigue`` node, the CLI and offline
replay (``docs/architecture.md``): one ``mounts/forces`` block in, one ``fatigue/damage`` row
out, explicit JSON state for checkpoints. :data:`FATIGUE_SCHEMA` declares the ``fatigue``
parameters (stress keys consumed by :func:`fatigue_node.stress_sources.stress_model_from_params`, and
the fatigue keys used here).
"""
from __future__ import annotations

import math
from typing import List, Optional

import numpy as np

from msg_tools.blocks import DT_RELATIVE_TOLERANCE, Block, StreamContinuity, _scalar_index
from msg_tools.errors import BlockError, ParameterError, StateError
from msg_tools.params import Param, ParamSchema

from . import margins
from .materials import load_material
from .miner import MinerDamage, life_from_damage
from .rainflow import RESIDUE_RULES
from .sn import MEAN_STRESS_METHODS, SN_EXTENSIONS, SNCurve
from .spectral import StreamingWelch, spectral_cross_check, spectral_moments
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

_STATE_KIND = 'fatigue_node.pipeline.FatigueStage'
_STATE_VERSION = 1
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
    stress_model : fatigue_node.stress.StressModel
        Forces (N) -> equivalent stress (Pa) at each probe.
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
    """

    def __init__(self, fatigue_params: dict, stress_model, duration_hint: Optional[float] = None):
        p = FATIGUE_SCHEMA.validate(fatigue_params)
        if p['consumed_life_warn'] > p['consumed_life_error']:
            raise ParameterError('fatigue.consumed_life_warn',
                                 f'<= consumed_life_error ({p["consumed_life_error"]})',
                                 p['consumed_life_warn'])
        self.params = p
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
        self.last_provisional = np.zeros(len(self.probe_names))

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

    def process(self, forces_block: Block) -> Block:
        """Process one ``mounts/forces`` block; return one ``fatigue/damage`` row.

        Raises
        ------
        BlockError
            Wrong channels, non-finite values, wrong time step, or samples already processed
            (overlap). The state is unchanged when it raises.
        """
        block = forces_block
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
        method, component = self.params['equivalent_stress'], self.params['stress_component']
        if isinstance(self.stress_model, StressModel):
            # The forces were checked just above (finite, F channels): no re-check.
            stress = self.stress_model.equivalent_checked(block.values, method, component)
        else:
            stress = self.stress_model.equivalent(block.values, method, component)
        if not np.isfinite(stress).all():
            raise BlockError('stress', 'finite equivalent stress', 'NaN or inf')
        event = self.continuity.check(forces_block)
        if event is not None:
            self.gap_events.append({'kind': event.kind, 'expected_t': event.expected_t,
                                    'actual_t': event.actual_t, 'missing': event.missing})
            del self.gap_events[:-_MAX_GAP_EVENTS]
        if self.first_t is None:
            self.first_t = float(forces_block.t[0])
        self.last_t = float(forces_block.t[-1])
        # finite (n, P): checked above. Closed damage, then the provisional ('half') damage.
        closed, prov = self.miner.process_checked_provisional(stress)
        if self.welch is not None:
            self.welch.process(stress)
        self.last_provisional = prov
        self._last_stress = (forces_block, stress)
        self._last_stress_block = None
        return self._row(self.last_t, closed, prov)

    @property
    def last_stress_block(self) -> Optional[Block]:
        """Equivalent stress [Pa] of the last processed block (built when first asked for)."""
        if self._last_stress_block is None and self._last_stress is not None:
            block, stress = self._last_stress
            self._last_stress_block = Block.from_columns(block.t, stress,
                                                         ('t',) + self.probe_names)
        return self._last_stress_block

    def _life_h(self, damage: np.ndarray) -> np.ndarray:
        # (T / 3600) / D where D > 0, inf elsewhere (no division by zero done)
        out = np.full(damage.shape, np.inf)
        return np.divide(self.duration_s / 3600.0, damage, out=out, where=damage > 0)

    def _row(self, t: float, closed, prov) -> Block:
        row = np.empty(1 + 3 * len(self.probe_names))
        row[0] = t
        row[1::3] = closed
        row[2::3] = prov
        row[3::3] = self._life_h(prov)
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

    # -- results ----------------------------------------------------------------------------
    def summary(self) -> dict:
        """Per-probe damage and life, worst probe, rainflow matrices, counts and gaps.

        Before :meth:`finish` the damage is closed + residue closed by the ``residue`` rule
        (what finishing now would give); ``finished`` tells which.
        """
        names = self.probe_names
        D = self.current_damage()
        T = self.duration_s
        speed = self.params['speed_kmh']
        probes = {}
        for i, p in enumerate(names):
            life = life_from_damage(D[i], T, speed)
            probes[p] = {'damage': float(D[i]), 'damage_closed': float(self.miner.closed[i]),
                         'damage_provisional_half': float(self.last_provisional[i])
                         if not self.finished else float(D[i]),
                         'full_cycles': float(self.miner.full_cycles[i]),
                         'half_cycles': float(self.miner.half_cycles[i]), **life}
        worst = int(np.argmax(D)) if len(D) else 0
        worst_life = life_from_damage(D[worst], T, speed)
        spectral = self._spectral(D)
        for p in names:
            probes[p].update(spectral.get(p, {}))
        res = self.params['residue'] if not self.finished else self.miner.residue_rule
        smax = self.miner.max_amplitude(res)
        for i, p in enumerate(names):
            probes[p].update(self._margins(D[i], smax[i], probes[p]['life_hours']))
        component = self._margins(D[worst], float(smax.max()) if len(smax) else 0.0,
                                  worst_life['life_hours'])
        return {
            'finished': self.finished,
            'residue': res,
            'material': self.material.name,
            'mean_stress': self.params['mean_stress'],
            'equivalent_stress': self.params['equivalent_stress'],
            'probes': probes,
            'worst_probe': names[worst],
            'damage': float(D[worst]),
            'min_life_hours': worst_life['life_hours'],
            'min_life_repetitions': worst_life['life_repetitions'],
            'min_life_km': worst_life['life_km'],
            'static_failure': [p for i, p in enumerate(names) if math.isinf(D[i])],
            'duration_s': T,
            'samples': self.samples,
            'blocks': self.continuity.blocks,
            'first_t': self.first_t,
            'last_t': self.last_t,
            'gaps': {'count': self.continuity.gaps,
                     'missing_samples': self.continuity.missing_samples,
                     'events': list(self.gap_events)},
            'gap_flag': self.continuity.gaps > 0,
            'rainflow_matrices': {p: self.miner.matrix(i, None if self.finished else res)
                                  .to_dict() for i, p in enumerate(names)},
            'quasi_static_check': self.quasi_static_check(),
            **component,
            'validity': {'sn_extrapolation': margins.sn_extrapolation_flag(
                self.sn, component['max_amplitude_mpa'] * 1e6)},
        }

    def current_margins(self) -> dict:
        """The component's margin keys now (as in :meth:`summary`) from the provisional
        damage of the last row (closed + residue as half cycles; the final damage once
        finished), with the ``sn_extrapolation`` flag: what ``/diagnostics`` publishes.
        """
        D = self.miner.final if self.finished else self.last_provisional
        smax = self.miner.max_amplitude('half')
        worst = int(np.argmax(D))
        life = float(self._life_h(np.asarray(D[worst:worst + 1], dtype=float))[0])
        out = self._margins(float(D[worst]), float(smax.max()), life)
        out['sn_extrapolation'] = margins.sn_extrapolation_flag(self.sn, float(smax.max()))
        return out

    def _margins(self, damage: float, max_amplitude: float, life_hours: float) -> dict:
        """The margin keys of a probe or the component (:mod:`fatigue_node.margins`)."""
        sn = self.sn
        n_ref = self.params['n_ref']
        knee = sn.knee_amplitude
        return {'equivalent_amplitude_mpa':
                margins.equivalent_amplitude_of_damage(sn, damage, n_ref) / 1e6,
                'n_ref': n_ref, 'max_amplitude_mpa': float(max_amplitude) / 1e6,
                'knee_amplitude_mpa': knee / 1e6,
                'margin': margins.margin_of(knee, max_amplitude),
                'verdict': margins.verdict(sn, damage, max_amplitude, life_hours),
                'sn_extrapolated': margins.sn_extrapolated(sn, max_amplitude)}

    #: Fraction of the stress variance below the band's upper frequency.
    BAND_ENERGY = 0.99

    def quasi_static_check(self) -> dict:
        """Is the component's first natural frequency far above the stress band?

        ``sigma = H F`` (quasi-static superposition) ignores the component's own dynamics; it
        holds when the first elastic natural frequency is at least 3x the upper frequency of
        the loading. The band's upper frequency is measured on the stress itself: the frequency
        below which 99 % of the (Welch) stress variance lies, the largest over the probes.
        Returns ``natural_frequency_hz``, ``stress_band_upper_hz`` and ``warning`` (None when
        the assumption holds).
        """
        from .plate_fe import natural_frequency_warning
        f1 = getattr(self.stress_model, 'natural_frequency_hz', None)
        band = None
        if self.welch is not None and self.welch.psd() is not None:
            f = self.welch.frequencies
            G = self.welch.psd()[1:]               # without the static mean (0 Hz)
            cum = np.cumsum(G, axis=0)
            total = cum[-1]
            ok = total > 0
            if ok.any():
                idx = np.argmax(cum[:, ok] >= self.BAND_ENERGY * total[ok], axis=0)
                band = float(f[1:][idx].max())
        warning = None if band is None else natural_frequency_warning(f1, band)
        return {'natural_frequency_hz': f1, 'stress_band_upper_hz': band, 'warning': warning}

    def _spectral(self, D) -> dict:
        if self.welch is None or self.welch.psd() is None:
            return {}
        f = self.welch.frequencies
        G = self.welch.psd()
        mean = self.welch.mean()
        T = self.duration_s
        out = {}
        M = spectral_moments(f, G)                 # every probe at once
        for i, p in enumerate(self.probe_names):
            m = {j: float(M[j][i]) for j in M}
            # a constant stress or an undefined Dirlik fit: a note, not an exception
            sc = spectral_cross_check(f, G[:, i], T, self.material, mean[i], moments=m,
                                      compressive_mean_benefit=self.sn.compressive_mean_benefit)
            dd = sc['dirlik_damage']
            out[p] = {**sc, 'static_mean_pa': float(mean[i]),
                      'rainflow_to_dirlik': float(D[i] / dd) if dd else None}
        return out

    # -- state ------------------------------------------------------------------------------
    def get_state(self) -> dict:
        return {'kind': _STATE_KIND, 'version': _STATE_VERSION,
                'probe_names': list(self.probe_names),
                'input_channels': list(self.input_channels), 'dt': self.dt,
                'miner': self.miner.get_state(),
                'welch': None if self.welch is None else self.welch.get_state(),
                'continuity': self.continuity.get_state(),
                'gap_events': list(self.gap_events), 'first_t': self.first_t,
                'last_t': self.last_t, 'last_provisional': self.last_provisional.tolist()}

    def set_state(self, state: dict) -> None:
        if not isinstance(state, dict) or state.get('kind') != _STATE_KIND:
            raise StateError('FatigueStage.set_state: not a fatigue stage state')
        if state.get('version') != _STATE_VERSION:
            raise StateError(f'FatigueStage.set_state: version {state.get("version")!r}, '
                             f'expected {_STATE_VERSION}')
        if tuple(state['probe_names']) != self.probe_names or \
                tuple(state['input_channels']) != self.input_channels:
            raise StateError('FatigueStage.set_state: the state is for other probes or force '
                             'channels')
        if state['dt'] != self.dt:
            raise StateError(f'FatigueStage.set_state: state dt {state["dt"]} s differs from '
                             f'{self.dt} s')
        if (state['welch'] is None) != (self.welch is None):
            raise StateError('FatigueStage.set_state: spectral_nperseg differs from the state')
        self.miner.set_state(state['miner'])
        if self.welch is not None:
            self.welch.set_state(state['welch'])
        self.continuity.set_state(state['continuity'])
        self.gap_events = list(state['gap_events'])
        self.first_t = state['first_t']
        self.last_t = state['last_t']
        self.last_provisional = np.asarray(state['last_provisional'], dtype=float)
