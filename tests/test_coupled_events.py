"""The coupled vehicle + component stage is driven by the road elevations too (issue 14)."""
from __future__ import annotations

import numpy as np
import scipy.signal

from msg_tools.blocks import Block
from suspension_sim.component import component_params_from_dict, static_mount_forces
from suspension_sim.coupled import CoupledStage, reference_coupled_model
from suspension_sim.road import RoadProfileSource
from suspension_sim.vehicle import validate_vehicle_params


def test_coupled_stage_over_a_pothole_equals_the_newton_euler_model_on_elevations():
    """Reference: the independent Newton-Euler coupled model (its rate columns carry the tyre
    damping only, zero here), lsim on the elevations; rates zero.
    """
    src = RoadProfileSource({'input': 'pothole', 'amplitude': 0.03, 'event_length': 0.6,
                             'speed_kmh': 40.0, 'event_track': 'left', 'duration': 3.0})
    S = np.vstack([b.samples for b in iter(src.next_block, None)])
    vp = validate_vehicle_params({})
    mp = {'location': 'corner'}
    stage = CoupledStage(vp, mp, src.dt)
    out = [stage.process(Block(RoadProfileSource.channels, S[i:i + 700])).values
           for i in range(0, S.shape[0], 700)]
    ours = np.vstack(out) - static_mount_forces(stage.component).reshape(-1)
    cp = component_params_from_dict(mp, vp)
    ref = reference_coupled_model(vp, cp)
    names = list(stage.output_channels[1:])
    sel = ref.select_outputs(names)
    assert not np.any(sel.B[:, 4:])                     # undamped tyres: z alone drives it
    u = np.hstack([S[:, 1:5], np.zeros((S.shape[0], 4))])
    _, y, _ = scipy.signal.lsim((sel.A, sel.B, sel.C, sel.D), u, S[:, 0])
    err = np.sqrt(np.mean((ours - y) ** 2)) / np.sqrt(np.mean(y ** 2))
    assert err < 1e-6
    assert np.abs(y).max() > 1.0                         # the pothole loads the mounts (N)
