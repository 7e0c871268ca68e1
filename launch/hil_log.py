"""What ``birdie hil`` reads from logs: the input check, and the streams it compares.

:func:`check_hil_log` decides, before any process starts, whether a log can drive HIL: it
needs camera images of two or more cameras, each camera's CameraCalibration, and the TF
(``birdie rally --record-images`` writes all three). A complete file is judged from its
summary; a truncated one is read up to the break. :func:`read_streams` loads the tracker's
and the estimator's outputs of a log (the recorded run's, or the HIL run's) for the
regression (:mod:`birdie.launch.hil_regression`) and the frame accounting.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from mcap.reader import make_reader

from birdie.bus import keys
from birdie.bus.errors import ReplayError
from birdie.bus.mcap_read import McapContents, check_mcap, has_summary, iter_messages
from birdie.bus.schemas.birdie_pb2 import (
    BallDetections,
    BallObservation,
    DriverStatus,
    Intercept,
    ServeStart,
)
from birdie.launch.errors import LaunchError

_PREFIX = f"{keys.ROOT}/camera/"


class HilError(LaunchError):
    """A log that cannot drive HIL, or bad ``birdie hil`` options (one line, before start)."""


@dataclass(frozen=True, kw_only=True)
class HilInput:
    """What a log offers HIL: the cameras with images, and whether it was cut short."""

    cameras: tuple[str, ...]
    truncated: bool


def _camera_of(key: str, suffix: str) -> str | None:
    if key.startswith(_PREFIX) and key.endswith(suffix):
        return key[len(_PREFIX) : -len(suffix)] or None
    return None


def _topics(path: Path) -> tuple[set[str], bool]:
    """The keys with messages in the file, and whether it is truncated."""
    if has_summary(path):
        with path.open("rb") as handle:
            summary = make_reader(handle).get_summary()
        counts = summary.statistics.channel_message_counts if summary.statistics else {}
        return {c.topic for i, c in summary.channels.items() if counts.get(i, 1) > 0}, False
    topics: set[str] = set()
    for _, channel, _ in iter_messages(path):
        topics.add(channel.topic)
        images = {c for t in topics if (c := _camera_of(t, "/image"))}
        if (
            len(images) >= 2
            and keys.TF in topics
            and all(keys.camera_calibration(c) in topics for c in images)
        ):
            break
    return topics, True


def check_hil_log(path: str | Path) -> HilInput:
    """The cameras a log can replay into HIL; HilError naming what is missing otherwise."""
    try:
        file = check_mcap(path)
    except ReplayError as exc:
        raise HilError(str(exc)) from exc
    topics, truncated = _topics(file)
    cameras = tuple(sorted(c for t in topics if (c := _camera_of(t, "/image"))))
    hint = "record the rally with `birdie rally --record-images`"
    if not cameras:
        raise HilError(f"{file} has no camera images ({keys.CAMERA_IMAGES}): {hint}")
    if len(cameras) < 2:
        raise HilError(
            f"{file} has images of camera {cameras[0]} only: the tracker triangulates from "
            "two or more cameras"
        )
    missing = [c for c in cameras if keys.camera_calibration(c) not in topics]
    if missing:
        raise HilError(
            f"{file} has no CameraCalibration for camera(s) {', '.join(missing)} "
            f"({keys.CAMERA_CALIBRATIONS}): {hint}"
        )
    if keys.TF not in topics:
        raise HilError(f"{file} has no camera extrinsics ({keys.TF} FrameTransforms): {hint}")
    return HilInput(cameras=cameras, truncated=truncated)


@dataclass
class Streams:
    """The tracker's and estimator's outputs in one log, in log order.

    observations: BallObservation on ``birdie/tracker/ball``; intercepts: Intercept on
    ``birdie/estimator/intercept``; frames: (camera id, stamp [ns]) of each frame the tracker
    processed (its BallDetections); serve_stamps: ServeStart stamps [ns] (recorded rig runs);
    tracker_status: the last tracker DriverStatus; wam_status: every driver DriverStatus.
    """

    observations: list[BallObservation] = field(default_factory=list)
    intercepts: list[Intercept] = field(default_factory=list)
    frames: list[tuple[str, int]] = field(default_factory=list)
    serve_stamps: list[int] = field(default_factory=list)
    tracker_status: DriverStatus | None = None
    wam_status: list[DriverStatus] = field(default_factory=list)
    contents: McapContents = field(default_factory=McapContents)


def _wanted(key: str) -> bool:
    return key in (
        keys.TRACKER_BALL,
        keys.ESTIMATOR_INTERCEPT,
        keys.SIMRIG_TRUTH_SERVE,
        keys.TRACKER_STATUS,
        keys.WAM_STATUS,
    ) or (key.startswith(f"{keys.ROOT}/tracker/") and key.endswith("/detections"))


def read_streams(path: str | Path) -> Streams:
    """Load :class:`Streams` from a log (camera images are skipped unread)."""
    streams = Streams()
    file = check_mcap(path)
    for _, channel, message in iter_messages(file, streams.contents, _wanted):
        key = channel.topic
        if key == keys.TRACKER_BALL:
            streams.observations.append(BallObservation.FromString(message.data))
        elif key == keys.ESTIMATOR_INTERCEPT:
            streams.intercepts.append(Intercept.FromString(message.data))
        elif key.endswith("/detections"):
            detections = BallDetections.FromString(message.data)
            streams.frames.append((detections.camera_id, detections.stamp_ns))
        elif key == keys.SIMRIG_TRUTH_SERVE:
            streams.serve_stamps.append(ServeStart.FromString(message.data).stamp_ns)
        elif key == keys.TRACKER_STATUS:
            streams.tracker_status = DriverStatus.FromString(message.data)
        else:
            streams.wam_status.append(DriverStatus.FromString(message.data))
    return streams
