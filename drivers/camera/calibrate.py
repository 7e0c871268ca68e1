"""Camera calibration from chessboard images: intrinsics, then the registration into the world.

Per camera, as a lab does it:

1. **Intrinsics and distortion** (plumb_bob k1, k2, p1, p2, k3) from views of a hand-held
   chessboard: corners found by ``cv2.findChessboardCornersSB`` and refined by
   ``cv2.cornerSubPix`` (see :func:`find_corners`). Images without the whole board are
   listed and skipped; fewer than :data:`MIN_VIEWS` good views is an error naming the count.
2. **Registration** into the world frame from views of a floor mat at surveyed poses on
   the floor, seen by every camera at once: the corners' world coordinates are known and
   lie on z = 0, so all of them together are one more planar view for
   ``cv2.calibrateCamera``, whose pose is the camera's world pose. Estimating it with the
   intrinsics, not after them, matters: the floor is 7–9 m away, where a focal length off
   by 0.1 % moves the camera by about a centimetre. Each camera is registered to the same
   world, so the extrinsics between cameras follow.

A chessboard looks the same turned by 180° about its normal; both targets have a black
square between their first four inner corners, and a detection whose first square is
white is reversed, so corner k is always the same physical corner.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from birdie.drivers.camera.calibration import CameraModel
from birdie.drivers.camera.errors import CalibrationError

#: The fewest good hand-held views per camera that calibrateCamera is given.
MIN_VIEWS = 6

_SB_FLAGS = cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY
_SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-4)


@dataclass(frozen=True)
class Board:
    """A chessboard target: ``cols`` × ``rows`` inner corners, squares of ``square_m`` [m]."""

    cols: int
    rows: int
    square_m: float

    def __post_init__(self) -> None:
        if (self.cols + self.rows) % 2 == 0 or min(self.cols, self.rows) < 3:
            raise CalibrationError(
                f"a {self.cols}x{self.rows} board: one inner-corner count must be even and the "
                "other odd (both >= 3), or the board looks the same turned by 180°"
            )
        if not self.square_m > 0:
            raise CalibrationError(f"`square_m` must be > 0 [m], got {self.square_m}")

    def corners(self) -> np.ndarray:
        """Inner corners in the board frame (cols·rows, 3) [m], OpenCV's row-major order."""
        grid = np.mgrid[0 : self.cols, 0 : self.rows].T.reshape(-1, 2) * self.square_m
        return np.column_stack([grid, np.zeros(len(grid))]).astype(np.float64)


def find_corners(image: np.ndarray, board: Board) -> np.ndarray | None:
    """The board's inner corners in ``image`` (mono8) as (cols·rows, 2) [px], ordered so the
    square between corners 0, 1, cols and cols+1 is the black one; None if not found.

    ``findChessboardCornersSB`` finds the board; its corners are then refined by
    ``cornerSubPix`` in a window a quarter of the shortest corner spacing wide on each
    side (so it stays inside the corner's four squares on a foreshortened board). On
    rendered views with the rig's truth, SB's own positions place the outer corners up to
    0.2 px outwards and make every focal length 0.25-0.5 % long; the refined ones do not
    (``docs/decisions/calibration-corner-refinement.md``).
    """
    found, corners = cv2.findChessboardCornersSB(image, (board.cols, board.rows), flags=_SB_FLAGS)
    if not found:
        return None
    grid = corners.reshape(board.rows, board.cols, 2)
    spacing = min(
        float(np.linalg.norm(np.diff(grid, axis=0), axis=2).min()),
        float(np.linalg.norm(np.diff(grid, axis=1), axis=2).min()),
    )
    half = max(2, int(spacing / 4))
    corners = cv2.cornerSubPix(
        image,
        corners.reshape(-1, 1, 2).astype(np.float32),
        (half, half),
        (-1, -1),
        _SUBPIX_CRITERIA,
    )
    corners = corners.reshape(-1, 2).astype(np.float64)
    if _square_shade(image, corners, board, 0) > _square_shade(image, corners, board, 1):
        corners = corners[::-1].copy()
    return corners


def _square_shade(image: np.ndarray, corners: np.ndarray, board: Board, column: int) -> float:
    """Mean grey level around the centre of the square right of corner ``column`` of row 0."""
    quad = corners[[column, column + 1, board.cols + column, board.cols + column + 1]]
    u, v = np.rint(quad.mean(axis=0)).astype(int)
    return float(image[max(v - 1, 0) : v + 2, max(u - 1, 0) : u + 2].mean())


@dataclass(frozen=True)
class FloorView:
    """Every floor image's corners as one view of the floor plane: world (n, 3) [m] with
    z = 0, pixels (n, 2) [px]; views used and skipped."""

    world: np.ndarray
    pixels: np.ndarray
    views: list[str]
    skipped: list[str]


def floor_view(
    images: dict[str, np.ndarray], board: Board, poses: dict[str, tuple[np.ndarray, np.ndarray]]
) -> FloorView:
    """The floor mat's corners in named images, each at its surveyed pose ``poses[name]`` =
    board → world (R_wb (3, 3), t_wb (3,) [m]) on the floor (z = 0). Raises CalibrationError
    when no image shows the mat or a pose is not on the floor."""
    world, pixels, names, skipped = [], [], [], []
    for name, image in images.items():
        corners = find_corners(image, board)
        if corners is None:
            skipped.append(name)
            continue
        R_wb, t_wb = poses[name]
        points = board.corners() @ np.asarray(R_wb, float).T + np.asarray(t_wb, float)
        if not np.all(np.abs(points[:, 2]) < 1e-9):
            raise CalibrationError(
                f"{name}: the surveyed pose does not put the mat on the floor (z = 0)"
            )
        world.append(points)
        pixels.append(corners)
        names.append(name)
    if not world:
        raise CalibrationError(
            f"no floor image shows the whole floor target (skipped: {skipped}); at least 1 "
            "is needed to register the camera in the world"
        )
    return FloorView(np.vstack(world), np.vstack(pixels), names, skipped)


@dataclass(frozen=True)
class Calibration:
    """One camera's calibration.

    K: (3, 3) [px]. D: (5,) plumb_bob. R_cw (3, 3), t_cw (3,) [m]: world → camera.
    rms_px: overall reprojection RMS [px]; views: the hand-held images used and
    per_view_rms_px their RMS [px]; skipped: images without the whole board.
    floor: the floor view; floor_rms_px its RMS [px]. residuals_px: (n, 2) detected −
    reprojected corners of every view, at corners_px (n, 2).
    """

    K: np.ndarray
    D: np.ndarray
    R_cw: np.ndarray
    t_cw: np.ndarray
    rms_px: float
    views: list[str]
    per_view_rms_px: list[float]
    skipped: list[str]
    floor: FloorView = field(repr=False)
    floor_rms_px: float
    residuals_px: np.ndarray = field(repr=False)
    corners_px: np.ndarray = field(repr=False)


def calibrate_camera(
    images: dict[str, np.ndarray], board: Board, floor: FloorView, image_size: tuple[int, int]
) -> Calibration:
    """Intrinsics, distortion and world pose from named mono8 hand-held images of ``board``
    and the floor view, in one ``cv2.calibrateCamera``: the floor view's object points are
    world points on z = 0, so its pose is the camera's pose in the world, estimated with the
    intrinsics rather than after them. image_size (width, height) [px]. Raises
    CalibrationError when fewer than MIN_VIEWS images show the whole board."""
    names, detections, skipped = [], [], []
    for name, image in images.items():
        if (image.shape[1], image.shape[0]) != tuple(image_size):
            raise CalibrationError(
                f"{name}: image is {image.shape[1]}x{image.shape[0]} px, the camera's other "
                f"images are {image_size[0]}x{image_size[1]}"
            )
        corners = find_corners(image, board)
        if corners is None:
            skipped.append(name)
        else:
            names.append(name)
            detections.append(corners)
    if len(detections) < MIN_VIEWS:
        raise CalibrationError(
            f"{len(detections)} of {len(images)} images show the whole board; at least "
            f"{MIN_VIEWS} are needed (skipped: {skipped})"
        )
    objects = [board.corners()] * len(detections) + [floor.world]
    pixels = [*detections, floor.pixels]
    criteria = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-12)
    rms, K, D, rvecs, tvecs = cv2.calibrateCamera(
        [o.astype(np.float32) for o in objects],
        [p.astype(np.float32).reshape(-1, 1, 2) for p in pixels],
        tuple(image_size),
        None,
        None,
        criteria=criteria,
    )
    view_rms, residuals = [], []
    for obj, detected, rvec, tvec in zip(objects, pixels, rvecs, tvecs, strict=True):
        projected = cv2.projectPoints(obj, rvec, tvec, K, D)[0].reshape(-1, 2)
        residual = detected - projected
        residuals.append(residual)
        view_rms.append(float(np.sqrt(np.mean(np.sum(residual**2, axis=1)))))
    return Calibration(
        K=K,
        D=D.ravel()[:5],
        R_cw=cv2.Rodrigues(rvecs[-1])[0],
        t_cw=np.asarray(tvecs[-1]).ravel(),
        rms_px=float(rms),
        views=names,
        per_view_rms_px=view_rms[:-1],
        skipped=skipped,
        floor=floor,
        floor_rms_px=view_rms[-1],
        residuals_px=np.vstack(residuals),
        corners_px=np.vstack(pixels),
    )


def camera_model(
    camera_id: str, image_size: tuple[int, int], calibration: Calibration
) -> CameraModel:
    """The calibrated camera, as the tracker uses it."""
    K = calibration.K.copy()
    K[1, 0] = K[2, 0] = K[2, 1] = 0.0
    K[2, 2] = 1.0
    return CameraModel(
        camera_id=camera_id,
        width=int(image_size[0]),
        height=int(image_size[1]),
        K=K,
        D=calibration.D,
        R_cw=calibration.R_cw,
        t_cw=calibration.t_cw,
    )


def pose_errors(estimate: CameraModel, truth: CameraModel) -> dict[str, float]:
    """How far ``estimate`` is from ``truth``: optical centre [mm], rotation [deg], focal
    lengths and principal point [px]."""
    rotation = estimate.R_cw @ truth.R_cw.T
    angle = float(np.degrees(np.arccos(np.clip((np.trace(rotation) - 1) / 2, -1.0, 1.0))))
    return {
        "centre_mm": float(np.linalg.norm(estimate.center_world - truth.center_world) * 1e3),
        "rotation_deg": angle,
        "fx_px": float(estimate.K[0, 0] - truth.K[0, 0]),
        "fy_px": float(estimate.K[1, 1] - truth.K[1, 1]),
        "cx_px": float(estimate.K[0, 2] - truth.K[0, 2]),
        "cy_px": float(estimate.K[1, 2] - truth.K[1, 2]),
    }


def relative_pose(a: CameraModel, b: CameraModel) -> tuple[np.ndarray, np.ndarray]:
    """Camera a → camera b: (R_ba (3, 3), t_ba (3,) [m]) with p_b = R_ba p_a + t_ba."""
    R_ba = b.R_cw @ a.R_cw.T
    return R_ba, b.t_cw - R_ba @ a.t_cw
