"""Endpoints at the edge: a router port already taken, a router that is not running.

Each case runs the real ``birdie`` command in its own process group (cleaned up whatever
happens) and checks for one line of error, naming the endpoint, in bounded time.
"""

from __future__ import annotations

import socket
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from birdie.bus.session import CONNECT_TIMEOUT_S
from tests.conftest import free_tcp_port, run_birdie

LAUNCH_DIR = Path(__file__).resolve().parents[2] / "launch" / "files"


@pytest.fixture
def taken_endpoint() -> Iterator[str]:
    """``tcp/127.0.0.1:P`` with P held by a listening socket of this test."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        sock.listen()
        yield f"tcp/127.0.0.1:{sock.getsockname()[1]}"


def _one_error_line(stderr: str) -> str:
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert len(lines) == 1, stderr
    assert "Traceback" not in stderr and ".rs:" not in stderr, stderr
    return lines[0]


@pytest.mark.parametrize(
    "argv",
    [
        ("router", "--listen", "{endpoint}"),
        ("launch", str(LAUNCH_DIR / "demo.toml"), "--router", "{endpoint}", "--duration", "5"),
        ("rally", "--serves", "1", "--router", "{endpoint}", "--out", "{tmp}"),
    ],
    ids=["router", "launch", "rally"],
)
def test_a_router_port_already_taken_is_one_line_naming_it(
    argv: tuple[str, ...], taken_endpoint: str, tmp_path: Path
) -> None:
    """Hosting the router on a port another process listens on fails at once with one
    line that names the endpoint and says it is in use; no node is started."""
    filled = [a.format(endpoint=taken_endpoint, tmp=tmp_path / "out") for a in argv]
    started = time.monotonic()
    result = run_birdie(*filled, timeout=60)
    assert result.returncode == 1, result.stderr
    line = _one_error_line(result.stderr)
    prefix = f"birdie {argv[0]}: error: cannot open zenoh session: cannot listen on"
    assert line.startswith(f"{prefix} {taken_endpoint}: the address is already in use"), line
    assert "started pid" not in result.stdout
    assert time.monotonic() - started < 30


@pytest.mark.parametrize(
    "argv",
    [("topic", "list"), ("demo-listener",), ("launch", str(LAUNCH_DIR / "demo.toml"))],
    ids=["topic-list", "node", "launch-external-router"],
)
def test_a_router_that_is_not_running_is_one_line_in_bounded_time(argv: tuple[str, ...]) -> None:
    """``--connect`` to an endpoint nobody listens on ends within the connect timeout
    with one line naming the endpoint."""
    dead = f"tcp/127.0.0.1:{free_tcp_port()}"
    started = time.monotonic()
    result = run_birdie(*argv, "--connect", dead, timeout=CONNECT_TIMEOUT_S + 20)
    took = time.monotonic() - started
    assert result.returncode == 1, result.stderr
    line = _one_error_line(result.stderr)
    prefix = f"birdie {argv[0]}: error: cannot open zenoh session: no router accepted"
    assert line.startswith(f"{prefix} a connection at {dead} within {CONNECT_TIMEOUT_S:g} s"), line
    assert CONNECT_TIMEOUT_S - 0.5 < took < CONNECT_TIMEOUT_S + 15
