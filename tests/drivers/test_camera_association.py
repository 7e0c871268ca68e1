"""Association of frames across cameras: stamp synchroniser and the interpolating associator."""

from __future__ import annotations

import numpy as np
import pytest
from camera_synth import compose, look_at_camera, opencv_pixels, textured_background

from birdie.drivers.camera.association import FrameSynchronizer, InterpolatingAssociator
from birdie.drivers.camera.detect import Candidate, DetectionResult, DetectorConfig
from birdie.drivers.camera.errors import CameraConfigError
from birdie.drivers.camera.pipeline import PipelineConfig, TrackerPipeline
from birdie.drivers.camera.source import Frame


def test_synchronizer_groups_by_stamp() -> None:
    """Items within tolerance form a group emitted when the last camera arrives; others do not mix."""
    sync: FrameSynchronizer[str] = FrameSynchronizer(
        ["a", "b"], tolerance_ns=1000, max_wait_ns=50_000
    )
    assert sync.add("a", 10_000, "a0") == []
    (group,) = sync.add("b", 10_400, "b0")
    assert group.complete and group.items == {"a": "a0", "b": "b0"}
    assert group.stamps == {"a": 10_000, "b": 10_400}
    assert sync.add("a", 15_000, "a1") == []
    (passed,) = sync.add("b", 17_000, "b1")
    assert passed.items == {"a": "a1"} and not passed.complete
    assert sync.pending == 1


def test_synchronizer_closes_incomplete_groups() -> None:
    """A camera that moved past a group closes it incomplete; a stopped camera is waited for max_wait_ns."""
    sync: FrameSynchronizer[str] = FrameSynchronizer(
        ["a", "b"], tolerance_ns=1000, max_wait_ns=20_000
    )
    assert sync.add("a", 0, "a0") == []
    (missed,) = sync.add("b", 5_000, "b1")
    assert missed.items == {"a": "a0"} and not missed.complete
    (complete,) = sync.add("a", 5_100, "a1")
    assert complete.items == {"b": "b1", "a": "a1"} and complete.complete
    sync.add("a", 10_000, "a2")
    assert sync.add("a", 25_000, "a3") == []
    (stalled,) = sync.add("a", 30_001, "a4")
    assert stalled.items == {"a": "a2"} and not stalled.complete
    assert [g.items for g in sync.flush()] == [{"a": "a3"}, {"a": "a4"}]


def test_synchronizer_survives_a_clock_reset() -> None:
    """Stamps that jump back (a new sim run) close what was pending, and new frames pair again."""
    sync: FrameSynchronizer[str] = FrameSynchronizer(
        ["a", "b"], tolerance_ns=1000, max_wait_ns=20_000
    )
    sync.add("a", 1_000_000, "old")
    (flushed,) = sync.add("a", 0, "a0")
    assert flushed.items == {"a": "old"} and not flushed.complete
    (group,) = sync.add("b", 0, "b0")
    assert group.complete and group.items == {"a": "a0", "b": "b0"}


def test_synchronizer_config_is_validated() -> None:
    """A max_wait_ns not above the tolerance raises CameraConfigError naming it."""
    with pytest.raises(CameraConfigError, match="max_wait_ns"):
        FrameSynchronizer(["a"], tolerance_ns=10, max_wait_ns=10)
    with pytest.raises(CameraConfigError, match="reference"):
        InterpolatingAssociator(["a", "b"], reference="c", tolerance_ns=0, max_wait_ns=10)


def result(
    *points: tuple[float, float], sigma: float = 0.1, coverage: float = 20.0
) -> DetectionResult:
    candidates = tuple(
        Candidate(
            u=u,
            v=v,
            area_px=20,
            circularity=1.0,
            aspect=1.0,
            contrast=200.0,
            score=1.0,
            sigma_px=sigma,
            coverage_px=coverage,
        )
        for u, v in points
    )
    return DetectionResult(candidates, "full", 20 * len(points))


def test_interpolation_between_the_bracketing_frames() -> None:
    """A reference frame waits for the other camera's next frame, then gets its candidates
    interpolated linearly in time; a distractor too far away to pair is left out."""
    pairing = InterpolatingAssociator(
        ["a", "b"], reference="a", tolerance_ns=100, max_wait_ns=20_000
    )
    assert pairing.add("b", 1_000, result((100.0, 50.0), (400.0, 300.0))) == []
    assert pairing.add("a", 2_000, result((10.0, 10.0))) == []
    (group,) = pairing.add(
        "b", 5_000, result((108.0, 46.0), (10.0, 450.0), sigma=0.3, coverage=28.0)
    )
    assert group.complete and group.stamp_ns == 2_000 and group.stamps["b"] == 2_000
    (interpolated,) = group.items["b"].candidates
    assert (interpolated.u, interpolated.v) == pytest.approx((102.0, 49.0))
    assert interpolated.sigma_px == pytest.approx(np.hypot(0.75 * 0.1, 0.25 * 0.3))
    assert interpolated.coverage_px == pytest.approx(22.0)


def test_interpolation_uses_a_frame_at_the_same_stamp_and_gives_up_on_a_silent_camera() -> None:
    """A frame within tolerance is used as it is; a camera that stops leaves the reference
    frame incomplete once max_wait_ns has passed."""
    pairing = InterpolatingAssociator(
        ["a", "b"], reference="a", tolerance_ns=100, max_wait_ns=20_000
    )
    pairing.add("b", 1_000, result((5.0, 5.0)))
    (group,) = pairing.add("a", 1_050, result((1.0, 1.0)))
    assert group.complete and group.items["b"].candidates[0].u == 5.0
    assert pairing.add("a", 6_000, result((1.0, 1.0))) == []
    (stalled,) = pairing.add("a", 26_001, result((1.0, 1.0)))
    assert stalled.stamp_ns == 6_000 and not stalled.complete and "b" not in stalled.items
    assert pairing.pending == 1


def test_free_running_cameras_are_triangulated_by_interpolation() -> None:
    """Two cameras triggered half a period apart never pair by stamp, but interpolating the
    second camera to the first one's stamps recovers a marker moving at 8 m/s within 2 mm."""
    rng = np.random.default_rng(9)
    cameras = (look_at_camera("a", (-3.0, 4.0, 3.8)), look_at_camera("b", (-3.0, -4.0, 3.8)))
    backgrounds = [textured_background(640, 480, rng) for _ in cameras]
    period, offset = 5_000_000, 2_500_000
    start, velocity = np.array([4.0, 0.5, 1.5]), np.array([-8.0, -0.5, 1.0])

    def position(stamp_ns: int) -> np.ndarray:
        return start + velocity * stamp_ns * 1e-9

    def frames(index: int) -> list[Frame]:
        out = []
        for k, camera in enumerate(cameras):
            stamp = index * period + k * offset
            point = position(stamp) if index >= 3 else None
            discs = [] if point is None else [(tuple(opencv_pixels(camera, point)), 3.0, 250.0)]
            image = compose(backgrounds[k], discs, noise_sigma=2.0, rng=rng)
            out.append(Frame(camera_id=camera.camera_id, stamp_ns=stamp, seq=index, image=image))
        return out

    streams = [frames(index) for index in range(25)]
    detector = DetectorConfig(background_frames=3)
    found = {}
    for association in ("nearest", "interpolate"):
        config = PipelineConfig(detector=detector, association=association)
        pipeline = TrackerPipeline(cameras, config=config)
        observations = [
            o for pair in streams for f in pair for o in pipeline.process(f).observations
        ]
        found[association] = observations
    assert found["nearest"] == []
    assert len(found["interpolate"]) >= 18
    for observation in found["interpolate"]:
        assert observation.stamp_ns % period == 0
        assert np.linalg.norm(observation.position - position(observation.stamp_ns)) < 2e-3
