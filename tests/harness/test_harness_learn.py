"""`birdie learn`: its JSON contract, a resumed run bit for bit, the policy file it writes,
and the bad settings that stop it before any rollout."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from birdie.control.default_policy import default_policy
from birdie.harness.learn import LearningRun, LearnSettings
from birdie.harness.policy_file import PolicyFileError, load_policy_file
from birdie.launch.cli import main
from birdie.learning.features import RandomFourierFeatures
from birdie.learning.policy import ContextualGaussianPolicy
from tests.conftest import kill_group

#: A tiny run: the shipped baseline on the fixed serve, 2 iterations of 3 rollouts.
TINY = (
    "--start", "default", "--serve-mode", "fixed", "--iterations", "2",
    "--rollouts-per-iteration", "3", "--seed", "5", "--algorithm", "npg", "--no-progress",
)  # fmt: skip


def _learn(out: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "birdie.launch.cli", "learn", *TINY, "--out", str(out), *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


def _without_wall_time(path: Path) -> dict:
    """learn.json without what is not the run's content: each iteration's wall time and the
    revision that ran (provenance; a commit between the runs changes it)."""
    data = json.loads(path.read_text())
    data.pop("git_revision")
    for entry in data["iterations"]:
        entry.pop("wall_s")
    return data


def test_learn_json_contract_and_outputs(tmp_path) -> None:
    """learn.json has the contract's keys and numbers (one entry per iteration, cumulative
    rollouts; the mean-action evaluation after the last), policy.json loads as the hitting
    policy with its stroke and provenance, and learn.png is drawn."""
    evaluate = ("--eval-every", "2", "--eval-serves", "2")
    assert main(["learn", *TINY, *evaluate, "--out", str(tmp_path)]) == 0
    data = json.loads((tmp_path / "learn.json").read_text())
    for key, kind in (
        ("algorithm", str), ("gamma", float), ("start", str), ("seed", int),
        ("policy_class", str), ("n_parameters", int), ("reward_hash", str),
        ("git_revision", str),
    ):  # fmt: skip
        assert isinstance(data[key], kind), key
    assert [e["iteration"] for e in data["iterations"]] == [0, 1]
    assert [e["rollouts"] for e in data["iterations"]] == [3, 6]
    for entry in data["iterations"]:
        for key in ("return_rate", "mean_return", "var_return", "risk", "kl", "wall_s"):
            assert isinstance(entry[key], float), key
        assert isinstance(entry["hits"], int) and isinstance(entry["racket_speed_at_hit"], float)
        assert entry["landing_depth_m"] is None or isinstance(entry["landing_depth_m"], float)
    assert "evaluation" not in data["iterations"][0]
    evaluation = data["iterations"][1]["evaluation"]
    assert evaluation["serves"] == 2 and 0 <= evaluation["returned"] <= 2
    assert evaluation["return_rate"] == evaluation["returned"] / 2
    assert isinstance(evaluation["mean_return"], float)
    loaded = load_policy_file(tmp_path / "policy.json")
    assert loaded.promp is not None and loaded.stroke_timing == (1.4, 0.5)
    for key in ("algorithm", "gamma", "rollouts", "seed", "reward_hash"):
        assert key in loaded.provenance
    assert loaded.provenance["rollouts"] == 6
    assert loaded.policy.n_params == data["n_parameters"]
    assert (tmp_path / "learn.png").stat().st_size > 10_000


def test_a_killed_and_resumed_run_with_two_jobs_matches_an_uninterrupted_one(tmp_path) -> None:
    """SIGKILL a `--jobs 2` run after its first checkpoint, resume it with `--resume --jobs
    2`: learn.json (but for the wall times) and policy.json are bit for bit those of an
    uninterrupted single-process run."""
    straight = tmp_path / "straight"
    LearningRun(
        LearnSettings(
            start="default",
            serve_mode="fixed",
            iterations=2,
            rollouts_per_iteration=3,
            seed=5,
            algorithm="npg",
        ),
        straight,
    ).run(progress=False)
    broken = tmp_path / "broken"
    proc = _learn(broken, "--jobs", "2")
    try:
        deadline = time.monotonic() + 240
        while not (broken / "checkpoint.pkl").exists():
            assert proc.poll() is None, proc.communicate()[1]
            assert time.monotonic() < deadline, "no checkpoint within 240 s"
            time.sleep(0.05)
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        kill_group(proc)
    assert not (broken / "learn.json").exists()
    resumed = _learn(broken, "--jobs", "2", "--resume")
    try:
        _, err = resumed.communicate(timeout=300)
    finally:
        kill_group(resumed)
    assert resumed.returncode == 0, err
    assert _without_wall_time(broken / "learn.json") == _without_wall_time(straight / "learn.json")
    assert (broken / "policy.json").read_bytes() == (straight / "policy.json").read_bytes()


def _mismatched_policy(path: Path) -> Path:
    features = RandomFourierFeatures.from_contexts(
        np.random.default_rng(0).normal(size=(10, 3)), 4, np.random.default_rng(1)
    )
    ContextualGaussianPolicy.initial(features, np.zeros(5), 0.1).save(path)
    return path


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--algorithm", "sgd"], "unknown algorithm"),
        (["--gamma", "1500"], "|gamma|"),
        (["--start", "/nonexistent/policy.json"], "start"),
        (["--rollouts-per-iteration", "1"], "rollouts_per_iteration"),
        (["--option", "learning_rate=0.1"], "unknown option"),
        (["--option", "kl_bound"], "NAME=NUMBER"),
    ],
)
def test_bad_settings_stop_before_any_rollout_with_one_line(tmp_path, capsys, args, words):
    """An unknown algorithm, |γ| > 1000, a missing start file or a batch of one stop
    `birdie learn` with one line naming the problem, and nothing is written."""
    out = tmp_path / "out"
    assert main(["learn", *TINY, "--out", str(out), *args]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and words in err, err
    assert not (out / "learn.json").exists() and not (out / "checkpoint.pkl").exists()


def test_a_mismatched_start_file_and_an_unwritable_output_are_refused(tmp_path, capsys):
    """A start policy that is not a hitting policy (3 → 5) and an output directory that
    cannot be written are one-line errors before any rollout."""
    bad = _mismatched_policy(tmp_path / "bad.json")
    assert main(["learn", *TINY, "--out", str(tmp_path / "a"), "--start", str(bad)]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "hitting policy" in err, err
    blocked = tmp_path / "file"
    blocked.write_text("not a directory")
    assert main(["learn", *TINY, "--out", str(blocked / "out")]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "cannot write" in err, err
    # --from checks its output before it reads the log (here a file that is no log).
    start = str(Path(__file__).resolve().parents[2] / "control" / "demos" / "default_policy.json")
    replay = ["--from", str(blocked), "--start", start, "--out", str(blocked / "out")]
    assert main(["learn", *replay, "--algorithm", "npg"]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "cannot write" in err, err


def test_policy_file_refuses_a_changed_stroke(tmp_path) -> None:
    """A policy file whose stroke was altered after it was written is refused by name."""
    assert main(["learn", *TINY, "--iterations", "1", "--out", str(tmp_path)]) == 0
    stroke = tmp_path / "policy_stroke.npz"
    stroke.write_bytes(stroke.read_bytes() + b"\0")
    with pytest.raises(PolicyFileError, match="changed"):
        load_policy_file(tmp_path / "policy.json")
    stroke.unlink()
    with pytest.raises(PolicyFileError, match="does not exist"):
        load_policy_file(tmp_path / "policy.json")
    assert default_policy().policy.theta_dim == 14
