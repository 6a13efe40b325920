"""Access to the optional C kernels (:mod:`fatigue_node._kernels`, ``fatigue_node/_kernels.c``).

The install builds them when a C compiler is present (``setup.py``, ``optional=True``); every
caller has a numpy implementation to fall back to. Callers ask through :func:`kernels` at use
time (``compiled.kernels()``), so a test can switch the kernels off with monkeypatch.
"""
from __future__ import annotations

import functools
import importlib

__all__ = ['kernels']


@functools.lru_cache(maxsize=1)
def kernels():
    """The C extension module, or None when it was not built (looked up once: callers ask
    per block, and a failed import would otherwise be retried every time)."""
    try:
        return importlib.import_module('fatigue_node._kernels')
    except ImportError:
        return None
