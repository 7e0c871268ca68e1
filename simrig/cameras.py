"""Calibrated pinhole cameras of the rig: projection, viewing rays, the published calibration.

A :class:`Camera` is built from a :class:`~birdie.simrig.camera_config.CameraConfig` and
is the single source of truth for what the rig renders *and* what it publishes: the
renderer projects with exactly the K, D, rvec and tvec that go out as Foxglove
``CameraCalibration`` and ``FrameTransform``, so a tracker that rebuilds them from the
messages sees the same geometry the images were drawn with.

Conventions
-----------
- Camera frame ``camera_{id}``: OpenCV optical frame, x right, y down, z forward.
- ``rotation_world_camera`` (3, 3) has the camera axes, expressed in world coordinates,
  as columns; ``position_world`` (3,) is the optical centre in the world frame [m].
- World → camera (what ``cv2.projectPoints`` takes): ``p_cam = R_cw @ (p_world - c)``
  with ``R_cw = rotation_world_camera.T``, i.e. ``rvec = Rodrigues(R_cw)`` and
  ``tvec = -R_cw @ c``.
- ``FrameTransform`` (parent ``world``, child ``camera_{id}``) carries the camera pose in
  the world: translation = ``position_world``, rotation = the quaternion (x, y, z, w) of
  ``rotation_world_camera``. A point given in camera coordinates maps to the world as
  ``p_world = R(q) @ p_cam + translation`` (the ROS/Foxglove tf convention).

The ray geometry at the end (capsules along pixel rays, in the camera frame) is what the
renderer uses to hide the shuttle behind the arm and racket.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import cv2
import numpy as np
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from scipy.spatial.transform import Rotation

from birdie.bus.frames import WORLD_FRAME, camera_frame

if TYPE_CHECKING:
    from birdie.simrig.camera_config import CameraConfig

#: Points closer to the optical centre than this along the optical axis are "behind" [m].
NEAR_DEPTH = 1e-3


def look_at_rotation(position: np.ndarray, target: np.ndarray, up: np.ndarray) -> np.ndarray:
    """The camera-in-world rotation of a camera at ``position`` looking at ``target``.

    position, target, up: (3,) world coordinates [m]; ``up`` is the world direction that
    should appear upwards in the image (it must not be parallel to the viewing direction).
    Returns R_wc (3, 3) whose columns are the optical x (right), y (down), z (forward) axes.
    """
    forward = np.asarray(target, float) - np.asarray(position, float)
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, np.asarray(up, float))
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    return np.column_stack([right, down, forward])


def radial_distortion_slope(distortion: np.ndarray, r2: np.ndarray) -> np.ndarray:
    """d r_d / d r of plumb_bob's radial term at squared normalised radii r2."""
    k1, k2, _, _, k3 = distortion
    return 1.0 + 3.0 * k1 * r2 + 5.0 * k2 * r2**2 + 7.0 * k3 * r2**3


def field_radius(distortion: np.ndarray) -> float:
    """Normalised radius (tan of the off-axis angle) up to which plumb_bob's radial term grows.

    The first positive root of d r_d / d r (a cubic in r²); beyond it the projection folds
    back. ``inf`` when the radial term grows for ever.
    """
    k1, k2, _, _, k3 = distortion
    roots = np.roots(np.trim_zeros([7.0 * k3, 5.0 * k2, 3.0 * k1, 1.0], "f"))
    positive = [r.real for r in roots if abs(r.imag) < 1e-12 and r.real > 0.0]
    return math.sqrt(min(positive)) if positive else math.inf


@dataclass(frozen=True)
class Projection:
    """Image projection of world points.

    pixels: (n, 2) distorted pixel coordinates (u, v) [px], OpenCV convention (the centre
        of pixel (row i, column j) is (u, v) = (j, i));
    depth: (n,) z in the camera frame [m];
    valid: (n,) in front of the camera (depth > NEAR_DEPTH) and inside the lens's field
        (where the radial distortion still grows with the angle off-axis); elsewhere the
        pixels are meaningless (the polynomial folds back: a point 70° off-axis can land
        near the image centre);
    in_image: (n,) valid and inside [0, width - 1] x [0, height - 1].
    """

    pixels: np.ndarray
    depth: np.ndarray
    valid: np.ndarray
    in_image: np.ndarray


class Camera:
    """A calibrated camera: intrinsics K, plumb_bob distortion D, pose in the world.

    config: the camera's configuration (see ``CameraConfig``).
    """

    def __init__(self, config: CameraConfig) -> None:
        self.config = config
        self.camera_id = config.camera_id
        self.frame_id = camera_frame(config.camera_id)
        self.width = config.width
        self.height = config.height
        self.K = np.array(
            [[config.fx, 0.0, config.cx], [0.0, config.fy, config.cy], [0.0, 0.0, 1.0]]
        )
        self.D = np.array(config.distortion, dtype=float)
        self.position_world = np.array(config.position, dtype=float)
        self.rotation_world_camera = look_at_rotation(
            self.position_world, np.array(config.look_at, float), np.array(config.up, float)
        )
        self.R_cw = self.rotation_world_camera.T.copy()
        self.tvec = -self.R_cw @ self.position_world
        self.rvec = cv2.Rodrigues(self.R_cw)[0].ravel()
        self.period_ns = round(1e9 / config.rate_hz)
        self.field_radius = field_radius(self.D)
        corners = [
            [0, 0],
            [self.width - 1, 0],
            [0, self.height - 1],
            [self.width - 1, self.height - 1],
        ]
        reach = float(
            np.max(np.linalg.norm(self.normalized_rays(np.array(corners, float))[:, :2], axis=1))
        )
        slope = radial_distortion_slope(self.D, np.linspace(0.0, reach, 200) ** 2)
        #: Largest factor by which undistortion lengthens a small radial step inside the image.
        self.undistortion_stretch = float(max(1.0, 1.0 / np.min(slope)))

    def world_to_camera(self, points_world: np.ndarray) -> np.ndarray:
        """World points (n, 3) [m] in the camera's optical frame (n, 3) [m]."""
        return (np.asarray(points_world, float) - self.position_world) @ self.rotation_world_camera

    def project(self, points_world: np.ndarray) -> Projection:
        """Project world points (n, 3) [m] with ``cv2.projectPoints`` and the published calibration."""
        points = np.asarray(points_world, dtype=float).reshape(-1, 3)
        pixels = cv2.projectPoints(points, self.rvec, self.tvec, self.K, self.D)[0].reshape(-1, 2)
        local = self.world_to_camera(points)
        depth = local[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            off_axis = np.hypot(local[:, 0], local[:, 1]) / depth
        valid = (depth > NEAR_DEPTH) & (off_axis < self.field_radius)
        u, v = pixels[:, 0], pixels[:, 1]
        in_image = valid & (u >= 0.0) & (u <= self.width - 1) & (v >= 0.0) & (v <= self.height - 1)
        return Projection(pixels=pixels, depth=depth, valid=valid, in_image=in_image)

    def normalized_rays(self, pixels: np.ndarray) -> np.ndarray:
        """Undistorted viewing rays (n, 3) with z = 1 in the camera frame for pixels (n, 2) [px]."""
        pts = np.asarray(pixels, dtype=np.float64).reshape(-1, 1, 2)
        xy = cv2.undistortPoints(pts, self.K, self.D).reshape(-1, 2)
        return np.column_stack([xy, np.ones(len(xy))])

    def exposure_start_ns(self, frame_index: int) -> int:
        """Start of frame ``frame_index``'s exposure on the rig clock [ns]."""
        return frame_index * self.period_ns + round(self.config.phase_s * 1e9)

    def mid_exposure_ns(self, frame_index: int) -> int:
        """Mid-exposure instant of frame ``frame_index`` [ns]: the frame's stamp."""
        return self.exposure_start_ns(frame_index) + round(self.config.exposure_s * 0.5e9)

    def calibration_message(self, stamp_ns: int) -> CameraCalibration:
        """The Foxglove ``CameraCalibration``: plumb_bob D (5), K (9), R = I (9), P = [K|0] (12)."""
        msg = CameraCalibration(
            frame_id=self.frame_id,
            width=self.width,
            height=self.height,
            distortion_model="plumb_bob",
        )
        msg.timestamp.FromNanoseconds(int(stamp_ns))
        msg.D.extend(self.D.tolist())
        msg.K.extend(self.K.ravel().tolist())
        msg.R.extend(np.eye(3).ravel().tolist())
        msg.P.extend(np.hstack([self.K, np.zeros((3, 1))]).ravel().tolist())
        return msg

    def frame_transform_message(self, stamp_ns: int) -> FrameTransform:
        """The Foxglove ``FrameTransform`` world → ``camera_{id}``: the camera's pose in the world."""
        msg = FrameTransform(parent_frame_id=WORLD_FRAME, child_frame_id=self.frame_id)
        msg.timestamp.FromNanoseconds(int(stamp_ns))
        x, y, z = self.position_world.tolist()
        msg.translation.x, msg.translation.y, msg.translation.z = x, y, z
        qx, qy, qz, qw = Rotation.from_matrix(self.rotation_world_camera).as_quat().tolist()
        msg.rotation.x, msg.rotation.y, msg.rotation.z, msg.rotation.w = qx, qy, qz, qw
        return msg

    def ray_angle_deg(self, other: Camera, point_world: np.ndarray) -> float:
        """Angle between this camera's and ``other``'s rays to a world point (3,) [deg]."""
        a = np.asarray(point_world, float) - self.position_world
        b = np.asarray(point_world, float) - other.position_world
        cos = float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)))
        return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


def clip_segments_to_front(
    a: np.ndarray, b: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The parts of segments a–b (n, 3) (camera frame) in front of the near plane.

    Returns the clipped ends (n, 3), (n, 3) and keep (n,): False for a segment wholly
    behind (its ends are then meaningless).
    """
    near = 10.0 * NEAR_DEPTH
    a, b = np.array(a, dtype=float), np.array(b, dtype=float)
    a_behind, b_behind = a[:, 2] < near, b[:, 2] < near
    keep = ~(a_behind & b_behind)
    crossing = keep & (a_behind | b_behind)
    if np.any(crossing):
        s = (near - a[crossing, 2]) / (b[crossing, 2] - a[crossing, 2])
        cut = a[crossing] + s[:, None] * (b[crossing] - a[crossing])
        a[crossing & a_behind] = cut[a_behind[crossing]]
        b[crossing & b_behind] = cut[b_behind[crossing]]
    return a, b, keep


def point_segment_distances(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distances (n,) from point p (d,) to segments a–b (n, d)."""
    ab = b - a
    s = np.clip(
        np.sum((p - a) * ab, axis=1) / np.maximum(np.sum(ab * ab, axis=1), 1e-300), 0.0, 1.0
    )
    return np.linalg.norm(p - (a + s[:, None] * ab), axis=1)


def ray_capsule_coverage(
    rays: np.ndarray, a: np.ndarray, b: np.ndarray, radius: float, focal: float
) -> tuple[np.ndarray, np.ndarray]:
    """Anti-aliased coverage and front-surface depth of a capsule along pixel rays.

    rays: (h, w, 3) directions with z = 1 from the optical centre; a, b: (3,) capsule axis
    ends, camera frame [m]; radius [m]; focal: focal length [px] (sets the edge ramp to
    one pixel at the capsule's range). Returns coverage (h, w) in [0, 1] and the depth z
    of the capsule's nearest surface along each ray (h, w) [m].
    """
    axis = b - a
    dd = np.einsum("hwk,hwk->hw", rays, rays)
    da = rays @ a
    dv = rays @ axis
    vv = float(axis @ axis)
    va = float(axis @ a)
    denom = dd * vv - dv * dv
    safe = np.where(np.abs(denom) > 1e-12 * dd * max(vv, 1e-12), denom, np.inf)
    s = np.clip((dv * da - dd * va) / safe, 0.0, 1.0)
    t = np.maximum((da + s * dv) / dd, 0.0)
    closest = a[None, None, :] + s[..., None] * axis[None, None, :]
    gap = np.linalg.norm(t[..., None] * rays - closest, axis=2)
    pixel_size = np.maximum(t * np.sqrt(dd), 1e-6) / focal
    coverage = np.clip((radius - gap) / pixel_size + 0.5, 0.0, 1.0)
    return coverage, t - radius
