"""one_blas_thread limits numpy's and scipy's own BLAS builds, whatever was imported before; the
command line and every node process enter it; the BLAS thread count changes only the rounding.
"""
import json
import os
import subprocess
import sys

import pytest

PROBE = r'''
import json
from msg_tools.blas import one_blas_thread
with one_blas_thread():
    from threadpoolctl import threadpool_info
    info = [(i['filepath'], i['num_threads']) for i in threadpool_info()
            if i['user_api'] == 'blas']
print(json.dumps(info))
'''


@pytest.mark.subprocess
def test_every_blas_library_runs_on_one_thread_in_a_fresh_process():
    # A fresh interpreter: scipy's BLAS is not loaded before the limit is entered (the case
    # of a spawned study worker), so this checks that one_blas_thread loads it first.
    out = subprocess.run([sys.executable, '-c', PROBE], capture_output=True, text=True,
                         check=True, timeout=120)
    info = json.loads(out.stdout.strip().splitlines()[-1])
    assert len(info) >= 2, info                       # numpy's and scipy's OpenBLAS
    assert all(n == 1 for _, n in info), info


def test_blas_thread_count_changes_only_the_rounding():
    """Library calls keep the process's BLAS setting (no limit forced): 1 and 8 BLAS threads
    give the same damage to rounding (the build's expm / eig / FE solve may round differently
    with many threads), and one thread count gives the same bits twice (what a replay on the
    same machine and setting relies on).
    """
    import numpy as np
    import scipy.linalg  # noqa: F401  (scipy's own OpenBLAS loaded, so the limits reach it)
    from threadpoolctl import threadpool_limits

    from suspension_fatigue.config import load_pipeline_params
    from suspension_fatigue.pipeline import OfflinePipeline
    from suspension_sim.road import RoadProfileSource

    p = load_pipeline_params(None, [], duration=3.0)
    src = RoadProfileSource(p['road_profile'])
    blocks = []
    while (b := src.next_block()) is not None:
        blocks.append(b)

    def run(threads):
        with threadpool_limits(limits=threads, user_api='blas'):
            r = OfflinePipeline(p, start='road', keep=('mount_forces',)).run(iter(blocks))
        forces = np.vstack([b.samples for b in r.blocks['mount_forces']])
        return forces, r.summary['damage']

    f1, d1 = run(1)
    f8, d8 = run(8)
    f8b, d8b = run(8)
    assert np.array_equal(f8, f8b) and d8 == d8b
    assert np.abs(f8 - f1).max() <= 1e-10 * np.abs(f1).max()
    assert d1 > 0 and d8 == pytest.approx(d1, rel=1e-9)


ENTRY_PROBE = r'''
import json, sys
from threadpoolctl import threadpool_info

def blas_threads():
    return sorted({i['num_threads'] for i in threadpool_info() if i['user_api'] == 'blas'})

if sys.argv[1] == 'cli':
    from suspension_fatigue import cli
    code = cli.main(['replay', '/nonexistent/bag'])     # one line, exit 2, after the limit
    print(json.dumps({'code': code, 'threads': blas_threads()}))
else:
    from msg_tools.nodes.main import run_node
    seen = {}

    def factory():
        seen['threads'] = blas_threads()
        raise KeyboardInterrupt                      # a clean end (exit code 0)
    code = run_node(factory, 'probe', [])
    print(json.dumps({'code': code, 'threads': seen['threads']}))
'''


@pytest.mark.subprocess
@pytest.mark.parametrize('entry', ['cli', 'node'])
def test_the_command_line_and_every_node_process_run_one_blas_thread(entry):
    """``suspension-fatigue`` (before a command runs) and ``run_node`` (before the node is
    made) limit every BLAS library of the process to one thread (msg_tools/blas.py says why).
    """
    env = dict(os.environ, OPENBLAS_NUM_THREADS='2', ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    out = subprocess.run([sys.executable, '-c', ENTRY_PROBE, entry], capture_output=True,
                         text=True, check=True, timeout=120, env=env)
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got['threads'] == [1], got
    assert got['code'] == (2 if entry == 'cli' else 0)
