"""The tracker's per-frame processing, without the bus: frames in, detections and 3D out.

:class:`TrackerPipeline` owns one :class:`~birdie.drivers.camera.detect.MarkerDetector`
per calibrated camera and an associator across them
(:mod:`birdie.drivers.camera.association`). Per frame it

* drops duplicates (the newest seq again) and stale frames (an older seq, not newer in
  time), counts the frames missing between two seqs as dropped, and takes a lower seq
  with a newer stamp as the camera (or its publisher) having restarted;
* searches a window around the projection of the predicted marker position while a
  3D track is recent (constant velocity from the last two observations), else the full
  frame;
* groups the camera's detections with the other cameras' by stamp and triangulates each
  closed group, choosing among candidates and gating on the reprojection error;
  a camera whose frame never came, or that saw no candidate (occlusion), leaves too few
  views and the group yields no 3D point; each such case is counted.

The tracker node wraps this class: it feeds decoded frames in, publishes what comes out
and turns the raised errors and the counters into status messages.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field, fields

from birdie.drivers.camera.association import (
    FrameSynchronizer,
    InterpolatingAssociator,
    SyncGroup,
)
from birdie.drivers.camera.calibration import CameraModel
from birdie.drivers.camera.detect import (
    DetectionResult,
    DetectorConfig,
    MarkerDetector,
    SearchWindow,
)
from birdie.drivers.camera.errors import CalibrationError, CameraConfigError, FrameFormatError
from birdie.drivers.camera.source import Frame
from birdie.drivers.camera.triangulate import Observation3D, TriangulationConfig, triangulate_best


@dataclass(frozen=True, kw_only=True)
class PipelineConfig:
    """Tracker pipeline settings.

    detector, triangulation: settings of the stages.
    sync_tolerance_ns: largest stamp difference of frames triangulated together [ns], >= 0.
    max_wait_ns: a group waits at most this long (in stamps) for missing cameras [ns].
    search_window_px: half size of the predicted search window [px], >= 4; 0 disables it.
    track_timeout_ns: a track older than this gives no search window [ns], > 0.
    association: "nearest" (synchronised cameras: frames within sync_tolerance_ns) or
        "interpolate" (free-running cameras: the other cameras' candidates interpolated to
        each frame of the first camera, at up to one frame period of extra latency).
    interpolation_max_px: largest motion of a candidate between two frames for
        interpolation [px], > 0.
    """

    detector: DetectorConfig = field(default_factory=DetectorConfig)
    triangulation: TriangulationConfig = field(default_factory=TriangulationConfig)
    sync_tolerance_ns: int = 1_000_000
    max_wait_ns: int = 20_000_000
    search_window_px: int = 40
    track_timeout_ns: int = 30_000_000
    association: str = "nearest"
    interpolation_max_px: float = 40.0

    def __post_init__(self) -> None:
        if self.sync_tolerance_ns < 0 or self.max_wait_ns <= self.sync_tolerance_ns:
            raise CameraConfigError(
                f"PipelineConfig needs sync_tolerance_ns >= 0 and max_wait_ns > sync_tolerance_ns, "
                f"got {self.sync_tolerance_ns} and {self.max_wait_ns}"
            )
        if self.search_window_px != 0 and self.search_window_px < 4:
            raise CameraConfigError(
                f"PipelineConfig.search_window_px = {self.search_window_px} must be 0 (off) or >= 4"
            )
        if self.association not in ("nearest", "interpolate"):
            raise CameraConfigError(
                f"PipelineConfig.association = {self.association!r} must be 'nearest' or 'interpolate'"
            )
        if self.interpolation_max_px <= 0:
            raise CameraConfigError(
                f"PipelineConfig.interpolation_max_px = {self.interpolation_max_px} must be > 0"
            )
        if self.track_timeout_ns <= 0:
            raise CameraConfigError(
                f"PipelineConfig.track_timeout_ns = {self.track_timeout_ns} must be > 0"
            )


@dataclass
class PipelineCounters:
    """What the pipeline did, for the node's status message (all counts since start)."""

    frames: int = 0
    duplicate_frames: int = 0
    stale_frames: int = 0
    sequence_restarts: int = 0
    dropped_frames: int = 0
    bad_frames: int = 0
    learning_frames: int = 0
    overflow_frames: int = 0
    window_searches: int = 0
    frames_with_candidates: int = 0
    groups: int = 0
    incomplete_groups: int = 0
    occluded_groups: int = 0
    gated_groups: int = 0
    size_gated_groups: int = 0
    observations: int = 0

    def as_dict(self) -> dict[str, int]:
        """Counter name -> value."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass(frozen=True)
class FrameOutcome:
    """The result of one frame.

    status: "ok", "duplicate" or "stale" (the frame was ignored).
    detections: the camera's candidates (None when ignored).
    observations: 3D observations of the groups this frame closed, oldest first.
    processing_ns: time spent on the frame [ns].
    """

    camera_id: str
    seq: int
    stamp_ns: int
    status: str
    detections: DetectionResult | None
    observations: tuple[Observation3D, ...]
    processing_ns: int


class TrackerPipeline:
    """Per-frame marker tracking over several calibrated cameras.

    cameras: the calibrated cameras (distinct ids, >= the triangulation's min_views).
    """

    def __init__(
        self, cameras: Sequence[CameraModel], *, config: PipelineConfig | None = None
    ) -> None:
        self.config = config or PipelineConfig()
        ids = [camera.camera_id for camera in cameras]
        if len(set(ids)) != len(ids) or len(ids) < self.config.triangulation.min_views:
            raise CameraConfigError(
                f"TrackerPipeline needs >= {self.config.triangulation.min_views} cameras with "
                f"distinct ids, got {ids}"
            )
        self.cameras: dict[str, CameraModel] = {camera.camera_id: camera for camera in cameras}
        self._detectors = {
            camera.camera_id: MarkerDetector(
                width=camera.width, height=camera.height, config=self.config.detector
            )
            for camera in cameras
        }
        config = self.config
        if config.association == "interpolate":
            self._sync: FrameSynchronizer[DetectionResult] | InterpolatingAssociator = (
                InterpolatingAssociator(
                    ids,
                    reference=ids[0],
                    tolerance_ns=config.sync_tolerance_ns,
                    max_wait_ns=config.max_wait_ns,
                    max_pair_px=config.interpolation_max_px,
                    max_pairs=config.triangulation.max_candidates_per_camera,
                )
            )
        else:
            self._sync = FrameSynchronizer(
                ids, tolerance_ns=config.sync_tolerance_ns, max_wait_ns=config.max_wait_ns
            )
        self._last: dict[str, tuple[int, int]] = {}
        self._track: list[Observation3D] = []
        self.counters = PipelineCounters()

    def set_camera(self, camera: CameraModel) -> None:
        """Replace a camera's calibration; a new image size restarts its detector."""
        if camera.camera_id not in self.cameras:
            raise CalibrationError(
                f"camera {camera.camera_id!r} is not part of this pipeline; cameras: {sorted(self.cameras)}"
            )
        previous = self.cameras[camera.camera_id]
        if (previous.width, previous.height) != (camera.width, camera.height):
            self._detectors[camera.camera_id] = MarkerDetector(
                width=camera.width, height=camera.height, config=self.config.detector
            )
        self.cameras[camera.camera_id] = camera

    def process(self, frame: Frame) -> FrameOutcome:
        """Process one frame of any camera.

        Raises CalibrationError for an unknown camera and FrameFormatError for an image
        that does not match the camera's calibration (both counted as bad frames).
        """
        start = time.perf_counter_ns()
        counters = self.counters
        camera = self.cameras.get(frame.camera_id)
        if camera is None:
            counters.bad_frames += 1
            raise CalibrationError(
                f"no calibration for camera {frame.camera_id!r}; calibrated: {sorted(self.cameras)}"
            )
        try:
            camera.check_image(frame.image)
        except FrameFormatError:
            counters.bad_frames += 1
            raise
        last = self._last.get(frame.camera_id)
        if last is not None and frame.seq <= last[0]:
            if frame.stamp_ns > last[1]:
                counters.sequence_restarts += 1
            else:
                if frame.seq == last[0]:
                    counters.duplicate_frames += 1
                else:
                    counters.stale_frames += 1
                status = "duplicate" if frame.seq == last[0] else "stale"
                elapsed = time.perf_counter_ns() - start
                return FrameOutcome(
                    frame.camera_id, frame.seq, frame.stamp_ns, status, None, (), elapsed
                )
        elif last is not None:
            counters.dropped_frames += frame.seq - last[0] - 1
        self._last[frame.camera_id] = (frame.seq, frame.stamp_ns)
        counters.frames += 1

        window = self._search_window(camera, frame.stamp_ns)
        detections = self._detectors[frame.camera_id].detect(frame.image, window)
        if detections.mode == "learning":
            counters.learning_frames += 1
        elif detections.mode == "overflow":
            counters.overflow_frames += 1
        elif detections.mode == "window":
            counters.window_searches += 1
        if detections.candidates:
            counters.frames_with_candidates += 1
        closed = self._sync.add(frame.camera_id, frame.stamp_ns, detections)
        observations = self._triangulate(closed)
        return FrameOutcome(
            frame.camera_id,
            frame.seq,
            frame.stamp_ns,
            "ok",
            detections,
            observations,
            time.perf_counter_ns() - start,
        )

    def flush(self) -> tuple[Observation3D, ...]:
        """Triangulate the groups still waiting for cameras (end of a stream)."""
        return self._triangulate(self._sync.flush())

    def _triangulate(self, groups: list[SyncGroup[DetectionResult]]) -> tuple[Observation3D, ...]:
        counters = self.counters
        observations = []
        for group in groups:
            counters.groups += 1
            if not group.complete:
                counters.incomplete_groups += 1
            if any(result.mode == "learning" for result in group.items.values()):
                continue
            stamp = sum(group.stamps.values()) // len(group.stamps)
            views = {
                camera_id: (self.cameras[camera_id], result.candidates)
                for camera_id, result in group.items.items()
            }
            best = triangulate_best(views, stamp_ns=stamp, config=self.config.triangulation)
            if best.observation is None:
                if best.reason == "too_few_views":
                    counters.occluded_groups += 1
                elif best.reason == "size":
                    counters.size_gated_groups += 1
                else:
                    counters.gated_groups += 1
                continue
            counters.observations += 1
            observations.append(best.observation)
            self._track = [*self._track[-1:], best.observation]
        return tuple(observations)

    def _search_window(self, camera: CameraModel, stamp_ns: int) -> SearchWindow | None:
        half = self.config.search_window_px
        if half == 0 or not self._track:
            return None
        last = self._track[-1]
        age = stamp_ns - last.stamp_ns
        if not 0 <= age <= self.config.track_timeout_ns:
            return None
        x, y, z = last.position.tolist()
        if len(self._track) == 2:
            previous = self._track[0]
            span = last.stamp_ns - previous.stamp_ns
            if 0 < span <= self.config.track_timeout_ns:
                ratio = age / span
                x0, y0, z0 = previous.position.tolist()
                x, y, z = x + (x - x0) * ratio, y + (y - y0) * ratio, z + (z - z0) * ratio
        if camera.camera_point(x, y, z)[2] < self.config.triangulation.min_depth_m:
            return None
        u, v, _ = camera.project_point(x, y, z)
        return SearchWindow(u, v, float(half), float(half))
