"""The lab launch file is true: the launch loader accepts it, it runs no rig, every node is
a real birdie command whose config accepts every parameter it is given, the driver uses
the Barrett backend, the tracker a calibration file, and Zenoh stays on explicit loopback
endpoints. Nothing here opens hardware."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pytest

from birdie.bus import record
from birdie.control.controller_config import ControllerConfig
from birdie.drivers.camera.calibration import CameraModel
from birdie.drivers.camera.calibration_file import save_calibration_file
from birdie.drivers.camera.camera_node import CameraNodeConfig
from birdie.drivers.camera.errors import CalibrationError
from birdie.drivers.camera.node import TrackerNode
from birdie.drivers.camera.node_config import TrackerNodeConfig
from birdie.drivers.wam.barrett_backend import BarrettBackend
from birdie.drivers.wam.node_config import WamNodeConfig
from birdie.estimation.node import EstimatorNodeConfig
from birdie.launch.cli import COMMANDS
from birdie.launch.spec import load_launch_file

LAB = Path(__file__).parents[2] / "launch" / "files" / "lab.toml"

#: The config each node's command builds from its params (what its main() does).
CONFIGS = {
    "camera": CameraNodeConfig.from_params,
    "tracker": TrackerNodeConfig.from_params,
    "estimator": EstimatorNodeConfig.from_params,
    "controller": ControllerConfig.from_params,
    "wam": WamNodeConfig.from_params,
}


def _command(node) -> str:
    module = node.argv[node.argv.index("birdie.launch.cli") + 1]
    return module


def test_every_node_is_a_birdie_command_and_its_params_are_accepted() -> None:
    """Each node runs a registered birdie command; the five nodes with parameters build
    their config from them (an unknown or invalid parameter raises), the recorder's argv
    parses with its own flags, and there is no rig process."""
    spec = load_launch_file(LAB)
    names = {c.name for c in COMMANDS}
    commands = {node.name: _command(node) for node in spec.nodes}
    assert set(commands.values()) <= names
    assert "simrig" not in commands.values()
    assert sorted(commands.values()) == sorted(
        ["record", "camera", "camera", "tracker", "estimator", "controller", "wam"]
    )
    for node in spec.nodes:
        command = commands[node.name]
        if command == "record":
            parser = argparse.ArgumentParser()
            record.add_arguments(parser)
            args = parser.parse_args(list(node.argv[node.argv.index("record") + 1 :]))
            assert args.output.endswith("birdie-lab.mcap") and "$" not in args.output
            continue
        CONFIGS[command](node.params)
    with pytest.raises(Exception, match="unknown"):
        CONFIGS["tracker"]({**spec.node("tracker").params, "calibraton": "x"})


def test_the_arm_is_the_barrett_backend_on_the_wall_clock() -> None:
    """The driver's config names the Barrett backend (the class the node builds for it
    exists and is an ArmBackend), the wall clock, no lockstep, and a slowed arm; the
    controller's referee is the lab's (tracker + kinematics), not the rig's truth."""
    spec = load_launch_file(LAB)
    wam = WamNodeConfig.from_params(spec.node("wam").params)
    assert wam.backend == "barrett" and wam.clock == "wall" and not wam.lockstep
    assert wam.limits_scale < 1.0 and wam.barrett_config.startswith("/")
    backend = BarrettBackend(wam.barrett_config)
    assert backend.config_path == wam.barrett_config
    controller = ControllerConfig.from_params(spec.node("controller").params)
    assert controller.referee == "lab" and controller.clock == "wall" and not controller.lockstep
    cameras = [
        CameraNodeConfig.from_params(n.params) for n in spec.nodes if _command(n) == "camera"
    ]
    tracker = TrackerNodeConfig.from_params(spec.node("tracker").params)
    assert sorted(c.camera_id for c in cameras) == sorted(tracker.cameras)
    assert all(isinstance(c.device, int) for c in cameras)


def test_zenoh_stays_on_explicit_loopback_endpoints() -> None:
    """One router on 127.0.0.1 with an explicit port; no node is given its own endpoints,
    a Zenoh config file (which could turn scouting on) or the rig's keys."""
    spec = load_launch_file(LAB)
    assert spec.router.startswith("tcp/127.0.0.1:") and spec.router.rsplit(":", 1)[1].isdigit()
    for node in spec.nodes:
        words = " ".join(node.argv)
        for flag in ("--listen", "--connect", "--zenoh-config", "scouting", "simrig"):
            assert flag not in words, (node.name, flag)
        assert "BIRDIE_ZENOH" not in " ".join(node.env)


def _models(ids: tuple[str, ...], width: int = 640, height: int = 480) -> list[CameraModel]:
    K = np.array([[600.0, 0, width / 2], [0, 600.0, height / 2], [0, 0, 1]])
    return [
        CameraModel.from_pose(
            camera_id=c,
            width=width,
            height=height,
            K=K,
            D=np.zeros(5),
            R_wc=np.eye(3),
            t_wc=np.array([0.0, float(i), 3.0]),
        )
        for i, c in enumerate(ids)
    ]


def test_the_tracker_takes_the_lab_file_and_refuses_a_wrong_one(tmp_path: Path) -> None:
    """With the lab's tracker params and a calibration file for its cameras at its image
    size, the tracker starts with every camera calibrated; a file for other camera ids, or
    for another image size, is refused at start with the ids and sizes in the message."""
    params = load_launch_file(LAB).node("tracker").params
    good = save_calibration_file(tmp_path / "good.json", _models(("0", "1")))
    node = TrackerNode(TrackerNodeConfig.from_params({**params, "calibration": str(good)}))
    node._load_calibration_file()
    pipeline = node._current_pipeline()
    assert pipeline is not None and node.counts["calibration_errors"] == 0
    other_ids = save_calibration_file(tmp_path / "ids.json", _models(("0", "2")))
    node = TrackerNode(TrackerNodeConfig.from_params({**params, "calibration": str(other_ids)}))
    with pytest.raises(CalibrationError, match=r"\['0', '2'\].*\['1'\]"):
        node._load_calibration_file()
    other_size = save_calibration_file(tmp_path / "size.json", _models(("0", "1"), 1280, 1024))
    node = TrackerNode(TrackerNodeConfig.from_params({**params, "calibration": str(other_size)}))
    with pytest.raises(CalibrationError, match=r"\(1280, 1024\).*\(640, 480\)"):
        node._load_calibration_file()
