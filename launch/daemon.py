"""Detached launches: run a graph in the background, ask how it is, stop it.

``birdie launch FILE --detach`` prepares a run directory (see :mod:`birdie.launch.rundir`),
then double-forks with ``setsid`` in between and execs ``birdie launch FILE --run-dir DIR``
in the grandchild: the supervisor has no controlling terminal, is nobody's child but
init's (or the nearest subreaper's), and writes its output to ``launch.log``. The caller
waits until the supervisor reports every node started (exit 0) or the launch ended
(exit non-zero, with the tail of ``launch.log``).

``birdie status`` reads ``state.json`` and asks the run's router which nodes hold a
liveliness token; ``birdie stop`` sends SIGTERM to the supervisor, which stops the nodes in
reverse start order, and waits for it to exit.
"""

from __future__ import annotations

import os
import signal
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from birdie.bus import keys
from birdie.bus.session import SessionOptions, open_session
from birdie.launch.errors import RunDirError
from birdie.launch.rundir import RunDir, pid_alive, runs_root

LIVELINESS_QUERY_TIMEOUT_S = 2.0


def detach(argv: Sequence[str], run_dir: RunDir, *, startup_timeout_s: float) -> int:
    """Start ``argv`` (a ``birdie launch ... --run-dir`` command) as a background supervisor.

    Returns 0 once every node has started, 1 if the launch ended or did not report within
    ``startup_timeout_s`` [s].
    """
    run_dir.prepare()
    pid = _spawn_detached(argv, run_dir.launch_log)
    deadline = time.monotonic() + startup_timeout_s
    while time.monotonic() < deadline:
        phase = _phase(run_dir)
        if phase == "running":
            print(
                f"birdie launch: running in the background, supervisor pid {pid}\n"
                f"  run dir  {run_dir.path}\n"
                f"  status   birdie status --run-dir {run_dir.path}\n"
                f"  stop     birdie stop --run-dir {run_dir.path}"
            )
            return 0
        if phase == "stopped" or not pid_alive(pid):
            break
        time.sleep(0.1)
    else:
        print(
            f"birdie launch: the supervisor (pid {pid}) has not started every node after "
            f"{startup_timeout_s:g} s; it keeps trying — see birdie status --run-dir {run_dir.path}",
            file=sys.stderr,
        )
        return 1
    print(
        f"birdie launch: the detached launch ended during start-up; {run_dir.launch_log}:",
        file=sys.stderr,
    )
    print(_tail(run_dir.launch_log, 20), file=sys.stderr)
    return 1


def _phase(run_dir: RunDir) -> str | None:
    try:
        return run_dir.read_state().get("phase")
    except RunDirError:
        return None


def _spawn_detached(argv: Sequence[str], log_path: Path) -> int:
    """Double-fork and exec ``argv``; return the grandchild's pid."""
    read_end, write_end = os.pipe()
    first = os.fork()
    if first == 0:
        code = 1
        try:
            os.close(read_end)
            os.setsid()
            second = os.fork()
            if second == 0:
                code = 127
                devnull = os.open(os.devnull, os.O_RDONLY)
                log = os.open(log_path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
                os.dup2(devnull, 0)
                os.dup2(log, 1)
                os.dup2(log, 2)
                os.execv(argv[0], list(argv))
            os.write(write_end, str(second).encode())
            code = 0
        except OSError as exc:
            os.write(2, f"birdie launch --detach: {exc}\n".encode())
        finally:
            os._exit(code)
    os.close(write_end)
    data = b""
    while chunk := os.read(read_end, 64):
        data += chunk
    os.close(read_end)
    os.waitpid(first, 0)
    if not data:
        raise RunDirError("could not start the detached supervisor (fork failed)")
    return int(data)


def _tail(path: Path, lines: int) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-lines:])
    except OSError as exc:
        return f"(cannot read {path}: {exc.strerror})"


def find_run_dir(run_dir: str | None, name: str | None) -> RunDir:
    """The run directory meant by ``--run-dir`` or a launch name, or the only live one."""
    if run_dir:
        return RunDir(run_dir)
    if name:
        return RunDir.for_launch(name)
    root = runs_root()
    live = [
        RunDir(p)
        for p in sorted(root.iterdir() if root.is_dir() else [])
        if (RunDir(p).supervisor_pid() or 0) and pid_alive(RunDir(p).supervisor_pid() or 0)
    ]
    if len(live) == 1:
        return live[0]
    if not live:
        raise RunDirError(f"no running launch under {root}; pass --run-dir DIR or a launch name")
    names = ", ".join(r.path.name for r in live)
    raise RunDirError(f"several launches are running under {root} ({names}); name one")


@dataclass(frozen=True, kw_only=True)
class RunStatus:
    """A detached launch as seen from outside.

    running: whether the supervisor process is alive.
    live_nodes: nodes holding a liveliness token on the run's router (empty if not running).
    """

    run_dir: RunDir
    supervisor_pid: int | None
    running: bool
    state: dict[str, Any]
    live_nodes: frozenset[str]


def query_status(run_dir: RunDir, options: SessionOptions | None = None) -> RunStatus:
    """Read ``state.json`` and, while the supervisor runs, the router's liveliness tokens.

    options: how to reach the router; default: a client of the router in ``state.json``.
    """
    state = run_dir.read_state()
    pid = run_dir.supervisor_pid()
    running = pid is not None and pid_alive(pid)
    live: set[str] = set()
    if running:
        options = options or SessionOptions(mode="client", connect=(state["router"],))
        with open_session(options) as session:
            replies = session.liveliness().get(
                keys.NODES_LIVELINESS, timeout=LIVELINESS_QUERY_TIMEOUT_S
            )
            for reply in replies:
                if reply.ok is not None:
                    live.add(keys.node_name_from_liveliness(str(reply.ok.key_expr)))
    return RunStatus(
        run_dir=run_dir,
        supervisor_pid=pid,
        running=running,
        state=state,
        live_nodes=frozenset(live),
    )


def stop_run(run_dir: RunDir, *, timeout_s: float | None = None) -> bool:
    """SIGTERM the supervisor and wait until it has stopped every node and exited.

    timeout_s: how long to wait [s]; default: the launch's worst-case ordered stop plus 10 s.
    Returns False if the supervisor was not running.
    """
    pid = run_dir.supervisor_pid()
    if pid is None or not pid_alive(pid):
        return False
    if timeout_s is None:
        try:
            timeout_s = float(run_dir.read_state().get("stop_timeout_s", 60.0)) + 10.0
        except RunDirError:
            timeout_s = 70.0
    os.kill(pid, signal.SIGTERM)
    deadline = time.monotonic() + timeout_s
    while pid_alive(pid):
        if time.monotonic() > deadline:
            raise RunDirError(
                f"the supervisor (pid {pid}) is still stopping after {timeout_s:g} s; "
                f"see {run_dir.launch_log}"
            )
        time.sleep(0.05)
    return True
