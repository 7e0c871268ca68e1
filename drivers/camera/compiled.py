"""The marker detector's per-candidate arithmetic, compiled with numba.

A blob's shape gates need its support's second moments; its sub-pixel centroid and
uncertainty come from the pixels around it: the 3×3 dilation of its support (the halo),
each pixel's coverage (intensity − background) / (peak − background), clipped to [0, 1],
the coverage-weighted moments and the halo's moments. In numpy and OpenCV that is some
fifteen calls on a ≈ 12×12 patch, ≈ 35 µs warm per candidate and two to three times more
when the tracker wakes with cold caches for a camera frame; here it is one pass.

The kernel follows MarkerDetector._measure's definitions and float32 arithmetic (the
coverage, as OpenCV computes it on float32 images) with float64 sums, as cv2.moments
accumulates them.
"""

from __future__ import annotations

import numba
import numpy as np

_JIT = {"cache": True, "nogil": True, "error_model": "numpy"}


@numba.njit(**_JIT)
def blob_moments(pixels, level, support, mask, threshold):
    """Shape, coverage and halo statistics of one blob.

    pixels (h, w) uint8: the image around the blob; level (h, w) float32: the background
    there; support (h, w) uint8: the blob's filled contour, ANDed in place with mask (h, w)
    uint8 (the foreground); threshold: the detector's foreground threshold [grey levels].

    Returns (area, mu20, mu02, mu11, peak, total, m10, m01, n_halo, halo_sx, halo_sy,
    halo_sxx, halo_syy, mean_span, mean_level): the support's pixel count and central
    second moments (as cv2.moments(binaryImage=True)); its brightest pixel; Σ coverage
    and its first moments (x = column, y = row) over the halo (the support dilated by
    3×3); the halo's pixel count, Σx, Σy, Σx², Σy²; the means of max(peak − level,
    threshold) and of level over the support.
    """
    h, w = pixels.shape
    peak = 0
    area = sx = sy = sxx = syy = sxy = 0.0
    for i in range(h):
        for j in range(w):
            if support[i, j] != 0 and mask[i, j] == 0:
                support[i, j] = 0
            if support[i, j] != 0:
                area += 1.0
                sx += j
                sy += i
                sxx += j * j
                syy += i * i
                sxy += i * j
                if pixels[i, j] > peak:
                    peak = pixels[i, j]
    if area == 0.0:
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    mu20 = sxx - sx * sx / area
    mu02 = syy - sy * sy / area
    mu11 = sxy - sx * sy / area
    peak32 = np.float32(peak)
    floor = np.float32(threshold)
    zero, one = np.float32(0.0), np.float32(1.0)
    total = m10 = m01 = 0.0
    n_halo = halo_sx = halo_sy = halo_sxx = halo_syy = 0.0
    span_sum = level_sum = 0.0
    for i in range(h):
        for j in range(w):
            halo = False
            for di in range(max(0, i - 1), min(h, i + 2)):
                for dj in range(max(0, j - 1), min(w, j + 2)):
                    if support[di, dj] != 0:
                        halo = True
            lvl = level[i, j]
            span = max(peak32 - lvl, floor)
            if support[i, j] != 0:
                span_sum += span
                level_sum += lvl
            if not halo:
                continue
            n_halo += 1.0
            halo_sx += j
            halo_sy += i
            halo_sxx += j * j
            halo_syy += i * i
            coverage = min(max((np.float32(pixels[i, j]) - lvl) / span, zero), one)
            total += coverage
            m10 += coverage * j
            m01 += coverage * i
    return (
        area,
        mu20,
        mu02,
        mu11,
        float(peak),
        total,
        m10,
        m01,
        n_halo,
        halo_sx,
        halo_sy,
        halo_sxx,
        halo_syy,
        span_sum / area,
        level_sum / area,
    )


_warm = False


def warm_up() -> None:
    """Load (or, after an install, compile) the kernel with the detector's argument types,
    so that the first frame does not wait for it; later calls return at once."""
    global _warm
    if _warm:
        return
    _warm = True
    patch = np.zeros((5, 5), dtype=np.uint8)
    patch[2, 2] = 200
    blob_moments(patch, np.zeros((5, 5), dtype=np.float32), patch.copy(), patch, 10)
