"""The main job on its defaults: the thesis scenario (see README)."""
from __future__ import annotations

NAME = 'demo'
HELP = 'run the thesis scenario on the embedded defaults (what `make demo` runs)'
ORDER = 0


def add_arguments(parser):
    parser.add_argument('--out', default='demo_out', help='output directory (default demo_out)')


def run(args) -> int:
    import numpy as np

    from msg_tools.blocks import from_block, to_block

    # Until the pipeline lands: show the signal-block convention end to end.
    dt = 0.001
    t = np.arange(1000) * dt
    samples = np.column_stack([t, np.sin(2 * np.pi * t)])
    msg = to_block(samples, ('t', 'x'), dt=dt)
    back = from_block(msg, ('t', 'x'), dt=dt)
    print(f'signal block round trip: {back.n} samples, bit-exact: '
          f'{back.samples.tobytes() == samples.tobytes()}')
    return 0
