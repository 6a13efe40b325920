"""The package builds with colcon and its node executables are found the way `ros2 run` finds
them: ``<prefix>/lib/suspension_fatigue/<exe>`` where the prefix comes from the ament index on
``AMENT_PREFIX_PATH`` (``../shared/ros2_toolchain.md``)."""
from __future__ import annotations

import ast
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

import pytest

import suspension_fatigue

REPO = Path(__file__).resolve().parents[1]
VENV_BIN = Path(sys.executable).parent
PKG = 'suspension_fatigue'


def _setup_py_nodes():
    tree = ast.parse((REPO / 'setup.py').read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Assign) and getattr(node.targets[0], 'id', None) == 'NODES':
            return ast.literal_eval(node.value)
    raise AssertionError('setup.py has no NODES dict')


NODES = _setup_py_nodes()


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
    assert (prefix / 'share' / PKG / 'config' / 'thesis_vehicle.yaml').is_file()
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
