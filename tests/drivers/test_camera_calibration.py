"""Camera model: Foxglove messages, projection against independent formulas, validation."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from birdie.drivers.camera.calibration import (
    CameraModel,
    matrix_to_quaternion,
    quaternion_to_matrix,
)
from birdie.drivers.camera.errors import CalibrationError, FrameFormatError
from birdie.simrig.camera_config import default_camera_set
from birdie.simrig.cameras import Camera

D = np.array([-0.11, 0.045, 0.0004, -0.0003, -0.006])
K = np.array([[610.0, 0.0, 318.0], [0.0, 605.0, 242.0], [0.0, 0.0, 1.0]])


def model(**overrides: object) -> CameraModel:
    rotation = Rotation.from_euler("xyz", [-110, 5, -80], degrees=True).as_matrix()
    arguments = {
        "camera_id": "7",
        "width": 640,
        "height": 480,
        "K": K,
        "D": D,
        "R_wc": rotation,
        "t_wc": np.array([-3.0, 2.0, 3.5]),
    }
    arguments.update(overrides)
    return CameraModel.from_pose(**arguments)


def plumb_bob_pixel(camera: CameraModel, point: np.ndarray) -> np.ndarray:
    """The plumb_bob model written out (Brown-Conrady), independent of OpenCV."""
    x, y, z = camera.R_cw @ point + camera.t_cw
    a, b = x / z, y / z
    k1, k2, p1, p2, k3 = camera.D
    r2 = a * a + b * b
    radial = 1 + k1 * r2 + k2 * r2**2 + k3 * r2**3
    xd = a * radial + 2 * p1 * a * b + p2 * (r2 + 2 * a * a)
    yd = b * radial + p1 * (r2 + 2 * b * b) + 2 * p2 * a * b
    return np.array([camera.K[0, 0] * xd + camera.K[0, 2], camera.K[1, 1] * yd + camera.K[1, 2]])


def points_in_view(camera: CameraModel, rng: np.random.Generator, count: int) -> np.ndarray:
    local = np.column_stack([rng.uniform(-0.4, 0.4, (count, 2)), np.ones(count)]) * rng.uniform(
        2, 8, (count, 1)
    )
    return (camera.R_cw.T @ (local - camera.t_cw).T).T


def test_projection_matches_written_out_plumb_bob() -> None:
    """project() equals the Brown-Conrady formula evaluated by hand."""
    camera = model()
    points = points_in_view(camera, np.random.default_rng(1), 30)
    expected = np.array([plumb_bob_pixel(camera, p) for p in points])
    assert np.allclose(camera.project(points), expected, atol=1e-9)


def test_jacobian_matches_finite_differences() -> None:
    """project_with_jacobian's d(pixel)/d(point) equals central differences."""
    camera = model()
    for point in points_in_view(camera, np.random.default_rng(2), 10):
        pixel, jacobian = camera.project_with_jacobian(point)
        assert np.allclose(pixel, camera.project(point[None])[0])
        step = 1e-6
        numeric = np.column_stack(
            [
                (
                    camera.project((point + step * e)[None])[0]
                    - camera.project((point - step * e)[None])[0]
                )
                / (2 * step)
                for e in np.eye(3)
            ]
        )
        assert np.allclose(jacobian, numeric, rtol=1e-5, atol=1e-4)


@pytest.mark.parametrize(
    "distortion", [D, np.array([-0.2, 0.05, 0.001, -0.002, 0.01, 0.1, -0.02, 0.005])]
)
def test_project_point_on_floats_matches_opencv(distortion: np.ndarray) -> None:
    """project_point (plain floats) gives cv2.projectPoints' pixel and project_with_jacobian's
    Jacobian, for plumb_bob and rational_polynomial distortion."""
    camera = model(D=distortion)
    for point in points_in_view(camera, np.random.default_rng(3), 40):
        pixel, jacobian = camera.project_with_jacobian(point)
        u, v, floats = camera.project_point(*point.tolist())
        np.testing.assert_allclose((u, v), pixel, rtol=0, atol=1e-9)
        np.testing.assert_allclose(np.reshape(floats, (2, 3)), jacobian, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(
            camera.camera_point(*point.tolist()), camera.R_cw @ point + camera.t_cw, atol=1e-12
        )


def test_undistort_inverts_projection() -> None:
    """undistort(project(p)) equals the pinhole coordinates x/z, y/z of p to 1e-10."""
    camera = model()
    points = points_in_view(camera, np.random.default_rng(3), 50)
    local = (camera.R_cw @ points.T).T + camera.t_cw
    assert np.allclose(
        camera.undistort(camera.project(points)), local[:, :2] / local[:, 2:], atol=1e-10
    )


def test_quaternion_conversions_match_scipy() -> None:
    """quaternion_to_matrix and matrix_to_quaternion agree with scipy's Rotation (x, y, z, w)."""
    for rotation in Rotation.random(20, random_state=4):
        quaternion = rotation.as_quat()
        assert np.allclose(quaternion_to_matrix(*quaternion), rotation.as_matrix(), atol=1e-12)
        assert np.allclose(
            quaternion_to_matrix(*matrix_to_quaternion(rotation.as_matrix())), rotation.as_matrix()
        )


def test_rig_messages_reproduce_rig_projection() -> None:
    """A model built from the rig's published CameraCalibration and FrameTransform projects like the rig."""
    rng = np.random.default_rng(5)
    for config in default_camera_set(count=3).cameras:
        rig = Camera(config)
        camera = CameraModel.from_foxglove(
            rig.calibration_message(0), rig.frame_transform_message(0)
        )
        assert camera.camera_id == config.camera_id
        points = rng.uniform([0.7, -1.5, 0.5], [3.0, 1.5, 3.0], (20, 3))
        assert np.allclose(camera.project(points), rig.project(points).pixels, atol=1e-9)


def test_foxglove_round_trip() -> None:
    """to_foxglove followed by from_foxglove gives back the same model."""
    camera = model()
    again = CameraModel.from_foxglove(*camera.to_foxglove(stamp_ns=5))
    for name in ("K", "D", "R_cw", "t_cw"):
        assert np.allclose(getattr(again, name), getattr(camera, name), atol=1e-12)
    assert (again.camera_id, again.width, again.height) == ("7", 640, 480)


def test_bad_messages_are_rejected_with_the_field_named() -> None:
    """Wrong distortion model, coefficient counts, frames and quaternions raise CalibrationError."""
    calibration, transform = model().to_foxglove()
    cases = []
    bad = type(calibration)()
    bad.CopyFrom(calibration)
    bad.distortion_model = "equidistant"
    cases.append((bad, transform, "distortion_model"))
    bad = type(calibration)()
    bad.CopyFrom(calibration)
    del bad.D[-1]
    cases.append((bad, transform, "5 D coefficients"))
    bad = type(calibration)()
    bad.CopyFrom(calibration)
    del bad.K[-1]
    cases.append((bad, transform, "K must have 9"))
    bad = type(calibration)()
    bad.CopyFrom(calibration)
    bad.frame_id = "cam7"
    cases.append((bad, transform, "frame_id"))
    wrong = type(transform)()
    wrong.CopyFrom(transform)
    wrong.child_frame_id = "camera_8"
    cases.append((calibration, wrong, "FrameTransform must go"))
    wrong = type(transform)()
    wrong.CopyFrom(transform)
    wrong.rotation.w = 3.0
    cases.append((calibration, wrong, "unit quaternion"))
    for calibration_message, transform_message, text in cases:
        with pytest.raises(CalibrationError, match=text):
            CameraModel.from_foxglove(calibration_message, transform_message)


def test_bad_intrinsics_are_rejected() -> None:
    """Non-positive focal length, a non-rotation and a wrong K shape raise CalibrationError."""
    with pytest.raises(CalibrationError, match="focal"):
        model(K=np.diag([-1.0, 600.0, 1.0]))
    with pytest.raises(CalibrationError, match="rotation"):
        model(R_wc=np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(CalibrationError, match="shape"):
        model(K=np.eye(4))


def test_check_image_names_expected_size() -> None:
    """check_image rejects an image of another size or dtype and names the calibrated size."""
    camera = model()
    camera.check_image(np.zeros((480, 640), np.uint8))
    with pytest.raises(FrameFormatError, match=r"expects \(480, 640\) uint8"):
        camera.check_image(np.zeros((1024, 1280), np.uint8))
    with pytest.raises(FrameFormatError, match="mono8"):
        camera.check_image(np.zeros((480, 640), np.float32))
