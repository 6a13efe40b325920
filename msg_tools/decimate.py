"""Viewer-topic decimation: by simulation time, capped by a wall-clock rate (pure).

Viewer topics (``nav_msgs/Odometry``, ``geometry_msgs/WrenchStamped`` per mount) carry one
sample per message, and rclpy pays about 200 us per message: at 100x real time a fixed
simulation-time decimation would flood the graph with messages nobody can look at. So a
sample is a candidate every ``decimation`` samples (simulation time), and candidates are
published only while a token bucket filled at ``max_rate_hz`` of wall time allows, newest
first. At real time (``real_time_factor`` 1) the cap is not reached and viewers see every
candidate; as fast as possible they see about ``max_rate_hz`` messages per wall second.
Pipeline topics are never decimated.
"""
from __future__ import annotations

import time
from typing import Callable

import numpy as np

__all__ = ['ViewerDecimator']


class ViewerDecimator:
    """Pick the rows of a block to publish on a viewer topic.

    Parameters
    ----------
    decimation : int
        A sample is a candidate when its sample index is a multiple of this.
    max_rate_hz : float
        Most messages per wall second (0 = no cap).
    burst : int
        Most messages published for one block (and the bucket's capacity).
    clock : callable
        Monotonic wall time [s].
    """

    def __init__(self, decimation: int, max_rate_hz: float, burst: int = 10,
                 clock: Callable[[], float] = time.monotonic):
        self.decimation = int(decimation)
        self.max_rate_hz = float(max_rate_hz)
        self.burst = int(burst)
        self.clock = clock
        self._tokens = float(burst)
        self._last = None

    def rows(self, sample_indices: np.ndarray) -> np.ndarray:
        """Indices (into the block) of the rows to publish, oldest first."""
        cand = np.nonzero(np.asarray(sample_indices) % self.decimation == 0)[0]
        if self.max_rate_hz <= 0 or cand.size == 0:
            return cand
        now = self.clock()
        if self._last is not None:
            self._tokens = min(self.burst, self._tokens + (now - self._last) * self.max_rate_hz)
        self._last = now
        n = int(min(self._tokens, cand.size))
        self._tokens -= n
        return cand[cand.size - n:] if n else cand[:0]
