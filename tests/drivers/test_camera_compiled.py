"""The detector's compiled blob statistics against OpenCV's moments, dilation and means."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from birdie.drivers.camera.compiled import blob_moments


def _reference(pixels, level, support, threshold):
    """The same statistics with cv2 (the detector's former numpy/OpenCV code)."""
    shape = cv2.moments(support, binaryImage=True)
    halo = cv2.dilate(support, np.ones((3, 3), np.uint8))
    peak = np.float32(cv2.minMaxLoc(pixels, support)[1])
    span = np.maximum(peak - level, np.float32(threshold))
    coverage = np.minimum(np.maximum((pixels.astype(np.float32) - level) / span, 0), 1)
    coverage[halo == 0] = 0
    weights = cv2.moments(coverage)
    halo_moments = cv2.moments(halo, binaryImage=True)
    n = halo_moments["m00"]
    hu, hv = halo_moments["m10"] / n, halo_moments["m01"] / n
    return (
        shape["m00"],
        shape["mu20"],
        shape["mu02"],
        shape["mu11"],
        float(peak),
        weights["m00"],
        weights["m10"],
        weights["m01"],
        n,
        halo_moments["m10"],
        halo_moments["m01"],
        halo_moments["mu20"] + n * hu * hu,
        halo_moments["mu02"] + n * hv * hv,
        cv2.mean(span, support)[0],
        cv2.mean(level, support)[0],
    )


@pytest.mark.parametrize("seed", range(20))
def test_blob_moments_match_opencv(seed: int) -> None:
    """Random bright blobs on a noisy background, touching the patch edge or not: every
    statistic agrees with OpenCV's to rounding, and the support is cut to the mask."""
    rng = np.random.default_rng(seed)
    h, w = rng.integers(5, 20, 2)
    background = rng.integers(0, 80, (h, w)).astype(np.uint8)
    pixels = background.copy()
    cy, cx, r = rng.uniform(0, h), rng.uniform(0, w), rng.uniform(1.0, 5.0)
    yy, xx = np.mgrid[0:h, 0:w]
    disc = (yy - cy) ** 2 + (xx - cx) ** 2 <= r * r
    pixels[disc] = rng.integers(120, 256, int(disc.sum()))
    mask = np.where(cv2.subtract(pixels, background) > 30, 255, 0).astype(np.uint8)
    support = np.where(disc | (rng.random((h, w)) < 0.1), 255, 0).astype(np.uint8)
    level = background.astype(np.float32)
    expected_support = cv2.bitwise_and(support, mask)
    # The disc (radius >= 1) always holds the pixel nearest its centre, 40+ grey levels up.
    assert expected_support.any()
    expected = _reference(pixels, level, expected_support, 30)
    got = blob_moments(pixels, level, support, mask, 30)
    np.testing.assert_array_equal(support, expected_support)
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-9)
