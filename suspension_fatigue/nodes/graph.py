"""Run the whole node graph in one process (one executor) or as separate processes.

One process: ``road_profile``, ``vehicle_sim``, ``mount_force``, ``fatigue`` and ``recorder``
are created on one private rclpy Context and spun by one executor until the source has
published its whole duration and both tail consumers (fatigue, recorder) have acknowledged its
last sample. Flow control (``msg_tools.nodes.flow``) keeps every queue bounded, so no block is
lost at any real-time factor.

Several processes: the same nodes as console scripts with one params file; this process
starts the source with ``road_profile/start`` once every writer of the pipeline reports (on
/diagnostics) that its readers have matched (the source's own start gate,
:class:`msg_tools.nodes.flow.StartGate`, checks the same), and listens to ``fatigue/damage``
for the result.

Isolation (docs/architecture.md): each run takes a private DDS domain
(:func:`msg_tools.domain.resolve_domain`: ``domain_id``, else the user's ``ROS_DOMAIN_ID``,
else a free domain locked for the run's lifetime), and stops with :class:`GraphError` when it
sees a publisher of another graph on its pipeline topics (at start-up and every
:data:`FOREIGN_CHECK_PERIOD` s).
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
from msg_tools.nodes.flow import PIPELINE_NODES
from suspension_fatigue.executables import node_entry_points

__all__ = ['GraphError', 'parameter_overrides', 'run_one_process', 'run_multi_process']

#: Wall seconds between two checks for foreign publishers on the pipeline topics.
FOREIGN_CHECK_PERIOD = 0.5


class GraphError(SuspensionFatigueError, RuntimeError):
    """The graph stalled, a node failed, or the run did not complete."""


def parameter_overrides(section: Dict) -> List[Parameter]:
    """Return rclpy Parameters for a validated section (tuples as lists; empty arrays left out)."""
    out = []
    for key, value in section.items():
        if isinstance(value, tuple):
            if not value:
                continue           # the schema default (an empty array) applies
            value = list(value)
        out.append(Parameter(key, value=value))
    return out


def _ensure_localhost_discovery(env=os.environ) -> None:
    # Localhost-only discovery unless the user chose otherwise (docs/ros2_toolchain.md: the
    # default multicasts discovery out of the network card; ROS_LOCALHOST_ONLY is ignored).
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')


class _ForeignWatch:
    """Check the graph for foreign publishers now and then (wall-clock throttled)."""

    def __init__(self, node, graph_nodes, domain_id: int):
        from msg_tools.nodes.flow import graph_publishers
        self.node = node
        self.expected = graph_publishers(graph_nodes)
        self.domain_id = domain_id
        self._next = 0.0

    def check(self, force: bool = False) -> None:
        from msg_tools.nodes.flow import foreign_message, foreign_publisher
        now = time.monotonic()
        if not force and now < self._next:
            return
        self._next = now + FOREIGN_CHECK_PERIOD
        found = foreign_publisher(self.node, self.expected)
        if found is not None:
            raise GraphError(foreign_message(*found, self.domain_id))


def _no_wait_for() -> Parameter:
    # An empty string array must be typed explicitly (rclpy cannot infer it from []).
    return Parameter('wait_for', Parameter.Type.STRING_ARRAY, [])


def run_one_process(params, out_dir: Optional[Path], progress: Optional[Callable] = None,
                    domain_id: Optional[int] = None, **kwargs) -> Dict:
    """Run the graph in this process; see :func:`_run_one_process` for the arguments.

    ``domain_id``: the DDS domain to join on purpose; None: the user's ``ROS_DOMAIN_ID`` if set,
    else a private domain no one else on the host uses (held for the run).

    BLAS runs with the process's thread setting: one thread under the command line, as in the
    node processes and the replay, so they round alike (msg_tools/blas.py).
    """
    from msg_tools.domain import resolve_domain
    with resolve_domain(domain_id) as lease:
        return _run_one_process(params, out_dir, progress, domain_id=lease.domain_id, **kwargs)


def _run_one_process(params, out_dir: Optional[Path], progress: Optional[Callable] = None,
                     stall_timeout: float = 30.0, record: bool = True,
                     executor_kind: str = 'events', road_source=None,
                     domain_id: int = 0) -> Dict:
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
    domain_id : int
        The DDS domain (already chosen by :func:`run_one_process`).

    The summary's ``stream`` entry holds ``blocks_published``, ``samples_published`` and
    ``domain_id``.
    """
    from fatigue_node.nodes.fatigue import FatigueNode
    from suspension_sim.nodes.mount_force import MountForceNode
    from suspension_sim.nodes.road_profile import RoadProfileNode
    from suspension_sim.nodes.vehicle_sim import VehicleSimNode
    from suspension_fatigue.pipeline import add_upstream_validity

    _ensure_localhost_discovery()
    road_params = dict(params['road_profile'])
    consumers = ['fatigue'] + (['recorder'] if record else [])
    road_params['flow_consumers'] = tuple(consumers)
    # Stream only once vehicle_sim (and the recorder) subscribe: nothing recorded is missed.
    road_params['min_subscribers'] = max(road_params['min_subscribers'], 2 if record else 1)
    ctx = Context()
    rclpy.init(context=ctx, args=[], domain_id=domain_id)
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
        mounts = MountForceNode(context=ctx, parameter_overrides=parameter_overrides(
            params['mount_force']), vehicle_params=params['vehicle_sim'])
        nodes.append(mounts)
        vehicle = VehicleSimNode(context=ctx, parameter_overrides=parameter_overrides(
            params['vehicle_sim']))
        nodes.append(vehicle)
        # In one process matching is immediate: min_subscribers gates the source, and the
        # graph loop below (not the source) checks for foreign publishers.
        road_params.pop('wait_for', None)
        road = RoadProfileNode(context=ctx,
                               parameter_overrides=parameter_overrides(road_params) +
                               [_no_wait_for()], source=road_source)
        nodes.append(road)
        for n in nodes:
            executor.add_node(n)
        watch = _ForeignWatch(road, [n for n in PIPELINE_NODES if record or n != 'recorder'],
                              domain_id)
        watch.check(force=True)
        last_progress_wall = time.monotonic()
        last_acked = None
        while True:
            executor.spin_once(timeout_sec=0.05)
            watch.check()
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
        watch.check(force=True)
        # The same end-of-stream closing as offline replay (OfflinePipeline.finish).
        summary = fatigue.stage.finish(residue=params['fatigue']['residue'])
        add_upstream_validity(summary, vehicle.stage, mounts.stage)
        summary.setdefault('stream', {})
        summary['stream'].update({'blocks_published': road.blocks_published,
                                  'samples_published': road.samples_published,
                                  'domain_id': domain_id})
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


def _node_command(exe: str, entry_points: Optional[Dict[str, str]] = None) -> List[str]:
    """The command that starts node executable ``exe``.

    Its console script next to this interpreter (``<venv>/bin/<exe>``) when there is one, else
    the entry point's ``module:function`` through this interpreter (e.g. a colcon install,
    whose scripts live in ``lib/suspension_fatigue``).

    Raises
    ------
    GraphError
        ``exe`` is not a node entry point of the installed distribution.
    suspension_fatigue.executables.NotInstalledError
        The distribution is not installed.
    """
    eps = node_entry_points() if entry_points is None else entry_points
    if exe not in eps:
        raise GraphError(f'node executable {exe!r} is not an entry point of the installed '
                         f'suspension_fatigue distribution (it has: {", ".join(eps)}); '
                         'reinstall it (pip install -e .)')
    candidate = Path(sys.executable).parent / exe
    if candidate.exists():
        return [str(candidate)]
    module, _, func = eps[exe].partition(':')
    func = func.strip() or 'main'
    return [sys.executable, '-c',
            f'import sys; from {module.strip()} import {func}; sys.exit({func}())']


def run_multi_process(params, out_dir: Optional[Path], progress: Optional[Callable] = None,
                      record: bool = True, discovery_timeout: float = 60.0,
                      stall_timeout: float = 60.0, env: Optional[Dict] = None,
                      log_dir: Optional[Path] = None, domain_id: Optional[int] = None) -> Dict:
    """Run every node as its own process (console scripts); return the final damage values.

    ``domain_id``: the DDS domain to join on purpose; None: ``ROS_DOMAIN_ID`` of ``env`` (or
    of this process) if set, else a private domain no one else on the host uses, held until
    every node process has ended. The children get it as ``ROS_DOMAIN_ID``.

    Returns a dict with ``final_damage`` ({channel: value} of the last ``fatigue/damage``
    block), ``t_last``, ``blocks`` (damage blocks received), ``stream_wall_s`` (wall time
    from starting the source to the last damage block, i.e. without process start-up and
    discovery) and ``domain_id``.
    """
    from msg_tools.domain import resolve_domain
    env = dict(os.environ if env is None else env)
    with resolve_domain(domain_id, env=env) as lease:
        env['ROS_DOMAIN_ID'] = str(lease.domain_id)
        return _run_multi_process(params, out_dir, progress, record, discovery_timeout,
                                  stall_timeout, env, log_dir, lease.domain_id)


def _run_multi_process(params, out_dir, progress, record, discovery_timeout, stall_timeout,
                       env, log_dir, domain_id: int) -> Dict:
    from diagnostic_msgs.msg import KeyValue
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray
    from std_srvs.srv import Trigger

    from msg_tools.blocks import from_block
    from msg_tools.nodes.common import PIPELINE_QOS
    from msg_tools.nodes.flow import ACK_QOS, StartGate

    # The graph's nodes (msg_tools.nodes.flow.PIPELINE_NODES; node name = executable name, its
    # command from the installed entry points), consumers first, the source last.
    exes = [e for e in reversed(PIPELINE_NODES) if record or e != 'recorder']
    entry_points = node_entry_points()
    commands = {exe: _node_command(exe, entry_points) for exe in exes}   # fail before starting
    _ensure_localhost_discovery(env)
    tmp = Path(tempfile.mkdtemp(prefix='sf_graph_'))
    params_file = tmp / 'params.yaml'
    waited = [e for e in exes if e != 'road_profile']
    tree = params.as_tree()
    tree['road_profile']['autostart'] = False
    tree['road_profile']['flow_consumers'] = ['fatigue'] + (['recorder'] if record else [])
    tree['road_profile']['min_subscribers'] = 2 if record else 1
    tree['road_profile']['wait_for'] = waited
    tree['road_profile']['exit_when_done'] = False       # this runner stops the nodes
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
    procs: Dict[str, subprocess.Popen] = {}
    logs = {}
    log_dir = Path(log_dir) if log_dir else tmp
    ctx = Context()
    rclpy.init(context=ctx, args=[], domain_id=domain_id)
    node = None
    try:
        for exe in exes:
            logs[exe] = open(log_dir / f'{exe}.log', 'w')
            procs[exe] = subprocess.Popen(
                commands[exe] + ['--ros-args', '--params-file', str(params_file)],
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
        # The source's own start gate, plus this monitor's readers: writer-side matches each
        # node reports (a reader seeing a writer does not prove the writer sees the reader;
        # without them the first blocks could be lost downstream).
        gate = StartGate(node, waited, extra_readers={'/fatigue/damage': 1, '/pipeline/ack': 1})
        watch = _ForeignWatch(node, exes, domain_id)
        start = node.create_client(Trigger, '/road_profile/start')
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        # The timeout counts from the last progress (a node appearing or matching): node
        # start-up (imports, the plate model) takes seconds per process on a loaded machine.
        deadline = time.monotonic() + discovery_timeout
        last_missing = None
        while True:
            executor.spin_once(timeout_sec=0.05)
            _check_alive(procs, log_dir)
            watch.check()
            missing = gate.missing()
            if missing != last_missing:
                last_missing = missing
                deadline = time.monotonic() + discovery_timeout
            if not missing and start.service_is_ready():
                break
            if time.monotonic() > deadline:
                waiting = '; '.join(missing) or 'the road_profile/start service'
                raise GraphError(f'the node graph made no discovery progress for '
                                 f'{discovery_timeout:g} s (domain {domain_id}); still waiting '
                                 f'for {waiting}')
        watch.check(force=True)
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
            watch.check()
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
        watch.check(force=True)
        last = damage[-1]
        return {'final_damage': dict(zip(last.channels, last.samples[-1].tolist())),
                't_last': float(last.t[-1]), 'blocks': len(damage),
                'stream_wall_s': time.monotonic() - stream_wall0, 'domain_id': domain_id}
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
