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
