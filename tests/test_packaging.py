"""The package builds with colcon and its node executables are found the way `ros2 run` finds
them: ``<prefix>/lib/suspension_fatigue/<exe>`` where the prefix comes from the ament index on
``AMENT_PREFIX_PATH`` (``docs/ros2_toolchain.md``).
"""
from __future__ import annotations

import importlib.util
import os
import re
import select
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

import suspension_fatigue
from suspension_fatigue.executables import node_entry_points

REPO = Path(__file__).resolve().parents[1]
VENV_BIN = Path(sys.executable).parent
PKG = 'suspension_fatigue'


#: Node executable -> 'module:function', from the installed entry points (the one list is
#: setup.py's NODES; tests/test_one_source.py checks the installed copy against it).
NODES = node_entry_points()


def test_versions_agree():
    xml_version = ET.parse(REPO / 'package.xml').getroot().findtext('version')
    setup_version = re.search(r"version='([^']+)'", (REPO / 'setup.py').read_text()).group(1)
    assert xml_version == setup_version == suspension_fatigue.__version__


def test_package_xml_dependencies():
    root = ET.parse(REPO / 'package.xml').getroot()
    assert root.get('format') == '3'
    execs = {e.text for e in root.findall('exec_depend')}
    for dep in ('rclpy', 'std_msgs', 'geometry_msgs', 'nav_msgs', 'diagnostic_msgs',
                'rosgraph_msgs', 'std_srvs', 'python3-numpy', 'python3-scipy', 'python3-yaml'):
        assert dep in execs, dep
    assert 'python3-pytest' in {e.text for e in root.findall('test_depend')}
    assert root.find('export/build_type').text == 'ament_python'


@pytest.fixture(scope='module')
def colcon_install(tmp_path_factory):
    base = tmp_path_factory.mktemp('colcon')
    colcon = VENV_BIN / 'colcon'
    if not colcon.exists():
        pytest.fail(f'colcon is not installed in the project venv ({colcon}); run make test')
    proc = subprocess.run(
        [str(colcon), '--log-base', str(base / 'log'), 'build', '--base-paths', str(REPO),
         '--build-base', str(base / 'build'), '--install-base', str(base / 'install'),
         '--packages-select', PKG],
        cwd=base, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return base / 'install'


def _ros2_run_env(install, ros_env):
    prefix = install / PKG
    env = dict(os.environ)
    # What `. install/setup.sh` does, plus the venv appended (the wheels do not set it).
    env['AMENT_PREFIX_PATH'] = os.pathsep.join([str(prefix), sys.prefix])
    site = prefix / 'lib' / f'python{sys.version_info.major}.{sys.version_info.minor}' / \
        'site-packages'
    env['PYTHONPATH'] = os.pathsep.join([str(site)] + [p for p in
                                                       env.get('PYTHONPATH', '').split(
                                                           os.pathsep) if p])
    env['ROS_DOMAIN_ID'] = str(ros_env['domain_id'])
    env['ROS_LOG_DIR'] = str(ros_env['log_dir'])
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONUNBUFFERED'] = '1'
    env['RCUTILS_LOGGING_BUFFERED_STREAM'] = '0'     # every log line reaches the pipe at once
    return env


def _ros2_run_lookup(install, exe, env):
    """Resolve an executable exactly as `ros2 run` does: ament index -> prefix/lib/pkg/exe."""
    code = ('import sys, os; from ament_index_python.packages import get_package_prefix; '
            f'p = get_package_prefix({PKG!r}); '
            f'print(os.path.join(p, "lib", {PKG!r}, sys.argv[1]))')
    out = subprocess.run([sys.executable, '-c', code, exe], env=env, capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    return Path(out.stdout.strip())


def test_colcon_install_layout(colcon_install):
    prefix = colcon_install / PKG
    assert (prefix / 'share/ament_index/resource_index/packages' / PKG).is_file()
    assert (prefix / 'share' / PKG / 'package.xml').is_file()
    for name in ('thesis_vehicle.yaml', 'light_truck_battery_box.yaml'):
        # the one params file (the packaged one), installed for --params-file users
        installed = prefix / 'share' / PKG / 'config' / name
        assert installed.is_file(), name
        assert installed.read_bytes() == (REPO / PKG / 'data' / name).read_bytes(), name
    for exe in NODES:
        assert (prefix / 'lib' / PKG / exe).is_file(), exe


def _tiny_bag(path):
    import numpy as np
    from rclpy.serialization import serialize_message

    from msg_tools.bag import BagWriter
    from msg_tools.blocks import to_block
    with BagWriter(path) as bag:
        bag.add_topic('/road/profile', 'std_msgs/msg/Float64MultiArray')
        for k in range(3):
            s = np.column_stack([(k * 10 + np.arange(10)) * 0.001, np.zeros(10)])
            bag.write('/road/profile', serialize_message(to_block(s, ('t', 'x'))),
                      log_time_ns=k * 10_000_000)
    return path


def _module_exists(target):
    return importlib.util.find_spec(target.split(':')[0]) is not None


@pytest.mark.parametrize('exe', sorted(NODES))
@pytest.mark.subprocess
def test_ros2_run_finds_and_starts_node(colcon_install, ros_env, exe, tmp_path):
    if not _module_exists(NODES[exe]):
        pytest.fail(f'node module {NODES[exe]} does not exist')
    env = _ros2_run_env(colcon_install, ros_env)
    path = _ros2_run_lookup(colcon_install, exe, env)
    assert path == colcon_install / PKG / 'lib' / PKG / exe
    assert os.access(path, os.X_OK)
    params = colcon_install / PKG / 'share' / PKG / 'config' / 'thesis_vehicle.yaml'
    extra = []
    if exe == 'replay':                 # replay needs a bag to play: a tiny one
        extra = ['-p', f'bag:={_tiny_bag(tmp_path / "bag")}', '-p', 'rate:=0.001']
    elif exe == 'recorder':
        extra = ['-p', f'output_dir:={tmp_path / "rec"}']
    proc = subprocess.Popen([str(path), '--ros-args', '--params-file', str(params)] + extra,
                            env=env, cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, bufsize=0)
    out = b''
    try:
        # Raw reads of the pipe (a buffered readline can hold the line select() waits for).
        deadline = time.monotonic() + 60.0
        ready = False
        while time.monotonic() < deadline and not ready:
            r, _, _ = select.select([proc.stdout], [], [], 0.5)
            if r:
                chunk = os.read(proc.stdout.fileno(), 65536)
                if not chunk:
                    break
                out += chunk
                ready = f'{exe} ready'.encode() in out
        seen = [out.decode(errors='replace')]
        assert ready, (f'{exe} did not report ready (exit code {proc.poll()}); output:\n' +
                       ''.join(seen))
        proc.send_signal(signal.SIGINT)
        rc = proc.wait(timeout=20)
        assert rc in (0, -signal.SIGINT, 130), f'{exe} exited with {rc}:\n' + ''.join(seen)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stdout.close()


#: The README's `ros2 run` order (README.md, "A tour").
README_ORDER = ('road_profile', 'vehicle_sim', 'mount_force', 'fatigue', 'recorder')


@pytest.mark.subprocess
def test_readme_ros2_run_sequence_completes_by_itself(colcon_install, ros_env, tmp_path):
    """The README's recipe: colcon build, then every node started by hand in the README's
    order with `<node> --ros-args --params-file config/thesis_vehicle.yaml` (plus a short
    duration and the recorder's output directory). The source waits for the whole graph,
    streams, and exits by itself with 0; the bag holds the whole duration.
    """
    from rosbags.highlevel import AnyReader

    env = _ros2_run_env(colcon_install, ros_env)
    params = REPO / 'config' / 'thesis_vehicle.yaml'
    duration, block = 3, 1000
    bag = tmp_path / 'bag'
    extra = {'road_profile': ['-p', f'duration:={float(duration)}'],
             'recorder': ['-p', f'output_dir:={bag}']}
    procs, logs = {}, {}
    wall0 = time.monotonic()
    try:
        for exe in README_ORDER:
            path = _ros2_run_lookup(colcon_install, exe, env)
            logs[exe] = open(tmp_path / f'{exe}.log', 'wb')
            procs[exe] = subprocess.Popen(
                [str(path), '--ros-args', '--params-file', str(params)] + extra.get(exe, []),
                env=env, cwd=tmp_path, stdout=logs[exe], stderr=subprocess.STDOUT)
        try:
            rc = procs['road_profile'].wait(timeout=180)
        except subprocess.TimeoutExpired:
            rc = None
        wall = time.monotonic() - wall0
        road_log = (tmp_path / 'road_profile.log').read_text(errors='replace')
        assert rc == 0, f'road_profile did not exit by itself with 0 ({rc}):\n{road_log}'
        assert 'start gate open' in road_log and 'exiting (exit_when_done)' in road_log
        for exe in README_ORDER[1:]:
            assert procs[exe].poll() is None, (exe, (tmp_path / f'{exe}.log').read_text())
            procs[exe].send_signal(signal.SIGINT)
        for exe in README_ORDER[1:]:
            code = procs[exe].wait(timeout=30)
            assert code in (0, -signal.SIGINT, 130), \
                (exe, code, (tmp_path / f'{exe}.log').read_text(errors='replace'))
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
                p.wait()
        for f in logs.values():
            f.close()
    print(f'README sequence: {wall:.1f} s wall until road_profile exited')
    assert (bag / 'metadata.yaml').is_file()
    with AnyReader([bag]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        for topic in ('/road/profile', '/vehicle/body_motion', '/mounts/forces',
                      '/fatigue/damage'):
            assert counts.get(topic) == duration * 1000 // block, (topic, counts)
        conns = [c for c in reader.connections if c.topic == '/fatigue/damage']
        rows = []
        for conn, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            n = msg.layout.dim[0].size
            rows.append(np.asarray(msg.data).reshape(n, -1))
            channels = msg.layout.dim[1].label.split(',')
    data = np.vstack(rows)
    # One damage row per block (its last sample): the whole duration, in order.
    np.testing.assert_array_equal(np.rint(data[:, 0] / 0.001).astype(int),
                                  np.arange(1, duration * 1000 // block + 1) * block - 1)
    # The fatigue node reports damage: every probe's provisional damage at the end is > 0.
    cols = [i for i, c in enumerate(channels) if c.endswith('_damage_provisional')]
    assert cols and np.all(data[-1, cols] > 0), dict(zip(channels, data[-1]))
