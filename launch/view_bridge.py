"""The bus as Foxglove channels: every key one channel, with the protobuf schema birdie has
for its encoding, plus the 3D scene drawn by :class:`~birdie.launch.view_scene.SceneBuilder`.

Samples arrive on Zenoh's thread, where the handler only copies the payload into a bounded
queue (the oldest is dropped and counted when it is full): a slow WebSocket client or a busy
server never holds a publisher back. Images (``foxglove.RawImage`` and
``foxglove.CompressedImage`` encodings) are thinned there, per key, to ``image_hz``, before
their payload is copied. One worker thread serves the queue, in order, to channels it
creates on a key's first sample: the schema and the encoding come from the same
:mod:`birdie.bus.codec` lookup the recorder uses (:func:`codec.type_from_encoding` and
:func:`codec.file_descriptor_set`), so a live view and a log show the same types. A key whose
encoding names no protobuf type birdie knows is not served, and is reported.

The scene inputs are kept as the newest raw sample per key and decoded only when the scene
is drawn (``scene_hz``, and only while a client is subscribed to a scene channel), so a
500 Hz joint-state stream costs a decode per frame drawn, not per sample.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import NamedTuple

import foxglove
import zenoh
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.JointStates_pb2 import JointStates
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

from birdie.bus import codec, keys
from birdie.bus.errors import BusError, DecodeError
from birdie.bus.joint_states import from_joint_states
from birdie.bus.schemas.birdie_pb2 import BallEstimate, Intercept, ShuttleTruth
from birdie.launch.errors import LaunchError
from birdie.launch.view_scene import SceneBuilder, SceneConfig

log = logging.getLogger("birdie.view")

#: Foxglove topics of what the view draws itself (not bus keys: nothing is published on Zenoh).
SCENE_TOPIC = "view/scene"
TF_TOPIC = "view/tf"
#: How often the worker serves what was queued [s]: batches samples instead of waking per
#: sample (a wake-up per 500 Hz joint state costs more than serving it).
POLL_S = 0.005
IMAGE_ENCODINGS = frozenset(codec.encoding_for(t) for t in (RawImage, CompressedImage))
_CALIBRATION = zenoh.KeyExpr(keys.CAMERA_CALIBRATIONS)
#: Keys whose newest sample the scene is drawn from, and their types.
_SCENE_INPUTS = {
    keys.WAM_STATE: JointStates,
    keys.ESTIMATOR_BALL: BallEstimate,
    keys.ESTIMATOR_INTERCEPT: Intercept,
    keys.SIMRIG_TRUTH_SHUTTLE: ShuttleTruth,
}


class ViewError(LaunchError):
    """``birdie view`` was configured with invalid values."""


@dataclass(frozen=True, kw_only=True)
class ViewConfig:
    """What the view serves and how often.

    keyexprs: key expressions served (each key one channel).
    image_hz: images served per second per camera key, > 0 (full rate is ≈ 123 MB/s).
    scene_hz: scene and arm TF updates per second, > 0.
    static_period_s: how often the hitting plane, keep-out zones and frusta are re-sent [s]
        (a client that joins late gets them within this period).
    queue: samples buffered between Zenoh and the server before the oldest is dropped.
    scene: what the scene draws.
    """

    keyexprs: tuple[str, ...] = (keys.ALL,)
    image_hz: float = 10.0
    scene_hz: float = 30.0
    static_period_s: float = 1.0
    queue: int = 4096
    scene: SceneConfig = field(default_factory=SceneConfig)

    def __post_init__(self) -> None:
        for name in ("image_hz", "scene_hz", "static_period_s"):
            value = getattr(self, name)
            if not value > 0:
                raise ViewError(f"`{name}` must be > 0, got {value}")
        if self.queue < 1:
            raise ViewError(f"`queue` must be >= 1 sample, got {self.queue}")
        if not self.keyexprs:
            raise ViewError("give at least one key expression to serve")
        for expr in self.keyexprs:
            try:
                zenoh.KeyExpr(expr)
            except zenoh.ZError as exc:
                raise ViewError(f"{expr!r} is not a valid key expression: {exc}") from exc


class _Sample(NamedTuple):
    key: str
    encoding: str
    payload: bytes
    stamp_ns: int
    recv_ns: int


class _Route(NamedTuple):
    """Where a key's samples go: its channel, and its role for the scene ("" for none)."""

    channel: foxglove.Channel
    role: str


class BusBridge:
    """Serves bus samples and the scene on a Foxglove context until :meth:`close`.

    session: an open Zenoh session; context: the Foxglove context the server serves.
    """

    def __init__(
        self, session: zenoh.Session, context: foxglove.Context, config: ViewConfig
    ) -> None:
        self.config = config
        self._context = context
        self._queue: deque[_Sample] = deque(maxlen=config.queue)
        self._stop = threading.Event()
        self._image_period_s = 1.0 / config.image_hz
        self._image_due: dict[str, float] = {}
        self._channels: dict[tuple[str, str], _Route | None] = {}
        self._latest: dict[str, _Sample] = {}
        self.scene = SceneBuilder(config.scene)
        #: Counters: samples received, served, images thinned, dropped from a full queue,
        #: scene inputs that did not decode; per key, how many were served.
        self.received = self.thinned = self.dropped = self.bad_inputs = 0
        self.served: dict[str, int] = {}
        self.unknown_types: dict[str, str] = {}
        self._scene_channel = self._make_channel(SCENE_TOPIC, SceneUpdate)
        self._tf_channel = self._make_channel(TF_TOPIC, FrameTransforms)
        self._worker = threading.Thread(target=self._run, name="view-bridge", daemon=True)
        self._worker.start()
        self._subscribers = [
            session.declare_subscriber(expr, zenoh.handlers.Callback(self._on_sample))
            for expr in config.keyexprs
        ]

    def _make_channel(self, topic: str, message_type: type) -> foxglove.Channel:
        schema = foxglove.Schema(
            name=codec.type_name(message_type),
            encoding="protobuf",
            data=codec.file_descriptor_set(message_type),
        )
        return foxglove.Channel(
            topic, schema=schema, message_encoding="protobuf", context=self._context
        )

    def _on_sample(self, sample: zenoh.Sample) -> None:
        """On Zenoh's thread: thin images, copy the payload, queue it (never blocks)."""
        self.received += 1
        key = str(sample.key_expr)
        encoding = str(sample.encoding)
        recv_ns = time.time_ns()
        if encoding in IMAGE_ENCODINGS:
            now = time.monotonic()
            if now < self._image_due.get(key, 0.0):
                self.thinned += 1
                return
            self._image_due[key] = now + self._image_period_s
        attachment = sample.attachment
        stamp = codec.unpack_attachment(attachment.to_bytes() if attachment is not None else None)
        if len(self._queue) == self._queue.maxlen:
            self.dropped += 1
        self._queue.append(
            _Sample(
                key,
                encoding,
                sample.payload.to_bytes(),
                stamp.stamp_ns if stamp else recv_ns,
                recv_ns,
            )
        )

    def _channel(self, key: str, encoding: str) -> _Route | None:
        route = self._channels.get((key, encoding), False)
        if route is not False:
            return route
        message_type = codec.type_from_encoding(encoding)
        if message_type is None:
            self.unknown_types[key] = encoding
            log.warning(
                "not serving %s: encoding %r names no protobuf type birdie knows", key, encoding
            )
            route = None
        else:
            if key in _SCENE_INPUTS:
                role = "scene"
            elif key == keys.TF:
                role = "tf"
            elif _CALIBRATION.intersects(zenoh.KeyExpr(key)):
                role = "calibration"
            else:
                role = ""
            route = _Route(self._make_channel(key, message_type), role)
        self._channels[(key, encoding)] = route
        return route

    def _serve(self, item: _Sample) -> None:
        route = self._channel(item.key, item.encoding)
        if route is None:
            return
        route.channel.log(item.payload, log_time=item.recv_ns)
        self.served[item.key] = self.served.get(item.key, 0) + 1
        if route.role == "scene":
            self._latest[item.key] = item
        elif route.role == "tf":
            message = self._decode(item, FrameTransforms)
            if message is not None:
                self.scene.set_transforms(message)
        elif route.role == "calibration":
            message = self._decode(item, CameraCalibration)
            if message is not None:
                self.scene.set_calibration(message)

    def _decode(self, item: _Sample, message_type: type):
        try:
            return codec.decode(item.key, item.encoding, item.payload, message_type)
        except DecodeError as exc:
            self.bad_inputs += 1
            log.warning("scene input dropped: %s", exc)
            return None

    def _draw(self, with_static: bool) -> None:
        """Decode the newest scene inputs and log the scene and the arm's TF."""
        latest, self._latest = self._latest, {}
        stamp_ns = time.time_ns()
        for key, item in latest.items():
            message = self._decode(item, _SCENE_INPUTS[key])
            if message is None:
                continue
            if key == keys.WAM_STATE:
                try:
                    self.scene.set_joints(from_joint_states(message).position)
                except BusError as exc:
                    self.bad_inputs += 1
                    log.warning("scene input dropped: %s: %s", key, exc)
                    continue
                stamp_ns = item.stamp_ns
            elif key == keys.ESTIMATOR_BALL:
                self.scene.estimate = message
            elif key == keys.ESTIMATOR_INTERCEPT:
                self.scene.intercept = message
            else:
                self.scene.truth = message
        now = time.time_ns()
        if self._scene_channel.has_sinks():
            self._scene_channel.log(self.scene.dynamic(stamp_ns).SerializeToString(), log_time=now)
            if with_static:
                self._scene_channel.log(
                    self.scene.static(stamp_ns).SerializeToString(), log_time=now
                )
        if self._tf_channel.has_sinks():
            self._tf_channel.log(self.scene.transforms(stamp_ns).SerializeToString(), log_time=now)

    def _run(self) -> None:
        scene_period = 1.0 / self.config.scene_hz
        next_scene = next_static = time.monotonic()
        while not self._stop.wait(POLL_S):
            while self._queue:
                self._serve(self._queue.popleft())
            now = time.monotonic()
            if now >= next_scene:
                with_static = now >= next_static
                self._draw(with_static)
                next_scene = max(next_scene + scene_period, now)
                if with_static:
                    next_static = now + self.config.static_period_s

    def close(self) -> None:
        """Undeclare the subscribers and stop the worker (what is queued is dropped)."""
        for subscriber in self._subscribers:
            subscriber.undeclare()
        self._stop.set()
        self._worker.join(timeout=5.0)
        routes = [r.channel for r in self._channels.values() if r is not None]
        for channel in [*routes, self._scene_channel, self._tf_channel]:
            channel.close()
