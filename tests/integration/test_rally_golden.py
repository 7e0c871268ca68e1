"""A lockstep rally of random serves gives its golden serve-by-serve outcomes."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import free_tcp_port, kill_group
from tests.integration.golden import check_golden, serve_outcomes

SEED = 5
SERVES = 3


@pytest.mark.integration
@pytest.mark.slow
@pytest.mark.timeout(600)
def test_random_rally_matches_its_golden_outcomes(tmp_path: Path) -> None:
    """`birdie rally --lockstep --serve-mode random --seed 5 --serves 3` (every node a
    separate process) gives the per-serve outcomes, landing points, closest approaches,
    racket speeds, rewards and hit times of tests/golden/rally_random_seed5_3.json (floats
    within tests.integration.golden's tolerance). After an intended change of behaviour,
    re-baseline with ``BIRDIE_REBASELINE=1`` (see tests/integration/golden.py)."""
    out = tmp_path / "rally"
    proc = subprocess.Popen(
        [
            sys.executable, "-m", "birdie.launch.cli", "rally", "--lockstep",
            "--serve-mode", "random", "--seed", str(SEED), "--serves", str(SERVES),
            "--out", str(out), "--router", f"tcp/127.0.0.1:{free_tcp_port()}",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )  # fmt: skip
    try:
        log, _ = proc.communicate(timeout=400)
    finally:
        kill_group(proc)
    assert proc.returncode == 0, log[-3000:]
    serves = serve_outcomes(out / "rally.mcap")
    assert len(serves) == SERVES, log[-3000:]
    check_golden(f"rally_random_seed{SEED}_{SERVES}", serves)
