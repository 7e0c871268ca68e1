"""Tracker pipeline: frame bookkeeping, occlusion, bad input, and the rig's rendered frames."""

from __future__ import annotations

import numpy as np
import pytest
from camera_synth import compose, look_at_camera, opencv_pixels, textured_background

from birdie.drivers.camera.calibration import CameraModel
from birdie.drivers.camera.detect import DetectorConfig
from birdie.drivers.camera.errors import CalibrationError, FrameFormatError
from birdie.drivers.camera.pipeline import PipelineConfig, TrackerPipeline
from birdie.drivers.camera.source import Frame, frame_from_raw_image
from birdie.simrig.camera_config import DistractorConfig, default_camera_set
from birdie.simrig.render import renderers_for, to_raw_image

PERIOD_NS = 5_000_000
GRAVITY = np.array([0.0, 0.0, -9.81])


class TwoCameraScene:
    """Two synthetic cameras on textured backgrounds, drawing a marker at a world point."""

    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)
        self.cameras = (
            look_at_camera("a", (-3.0, 4.0, 3.8)),
            look_at_camera("b", (-3.0, -4.0, 3.8)),
        )
        self.backgrounds = {
            c.camera_id: textured_background(640, 480, self.rng) for c in self.cameras
        }

    def frame(self, camera_index: int, seq: int, point: np.ndarray | None) -> Frame:
        camera = self.cameras[camera_index]
        discs = [] if point is None else [(tuple(opencv_pixels(camera, point)), 3.0, 250.0)]
        image = compose(self.backgrounds[camera.camera_id], discs, noise_sigma=2.0, rng=self.rng)
        return Frame(camera_id=camera.camera_id, stamp_ns=seq * PERIOD_NS, seq=seq, image=image)


def learned_pipeline(scene: TwoCameraScene) -> TrackerPipeline:
    pipeline = TrackerPipeline(
        scene.cameras, config=PipelineConfig(detector=DetectorConfig(background_frames=3))
    )
    for seq in range(3):
        for index in (0, 1):
            assert pipeline.process(scene.frame(index, seq, None)).observations == ()
    return pipeline


def test_duplicate_stale_and_dropped_frames_are_counted() -> None:
    """A repeated seq is ignored as duplicate, an older one as stale, and a seq gap counts as dropped."""
    scene = TwoCameraScene(1)
    pipeline = learned_pipeline(scene)
    point = np.array([2.0, 0.1, 1.5])
    assert pipeline.process(scene.frame(0, 3, point)).status == "ok"
    assert pipeline.process(scene.frame(0, 3, point)).status == "duplicate"
    assert pipeline.process(scene.frame(0, 6, point)).status == "ok"
    assert pipeline.process(scene.frame(0, 5, point)).status == "stale"
    counters = pipeline.counters
    assert (counters.duplicate_frames, counters.stale_frames, counters.dropped_frames) == (1, 1, 2)
    assert counters.frames == 6 + 2


def test_observation_from_both_cameras() -> None:
    """A marker seen by both cameras gives one observation at the right place with a tight covariance."""
    scene = TwoCameraScene(2)
    pipeline = learned_pipeline(scene)
    point = np.array([2.5, -0.3, 1.7])
    assert pipeline.process(scene.frame(0, 3, point)).observations == ()
    (observation,) = pipeline.process(scene.frame(1, 3, point)).observations
    assert observation.stamp_ns == 3 * PERIOD_NS and observation.camera_ids == ("a", "b")
    assert np.linalg.norm(observation.position - point) < 2e-3
    assert np.all(np.sqrt(np.diag(observation.covariance)) < 2e-3)


def test_occlusion_and_missing_frames_give_no_point_and_are_counted() -> None:
    """No 3D point when one camera sees no marker (occluded) or its frame never comes (dropped)."""
    scene = TwoCameraScene(3)
    pipeline = learned_pipeline(scene)
    point = np.array([2.0, 0.5, 2.0])
    pipeline.process(scene.frame(0, 3, point))
    assert pipeline.process(scene.frame(1, 3, None)).observations == ()
    assert pipeline.counters.occluded_groups == 1
    pipeline.process(scene.frame(0, 4, point))
    assert pipeline.process(scene.frame(1, 5, point)).observations == ()
    assert pipeline.counters.incomplete_groups == 1 and pipeline.counters.occluded_groups == 2
    assert pipeline.counters.observations == 0


def test_bad_frames_raise_clear_errors_and_are_counted() -> None:
    """An unknown camera raises CalibrationError; a wrong-size image raises FrameFormatError."""
    scene = TwoCameraScene(4)
    pipeline = learned_pipeline(scene)
    with pytest.raises(CalibrationError, match="no calibration for camera 'z'"):
        pipeline.process(
            Frame(camera_id="z", stamp_ns=0, seq=0, image=np.zeros((480, 640), np.uint8))
        )
    with pytest.raises(FrameFormatError, match=r"\(1024, 1280\).*expects \(480, 640\)"):
        pipeline.process(
            Frame(camera_id="a", stamp_ns=0, seq=9, image=np.zeros((1024, 1280), np.uint8))
        )
    assert pipeline.counters.bad_frames == 2


def serve(time_s: float) -> tuple[np.ndarray, np.ndarray]:
    """A ballistic shuttle from beyond the net towards the robot, launched at t = 0.1 s."""
    start, velocity = np.array([7.5, 0.4, 2.4]), np.array([-11.0, -0.6, 2.5])
    t = time_s - 0.1
    return start + velocity * t + 0.5 * GRAVITY * t * t, velocity + GRAVITY * t


def test_rig_frames_are_tracked_within_goal() -> None:
    """On the rig's rendered frames (noise, blur, a moving distractor, 5 % drops, a dark bar
    the shuttle flies behind) the 3D observation error is p50 <= 5 mm and every observation
    is within 5 mm of the truth: a partly hidden marker gives no point rather than a biased
    one; frames without a shuttle give no observation."""
    distractor = DistractorConfig(centre_px=(330.0, 220.0), amplitude_px=(60.0, 30.0), period_s=0.4)
    config = default_camera_set(distractor=distractor, drop_probability=0.05)
    renderers = renderers_for(config)
    cameras = [
        CameraModel.from_foxglove(
            r.camera.calibration_message(0), r.camera.frame_transform_message(0)
        )
        for r in renderers
    ]
    pipeline = TrackerPipeline(cameras)
    rng = np.random.default_rng(7)
    bar = (np.array([2.7, -1.5, 2.69]), np.array([2.7, 1.5, 2.69]), 0.08)
    truth: dict[int, np.ndarray | None] = {}
    errors, false = [], 0
    for index in range(140):
        for renderer in renderers:
            time_s = renderer.camera.mid_exposure_ns(index) * 1e-9
            position, velocity = serve(time_s)
            present = time_s >= 0.1 and position[0] > 0.5
            if not present:
                position, velocity = np.array([50.0, 0.0, -30.0]), np.zeros(3)
            rendered = renderer.render(index, position, velocity, [bar], rng)
            if rendered.dropped:
                continue
            truth[rendered.stamp_ns] = position if present else None
            frame = frame_from_raw_image(to_raw_image(rendered), seq=index)
            for observation in pipeline.process(frame).observations:
                expected = truth[observation.stamp_ns]
                if expected is None:
                    false += 1
                else:
                    errors.append(np.linalg.norm(observation.position - expected))
    errors_mm = 1e3 * np.array(errors)
    assert false == 0
    assert len(errors_mm) > 60, pipeline.counters
    assert np.median(errors_mm) <= 5.0 and errors_mm.max() <= 5.0, (
        np.median(errors_mm),
        errors_mm.max(),
    )
    counters = pipeline.counters
    assert counters.dropped_frames > 0 and counters.window_searches > 0
    assert counters.size_gated_groups > 0 and counters.occluded_groups > 0


def test_restarted_camera_is_followed() -> None:
    """A camera whose seq starts again from 0 with newer stamps is taken as restarted, not stale."""
    scene = TwoCameraScene(5)
    pipeline = learned_pipeline(scene)
    point = np.array([2.2, 0.0, 1.6])
    pipeline.process(scene.frame(0, 3, point))
    pipeline.process(scene.frame(1, 3, point))
    restarted = scene.frame(0, 4, point)
    restarted = Frame(camera_id="a", stamp_ns=restarted.stamp_ns, seq=0, image=restarted.image)
    assert pipeline.process(restarted).status == "ok"
    assert pipeline.process(restarted).status == "duplicate"
    assert pipeline.counters.sequence_restarts == 1
    (observation,) = pipeline.process(scene.frame(1, 4, point)).observations
    assert np.linalg.norm(observation.position - point) < 2e-3
