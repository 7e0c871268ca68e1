"""The generated URDF of the WAM with its racket: current, and its forward kinematics equal to
``drivers/wam/kinematics`` — read back by a small URDF reader written here from the URDF
spec (origin = Trans(xyz) · Rz(yaw) Ry(pitch) Rx(roll), then a revolute joint turns about
its axis), sharing no code with the DH implementation."""

from __future__ import annotations

import math
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from birdie.drivers.wam import kinematics as kin
from birdie.drivers.wam import urdf
from birdie.drivers.wam.limits import JointLimits

TOLERANCE_M = 1e-9


def _rot(axis: str, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    if axis == "x":
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    if axis == "y":
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues' rotation about a unit axis (3,)."""
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * (k @ k)


def _homogeneous(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = rotation
    out[:3, 3] = translation
    return out


class UrdfChain:
    """Link poses of a tree of fixed and revolute joints, from URDF text."""

    def __init__(self, text: str) -> None:
        root = ET.fromstring(text)
        self.links = [link.get("name") for link in root.findall("link")]
        self.joints = {}
        for joint in root.findall("joint"):
            origin = joint.find("origin")
            xyz = np.array([float(v) for v in origin.get("xyz", "0 0 0").split()])
            roll, pitch, yaw = (float(v) for v in origin.get("rpy", "0 0 0").split())
            rotation = _rot("z", yaw) @ _rot("y", pitch) @ _rot("x", roll)
            axis_element = joint.find("axis")
            axis = np.array(
                [
                    float(v)
                    for v in (
                        axis_element.get("xyz") if axis_element is not None else "1 0 0"
                    ).split()
                ]
            )
            self.joints[joint.find("child").get("link")] = {
                "name": joint.get("name"),
                "type": joint.get("type"),
                "parent": joint.find("parent").get("link"),
                "origin": _homogeneous(rotation, xyz),
                "axis": axis / np.linalg.norm(axis),
                "limit": joint.find("limit"),
            }

    def pose(self, link: str, q: dict[str, float]) -> np.ndarray:
        """World pose (4, 4) of ``link`` for joint positions by joint name."""
        if link not in self.joints:
            return np.eye(4)
        joint = self.joints[link]
        motion = np.eye(4)
        if joint["type"] == "revolute":
            motion[:3, :3] = _axis_angle(joint["axis"], q[joint["name"]])
        return self.pose(joint["parent"], q) @ joint["origin"] @ motion


@pytest.fixture(scope="module")
def chain() -> UrdfChain:
    return UrdfChain(urdf.URDF_PATH.read_text(encoding="utf-8"))


def _random_q(rng: np.random.Generator, n: int) -> np.ndarray:
    limits = JointLimits()
    return rng.uniform(limits.position_min, limits.position_max, size=(n, kin.N_JOINTS))


def test_checked_in_urdf_is_current() -> None:
    """drivers/wam/wam_racket.urdf is exactly what the generator writes (regenerate with
    `birdie urdf -o drivers/wam/wam_racket.urdf`)."""
    assert urdf.is_current()


def test_urdf_forward_kinematics_equal_the_dh_model(chain: UrdfChain) -> None:
    """At 200 random joint positions within the limits, the URDF's tool plate is DH frame 7,
    each wam_link{i} is DH frame i−1 turned by q_i, and racket_string_bed sits at the
    string-bed centre with axes (normal, width, shaft) — all within 1e-9 m (and 1e-9 in
    rotation entries)."""
    rng = np.random.default_rng(15)
    qs = _random_q(rng, 200)
    worst = 0.0
    for q in qs:
        by_name = {urdf.joint_name(j + 1): float(q[j]) for j in range(kin.N_JOINTS)}
        frames = kin.joint_frames(q)
        bed = kin.racket_pose(frames)
        tool = chain.pose("wam_tool_plate", by_name)
        worst = max(worst, np.abs(tool - frames[7]).max())
        for j in range(1, kin.N_JOINTS + 1):
            expected = frames[j - 1].copy()
            expected[:3, :3] = expected[:3, :3] @ _rot("z", q[j - 1])
            worst = max(worst, np.abs(chain.pose(urdf.link_name(j), by_name) - expected).max())
        string_bed = chain.pose("racket_string_bed", by_name)
        axes = np.column_stack([bed.normal, bed.width, bed.shaft])
        worst = max(worst, np.abs(string_bed[:3, 3] - bed.centre).max())
        worst = max(worst, np.abs(string_bed[:3, :3] - axes).max())
    assert worst <= TOLERANCE_M


def test_the_reader_sees_a_wrong_dh_constant(chain: UrdfChain) -> None:
    """The comparison is not trivially true: the URDF with the upper arm 1 µm longer puts
    the tool plate more than 1e-9 m away from the DH model."""
    text = urdf.URDF_PATH.read_text(encoding="utf-8")
    wrong = text.replace('xyz="0.045 0 0.55"', 'xyz="0.045 0 0.550001"')
    assert wrong != text
    q = _random_q(np.random.default_rng(1), 1)[0]
    by_name = {urdf.joint_name(j + 1): float(q[j]) for j in range(kin.N_JOINTS)}
    gap = np.abs(UrdfChain(wrong).pose("wam_tool_plate", by_name) - kin.joint_frames(q)[7]).max()
    assert gap > 1e-7


def test_urdf_names_joints_like_the_bus_and_carries_the_safety_limits(chain: UrdfChain) -> None:
    """Revolute joints are wam_j1..wam_j7 (the JointStates names) with the safety filter's
    position range and velocity limit; the tree is rooted at the world frame."""
    limits = JointLimits()
    revolute = [j for j in chain.joints.values() if j["type"] == "revolute"]
    assert [j["name"] for j in revolute] == [f"wam_j{i}" for i in range(1, 8)]
    for i, joint in enumerate(revolute):
        assert float(joint["limit"].get("lower")) == limits.position_min[i]
        assert float(joint["limit"].get("upper")) == limits.position_max[i]
        assert float(joint["limit"].get("velocity")) == limits.velocity[i]
    assert chain.links[0] == "world"
    assert "world" not in chain.joints


def test_birdie_urdf_writes_the_file(tmp_path: Path) -> None:
    """`birdie urdf -o FILE` writes the generated URDF and exits 0."""
    out = tmp_path / "robot" / "wam.urdf"
    result = subprocess.run(
        [sys.executable, "-m", "birdie.launch.cli", "urdf", "-o", str(out)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 0, result.stderr
    assert out.read_text(encoding="utf-8") == urdf.urdf_text()
