"""The pipeline without DDS: the same stages the nodes run, chained in one loop (pure).

``road -> VehicleStage -> MountForceStage -> FatigueStage``. The nodes call exactly these
stages' ``process`` on the blocks they receive, so offline replay of a recorded stream (which
holds the blocks exactly as they were published) reproduces the live run's numbers bit for bit,
and a study can re-run the mounts + fatigue part on one recorded or simulated body motion.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Dict, Iterable, Iterator, List, Optional

from msg_tools.blocks import Block, StreamContinuity
from msg_tools.errors import ParameterError

__all__ = ['START_POINTS', 'TOPIC_OF', 'OfflinePipeline', 'PipelineResult']

#: Where a replay may start, and the recorded topic that feeds it.
START_POINTS = ('road', 'body_motion', 'mount_forces')
TOPIC_OF = {'road': '/road/profile', 'body_motion': '/vehicle/body_motion',
            'mount_forces': '/mounts/forces'}


@dataclass
class PipelineResult:
    """What a run produced: the fatigue summary and, optionally, the intermediate streams."""

    summary: dict
    blocks: Dict[str, List[Block]] = field(default_factory=dict)


class OfflinePipeline:
    """Chain the stages from ``start`` to the fatigue stage.

    Parameters
    ----------
    params : suspension_fatigue.config.PipelineParams
    start : {'road', 'body_motion', 'mount_forces'}
        The stream fed to :meth:`feed`.
    keep : iterable of str
        Stream names to keep in memory (``'road'``, ``'body_motion'``, ``'state'``,
        ``'mount_forces'``, ``'stress'``, ``'damage'``) for reports and studies.
    stress_model : fatigue_node.stress.StressModel, optional
        Reuse a stress model already built for these component parameters (studies).
    """

    def __init__(self, params, start: str = 'road', keep: Iterable[str] = (),
                 stress_model=None):
        if start not in START_POINTS:
            raise ParameterError('--from', 'one of ' + ', '.join(START_POINTS), start)
        # BLAS runs with the process's thread setting: one thread in the command line and in
        # every node process (msg_tools/blas.py), so a replay matches the live run bit for bit
        # (docs/architecture.md: what the thread count changes).
        self._build(params, start, keep, stress_model)

    def _build(self, params, start, keep, stress_model):
        from fatigue_node.pipeline import FatigueStage
        from fatigue_node.stress_sources import stress_model_from_params
        from suspension_sim.mounts_stage import MountForceStage
        from suspension_sim.vehicle import VehicleStage

        self.params = params
        self.start = start
        self.keep = set(keep)
        dt = params.dt
        self.dt = dt
        self.vehicle = VehicleStage(params['vehicle_sim'], dt) if start == 'road' else None
        self.mounts = (MountForceStage(params['mount_force'], dt, params['vehicle_sim'])
                       if start in ('road', 'body_motion') else None)
        if stress_model is None:
            stress_model = stress_model_from_params(params['fatigue'], params['mount_force'])
        self.stress_model = stress_model
        duration = params['road_profile'].get('duration') or None
        self.fatigue = FatigueStage(params['fatigue'], stress_model, duration_hint=duration)
        self.continuity = StreamContinuity(dt)
        self.blocks: Dict[str, List[Block]] = {k: [] for k in self.keep}
        self.samples = 0
        self.t_last: Optional[float] = None

    def _keep(self, name: str, block: Block) -> None:
        if name in self.keep:
            self.blocks[name].append(block)

    def _upstream(self, block: Block) -> Block:
        """The stages before the fatigue stage: the ``mounts/forces`` block of ``block``."""
        self.continuity.check(block)
        self.samples += block.n
        self.t_last = float(block.t[-1])
        if self.start == 'road':
            self._keep('road', block)
            if 'state' in self.keep:
                block, state = self.vehicle.process_with_state(block)
                self._keep('state', state)
            else:
                block = self.vehicle.process(block)
        if self.start in ('road', 'body_motion'):
            self._keep('body_motion', block)
            block = self.mounts.process(block)
        return block

    def _downstream(self, forces: Block, row: bool = True) -> Optional[Block]:
        self._keep('mount_forces', forces)
        if not row:
            # no damage row wanted: the same state without the row's provisional damage
            # (FatigueStage.advance)
            self.fatigue.advance(forces)
            damage = None
        else:
            damage = self.fatigue.process(forces)
            self._keep('damage', damage)
        if 'stress' in self.keep and self.fatigue.last_stress_block is not None:
            self.blocks['stress'].append(self.fatigue.last_stress_block)
        return damage

    def feed(self, block: Block, row: bool = True) -> Optional[Block]:
        """Process one block of the ``start`` stream; return the damage block (``row``), or
        None without making it (the same state: :meth:`FatigueStage.advance`).
        """
        return self._downstream(self._upstream(block), row=row)

    def run(self, blocks: Iterable[Block],
            progress: Optional[Callable[[float], None]] = None) -> PipelineResult:
        """Feed every block, finish the fatigue stage and return the result.

        Each block goes through the stages as a node would process it: the same operations on
        the same blocks, so the same numbers; the damage rows (the node's ``fatigue/damage``
        messages) are made only when ``'damage'`` is kept (:meth:`FatigueStage.advance`
        otherwise: the same state and summary).
        """
        rows = 'damage' in self.keep
        for block in blocks:
            self.feed(block, row=rows)
            if progress is not None:
                progress(float(block.t[-1]))
        return self.finish()

    def finish(self) -> PipelineResult:
        residue = self.params['fatigue'].get('residue', 'half')
        summary = self.fatigue.finish(residue=residue)
        add_upstream_validity(summary, self.vehicle, self.mounts)
        summary.setdefault('stream', {})
        summary['stream'].update({
            'start': self.start, 'samples': self.samples, 'blocks': self.continuity.blocks,
            'gaps': self.continuity.gaps, 'missing_samples': self.continuity.missing_samples,
            'overlaps': self.continuity.overlaps,
        })
        return PipelineResult(summary, self.blocks)


def add_upstream_validity(summary: dict, vehicle=None, mounts=None) -> dict:
    """Add the upstream stages' validity checks to a fatigue summary (in place; returned).

    One function for offline runs and the node graph, so both summaries carry the same flags.

    Parameters
    ----------
    summary : dict
        A :meth:`fatigue_node.pipeline.FatigueStage.finish` summary.
    vehicle : suspension_sim.vehicle.VehicleStage, optional
        Adds ``tyre_pull_fraction`` ({corner: fraction of samples}) and
        ``validity['tyre_pull']``: the fraction of time each linear tyre would pull
        (docs/vehicle.md).
    mounts : suspension_sim.mounts_stage.MountForceStage, optional
        Adds ``validity['mount_deflection']`` (against ``mount_force.mount_max_deflection``).
    """
    if vehicle is not None:
        summary['tyre_pull_fraction'] = vehicle.tyre_pull_fraction()
        summary.setdefault('validity', {})['tyre_pull'] = vehicle.tyre_pull_flag()
        report = vehicle.nonlinear_report()         # None for the linear model
        if report is not None:
            summary['vehicle_nonlinear'] = report
    if mounts is not None:
        summary.setdefault('validity', {})['mount_deflection'] = mounts.deflection_check()
    return summary


def road_blocks(params) -> Iterator[Block]:
    """The road source's blocks for ``params['road_profile']`` until its duration ends."""
    from suspension_sim.road import RoadProfileSource
    source = RoadProfileSource(params['road_profile'])
    while True:
        block = source.next_block()
        if block is None:
            return
        yield block
