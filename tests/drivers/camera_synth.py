"""Tiny synthetic camera frames for the tracker tests: textured background, exact discs.

Independent of the rig's renderer: coverage of a disc is integrated by 16×16
super-sampling per pixel, so the true centroid of what is drawn is the disc centre to
well below 0.01 px.
"""

from __future__ import annotations

import cv2
import numpy as np

SUPERSAMPLE = 16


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
