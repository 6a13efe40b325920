"""Shared helpers of the vehicle tests: a road as samples, a vehicle stage run over it in
blocks, relative rms (tests/test_nonlinear_vehicle.py, tests/test_nonlinear_tables.py).
"""
from __future__ import annotations

import numpy as np

from msg_tools.blocks import Block
from suspension_sim.road import RoadProfileSource
from suspension_sim.vehicle import VehicleStage

#: Sample step [s] and the road channels of the runs.
DT = 1e-3
CH = RoadProfileSource.channels


def road_samples(road: dict, duration: float) -> np.ndarray:
    """The ``road_profile`` section ``road`` over ``duration`` [s] as one (n, c) array."""
    src = RoadProfileSource(dict(road, duration=duration))
    return np.vstack([b.samples for b in iter(src.next_block, None)])


def run_vehicle(samples, vehicle, cut=1000):
    """``(stage, body (n, .), states (n, .))`` of a vehicle stage fed ``samples`` in blocks
    of ``cut`` samples (the time column dropped from the outputs).
    """
    stage = VehicleStage(vehicle, DT)
    body, state = [], []
    for i in range(0, samples.shape[0], cut):
        b, s = stage.process_with_state(Block(CH, samples[i:i + cut]))
        body.append(b.samples[:, 1:])
        state.append(s.samples[:, 1:])
    return stage, np.vstack(body), np.vstack(state)


def rel_rms(a, b) -> float:
    """rms(a - b) / rms(b)."""
    return float(np.sqrt(np.mean((a - b) ** 2)) / np.sqrt(np.mean(b ** 2)))
