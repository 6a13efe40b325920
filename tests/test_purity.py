"""The maths lives in pure modules: nothing outside */nodes/ imports rclpy (architecture.md)."""
import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
ROS_ONLY = ('rclpy', 'rcl_interfaces', 'rosidl_runtime_py')


def _imports(path):
    tree = ast.parse(path.read_text(), filename=str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node.module


def test_no_rclpy_outside_nodes():
    offenders = []
    for pkg in ('suspension_sim', 'fatigue_node', 'msg_tools', 'suspension_fatigue'):
        for path in (REPO / pkg).rglob('*.py'):
            if 'nodes' in path.relative_to(REPO).parts:
                continue
            # The CLI's `run` orchestration starts nodes; it imports them, not rclpy itself,
            # at module level (checked here too).
            for mod in _imports(path):
                if mod.split('.')[0] in ROS_ONLY:
                    offenders.append(f'{path.relative_to(REPO)} imports {mod}')
    assert not offenders, offenders
