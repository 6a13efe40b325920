"""End to end: parameters, the one-process graph, recording, offline replay, multi-process.

References: the live graph's numbers are reproduced by an independent path (offline replay
reads the bag written by the recorder, decodes it with our CDR decoder and runs the stages
without DDS); bags are read back with the independent ``rosbags`` reader; block-split
invariance is checked against a whole-stream run.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from msg_tools.errors import ParameterError
from suspension_fatigue import cli
from suspension_fatigue.config import load_pipeline_params, params_from_tree
from suspension_fatigue.pipeline import OfflinePipeline, road_blocks


def _params(duration=2.0, **road):
    sets = [f'road_profile.{k}={v}' for k, v in road.items()]
    return load_pipeline_params(None, sets, duration=duration)


# --------------------------------------------------------------------------- parameters
def test_default_params_validate_and_agree():
    p = load_pipeline_params()
    assert p['road_profile']['wheelbase'] == pytest.approx(2.8)
    assert p['road_profile']['track_width'] == pytest.approx(1.0)
    for node in ('vehicle_sim', 'mount_force', 'fatigue'):
        assert p[node]['dt'] == p.dt
    assert p['fatigue']['speed_kmh'] == p['road_profile']['speed_kmh']


def test_inconsistent_shared_quantities_are_errors():
    with pytest.raises(ParameterError, match=r'vehicle_sim\.dt: expected the road time step'):
        load_pipeline_params(None, ['vehicle_sim.dt=0.002'])
    with pytest.raises(ParameterError, match=r'road_profile\.wheelbase: expected 2\.8 m'):
        load_pipeline_params(None, ['road_profile.wheelbase=3.0'])
    with pytest.raises(ParameterError, match='params file section'):
        load_pipeline_params(None, ['bogus_node.x=1'])
    with pytest.raises(ParameterError, match=r'mount_force\.location'):
        load_pipeline_params(None, location='roof')


def test_shared_section_sets_dt_everywhere():
    tree = {'**': {'dt': 0.002}}
    p = params_from_tree(tree)
    assert p.dt == 0.002 and p['fatigue']['dt'] == 0.002 and p['mount_force']['dt'] == 0.002


def test_params_yaml_round_trip(tmp_path):
    p = _params(3.0)
    f = tmp_path / 'p.yaml'
    f.write_text(p.to_params_yaml())
    q = load_pipeline_params(str(f))
    assert q.sections == p.sections


# --------------------------------------------------------------------------- offline chain
def test_offline_pipeline_is_block_split_invariant():
    whole = OfflinePipeline(_params(2.0, block_size=2000), 'road').run(
        road_blocks(_params(2.0, block_size=2000))).summary
    split = OfflinePipeline(_params(2.0, block_size=137), 'road').run(
        road_blocks(_params(2.0, block_size=137))).summary
    assert split['samples'] == whole['samples'] == 2000
    for probe, d in whole['probes'].items():
        assert split['probes'][probe]['damage'] == pytest.approx(d['damage'], rel=1e-9)


def test_offline_gap_is_detected_and_flagged():
    p = _params(2.0, block_size=500)
    blocks = list(road_blocks(p))
    del blocks[1]
    s = OfflinePipeline(p, 'road').run(blocks).summary
    assert s['gaps']['count'] == 1 and s['gap_flag']
    assert s['gaps']['missing_samples'] == p['road_profile']['block_size']


def test_run_equals_feeding_block_by_block():
    """run() gives the same numbers, bit for bit, as feed() one block at a time."""
    p = _params(2.0, block_size=250)
    ahead = OfflinePipeline(p, 'road', keep=('damage',))
    a = ahead.run(road_blocks(p))
    step = OfflinePipeline(p, 'road', keep=('damage',))
    for block in road_blocks(p):
        step.feed(block)
    b = step.finish()
    assert json.dumps(a.summary, sort_keys=True) == json.dumps(b.summary, sort_keys=True)
    np.testing.assert_array_equal(np.vstack([d.samples for d in a.blocks['damage']]),
                                  np.vstack([d.samples for d in b.blocks['damage']]))


def test_run_without_damage_rows_gives_the_same_summary():
    """run() keeping no damage rows (FatigueStage.advance: no provisional damage per block)
    ends in the same summary, bit for bit, as with the rows; the provisional damage, asked
    mid-stream, equals the one the rows carried.
    """
    p = _params(2.0, block_size=250)
    rows = OfflinePipeline(p, 'road', keep=('damage',)).run(road_blocks(p))
    lean = OfflinePipeline(p, 'road').run(road_blocks(p))
    assert json.dumps(lean.summary, sort_keys=True) == json.dumps(rows.summary, sort_keys=True)
    a, b = OfflinePipeline(p, 'road'), OfflinePipeline(p, 'road')
    for block in road_blocks(p):
        a.feed(block)                                  # the rows' path
        assert b.feed(block, row=False) is None        # run()'s path without rows
        np.testing.assert_allclose(b.fatigue.last_provisional, a.fatigue.last_provisional,
                                   rtol=1e-12, atol=0)


def test_run_raises_a_bad_block_after_the_blocks_before_it():
    """An error in block k+1 surfaces once the blocks before it are counted."""
    from msg_tools.blocks import Block
    from msg_tools.errors import BlockError
    p = _params(2.0, block_size=250)
    blocks = list(road_blocks(p))
    bad = blocks[3].samples.copy()
    bad[10, 1] = np.nan
    blocks[3] = Block(blocks[3].channels, bad)
    pipe = OfflinePipeline(p, 'road')
    done = []
    with pytest.raises(BlockError, match='finite'):
        pipe.run(blocks, progress=done.append)
    assert pipe.fatigue.samples == 3 * 250
    assert done == [float(b.t[-1]) for b in blocks[:3]]


# --------------------------------------------------------------------------- live graph
@pytest.fixture
def one_run(ros_env, tmp_path_factory):
    """One live one-process run (3 s), recorded."""
    out = tmp_path_factory.mktemp('run') / 'bag'
    rc = cli.main(['run', '--duration', '3', '--out', str(out), '--json', '--no-progress'])
    assert rc == 0
    return out


def test_run_writes_bag_summary_and_replays_exactly(one_run, capsys):
    out = one_run
    doc = json.loads((out / 'summary.json').read_text())
    live = doc['summary']
    assert live['samples'] == 3000 and live['gaps']['count'] == 0
    assert (out / 'metadata.yaml').exists() and list(out.glob('*.mcap'))
    capsys.readouterr()
    for start in ('body_motion', 'road', 'mount_forces'):
        assert cli.main(['replay', str(out), '--from', start, '--json', '--no-progress']) == 0
        rep = json.loads(capsys.readouterr().out)
        assert rep['matches_live_run'] is True, start
        for probe, d in live['probes'].items():
            assert rep['summary']['probes'][probe]['damage'] == d['damage'], (start, probe)
        if start == 'road':
            # the live graph's summary carries the upstream stages' validity checks, equal
            # to the offline ones from the road
            assert rep['summary']['tyre_pull_fraction'] == live['tyre_pull_fraction']
            assert set(live['tyre_pull_fraction']) == {'FL', 'FR', 'RL', 'RR'}
            for name in ('tyre_pull', 'mount_deflection', 'sn_extrapolation'):
                assert rep['summary']['validity'][name] == live['validity'][name], name


def test_bag_reads_with_independent_reader(one_run):
    from rosbags.highlevel import AnyReader
    with AnyReader([one_run]) as reader:
        topics = {c.topic: c.msgcount for c in reader.connections}
        assert topics['/road/profile'] == 3           # 3 s in blocks of 1000 at 1 kHz
        assert topics['/vehicle/body_motion'] == 3
        assert topics['/mounts/forces'] == 3
        assert topics['/fatigue/damage'] == 3
        conns = [c for c in reader.connections if c.topic == '/mounts/forces']
        ts = []
        for conn, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            n = msg.layout.dim[0].size
            ts.append(np.asarray(msg.data).reshape(n, -1)[:, 0])
    t = np.concatenate(ts)
    assert np.array_equal(np.rint(t / 0.001).astype(int), np.arange(3000))


def test_replay_reanalyses_another_location(one_run, capsys):
    assert cli.main(['replay', str(one_run), '--location', 'cg', '--json',
                     '--no-progress']) == 0
    rep = json.loads(capsys.readouterr().out)
    assert 'matches_live_run' not in rep
    assert rep['parameters']['mount_force']['location'] == 'cg'
    assert rep['summary']['samples'] == 3000
    # the same road and body motion re-analysed at another place: the live run (at corner,
    # the default) is more damaging than the middle of the body
    doc = json.loads((one_run / 'summary.json').read_text())
    assert doc['parameters']['mount_force']['location'] == 'corner'
    assert 0 < rep['summary']['damage'] < doc['summary']['damage']


def test_report_writes_pngs(one_run, tmp_path, capsys):
    assert cli.main(['report', str(one_run), '--out', str(tmp_path / 'plots')]) == 0
    names = {p.name for p in (tmp_path / 'plots').glob('*.png')}
    assert {'road.png', 'body_motion.png', 'mount_forces.png', 'stress_worst_probe.png',
            'damage.png', 'rainflow_matrix.png'} <= names


def test_runs_as_fast_as_possible_lose_no_block(ros_env):
    from suspension_fatigue.nodes.graph import run_one_process
    for i in range(10):
        p = _params(1.0, block_size=100, max_blocks_in_flight=4, seed=i + 1)
        s = run_one_process(p, None, record=False)
        assert s['samples'] == 1000 and s['gaps']['count'] == 0, i
        assert s['stream']['blocks_published'] == 10


def test_live_gap_injected_is_detected_and_reported(ros_env):
    from suspension_fatigue.nodes.graph import run_one_process
    from suspension_sim.road import RoadProfileSource

    class Skipping(RoadProfileSource):
        """Drops its third block (as a lost message would)."""

        def __init__(self, params):
            super().__init__(params)
            self._count = 0

        def next_block(self, n=None):
            self._count += 1
            if self._count == 3:
                super().next_block(n)
            return super().next_block(n)

    p = _params(2.0, block_size=500)
    s = run_one_process(p, None, record=False, road_source=Skipping(p['road_profile']))
    assert s['gaps']['count'] == 1 and s['gap_flag']
    assert s['gaps']['missing_samples'] == 500
    assert s['samples'] == 1500


@pytest.mark.subprocess
def test_multi_process_graph_gives_the_one_process_numbers(ros_env, tmp_path):
    """Every node in its own process over loopback DDS: the same damage as one process."""
    from suspension_fatigue.nodes.graph import run_multi_process, run_one_process
    p = _params(2.0)
    multi = run_multi_process(p, None, record=False, log_dir=tmp_path)
    single = run_one_process(p, None, record=False)
    assert multi['t_last'] == pytest.approx(1.999)
    assert single['residue'] == 'half'
    for probe, d in single['probes'].items():
        # provisional = closed + residue as half cycles = the ASTM end-of-stream result
        assert multi['final_damage'][f'{probe}_damage_provisional'] == \
            pytest.approx(d['damage'], rel=1e-12, abs=0), probe


@pytest.mark.subprocess
def test_multi_process_run_cli_records_the_whole_stream(ros_env, tmp_path, capsys):
    """`run --processes multi`: the recorder (its own process) has every block before the
    runner stops the nodes, and the recorded forces replay to the live damage.
    """
    out = tmp_path / 'bag'
    assert cli.main(['run', '--processes', 'multi', '--duration', '2', '--out', str(out),
                     '--json', '--no-progress']) == 0
    doc = json.loads(capsys.readouterr().out)
    s = doc['summary']
    assert s['samples'] == 2000 and s['gaps']['count'] == 0
    assert set(s['tyre_pull_fraction']) == {'FL', 'FR', 'RL', 'RR'}
    assert {'tyre_pull', 'mount_deflection'} <= set(s['validity'])
    for probe, d in s['probes'].items():
        assert s['live_final_damage'][f'{probe}_damage_provisional'] == \
            pytest.approx(d['damage'], rel=1e-12, abs=0), probe


# --------------------------------------------------------------------------- isolation
def _bag_block_times(bag, topic):
    """The t column of every ``topic`` block actually in the bag (independent reader)."""
    from rosbags.highlevel import AnyReader
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        ts = []
        for conn, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            n = msg.layout.dim[0].size
            ts.append(np.asarray(msg.data).reshape(n, -1)[:, 0])
    return ts


@pytest.mark.parametrize('processes', ['one', 'multi'])
@pytest.mark.subprocess
def test_two_concurrent_runs_do_not_see_each_other(processes, tmp_path, ros_env):
    """Two `run`s at the same time, neither told a domain (no ROS_DOMAIN_ID): each takes a
    private one, ends with 0, gives the solo damage and records only its own blocks.
    """
    import os
    import subprocess
    import sys
    duration, block = 5, 1000
    exe = Path(sys.executable).parent / 'suspension-fatigue'
    env = {k: v for k, v in os.environ.items() if k != 'ROS_DOMAIN_ID'}
    outs = [tmp_path / f'run{i}' for i in range(2)]
    procs = [subprocess.Popen([str(exe), 'run', '--processes', processes, '--duration',
                               str(duration), '--out', str(out), '--json', '--no-progress'],
                              env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True) for out in outs]
    results = [p.communicate(timeout=400) for p in procs]
    # The solo reference: the stages without DDS (replay == live is proven above).
    p = _params(float(duration))
    solo = OfflinePipeline(p, 'road').run(road_blocks(p)).summary
    for out, proc, (stdout, stderr) in zip(outs, procs, results):
        assert proc.returncode == 0, stderr
        s = json.loads(stdout)['summary']
        assert s['samples'] == duration * 1000 and s['gaps']['count'] == 0
        for probe, d in solo['probes'].items():
            assert s['probes'][probe]['damage'] == pytest.approx(d['damage'], rel=1e-12,
                                                                 abs=0), (out, probe)
        for topic in ('/road/profile', '/mounts/forces'):
            ts = _bag_block_times(out, topic)
            assert len(ts) == duration * 1000 // block, (out, topic)
            np.testing.assert_array_equal(np.rint(np.concatenate(ts) / 0.001).astype(int),
                                          np.arange(duration * 1000))
    if processes == 'one':
        domains = [json.loads(r[0])['summary']['stream']['domain_id'] for r in results]
        assert domains[0] != domains[1] and all(100 <= d <= 232 for d in domains)


def test_a_foreign_graph_on_the_domain_stops_the_run(ros_env):
    """Joining a live graph's domain on purpose: the run sees the other source and stops
    with one line.
    """
    from rclpy.context import Context
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray
    import rclpy

    from msg_tools.nodes.common import PIPELINE_QOS
    from suspension_fatigue.nodes.graph import GraphError, run_one_process

    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_env['domain_id'])
    try:
        other = Node('road_profile', context=ctx)        # another graph's source
        other.create_publisher(Float64MultiArray, '/road/profile', PIPELINE_QOS)
        with pytest.raises(GraphError, match=r'^foreign publisher /road_profile on '
                           rf"/road/profile in domain {ros_env['domain_id']}: another graph "
                           r'runs on this domain; use a free --domain-id$'):
            run_one_process(_params(30.0), None, record=False,
                            domain_id=ros_env['domain_id'])
        other.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
