"""one_blas_thread (the study's tasks) limits numpy's and scipy's own BLAS builds, whatever was
imported before; elsewhere the BLAS thread count changes only the rounding.
"""
import json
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
    """Runs and replays keep the process's BLAS setting (no limit forced): 1 and 8 BLAS threads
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
