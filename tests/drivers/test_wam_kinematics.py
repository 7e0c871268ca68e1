"""Forward kinematics of the WAM against a product-of-exponentials model written from the
DH geometry by hand, and against known configurations."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from birdie.bus import frames as world
from birdie.drivers.wam import kinematics as kin
from birdie.drivers.wam.errors import KinematicsError

BASE = np.array([0.0, 0.0, world.WAM_BASE_HEIGHT])
Y = np.array([0.0, 1.0, 0.0])
Z = np.array([0.0, 0.0, 1.0])

# At q = 0 the WAM stands straight up. Joint axes (unit ω) and a point on each, read off the
# DH table: joints 1, 3, 5, 7 turn about world z, joints 2, 4, 6 about world y; joint 4 sits at
# the elbow offset a3 = 0.045 m in x, 0.55 m up; the wrist joints 6 and 7 at 0.55 + 0.3 m.
AXES = [Z, Y, Z, Y, Z, Y, Z]
POINTS = [
    BASE,
    BASE,
    BASE,
    BASE + np.array([0.045, 0.0, 0.55]),
    BASE + np.array([0.0, 0.0, 0.55]),
    BASE + np.array([0.0, 0.0, 0.85]),
    BASE + np.array([0.0, 0.0, 0.85]),
]
# Home pose of each DH frame k = 1..7: frame origins on the vertical line (except frame 3 at
# the elbow offset) and rotations Rx(−π/2) for k = 1, 3, 5, identity otherwise (twists cancel).
HOME_ORIGINS = [
    BASE,
    BASE,
    BASE + np.array([0.045, 0.0, 0.55]),
    BASE + np.array([0.0, 0.0, 0.55]),
    BASE + np.array([0.0, 0.0, 0.85]),
    BASE + np.array([0.0, 0.0, 0.85]),
    BASE + np.array([0.0, 0.0, 0.91]),
]
RX_MINUS = Rotation.from_euler("x", -90, degrees=True).as_matrix()


def _twist_exp(omega: np.ndarray, point: np.ndarray, angle: float) -> np.ndarray:
    """exp([S] θ) for a revolute screw through `point` along unit `omega` (Rodrigues)."""
    out = np.eye(4)
    rot = Rotation.from_rotvec(omega * angle).as_matrix()
    out[:3, :3] = rot
    out[:3, 3] = (np.eye(3) - rot) @ point
    return out


def _poe_frame(q: np.ndarray, k: int) -> np.ndarray:
    """Pose of DH frame k (1..7) by the product of exponentials."""
    home = np.eye(4)
    home[:3, :3] = RX_MINUS if k in (1, 3, 5) else np.eye(3)
    home[:3, 3] = HOME_ORIGINS[k - 1]
    out = np.eye(4)
    for i in range(k):
        out = out @ _twist_exp(AXES[i], POINTS[i], q[i])
    return out @ home


def test_zero_configuration_is_straight_up() -> None:
    """At q = 0 the tool plate is at z = 1.0 + 0.55 + 0.3 + 0.06 above the floor, on the base
    axis, with the world's orientation, and the string bed 0.565 m above it facing +x."""
    frames = kin.joint_frames(np.zeros(7))
    np.testing.assert_allclose(frames[7][:3, 3], [0.0, 0.0, 1.0 + 0.55 + 0.3 + 0.06], atol=1e-12)
    np.testing.assert_allclose(frames[7][:3, :3], np.eye(3), atol=1e-12)
    pose = kin.racket_pose(frames)
    np.testing.assert_allclose(pose.centre, [0.0, 0.0, 1.91 + 0.565], atol=1e-12)
    np.testing.assert_allclose(pose.normal, [1.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(pose.shaft, [0.0, 0.0, 1.0], atol=1e-12)


def test_frames_match_product_of_exponentials() -> None:
    """Every DH frame of random configurations equals the product-of-exponentials model built
    from the joint axes read off the geometry by hand (within 1e-12)."""
    rng = np.random.default_rng(5)
    q = rng.uniform(-math.pi, math.pi, size=(50, 7))
    frames = kin.joint_frames(q)
    for n in range(len(q)):
        for k in range(1, 8):
            np.testing.assert_allclose(frames[n, k], _poe_frame(q[n], k), atol=1e-12)


def test_single_joint_rotations_move_the_tool_as_expected() -> None:
    """Joint 2 at +90° tips the arm over towards +x (right-hand rule about +y): the tool plate
    lands 0.91 m out along x at base height (the two elbow offsets cancel)."""
    q = np.zeros(7)
    q[1] = math.pi / 2
    tool = kin.joint_frames(q)[7][:3, 3]
    np.testing.assert_allclose(tool, [0.91, 0.0, 1.0], atol=1e-12)


def test_batch_equals_single() -> None:
    """A batch (n, 7) gives the same frames, points and racket pose as one call per row."""
    rng = np.random.default_rng(6)
    q = rng.uniform(-2.0, 2.0, size=(8, 7))
    frames = kin.joint_frames(q)
    points = kin.link_points(q)
    for n in range(len(q)):
        np.testing.assert_allclose(frames[n], kin.joint_frames(q[n]), atol=1e-14)
        np.testing.assert_allclose(points[n], kin.link_points(q[n]), atol=1e-14)
    pose = kin.racket_pose(frames)
    np.testing.assert_allclose(points[:, kin.POINT_INDEX["racket_centre"]], pose.centre, atol=1e-14)


def test_dh_transforms_chain_to_joint_frames() -> None:
    """Chaining the local DH transforms from the base pose reproduces joint_frames."""
    q = np.random.default_rng(7).uniform(-2.0, 2.0, size=(4, 7))
    local = kin.dh_transforms(q)
    frames = kin.joint_frames(q)
    for n in range(len(q)):
        pose = np.eye(4)
        pose[:3, 3] = BASE
        for i in range(7):
            pose = pose @ local[n, i]
            np.testing.assert_allclose(pose, frames[n, i + 1], atol=1e-12)


def test_link_points_lie_on_the_links() -> None:
    """The upper-arm end is 0.55 m from the shoulder along frame 2's z; the racket tip is
    head_semi_z beyond the string-bed centre along the shaft; the sides are head_semi_y
    across it."""
    q = np.random.default_rng(8).uniform(-2.0, 2.0, size=(5, 7))
    points = kin.link_points(q)
    frames = kin.joint_frames(q)
    i = kin.POINT_INDEX
    np.testing.assert_allclose(
        points[:, i["upper_arm_end"]], frames[:, 2, :3, 3] + 0.55 * frames[:, 2, :3, 2], atol=1e-12
    )
    pose = kin.racket_pose(frames)
    np.testing.assert_allclose(
        points[:, i["racket_tip"]], pose.centre + world.RACKET_HEAD_SEMI_Z * pose.shaft, atol=1e-12
    )
    np.testing.assert_allclose(
        points[:, i["racket_left"]], pose.centre + world.RACKET_HEAD_SEMI_Y * pose.width, atol=1e-12
    )


def test_base_position_shifts_everything() -> None:
    """Moving the base translates every frame and leaves rotations unchanged."""
    q = np.random.default_rng(9).uniform(-2.0, 2.0, size=7)
    shifted = kin.joint_frames(q, base_position=(1.0, -2.0, 0.5))
    plain = kin.joint_frames(q)
    np.testing.assert_allclose(shifted[:, :3, :3], plain[:, :3, :3], atol=1e-14)
    np.testing.assert_allclose(
        shifted[:, :3, 3] - plain[:, :3, 3], np.tile([1.0, -2.0, -0.5], (8, 1)), atol=1e-14
    )


@pytest.mark.parametrize("bad", [np.zeros(6), np.zeros((3, 8)), np.full(7, np.nan)])
def test_bad_joint_positions_are_rejected(bad: np.ndarray) -> None:
    """Joint positions of the wrong shape or with a NaN raise KinematicsError."""
    with pytest.raises(KinematicsError):
        kin.joint_frames(bad)


def test_racket_geometry_is_validated() -> None:
    """A head longer than the bed offset, or a non-positive size, is refused."""
    with pytest.raises(KinematicsError, match="head_semi_z"):
        kin.RacketGeometry(bed_offset=0.1, head_semi_z=0.2)
    with pytest.raises(KinematicsError, match="head_semi_y"):
        kin.RacketGeometry(head_semi_y=0.0)


def test_matches_the_rig_mujoco_model() -> None:
    """The tool plate and string-bed centre agree with the sim rig's MuJoCo model (written
    separately from the same DH table) at random configurations, within 1e-9 m / 1e-9."""
    mujoco = pytest.importorskip("mujoco")
    from birdie.simrig.assets.wam_court import build_mjcf
    from birdie.simrig.config import RigConfig

    model = mujoco.MjModel.from_xml_string(build_mjcf(RigConfig(), visuals=False))
    data = mujoco.MjData(model)
    tool = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "tool_plate")
    bed = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "string_bed")
    joints = [
        model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"j{i + 1}")]
        for i in range(7)
    ]
    rng = np.random.default_rng(10)
    for q in rng.uniform(-2.5, 2.5, size=(30, 7)):
        data.qpos[:] = 0.0
        data.qpos[joints] = q
        mujoco.mj_kinematics(model, data)
        frames = kin.joint_frames(q)
        np.testing.assert_allclose(data.site_xpos[tool], frames[7][:3, 3], atol=1e-9)
        np.testing.assert_allclose(data.site_xmat[tool].reshape(3, 3), frames[7][:3, :3], atol=1e-9)
        np.testing.assert_allclose(data.site_xpos[bed], kin.racket_pose(frames).centre, atol=1e-9)
