"""The main job end to end: a short lockstep rally through real processes returns shuttles."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from birdie.bus.info import summarize
from tests.conftest import free_tcp_port, kill_group


@pytest.mark.integration
def test_short_lockstep_rally_returns_fixed_serves(tmp_path: Path) -> None:
    """`birdie rally --lockstep` over two fixed serves (rig, tracker, estimator, controller,
    WAM driver, recorder as separate processes) returns both shuttles over the net, writes
    rally.json with the issue's fields and a readable rally.mcap, and exits 0."""
    out = tmp_path / "rally"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "birdie.launch.cli",
            "rally",
            "--serves",
            "2",
            "--lockstep",
            "--serve-mode",
            "fixed",
            "--out",
            str(out),
            "--router",
            f"tcp/127.0.0.1:{free_tcp_port()}",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    try:
        log, _ = proc.communicate(timeout=240)
    finally:
        kill_group(proc)
    assert proc.returncode == 0, log[-3000:]
    result = json.loads((out / "rally.json").read_text())
    assert result["serves"] == 2
    assert result["returned"] == 2, result
    assert result["return_rate"] == 1.0
    for field in ("in_target", "racket_speed_at_hit", "latency_ms"):
        assert field in result
    assert result["racket_speed_at_hit"]["mean"] > 1.0
    assert result["latency_ms"]["camera_to_command"]["n"] > 0
    summary = summarize(str(out / "rally.mcap"))
    keys = {c.key for c in summary.channels}
    assert {
        "birdie/wam/command",
        "birdie/estimator/intercept",
        "birdie/simrig/truth/outcome",
    } <= keys
    assert not summary.truncated
