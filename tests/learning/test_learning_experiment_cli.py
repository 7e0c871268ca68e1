"""`birdie experiment ...` writes the JSON contracts of the issue and the figures."""

import json

import pytest

from birdie.launch.cli import main
from tests.conftest import run_birdie


def _run(tmp_path, *args, timeout=240):
    done = run_birdie("experiment", *args, "--out", str(tmp_path), "--no-progress", timeout=timeout)
    assert done.returncode == 0, done.stderr
    return done.stdout


def _run_in_process(tmp_path, capsys, *args):
    assert main(["experiment", *args, "--out", str(tmp_path), "--no-progress"]) == 0
    return capsys.readouterr().out


def _is_summary(value):
    return (
        isinstance(value, dict)
        and set(value) >= {"mean", "std"}
        and all(isinstance(value[k], float) for k in ("mean", "std"))
    )


def test_exploration_json_contract_and_figure(tmp_path):
    """`birdie experiment exploration` (a real process) writes fields neutral/averse/seeking with [log_sigma][mu] grids."""
    _run(tmp_path, "exploration")
    data = json.loads((tmp_path / "exploration.json").read_text())
    assert set(data["fields"]) == {"neutral", "averse", "seeking"}
    for field in data["fields"].values():
        assert isinstance(field["gamma"], float)
        rows, cols = len(field["log_sigma"]), len(field["mu"])
        for key in ("grad_mu", "grad_log_sigma"):
            assert len(field[key]) == rows and all(len(row) == cols for row in field[key])
    assert (tmp_path / "exploration.png").stat().st_size > 10_000


def test_portfolio_json_contract_and_figure(tmp_path, capsys):
    """portfolio.json lists one entry per γ and method with {mean, std} objective, return, variance and 30 weights."""
    out = _run_in_process(
        tmp_path,
        capsys,
        "portfolio",
        "--seeds",
        "2",
        "--iterations",
        "10",
        "--jobs",
        "1",
        "--methods",
        "pg,npg-separated",
    )
    data = json.loads((tmp_path / "portfolio.json").read_text())
    assert {(r["gamma"], r["method"]) for r in data["results"]} == {
        (g, m) for g in (0.1, 1.0, 5.0, 10.0) for m in ("pg", "npg-separated")
    }
    for entry in data["results"]:
        assert all(_is_summary(entry[k]) for k in ("objective", "mean_return", "variance"))
        assert len(entry["weights"]) == 30 and abs(sum(entry["weights"]) - 1.0) < 1e-9
    assert (tmp_path / "portfolio.png").stat().st_size > 10_000
    assert "gap to optimum" in out


def test_toy_badminton_json_contract_and_figure(tmp_path, capsys):
    """toy_badminton.json has x_des and one entry per γ ∈ ±{0.01 … 1000} with {mean, std} statistics."""
    _run_in_process(
        tmp_path, capsys, "toy-badminton", "--seeds", "1", "--iterations", "3", "--jobs", "1"
    )
    data = json.loads((tmp_path / "toy_badminton.json").read_text())
    assert data["x_des"] == 5.0
    gammas = sorted(r["gamma"] for r in data["results"])
    assert gammas == sorted(
        s * g for g in (0.01, 0.1, 1.0, 5.0, 10.0, 100.0, 1000.0) for s in (-1.0, 1.0)
    )
    for entry in data["results"]:
        assert all(_is_summary(entry[k]) for k in ("velocity", "error", "landing_std", "cost_std"))
    assert (tmp_path / "toy_badminton.png").stat().st_size > 10_000


@pytest.mark.parametrize(
    ("args", "word"),
    [
        (["portfolio", "--seeds", "0"], "seeds"),
        (["portfolio", "--methods", "sgd"], "method"),
        (["exploration", "--methods", "pg"], "methods"),
    ],
)
def test_bad_arguments_exit_with_a_message(tmp_path, capsys, args, word):
    """Zero seeds, an unknown method, or --methods on another experiment exit 1 naming the problem."""
    assert main(["experiment", *args, "--out", str(tmp_path), "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert "error:" in err and word in err
