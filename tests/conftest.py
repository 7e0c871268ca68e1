"""Shared test helpers: free loopback ports, process-group cleanup, running the CLI."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time

import pytest

from birdie.bus.session import free_loopback_port
from birdie.drivers.camera import compiled as camera_kernels
from birdie.estimation import compiled as estimation_kernels


def pytest_sessionstart(session: pytest.Session) -> None:
    """Compile the numba kernels (estimator, detector) into their cache before any test
    starts a node: on a fresh clone the first process would compile them (seconds on 2
    cores) inside some test's readiness timeout."""
    estimation_kernels.warm_up()
    camera_kernels.warm_up()


def free_tcp_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago (the project's one helper)."""
    return free_loopback_port()


def wait_alive(session, name: str, timeout: float = 30.0) -> None:
    """Wait until node ``name`` holds its liveliness token (AssertionError after timeout)."""
    from birdie.bus import keys

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        replies = session.liveliness().get(keys.node_liveliness(name), timeout=0.5)
        if any(r.ok is not None for r in replies):
            return
        time.sleep(0.1)
    raise AssertionError(f"node {name} never became alive")


def kill_group(proc: subprocess.Popen, timeout: float = 5.0) -> None:
    """SIGINT, then SIGKILL, the process group of a process started with start_new_session."""
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, signal.SIGINT)
        except ProcessLookupError:
            return
        deadline = time.monotonic() + timeout
        while proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=timeout)


def run_birdie(*argv: str, timeout: float) -> subprocess.CompletedProcess:
    """``birdie ARGV...`` in its own process group, stdout and stderr captured as text;
    the group is cleaned up whatever happens (a timeout raises TimeoutExpired)."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "birdie.launch.cli", *argv],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        stdout, stderr = proc.communicate(timeout=timeout)
    finally:
        kill_group(proc)
    return subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr)


@pytest.fixture
def endpoint() -> str:
    """A fresh ``tcp/127.0.0.1:<port>`` endpoint for a test's router."""
    return f"tcp/127.0.0.1:{free_tcp_port()}"
