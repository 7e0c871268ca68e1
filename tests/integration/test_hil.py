"""``birdie hil`` end to end: a short lockstep rally recorded with images, played through
the real-time graph (tracker, estimator, controller, driver on the kinematic arm), its
observations and intercepts compared with the recorded ones."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from tests.conftest import free_tcp_port, run_birdie

#: A 2-serve rally with images is ≈ 1.4 GB (two 640×480 cameras at 200 Hz, 11 s of sim).
NEEDED_BYTES = 4 << 30


def _birdie(*argv: str, timeout: float) -> None:
    done = run_birdie(*argv, timeout=timeout)
    assert done.returncode == 0, done.stderr[-3000:]


@pytest.mark.integration
@pytest.mark.slow
def test_hil_on_a_recorded_rally_matches_the_log(tmp_path: Path) -> None:
    """Record `birdie rally --lockstep --serves 2 --record-images`, run `birdie hil` on it:
    every frame replayed, hil.json has the contract's keys and no outcomes, and the
    tracker's observations and the estimator's intercepts equal the recorded ones bit for
    bit, except where a counted dropped or late frame explains a difference."""
    if shutil.disk_usage(tmp_path).free < NEEDED_BYTES:
        pytest.skip(f"needs {NEEDED_BYTES >> 30} GB free for the image log")
    rally, hil = tmp_path / "rally", tmp_path / "hil"
    router = f"tcp/127.0.0.1:{free_tcp_port()}"
    log = rally / "rally.mcap"
    try:
        _birdie(
            "rally", "--lockstep", "--serves", "2", "--serve-mode", "fixed", "--record-images",
            "--out", str(rally), "--router", router, "--timeout", "900", timeout=1000,
        )  # fmt: skip
        _birdie("hil", str(log), "--out", str(hil), "--router", router, timeout=700)
    finally:
        log.unlink(missing_ok=True)
    result = json.loads((hil / "hil.json").read_text())
    assert result["outcomes"] is None and "no referee" in result["referee"]
    for name in ("camera_to_observation", "camera_to_intercept", "camera_to_command"):
        assert {"p50", "p99", "max", "n", "histogram"} <= result["latency_ms"][name].keys()
    assert result["latency_ms"]["camera_to_intercept"]["n"] > 0
    assert {"worst_window_p99_us", "missed_deadlines"} <= result["driver_loop"].keys()
    frames = result["frames"]
    assert frames["replayed"] > 4000 and frames["unattributed"] == 0
    assert frames["processed"] + frames["dropped"] == frames["replayed"]
    assert set(result["cpu_s_per_node"]) >= {"tracker", "estimator", "controller", "wam"}
    regression = result["regression"]
    assert regression["observations_compared"] > 0
    assert regression["unexplained"] == 0, regression
    differences = json.loads((hil / "hil_differences.json").read_text())
    assert (
        len(differences) == regression["observation_differences"] + result["intercept_differences"]
    )
    if frames["dropped"] == 0:
        assert regression["observation_differences"] == 0
    assert (hil / "hil.mcap").stat().st_size < 200 << 20
