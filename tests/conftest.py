"""Shared fixtures: a private rclpy Context per test, isolated DDS domain and logs."""
from __future__ import annotations

import itertools
import os
import time

import pytest

_domain_counter = itertools.count()


def _next_domain_id() -> int:
    # Valid ROS_DOMAIN_ID 0..232 (Fast DDS port arithmetic). Spread by process id so that
    # parallel pytest processes on one machine do not share a domain.
    base = 10 + (os.getpid() * 7) % 150
    return base + next(_domain_counter) % 70


@pytest.fixture
def ros_env(tmp_path, monkeypatch):
    """Environment for anything ROS: own domain id, own log dir, localhost-only discovery."""
    domain = _next_domain_id()
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain))
    monkeypatch.setenv('ROS_LOG_DIR', str(tmp_path / 'ros_log'))
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    return {'domain_id': domain, 'log_dir': tmp_path / 'ros_log'}


@pytest.fixture
def ros_context(ros_env):
    """A private, initialised rclpy Context (shut down after the test)."""
    import rclpy
    from rclpy.context import Context

    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_env['domain_id'])
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)


def spin_until(executor, condition, timeout_sec: float = 10.0, step_sec: float = 0.02):
    """Spin ``executor`` until ``condition()`` is true; raise TimeoutError at the deadline.

    No bare sleeps: each iteration waits inside ``spin_once`` for work.
    """
    deadline = time.monotonic() + timeout_sec
    while not condition():
        if time.monotonic() > deadline:
            raise TimeoutError(f'condition not met within {timeout_sec} s')
        executor.spin_once(timeout_sec=step_sec)
    return True


@pytest.fixture
def spin():
    """The :func:`spin_until` helper as a fixture."""
    return spin_until
