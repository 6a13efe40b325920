"""Bag log times on the simulation clock (pure; what the ``recorder`` stamps each message with).

``ros2 bag record --use-sim-time`` stamps each message with the ROS clock driven by ``/clock``.
The pipeline knows better: every block carries its samples' simulation times, so

* a ``std_msgs/Float64MultiArray`` block is logged at the simulation time of its **last**
  sample (the time at which the block is complete; the road source publishes ``/clock`` with
  that same time right after the block);
* ``/clock`` (``rosgraph_msgs/Clock``) at its own time; ``nav_msgs/Odometry`` and
  ``geometry_msgs/WrenchStamped`` (viewer topics, stamped with simulation time) at their
  header stamp;
* every other message (``/diagnostics``, ...) at the latest simulation time the recorder has
  seen when it arrives (from ``/clock`` or from a block), 0 before any.

Log times are made **strictly increasing per topic**: a message whose simulation time is not
after its topic's previous log time gets that log time + 1 ns (diagnostics of several nodes at
one simulation time, a block repeated). So the order of a topic's messages in log time is the
order they were received, and a reader sorting by log time (``read_bag``, offline replay, the
``replay`` node) gets them in that order.
"""
from __future__ import annotations

import struct
from typing import Dict, Optional

import numpy as np

from .cdr import decode_float64_multi_array
from .errors import BlockError

__all__ = ['SimClockStamper', 'block_end_time_ns', 'stamp_time_ns', 'STAMPED_TYPES',
           'BLOCK_TYPE']

BLOCK_TYPE = 'std_msgs/msg/Float64MultiArray'
#: Types whose CDR starts with a builtin_interfaces/Time holding the simulation time: Clock
#: itself, and the viewer messages (whose std_msgs/Header starts with the stamp).
STAMPED_TYPES = frozenset({'rosgraph_msgs/msg/Clock', 'nav_msgs/msg/Odometry',
                           'geometry_msgs/msg/WrenchStamped'})
_TIME = {b'\x00\x01': struct.Struct('<iI'), b'\x00\x00': struct.Struct('>iI')}


def block_end_time_ns(raw: bytes) -> Optional[int]:
    """Simulation time [ns] of the last sample of a block's CDR bytes; None if it does not
    decode as a block with at least one sample.
    """
    try:
        msg = decode_float64_multi_array(raw)
    except BlockError:
        return None
    dims = msg.layout.dim
    if len(dims) != 2 or dims[0].size < 1 or dims[1].size < 1 or \
            msg.data.size < dims[0].size * dims[1].size:
        return None
    t = float(msg.data[(dims[0].size - 1) * dims[1].size])
    if not (t == t and abs(t) < 9e9):            # NaN or beyond int64 nanoseconds
        return None
    return int(round(t * 1e9))


def stamp_time_ns(raw: bytes) -> Optional[int]:
    """The leading ``builtin_interfaces/Time`` of a message's CDR bytes [ns]; None if short."""
    fmt = _TIME.get(bytes(raw[:2]))
    if fmt is None or len(raw) < 4 + fmt.size:
        return None
    sec, nanosec = fmt.unpack_from(raw, 4)
    return sec * 1_000_000_000 + nanosec


class SimClockStamper:
    """Assign log times [ns] on the simulation clock, strictly increasing per topic.

    ``now_ns`` is the latest simulation time seen (0 before any).
    """

    def __init__(self) -> None:
        self.now_ns = 0
        self._last: Dict[str, int] = {}

    def sim_time_ns(self, type_name: Optional[str], raw: bytes) -> Optional[int]:
        """The simulation time a message carries itself (see the module docstring), or None."""
        if type_name == BLOCK_TYPE:
            return block_end_time_ns(raw)
        if type_name in STAMPED_TYPES:
            return stamp_time_ns(raw)
        return None

    def log_time(self, topic: str, sim_ns: Optional[int] = None) -> int:
        """The log time of the next message on ``topic`` whose own simulation time is
        ``sim_ns`` (None: the message has none; the latest simulation time seen is used).
        """
        return int(self.log_times(topic, [self.now_ns if sim_ns is None else sim_ns])[0])

    def log_times(self, topic: str, sim_ns: np.ndarray) -> np.ndarray:
        """:meth:`log_time` of successive messages on ``topic`` with simulation times
        ``sim_ns`` (int64 [ns], one call for many; the same values as calling it in turn).
        """
        sim_ns = np.asarray(sim_ns, dtype=np.int64)
        if sim_ns.size == 0:
            return sim_ns
        self.now_ns = max(self.now_ns, int(sim_ns.max()))
        # out[i] = max(sim[i], out[i-1] + 1): out[i] - i is the running max of sim[k] - k.
        k = np.arange(sim_ns.size, dtype=np.int64)
        floor = sim_ns - k
        last = self._last.get(topic)
        if last is not None:
            floor[0] = max(floor[0], last + 1)
        out = np.maximum.accumulate(floor) + k
        self._last[topic] = int(out[-1])
        return out

    def stamp(self, topic: str, type_name: Optional[str], raw: bytes) -> int:
        """:meth:`log_time` of a received message from its own simulation time."""
        return self.log_time(topic, self.sim_time_ns(type_name, raw))
