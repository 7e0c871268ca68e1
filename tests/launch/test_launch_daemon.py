"""Detached launches: --detach, then `birdie status`, then `birdie stop`, with real processes."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from birdie.launch.rundir import RunDir
from tests.launch.launch_testkit import (
    birdie_argv,
    fake_node,
    find,
    launch_text,
    output_of,
    pid_gone,
    read_events,
    router_endpoint,
    running_launcher,
    wait_for,
)

pytestmark = pytest.mark.integration
FILES = Path(__file__).resolve().parents[2] / "launch" / "files"


def _birdie(*args: str, env: dict[str, str]) -> subprocess.CompletedProcess:
    return subprocess.run(
        birdie_argv(*args),
        capture_output=True,
        text=True,
        timeout=60,
        env={**os.environ, **env},
        start_new_session=True,
    )


def test_detach_status_stop_round_trip(tmp_path: Path) -> None:
    """`--detach` returns once every node is ready, leaving a supervisor in the background
    with supervisor.pid, state.json and per-node logs; `birdie status NAME` lists each node
    as ready, with its pid, restart count, live liveliness token and the scheduling the OS
    granted (a nice value here); `birdie stop NAME`
    stops the nodes in reverse start order and waits, after which no node runs and status
    reports the launch as not running."""
    events = tmp_path / "events"
    path = tmp_path / "bg.toml"
    path.write_text(
        launch_text(
            [fake_node("first", events), fake_node("second", events, after=["first"], nice=3)],
            name="bg",
            router=router_endpoint(),
        )
    )
    env = {"BIRDIE_RUN_DIR": str(tmp_path / "runs")}
    run_dir = RunDir(tmp_path / "runs" / "bg")
    try:
        detached = _birdie("launch", str(path), "--detach", env=env)
        assert detached.returncode == 0, detached.stderr
        assert f"run dir  {run_dir.path}" in detached.stdout
        supervisor = run_dir.supervisor_pid()
        assert supervisor is not None and not pid_gone(supervisor)

        status = _birdie("status", "bg", "--json", env=env)
        assert status.returncode == 0, status.stderr
        report = json.loads(status.stdout)
        assert report["phase"] == "running" and report["supervisor_running"]
        nodes = {n["name"]: n for n in report["nodes"]}
        starts = {e.name: e.pid for e in find(read_events(events), "first", "start")}
        starts.update({e.name: e.pid for e in find(read_events(events), "second", "start")})
        for name in ("first", "second"):
            assert nodes[name]["state"] == "ready"
            assert nodes[name]["pid"] == starts[name]
            assert nodes[name]["restarts"] == 0
            assert nodes[name]["liveliness"] is True
        assert nodes["first"]["scheduling"] == "normal"
        assert nodes["second"]["scheduling"] == "nice:3"
        assert os.getpriority(os.PRIO_PROCESS, starts["second"]) == 3
        table = _birdie("status", env=env)
        assert table.returncode == 0 and "first" in table.stdout and "yes" in table.stdout
        assert "nice:3" in next(line for line in table.stdout.splitlines() if "second" in line)

        stopped = _birdie("stop", "bg", env=env)
        assert stopped.returncode == 0, stopped.stderr
        assert "stop order second, first" in stopped.stdout
        assert pid_gone(supervisor)
        assert all(pid_gone(e.pid) for e in read_events(events))
        signals = [e.name for e in read_events(events) if e.what == "signal-SIGINT"]
        assert signals == ["second", "first"]
        assert "fake node first up" in run_dir.node_log("first").read_text()
        assert "[second] fake node second up" in run_dir.launch_log.read_text()

        after = _birdie("status", "--run-dir", str(run_dir.path), env=env)
        assert after.returncode == 1 and "not running" in after.stdout
    finally:
        pid = run_dir.supervisor_pid()
        if pid is not None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        for event in read_events(events):
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(event.pid, signal.SIGKILL)


def test_second_detach_on_a_live_run_dir_is_refused(tmp_path: Path) -> None:
    """A run directory whose supervisor is alive is not reused: a clear error, exit 1."""
    run_dir = RunDir(tmp_path / "run")
    run_dir.path.mkdir()
    run_dir.write_pid(os.getpid())
    path = tmp_path / "g.toml"
    path.write_text(launch_text([{"name": "n", "command": ["true"], "ready": "started"}]))
    done = _birdie("launch", str(path), "--detach", "--run-dir", str(run_dir.path), env={})
    assert done.returncode == 1
    assert f"in use by a running supervisor (pid {os.getpid()})" in done.stderr


def test_example_graph_records_with_the_recorder_first_and_last(tmp_path: Path) -> None:
    """The shipped example graph (demo talker, listener, a plain program) runs with
    --record: the recorder is started first, stopped last, and leaves an MCAP file."""
    out = tmp_path / "example.mcap"
    path = tmp_path / "example.toml"
    path.write_text((FILES / "example.toml").read_text())
    with running_launcher(path, "--router", router_endpoint(), "--record", str(out)) as proc:
        wait_for(lambda: "all nodes started" in output_of(path), 30, "every node ready")
        time.sleep(0.5)
        os.kill(proc.pid, signal.SIGINT)
        assert proc.wait(timeout=60) == 0, output_of(path)
    text = output_of(path)
    assert "start order record, talker, listener, uptime" in text
    assert "stopped in order uptime, listener, talker, record; exit 0" in text
    assert out.stat().st_size > 0
