"""The ``main(args=None)`` of every node: init, spin, one-line errors, clean shutdown.

A bad parameter (our schema's ``ParameterError``, rclpy's range/type checks) or a bad input
file ends the process with one readable line on stderr and exit code 2, not a traceback;
Ctrl-C and an external shutdown end it cleanly with 0. A node whose work ends (the source
with ``exit_when_done``) spins with :func:`spin_until` and returns 0 by itself.
"""
from __future__ import annotations

import sys
from typing import Callable, Optional

import rclpy
from rclpy.exceptions import (InvalidParameterTypeException, InvalidParameterValueException,
                              ParameterException)
from rclpy.executors import ExternalShutdownException

from msg_tools.errors import SuspensionFatigueError

USER_ERRORS = (SuspensionFatigueError, InvalidParameterValueException,
               InvalidParameterTypeException, ParameterException)


def spin_until(node, done: Callable[[], bool], step_sec: float = 0.1) -> None:
    """Spin ``node`` (on its context) until ``done()`` or the context shuts down.

    For a node whose process ends by itself (the source with ``exit_when_done``); each step
    waits inside ``spin_once`` for work, no sleeping.
    """
    from rclpy.executors import SingleThreadedExecutor
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    try:
        while node.context.ok() and not done():
            executor.spin_once(timeout_sec=step_sec)
    finally:
        executor.remove_node(node)
        executor.shutdown()


def run_node(factory: Callable[[], object], name: str, args=None,
             spin: Optional[Callable[[object], None]] = None) -> int:
    """Create the node with ``factory()`` and spin it (or call ``spin(node)``); exit code."""
    from msg_tools.blas import use_one_blas_thread
    use_one_blas_thread()               # every node process: msg_tools/blas.py says why
    rclpy.init(args=args)
    node = None
    try:
        node = factory()
        (spin or rclpy.spin)(node)
        return 0
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    except USER_ERRORS as exc:
        print(f'{name}: error: {exc}', file=sys.stderr)
        return 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
