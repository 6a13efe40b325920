"""One BLAS thread for every BLAS library the stages use (pure: no rclpy).

Used by the study's tasks only (``suspension_fatigue.study.run_scenario``): a pool of P
processes is the parallelism there (P x P BLAS threads would oversubscribe the cores), and it
makes the pool, Dask workers and the calling process give identical tables on any core count
(the models' build rounds differently with many BLAS threads). Runs, nodes and replays keep
the process's own setting (``OPENBLAS_NUM_THREADS``): the same setting rounds alike, so a
replay still reproduces its live run bit for bit (docs/performance.md, "suspension_sim").
The one exception: the nonlinear vehicle's simulator (``suspension_sim.nonlinear``) enters it
around each block (its products are small; docs/vehicle.md, "Nonlinear vehicle").

numpy and scipy each ship their own OpenBLAS build; scipy's is loaded only when ``scipy.linalg``
(or a module using it) is first imported. ``threadpoolctl.threadpool_limits`` limits the
libraries loaded when it is entered, so a limit entered before scipy's BLAS is loaded does not
reach it: a process that imports scipy inside the limit (e.g. a spawned study worker building
its first model) would then discretize with two BLAS threads and round differently from one
that imported scipy before. :func:`one_blas_thread` loads both first.
"""
from __future__ import annotations

import functools

__all__ = ['one_blas_thread']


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
