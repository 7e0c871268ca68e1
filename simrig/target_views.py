"""Calibration-target images rendered with the rig's cameras, as a lab would take them.

Two targets, both chessboards whose square between the first four inner corners is black
(so a detector can tell the board's origin from its 180° turn):

- a hand-held board shown to each camera at random poses (``views`` per camera), for the
  intrinsics and distortion;
- a floor mat laid at surveyed poses on the floor, seen by every camera at once, for the
  registration into the world frame (and so the extrinsics between the cameras).

Each image is drawn through the camera's own model — the pixel's ray from
``cv2.undistortPoints`` with the rig's K and D, intersected with the board — averaged
over 4×4 samples per pixel, with the rig camera's Gaussian pixel noise. ``write_views``
writes ``DIR/target.json`` (the boards and the surveyed floor poses: what a lab knows),
``DIR/truth.json`` (the rig's cameras: what it does not), and
``DIR/camera_{id}/{intrinsics_NNN,floor_N}.png``.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from birdie.simrig.camera_config import CameraSetConfig, RigCameraError
from birdie.simrig.cameras import Camera

_SUPERSAMPLE = 4
_UNDISTORT = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 50, 1e-12)
_WHITE, _BLACK, _BACKGROUND = 210.0, 35.0, 110.0


@dataclass(frozen=True, kw_only=True)
class Chessboard:
    """A chessboard: ``cols`` × ``rows`` inner corners, squares of ``square_m`` [m], one
    white square of margin; board frame: x along the columns, y along the rows, z = 0 on
    the board, the first inner corner at the origin."""

    cols: int
    rows: int
    square_m: float

    def corners(self) -> np.ndarray:
        """Inner corners in the board frame (cols·rows, 3) [m], OpenCV's row-major order."""
        grid = np.mgrid[0 : self.cols, 0 : self.rows].T.reshape(-1, 2) * self.square_m
        return np.column_stack([grid, np.zeros(len(grid))])

    def shade(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Grey level at board coordinates x, y [m]: (cols+1) × (rows+1) squares, square
        (ix, iy) spanning [ix, ix+1)·square_m, black when ix + iy is even, in a white
        margin one square wide; NaN beyond it."""
        ix, iy = np.floor(x / self.square_m), np.floor(y / self.square_m)
        squares = (ix >= -1) & (ix <= self.cols - 1) & (iy >= -1) & (iy <= self.rows - 1)
        margin = (ix >= -2) & (ix <= self.cols) & (iy >= -2) & (iy <= self.rows)
        shade = np.where(squares & ((ix + iy) % 2 == 0), _BLACK, _WHITE)
        shade[~margin] = np.nan
        return shade


#: The hand-held board (1.2 m × 0.84 m of squares) and the floor mat (2.7 m × 1.8 m).
HANDHELD = Chessboard(cols=9, rows=6, square_m=0.12)
FLOOR = Chessboard(cols=8, rows=5, square_m=0.3)
#: Surveyed floor poses of the mat: centre (x, y) [m] on the floor and yaw [deg].
FLOOR_POSES = ((2.6, 0.0, 0.0), (4.6, 1.1, 90.0), (4.6, -1.1, 90.0))


def floor_pose(
    board: Chessboard, x: float, y: float, yaw_deg: float
) -> tuple[np.ndarray, np.ndarray]:
    """Board → world (R_wb (3, 3), t_wb (3,)) of ``board`` lying face up on the floor,
    centred at (x, y) and turned ``yaw_deg`` about z."""
    yaw = Rotation.from_euler("z", yaw_deg, degrees=True).as_matrix()
    # Face up: board z along world +z, board x along world x before the yaw.
    R = yaw @ np.diag([1.0, -1.0, -1.0])
    centre = np.array(
        [(board.cols - 1) * board.square_m / 2, (board.rows - 1) * board.square_m / 2, 0]
    )
    return R, np.array([x, y, 0.0]) - R @ centre


class TargetRenderer:
    """Renders a board at a pose through one rig camera (rays cached per camera)."""

    def __init__(self, camera: Camera, rng: np.random.Generator) -> None:
        self.camera = camera
        self.rng = rng
        s = _SUPERSAMPLE
        offsets = (np.arange(s) + 0.5) / s - 0.5
        u = (np.arange(camera.width)[:, None] + offsets[None, :]).ravel()
        v = (np.arange(camera.height)[:, None] + offsets[None, :]).ravel()
        uu, vv = np.meshgrid(u, v)
        pixels = np.column_stack([uu.ravel(), vv.ravel()]).reshape(-1, 1, 2)
        # Undistortion iterated to convergence (OpenCV's default stops after 5 steps, which
        # leaves tenths of a pixel at the image corners under this distortion).
        xy = cv2.undistortPoints(pixels, camera.K, camera.D, criteria=_UNDISTORT).reshape(-1, 2)
        self.rays = np.column_stack([xy, np.ones(len(xy))])

    def render(self, board: Chessboard, R_cb: np.ndarray, t_cb: np.ndarray) -> np.ndarray:
        """mono8 image (height, width) of ``board`` at board → camera pose (R_cb, t_cb)."""
        normal = R_cb[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            depth = (normal @ t_cb) / (self.rays @ normal)
        points = self.rays * depth[:, None] - t_cb
        board_xy = points @ R_cb  # (R_cb^T (p - t)) row-wise
        shade = board.shade(board_xy[:, 0], board_xy[:, 1])
        shade[~(depth > 0)] = np.nan
        shade = np.where(np.isnan(shade), _BACKGROUND, shade)
        s, cam = _SUPERSAMPLE, self.camera
        image = shade.reshape(cam.height, s, cam.width, s).mean(axis=(1, 3))
        image += self.rng.normal(0.0, cam.config.noise_sigma, image.shape)
        return np.clip(np.rint(image), 0, 255).astype(np.uint8)


def random_handheld_pose(
    camera: Camera, board: Chessboard, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """A board → camera pose that keeps the whole board in the image: 1.8–4 m away, its
    centre anywhere in the middle 60 % of the image, tilted up to 45° about each axis."""
    size = np.array([(board.cols - 1) * board.square_m, (board.rows - 1) * board.square_m, 0])
    for _ in range(1000):
        distance = rng.uniform(1.8, 4.0)
        pixel = np.array([camera.width, camera.height]) * rng.uniform(0.2, 0.8, 2)
        ray = camera.normalized_rays(pixel[None, :])[0]
        centre = ray / np.linalg.norm(ray) * distance
        tilt = Rotation.from_euler("xyz", rng.uniform(-45, 45, 3) * [1, 1, 0.5], degrees=True)
        R_cb = tilt.as_matrix()
        t_cb = centre - R_cb @ (size / 2)
        points = board.corners() @ R_cb.T + t_cb
        pixels = cv2.projectPoints(points, np.zeros(3), np.zeros(3), camera.K, camera.D)[0]
        pixels = pixels.reshape(-1, 2)
        margin = 2 * board.square_m * camera.config.fx / distance
        if (
            np.all(points[:, 2] > 0.5)
            and np.all(pixels > margin)
            and np.all(pixels < np.array([camera.width, camera.height]) - margin)
        ):
            return R_cb, t_cb
    raise RigCameraError(f"camera {camera.camera_id!r}: no pose keeps the hand-held board in view")


def write_views(cameras: CameraSetConfig, views: int, out: Path, seed: int = 0) -> Path:
    """Render ``views`` hand-held views per camera and one view per floor pose; write them
    and the target and truth files under ``out`` (see the module docstring)."""
    if views < 1:
        raise RigCameraError(f"`views` must be >= 1, got {views}")
    rng = np.random.default_rng(seed)
    out.mkdir(parents=True, exist_ok=True)
    floor_poses = [floor_pose(FLOOR, *pose) for pose in FLOOR_POSES]
    truth = {}
    for config in cameras.cameras:
        camera = Camera(config)
        renderer = TargetRenderer(camera, rng)
        folder = out / f"camera_{camera.camera_id}"
        folder.mkdir(exist_ok=True)
        for index in range(views):
            R_cb, t_cb = random_handheld_pose(camera, HANDHELD, rng)
            cv2.imwrite(
                str(folder / f"intrinsics_{index:03d}.png"), renderer.render(HANDHELD, R_cb, t_cb)
            )
        for index, (R_wb, t_wb) in enumerate(floor_poses):
            R_cb, t_cb = camera.R_cw @ R_wb, camera.R_cw @ t_wb + camera.tvec
            cv2.imwrite(str(folder / f"floor_{index}.png"), renderer.render(FLOOR, R_cb, t_cb))
        truth[camera.camera_id] = {
            "width": camera.width,
            "height": camera.height,
            "K": camera.K.tolist(),
            "D": camera.D.tolist(),
            "R_wc": camera.rotation_world_camera.tolist(),
            "t_wc": camera.position_world.tolist(),
        }
    target = {
        "target": "chessboard",
        "cameras": [c.camera_id for c in cameras.cameras],
        "handheld": asdict(HANDHELD),
        "floor": {
            **asdict(FLOOR),
            "poses": [{"R_wb": R.tolist(), "t_wb": t.tolist()} for R, t in floor_poses],
        },
    }
    (out / "target.json").write_text(json.dumps(target, indent=1) + "\n")
    (out / "truth.json").write_text(json.dumps({"cameras": truth}, indent=1) + "\n")
    return out
