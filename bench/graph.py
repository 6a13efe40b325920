"""Simulated seconds per wall second of the pipeline at 1 kHz sampling (issue 7 item 8).

(a) the one-process node graph (road_profile, vehicle_sim, mount_force, fatigue, recorder on
    one executor, flow-controlled, recording a bag);
(b) the same nodes as separate processes over loopback DDS;
(c) offline replay of the recorded stream (no DDS), from body motion and from the road;
(d) the baseline: the same stages carrying one standard message per sample
    (sensor_msgs/JointState: road -> vehicle -> mounts -> fatigue, one ack per sample).

Prints the real-time factors and their ratios; last line one JSON object.
Each of (a) and (c) runs ``--repeat`` times (after a 2 s warm-up run, long enough for the
end-of-run spectral cross-check and its imports); the median is reported.
Usage: python bench/graph.py [--duration S] [--baseline-duration S] [--repeat N]
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import tempfile
import time
from pathlib import Path


def _params(duration, **extra):
    from suspension_fatigue.config import load_pipeline_params
    sets = [f'{k}={v}' for k, v in extra.items()]
    return load_pipeline_params(None, sets, duration=duration)


def bench_one_process(duration, tmp):
    from suspension_fatigue.nodes.graph import run_one_process
    p = _params(duration)
    out = tmp / 'bag_one'
    t0 = time.perf_counter()
    s = run_one_process(p, out)
    wall = time.perf_counter() - t0
    (out / 'params.yaml').write_text(p.to_params_yaml())
    return duration / wall, s, out


def bench_multi_process(duration, tmp):
    from suspension_fatigue.nodes.graph import run_multi_process
    p = _params(duration)
    out = tmp / 'bag_multi'
    t0 = time.perf_counter()
    r = run_multi_process(p, out, log_dir=tmp)
    wall = time.perf_counter() - t0
    r['total_wall_s'] = wall       # with process start-up and discovery
    return duration / r['stream_wall_s'], r


def bench_replay(bag, start):
    from suspension_fatigue.replay import recorded_params, replay_bag
    p = recorded_params(bag)
    t0 = time.perf_counter()
    s = replay_bag(bag, p, start=start).summary
    wall = time.perf_counter() - t0
    return s['duration_s'] / wall, s


def bench_per_sample_baseline(duration):
    """One JointState per sample through the same stages (n = 1 blocks)."""
    import numpy as np
    import rclpy
    from diagnostic_msgs.msg import KeyValue
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    from fatigue_node.pipeline import FatigueStage
    from fatigue_node.stress_sources import stress_model_from_params
    from msg_tools.blocks import Block
    from suspension_sim.mounts_stage import MountForceStage
    from suspension_sim.road import RoadProfileSource
    from suspension_sim.vehicle import VehicleStage

    p = _params(duration, **{'road_profile.block_size': 1})
    dt = p.dt
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=64,
                     reliability=ReliabilityPolicy.RELIABLE)
    ctx = Context()
    rclpy.init(context=ctx, args=[])
    try:
        src_stage = RoadProfileSource(p['road_profile'])
        veh = VehicleStage(p['vehicle_sim'], dt)
        mnt = MountForceStage(p['mount_force'], dt, p['vehicle_sim'])
        fat = FatigueStage(p['fatigue'], stress_model_from_params(p['fatigue'],
                                                                  p['mount_force']))

        def relay(name, stage, in_topic, out_topic, in_channels):
            node = Node(name, context=ctx)
            pub = node.create_publisher(JointState, out_topic, qos) if out_topic else None
            ack = node.create_publisher(KeyValue, 'pipeline/ack', qos) if not out_topic \
                else None

            def cb(msg):
                t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
                row = np.concatenate([[round(t / dt) * dt], msg.position])
                out = stage.process(Block(in_channels, row[None, :]))
                if pub is not None:
                    m = JointState()
                    m.header.stamp = msg.header.stamp
                    m.name = list(out.channels[1:])
                    m.position = out.samples[0, 1:].tolist()
                    pub.publish(m)
                else:
                    ack.publish(KeyValue(key='fatigue', value=repr(float(out.t[-1]))))
            node.create_subscription(JointState, in_topic, cb, qos)
            return node
        nodes = [relay('b_vehicle', veh, 'b/road', 'b/body', src_stage.channels),
                 relay('b_mount', mnt, 'b/body', 'b/forces', veh.output_channels),
                 relay('b_fatigue', fat, 'b/forces', None, fat.input_channels)]
        src = Node('b_road', context=ctx)
        pub = src.create_publisher(JointState, 'b/road', qos)
        state = {'in_flight': 0, 'acked': -1.0, 'done': False, 'sent_t': []}

        def on_ack(msg):
            state['acked'] = float(msg.value)
        src.create_subscription(KeyValue, 'pipeline/ack', on_ack, qos)
        ex = SingleThreadedExecutor(context=ctx)
        for n in nodes + [src]:
            ex.add_node(n)
        window = 8
        t0 = time.perf_counter()
        last_t = None
        while True:
            while not state['done'] and len([t for t in state['sent_t']
                                             if t > state['acked']]) < window:
                b = src_stage.next_block(1)
                if b is None:
                    state['done'] = True
                    break
                m = JointState()
                t = float(b.t[0])
                m.header.stamp.sec = int(t)
                m.header.stamp.nanosec = int(round((t - int(t)) * 1e9))
                m.name = list(b.channels[1:])
                m.position = b.samples[0, 1:].tolist()
                pub.publish(m)
                state['sent_t'].append(t)
                state['sent_t'] = [x for x in state['sent_t'] if x > state['acked']]
                last_t = t
            if state['done'] and last_t is not None and state['acked'] >= last_t - dt / 2:
                break
            ex.spin_once(timeout_sec=0.1)
        wall = time.perf_counter() - t0
        for n in nodes + [src]:
            n.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
    return duration / wall


def _fmt(values) -> str:
    return ', '.join(f'{v:.0f}' for v in values)


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--duration', type=float, default=60.0)
    ap.add_argument('--baseline-duration', type=float, default=2.0)
    ap.add_argument('--repeat', type=int, default=3,
                    help='runs of (a) and (c); the median is reported (default 3)')
    args = ap.parse_args(argv)
    # As `suspension-fatigue run` and every node process do (msg_tools/blas.py says why).
    from msg_tools.blas import use_one_blas_thread
    use_one_blas_thread()
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    os.environ.setdefault('ROS_DOMAIN_ID', str(100 + os.getpid() % 100))
    tmp = Path(tempfile.mkdtemp(prefix='bench_graph_'))
    os.environ.setdefault('ROS_LOG_DIR', str(tmp / 'ros_log'))
    try:
        # Warm-up: the plate FE influence matrix is built (and cached) once per process.
        bench_one_process(2.0, tmp / 'warm')
        runs = [bench_one_process(args.duration, tmp / f'one_{i}') for i in range(args.repeat)]
        rtfs_one = [r[0] for r in runs]
        rtf_one = statistics.median(rtfs_one)
        _, s_one, bag = runs[0]
        print(f'(a) one-process graph:   {rtf_one:8.1f}x real time  ({args.duration:g} s at '
              f'1 kHz; median of {_fmt(rtfs_one)})')
        rtf_multi, r_multi = bench_multi_process(args.duration, tmp)
        print(f'(b) multi-process graph: {rtf_multi:8.1f}x real time (streaming; '
              f"{r_multi['total_wall_s']:.1f} s wall with start-up and discovery)")
        reps = [bench_replay(bag, 'body_motion') for _ in range(args.repeat)]
        rtfs_replay = [r[0] for r in reps]
        rtf_replay, s_rep = statistics.median(rtfs_replay), reps[0][1]
        rtfs_road = [bench_replay(bag, 'road')[0] for _ in range(args.repeat)]
        rtf_replay_road = statistics.median(rtfs_road)
        same = all(s_rep['probes'][k]['damage'] == v['damage'] for k, v in s_one['probes'].items())
        print(f'(c) offline replay:      {rtf_replay:8.1f}x real time from body motion '
              f'(median of {_fmt(rtfs_replay)}), {rtf_replay_road:.1f}x from the road (median of '
              f'{_fmt(rtfs_road)}; identical damage: {same})')
        rtf_base = bench_per_sample_baseline(args.baseline_duration)
        print(f'(d) one JointState per sample: {rtf_base:8.2f}x real time '
              f'({args.baseline_duration:g} s)')
        result = {
            'duration_s': args.duration, 'sample_rate_hz': 1000.0,
            'repeat': args.repeat, 'one_process_rtf_runs': rtfs_one,
            'replay_body_motion_rtf_runs': rtfs_replay, 'replay_road_rtf_runs': rtfs_road,
            'one_process_rtf': rtf_one, 'multi_process_rtf': rtf_multi,
            'multi_process_total_wall_s': r_multi['total_wall_s'],
            'replay_body_motion_rtf': rtf_replay, 'replay_road_rtf': rtf_replay_road,
            'per_sample_baseline_rtf': rtf_base,
            'one_process_vs_baseline': rtf_one / rtf_base,
            'multi_process_vs_baseline': rtf_multi / rtf_base,
            'replay_vs_one_process': rtf_replay / rtf_one,
            'replay_identical_damage': bool(same),
            'targets': {'one_process_rtf': 100.0, 'replay_rtf': 1000.0},
            'targets_met': {'one_process': rtf_one >= 100.0, 'replay': rtf_replay >= 1000.0},
        }
        print(f'ratios: one-process / per-sample {result["one_process_vs_baseline"]:.0f}x, '
              f'replay / one-process {result["replay_vs_one_process"]:.1f}x')
        print(json.dumps(result))
        return result
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == '__main__':
    from _cli import run
    run(main)
