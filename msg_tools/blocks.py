"""Signal blocks: uniformly sampled multichannel signals carried as ``std_msgs/Float64MultiArray``.

Convention (see ``docs/architecture.md``)
-----------------------------------------
* ``layout.dim[0]``: label ``sample``, size ``n`` (rows), stride ``n * c``.
* ``layout.dim[1]``: label = the comma-separated channel names, size ``c``, stride ``c``.
* ``data``: row-major ``n x c`` float64.
* channel 0 is always ``t``, the simulation time in s. Times are ``k * dt`` for integer sample
  indices ``k`` (never accumulated), so a stream's samples can be indexed exactly.

This module never imports rclpy; the message class is imported lazily so that the pure
:class:`Block` works without a ROS installation. :func:`from_block` accepts any object shaped like
a ``Float64MultiArray`` (an rclpy message or a message decoded from MCAP by ``mcap_ros2``).
"""
from __future__ import annotations

import array
import math
from dataclasses import dataclass
from typing import Callable, Iterable, Optional, Sequence

import numpy as np

from .errors import BlockError

__all__ = [
    'Block', 'BlockError', 'to_block', 'from_block', 'StreamContinuity', 'ContinuityEvent',
    'DT_RELATIVE_TOLERANCE', 'sample_index',
]

#: Relative tolerance on a time step: |t[k+1] - t[k] - dt| <= DT_RELATIVE_TOLERANCE * dt.
#: Times are ``k * dt`` in float64; their differences deviate from dt by a few ulps of t, so
#: 1e-6 is loose enough for t up to ~1e9 samples and tight enough to catch any real mismatch.
DT_RELATIVE_TOLERANCE = 1e-6

SAMPLE_LABEL = 'sample'


def sample_index(t, dt: float):
    """Integer sample index ``round(t / dt)`` of time(s) ``t`` [s] on a grid of step ``dt`` [s]."""
    return np.rint(np.asarray(t, dtype=float) / dt).astype(np.int64)


def _scalar_index(t, dt: float) -> int:
    """``int(sample_index(t, dt))`` for one time, in plain Python floats (``round`` rounds
    half to even like ``np.rint``); numpy only for a non-finite ratio.
    """
    x = float(t) / dt
    if math.isfinite(x):
        return int(round(x))
    return int(sample_index(t, dt))


@dataclass(frozen=True)
class Block:
    """A block of ``n`` samples of ``c`` channels; column 0 is time ``t`` [s].

    Parameters
    ----------
    channels : tuple of str
        Channel names, ``channels[0] == 't'``.
    samples : ndarray, shape (n, c)
        float64 samples, row-major.
    """

    channels: tuple
    samples: np.ndarray

    def __post_init__(self):
        channels = tuple(self.channels)
        object.__setattr__(self, 'channels', channels)
        samples = np.asarray(self.samples, dtype=np.float64)
        if samples.ndim != 2:
            raise BlockError('samples', 'a 2-D array (n, c)', f'{samples.ndim}-D array')
        if samples.shape[1] != len(channels):
            raise BlockError('samples', f'{len(channels)} columns (one per channel)',
                             f'{samples.shape[1]} columns')
        if not channels or channels[0] != 't':
            raise BlockError('channels', "channel 0 named 't'",
                             repr(channels[0]) if channels else 'no channels')
        object.__setattr__(self, 'samples', samples)

    @property
    def n(self) -> int:
        """Number of samples."""
        return self.samples.shape[0]

    @property
    def t(self) -> np.ndarray:
        """Times [s], shape (n,)."""
        return self.samples[:, 0]

    @property
    def values(self) -> np.ndarray:
        """All channels but ``t``, shape (n, c - 1)."""
        return self.samples[:, 1:]

    def column(self, name: str) -> np.ndarray:
        """One channel by name."""
        try:
            return self.samples[:, self.channels.index(name)]
        except ValueError:
            raise BlockError('channels', f'a channel named {name!r}',
                             ','.join(self.channels)) from None

    def columns(self, names: Sequence[str]) -> np.ndarray:
        """Several channels by name, shape (n, len(names))."""
        idx = []
        for name in names:
            if name not in self.channels:
                raise BlockError('channels', f'a channel named {name!r}', ','.join(self.channels))
            idx.append(self.channels.index(name))
        return self.samples[:, idx]

    @classmethod
    def from_columns(cls, t, values, channels: Sequence[str]) -> 'Block':
        """Build from time ``t`` (n,) and ``values`` (n, c-1); ``channels`` includes ``'t'``."""
        t = np.asarray(t, dtype=np.float64).reshape(-1, 1)
        values = np.asarray(values, dtype=np.float64)
        if values.ndim == 1:
            values = values.reshape(-1, 1)
        return cls(tuple(channels), np.hstack([t, values]))

    @classmethod
    def concatenate(cls, blocks: Iterable['Block']) -> 'Block':
        """Concatenate blocks of the same channels along time."""
        blocks = list(blocks)
        if not blocks:
            raise BlockError('blocks', 'at least one block', 'none')
        channels = blocks[0].channels
        for b in blocks[1:]:
            if b.channels != channels:
                raise BlockError('channels', ','.join(channels), ','.join(b.channels))
        return cls(channels, np.vstack([b.samples for b in blocks]))


def _float64_multi_array():
    # Imported lazily: msg_tools stays usable (offline replay of decoded MCAP) without ROS.
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension
    return Float64MultiArray, MultiArrayDimension


def _plain(x) -> str:
    """A number in an error message as plain text (``0.0015``, ``nan``; never
    ``np.float64(...)``), with 9 significant digits: enough to show why a step missed the
    1e-6 relative tolerance. Anything else as its ``repr``.
    """
    if isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, bool):
        return f'{float(x):.9g}'
    return repr(x)


def _validate_samples(samples: np.ndarray, channels: tuple, dt: Optional[float],
                      where: str) -> None:
    if samples.shape[0] == 0:
        raise BlockError(f'{where}dim[0].size', 'at least one sample', '0')
    if not np.isfinite(samples).all():
        finite = np.isfinite(samples)
        row, col = np.argwhere(~finite)[0]
        raise BlockError(f'{where}data', 'finite values',
                         f'{_plain(samples[row, col])} in channel {channels[col]!r} at sample '
                         f'{row}')
    t = samples[:, 0]
    if t.shape[0] > 1:
        d = t[1:] - t[:-1]
        ref = d[0] if dt is None else dt
        # One test for the common case: every step within the tolerance of a positive ref
        # implies strictly increasing time. The detailed checks below name what is wrong.
        if ref > 0 and np.abs(d - ref).max() <= DT_RELATIVE_TOLERANCE * ref:
            return
        if not (d > 0).all():
            k = int(np.argmax(~(d > 0)))
            raise BlockError(f'{where}data[t]', 'strictly increasing time',
                             f't[{k}]={_plain(t[k])} then t[{k + 1}]={_plain(t[k + 1])}')
        ref = d[0] if dt is None else dt
        bad = np.abs(d - ref) > DT_RELATIVE_TOLERANCE * ref
        if bad.any():
            k = int(np.argmax(bad))
            what = f"the stream's time step {_plain(ref)} s" if dt is not None else \
                f'a uniform time step ({_plain(ref)} s from the first two samples)'
            raise BlockError(f'{where}data[t]', what,
                             f'step {_plain(d[k])} s between samples {k} and {k + 1}')


def to_block(samples, channels: Sequence[str], dt: Optional[float] = None):
    """Pack samples into a ``std_msgs/Float64MultiArray`` signal block.

    Parameters
    ----------
    samples : array_like, shape (n, c) or Block
        Row-major samples; column 0 is time [s]. A :class:`Block` may be passed with
        ``channels=None``.
    channels : sequence of str
        Channel names; ``channels[0] == 't'``. No name may contain a comma.
    dt : float, optional
        The stream's time step [s]; when given, the block's steps must match it.

    Returns
    -------
    std_msgs.msg.Float64MultiArray

    Raises
    ------
    BlockError
        On a bad channel list, shape, non-finite value, non-increasing time or a step mismatch.
    """
    if isinstance(samples, Block):
        channels = samples.channels if channels is None else tuple(channels)
        samples = samples.samples
    channels = tuple(channels)
    for name in channels:
        if not isinstance(name, str) or not name or ',' in name or name != name.strip():
            raise BlockError('channels', 'non-empty names without commas or blanks', repr(name))
    if len(set(channels)) != len(channels):
        raise BlockError('channels', 'unique names', ','.join(channels))
    block = Block(channels, samples)      # shape and 't' checks
    arr = np.ascontiguousarray(block.samples, dtype=np.float64)
    _validate_samples(arr, channels, dt, '')
    Float64MultiArray, MultiArrayDimension = _float64_multi_array()
    n, c = arr.shape
    msg = Float64MultiArray()
    msg.layout.dim = [
        MultiArrayDimension(label=SAMPLE_LABEL, size=n, stride=n * c),
        MultiArrayDimension(label=','.join(channels), size=c, stride=c),
    ]
    msg.layout.data_offset = 0
    data = array.array('d')
    data.frombytes(arr.tobytes())     # C-speed copy; the message setter accepts array('d') as is
    msg.data = data
    return msg


def from_block(msg, expected_channels: Optional[Sequence[str]] = None,
               dt: Optional[float] = None, *, copy: bool = True,
               quick_check: Optional[Callable[[np.ndarray, Optional[float]], bool]] = None
               ) -> Block:
    """Unpack and validate a signal block.

    Parameters
    ----------
    msg : std_msgs.msg.Float64MultiArray or an object of the same shape
    expected_channels : sequence of str, optional
        The channel names the consumer requires, in order (``'t'`` first).
    dt : float, optional
        The stream's time step [s].
    copy : bool
        True: the samples are copied out of ``msg.data``. False: the caller hands ``msg.data``
        over (nothing else may use its buffer afterwards); when it is already an aligned,
        writable, native float64 array it becomes the block's samples without a copy.
    quick_check : callable, optional
        ``quick_check(samples, dt) -> bool``: a faster test of the same rules (finite values,
        uniform time step within ``DT_RELATIVE_TOLERANCE``); True accepts the block, False
        runs the full validation, which raises the usual :class:`BlockError` (so a quick check
        may only say True for a block the full validation accepts).

    Returns
    -------
    Block

    Raises
    ------
    BlockError
        Naming the field (``layout.dim[1].label``, ``data``, ...) and what was expected.
    """
    layout = getattr(msg, 'layout', None)
    dims = list(getattr(layout, 'dim', None) or [])
    if len(dims) != 2:
        raise BlockError('layout.dim', '2 dimensions (sample, channels)', f'{len(dims)}')
    if dims[0].label != SAMPLE_LABEL:
        raise BlockError('layout.dim[0].label', repr(SAMPLE_LABEL), repr(dims[0].label))
    channels = tuple(dims[1].label.split(',')) if dims[1].label else ()
    if not channels or channels[0] != 't':
        raise BlockError('layout.dim[1].label', "channel names starting with 't'",
                         repr(dims[1].label))
    if expected_channels is not None and tuple(expected_channels) != channels:
        raise BlockError('layout.dim[1].label', ','.join(expected_channels), dims[1].label)
    n, c = int(dims[0].size), int(dims[1].size)
    if c != len(channels):
        raise BlockError('layout.dim[1].size', f'{len(channels)} (the number of channel names)',
                         str(c))
    if getattr(layout, 'data_offset', 0):
        raise BlockError('layout.data_offset', '0', str(layout.data_offset))
    data = msg.data
    if isinstance(data, (array.array, bytes, bytearray, memoryview, np.ndarray)):
        flat = np.frombuffer(data, dtype=np.float64) if not isinstance(data, np.ndarray) \
            else np.asarray(data, dtype=np.float64)
    else:
        flat = np.asarray(data, dtype=np.float64)
    if flat.size != n * c:
        raise BlockError('data', f'{n} x {c} = {n * c} values (dim sizes)', f'{flat.size} values')
    samples = flat.reshape(n, c)
    if copy or not (samples.flags.aligned and samples.flags.writeable
                    and samples.dtype.isnative):
        samples = samples.copy()
    if quick_check is None or not quick_check(samples, dt):
        _validate_samples(samples, channels, dt, '')
    return Block(channels, samples)


@dataclass(frozen=True)
class ContinuityEvent:
    """A discontinuity between consecutive blocks of one stream.

    ``kind`` is ``'gap'`` (``missing`` samples were skipped) or ``'overlap'`` (the block repeats
    ``-missing`` samples already seen, or goes back in time). Times in s.
    """

    kind: str
    expected_t: float
    actual_t: float
    missing: int

    def __str__(self) -> str:
        if self.kind == 'gap':
            return (f'gap: {self.missing} sample(s) missing, expected t={self.expected_t:.9g} s, '
                    f'got t={self.actual_t:.9g} s')
        return (f'overlap: expected t={self.expected_t:.9g} s, got t={self.actual_t:.9g} s '
                f'({-self.missing} sample(s) repeated)')


class StreamContinuity:
    """Detect gaps and overlaps between consecutive blocks of one uniformly sampled stream.

    The tracker works on sample indices ``k = round(t / dt)``, so it is exact for any stream
    length. Its state (``next_index``, counters) is explicit and can be saved with
    :meth:`get_state` and restored with :meth:`set_state`.

    Parameters
    ----------
    dt : float
        Time step [s] of the stream.
    """

    def __init__(self, dt: float):
        if not (np.isfinite(dt) and dt > 0):
            raise BlockError('dt', 'a positive finite time step in s', _plain(dt))
        self.dt = float(dt)
        self.next_index: Optional[int] = None
        self.blocks = 0
        self.samples = 0
        self.gaps = 0
        self.missing_samples = 0
        self.overlaps = 0

    def check(self, block: Block) -> Optional[ContinuityEvent]:
        """Account for ``block``; return the event if it does not follow the previous one."""
        t = block.samples[:, 0]
        k0 = _scalar_index(t[0], self.dt)
        k1 = _scalar_index(t[-1], self.dt)
        event = None
        if self.next_index is not None and k0 != self.next_index:
            missing = k0 - self.next_index
            kind = 'gap' if missing > 0 else 'overlap'
            event = ContinuityEvent(kind, self.next_index * self.dt, float(block.t[0]), missing)
            if kind == 'gap':
                self.gaps += 1
                self.missing_samples += missing
            else:
                self.overlaps += 1
        self.blocks += 1
        self.samples += block.n
        self.next_index = max(k1 + 1, self.next_index or 0)
        return event

    def get_state(self) -> dict:
        return {'dt': self.dt, 'next_index': self.next_index, 'blocks': self.blocks,
                'samples': self.samples, 'gaps': self.gaps,
                'missing_samples': self.missing_samples, 'overlaps': self.overlaps}

    def set_state(self, state: dict) -> None:
        self.dt = float(state['dt'])
        self.next_index = state['next_index']
        for key in ('blocks', 'samples', 'gaps', 'missing_samples', 'overlaps'):
            setattr(self, key, int(state[key]))
