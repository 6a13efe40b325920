"""Access to the optional C extensions (``fatigue_node/_kernels.c``, ``fatigue_node/_welch.c``).

The install builds them when a C compiler is present (``setup.py``, ``optional=True``); every
caller has a numpy implementation to fall back to. Callers ask through :func:`kernels` at use
time (``compiled.kernels()``, ``compiled.welch()``), so a test can switch them off with
monkeypatch.
"""
from __future__ import annotations

import functools
import importlib

__all__ = ['kernels', 'welch']


@functools.lru_cache(maxsize=None)
def _module(name: str):
    # Imported once: callers ask per block, and a failed import would otherwise be retried.
    try:
        return importlib.import_module(name)
    except ImportError:
        return None


def kernels():
    """``fatigue_node._kernels`` (rainflow, S-N, stress, checks), or None when not built."""
    return _module('fatigue_node._kernels')


def welch():
    """``fatigue_node._welch`` (the native Welch worker), or None when not built."""
    return _module('fatigue_node._welch')
