"""Marker detector: sub-pixel accuracy, empty frames, gating, search windows, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from camera_synth import compose, textured_background

from birdie.drivers.camera.detect import (
    DetectorConfig,
    MarkerDetector,
    SearchWindow,
    per_pixel_median,
)
from birdie.drivers.camera.errors import CameraConfigError, FrameFormatError

WIDTH, HEIGHT = 640, 480
MARKER = 250.0


def learned_detector(
    background: np.ndarray, noise_sigma: float, rng: np.random.Generator, **overrides: object
) -> MarkerDetector:
    detector = MarkerDetector(width=WIDTH, height=HEIGHT, config=DetectorConfig(**overrides))
    while detector.learning:
        result = detector.detect(compose(background, [], noise_sigma=noise_sigma, rng=rng))
        assert result.mode == "learning" and not result.candidates
    return detector


def centroid_errors(noise_sigma: float, seed: int, count: int = 40) -> np.ndarray:
    rng = np.random.default_rng(seed)
    background = textured_background(WIDTH, HEIGHT, rng)
    detector = learned_detector(background, noise_sigma, rng)
    errors = []
    for _ in range(count):
        centre = (rng.uniform(20, WIDTH - 20), rng.uniform(20, HEIGHT - 20))
        radius = rng.uniform(1.5, 8.0)
        image = compose(background, [(centre, radius, MARKER)], noise_sigma=noise_sigma, rng=rng)
        result = detector.detect(image)
        assert len(result.candidates) == 1, result
        best = result.candidates[0]
        errors.append(np.hypot(best.u - centre[0], best.v - centre[1]))
    return np.array(errors)


def test_centroid_within_0p2_px_without_noise() -> None:
    """Without noise, every disc of radius 1.5-8 px at a random sub-pixel position is found
    within 0.2 px of its true centre on a textured background."""
    errors = centroid_errors(noise_sigma=0.0, seed=1)
    assert errors.max() <= 0.2, errors.max()


def test_centroid_within_0p5_px_with_noise() -> None:
    """With Gaussian pixel noise σ = 3 grey levels, every centroid is within 0.5 px."""
    errors = centroid_errors(noise_sigma=3.0, seed=2)
    assert errors.max() <= 0.5, errors.max()


def test_reported_sigma_matches_scatter() -> None:
    """The reported centroid σ matches the scatter of centroids of one disc under noise."""
    rng = np.random.default_rng(3)
    background = textured_background(WIDTH, HEIGHT, rng)
    detector = learned_detector(background, 6.0, rng, background_update_interval=0)
    centre, radius = (300.3, 200.7), 4.0
    us, sigmas = [], []
    for _ in range(120):
        image = compose(background, [(centre, radius, MARKER)], noise_sigma=6.0, rng=rng)
        best = detector.detect(image).candidates[0]
        us.append(best.u)
        sigmas.append(best.sigma_px)
    assert np.std(us) == pytest.approx(np.mean(sigmas), rel=0.3)


def test_no_detection_on_textured_background_with_noise() -> None:
    """Frames with texture, noise and a dark occluder but no marker give no candidate."""
    rng = np.random.default_rng(4)
    background = textured_background(WIDTH, HEIGHT, rng)
    detector = learned_detector(background, 3.0, rng)
    for index in range(100):
        image = compose(background, [], noise_sigma=3.0, rng=rng)
        image[200:260, 100 + index : 400 + index] = 15
        result = detector.detect(image)
        assert result.candidates == (), result


def test_learned_noise_sets_threshold() -> None:
    """The background learner estimates the pixel noise σ and raises the threshold to it."""
    rng = np.random.default_rng(5)
    background = textured_background(WIDTH, HEIGHT, rng)
    detector = learned_detector(background, 10.0, rng)
    assert detector.noise_sigma == pytest.approx(10.0, rel=0.15)
    assert detector.threshold == int(np.ceil(6.0 * detector.noise_sigma))


def test_shape_and_size_gates_reject_distractors() -> None:
    """A bar, a large blob and a single bright pixel are rejected; the disc next to them is kept."""
    rng = np.random.default_rng(6)
    background = textured_background(WIDTH, HEIGHT, rng)
    detector = learned_detector(background, 2.0, rng, max_area_px=400)
    image = compose(
        background,
        [((100.4, 100.6), 3.5, MARKER), ((500.0, 300.0), 20.0, MARKER)],
        noise_sigma=2.0,
        rng=rng,
    )
    image[400:403, 50:90] = 250
    image[50, 600] = 250
    result = detector.detect(image)
    assert [(round(c.u), round(c.v)) for c in result.candidates] == [(100, 101)]
    assert result.candidates[0].circularity == pytest.approx(1.0, abs=0.1)


def test_elongated_by_blur_is_kept_within_aspect_gate() -> None:
    """A marker smeared to 3:1 by motion blur passes; the same smear beyond max_aspect does not."""
    rng = np.random.default_rng(7)
    background = textured_background(WIDTH, HEIGHT, rng)
    path = [((200.0 + 0.5 * k, 150.0), 3.0, MARKER) for k in range(25)]
    image = background.astype(np.float64)
    blurred = np.mean([compose(background, [d], noise_sigma=0.0, rng=rng) for d in path], axis=0)
    image = np.rint(blurred).astype(np.uint8)
    assert learned_detector(background, 0.0, rng, max_aspect=4.0).detect(image).candidates
    assert not learned_detector(background, 0.0, rng, max_aspect=2.0).detect(image).candidates


def test_search_window_excludes_outside_blobs_and_falls_back() -> None:
    """A window returns only candidates inside it; an empty window falls back to the full frame."""
    rng = np.random.default_rng(8)
    background = textured_background(WIDTH, HEIGHT, rng)
    detector = learned_detector(background, 2.0, rng)
    image = compose(
        background,
        [((100.0, 100.0), 3.0, MARKER), ((400.0, 300.0), 3.0, MARKER)],
        noise_sigma=2.0,
        rng=rng,
    )
    inside = detector.detect(image, SearchWindow(395.0, 305.0, 30.0, 30.0))
    assert inside.mode == "window"
    assert [(round(c.u), round(c.v)) for c in inside.candidates] == [(400, 300)]
    empty = detector.detect(image, SearchWindow(250.0, 250.0, 20.0, 20.0))
    assert empty.mode == "full" and len(empty.candidates) == 2


def test_plain_threshold_mode_without_background() -> None:
    """With background_frames=0 the detector thresholds brightness and is accurate on a flat scene."""
    rng = np.random.default_rng(9)
    flat = np.full((HEIGHT, WIDTH), 60, dtype=np.uint8)
    detector = MarkerDetector(
        width=WIDTH, height=HEIGHT, config=DetectorConfig(background_frames=0, threshold=120)
    )
    assert not detector.learning
    image = compose(flat, [((321.37, 117.81), 4.0, MARKER)], noise_sigma=0.0, rng=rng)
    (best,) = detector.detect(image).candidates
    assert np.hypot(best.u - 321.37, best.v - 117.81) < 0.05


def test_scene_change_overflows_then_relearns() -> None:
    """A global brightness jump gives "overflow" (no candidates) and, after enough frames, a relearned background."""
    rng = np.random.default_rng(10)
    background = textured_background(WIDTH, HEIGHT, rng)
    detector = learned_detector(background, 2.0, rng, relearn_after_overflow=3)
    brighter = np.clip(background.astype(int) + 80, 0, 255).astype(np.uint8)
    modes = [detector.detect(brighter).mode for _ in range(3)]
    assert modes == ["overflow"] * 3
    assert detector.learning and detector.relearned == 1


def test_wrong_image_is_rejected() -> None:
    """Images of the wrong size, dtype or channel count raise FrameFormatError naming the expectation."""
    detector = MarkerDetector(width=WIDTH, height=HEIGHT)
    for image in (
        np.zeros((480, 641), np.uint8),
        np.zeros((480, 640), np.uint16),
        np.zeros((480, 640, 3), np.uint8),
    ):
        with pytest.raises(FrameFormatError, match=r"\(480, 640\) uint8"):
            detector.detect(image)


def test_config_out_of_range_is_rejected() -> None:
    """Out-of-range detector settings raise CameraConfigError naming the field."""
    with pytest.raises(CameraConfigError, match="threshold"):
        DetectorConfig(threshold=0)
    with pytest.raises(CameraConfigError, match="max_area_px"):
        DetectorConfig(min_area_px=10, max_area_px=5)
    with pytest.raises(CameraConfigError, match="min_circularity"):
        DetectorConfig(min_circularity=1.5)


def test_static_bright_spot_fades_into_background() -> None:
    """A lamp switched on after learning is a candidate at first and joins the background
    within a few time constants, while a marker elsewhere stays detected."""
    rng = np.random.default_rng(11)
    background = textured_background(WIDTH, HEIGHT, rng)
    detector = learned_detector(
        background, 2.0, rng, background_update_interval=1, background_update_rate=0.2
    )
    lamp = ((500.0, 100.0), 4.0, MARKER)
    found = []
    for index in range(40):
        marker = ((100.0 + 5 * index, 300.0), 3.0, MARKER)
        result = detector.detect(compose(background, [lamp, marker], noise_sigma=2.0, rng=rng))
        found.append({(round(c.u), round(c.v)) for c in result.candidates})
    assert (500, 100) in found[0]
    assert all((500, 100) not in seen for seen in found[20:])
    assert all((100 + 5 * index, 300) in seen for index, seen in enumerate(found))


@pytest.mark.parametrize("count", [1, 2, 5, 9])
def test_per_pixel_median_matches_numpy(count: int) -> None:
    """The sorting-network median equals numpy's (upper middle of the sorted values) and
    leaves its input frames untouched."""
    rng = np.random.default_rng(count)
    frames = list(rng.integers(0, 256, (count, 48, 64), dtype=np.uint8))
    copies = [frame.copy() for frame in frames]
    expected = np.sort(np.stack(frames), axis=0)[count // 2]
    assert np.array_equal(per_pixel_median(frames), expected)
    assert all(np.array_equal(a, b) for a, b in zip(frames, copies, strict=True))


def test_marker_cut_by_window_edge_is_searched_in_full_frame() -> None:
    """A marker larger than the search window is measured whole in the full frame, not cut."""
    rng = np.random.default_rng(12)
    background = textured_background(WIDTH, HEIGHT, rng)
    detector = learned_detector(background, 2.0, rng)
    image = compose(background, [((300.3, 200.6), 15.0, MARKER)], noise_sigma=2.0, rng=rng)
    result = detector.detect(image, SearchWindow(305.0, 200.0, 10.0, 10.0))
    assert result.mode == "full"
    (best,) = result.candidates
    assert np.hypot(best.u - 300.3, best.v - 200.6) < 0.1
