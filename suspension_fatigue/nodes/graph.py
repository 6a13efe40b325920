"""Run the whole node graph in one process (one executor) or as separate processes.

One process: ``road_profile``, ``vehicle_sim``, ``mount_force``, ``fatigue`` and ``recorder``
are created on one private rclpy Context and spun by one executor until the source has
published its whole duration and both tail consumers (fatigue, recorder) have acknowledged its
last sample. Flow control (``msg_tools.nodes.flow``) keeps every queue bounded, so no block is
lost at any real-time factor.

Several processes: the same nodes as console scripts with one params file; this process
starts the source with ``road_profile/start`` once every writer of the pipeline reports (on
/diagnostics) that its readers have matched, and listens to ``fatigue/damage`` for the result.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Callable, Dict, List, Optional

import rclpy
from rclpy.context import Context
from rclpy.parameter import Parameter

from msg_tools.errors import SuspensionFatigueError

__all__ = ['GraphError', 'parameter_overrides', 'run_one_process', 'run_multi_process']


class GraphError(SuspensionFatigueError, RuntimeError):
    """The graph stalled, a node failed, or the run did not complete."""


def parameter_overrides(section: Dict) -> List[Parameter]:
    """rclpy Parameters for a validated section (tuples as lists; empty arrays left out)."""
    out = []
    for key, value in section.items():
        if isinstance(value, tuple):
            if not value:
                continue           # the schema default (an empty array) applies
            value = list(value)
        out.append(Parameter(key, value=value))
    return out


def _ensure_localhost_discovery(env=os.environ) -> None:
    # Localhost-only discovery unless the user chose otherwise (ros2_toolchain.md: the
    # default multicasts discovery out of the network card; ROS_LOCALHOST_ONLY is ignored).
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')


def run_one_process(params, out_dir: Optional[Path], progress: Optional[Callable] = None,
                    **kwargs) -> Dict:
    """Run the graph in this process; see :func:`_run_one_process` for the arguments.

    BLAS runs on one thread: the stages' matrix products are small, and BLAS threads only
    contend with the executor and DDS threads on this 2-core class of machine (measured ~20 %
    faster); every path (nodes, replay, studies) does the same, so they round alike.
    """
    from msg_tools.blas import one_blas_thread
    with one_blas_thread():
        return _run_one_process(params, out_dir, progress, **kwargs)


def _run_one_process(params, out_dir: Optional[Path], progress: Optional[Callable] = None,
                    stall_timeout: float = 30.0, record: bool = True,
                    executor_kind: str = 'events', road_source=None) -> Dict:
    """Run the graph in this process; return the fatigue stage's summary (dict).

    Parameters
    ----------
    params : suspension_fatigue.config.PipelineParams
    out_dir : Path or None
        The bag is written to ``out_dir`` (a rosbag2 directory) when ``record``.
    progress : callable(t_s) or None
        Called with the simulated time acknowledged so far.
    stall_timeout : float
        Wall seconds without progress after which the run is declared stalled.
    executor_kind : {'events', 'single'}
        ``rclpy.experimental.EventsExecutor`` (default; about 1.5x faster here; the recorder
        then takes publish times = receive times, as the EventsExecutor cannot pass message
        info) or ``SingleThreadedExecutor``.
    road_source : RoadProfileSource, optional
        Injected source (tests: e.g. one that skips a block to prove gaps are detected).
    """
    from fatigue_node.nodes.fatigue import FatigueNode
    from suspension_sim.nodes.mount_force import MountForceNode
    from suspension_sim.nodes.road_profile import RoadProfileNode
    from suspension_sim.nodes.vehicle_sim import VehicleSimNode

    _ensure_localhost_discovery()
    road_params = dict(params['road_profile'])
    consumers = ['fatigue'] + (['recorder'] if record else [])
    road_params['flow_consumers'] = tuple(consumers)
    # Stream only once vehicle_sim (and the recorder) subscribe: nothing recorded is missed.
    road_params['min_subscribers'] = max(road_params['min_subscribers'], 2 if record else 1)
    ctx = Context()
    rclpy.init(context=ctx, args=[])
    nodes = []
    try:
        executor, kind = _make_executor(executor_kind, ctx)
        if record:
            from msg_tools.nodes.recorder import Recorder
            rec_params = dict(params['recorder'])
            rec_params['output_dir'] = str(out_dir)
            if kind == 'events':
                rec_params['message_info'] = False
            nodes.append(Recorder(context=ctx,
                                      parameter_overrides=parameter_overrides(rec_params)))
        fatigue = FatigueNode(context=ctx,
                              parameter_overrides=parameter_overrides(params['fatigue']),
                              mount_params=params['mount_force'])
        nodes.append(fatigue)
        nodes.append(MountForceNode(context=ctx, parameter_overrides=parameter_overrides(
            params['mount_force']), vehicle_params=params['vehicle_sim']))
        nodes.append(VehicleSimNode(context=ctx, parameter_overrides=parameter_overrides(
            params['vehicle_sim'])))
        road = RoadProfileNode(context=ctx,
                               parameter_overrides=parameter_overrides(road_params),
                               source=road_source)
        nodes.append(road)
        for n in nodes:
            executor.add_node(n)
        last_progress_wall = time.monotonic()
        last_acked = None
        while True:
            executor.spin_once(timeout_sec=0.05)
            acked = road.flow.acked_t
            if acked != last_acked:
                last_acked = acked
                last_progress_wall = time.monotonic()
                if progress is not None and acked is not None:
                    progress(acked)
            if road.finished and road.flow.all_acked():
                break
            if time.monotonic() - last_progress_wall > stall_timeout:
                raise GraphError(f'the graph made no progress for {stall_timeout:g} s '
                                 f'(source at t={road.sim_time} s, acknowledged t={acked} s)')
        # The same end-of-stream closing as offline replay (OfflinePipeline.finish).
        summary = fatigue.stage.finish(residue=params['fatigue']['residue'])
        summary.setdefault('stream', {})
        summary['stream'].update({'blocks_published': road.blocks_published,
                                  'samples_published': road.samples_published})
        return summary
    finally:
        for n in reversed(nodes):
            n.destroy_node()
        rclpy.try_shutdown(context=ctx)


def _make_executor(kind: str, ctx):
    """(executor, kind actually used)."""
    if kind == 'events':
        try:
            from rclpy.experimental import EventsExecutor
            return EventsExecutor(context=ctx), 'events'
        except (ImportError, OSError, ValueError, AttributeError):
            # older rclpy, or a stderr without a file descriptor (EventsExecutor enables
            # faulthandler on it): the standard executor does the same work, more slowly.
            pass
    from rclpy.executors import SingleThreadedExecutor
    return SingleThreadedExecutor(context=ctx), 'single'


NODE_EXECUTABLES = ('recorder', 'fatigue', 'mount_force', 'vehicle_sim', 'road_profile')


#: Node executable -> the module whose ``main()`` it runs (as in setup.py).
NODE_MODULES = {
    'road_profile': 'suspension_sim.nodes.road_profile',
    'vehicle_sim': 'suspension_sim.nodes.vehicle_sim',
    'mount_force': 'suspension_sim.nodes.mount_force',
    'fatigue': 'fatigue_node.nodes.fatigue',
    'recorder': 'msg_tools.nodes.recorder',
}


def _node_command(exe: str) -> List[str]:
    """The console script of a node in this environment (``<venv>/bin/<exe>``), else the
    same ``main()`` through this interpreter."""
    candidate = Path(sys.executable).parent / exe
    if candidate.exists():
        return [str(candidate)]
    return [sys.executable, '-c',
            f'import sys; from {NODE_MODULES[exe]} import main; sys.exit(main())']


def run_multi_process(params, out_dir: Optional[Path], progress: Optional[Callable] = None,
                      record: bool = True, discovery_timeout: float = 30.0,
                      stall_timeout: float = 60.0, env: Optional[Dict] = None,
                      log_dir: Optional[Path] = None) -> Dict:
    """Run every node as its own process (console scripts); return the final damage values.

    Returns a dict with ``final_damage`` ({channel: value} of the last ``fatigue/damage``
    block), ``t_last``, ``blocks`` (damage blocks received) and ``stream_wall_s`` (wall time
    from starting the source to the last damage block, i.e. without process start-up and
    discovery).
    """
    from diagnostic_msgs.msg import DiagnosticArray, KeyValue
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray
    from std_srvs.srv import Trigger

    from msg_tools.blocks import from_block
    from msg_tools.nodes.common import DIAGNOSTICS_QOS, PIPELINE_QOS
    from msg_tools.nodes.flow import ACK_QOS

    env = dict(os.environ if env is None else env)
    _ensure_localhost_discovery(env)
    tmp = Path(tempfile.mkdtemp(prefix='sf_graph_'))
    params_file = tmp / 'params.yaml'
    tree = params.as_tree()
    tree['road_profile']['autostart'] = False
    tree['road_profile']['flow_consumers'] = ['fatigue'] + (['recorder'] if record else [])
    tree['road_profile']['min_subscribers'] = 2 if record else 1
    if record:
        tree['recorder']['output_dir'] = str(out_dir)
    # Separate processes see only their own section: point them at the sections they share.
    tree['mount_force']['vehicle_params_file'] = str(params_file)
    tree['fatigue']['mount_params_file'] = str(params_file)
    import yaml
    # rclpy cannot type an empty list in a params file: leave those keys to their defaults.
    params_file.write_text(yaml.safe_dump(
        {n: {'ros__parameters': {k: v for k, v in s.items() if v != []}}
         for n, s in tree.items()}, sort_keys=False))
    exes = [e for e in NODE_EXECUTABLES if record or e != 'recorder']
    procs: Dict[str, subprocess.Popen] = {}
    logs = {}
    log_dir = Path(log_dir) if log_dir else tmp
    ctx = Context()
    rclpy.init(context=ctx, args=[])
    node = None
    try:
        for exe in exes:
            logs[exe] = open(log_dir / f'{exe}.log', 'w')
            procs[exe] = subprocess.Popen(
                _node_command(exe) + ['--ros-args', '--params-file', str(params_file)],
                env=env, stdout=logs[exe], stderr=subprocess.STDOUT)
        node = Node('graph_monitor', context=ctx)
        damage: List = []
        node.create_subscription(Float64MultiArray, '/fatigue/damage',
                                 lambda m: damage.append(from_block(m)), PIPELINE_QOS)
        acks: Dict[str, float] = {}

        def on_ack(msg):
            try:
                acks[msg.key] = max(float(msg.value), acks.get(msg.key, float('-inf')))
            except ValueError:
                pass
        node.create_subscription(KeyValue, '/pipeline/ack', on_ack, ACK_QOS)
        diag: Dict[str, Dict[str, str]] = {}

        def on_diag(msg):
            for st in msg.status:
                diag[st.name] = {kv.key: kv.value for kv in st.values}
        node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, DIAGNOSTICS_QOS)
        extra = 1 if record else 0
        # Writer-side matches each node reports (a reader seeing a writer does not prove the
        # writer sees the reader): without them the first blocks could be lost downstream.
        needed = {('vehicle_sim', 'matched_vehicle/body_motion'): 1 + extra,
                  ('mount_force', 'matched_mounts/forces'): 1 + extra,
                  ('fatigue', 'matched_fatigue/damage'): 1 + extra,
                  ('fatigue', 'matched_pipeline/ack'): 1}
        if record:
            needed[('recorder', 'matched_pipeline/ack')] = 1

        def writers_matched():
            try:
                return all(int(diag.get(n, {}).get(k, -1)) >= v for (n, k), v in needed.items())
            except ValueError:
                return False
        start = node.create_client(Trigger, '/road_profile/start')
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        deadline = time.monotonic() + discovery_timeout
        # road/profile itself is gated by the source (min_subscribers).
        while True:
            executor.spin_once(timeout_sec=0.05)
            _check_alive(procs, log_dir)
            if writers_matched() and start.service_is_ready():
                break
            if time.monotonic() > deadline:
                raise GraphError(f'the node graph did not match within {discovery_timeout:g} s')
        stream_wall0 = time.monotonic()
        future = start.call_async(Trigger.Request())
        while not future.done():
            executor.spin_once(timeout_sec=0.05)
            _check_alive(procs, log_dir)
        duration = params['road_profile']['duration']
        dt = params.dt
        t_end = round(duration / dt) * dt - dt if duration > 0 else None
        last_wall = time.monotonic()
        last_n = 0
        while True:
            executor.spin_once(timeout_sec=0.05)
            if len(damage) != last_n:
                last_n = len(damage)
                last_wall = time.monotonic()
                if progress is not None:
                    progress(float(damage[-1].t[-1]))
            if t_end is not None and damage and damage[-1].t[-1] >= t_end - 0.5 * dt and \
                    (not record or acks.get('recorder', float('-inf')) >= t_end - 0.5 * dt):
                break                  # the recorder has written the last block too
            _check_alive(procs, log_dir)
            if time.monotonic() - last_wall > stall_timeout:
                raise GraphError(f'no damage block for {stall_timeout:g} s')
        last = damage[-1]
        return {'final_damage': dict(zip(last.channels, last.samples[-1].tolist())),
                't_last': float(last.t[-1]), 'blocks': len(damage),
                'stream_wall_s': time.monotonic() - stream_wall0}
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        for exe, p in procs.items():
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for exe, p in procs.items():
            try:
                p.wait(timeout=15)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        for f in logs.values():
            f.close()


def _check_alive(procs, log_dir) -> None:
    for exe, p in procs.items():
        if p.poll() is not None:
            tail = ''
            try:
                tail = (Path(log_dir) / f'{exe}.log').read_text()[-2000:]
            except OSError:
                pass
            raise GraphError(f'node {exe} exited with code {p.returncode}:\n{tail}')
