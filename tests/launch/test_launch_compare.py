"""``birdie compare``: bad input stops it with one line; the same policy paired with itself
agrees serve by serve, in process and through the bus."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest


def _compare(*args: str, timeout: float = 600.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "birdie.launch.cli", "compare", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        start_new_session=True,
    )


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["missing.json"], "missing.json does not exist"),
        (["default", "--against", "nowhere.json"], "nowhere.json does not exist"),
        (["default", "--serves", "0"], "`--serves` must be ≥ 1"),
        (["default", "--bus", "--noise"], "`--noise` is for in-process"),
        (["demo", "--bus"], "`demo` is for in-process"),
    ],
)
def test_bad_input_stops_before_any_serve(args: list[str], message: str, tmp_path: Path) -> None:
    done = _compare(*args, "--out", str(tmp_path / "out"), timeout=60)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], done.stderr
    assert not (tmp_path / "out" / "compare.json").exists()


def test_a_policy_against_itself_in_process_agrees_on_every_serve(tmp_path: Path) -> None:
    done = _compare("default", "--serves", "2", "--seed", "3", "--out", str(tmp_path))
    assert done.returncode == 0, done.stderr[-2000:]
    result = json.loads((tmp_path / "compare.json").read_text())
    assert result["mode"] == "in-process" and result["serves"] == 2
    assert result["first_return_rate"] == result["second_return_rate"]
    assert result["only_first"] == result["only_second"] == 0
    assert result["p_mcnemar"] == 1.0
    assert json.loads(done.stdout) == result


@pytest.mark.slow
def test_a_policy_against_itself_through_the_bus_agrees_on_every_serve(tmp_path: Path) -> None:
    """Two lockstep rallies of rig seed 5 with the same policy: the same serves, the same
    outcomes (the pairing by serve is sound)."""
    done = _compare(
        "default", "--bus", "--serves", "2", "--seed", "5", "--out", str(tmp_path),
        timeout=1200,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    result = json.loads((tmp_path / "compare.json").read_text())
    assert result["mode"] == "bus-lockstep" and result["serves"] == 2
    assert result["only_first"] == result["only_second"] == 0
    first = json.loads((tmp_path / "first" / "rally.json").read_text())["per_serve"]
    second = json.loads((tmp_path / "second" / "rally.json").read_text())["per_serve"]
    assert [s["outcome"] for s in first] == [s["outcome"] for s in second]
