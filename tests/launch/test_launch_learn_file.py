"""launch/files/learn.toml: rally.toml's graph plus the learner, with consistent settings."""

from __future__ import annotations

from pathlib import Path

from birdie.launch.spec import load_launch_file

FILES = Path(__file__).resolve().parents[2] / "launch" / "files"


def test_learn_file_is_the_rally_graph_with_a_restarting_learner() -> None:
    """learn.toml validates; it runs every node of rally.toml with the same program, plus a
    learner that restarts on failure and keeps a checkpoint; the controller learns with the
    learner's batch; the rig waits longer for an acknowledgement than the controller waits
    for a policy (else a slow update would fault the rig first)."""
    learn = load_launch_file(FILES / "learn.toml")
    rally = load_launch_file(FILES / "rally.toml")
    for node in rally.nodes:
        assert learn.node(node.name).argv == node.argv, node.name
    learner = learn.node("learner")
    assert learner.restart == "on-failure" and learner.max_restarts >= 1
    assert learner.params["checkpoint"] and learner.params["start"]
    controller = learn.node("controller").params
    assert controller["mode"] == "learning" and controller["eval_every"] >= 1
    assert controller["learn_batch"] == learner.params["batch"]
    assert learn.node("simrig").params["ack_timeout_s"] > controller["policy_wait_s"]
