"""Helpers for the launcher's tests: write launch files around ``fake_node.py``, run the
launcher as a real process in its own group, read the nodes' event log, check pids."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tests.conftest import free_tcp_port, kill_group

FAKE_NODE = str(Path(__file__).with_name("fake_node.py"))


def toml_value(value: Any) -> str:
    """A TOML literal for a string, number, bool, list or table (inline)."""
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{k} = {toml_value(v)}" for k, v in value.items()) + " }"
    if isinstance(value, list | tuple):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    return json.dumps(value)


def fake_node(name: str, events: Path, *flags: str, **fields: Any) -> dict[str, Any]:
    """A ``[[node]]`` table running fake_node.py with ``flags``, logging to ``events``."""
    command = [sys.executable, FAKE_NODE, "--events", str(events), *flags]
    return {"name": name, "command": command, **fields}


def launch_text(nodes: Sequence[dict[str, Any]], **launch: Any) -> str:
    """Launch-file text with a ``[launch]`` table and the given ``[[node]]`` tables."""
    lines = ["[launch]", *(f"{k} = {toml_value(v)}" for k, v in launch.items())]
    for node in nodes:
        lines += ["", "[[node]]", *(f"{k} = {toml_value(v)}" for k, v in node.items())]
    return "\n".join(lines) + "\n"


@dataclass(frozen=True)
class Event:
    """One line of the event log: node ``name`` did ``what`` as ``pid`` at ``t_ns``."""

    name: str
    what: str
    pid: int
    t_ns: int


def read_events(path: Path) -> list[Event]:
    """The event log, in file order (each line is appended atomically)."""
    if not path.exists():
        return []
    out = []
    for line in path.read_text().splitlines():
        name, what, pid, t_ns = line.split()
        out.append(Event(name, what, int(pid), int(t_ns)))
    return out


def find(events: Sequence[Event], name: str, what: str) -> list[Event]:
    """The events of node ``name`` of kind ``what``."""
    return [e for e in events if e.name == name and e.what == what]


def wait_for(predicate: Callable[[], Any], timeout: float, what: str) -> Any:
    """Poll ``predicate`` until it returns something truthy; fail after ``timeout`` [s]."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def pid_gone(pid: int) -> bool:
    """Whether ``pid`` no longer runs (absent, or a zombie nobody reaped yet)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return True
    return stat.rpartition(")")[2].split()[0] == "Z"


def router_endpoint() -> str:
    """A fresh loopback router endpoint."""
    return f"tcp/127.0.0.1:{free_tcp_port()}"


def birdie_argv(*args: str) -> list[str]:
    """The argv of ``birdie ARGS...`` with this interpreter."""
    return [sys.executable, "-m", "birdie.launch.cli", *args]


@contextlib.contextmanager
def running_launcher(
    launch_file: Path, *args: str, events: Path | None = None, env: dict[str, str] | None = None
) -> Iterator[subprocess.Popen]:
    """``birdie launch FILE ARGS`` as a real process in its own group, output in
    ``<file>.out``; on exit the launcher's group and every node pid in ``events`` are killed."""
    out = launch_file.with_suffix(".out").open("wb")
    proc = subprocess.Popen(
        birdie_argv("launch", str(launch_file), *args),
        stdout=out,
        stderr=subprocess.STDOUT,
        stdin=subprocess.DEVNULL,
        start_new_session=True,
        env={**os.environ, **(env or {})},
    )
    try:
        yield proc
    finally:
        kill_group(proc)
        out.close()
        for event in read_events(events) if events else []:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(event.pid, signal.SIGKILL)


def output_of(launch_file: Path) -> str:
    """What the launcher printed so far."""
    return launch_file.with_suffix(".out").read_text(errors="replace")
