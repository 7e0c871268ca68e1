"""``birdie rally``'s graph: the shipped rally.toml with the run's serve options and recorder."""

from __future__ import annotations

import argparse
from pathlib import Path

from birdie.launch.rally import DEFAULT_LAUNCH, add_arguments, rally_spec
from birdie.launch.spec import load_launch_file


def _spec(tmp_path: Path, *argv: str):
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    args = parser.parse_args(list(argv))
    return rally_spec(load_launch_file(DEFAULT_LAUNCH), args, tmp_path)


def test_real_time_keeps_the_launch_files_scheduling(tmp_path: Path) -> None:
    """In real time the pixels-to-command chain keeps the launch file's SCHED_FIFO
    priorities, the rig gets the serve options and every participant runs unlocked."""
    spec = _spec(tmp_path, "--serves", "3", "--seed", "4")
    priorities = {node.name: node.realtime_priority for node in spec.nodes}
    assert priorities["wam"] > 0 and priorities["tracker"] > 0 and priorities["simrig"] == 0
    assert "realtime_priority" not in spec.node("wam").params  # the driver's own default
    rig = spec.node("simrig")
    assert rig.argv[-6:] == ("--serves", "3", "--seed", "4", "--serve-mode", "random")
    assert all(not node.params.get("lockstep", False) for node in spec.nodes)
    assert spec.cpu_dma_latency_us == 0


def test_lockstep_drops_real_time_scheduling_everywhere(tmp_path: Path) -> None:
    """In lockstep the barrier paces the run: no node starts under SCHED_FIFO, the driver does
    not ask for it for its loop thread, and every participant is in lockstep."""
    spec = _spec(tmp_path, "--lockstep")
    assert all(node.realtime_priority == 0 for node in spec.nodes)
    assert spec.node("wam").params["realtime_priority"] == 0
    assert "--lockstep" in spec.node("simrig").argv
    participants = [node for node in spec.nodes if "lockstep" in node.params]
    assert len(participants) == 4 and all(node.params["lockstep"] for node in participants)
    assert spec.cpu_dma_latency_us is None


def _policy_file(tmp_path: Path) -> Path:
    from birdie.control.default_policy import default_policy, default_stroke
    from birdie.harness.policy_file import save_policy_file

    return save_policy_file(
        tmp_path / "learned.json",
        default_policy().policy,
        default_stroke(),
        duration_s=1.3,
        hit_phase=0.55,
        provenance={"algorithm": "npg"},
    )


def test_a_policy_file_gives_the_controller_its_stroke_and_timing(tmp_path: Path) -> None:
    """--policy with a learned file: the controller gets the policy, the stroke file it names
    and its timing, so the bus plays the stroke the policy was learned with."""
    from birdie.launch.rally import controller_policy_params

    path = _policy_file(tmp_path)
    params = controller_policy_params(path)
    spec = rally_spec(
        load_launch_file(DEFAULT_LAUNCH),
        argparse.Namespace(
            serves=1,
            seed=0,
            serve_mode="random",
            lockstep=True,
            record_images=False,
            reward="paper",
            learn=False,
        ),
        tmp_path,
        policy_params=params,
    )
    controller = spec.node("controller").params
    assert controller["policy"] == str(path.resolve())
    assert controller["stroke"].endswith("learned_stroke.npz")
    assert (controller["duration_s"], controller["hit_phase"]) == (1.3, 0.55)


def test_rally_with_a_bad_policy_fails_before_any_process_starts(tmp_path, capsys) -> None:
    """A missing, unreadable or mismatched --policy is one line on stderr, exit 1, within a
    second or two (no process started: no rally.json, no MCAP)."""
    import time

    from birdie.launch.cli import main

    unreadable = tmp_path / "garbage.json"
    unreadable.write_text("{ not json")
    for path, words in (
        (tmp_path / "missing.json", "does not exist"),
        (unreadable, "cannot read"),
    ):
        out = tmp_path / f"out_{path.stem}"
        start = time.monotonic()
        assert main(["rally", "--serves", "1", "--policy", str(path), "--out", str(out)]) == 1
        assert time.monotonic() - start < 10.0
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and words in err, err
        assert not (out / "rally.json").exists() and not (out / "rally.mcap").exists()


def test_learning_adds_the_learner_with_the_controllers_start_and_batch(tmp_path: Path) -> None:
    """--learn: learn.toml's learner starts from the controller's policy file, checkpoints in
    the run's directory, takes the algorithm, γ, batch and seed, and the controller waits
    for each batch's policy (learn_batch); the learner's keys are recorded."""
    from birdie.launch.rally import LEARN_LAUNCH, controller_policy_params

    parser = argparse.ArgumentParser()
    add_arguments(parser)
    args = parser.parse_args(
        ["--learn", "--lockstep", "--algorithm", "reps", "--gamma", "1.5", "--batch", "7"]
    )
    params = controller_policy_params(_policy_file(tmp_path))
    spec = rally_spec(load_launch_file(LEARN_LAUNCH), args, tmp_path, policy_params=params)
    learner = spec.node("learner").params
    controller = spec.node("controller").params
    assert learner["start"] == controller["policy"]
    assert learner["checkpoint"] == str((tmp_path / "learner.ckpt").resolve())
    assert (learner["algorithm"], learner["gamma"], learner["batch"]) == ("reps", 1.5, 7)
    assert controller["learn_batch"] == 7 and controller["mode"] == "learning"
    assert any("learner" in arg for arg in spec.node("record").argv)
