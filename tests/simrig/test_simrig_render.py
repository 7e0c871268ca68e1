"""Marker rendering: centroid accuracy, apparent size, blur, occlusion, noise, drops, determinism."""

from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from birdie.simrig.camera_config import (
    CameraSetConfig,
    DistractorConfig,
    RigCameraError,
    default_camera_set,
)
from birdie.simrig.cameras import Camera
from birdie.simrig.render import CameraRenderer, RenderedFrame, renderers_for, to_raw_image

VOLUME_LOW = np.array([0.7, -1.5, 0.6])
VOLUME_HIGH = np.array([7.0, 1.5, 3.8])


def _camera_set(
    *, width: int = 640, height: int = 480, **camera_overrides: object
) -> CameraSetConfig:
    config = default_camera_set(width=width, height=height)
    return replace(config, cameras=tuple(replace(c, **camera_overrides) for c in config.cameras))


def _blob_centroid(
    renderer: CameraRenderer, frame: RenderedFrame, reach: int = 0, *, coverage: bool = False
) -> np.ndarray:
    """Intensity centroid (u, v) [px] of what was drawn over the background.

    coverage: weight each pixel by the share of it the blob covers, (I - bg) / (M - bg),
    i.e. the blob's own intensity whatever lies behind it; otherwise by I - bg.
    reach: if > 0, only a window of this half-size around the true centre is examined
    (at zero noise everything else is background; this only saves time).
    """
    u0 = v0 = 0
    window = (slice(None), slice(None))
    if reach > 0:
        u, v = np.round(frame.marker.centre_px).astype(int)
        u0, v0 = max(0, u - reach), max(0, v - reach)
        window = (slice(v0, v + reach + 1), slice(u0, u + reach + 1))
    behind = renderer.background[window].astype(float)
    added = np.maximum(frame.image[window].astype(float) - behind, 0.0)
    if coverage:
        added /= renderer.marker_intensity - behind
    rows, cols = np.nonzero(added)
    weights = added[rows, cols]
    return np.array([cols @ weights, rows @ weights]) / weights.sum() + [u0, v0]


@pytest.mark.parametrize(("width", "height"), [(640, 480), (1280, 1024)])
@pytest.mark.parametrize("moving", [False, True])
def test_blob_centroid_matches_projection(width: int, height: int, moving: bool) -> None:
    """At zero noise the blob's centroid is within 0.3 px of the projected centre (random sub-pixel positions).

    Everywhere for the blob's own intensity (coverage-weighted); for the plain image
    intensity above the background wherever the background behind the blob is even
    (over a high-contrast edge, such as the net tape, the pixels the marker's rim only
    partly covers mix with what is behind them, as in a real camera).
    """
    renderers = renderers_for(
        _camera_set(width=width, height=height, noise_sigma=0.0, exposure_s=0.002)
    )
    rng = np.random.default_rng(11)
    own, plain = [], []
    for index in range(150):
        position = rng.uniform(VOLUME_LOW, VOLUME_HIGH)
        velocity = rng.normal(0.0, 15.0, 3) if moving else np.zeros(3)
        for renderer in renderers:
            frame = renderer.render(index, position, velocity, [], rng)
            if not frame.marker.in_image:
                continue
            truth = frame.marker.centre_px
            own.append(np.linalg.norm(_blob_centroid(renderer, frame, 30, coverage=True) - truth))
            u, v = np.round(truth).astype(int)
            behind = renderer.background[max(0, v - 12) : v + 13, max(0, u - 12) : u + 13]
            if int(behind.max()) - int(behind.min()) <= 15:
                plain.append(np.linalg.norm(_blob_centroid(renderer, frame, 30) - truth))
    assert len(own) > 250
    assert len(plain) > 100
    assert max(own) < 0.3
    assert max(plain) < 0.3
    fractional = np.array(
        [
            renderers[0].render(0, p, np.zeros(3), [], rng).marker.centre_px % 1.0
            for p in rng.uniform(VOLUME_LOW, VOLUME_HIGH, (50, 3))
        ]
    )
    assert fractional.std() > 0.2


def test_marker_is_drawn_at_apparent_size() -> None:
    """The blob's area above half intensity is pi r^2 with r = f R / depth (within 15 %)."""
    config = _camera_set(noise_sigma=0.0)
    renderer = renderers_for(config)[0]
    camera = renderer.camera
    direction = np.array(config.cameras[0].look_at) - camera.position_world
    direction /= np.linalg.norm(direction)
    for distance in (3.0, 5.0, 8.0):
        position = camera.position_world + distance * direction
        frame = renderer.render(0, position, np.zeros(3), [], np.random.default_rng(0))
        expected_radius = camera.K[0, 0] * config.marker_radius_m / distance
        assert frame.marker.radius_px == pytest.approx(expected_radius, rel=0.05)
        added = frame.image.astype(float) - renderer.background
        half = 0.5 * (config.marker_intensity - renderer.background.astype(float))
        area = np.count_nonzero(added >= half)
        assert area == pytest.approx(np.pi * expected_radius**2, rel=0.15)


def test_motion_blur_smears_along_image_motion() -> None:
    """A moving marker is elongated along its projected motion by the exposure's displacement."""
    config = _camera_set(noise_sigma=0.0, exposure_s=0.004)
    renderer = renderers_for(config)[0]
    camera = renderer.camera
    position = np.array([2.5, 0.0, 1.8])
    velocity = 40.0 * camera.rotation_world_camera[:, 0] + np.array([-8.0, 0.0, -4.0])
    frame = renderer.render(0, position, velocity, [], np.random.default_rng(0))
    ends = camera.project(
        np.array([position - 0.002 * velocity, position + 0.002 * velocity])
    ).pixels
    streak = ends[1] - ends[0]
    assert np.linalg.norm(streak) > 10.0
    added = np.maximum(frame.image.astype(float) - renderer.background, 0.0)
    rows, cols = np.nonzero(added)
    w = added[rows, cols] / added[rows, cols].sum()
    pts = np.column_stack([cols, rows]).astype(float)
    centred = pts - w @ pts
    cov = (centred * w[:, None]).T @ centred
    values, vectors = np.linalg.eigh(cov)
    major = vectors[:, 1]
    assert abs(major @ streak / np.linalg.norm(streak)) > 0.99
    length_from_variance = np.sqrt(12.0 * (values[1] - values[0]))
    assert length_from_variance == pytest.approx(np.linalg.norm(streak), rel=0.1)


def _occluder_between(
    camera: Camera, position: np.ndarray, fraction: float, radius: float
) -> tuple:
    """A horizontal capsule across the camera-to-shuttle ray at ``fraction`` of the way."""
    centre = camera.position_world + fraction * (position - camera.position_world)
    across = np.cross(position - camera.position_world, [0.0, 0.0, 1.0])
    across /= np.linalg.norm(across)
    return (centre - 0.3 * across, centre + 0.3 * across, radius)


def test_occluder_in_front_hides_marker_and_behind_does_not() -> None:
    """A capsule between camera and shuttle hides the marker; the same capsule behind it does not."""
    config = _camera_set(noise_sigma=0.0)
    rng = np.random.default_rng(2)
    position = np.array([1.8, 0.2, 1.6])
    for renderer in renderers_for(config):
        camera = renderer.camera
        clear = renderer.render(0, position, np.zeros(3), [], rng)
        in_front = renderer.render(
            0, position, np.zeros(3), [_occluder_between(camera, position, 0.85, 0.06)], rng
        )
        behind = renderer.render(
            0, position, np.zeros(3), [_occluder_between(camera, position, 1.2, 0.06)], rng
        )
        u, v = np.round(clear.marker.centre_px).astype(int)
        window = (slice(v - 3, v + 4), slice(u - 3, u + 4))
        assert clear.image[window].max() >= 240
        assert in_front.image[window].max() <= config.occluder_intensity + 1
        assert in_front.marker.visible_fraction == 0.0
        assert behind.image[window].max() >= 240
        assert behind.marker.visible_fraction == 1.0


def test_partial_occlusion_hides_part_of_marker() -> None:
    """A thin capsule grazing the marker's edge hides a fraction strictly between 0 and 1."""
    config = _camera_set(noise_sigma=0.0)
    renderer = renderers_for(config)[0]
    camera = renderer.camera
    position = np.array([1.8, 0.2, 1.6])
    p0, p1, _ = _occluder_between(camera, position, 0.8, 0.01)
    up = 0.8 * config.marker_radius_m * np.array([0.0, 0.0, 1.0])
    frame = renderer.render(
        0, position, np.zeros(3), [(p0 + up, p1 + up, 0.01)], np.random.default_rng(0)
    )
    assert 0.05 < frame.marker.visible_fraction < 0.95


def test_dropped_frames_are_flagged_and_do_not_change_other_frames() -> None:
    """With drop probability 0.3 about 30 % of frames are flagged dropped (no image); the rest equal a drop-free run."""
    lossy = renderers_for(_camera_set(drop_probability=0.3))[0]
    clean = renderers_for(_camera_set(drop_probability=0.0))[0]
    rng_a, rng_b = np.random.default_rng(9), np.random.default_rng(9)
    dropped = 0
    for index in range(400):
        position = np.array([6.0 - 0.01 * index, 0.1, 2.0])
        a = lossy.render(index, position, np.array([-2.0, 0.0, 0.0]), [], rng_a)
        b = clean.render(index, position, np.array([-2.0, 0.0, 0.0]), [], rng_b)
        assert not b.dropped
        if a.dropped:
            dropped += 1
            assert a.image is None
            with pytest.raises(RigCameraError, match="dropped"):
                to_raw_image(a)
        else:
            np.testing.assert_array_equal(a.image, b.image)
    assert 90 <= dropped <= 150


def test_same_seed_same_frames_other_seed_other_noise() -> None:
    """Two renderers fed the same seed give identical frames; another seed gives different noise."""
    config = _camera_set(
        noise_sigma=3.0,
        distractor=DistractorConfig(centre_px=(100.0, 80.0), amplitude_px=(30.0, 0.0)),
    )
    first, second = renderers_for(config)[0], renderers_for(config)[0]
    rngs = np.random.default_rng(5), np.random.default_rng(5), np.random.default_rng(6)
    for index in range(20):
        position = np.array([5.0 - 0.2 * index, 0.0, 2.0])
        a, b, c = (
            r.render(index, position, np.array([-20.0, 0.0, 0.0]), [], g)
            for r, g in zip((first, second, first), rngs, strict=True)
        )
        np.testing.assert_array_equal(a.image, b.image)
        assert not np.array_equal(a.image, c.image)


def test_noise_has_configured_sigma() -> None:
    """Away from the marker, frame minus background has mean ~0 and std ~noise_sigma."""
    renderer = renderers_for(_camera_set(noise_sigma=4.0))[0]
    frame = renderer.render(
        0, np.array([-50.0, 0.0, 1.0]), np.zeros(3), [], np.random.default_rng(1)
    )
    residual = frame.image.astype(float) - renderer.background
    assert abs(residual.mean()) < 0.1
    assert residual.std() == pytest.approx(4.0, rel=0.05)
    again = renderer.render(
        1, np.array([-50.0, 0.0, 1.0]), np.zeros(3), [], np.random.default_rng(2)
    )
    assert not np.array_equal(again.image, frame.image)


def test_distractor_drawn_where_configured_and_moves() -> None:
    """A distractor's centroid is at its configured centre; a moving one moves between frames."""
    static = DistractorConfig(centre_px=(120.3, 200.7), radius_px=3.0, intensity=230.0)
    renderer = renderers_for(_camera_set(noise_sigma=0.0, distractor=static))[0]
    frame = renderer.render(
        0, np.array([-50.0, 0.0, 1.0]), np.zeros(3), [], np.random.default_rng(0)
    )
    np.testing.assert_allclose(_blob_centroid(renderer, frame), static.centre_px, atol=0.3)
    moving = replace(static, amplitude_px=(40.0, 0.0), period_s=0.2)
    renderer = renderers_for(_camera_set(noise_sigma=0.0, distractor=moving))[0]
    at_0 = renderer.render(
        0, np.array([-50.0, 0.0, 1.0]), np.zeros(3), [], np.random.default_rng(0)
    )
    at_10 = renderer.render(
        10, np.array([-50.0, 0.0, 1.0]), np.zeros(3), [], np.random.default_rng(0)
    )
    shift = _blob_centroid(renderer, at_10) - _blob_centroid(renderer, at_0)
    expected = moving.centre_at(at_10.stamp_ns * 1e-9) - moving.centre_at(at_0.stamp_ns * 1e-9)
    assert abs(expected[0]) > 10.0
    np.testing.assert_allclose(shift, expected, atol=0.3)


def test_marker_outside_or_behind_is_not_drawn() -> None:
    """A shuttle behind the camera, outside its view or past the lens's field (where the
    distortion polynomial would fold it into the image) leaves the background untouched."""
    renderer = renderers_for(_camera_set(noise_sigma=0.0))[0]
    camera = renderer.camera
    behind = camera.position_world - np.array([3.0, 0.0, 0.0])
    folded = camera.rotation_world_camera @ [2.75, 0.0, 1.0] + camera.position_world
    for position in (behind, np.array([3.0, 40.0, 1.0]), folded):
        frame = renderer.render(0, position, np.zeros(3), [], np.random.default_rng(0))
        assert not frame.marker.in_image
        assert frame.marker.visible_fraction == 0.0
        np.testing.assert_array_equal(frame.image, renderer.background)


def test_raw_image_message() -> None:
    """to_raw_image builds mono8 RawImage, step = width, with the frame's bytes and stamp."""
    renderer = renderers_for(_camera_set(width=1280, height=1024))[1]
    frame = renderer.render(3, np.array([2.0, 0.0, 1.5]), np.zeros(3), [], np.random.default_rng(0))
    msg = to_raw_image(frame)
    assert (msg.encoding, msg.width, msg.height, msg.step, msg.frame_id) == (
        "mono8",
        1280,
        1024,
        1280,
        "camera_1",
    )
    assert msg.timestamp.ToNanoseconds() == frame.stamp_ns == renderer.camera.mid_exposure_ns(3)
    image = np.frombuffer(msg.data, np.uint8).reshape(1024, 1280)
    np.testing.assert_array_equal(image, frame.image)
    assert to_raw_image(frame, 42).timestamp.ToNanoseconds() == 42


def test_bad_render_input_is_rejected() -> None:
    """A negative frame index, a non-finite shuttle state or a degenerate occluder raises RigCameraError."""
    renderer = renderers_for(_camera_set())[0]
    rng = np.random.default_rng(0)
    with pytest.raises(RigCameraError, match="frame_index"):
        renderer.render(-1, np.array([2.0, 0.0, 1.5]), np.zeros(3), [], rng)
    with pytest.raises(RigCameraError, match="finite"):
        renderer.render(0, np.array([np.nan, 0.0, 1.0]), np.zeros(3), [], rng)
    with pytest.raises(RigCameraError, match="occluder"):
        renderer.render(
            0, np.array([2.0, 0.0, 1.5]), np.zeros(3), [(np.zeros(3), np.ones(3), -0.1)], rng
        )


def test_views_command_writes_strip_and_video_of_the_serves(tmp_path) -> None:
    """`birdie simrig-views` writes a PNG with one row per camera whose trail panel holds
    marker-bright pixels, and a readable MP4 of all cameras side by side."""
    from birdie.launch.cli import main

    output, video = tmp_path / "views.png", tmp_path / "views.mp4"
    argv = ["simrig-views", "--output", str(output), "--video", str(video)]
    assert main([*argv, "--serves", "1", "--snapshots", "2", "--cameras", "3"]) == 0
    strip = cv2.imread(str(output), cv2.IMREAD_GRAYSCALE)
    assert strip.shape == (3 * 240, 3 * 320)
    for row in range(3):
        trail = strip[row * 240 + 20 : (row + 1) * 240, :320]
        assert np.count_nonzero(trail >= 230) > 50
    capture = cv2.VideoCapture(str(video))
    try:
        assert capture.get(cv2.CAP_PROP_FRAME_WIDTH) == 3 * 640
        assert capture.get(cv2.CAP_PROP_FRAME_COUNT) > 100
    finally:
        capture.release()


@pytest.mark.parametrize(("width", "height"), [(640, 480), (1280, 1024)])
def test_background_court_lines_and_net_tape_where_the_calibration_puts_them(
    width: int, height: int
) -> None:
    """Court lines and net tape in the background lie where the published calibration projects them."""
    config = default_camera_set(width=width, height=height)
    y = np.linspace(-2.4, 2.4, 25)
    x = np.linspace(4.0, 9.0, 25)
    features = {
        "far baseline": (np.column_stack([np.full(25, 9.7), y, np.zeros(25)]), [0.3, 0.0, 0.0]),
        "near short service line": (
            np.column_stack([np.full(25, 1.02), y, np.zeros(25)]),
            [0.3, 0.0, 0.0],
        ),
        "left sideline": (np.column_stack([x, np.full(25, 3.05), np.zeros(25)]), [0.0, -0.3, 0.0]),
        "net tape": (np.column_stack([np.full(25, 3.0), y, np.full(25, 1.51)]), [0.0, 0.0, -0.3]),
    }
    for renderer in renderers_for(config):
        for name, (on_line, offset) in features.items():
            on = renderer.camera.project(on_line)
            off = renderer.camera.project(on_line + offset)
            seen = on.in_image & off.in_image
            assert seen.sum() >= 10, name
            u_on, v_on = np.round(on.pixels[seen]).astype(int).T
            u_off, v_off = np.round(off.pixels[seen]).astype(int).T
            contrast = (
                renderer.background[v_on, u_on].astype(float) - renderer.background[v_off, u_off]
            )
            assert np.median(contrast) > 20.0, (renderer.camera.camera_id, name)


def test_tracker_triangulates_rendered_marker_from_published_calibration() -> None:
    """Threshold-centroid detections in two noisy frames, triangulated with the published calibration, land within 1 cm of truth."""
    renderers = renderers_for(default_camera_set())
    rng = np.random.default_rng(21)
    errors = []
    for index in range(40):
        position = rng.uniform([0.8, -1.2, 0.8], [5.0, 1.2, 3.0])
        normalized, projections = [], []
        for renderer in renderers:
            camera = renderer.camera
            calibration = camera.calibration_message(0)
            K, D = np.array(calibration.K).reshape(3, 3), np.array(calibration.D)
            frame = renderer.render(index, position, np.zeros(3), [], rng)
            bright = np.maximum(frame.image.astype(float) - 200.0, 0.0)
            rows, cols = np.nonzero(bright)
            weights = bright[rows, cols]
            centre = np.array([[cols @ weights, rows @ weights]]) / weights.sum()
            normalized.append(cv2.undistortPoints(centre.reshape(1, 1, 2), K, D).reshape(2, 1))
            transform = camera.frame_transform_message(0)
            q, t = transform.rotation, transform.translation
            R_wc = Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix()
            projections.append(np.hstack([R_wc.T, -R_wc.T @ np.array([[t.x], [t.y], [t.z]])]))
        homogeneous = cv2.triangulatePoints(
            projections[0], projections[1], normalized[0], normalized[1]
        )
        errors.append(np.linalg.norm(homogeneous[:3, 0] / homogeneous[3, 0] - position))
    assert max(errors) < 0.01, max(errors)


def test_occluder_prefilter_skips_only_capsules_that_miss_the_marker_region() -> None:
    """Frames with the capsule prefilter equal frames where every capsule is ray-traced."""
    config = _camera_set(noise_sigma=0.0, exposure_s=0.003)
    fast = renderers_for(config)
    thorough = renderers_for(config)
    for renderer in thorough:
        renderer._cone_margin = 1e9
    rng = np.random.default_rng(31)
    touched = 0
    for index in range(150):
        position = rng.uniform(VOLUME_LOW, VOLUME_HIGH)
        velocity = rng.normal(0.0, 20.0, 3)
        for quick, full in zip(fast, thorough, strict=True):
            camera = quick.camera
            sight = position - camera.position_world
            across = np.cross(sight, rng.normal(size=3))
            across /= np.linalg.norm(across)
            centre = camera.position_world + rng.uniform(0.3, 0.95) * sight
            centre += rng.uniform(0.0, 0.25) * across
            along = np.cross(sight / np.linalg.norm(sight), across)
            capsule = (centre - 0.3 * along, centre + 0.3 * along, rng.uniform(0.01, 0.08))
            a = quick.render(index, position, velocity, [capsule], np.random.default_rng(index))
            b = full.render(index, position, velocity, [capsule], np.random.default_rng(index))
            np.testing.assert_array_equal(a.image, b.image)
            assert a.marker.visible_fraction == b.marker.visible_fraction
            touched += b.marker.visible_fraction < 1.0
    assert touched > 30
