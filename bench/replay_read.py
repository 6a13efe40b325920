"""Offline replay read speed (issue 7): one topic's blocks from a bag, ours against the
``mcap`` library's reader, and the wall time of the whole replay from ``body_motion``.

Usage: ``python bench/replay_read.py BAG`` (a directory written by ``suspension-fatigue run``).
Prints the CPU (``time.thread_time``, min of 7) of ``list(bag_blocks(BAG,
'/vehicle/body_motion'))`` (message indexes, aligned reads, no copy, one-pass check) and of
the peer: the ``mcap`` library's ``iter_messages`` with the same CDR decoding and
``from_block`` (copy and numpy validation); their ratio; and the wall time (min of 9) of
``replay_bag(BAG, recorded_params(BAG), start='body_motion')``. Last line: one JSON object.
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path


def _best(fn, repeat: int, clock) -> float:
    best = float('inf')
    for _ in range(repeat):
        t0 = clock()
        fn()
        best = min(best, clock() - t0)
    return best


def _library_blocks(mcap_path: Path, topic: str) -> list:
    """The peer: the ``mcap`` library's reader, then the same decoding as ours."""
    from msg_tools.blocks import from_block
    from msg_tools.cdr import decode_float64_multi_array
    from msg_tools.mcap_read import library_raw_messages
    with open(mcap_path, 'rb') as f:
        return [from_block(decode_float64_multi_array(data))
                for _topic, _t, data in library_raw_messages(f, [topic])]


def main(argv=None) -> dict:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1 or not Path(argv[0]).exists():
        sys.exit('usage: python bench/replay_read.py BAG (a bag directory written by '
                 '`suspension-fatigue run`)')
    bag = argv[0]
    from suspension_fatigue.replay import _storage_file, bag_blocks, recorded_params, replay_bag

    topic = '/vehicle/body_motion'
    blocks = list(bag_blocks(bag, topic))
    peer = _library_blocks(_storage_file(bag), topic)
    same = len(peer) == len(blocks) and all(
        a.channels == b.channels and (a.samples == b.samples).all() for a, b in zip(blocks, peer))
    ours_cpu = _best(lambda: list(bag_blocks(bag, topic)), 7, time.thread_time)
    peer_cpu = _best(lambda: _library_blocks(_storage_file(bag), topic), 7, time.thread_time)
    params = recorded_params(bag)
    replay_bag(bag, params, start='body_motion')
    replay_wall = _best(lambda: replay_bag(bag, params, start='body_motion'), 9,
                        time.perf_counter)
    out = {'blocks': len(blocks), 'bag_blocks_cpu_ms': round(ours_cpu * 1e3, 2),
           'mcap_library_cpu_ms': round(peer_cpu * 1e3, 2),
           'ratio_vs_mcap_library': round(peer_cpu / ours_cpu, 1), 'same_blocks': bool(same),
           'replay_wall_ms': round(replay_wall * 1e3, 2)}
    print(f"bag_blocks: {len(blocks)} blocks, CPU {out['bag_blocks_cpu_ms']} ms (min of 7); "
          f"mcap library reader + the same decoding: {out['mcap_library_cpu_ms']} ms: "
          f"{out['ratio_vs_mcap_library']}x; same blocks: {same}")
    print(f"replay_bag: wall {out['replay_wall_ms']} ms (min of 9)")
    print(json.dumps(out))
    return out


if __name__ == '__main__':
    main()
