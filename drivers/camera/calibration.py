"""A calibrated camera: intrinsics, distortion and pose, built from Foxglove messages.

Conventions. The camera frame is OpenCV's optical frame (x right, y down, z forward).
Pixel coordinates (u, v) have integer values at pixel centres, as in ``cv2.projectPoints``.
The extrinsics stored here map world to camera, ``p_cam = R_cw p_world + t_cw`` (OpenCV's
rvec/tvec); a ``foxglove.FrameTransform`` from ``world`` to ``camera_{id}`` carries the
inverse, the camera's pose in the world: ``p_world = R_wc p_cam + t_wc``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from birdie.bus.frames import WORLD_FRAME, camera_frame
from birdie.drivers.camera.errors import CalibrationError, FrameFormatError

#: Distortion models understood, with their number of coefficients (OpenCV order).
DISTORTION_MODELS = {"plumb_bob": 5, "rational_polynomial": 8}

#: Iterate undistortion to convergence, not OpenCV's default fixed 5 steps.
_UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 50, 1e-12)


def quaternion_to_matrix(x: float, y: float, z: float, w: float) -> np.ndarray:
    """Rotation matrix (3, 3) of a unit quaternion (x, y, z, w); raises if far from unit."""
    norm = float(np.sqrt(x * x + y * y + z * z + w * w))
    if not abs(norm - 1.0) <= 1e-3:
        raise CalibrationError(
            f"rotation quaternion has norm {norm:.6g}; a unit quaternion (|q| = 1 ± 1e-3) is required"
        )
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_quaternion(rotation: np.ndarray) -> tuple[float, float, float, float]:
    """Unit quaternion (x, y, z, w), w >= 0, of a rotation matrix (3, 3)."""
    rvec, _ = cv2.Rodrigues(np.asarray(rotation, dtype=np.float64))
    angle = float(np.linalg.norm(rvec))
    axis = rvec.ravel() / angle if angle > 0 else np.zeros(3)
    s = np.sin(angle / 2)
    return float(axis[0] * s), float(axis[1] * s), float(axis[2] * s), float(np.cos(angle / 2))


@dataclass(frozen=True, kw_only=True)
class CameraModel:
    """A pinhole camera with OpenCV distortion and a world pose.

    camera_id: id of the camera (TF frame ``camera_{camera_id}``).
    width, height: image size [px].
    K: (3, 3) intrinsic matrix [px]. D: (5,) plumb_bob [k1, k2, p1, p2, k3] or (8,).
    R_cw: (3, 3) rotation world -> camera. t_cw: (3,) translation world -> camera [m].
    Derived: rvec (3,) Rodrigues vector of R_cw; extrinsic (3, 4) [R_cw | t_cw], world
    points to camera coordinates (the normalized projection matrix).
    """

    camera_id: str
    width: int
    height: int
    K: np.ndarray
    D: np.ndarray
    R_cw: np.ndarray
    t_cw: np.ndarray
    rvec: np.ndarray = field(init=False, repr=False)
    extrinsic: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        name = f"camera {self.camera_id!r}"
        if self.width <= 0 or self.height <= 0:
            raise CalibrationError(
                f"{name}: width and height must be > 0, got {self.width}x{self.height}"
            )
        K = _readonly(self.K, (3, 3), f"{name}: K")
        if not (K[0, 0] > 0 and K[1, 1] > 0):
            raise CalibrationError(f"{name}: focal lengths fx={K[0, 0]}, fy={K[1, 1]} must be > 0")
        if K[1, 0] != 0 or K[2, 0] != 0 or K[2, 1] != 0 or K[2, 2] != 1:
            raise CalibrationError(
                f"{name}: K must be upper triangular with K[2,2] = 1, got {K.tolist()}"
            )
        D = np.array(self.D, dtype=np.float64).ravel()
        if D.size not in DISTORTION_MODELS.values():
            raise CalibrationError(
                f"{name}: D has {D.size} coefficients; allowed: {sorted(DISTORTION_MODELS.values())}"
            )
        D.setflags(write=False)
        R = _readonly(self.R_cw, (3, 3), f"{name}: R_cw")
        if not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
            raise CalibrationError(f"{name}: R_cw is not a rotation matrix (orthonormal, det +1)")
        t = _readonly(self.t_cw, (3,), f"{name}: t_cw")
        rvec, _ = cv2.Rodrigues(R)
        extrinsic = np.hstack([R, t[:, None]])
        extrinsic.setflags(write=False)
        values = {
            "K": K,
            "D": D,
            "R_cw": R,
            "t_cw": t,
            "rvec": rvec.ravel(),
            "extrinsic": extrinsic,
        }
        for key, value in values.items():
            object.__setattr__(self, key, value)

    @classmethod
    def from_pose(
        cls,
        *,
        camera_id: str,
        width: int,
        height: int,
        K: np.ndarray,
        D: np.ndarray,
        R_wc: np.ndarray,
        t_wc: np.ndarray,
    ) -> CameraModel:
        """Build from the camera's pose in the world (p_world = R_wc p_cam + t_wc)."""
        R_wc = np.asarray(R_wc, dtype=np.float64)
        t_wc = np.asarray(t_wc, dtype=np.float64)
        return cls(
            camera_id=camera_id,
            width=width,
            height=height,
            K=K,
            D=D,
            R_cw=R_wc.T,
            t_cw=-R_wc.T @ t_wc,
        )

    @classmethod
    def from_foxglove(cls, calibration: object, transform: object) -> CameraModel:
        """Build from a ``foxglove.CameraCalibration`` and its ``foxglove.FrameTransform``.

        The transform must go from ``world`` to the calibration's ``frame_id``
        (``camera_{id}``); raises CalibrationError naming the offending field.
        """
        frame_id = calibration.frame_id
        prefix = camera_frame("")
        if not frame_id.startswith(prefix) or len(frame_id) == len(prefix):
            raise CalibrationError(f"CameraCalibration frame_id {frame_id!r} is not 'camera_<id>'")
        camera_id = frame_id[len(prefix) :]
        model = calibration.distortion_model
        if model not in DISTORTION_MODELS:
            raise CalibrationError(
                f"camera {camera_id!r}: distortion_model {model!r} not supported; "
                f"allowed: {sorted(DISTORTION_MODELS)}"
            )
        if len(calibration.D) != DISTORTION_MODELS[model]:
            raise CalibrationError(
                f"camera {camera_id!r}: distortion_model {model!r} needs "
                f"{DISTORTION_MODELS[model]} D coefficients, got {len(calibration.D)}"
            )
        if len(calibration.K) != 9:
            raise CalibrationError(
                f"camera {camera_id!r}: K must have 9 values (row-major 3x3), got {len(calibration.K)}"
            )
        if transform.parent_frame_id != WORLD_FRAME or transform.child_frame_id != frame_id:
            raise CalibrationError(
                f"camera {camera_id!r}: FrameTransform must go {WORLD_FRAME!r} -> {frame_id!r}, "
                f"got {transform.parent_frame_id!r} -> {transform.child_frame_id!r}"
            )
        q = transform.rotation
        R_wc = quaternion_to_matrix(q.x, q.y, q.z, q.w)
        t_wc = np.array([transform.translation.x, transform.translation.y, transform.translation.z])
        return cls.from_pose(
            camera_id=camera_id,
            width=int(calibration.width),
            height=int(calibration.height),
            K=np.array(calibration.K, dtype=np.float64).reshape(3, 3),
            D=np.array(calibration.D, dtype=np.float64),
            R_wc=R_wc,
            t_wc=t_wc,
        )

    def to_foxglove(self, *, stamp_ns: int = 0) -> tuple[object, object]:
        """The ``(foxglove.CameraCalibration, foxglove.FrameTransform)`` of this camera."""
        from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
        from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform

        frame_id = camera_frame(self.camera_id)
        calibration = CameraCalibration(
            frame_id=frame_id,
            width=self.width,
            height=self.height,
            distortion_model="plumb_bob" if self.D.size == 5 else "rational_polynomial",
            D=self.D.tolist(),
            K=self.K.ravel().tolist(),
            R=np.eye(3).ravel().tolist(),
            P=np.hstack([self.K, np.zeros((3, 1))]).ravel().tolist(),
        )
        calibration.timestamp.FromNanoseconds(stamp_ns)
        transform = FrameTransform(parent_frame_id=WORLD_FRAME, child_frame_id=frame_id)
        transform.timestamp.FromNanoseconds(stamp_ns)
        center = self.center_world
        transform.translation.x, transform.translation.y, transform.translation.z = center.tolist()
        qx, qy, qz, qw = matrix_to_quaternion(self.R_cw.T)
        transform.rotation.x, transform.rotation.y, transform.rotation.z, transform.rotation.w = (
            qx,
            qy,
            qz,
            qw,
        )
        return calibration, transform

    @property
    def center_world(self) -> np.ndarray:
        """Optical centre in the world frame (3,) [m]."""
        return -self.R_cw.T @ self.t_cw

    @property
    def projection_matrix(self) -> np.ndarray:
        """K [R_cw | t_cw] (3, 4): world points to undistorted pixels (homogeneous)."""
        return self.K @ self.extrinsic

    def check_image(self, image: np.ndarray) -> None:
        """Raise FrameFormatError unless ``image`` is (height, width) uint8."""
        if image.ndim != 2 or image.dtype != np.uint8 or image.shape != (self.height, self.width):
            raise FrameFormatError(
                f"camera {self.camera_id!r}: image is {image.shape} {image.dtype}, "
                f"calibration expects ({self.height}, {self.width}) uint8 (mono8)"
            )

    def project(self, points_world: np.ndarray) -> np.ndarray:
        """Distorted pixel coordinates (N, 2) of world points (N, 3) [m]."""
        points = np.asarray(points_world, dtype=np.float64).reshape(-1, 1, 3)
        pixels, _ = cv2.projectPoints(points, self.rvec, self.t_cw, self.K, self.D)
        return pixels.reshape(-1, 2)

    def project_with_jacobian(self, point_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Distorted pixel (2,) of one world point (3,) and its Jacobian d(u, v)/d(point) (2, 3)."""
        point = np.asarray(point_world, dtype=np.float64).reshape(1, 1, 3)
        pixels, jacobian = cv2.projectPoints(point, self.rvec, self.t_cw, self.K, self.D)
        # Columns 3:6 are d(pixel)/d(tvec) = d(pixel)/d(p_cam); chain through p_cam = R p + t.
        return pixels.reshape(2), jacobian[:, 3:6] @ self.R_cw

    def undistort(self, pixels: np.ndarray) -> np.ndarray:
        """Normalized image coordinates (N, 2) (x/z, y/z in the camera) of distorted pixels (N, 2)."""
        points = np.asarray(pixels, dtype=np.float64).reshape(-1, 1, 2)
        normalized = cv2.undistortPoints(points, self.K, self.D, criteria=_UNDISTORT_CRITERIA)
        return normalized.reshape(-1, 2)

    def depth(self, point_world: np.ndarray) -> float:
        """Depth z of a world point (3,) in this camera's frame [m]; > 0 in front."""
        return float(self.R_cw[2] @ np.asarray(point_world, dtype=np.float64) + self.t_cw[2])


def _readonly(value: np.ndarray, shape: tuple[int, ...], name: str) -> np.ndarray:
    array = np.array(value, dtype=np.float64)
    if array.shape != shape:
        raise CalibrationError(f"{name} must have shape {shape}, got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise CalibrationError(f"{name} contains non-finite values")
    array.setflags(write=False)
    return array
