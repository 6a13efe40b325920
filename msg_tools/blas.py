"""One BLAS thread for every BLAS library the stages use (pure: no rclpy).

Every process of the tool runs BLAS on one thread: the command line (``suspension-fatigue``,
:func:`use_one_blas_thread` before a command runs) and every node process
(:func:`msg_tools.nodes.main.run_node`) enter it for the rest of the process, and the study's
tasks (``suspension_fatigue.study.run_scenario``) and the nonlinear vehicle's simulator
(``suspension_sim.nonlinear``, around each block) enter it as a context. Why: the stages'
products are small (a block's samples times a matrix of tens of columns) and gain nothing from
threads, but a product just large enough wakes OpenBLAS' worker threads, which then busy-wait:
on the shared 2-core machine the one-process graph ran 32-49x real time with the default
threads against 52-59x with one (side by side, load ~2), the models' build (the FE plate) took
1.8-2.5 s against 1.0-1.4 s, and on a robot's computer the spinning worker takes a core from
the other nodes. It also makes the pool, Dask workers and the calling process of a study give
identical tables on any core count (the models' build rounds differently with many BLAS
threads: 8 vs 1 changed the damage by 1.5e-12 relative), and a run and its replay round alike.
Library calls from Python (tests, benches) keep the process's setting unless they enter it.

numpy and scipy each ship their own OpenBLAS build; scipy's is loaded only when ``scipy.linalg``
(or a module using it) is first imported. ``threadpoolctl.threadpool_limits`` limits the
libraries loaded when it is entered, so a limit entered before scipy's BLAS is loaded does not
reach it: a process that imports scipy inside the limit (e.g. a spawned study worker building
its first model) would then discretize with two BLAS threads and round differently from one
that imported scipy before. :func:`one_blas_thread` loads both first.
"""
from __future__ import annotations

import functools
from typing import Optional

import numpy as np

__all__ = ['one_blas_thread', 'use_one_blas_thread', 'chunked_product', 'GEMM_SINGLE_THREAD_MNK']

#: OpenBLAS runs a GEMM with m n k <= 65536 * 4 multiply-adds on one thread. The stages'
#: products (tall and thin: a block's samples times a small matrix) gain nothing from threads,
#: and the thread hand-off costs milliseconds per block on a loaded machine (measured: 8 ms
#: for (500, 12) x (12, 96), 0.2 ms on one thread; the vehicle stage 3x and the mount stage 2x
#: slower with threads on 60 s of road), so :func:`chunked_product` stays below that size (for
#: callers that have not entered one thread).
GEMM_SINGLE_THREAD_MNK = 65536 * 4


def chunked_product(f: np.ndarray, M: np.ndarray, out: Optional[np.ndarray] = None) -> np.ndarray:
    """``f @ M`` (into ``out`` if given) computed in row chunks small enough for
    single-threaded BLAS (:data:`GEMM_SINGLE_THREAD_MNK`).
    """
    n, k = f.shape
    rows = max(1, GEMM_SINGLE_THREAD_MNK // max(1, k * M.shape[1]))
    if out is None:
        if n <= rows:
            return f @ M
        out = np.empty((n, M.shape[1]))
    for a in range(0, n, rows):
        np.matmul(f[a:a + rows], M, out=out[a:a + rows])
    return out


@functools.lru_cache(maxsize=1)
def _controller():
    """A ``ThreadpoolController`` of the BLAS libraries, made once after numpy's and scipy's
    are loaded (making one scans every loaded library: ~2 ms, asked at every replay).
    """
    import numpy  # noqa: F401  (numpy's OpenBLAS)
    import scipy.linalg  # noqa: F401  (scipy's own OpenBLAS, loaded by scipy.linalg)
    from threadpoolctl import ThreadpoolController
    return ThreadpoolController()


def one_blas_thread():
    """``threadpool_limits(limits=1)`` entered after numpy's and scipy's BLAS are loaded.

    Returns the limiter (a context manager; also effective at once, like
    ``threadpool_limits``): ``with one_blas_thread(): ...``. The libraries are the ones
    loaded at the first call (numpy's and scipy's, which it loads first).
    """
    return _controller().limit(limits=1)


def use_one_blas_thread() -> None:
    """One BLAS thread for the rest of this process (numpy's and scipy's OpenBLAS; calling it
    again is harmless): what the command line and every node process do before any work.
    """
    one_blas_thread()          # effective at once; not restored: the process keeps it
