"""What makes a parsed message a valid one, beyond parsing.

Protobuf parses an empty payload as a default message of any type, and most truncations
of a real message (cut at a field boundary) as a shorter one. So every
:class:`~birdie.bus.pubsub.Subscriber` runs two checks after parsing, before a node sees
the message:

- :func:`structure`: the payload is the message's own encoding, with no field protobuf does
  not know (random bytes that happen to parse carry unknown tags) and no byte beyond the
  fields it holds (repeated or non-minimal encodings);
- :func:`content`: the checks of its type (:data:`CHECKS`): required fields present, sizes
  that match (a 7-joint command holds 7 positions), numbers finite, names that match the
  key they came on (a participant acknowledges on its own key), stamps not negative.

Each check returns None for a valid message or a short reason that names the field and
what is allowed; the reason carries no numbers of the message, so a subscriber logs it once
per key. Checks that need a node's state (a participant it knows, a tick in range) are the
``validate`` argument of the subscriber, in the node.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from typing import Any

from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.JointStates_pb2 import JointStates
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from google.protobuf.message import Message
from google.protobuf.unknown_fields import UnknownFieldSet

from birdie.bus.schemas.birdie_pb2 import (
    BallDetections,
    BallEstimate,
    BallObservation,
    Clock,
    DriverStatus,
    Episode,
    Heartbeat,
    HitEvent,
    Intercept,
    JointCommand,
    LockstepAck,
    Policy,
    RacketTruth,
    ServeOutcome,
    ServeStart,
    ShuttleTruth,
    WamLimits,
    WamReset,
)

#: Joints of the WAM, the length of every joint array on the bus.
WAM_DOF = 7
#: Bytes per pixel of the image encodings the rig and the tracker use.
BYTES_PER_PIXEL = {"mono8": 1, "8UC1": 1, "rgb8": 3, "bgr8": 3, "mono16": 2, "16UC1": 2}

Check = Callable[[str, Any], "str | None"]


def structure(message: Message, payload: bytes) -> str | None:
    """None when ``payload`` holds only fields of the message's type, each once."""
    if len(UnknownFieldSet(message)):
        return "fields unknown to the schema"
    if message.ByteSize() != len(payload):
        return "bytes beyond the message's fields"
    return None


def content(key: str, message: Message) -> str | None:
    """None when the message passes its type's checks (types without checks pass)."""
    check = CHECKS.get(type(message))
    return None if check is None else check(key, message)


def _finite(values: Iterable[float]) -> bool:
    return all(math.isfinite(v) for v in values)


def _vec(message: Message, field: str) -> str | None:
    if not message.HasField(field):
        return f"`{field}` is required"
    v = getattr(message, field)
    return None if _finite((v.x, v.y, v.z)) else f"`{field}` must be finite"


def _sized(values: Any, n: int, field: str, *, optional: bool = False) -> str | None:
    if optional and len(values) == 0:
        return None
    if len(values) != n:
        return f"`{field}` must hold {n} values" + (" or none" if optional else "")
    return None if _finite(values) else f"`{field}` must be finite"


def _stamp(stamp_ns: int, field: str = "stamp_ns") -> str | None:
    return f"`{field}` must be >= 0" if stamp_ns < 0 else None


def _last_part(key: str) -> str:
    return key.rsplit("/", 1)[-1]


def _first(*reasons: str | None) -> str | None:
    return next((r for r in reasons if r is not None), None)


def _clock(key: str, m: Clock) -> str | None:
    if m.period_ns <= 0:
        return "`period_ns` must be > 0"
    return _stamp(m.stamp_ns)


def _ack(key: str, m: LockstepAck) -> str | None:
    if m.participant != _last_part(key):
        return "`participant` must name the key's participant"
    return None


def _heartbeat(key: str, m: Heartbeat) -> str | None:
    if m.node != _last_part(key):
        return "`node` must name the key's node"
    return _first(_stamp(m.stamp_ns), None if m.state else "`state` is required")


def _joint_command(key: str, m: JointCommand) -> str | None:
    return _first(
        _stamp(m.stamp_ns),
        _sized(m.position, WAM_DOF, "position"),
        _sized(m.velocity, WAM_DOF, "velocity"),
        _sized(m.acceleration, WAM_DOF, "acceleration", optional=True),
    )


def _wam_limits(key: str, m: WamLimits) -> str | None:
    if not (math.isfinite(m.rate_hz) and m.rate_hz > 0):
        return "`rate_hz` must be > 0"
    if not (math.isfinite(m.watchdog_timeout_s) and m.watchdog_timeout_s > 0):
        return "`watchdog_timeout_s` must be > 0"
    return _first(
        _stamp(m.stamp_ns),
        *(_sized(getattr(m, f), WAM_DOF, f) for f in _LIMIT_FIELDS),
    )


_LIMIT_FIELDS = ("position_min", "position_max", "velocity", "acceleration", "jerk")


def _joint_states(key: str, m: JointStates) -> str | None:
    if not m.HasField("timestamp"):
        return "`timestamp` is required"
    if len(m.joints) != WAM_DOF:
        return f"`joints` must hold {WAM_DOF} joints"
    for j in m.joints:
        if not j.name or not _finite((j.position, j.velocity, j.effort)):
            return "every joint needs a `name` and finite values"
    return None


def _observation(key: str, m: BallObservation) -> str | None:
    return _first(
        _stamp(m.stamp_ns),
        _vec(m, "position"),
        _sized(m.covariance, 9, "covariance"),
        None if len(m.camera_ids) >= 2 else "`camera_ids` must name the two or more cameras",
        None
        if math.isfinite(m.reprojection_error_px)
        else "`reprojection_error_px` must be finite",
    )


def _detections(key: str, m: BallDetections) -> str | None:
    if m.camera_id != key.split("/")[-2]:
        return "`camera_id` must name the key's camera"
    for d in m.detections:
        if not _finite((d.u, d.v, d.area_px, d.circularity, d.score)):
            return "every detection must be finite"
    return _stamp(m.stamp_ns)


def _estimate(key: str, m: BallEstimate) -> str | None:
    return _first(
        _stamp(m.stamp_ns),
        _sized(m.mean, 6, "mean", optional=True),
        _sized(m.covariance, 36, "covariance", optional=True),
    )


def _intercept(key: str, m: Intercept) -> str | None:
    if not m.valid:
        return _first(
            _stamp(m.stamp_ns), None if m.reason else "an invalid Intercept needs a `reason`"
        )
    return _first(
        _stamp(m.stamp_ns),
        _vec(m, "position"),
        _vec(m, "velocity"),
        _sized(m.covariance, 36, "covariance"),
        None
        if _finite((m.x_hit, m.time_to_plane_s, m.time_variance_s2)) and m.time_to_plane_s >= 0
        else "`x_hit`, `time_to_plane_s` (>= 0) and `time_variance_s2` must be finite",
    )


def _raw_image(key: str, m: RawImage) -> str | None:
    bpp = BYTES_PER_PIXEL.get(m.encoding)
    if bpp is None:
        return f"`encoding` must be one of {sorted(BYTES_PER_PIXEL)}"
    if m.width <= 0 or m.height <= 0 or m.step < m.width * bpp:
        return "`width`, `height` must be > 0 and `step` >= width * bytes per pixel"
    if len(m.data) != m.step * m.height:
        return "`data` must hold `step` * `height` bytes"
    return None


def _calibration(key: str, m: CameraCalibration) -> str | None:
    if m.width <= 0 or m.height <= 0:
        return "`width` and `height` must be > 0"
    return _first(
        _sized(m.K, 9, "K"), _sized(m.P, 12, "P"), _sized(m.R, 9, "R", optional=True),
        None if _finite(m.D) else "`D` must be finite",
    )  # fmt: skip


def _transforms(key: str, m: FrameTransforms) -> str | None:
    for t in m.transforms:
        if not t.parent_frame_id or not t.child_frame_id:
            return "every transform needs `parent_frame_id` and `child_frame_id`"
        r, p = t.rotation, t.translation
        if not _finite((r.x, r.y, r.z, r.w, p.x, p.y, p.z)):
            return "every transform must be finite"
    return None


def _status(key: str, m: DriverStatus) -> str | None:
    return _first(_stamp(m.stamp_ns), None if m.node else "`node` is required")


def _episode(key: str, m: Episode) -> str | None:
    return _first(
        _stamp(m.stamp_ns),
        _sized(m.context, 6, "context"),
        None if m.theta and _finite(m.theta) else "`theta` must hold finite values",
        None if math.isfinite(m.reward) else "`reward` must be finite",
    )


def _policy(key: str, m: Policy) -> str | None:
    f = m.features
    if m.theta_dim == 0 or f.input_dim == 0 or f.n_features == 0:
        return "`theta_dim`, `features.input_dim` and `features.n_features` must be > 0"
    rows = f.n_features + (1 if f.append_bias else 0)
    return _first(
        _sized(f.weights, f.n_features * f.input_dim, "features.weights"),
        _sized(f.phases, f.n_features, "features.phases"),
        _sized(f.offset, f.input_dim, "features.offset"),
        _sized(f.scale, f.input_dim, "features.scale"),
        _sized(m.mean_weights, rows * m.theta_dim, "mean_weights"),
        _sized(m.covariance_cholesky, m.theta_dim * m.theta_dim, "covariance_cholesky"),
        _sized(m.theta_offset, m.theta_dim, "theta_offset", optional=True),
    )


def _optional_vec(message: Message, field: str) -> str | None:
    return _vec(message, field) if message.HasField(field) else None


def _shuttle(key: str, m: ShuttleTruth) -> str | None:
    return _first(_stamp(m.stamp_ns), _vec(m, "position"), _optional_vec(m, "velocity"))


def _racket(key: str, m: RacketTruth) -> str | None:
    return _first(
        _stamp(m.stamp_ns), _vec(m, "position"), _optional_vec(m, "velocity"),
        _sized(m.rotation, 9, "rotation", optional=True),
    )  # fmt: skip


def _hit(key: str, m: HitEvent) -> str | None:
    return _first(_stamp(m.stamp_ns), _vec(m, "position"))


def _serve_start(key: str, m: ServeStart) -> str | None:
    return _first(_stamp(m.stamp_ns), _optional_vec(m, "position"), _optional_vec(m, "velocity"))


def _outcome(key: str, m: ServeOutcome) -> str | None:
    if m.outcome == 0:
        return "`outcome` is required"
    return _first(
        _stamp(m.stamp_ns),
        _optional_vec(m, "plane_crossing"),
        None if math.isfinite(m.min_distance_m) else "`min_distance_m` must be finite",
    )


def _reset(key: str, m: WamReset) -> str | None:
    if not m.reason or not m.requester:
        return "`reason` and `requester` are required"
    return None if m.stamp_ns > 0 else "`stamp_ns` must be > 0 (the requester's wall clock)"


#: The checks of each message type (types not listed are checked for structure only).
CHECKS: dict[type[Message], Check] = {
    Clock: _clock,
    LockstepAck: _ack,
    Heartbeat: _heartbeat,
    JointCommand: _joint_command,
    JointStates: _joint_states,
    BallObservation: _observation,
    BallDetections: _detections,
    BallEstimate: _estimate,
    Intercept: _intercept,
    RawImage: _raw_image,
    CameraCalibration: _calibration,
    FrameTransforms: _transforms,
    DriverStatus: _status,
    Episode: _episode,
    Policy: _policy,
    ShuttleTruth: _shuttle,
    RacketTruth: _racket,
    HitEvent: _hit,
    ServeStart: _serve_start,
    ServeOutcome: _outcome,
    WamReset: _reset,
    WamLimits: _wam_limits,
}
