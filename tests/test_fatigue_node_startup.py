"""The fatigue node started by hand with a bad parameter: one line on stderr, exit code 2.

Issue 13: ``fatigue --ros-args -p material:=UNOBTAINIUM`` died with an AttributeError
``checkpoint_path``: the stage raised before that attribute was set, and the rclpy context,
which tracks every node it created, destroyed the half-built node at shutdown.
"""
import os
import subprocess
import sys
from pathlib import Path

import pytest

CONSOLE_SCRIPT = Path(sys.executable).parent / 'fatigue'


@pytest.mark.parametrize('param, name', [
    ('material:=UNOBTAINIUM', 'fatigue.material'),
    ('knee_cycles:=0.5', 'fatigue.knee_cycles'),
    ('consumed_life_warn:=2.0', 'fatigue.consumed_life_warn'),
])
@pytest.mark.subprocess
def test_bad_parameter_one_line_exit_2(ros_env, param, name):
    r = subprocess.run([str(CONSOLE_SCRIPT), '--ros-args', '-p', param], env=dict(os.environ),
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith(f'fatigue: error: parameter {name}: expected'), lines[0]
    assert 'Traceback' not in r.stderr and 'AttributeError' not in r.stderr


def test_half_built_node_survives_context_shutdown(ros_context):
    """Deterministically what the process did by chance: the half-built node is still
    referenced (here from the traceback) when the context shuts down and destroys it.
    """
    import rclpy
    from rclpy.parameter import Parameter

    from fatigue_node.nodes.fatigue import FatigueNode
    from msg_tools.errors import ParameterError

    with pytest.raises(ParameterError, match='fatigue.material') as info:
        FatigueNode(context=ros_context,
                    parameter_overrides=[Parameter('material', value='UNOBTAINIUM')])
    tb = info.value.__traceback__
    held = []
    while tb is not None:
        obj = tb.tb_frame.f_locals.get('self')
        if isinstance(obj, FatigueNode):
            held.append(obj)
        tb = tb.tb_next
    assert held, 'the half-built node is referenced from the traceback'
    held[0].destroy_node()                        # tolerated (already released)
    rclpy.try_shutdown(context=ros_context)       # and no AttributeError from the context
