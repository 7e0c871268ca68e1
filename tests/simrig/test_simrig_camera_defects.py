"""Camera defects and profiles: each defect changes the frames as specified, the realistic
profile carries the listed values, and the ideal default renders exactly as before."""

from __future__ import annotations

import hashlib
from dataclasses import replace

import cv2
import numpy as np
import pytest

from birdie.simrig.camera_config import CameraConfigError, CameraSetConfig, default_camera_set
from birdie.simrig.camera_defects import REALISTIC, apply_profile
from birdie.simrig.node_config import camera_set
from birdie.simrig.render import CameraRenderer, renderers_for

#: SHA-256 of three frames per camera of the ideal default set (below), computed with the
#: renderer before the defects existed; numpy's and OpenCV's versions are those of the venv.
IDEAL_DIGEST = "853bfafbc8a8f6524dfa5650de5531936a2ea0d0f6ea7d6ee35ecdc6366890f8"


def _quiet(config: CameraSetConfig, **fields: object) -> CameraSetConfig:
    """``config`` with no noise and every camera's ``fields`` replaced."""
    cameras = tuple(replace(c, noise_sigma=0.0, **fields) for c in config.cameras)
    return replace(config, cameras=cameras)


def _added(renderer: CameraRenderer, image: np.ndarray) -> np.ndarray:
    return np.maximum(image.astype(float) - renderer.background, 0.0)


def test_ideal_default_frames_are_bit_identical() -> None:
    """The default cameras (ideal profile) render byte for byte the frames and stamps they
    rendered before the defects were added, arm occluder and motion included."""
    config = camera_set(200.0, {"profile": "ideal"}, ())
    assert config == default_camera_set()
    digest = hashlib.sha256()
    for renderer in renderers_for(config):
        rng = np.random.default_rng(7)
        for index in range(3):
            position = np.array([2.5 + 0.3 * index, 0.2, 1.8])
            occluder = (np.array([2.6, 0.0, 1.0]), np.array([2.6, 0.4, 2.4]), 0.05)
            frame = renderer.render(index, position, np.array([-12.0, 1.0, 3.0]), [occluder], rng)
            digest.update(frame.image.tobytes())
            digest.update(str(frame.stamp_ns).encode())
    assert digest.hexdigest() == IDEAL_DIGEST


def test_realistic_profile_has_the_listed_values() -> None:
    """Every realistic camera: k1 = -0.2 (k2, p1, p2, k3 kept), 1 ms exposure, gain ± 20 %,
    5 clutter blobs of the marker's apparent size, 0.5 % drops, 0.2 ms stamp jitter; an
    unknown profile is refused naming the allowed ones."""
    ideal = default_camera_set()
    realistic = camera_set(200.0, {"profile": "realistic"}, ())
    for before, camera in zip(ideal.cameras, realistic.cameras, strict=True):
        assert camera.distortion == (-0.2, *before.distortion[1:])
        assert camera.exposure_s == 0.001 and camera.gain_range == 0.2
        assert camera.clutter_blobs == 5 and camera.drop_probability == 0.005
        assert camera.stamp_jitter_s == 0.0002
        assert 1.5 < camera.clutter_radius_px < 5.0
    assert REALISTIC["k1"] == -0.2
    with pytest.raises(CameraConfigError, match="ideal"):
        apply_profile(ideal, "lab")


def test_distortion_moves_the_marker_where_project_points_says() -> None:
    """With k1 = -0.2 the marker's centroid is within 0.3 px of cv2.projectPoints with that
    D, near the image corner, and more than 2 px from where the ideal camera's D puts it."""
    ideal = _quiet(default_camera_set())
    realistic = _quiet(apply_profile(default_camera_set(), "realistic"), gain_range=0.0)
    realistic = replace(
        realistic, cameras=tuple(replace(c, clutter_blobs=0) for c in realistic.cameras)
    )
    renderer = renderers_for(realistic)[0]
    camera = renderer.camera
    ray = camera.normalized_rays(np.array([[70.0, 60.0]]))[0]
    position = camera.position_world + camera.rotation_world_camera @ (5.0 * ray)
    frame = renderer.render(0, position, np.zeros(3), [], np.random.default_rng(0))
    added = _added(renderer, frame.image)
    rows, cols = np.nonzero(added)
    weights = added[rows, cols]
    centroid = np.array([cols @ weights, rows @ weights]) / weights.sum()
    expected = cv2.projectPoints(position[None, :], camera.rvec, camera.tvec, camera.K, camera.D)[0]
    ideal_camera = renderers_for(ideal)[0].camera
    undistorted = ideal_camera.project(position[None, :]).pixels[0]
    assert np.linalg.norm(centroid - expected.ravel()) < 0.3
    assert np.linalg.norm(centroid - undistorted) > 2.0


def test_blur_length_is_image_speed_times_exposure() -> None:
    """A marker crossing the view at 100 m/s for the 1 ms exposure is smeared over the image
    path it covers in that time (speed x exposure x focal / depth), within 10 %."""
    config = _quiet(apply_profile(default_camera_set(), "realistic"), gain_range=0.0)
    config = replace(config, cameras=tuple(replace(c, clutter_blobs=0) for c in config.cameras))
    renderer = renderers_for(config)[0]
    camera = renderer.camera
    position = np.array([3.0, 0.0, 1.8])
    velocity = 100.0 * camera.rotation_world_camera[:, 0]
    frame = renderer.render(0, position, velocity, [], np.random.default_rng(0))
    depth = camera.world_to_camera(position[None, :])[0, 2]
    expected = 100.0 * 0.001 * camera.K[0, 0] / depth
    added = _added(renderer, frame.image)
    rows, cols = np.nonzero(added)
    w = added[rows, cols] / added[rows, cols].sum()
    points = np.column_stack([cols, rows]).astype(float)
    centred = points - w @ points
    values = np.linalg.eigvalsh((centred * w[:, None]).T @ centred)
    assert expected > 5.0
    assert np.sqrt(12.0 * (values[1] - values[0])) == pytest.approx(expected, rel=0.1)


def test_gain_stays_within_its_range_and_varies() -> None:
    """With gain ± 20 % each frame is the gain-free frame scaled by one factor in
    [0.8, 1.2] (to rounding), and 40 frames use more than half of that range."""
    plain = renderers_for(_quiet(default_camera_set()))[0]
    gained = renderers_for(_quiet(default_camera_set(), gain_range=0.2))[0]
    reference = plain.render(
        0, np.array([3.0, 0.0, 1.8]), np.zeros(3), [], np.random.default_rng(0)
    )
    base = reference.image.astype(float)
    mask = (base > 40) & (base < 200)
    gains = []
    for _ in range(40):
        frame = gained.render(
            0, np.array([3.0, 0.0, 1.8]), np.zeros(3), [], np.random.default_rng(0)
        )
        ratio = frame.image[mask].astype(float) / base[mask]
        gain = float(np.median(ratio))
        assert np.all(np.abs(frame.image[mask] - np.rint(np.clip(base[mask] * gain, 0, 255))) <= 1)
        gains.append(gain)
    assert min(gains) >= 0.8 - 0.01 and max(gains) <= 1.2 + 0.01
    assert max(gains) - min(gains) > 0.2


def test_clutter_blobs_look_like_markers() -> None:
    """Five clutter blobs appear, bright as a marker and of its apparent radius, and move
    between frames a second apart."""
    config = _quiet(default_camera_set(), clutter_blobs=5, clutter_radius_px=2.5)
    renderer = renderers_for(config)[0]
    away = np.array([-50.0, 0.0, 1.0])
    frames = [
        renderer.render(index, away, np.zeros(3), [], np.random.default_rng(0))
        for index in (0, 200)
    ]
    centres = []
    for frame in frames:
        bright = (_added(renderer, frame.image) > 60).astype(np.uint8)
        count, _, stats, centroids = cv2.connectedComponentsWithStats(bright)
        assert count - 1 == 5
        radii = np.sqrt(stats[1:, cv2.CC_STAT_AREA] / np.pi)
        assert np.all((radii > 1.5) & (radii < 4.0))
        assert frame.image[bright > 0].max() >= 220
        centres.append(np.sort(centroids[1:, 0]))
    assert np.max(np.abs(centres[0] - centres[1])) > 1.0


def test_stamp_jitter_is_early_bounded_and_differs_between_cameras() -> None:
    """With 0.2 ms jitter every stamp is mid-exposure minus at most 0.2 ms, and the two
    cameras' stamps of the same frame differ."""
    config = _quiet(default_camera_set(), stamp_jitter_s=0.0002)
    renderers = renderers_for(config)
    errors = np.array(
        [
            [
                r.render(i, np.array([3.0, 0.0, 1.8]), np.zeros(3), [], np.random.default_rng(i))
                for r in renderers
            ]
            for i in range(30)
        ]
    )
    for frame in errors.ravel():
        mid = renderers[0].camera.mid_exposure_ns(frame.frame_index)
        assert -200_000 <= frame.stamp_ns - mid <= 0
        assert frame.stamp_ns - mid == frame.stamp_error_ns
    between = [abs(a.stamp_ns - b.stamp_ns) for a, b in errors]
    assert max(between) > 50_000
