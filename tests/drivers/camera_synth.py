"""Tiny synthetic cameras and frames for the tracker tests: textured background, exact discs.

Independent of the rig's renderer: coverage of a disc is integrated by 16×16
super-sampling per pixel, so the true centroid of what is drawn is the disc centre to
well below 0.01 px.
"""

from __future__ import annotations

import cv2
import numpy as np

from birdie.drivers.camera.calibration import CameraModel

SUPERSAMPLE = 16
DISTORTION = np.array([-0.12, 0.05, 0.001, -0.0007, -0.01])


def look_at_camera(
    camera_id: str,
    position: tuple[float, float, float],
    target: tuple[float, float, float] = (3.0, 0.0, 1.5),
) -> CameraModel:
    """A 640x480 camera with strong-ish distortion at ``position`` aimed at ``target`` [m]."""
    position = np.asarray(position, float)
    forward = np.asarray(target, float) - position
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    K = np.array([[600.0, 0.0, 321.5], [0.0, 600.0, 238.2], [0.0, 0.0, 1.0]])
    return CameraModel.from_pose(
        camera_id=camera_id,
        width=640,
        height=480,
        K=K,
        D=DISTORTION,
        R_wc=np.column_stack([right, down, forward]),
        t_wc=position,
    )


#: Three cameras around the hitting volume (left, right, behind).
CAMERAS = (
    look_at_camera("a", (-3.0, 4.0, 3.8)),
    look_at_camera("b", (-3.0, -4.0, 3.8)),
    look_at_camera("c", (-4.5, 0.0, 3.0)),
)


def opencv_pixels(camera: CameraModel, point: np.ndarray) -> np.ndarray:
    """Distorted pixel of a world point straight from cv2.projectPoints (2,)."""
    rvec, _ = cv2.Rodrigues(camera.R_cw)
    pixels, _ = cv2.projectPoints(point.reshape(1, 1, 3), rvec, camera.t_cw, camera.K, camera.D)
    return pixels.reshape(2)


def textured_background(width: int, height: int, rng: np.random.Generator) -> np.ndarray:
    """A smooth random texture (height, width) uint8 in about [30, 170]."""
    coarse = rng.uniform(0.0, 1.0, (height // 16 + 2, width // 16 + 2)).astype(np.float32)
    smooth = cv2.resize(coarse, (width, height), interpolation=cv2.INTER_CUBIC)
    fine = cv2.GaussianBlur(rng.uniform(0.0, 1.0, (height, width)).astype(np.float32), (0, 0), 2.0)
    texture = 40.0 + 100.0 * smooth + 60.0 * (fine - 0.5)
    return np.clip(texture, 30, 170).astype(np.uint8)


def disc_coverage(shape: tuple[int, int], centre: tuple[float, float], radius: float) -> np.ndarray:
    """Fraction (H, W) of each pixel covered by a disc; pixel (row i, col j) is centred at (u, v) = (j, i)."""
    height, width = shape
    coverage = np.zeros(shape, dtype=np.float64)
    u, v = centre
    u0, u1 = max(0, int(np.floor(u - radius - 1))), min(width, int(np.ceil(u + radius + 2)))
    v0, v1 = max(0, int(np.floor(v - radius - 1))), min(height, int(np.ceil(v + radius + 2)))
    offsets = (np.arange(SUPERSAMPLE) + 0.5) / SUPERSAMPLE - 0.5
    us = (np.arange(u0, u1)[:, None] + offsets[None, :]).ravel()
    vs = (np.arange(v0, v1)[:, None] + offsets[None, :]).ravel()
    inside = (us[None, :] - u) ** 2 + (vs[:, None] - v) ** 2 <= radius**2
    blocks = inside.reshape(v1 - v0, SUPERSAMPLE, u1 - u0, SUPERSAMPLE).mean(axis=(1, 3))
    coverage[v0:v1, u0:u1] = blocks
    return coverage


def compose(
    background: np.ndarray,
    discs: list[tuple[tuple[float, float], float, float]],
    *,
    noise_sigma: float,
    rng: np.random.Generator,
) -> np.ndarray:
    """Background with discs ((u, v), radius, grey level) blended by coverage, plus Gaussian noise."""
    image = background.astype(np.float64)
    for centre, radius, level in discs:
        alpha = disc_coverage(background.shape, centre, radius)
        image += alpha * (level - image)
    if noise_sigma > 0:
        image += rng.normal(0.0, noise_sigma, image.shape)
    return np.clip(np.rint(image), 0, 255).astype(np.uint8)
