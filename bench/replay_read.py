"""Offline replay read speed (issue 7): CPU of reading one topic's blocks from a bag, and the
wall time of the whole replay from ``body_motion``.

Usage: ``python bench/replay_read.py BAG``. Prints CPU (``time.thread_time``, min of 7) of
``list(bag_blocks(BAG, '/vehicle/body_motion'))`` and the wall time (min of 9) of
``replay_bag(BAG, recorded_params(BAG), start='body_motion')``. Last line: one JSON object.
"""
from __future__ import annotations

import json
import sys
import time


def _best(fn, repeat: int, clock) -> float:
    best = float('inf')
    for _ in range(repeat):
        t0 = clock()
        fn()
        best = min(best, clock() - t0)
    return best


def main(bag: str) -> dict:
    from suspension_fatigue.replay import bag_blocks, recorded_params, replay_bag

    topic = '/vehicle/body_motion'
    blocks = list(bag_blocks(bag, topic))
    read_cpu = _best(lambda: list(bag_blocks(bag, topic)), 7, time.thread_time)
    params = recorded_params(bag)
    replay_bag(bag, params, start='body_motion')
    replay_wall = _best(lambda: replay_bag(bag, params, start='body_motion'), 9,
                        time.perf_counter)
    out = {'blocks': len(blocks), 'bag_blocks_cpu_ms': round(read_cpu * 1e3, 2),
           'replay_wall_ms': round(replay_wall * 1e3, 2)}
    print(f"bag_blocks: {len(blocks)} blocks, CPU {out['bag_blocks_cpu_ms']} ms (min of 7)")
    print(f"replay_bag: wall {out['replay_wall_ms']} ms (min of 9)")
    print(json.dumps(out))
    return out


if __name__ == '__main__':
    main(sys.argv[1])
