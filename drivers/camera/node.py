"""``birdie tracker``: the camera tracker driver node.

Subscribes every camera's ``RawImage`` (``birdie/camera/*/image``), the cameras'
``CameraCalibration`` and the ``FrameTransforms`` on ``birdie/tf`` (or, with the
``calibration`` parameter, takes both from a calibration file at start); runs
:class:`~birdie.drivers.camera.pipeline.TrackerPipeline` on each frame and publishes
``BallDetections`` per camera frame (``birdie/tracker/{id}/detections``), triangulated
``BallObservation`` (``birdie/tracker/ball``) and a ``DriverStatus``
(``birdie/tracker/status``). A frame's observations go out first; its ``BallDetections``
wait until no frame is queued (at most ``_MAX_HELD_DETECTIONS`` frames), so that a camera
pair's second frame is not held up by the first one's diagnostics.

Frames go from Zenoh's thread into a bounded :class:`QueueSource`: when the tracker falls
behind, the oldest frame is dropped and counted, never queued without bound. Bad input
(an image of the wrong size or encoding, a missing or malformed calibration, a camera that
stops) becomes a fault in the status message; the node keeps running.

Lockstep (``lockstep: true``): the node acknowledges tick T of the rig's clock once it has
taken every frame the rig published up to T, as counted per image key in the Clock
(``Clock.published``): Zenoh delivers each subscription on its own thread, so frames are
matched to ticks by sequence number, never by arrival order. A frame that never comes (lost,
or dropped by a full queue) holds the tick back at most ``lockstep_frame_wait_s``, then the
tick is acknowledged late and counted. Each acknowledgement carries the number of
observations published so far, for the estimator's side of the same rule.

Parameters: see :mod:`birdie.drivers.camera.node_config`.
"""

from __future__ import annotations

import argparse
import threading
import time
from collections import deque
from collections.abc import Mapping
from typing import Any

import zenoh
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage

from birdie.bus import keys
from birdie.bus.clock import LockstepParticipant, SeqWatermark, SimClock
from birdie.bus.frames import camera_frame
from birdie.bus.node import Node, NodeRuntime, add_node_arguments, node_options_from_args, run_node
from birdie.bus.pubsub import Publisher, Received
from birdie.bus.schemas.birdie_pb2 import (
    BallDetections,
    BallObservation,
    Counter,
    Detection2D,
    DriverState,
    DriverStatus,
)
from birdie.drivers.camera import compiled
from birdie.drivers.camera.calibration import CameraModel
from birdie.drivers.camera.calibration_file import check_cameras, load_calibration_file
from birdie.drivers.camera.errors import CameraError
from birdie.drivers.camera.node_config import TrackerNodeConfig
from birdie.drivers.camera.pipeline import FrameOutcome, TrackerPipeline
from birdie.drivers.camera.source import Frame, QueueSource, frame_from_raw_image
from birdie.drivers.camera.triangulate import Observation3D

#: Frames whose BallDetections may wait for the queue to empty (bounds the wait to ~10 ms).
_MAX_HELD_DETECTIONS = 4


def detections_message(outcome: FrameOutcome) -> BallDetections:
    """The ``BallDetections`` of one processed frame."""
    candidates = outcome.detections.candidates if outcome.detections is not None else ()
    return BallDetections(
        camera_id=outcome.camera_id,
        stamp_ns=outcome.stamp_ns,
        frame_seq=max(0, outcome.seq),
        detections=[
            Detection2D(u=c.u, v=c.v, area_px=c.area_px, circularity=c.circularity, score=c.score)
            for c in candidates
        ],
        processing_ns=float(outcome.processing_ns),
    )


def observation_message(observation: Observation3D, *, source_stamp_ns: int) -> BallObservation:
    """The ``BallObservation`` of a triangulated point; source_stamp_ns: frame arrival [ns]."""
    message = BallObservation(
        stamp_ns=observation.stamp_ns,
        covariance=observation.covariance.ravel().tolist(),
        reprojection_error_px=observation.reprojection_error_px,
        camera_ids=list(observation.camera_ids),
        source_stamp_ns=source_stamp_ns,
    )
    message.position.x, message.position.y, message.position.z = observation.position.tolist()
    return message


def _same_content(previous: Any, message: Any) -> bool:
    """Whether two calibration or transform messages agree apart from their timestamp."""
    if previous is None:
        return False
    stamped = [type(message)(), type(message)()]
    for copy, source in zip(stamped, (previous, message), strict=True):
        copy.CopyFrom(source)
        copy.ClearField("timestamp")
    return stamped[0].SerializeToString() == stamped[1].SerializeToString()


class TrackerNode(Node):
    """The camera tracker node (see the module docstring)."""

    def __init__(self, config: TrackerNodeConfig) -> None:
        self.config = config
        self.queue = QueueSource(capacity=config.queue_frames, on_drop=self._note_frame)
        self.pipeline: TrackerPipeline | None = None
        self._lock = threading.Lock()
        self._calibrations: dict[str, CameraCalibration] = {}
        self._transforms: dict[str, Any] = {}
        self._dirty = False
        self._faults: dict[str, tuple[str, float]] = {}
        self._last_frame: dict[str, float] = {}
        self._first_frame: float | None = None
        self._groups_seen = (0, 0)
        self.name = "tracker"
        self._ticks: deque[tuple[int, Mapping[str, int], float]] = deque()
        self._image_keys = {c: keys.camera_image(c) for c in config.cameras}
        self._frames_done = SeqWatermark(self._image_keys.values())
        self.counts = {
            "bad_images": 0,
            "unknown_camera_images": 0,
            "frames_without_calibration": 0,
            "calibration_errors": 0,
            "pipeline_errors": 0,
            "published_observations": 0,
            "lockstep_late_acks": 0,
        }
        self._frame_ids = {camera_frame(c): c for c in config.cameras}
        self._detections: list[FrameOutcome] = []

    # --- configure ---
    def configure(self, runtime: NodeRuntime) -> None:
        """Declare subscriptions and publishers; open the frame queue."""
        self.name = runtime.name
        compiled.warm_up()  # the detector's kernel, before the first frame needs it
        self.queue.open()
        self.detections_pub: dict[str, Publisher[BallDetections]] = {
            c: runtime.publisher(keys.tracker_detections(c), BallDetections)
            for c in self.config.cameras
        }
        self.ball_pub = runtime.publisher(
            keys.TRACKER_BALL, BallObservation, express=True, priority=zenoh.Priority.REAL_TIME
        )
        self.status_pub = runtime.publisher(keys.TRACKER_STATUS, DriverStatus)
        if self.config.calibration:
            self._load_calibration_file()
        else:
            runtime.subscriber(keys.CAMERA_CALIBRATIONS, CameraCalibration, self._on_calibration)
            runtime.subscriber(keys.TF, FrameTransforms, self._on_transforms)
        # Images and the rig's Clock are handled on Zenoh's network thread (direct), so a
        # Clock never overtakes the frames the rig published before it.
        runtime.subscriber(keys.CAMERA_IMAGES, RawImage, self._on_image, direct=True)
        runtime.add_counters(self.counters)
        self.participant = None
        if self.config.lockstep:
            session = runtime.session
            self.participant = runtime.close_later(
                LockstepParticipant(session, self.config.participant, outputs=[self.ball_pub])
            )
            runtime.close_later(SimClock(session, on_tick=self._on_tick, direct=True))

    def _load_calibration_file(self) -> None:
        """Take every camera's calibration from the file; CalibrationError (the node does
        not start) when it lacks a camera or calibrates another image size."""
        path, config = self.config.calibration, self.config
        loaded = load_calibration_file(path)
        check_cameras(path, loaded, config.cameras, config.image_size or None)
        with self._lock:
            for camera_id in config.cameras:
                self._calibrations[camera_id], self._transforms[camera_id] = loaded[camera_id]
            self._dirty = True

    def _on_calibration(self, received: Received[CameraCalibration]) -> None:
        camera_id = self._frame_ids.get(received.message.frame_id)
        if camera_id is None:
            return
        with self._lock:
            if not _same_content(self._calibrations.get(camera_id), received.message):
                self._calibrations[camera_id] = received.message
                self._dirty = True

    def _on_transforms(self, received: Received[FrameTransforms]) -> None:
        with self._lock:
            for transform in received.message.transforms:
                camera_id = self._frame_ids.get(transform.child_frame_id)
                if camera_id is None:
                    continue
                if not _same_content(self._transforms.get(camera_id), transform):
                    self._transforms[camera_id] = transform
                    self._dirty = True

    def _on_image(self, received: Received[RawImage]) -> None:
        camera_id = received.key.split("/")[2]
        if camera_id not in self.config.cameras:
            with self._lock:
                self.counts["unknown_camera_images"] += 1
            return
        try:
            frame = frame_from_raw_image(
                received.message,
                seq=received.seq,
                camera_id=camera_id,
                received_ns=received.recv_ns,
            )
        except CameraError as exc:
            with self._lock:
                self.counts["bad_images"] += 1
            self._fault(f"image {camera_id}", str(exc))
            return
        self.queue.put(frame)

    def _on_tick(self, clock: Any) -> None:
        frames = self._frames_done.relevant(clock.published)
        with self._lock:
            self._ticks.append((clock.tick, frames, time.monotonic()))
        # A tick with no frame to wait for is acknowledged at once, not after read's timeout.
        self.queue.wake()

    def _note_frame(self, frame: Frame) -> None:
        """A frame taken from the queue or dropped by it: it no longer holds a tick back."""
        if frame.seq >= 0:
            self._frames_done.note(self._image_keys[frame.camera_id], frame.seq)

    # --- run ---
    def run(self, runtime: NodeRuntime) -> None:
        """Process frames until stopped; publish status at ``status_hz``."""
        period = 1.0 / self.config.status_hz
        next_status = time.monotonic()
        while not runtime.stopping.is_set():
            frame = self.queue.read(0.01)
            if frame is not None:
                self._process(frame)
                self._note_frame(frame)
            if self._detections and (
                not len(self.queue) or len(self._detections) >= _MAX_HELD_DETECTIONS
            ):
                self._publish_detections()
            self._acknowledge()
            now = time.monotonic()
            if now >= next_status:
                self.status_pub.put(self.status_message())
                next_status = now + period
            runtime.loop_iterations += 1
        self._publish_detections()
        self.queue.close()

    def _process(self, frame: Frame) -> None:
        now = time.monotonic()
        self._last_frame[frame.camera_id] = now
        if self._first_frame is None:
            self._first_frame = now
        pipeline = self._current_pipeline()
        if pipeline is None:
            self.counts["frames_without_calibration"] += 1
            return
        try:
            outcome = pipeline.process(frame)
        except CameraError as exc:
            self.counts["pipeline_errors"] += 1
            self._fault(f"frame {frame.camera_id}", str(exc))
            return
        if outcome.status != "ok":
            return
        for observation in outcome.observations:
            message = observation_message(observation, source_stamp_ns=frame.received_ns)
            self.ball_pub.put(message, stamp_ns=observation.stamp_ns)
            self.counts["published_observations"] += 1
        self._detections.append(outcome)

    def _publish_detections(self) -> None:
        """Publish the BallDetections of the frames processed since the last call. They wait
        while frames are queued: the estimator waits for the observations, nobody for these."""
        pending, self._detections = self._detections, []
        for outcome in pending:
            self.detections_pub[outcome.camera_id].put(
                detections_message(outcome), stamp_ns=outcome.stamp_ns
            )

    def _current_pipeline(self) -> TrackerPipeline | None:
        with self._lock:
            if not self._dirty:
                return self.pipeline
            self._dirty = False
            pairs = {
                c: (self._calibrations[c], self._transforms[c])
                for c in self.config.cameras
                if c in self._calibrations and c in self._transforms
            }
        models = []
        for camera_id, (calibration, transform) in pairs.items():
            try:
                models.append(CameraModel.from_foxglove(calibration, transform))
            except CameraError as exc:
                self.counts["calibration_errors"] += 1
                self._fault(f"calibration {camera_id}", str(exc))
        if self.pipeline is None:
            if len(models) == len(self.config.cameras):
                self.pipeline = TrackerPipeline(models, config=self.config.pipeline)
        else:
            for model in models:
                self.pipeline.set_camera(model)
        return self.pipeline

    def _acknowledge(self) -> None:
        """Acknowledge the ticks whose frames are all taken (see the module docstring)."""
        if self.participant is None:
            return
        latest = None
        late: list[tuple[int, dict[str, int]]] = []
        now = time.monotonic()
        with self._lock:
            while self._ticks:
                tick, frames, arrived = self._ticks[0]
                if not self._frames_done.covers(frames):
                    if now - arrived <= self.config.lockstep_frame_wait_s:
                        break
                    self.counts["lockstep_late_acks"] += 1
                    late.append((tick, self._frames_done.missing(frames)))
                self._ticks.popleft()
                latest = tick
        for tick, missing in late:
            frames = ", ".join(f"{n} on {key}" for key, n in sorted(missing.items()))
            self._fault(
                "lockstep",
                f"tick {tick} acknowledged after {self.config.lockstep_frame_wait_s} s "
                f"without {frames}: frames lost on the way or dropped by a full queue",
            )
        if latest is not None:
            self.participant.ack(latest)

    # --- status ---
    def _fault(self, source: str, text: str) -> None:
        with self._lock:
            self._faults[source] = (text, time.monotonic())

    def counters(self) -> dict[str, int]:
        """Node and pipeline counters by name."""
        values = dict(self.counts)
        values["queue_received"] = self.queue.received
        values["queue_dropped"] = self.queue.dropped
        values["queue_pending"] = len(self.queue)
        if self.pipeline is not None:
            values.update(self.pipeline.counters.as_dict())
        return values

    def status_message(self) -> DriverStatus:
        """The tracker's current DriverStatus (the unpaired-groups check covers the groups
        closed since the previous call)."""
        now = time.monotonic()
        with self._lock:
            faults = [
                (when, f"{source}: {text}")
                for source, (text, when) in self._faults.items()
                if now - when <= self.config.fault_hold_s
            ]
            missing = [
                c
                for c in self.config.cameras
                if c not in self._calibrations or c not in self._transforms
            ]
        if self._first_frame is not None and now - self._first_frame > self.config.stale_after_s:
            for camera_id in self.config.cameras:
                silent = now - self._last_frame.get(camera_id, self._first_frame)
                if silent > self.config.stale_after_s:
                    faults.append((now, f"camera {camera_id}: no frame for {silent:.1f} s"))
        if self.pipeline is not None:
            counters = self.pipeline.counters
            groups = counters.groups - self._groups_seen[0]
            incomplete = counters.incomplete_groups - self._groups_seen[1]
            self._groups_seen = (counters.groups, counters.incomplete_groups)
            if groups >= 10 and incomplete > self.config.incomplete_fault_fraction * groups:
                faults.append(
                    (
                        now,
                        f"{incomplete} of {groups} frame groups missed a camera: cameras "
                        "unsynchronised beyond sync_tolerance_ms, or dropping frames",
                    )
                )
        faults.sort()
        if self.pipeline is None:
            state, summary = (
                DriverState.DRIVER_DISABLED,
                f"waiting for calibration and transform of cameras {missing}",
            )
        elif faults:
            state, summary = DriverState.DRIVER_FAULT, f"{len(faults)} fault(s); tracking continues"
        else:
            state, summary = DriverState.DRIVER_RUNNING, "tracking"
        return DriverStatus(
            stamp_ns=time.time_ns(),
            node=self.name,
            state=state,
            faults=[text for _, text in faults],
            counters=[
                Counter(name=k, value=max(0, int(v))) for k, v in sorted(self.counters().items())
            ],
            last_rejection_reason=faults[-1][1] if faults else "",
            message=summary,
        )


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The node's flags: name, parameters and Zenoh session."""
    add_node_arguments(parser, "tracker")


def run(args: argparse.Namespace) -> int:
    """Run the tracker node until SIGINT/SIGTERM."""
    options = node_options_from_args(args)
    return run_node(TrackerNode(TrackerNodeConfig.from_params(options.params)), options)
