"""Viewer decimation: simulation-time candidates, wall-clock cap."""
import numpy as np

from msg_tools.decimate import ViewerDecimator


class FakeClock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def test_no_cap_publishes_every_candidate():
    d = ViewerDecimator(10, 0.0)
    assert d.rows(np.arange(0, 50)).tolist() == [0, 10, 20, 30, 40]


def test_cap_limits_messages_per_wall_second_newest_first():
    clock = FakeClock()
    d = ViewerDecimator(10, 20.0, burst=10, clock=clock)
    assert d.rows(np.arange(0, 500)).tolist() == list(range(400, 500, 10))   # burst
    clock.t = 0.1                       # 0.1 s of wall time -> 2 tokens
    assert d.rows(np.arange(500, 1000)).tolist() == [480, 490]   # rows of samples 980, 990
    clock.t = 10.0                      # real time: bucket refilled, all candidates pass
    assert len(d.rows(np.arange(1000, 1050))) == 5
