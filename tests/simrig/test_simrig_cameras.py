"""Camera model, published calibration and camera configuration validation."""

from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np
import pytest
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform

from birdie import BirdieError
from birdie.simrig.camera_config import (
    CameraConfig,
    CameraConfigError,
    CameraSetConfig,
    DistractorConfig,
    WatchVolume,
    default_camera_set,
)
from birdie.simrig.cameras import (
    Camera,
    clip_segments_to_front,
    field_radius,
    point_segment_distances,
    ray_capsule_coverage,
)
from birdie.simrig.errors import SimRigConfigError


def _quaternion_matrix(x: float, y: float, z: float, w: float) -> np.ndarray:
    """Rotation matrix of a unit quaternion, written out (independent of scipy)."""
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _tracker_view(camera: Camera) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """K, D, rvec, tvec rebuilt from the serialized messages, as a tracker would."""
    calibration = CameraCalibration.FromString(camera.calibration_message(123).SerializeToString())
    transform = FrameTransform.FromString(camera.frame_transform_message(123).SerializeToString())
    K = np.array(calibration.K).reshape(3, 3)
    D = np.array(calibration.D)
    q = transform.rotation
    rotation_world_camera = _quaternion_matrix(q.x, q.y, q.z, q.w)
    t = np.array([transform.translation.x, transform.translation.y, transform.translation.z])
    R_cw = rotation_world_camera.T
    return K, D, cv2.Rodrigues(R_cw)[0], -R_cw @ t


@pytest.mark.parametrize(("count", "width", "height"), [(2, 640, 480), (3, 1280, 1024)])
def test_projection_matches_cv2_of_published_calibration(
    count: int, width: int, height: int
) -> None:
    """Camera.project equals cv2.projectPoints with K, D, rvec, tvec rebuilt from the protobufs."""
    rng = np.random.default_rng(3)
    config = default_camera_set(count=count, width=width, height=height)
    points = rng.uniform([0.7, -1.5, 0.5], [8.0, 1.5, 4.0], size=(500, 3))
    for camera_config in config.cameras:
        camera = Camera(camera_config)
        K, D, rvec, tvec = _tracker_view(camera)
        expected = cv2.projectPoints(points, rvec, tvec, K, D)[0].reshape(-1, 2)
        np.testing.assert_allclose(camera.project(points).pixels, expected, atol=1e-6)


def test_projection_matches_closed_form_plumb_bob() -> None:
    """Projection equals a hand-written pinhole + plumb_bob model of the same K, D and pose."""
    camera = Camera(default_camera_set().cameras[1])
    rng = np.random.default_rng(4)
    points = rng.uniform([0.7, -1.5, 0.5], [8.0, 1.5, 4.0], size=(200, 3))
    local = (points - camera.position_world) @ camera.rotation_world_camera
    x, y = local[:, 0] / local[:, 2], local[:, 1] / local[:, 2]
    k1, k2, p1, p2, k3 = camera.D
    r2 = x * x + y * y
    radial = 1 + k1 * r2 + k2 * r2**2 + k3 * r2**3
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    expected = np.column_stack(
        [camera.K[0, 0] * xd + camera.K[0, 2], camera.K[1, 1] * yd + camera.K[1, 2]]
    )
    np.testing.assert_allclose(camera.project(points).pixels, expected, atol=1e-6)


def test_look_at_point_projects_to_principal_point_and_world_up_is_image_up() -> None:
    """The look-at point lands on (cx, cy); a point above it appears higher (smaller v)."""
    config = default_camera_set().cameras[0]
    camera = Camera(config)
    target = np.array(config.look_at)
    seen = camera.project(np.array([target, target + np.array([0.0, 0.0, 0.5])]))
    np.testing.assert_allclose(seen.pixels[0], [config.cx, config.cy], atol=1e-9)
    assert seen.pixels[1, 1] < seen.pixels[0, 1] - 10


def test_points_beyond_the_lens_field_are_not_in_the_image() -> None:
    """A point 70° off-axis, which plumb_bob folds back into the image, is reported invalid."""
    camera = Camera(default_camera_set().cameras[0])
    assert 1.5 < camera.field_radius < 2.75
    local = np.array([[2.75, 0.0, 1.0], [0.3, -0.2, 1.0]])
    world = local @ camera.rotation_world_camera.T + camera.position_world
    seen = camera.project(world)
    assert (
        0 <= seen.pixels[0, 0] <= camera.width - 1 and 0 <= seen.pixels[0, 1] <= camera.height - 1
    )
    assert not seen.valid[0]
    assert not seen.in_image[0]
    assert seen.valid[1]
    assert seen.in_image[1]


def test_calibration_message_fields() -> None:
    """CameraCalibration is plumb_bob with D (5), K, R = I, P = [K|0], size, frame and stamp."""
    camera = Camera(default_camera_set(width=1280, height=1024).cameras[0])
    msg = camera.calibration_message(1_500_000_123)
    assert msg.distortion_model == "plumb_bob"
    assert msg.frame_id == "camera_0"
    assert (msg.width, msg.height) == (1280, 1024)
    assert len(msg.D) == 5
    np.testing.assert_allclose(np.array(msg.R).reshape(3, 3), np.eye(3))
    np.testing.assert_allclose(
        np.array(msg.P).reshape(3, 4), np.hstack([camera.K, np.zeros((3, 1))])
    )
    assert msg.timestamp.ToNanoseconds() == 1_500_000_123


def test_frame_transform_is_camera_pose_in_world() -> None:
    """FrameTransform world -> camera_{id} maps camera-frame points to their world positions."""
    camera = Camera(default_camera_set().cameras[1])
    msg = camera.frame_transform_message(7)
    assert (msg.parent_frame_id, msg.child_frame_id) == ("world", "camera_1")
    q, t = msg.rotation, msg.translation
    rotation = _quaternion_matrix(q.x, q.y, q.z, q.w)
    points = np.random.default_rng(5).uniform(-5, 5, size=(50, 3))
    in_camera = camera.world_to_camera(points)
    np.testing.assert_allclose(in_camera @ rotation.T + [t.x, t.y, t.z], points, atol=1e-9)
    np.testing.assert_allclose([t.x, t.y, t.z], camera.config.position)


@pytest.mark.parametrize("count", [2, 3, 5])
def test_default_cameras_triangulate_the_hitting_volume_well(count: int) -> None:
    """The outermost default cameras meet at 60-100 deg between the hitting plane and the net."""
    config = default_camera_set(count=count)
    first, last = Camera(config.cameras[0]), Camera(config.cameras[-1])
    for point in ([0.7, 0.0, 1.5], [1.8, 0.3, 1.8], [3.0, 0.0, 1.8]):
        assert 60.0 <= first.ray_angle_deg(last, np.array(point)) <= 100.0
    assert [c.camera_id for c in config.cameras] == [str(i) for i in range(count)]


def test_default_cameras_see_the_approach() -> None:
    """Every default camera sees the far approach (x = 8 m, z in [1, 4] m) and the hitting area."""
    config = default_camera_set(count=3)
    points = np.array([[x, y, z] for x in (0.7, 3.0, 8.0) for y in (-1.5, 1.5) for z in (1.0, 4.0)])
    for camera_config in config.cameras:
        assert Camera(camera_config).project(points).in_image.all()


def test_mid_exposure_stamps() -> None:
    """Frame k is stamped at k / rate + phase + exposure / 2."""
    base = default_camera_set().cameras[0]
    camera = Camera(replace(base, rate_hz=200.0, exposure_s=0.002, phase_s=0.001))
    assert camera.mid_exposure_ns(0) == 2_000_000
    assert camera.mid_exposure_ns(10) == 52_000_000


_DEFAULT = default_camera_set().cameras[0]


def _camera(**overrides: object) -> CameraConfig:
    return replace(_DEFAULT, **overrides)


@pytest.mark.parametrize(
    ("overrides", "field"),
    [
        ({"rate_hz": -200.0}, "rate_hz"),
        ({"rate_hz": float("nan")}, "rate_hz"),
        ({"fx": 0.0}, "fx"),
        ({"fy": -5.0}, "fy"),
        ({"cx": 700.0}, "cx"),
        ({"exposure_s": 0.006}, "exposure_s"),
        ({"phase_s": -0.001}, "phase_s"),
        ({"noise_sigma": -1.0}, "noise_sigma"),
        ({"drop_probability": 1.0}, "drop_probability"),
        ({"width": 0}, "width"),
        ({"camera_id": "a/b"}, "camera_id"),
        ({"position": (0.0, float("inf"), 3.0)}, "position"),
        ({"look_at": _DEFAULT.position}, "look_at"),
        ({"up": tuple(np.subtract(_DEFAULT.look_at, _DEFAULT.position))}, "up"),
        ({"distortion": (0.5, -1.0, 0.0, 0.0, 0.0)}, "distortion"),
        ({"distortion": (-0.9, 0.0, 0.0, 0.0, 0.0)}, "distortion"),
        ({"background_seed": -1}, "background_seed"),
        ({"fx": "wide"}, "fx"),
        ({"position": (1.0, 2.0)}, "position"),
        ({"distortion": 0.1}, "distortion"),
    ],
)
def test_invalid_camera_config_names_the_field(overrides: dict, field: str) -> None:
    """An out-of-range camera field is rejected at construction with its name in the message."""
    with pytest.raises(CameraConfigError, match=f"`{field}`"):
        _camera(**overrides)


def test_vectors_are_stored_as_float_tuples() -> None:
    """Lists and arrays given for vectors are stored as tuples of floats (configs stay hashable)."""
    config = _camera(position=[-3, 4, 3.8], look_at=np.array([3.2, 0.0, 1.9]))
    assert config.position == (-3.0, 4.0, 3.8)
    assert isinstance(config.look_at, tuple)
    assert hash(config) == hash(_camera(position=(-3.0, 4.0, 3.8), look_at=(3.2, 0.0, 1.9)))


def test_invalid_distractor_names_the_field() -> None:
    """A distractor with a non-positive radius is rejected, naming distractor.radius_px."""
    with pytest.raises(CameraConfigError, match=r"distractor\.radius_px"):
        DistractorConfig(centre_px=(10.0, 10.0), radius_px=0.0)


def test_camera_that_does_not_see_the_court_is_rejected() -> None:
    """A camera turned away from the watch volume fails CameraSetConfig, naming cameras[1]."""
    good = default_camera_set()
    away = replace(good.cameras[1], look_at=(-10.0, -4.0, 3.8))
    with pytest.raises(CameraConfigError, match=r"`cameras\[1\]`.*does not see the watch volume"):
        CameraSetConfig(cameras=(good.cameras[0], away))
    narrow = replace(good.cameras[0], fx=3000.0, fy=3000.0)
    with pytest.raises(CameraConfigError, match=r"`cameras\[0\]`"):
        CameraSetConfig(cameras=(narrow, good.cameras[1]))


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"marker_radius_m": 0.0}, "marker_radius_m"),
        ({"marker_intensity": 300.0}, "marker_intensity"),
        ({"occluder_intensity": -1.0}, "occluder_intensity"),
    ],
)
def test_invalid_camera_set_fields(kwargs: dict, field: str) -> None:
    """Out-of-range camera-set fields are rejected, naming the field."""
    with pytest.raises(CameraConfigError, match=f"`{field}`"):
        CameraSetConfig(cameras=default_camera_set().cameras, **kwargs)


def test_camera_set_needs_two_distinct_cameras() -> None:
    """One camera, or two with the same id, is not a valid camera set."""
    cameras = default_camera_set().cameras
    with pytest.raises(CameraConfigError, match="at least 2"):
        CameraSetConfig(cameras=cameras[:1])
    with pytest.raises(CameraConfigError, match="distinct camera_id"):
        CameraSetConfig(cameras=(cameras[0], replace(cameras[1], camera_id="0")))
    with pytest.raises(CameraConfigError, match=r"watch_volume\.minimum"):
        WatchVolume(minimum=(3.0, 0.0, 0.0), maximum=(1.0, 1.0, 1.0))


def test_config_errors_are_rig_config_errors() -> None:
    """Camera configuration errors are the rig's configuration errors and the project's."""
    assert issubclass(CameraConfigError, SimRigConfigError)
    assert issubclass(CameraConfigError, BirdieError)


def test_ray_capsule_coverage_matches_brute_force() -> None:
    """With a sharp edge, coverage is 1 exactly where a densely sampled axis comes within the radius of the ray."""
    rng = np.random.default_rng(8)
    rays = np.concatenate([rng.uniform(-0.3, 0.3, (40, 40, 2)), np.ones((40, 40, 1))], axis=2)
    a, b, radius = np.array([-0.4, 0.1, 3.0]), np.array([0.5, -0.2, 4.5]), 0.25
    coverage, depth = ray_capsule_coverage(rays, a, b, radius, focal=1e9)
    axis_points = a + np.linspace(0.0, 1.0, 4001)[:, None] * (b - a)
    flat = rays.reshape(-1, 3)
    unit = flat / np.linalg.norm(flat, axis=1, keepdims=True)
    along = axis_points @ unit.T
    distance = np.sqrt(np.maximum(np.sum(axis_points**2, axis=1)[:, None] - along**2, 0.0))
    best = np.argmin(distance, axis=0)
    gaps = distance[best, np.arange(len(flat))]
    hits = along[best, np.arange(len(flat))] / np.linalg.norm(flat, axis=1)
    clear = np.abs(gaps - radius) > 0.005
    assert clear.sum() > 1000
    assert 100 < (gaps < radius).sum() < 1500
    np.testing.assert_array_equal(coverage.ravel()[clear] > 0.5, gaps[clear] < radius)
    inside = gaps < radius - 0.005
    np.testing.assert_allclose(depth.ravel()[inside], hits[inside] - radius, atol=0.005)


def test_segment_clipping_to_front() -> None:
    """A segment crossing the near plane is cut there; one in front is kept whole; one wholly behind is dropped."""
    a = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 1.0], [0.0, 0.0, -1.0], [1.0, 1.0, 2.0]])
    b = np.array([[0.0, 1.0, 1.0], [0.0, 0.0, -1.0], [1.0, 0.0, -0.5], [2.0, 0.0, 3.0]])
    front_a, front_b, keep = clip_segments_to_front(a, b)
    np.testing.assert_array_equal(keep, [True, True, False, True])
    assert front_a[0, 2] == pytest.approx(0.01)
    assert front_a[0, 1] == pytest.approx(0.505)
    np.testing.assert_array_equal(front_b[0], b[0])
    np.testing.assert_array_equal(front_a[1], a[1])
    assert front_b[1, 2] == pytest.approx(0.01)
    np.testing.assert_array_equal(np.vstack([front_a[3], front_b[3]]), np.vstack([a[3], b[3]]))


def test_point_segment_distances() -> None:
    """Distances to segments: to the interior foot, or to the nearer end past either end."""
    p = np.array([0.0, 1.0])
    a = np.array([[-1.0, 0.0], [1.0, 0.0], [0.0, 0.0]])
    b = np.array([[1.0, 0.0], [2.0, 0.0], [0.0, 0.0]])
    np.testing.assert_allclose(point_segment_distances(p, a, b), [1.0, np.sqrt(2.0), 1.0])


@pytest.mark.parametrize(
    "distortion",
    [(-0.11, 0.045, 0.0, 0.0, -0.006), (-0.9, 0.0, 0.0, 0.0, 0.0), (0.5, -1.0, 0.0, 0.0, 0.0)],
)
def test_field_radius_is_where_distorted_radius_stops_growing(distortion: tuple) -> None:
    """field_radius is where r (1 + k1 r² + k2 r⁴ + k3 r⁶), sampled densely, first stops growing."""
    k1, k2, _, _, k3 = distortion
    r = np.linspace(0.0, 5.0, 500001)
    distorted = r * (1 + k1 * r**2 + k2 * r**4 + k3 * r**6)
    first_drop = r[np.argmax(np.diff(distorted) < 0.0)]
    assert field_radius(np.array(distortion)) == pytest.approx(first_drop, abs=1e-4)
    assert field_radius(np.zeros(5)) == np.inf
