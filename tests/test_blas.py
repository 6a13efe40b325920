"""one_blas_thread limits numpy's and scipy's own BLAS builds, whatever was imported before."""
import json
import subprocess
import sys

PROBE = r'''
import json
from msg_tools.blas import one_blas_thread
with one_blas_thread():
    from threadpoolctl import threadpool_info
    info = [(i['filepath'], i['num_threads']) for i in threadpool_info()
            if i['user_api'] == 'blas']
print(json.dumps(info))
'''


def test_every_blas_library_runs_on_one_thread_in_a_fresh_process():
    # A fresh interpreter: scipy's BLAS is not loaded before the limit is entered (the case
    # of a spawned study worker), so this checks that one_blas_thread loads it first.
    out = subprocess.run([sys.executable, '-c', PROBE], capture_output=True, text=True,
                         check=True, timeout=120)
    info = json.loads(out.stdout.strip().splitlines()[-1])
    assert len(info) >= 2, info                       # numpy's and scipy's OpenBLAS
    assert all(n == 1 for _, n in info), info
