"""Triangulation: exact recovery, covariance vs Monte-Carlo, gating, candidate choice, sync."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from camera_synth import CAMERAS, opencv_pixels

from birdie.drivers.camera.errors import CameraConfigError
from birdie.drivers.camera.triangulate import (
    PixelObservation,
    TriangulationConfig,
    dlt,
    triangulate,
    triangulate_best,
    visible_fraction,
)


def random_points(rng: np.random.Generator, count: int) -> np.ndarray:
    return rng.uniform([0.7, -1.5, 0.5], [6.0, 1.5, 3.0], (count, 3))


@pytest.mark.parametrize("views", [2, 3])
def test_recovers_projected_points_exactly(views: int) -> None:
    """Points projected with distortion by cv2.projectPoints are recovered within 1e-6 m."""
    rng = np.random.default_rng(1)
    cameras = CAMERAS[:views]
    for point in random_points(rng, 50):
        pixels = [PixelObservation(*opencv_pixels(c, point), 0.5) for c in cameras]
        solution = triangulate(cameras, pixels)
        assert solution is not None
        assert np.linalg.norm(solution.position - point) < 1e-6
        assert solution.rms_px < 1e-6


def test_dlt_agrees_with_cv2_triangulate_points() -> None:
    """For two views the linear DLT equals cv2.triangulatePoints on the same normalized points."""
    rng = np.random.default_rng(2)
    a, b = CAMERAS[:2]
    for point in random_points(rng, 20):
        noisy = [
            c.undistort(opencv_pixels(c, point)[None] + rng.normal(0, 1.0, (1, 2)))[0]
            for c in (a, b)
        ]
        ours = dlt([a, b], np.array(noisy))
        homogeneous = cv2.triangulatePoints(
            a.extrinsic, b.extrinsic, noisy[0].reshape(2, 1), noisy[1].reshape(2, 1)
        )
        theirs = homogeneous[:3, 0] / homogeneous[3, 0]
        assert np.allclose(ours, theirs, atol=1e-9)


def test_covariance_matches_monte_carlo() -> None:
    """The propagated covariance matches the scatter of triangulations of noisy pixels."""
    rng = np.random.default_rng(3)
    cameras = CAMERAS[:2]
    point = np.array([2.5, 0.4, 1.8])
    sigmas = (0.5, 0.8)
    clean = [opencv_pixels(c, point) for c in cameras]
    predicted = triangulate(
        cameras, [PixelObservation(*p, s) for p, s in zip(clean, sigmas, strict=True)]
    ).covariance
    samples = []
    for _ in range(2000):
        noisy = [
            PixelObservation(*(p + rng.normal(0, s, 2)), s)
            for p, s in zip(clean, sigmas, strict=True)
        ]
        samples.append(triangulate(cameras, noisy).position)
    empirical = np.cov(np.array(samples).T)
    whitening = np.linalg.inv(np.linalg.cholesky(predicted))
    assert np.allclose(whitening @ empirical @ whitening.T, np.eye(3), atol=0.1)


def test_reprojection_gate_rejects_inconsistent_pair() -> None:
    """A pair whose rays miss each other by 10 px gives no observation ("gated")."""
    a, b = CAMERAS[:2]
    point = np.array([3.0, 0.2, 1.5])
    inconsistent = opencv_pixels(b, point) + np.array([0.0, 10.0])
    views = {
        "a": (a, [PixelObservation(*opencv_pixels(a, point), 0.2)]),
        "b": (b, [PixelObservation(*inconsistent, 0.2)]),
    }
    assert triangulate_best(views, stamp_ns=0).reason == "gated"
    consistent = {**views, "b": (b, [PixelObservation(*opencv_pixels(b, point), 0.2)])}
    assert triangulate_best(consistent, stamp_ns=0).reason == "ok"


def test_best_combination_ignores_distractors() -> None:
    """With a distractor listed first in each camera, the consistent pair is chosen."""
    a, b = CAMERAS[:2]
    point = np.array([2.0, -0.7, 2.2])
    views = {
        "a": (
            a,
            [PixelObservation(100.0, 90.0, 0.2), PixelObservation(*opencv_pixels(a, point), 0.2)],
        ),
        "b": (
            b,
            [PixelObservation(500.0, 400.0, 0.2), PixelObservation(*opencv_pixels(b, point), 0.2)],
        ),
    }
    best = triangulate_best(views, stamp_ns=7)
    assert best.reason == "ok"
    assert best.observation.candidate_indices == (1, 1)
    assert best.observation.stamp_ns == 7
    assert np.linalg.norm(best.observation.position - point) < 1e-6


def test_camera_with_only_a_distractor_is_left_out() -> None:
    """Of three cameras, one seeing only a distractor is dropped and the other two are used."""
    point = np.array([4.0, 0.5, 2.0])
    views = {c.camera_id: (c, [PixelObservation(*opencv_pixels(c, point), 0.2)]) for c in CAMERAS}
    views["c"] = (CAMERAS[2], [PixelObservation(50.0, 60.0, 0.2)])
    best = triangulate_best(views, stamp_ns=0)
    assert best.observation.camera_ids == ("a", "b")
    assert np.linalg.norm(best.observation.position - point) < 1e-6


def test_too_few_views() -> None:
    """One camera with candidates and one without give "too_few_views"."""
    a, b = CAMERAS[:2]
    views = {"a": (a, [PixelObservation(320.0, 240.0, 0.2)]), "b": (b, [])}
    assert triangulate_best(views, stamp_ns=0) == (None, "too_few_views")


def test_config_out_of_range_is_rejected() -> None:
    """Bad triangulation settings raise CameraConfigError naming the field."""
    with pytest.raises(CameraConfigError, match="gate_px"):
        TriangulationConfig(gate_px=0)
    with pytest.raises(CameraConfigError, match="min_views"):
        TriangulationConfig(min_views=1)


def test_chi2_gate_rejects_what_the_pixel_sigma_cannot_explain() -> None:
    """A 1 px inconsistency passes the 2 px gate but fails the χ² gate when pixels claim
    σ = 0.1 px, and passes both when they claim σ = 0.5 px."""
    a, b = CAMERAS[:2]
    point = np.array([2.2, -0.4, 1.9])
    shifted = opencv_pixels(b, point) + np.array([0.0, 1.0])  # across the epipolar line

    def views(sigma: float) -> dict:
        return {
            "a": (a, [PixelObservation(*opencv_pixels(a, point), sigma)]),
            "b": (b, [PixelObservation(*shifted, sigma)]),
        }

    config = TriangulationConfig(min_sigma_px=0.01)
    assert triangulate_best(views(0.1), stamp_ns=0, config=config).reason == "gated"
    assert triangulate_best(views(0.5), stamp_ns=0, config=config).reason == "ok"


def test_visible_fraction_of_a_whole_marker_is_one() -> None:
    """The disc area of a 3 cm sphere at depth d is π (f R / √(d² − R²))², so a blob of that
    area is fully visible."""
    camera = CAMERAS[0]
    point = np.array([3.0, 0.2, 1.4])
    depth = camera.depth(point)
    radius_px = 600.0 * 0.03 / np.sqrt(depth**2 - 0.03**2)
    assert visible_fraction(camera, point, np.pi * radius_px**2, 0.03) == pytest.approx(1.0)


def test_partly_hidden_marker_gives_no_point() -> None:
    """A consistent pair is refused ("size") when one blob shows half the marker's area, and
    accepted when the size check is off."""
    a, b = CAMERAS[:2]
    point = np.array([2.4, 0.1, 1.7])
    full = [np.pi * (600.0 * 0.03 / c.depth(point)) ** 2 for c in (a, b)]
    views = {
        "a": (a, [PixelObservation(*opencv_pixels(a, point), 0.1, full[0])]),
        "b": (b, [PixelObservation(*opencv_pixels(b, point), 0.1, 0.5 * full[1])]),
    }
    assert triangulate_best(views, stamp_ns=0).reason == "size"
    unchecked = TriangulationConfig(marker_radius_m=0.0)
    assert triangulate_best(views, stamp_ns=0, config=unchecked).reason == "ok"
    views["b"] = (b, [PixelObservation(*opencv_pixels(b, point), 0.1, full[1])])
    assert triangulate_best(views, stamp_ns=0).reason == "ok"
