"""Shared test helpers: free loopback ports and process-group cleanup."""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import time

import pytest


def free_tcp_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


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


@pytest.fixture
def endpoint() -> str:
    """A fresh ``tcp/127.0.0.1:<port>`` endpoint for a test's router."""
    return f"tcp/127.0.0.1:{free_tcp_port()}"
