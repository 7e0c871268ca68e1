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
    _pose: tuple = field(init=False, repr=False, compare=False)
    _intrinsics: tuple = field(init=False, repr=False, compare=False)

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
            # plain floats for project_point: R_cw row-major and t_cw; fx, fy, cx, cy and
            # k1, k2, p1, p2, k3, k4, k5, k6 (zeros past plumb_bob's five)
            "_pose": (tuple(R.ravel().tolist()), tuple(t.tolist())),
            "_intrinsics": (
                float(K[0, 0]),
                float(K[1, 1]),
                float(K[0, 2]),
                float(K[1, 2]),
                *(D.tolist() + [0.0] * (8 - D.size)),
            ),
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

    def project_point(
        self, x: float, y: float, z: float
    ) -> tuple[float, float, tuple[float, float, float, float, float, float]]:
        """Distorted pixel (u, v) of one world point (x, y, z) [m] and its Jacobian
        d(u, v)/d(point) (2×3 row-major), on plain floats: ``project_with_jacobian``'s
        model (OpenCV's, fx, fy, cx, cy and plumb_bob or rational distortion) at a third of
        cv2.projectPoints' cost for one point, for the triangulation's Gauss-Newton steps."""
        (r00, r01, r02, r10, r11, r12, r20, r21, r22), (t0, t1, t2) = self._pose
        fx, fy, cx, cy, k1, k2, p1, p2, k3, k4, k5, k6 = self._intrinsics
        cam_x = r00 * x + r01 * y + r02 * z + t0
        cam_y = r10 * x + r11 * y + r12 * z + t1
        inv_z = 1.0 / (r20 * x + r21 * y + r22 * z + t2)
        nx, ny = cam_x * inv_z, cam_y * inv_z
        r2 = nx * nx + ny * ny
        r4 = r2 * r2
        numerator = 1.0 + k1 * r2 + k2 * r4 + k3 * r4 * r2
        inv_den = 1.0 / (1.0 + k4 * r2 + k5 * r4 + k6 * r4 * r2)
        radial = numerator * inv_den
        # d radial / d r2, times 2: d radial / d nx = slope nx, d radial / d ny = slope ny
        slope = (
            2.0
            * ((k1 + 2.0 * k2 * r2 + 3.0 * k3 * r4) - radial * (k4 + 2.0 * k5 * r2 + 3.0 * k6 * r4))
            * inv_den
        )
        xy2 = 2.0 * nx * ny
        xd = nx * radial + p1 * xy2 + p2 * (r2 + 2.0 * nx * nx)
        yd = ny * radial + p1 * (r2 + 2.0 * ny * ny) + p2 * xy2
        dxd_dx = radial + slope * nx * nx + 2.0 * p1 * ny + 6.0 * p2 * nx
        dxd_dy = slope * nx * ny + 2.0 * p1 * nx + 2.0 * p2 * ny
        dyd_dx = slope * nx * ny + 2.0 * p1 * nx + 2.0 * p2 * ny
        dyd_dy = radial + slope * ny * ny + 6.0 * p1 * ny + 2.0 * p2 * nx
        # d(u, v)/d p_cam: d n/d p_cam = [1/z, 0, -nx/z; 0, 1/z, -ny/z]
        a0, a1 = fx * dxd_dx * inv_z, fx * dxd_dy * inv_z
        a2 = -(a0 * nx + a1 * ny)
        b0, b1 = fy * dyd_dx * inv_z, fy * dyd_dy * inv_z
        b2 = -(b0 * nx + b1 * ny)
        return (
            fx * xd + cx,
            fy * yd + cy,
            (
                a0 * r00 + a1 * r10 + a2 * r20,
                a0 * r01 + a1 * r11 + a2 * r21,
                a0 * r02 + a1 * r12 + a2 * r22,
                b0 * r00 + b1 * r10 + b2 * r20,
                b0 * r01 + b1 * r11 + b2 * r21,
                b0 * r02 + b1 * r12 + b2 * r22,
            ),
        )

    def undistort(self, pixels: np.ndarray) -> np.ndarray:
        """Normalized image coordinates (N, 2) (x/z, y/z in the camera) of distorted pixels (N, 2)."""
        points = np.asarray(pixels, dtype=np.float64).reshape(-1, 1, 2)
        normalized = cv2.undistortPoints(points, self.K, self.D, criteria=_UNDISTORT_CRITERIA)
        return normalized.reshape(-1, 2)

    def depth(self, point_world: np.ndarray) -> float:
        """Depth z of a world point (3,) in this camera's frame [m]; > 0 in front."""
        return self.camera_point(*np.asarray(point_world, dtype=np.float64).tolist())[2]

    def camera_point(self, x: float, y: float, z: float) -> tuple[float, float, float]:
        """The world point (x, y, z) [m] in this camera's frame, R_cw p + t_cw, on floats."""
        (r00, r01, r02, r10, r11, r12, r20, r21, r22), (t0, t1, t2) = self._pose
        return (
            r00 * x + r01 * y + r02 * z + t0,
            r10 * x + r11 * y + r12 * z + t1,
            r20 * x + r21 * y + r22 * z + t2,
        )


def _readonly(value: np.ndarray, shape: tuple[int, ...], name: str) -> np.ndarray:
    array = np.array(value, dtype=np.float64)
    if array.shape != shape:
        raise CalibrationError(f"{name} must have shape {shape}, got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise CalibrationError(f"{name} contains non-finite values")
    array.setflags(write=False)
    return array
