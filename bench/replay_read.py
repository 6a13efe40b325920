"""Offline replay read speed: one topic's blocks from a bag, and the whole replay.

Usage: ``python bench/replay_read.py BAG`` (a directory written by ``suspension-fatigue run``).
Prints the CPU (``time.thread_time``, min of 7) of ``list(bag_blocks(BAG,
'/vehicle/body_motion'))`` (the chunks' message indexes read with the ``mcap`` library's record
parsers, numpy-view CDR decoding, ``from_block``) and of the peer: the ``rosbags`` package's
``AnyReader`` with its own CDR deserializer and the same ``from_block``; their ratio; the
wall time (min of 9) of ``replay_bag(BAG, recorded_params(BAG), start='body_motion')`` and the
share of it spent reading. Last line: one JSON object.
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


def _rosbags_blocks(bag: Path, topic: str) -> list:
    """The peer: rosbags' reader and CDR deserializer, then the same block check."""
    from rosbags.highlevel import AnyReader

    from msg_tools.blocks import from_block
    with AnyReader([Path(bag)]) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        return [from_block(reader.deserialize(raw, c.msgtype))
                for c, _t, raw in reader.messages(connections=conns)]


def main(argv=None) -> dict:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1 or not Path(argv[0]).is_dir():
        sys.exit('usage: python bench/replay_read.py BAG (a bag directory written by '
                 '`suspension-fatigue run`)')
    bag = argv[0]
    # As `suspension-fatigue replay` does (msg_tools/blas.py says why).
    from msg_tools.blas import use_one_blas_thread
    use_one_blas_thread()
    from suspension_fatigue.replay import bag_blocks, recorded_params, replay_bag

    topic = '/vehicle/body_motion'
    blocks = list(bag_blocks(bag, topic))
    peer = _rosbags_blocks(bag, topic)
    same = len(peer) == len(blocks) and all(
        a.channels == b.channels and a.samples.tobytes() == b.samples.tobytes()
        for a, b in zip(blocks, peer))
    ours_cpu = _best(lambda: list(bag_blocks(bag, topic)), 7, time.thread_time)
    peer_cpu = _best(lambda: _rosbags_blocks(bag, topic), 7, time.thread_time)
    params = recorded_params(bag)
    result = replay_bag(bag, params, start='body_motion')
    replay_wall = _best(lambda: replay_bag(bag, params, start='body_motion'), 9,
                        time.perf_counter)
    duration = float(result.summary.get('duration_s', 0.0))
    out = {'blocks': len(blocks), 'bag_blocks_cpu_ms': round(ours_cpu * 1e3, 2),
           'rosbags_cpu_ms': round(peer_cpu * 1e3, 2),
           'ratio_vs_rosbags': round(peer_cpu / ours_cpu, 1), 'same_blocks': bool(same),
           'replay_wall_ms': round(replay_wall * 1e3, 2),
           'read_share_of_replay': round(ours_cpu / replay_wall, 3),
           'replay_rtf': round(duration / replay_wall, 1) if duration else None}
    print(f"bag_blocks (mcap library + numpy views): {len(blocks)} blocks, CPU "
          f"{out['bag_blocks_cpu_ms']} ms (min of 7); rosbags AnyReader + its deserializer: "
          f"{out['rosbags_cpu_ms']} ms: {out['ratio_vs_rosbags']}x; same blocks: {same}")
    print(f"replay_bag: wall {out['replay_wall_ms']} ms (min of 9), "
          f"{out['replay_rtf']}x real time; reading is {100 * out['read_share_of_replay']:.0f}%")
    print(json.dumps(out))
    return out


if __name__ == '__main__':
    from _cli import run
    run(main)
