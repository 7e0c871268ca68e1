"""``birdie eval tracking`` end to end: rig, tracker and estimator in lockstep, scored."""

from __future__ import annotations

import json

import pytest

from tests.conftest import run_birdie


@pytest.mark.slow
@pytest.mark.integration
def test_eval_tracking_writes_the_report_and_the_recording(tmp_path) -> None:
    """One serve through the real processes: tracking.json holds numbers for every field
    of the issue (observation error, intercept errors at 400..100 ms, detection and false
    track rates, serves) that meet the goals at 300 ms, and the MCAP was written."""
    out = tmp_path / "eval"
    done = run_birdie("eval", "tracking", "--serves", "1", "--out", str(out), timeout=240)
    assert done.returncode == 0, done.stderr[-2000:]
    stdout = done.stdout
    report = json.loads((out / "tracking.json").read_text())
    assert json.loads(stdout) == report
    assert report["serves"] == 1 and report["false_track_rate"] == 0.0
    assert isinstance(report["detection_rate"], float) and report["detection_rate"] > 0.9
    assert report["observation_error_mm"]["p50"] <= 5.0
    for field in ("intercept_position_error_mm", "intercept_time_error_ms"):
        assert set(report[field]) == {"400", "300", "200", "100"}
        for entry in report[field].values():
            assert isinstance(entry["p50"], float) and isinstance(entry["p95"], float)
    assert report["intercept_position_error_mm"]["300"]["p95"] <= 10.0
    assert report["intercept_time_error_ms"]["300"]["p95"] <= 1.5
    assert (out / "tracking.mcap").stat().st_size > 10_000
