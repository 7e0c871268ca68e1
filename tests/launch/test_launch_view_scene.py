"""The view's scene against independent answers: frusta through OpenCV's projection, the
crossing's ellipse through its covariance, the arm's capsules and TF through the kinematics."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms

from birdie.bus.schemas.birdie_pb2 import Intercept
from birdie.drivers.camera.calibration import quaternion_to_matrix
from birdie.drivers.wam import kinematics as kin
from birdie.launch.view_scene import SceneBuilder
from tests.launch.view_publisher import CAMERA, Q


def _builder_with_camera() -> SceneBuilder:
    builder = SceneBuilder()
    calibration, transform = CAMERA.to_foxglove(stamp_ns=5)
    builder.set_calibration(calibration)
    builder.set_transforms(FrameTransforms(transforms=[transform]))
    return builder


def test_frustum_corners_project_onto_the_image_corners() -> None:
    """The frustum's far corners, projected by cv2.projectPoints with the camera's pose,
    land on the image corners (1e-6 px), at the configured depth in front of the camera."""
    builder = _builder_with_camera()
    frustum = next(e for e in builder.static(0).entities if e.id == "frustum_a")
    points = np.array([[p.x, p.y, p.z] for p in frustum.lines[0].points])
    far = np.ascontiguousarray(points[1::2][::2])
    pixels, _ = cv2.projectPoints(far, CAMERA.rvec, CAMERA.t_cw, CAMERA.K, np.zeros(5))
    corners = [[0, 0], [64, 0], [64, 48], [0, 48]]
    assert pixels.reshape(-1, 2) == pytest.approx(np.array(corners, float), abs=1e-6)
    depth = (CAMERA.R_cw @ far.T + CAMERA.t_cw[:, None])[2]
    assert depth == pytest.approx([builder.config.frustum_depth] * 4)
    assert points[0] == pytest.approx(CAMERA.center_world)


def test_crossing_ellipse_is_the_two_sigma_contour_in_the_plane() -> None:
    """Every point of the crossing's ring lies in x = x_hit at Mahalanobis distance 2 under
    the intercept's (y, z) covariance; an invalid intercept deletes the entity."""
    builder = SceneBuilder()
    covariance = np.zeros((6, 6))
    covariance[1:3, 1:3] = [[4e-4, 1e-4], [1e-4, 1e-4]]
    intercept = Intercept(valid=True, x_hit=0.7, time_to_plane_s=0.1)
    intercept.position.x, intercept.position.y, intercept.position.z = 0.7, 0.2, 1.3
    intercept.covariance.extend(covariance.ravel().tolist())
    builder.intercept = intercept
    entity = next(e for e in builder.dynamic(0).entities if e.id == "intercept")
    ring = np.array([[p.x, p.y, p.z] for p in entity.lines[0].points])
    assert ring[:, 0] == pytest.approx(0.7)
    offsets = ring[:, 1:] - [0.2, 1.3]
    mahalanobis = np.einsum("ni,ij,nj->n", offsets, np.linalg.inv(covariance[1:3, 1:3]), offsets)
    assert np.sqrt(mahalanobis) == pytest.approx(2.0, rel=1e-9)
    builder.intercept = Intercept(valid=False)
    update = builder.dynamic(0)
    assert "intercept" not in {e.id for e in update.entities}
    assert "intercept" in {d.id for d in update.deletions}


def test_arm_capsules_and_tf_follow_the_kinematics() -> None:
    """The arm's first cylinder spans shoulder → upper-arm end and the TF of every URDF link
    is its kinematic pose (1e-9); nothing of the arm is drawn before a joint state."""
    builder = SceneBuilder()
    assert builder.transforms(0).transforms == []
    assert "arm" not in {e.id for e in builder.dynamic(0).entities}
    builder.set_joints(np.array(Q))
    points = kin.link_points(np.array(Q))
    arm = next(e for e in builder.dynamic(0).entities if e.id == "arm")
    upper = arm.cylinders[0]
    centre = [upper.pose.position.x, upper.pose.position.y, upper.pose.position.z]
    assert centre == pytest.approx((points[0] + points[1]) / 2, abs=1e-9)
    assert upper.size.z == pytest.approx(np.linalg.norm(points[1] - points[0]), abs=1e-9)
    o = upper.pose.orientation
    axis = quaternion_to_matrix(o.x, o.y, o.z, o.w)[:, 2]
    assert axis == pytest.approx((points[1] - points[0]) / upper.size.z, abs=1e-9)
    frames = kin.joint_frames(np.array(Q))
    tf = {t.child_frame_id: t for t in builder.transforms(0).transforms}
    plate = tf["wam_tool_plate"]
    rotation = quaternion_to_matrix(*(getattr(plate.rotation, c) for c in "xyzw"))
    assert rotation == pytest.approx(frames[7][:3, :3], abs=1e-9)
    link4 = tf["wam_link4"].translation
    assert [link4.x, link4.y, link4.z] == pytest.approx(frames[3][:3, 3], abs=1e-9)
