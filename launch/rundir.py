"""The run directory of a launch: where a detached graph keeps its pid, state and logs.

Layout of ``<run dir>`` (default ``$BIRDIE_RUN_DIR/<launch name>``, where
``$BIRDIE_RUN_DIR`` defaults to ``~/.local/state/birdie/runs``)::

    supervisor.pid      the supervisor's pid and start time (text: "PID TICKS")
    state.json          phase, router, and per node: state, pid, restarts, started_at, exit code
    launch.log          the supervisor's own output (all nodes, prefixed) when detached
    logs/<node>.log     each node's output, appended across restarts

``state.json`` is rewritten atomically (write, then rename) on every change, so a reader
never sees half a file.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path
from typing import Any

from birdie.launch.errors import RunDirError

RUN_DIR_ENV = "BIRDIE_RUN_DIR"


def runs_root() -> Path:
    """The directory holding one run directory per launch name."""
    configured = os.environ.get(RUN_DIR_ENV)
    if configured:
        return Path(configured).expanduser()
    return Path.home() / ".local" / "state" / "birdie" / "runs"


def pid_alive(pid: int) -> bool:
    """Whether process ``pid`` exists and is not a zombie."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return True
    return stat.rpartition(")")[2].split()[0] != "Z"


def process_start_time(pid: int) -> str | None:
    """The start time of process ``pid`` in clock ticks since boot (``/proc/<pid>/stat``
    field 22), which tells a process from a later one that reuses its pid; None if unknown."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return stat.rpartition(")")[2].split()[19]


class RunDir:
    """Paths and files of one run directory."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path).expanduser().resolve()
        self.pid_file = self.path / "supervisor.pid"
        self.state_file = self.path / "state.json"
        self.launch_log = self.path / "launch.log"
        self.logs = self.path / "logs"

    @classmethod
    def for_launch(cls, name: str) -> RunDir:
        """The default run directory of the launch called ``name``."""
        return cls(runs_root() / name)

    def node_log(self, node: str) -> Path:
        """The log file of node ``node``."""
        return self.logs / f"{node}.log"

    def prepare(self) -> None:
        """Make the directory ready for a new run, replacing a finished run's files.

        Raises :class:`RunDirError` when a live supervisor still uses it.
        """
        pid = self.supervisor_pid()
        if pid is not None and pid_alive(pid):
            raise RunDirError(
                f"run directory {self.path} is in use by a running supervisor (pid {pid}); "
                f"stop it with `birdie stop --run-dir {self.path}`"
            )
        try:
            self.path.mkdir(parents=True, exist_ok=True)
            shutil.rmtree(self.logs, ignore_errors=True)
            self.logs.mkdir()
            for stale in (self.pid_file, self.state_file):
                stale.unlink(missing_ok=True)
        except OSError as exc:
            raise RunDirError(f"cannot prepare run directory {self.path}: {exc}") from exc

    def write_pid(self, pid: int) -> None:
        """Record the supervisor's pid (with its start time, to detect pid reuse)."""
        self._write_atomic(self.pid_file, f"{pid} {process_start_time(pid) or '-'}\n")

    def supervisor_pid(self) -> int | None:
        """The recorded supervisor pid, or None when there is none or it now belongs to
        another process (same pid, different start time)."""
        try:
            pid_text, _, started = self.pid_file.read_text().strip().partition(" ")
            pid = int(pid_text)
        except (OSError, ValueError):
            return None
        now = process_start_time(pid)
        if started not in ("", "-") and now is not None and now != started:
            return None
        return pid

    def write_state(self, state: dict[str, Any]) -> None:
        """Replace ``state.json`` atomically."""
        self._write_atomic(self.state_file, json.dumps(state, indent=2) + "\n")

    def read_state(self) -> dict[str, Any]:
        """The last state the supervisor wrote (raises :class:`RunDirError` if none)."""
        try:
            return json.loads(self.state_file.read_text())
        except FileNotFoundError as exc:
            raise RunDirError(f"no launch state in {self.path} (no state.json)") from exc
        except (OSError, ValueError) as exc:
            raise RunDirError(f"cannot read {self.state_file}: {exc}") from exc

    @staticmethod
    def _write_atomic(path: Path, text: str) -> None:
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(text)
        os.replace(tmp, path)
