"""The rig on the bus: one control tick = apply the latest command, step, publish what is due.

:class:`BusRig` wraps the in-process :class:`~birdie.simrig.rig.Rig` and the camera
renderers and knows nothing of pacing: the node calls :meth:`BusRig.advance` against the
wall clock (real time) or after the lockstep barrier released the previous tick. Everything
a tick publishes is stamped at or before the tick's end (``epoch_ns + tick · period``), and
the tick's :class:`~birdie.bus.schemas.birdie_pb2.Clock` goes out last, on a publisher with
the same priority and batching as the images, so a participant that has seen Clock(k) has
seen everything stamped up to tick k.

Per tick (period ``rig.control_period``, 2 ms by default): the raw joint readings
(foxglove.JointStates: position, velocity, servo torque; express, REAL_TIME priority as a
control path, so they never queue behind the tick's Clock). Per camera frame (camera clock,
stamped at mid-exposure, the shuttle's state moved back from the tick's end to that
instant along its velocity): a mono8 RawImage. At ``truth_hz``: ShuttleTruth and
RacketTruth. When they happen: ServeStart, HitEvent, ServeOutcome. At ``scene_hz``: the
dynamic SceneUpdate. Every ``latch_period_s`` of sim time: calibrations, FrameTransforms,
the static scene.

Commands (birdie.JointCommand, position and velocity (7,)) arrive on Zenoh's thread into a
one-slot mailbox; a tick applies the newest one. The rig refuses a malformed, non-finite or
out-of-range command before anything moves (RigCommandError): it is counted, its reason kept
for the status, and the tick holds the last good command instead; nothing of it is integrated.

Serves: the arm starts at home with no shuttle in flight (the rig is reset with the
shuttle lying on the floor under the machine); the first serve is launched at
``first_serve_s``, then one every ``serve_interval_s`` (a serve still in flight delays the
next until it lands). Only a shuttle in flight is drawn by the cameras and in the scene.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

import numpy as np
import zenoh
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.JointStates_pb2 import JointStates
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

from birdie.bus import keys
from birdie.bus.joint_states import to_joint_states
from birdie.bus.pubsub import Publisher
from birdie.bus.schemas.birdie_pb2 import (
    Clock,
    HitEvent,
    RacketTruth,
    ServeOutcome,
    ServeStart,
    ShuttleTruth,
)
from birdie.bus.schemas.birdie_pb2 import JointCommand as JointCommandMsg
from birdie.simrig import scene_update, truth_messages
from birdie.simrig.errors import RigCommandError
from birdie.simrig.node_config import SimRigNodeConfig
from birdie.simrig.render import renderers_for, to_raw_image
from birdie.simrig.rig import Observation, Rig, ServoCommand
from birdie.simrig.serve import Serve

PublisherFactory = Callable[..., Publisher[Any]]


def _period_ns(hz: float) -> int:
    return round(1e9 / hz)


class BusRig:
    """The rig's physics, cameras and publishers for one run.

    config: node settings; make_publisher: ``NodeRuntime.publisher``-like factory
    ``(key, type, **kwargs) -> Publisher``; epoch_ns: node-clock stamp of rig time 0 [ns]
    (wall time at start in real time, 0 in lockstep).
    """

    def __init__(
        self, config: SimRigNodeConfig, make_publisher: PublisherFactory, epoch_ns: int
    ) -> None:
        self.config = config
        self.epoch_ns = int(epoch_ns)
        self.period_ns = config.period_ns
        self.rig = Rig(config.rig)
        machine = config.rig.serve.launch_position
        parked = Serve(position=(machine[0], machine[1], 0.0), velocity=(0.0, 0.0, 0.0), aim=(0, 0))
        observation = self.rig.reset(parked)
        self.renderers = renderers_for(config.cameras) if config.cameras is not None else ()
        self._frame_rngs = [
            np.random.default_rng((config.rig.seed, 7, index))
            for index in range(len(self.renderers))
        ]
        self._next_frame = [0] * len(self.renderers)
        self._absent = [
            r.camera.position_world - r.camera.rotation_world_camera[:, 2] for r in self.renderers
        ]
        self.tick = 0
        self._command = ServoCommand.hold(observation.position)
        self._mailbox: JointCommandMsg | None = None
        self._lock = threading.Lock()
        self._command_arrived = threading.Condition(self._lock)
        self.latest_command_stamp_ns = -1
        self.last_rejection = ""
        self.serve_id = -1
        self.in_flight = False
        self._hits_sent = 0
        self._launch_ns = round(config.first_serve_s * 1e9)
        self._launched_ns = 0
        self.finished = False
        self._static_stamp_ns: int | None = None
        self.counts = {
            "ticks": 0,
            "commands_received": 0,
            "commands_applied": 0,
            "commands_rejected": 0,
            "commands_superseded": 0,
            "frames_published": 0,
            "frames_dropped": 0,
            "serves_launched": 0,
            "serves_delayed": 0,
            "serves_landed": 0,
            "hits": 0,
        }
        self._schedule = {
            "truth": (_period_ns(config.truth_hz), 0),
            "scene": (_period_ns(config.scene_hz) if config.scene_hz > 0 else 0, 0),
            "latch": (round(config.latch_period_s * 1e9), 0),
        }
        data = {"drop": not config.lockstep}
        control = {"express": True, "priority": zenoh.Priority.REAL_TIME}
        self.state_pub = make_publisher(keys.SIMRIG_WAM_STATE, JointStates, **data, **control)
        self.clock_pub = make_publisher(keys.SIMRIG_CLOCK, Clock)
        self.image_pubs = [
            make_publisher(keys.camera_image(r.camera.camera_id), RawImage, **data)
            for r in self.renderers
        ]
        self.calibration_pubs = [
            make_publisher(keys.camera_calibration(r.camera.camera_id), CameraCalibration)
            for r in self.renderers
        ]
        self.tf_pub = make_publisher(keys.TF, FrameTransforms)
        self.scene_pub = make_publisher(keys.SIMRIG_SCENE, SceneUpdate)
        self.shuttle_pub = make_publisher(keys.SIMRIG_TRUTH_SHUTTLE, ShuttleTruth)
        self.racket_pub = make_publisher(keys.SIMRIG_TRUTH_RACKET, RacketTruth)
        self.hit_pub = make_publisher(keys.SIMRIG_TRUTH_HIT, HitEvent)
        self.serve_pub = make_publisher(keys.SIMRIG_TRUTH_SERVE, ServeStart)
        self.outcome_pub = make_publisher(keys.SIMRIG_TRUTH_OUTCOME, ServeOutcome)

    # --- time ---
    @property
    def tick_ns(self) -> int:
        """Rig time of the current tick's end [ns] (without the epoch)."""
        return self.tick * self.period_ns

    @property
    def stamp_ns(self) -> int:
        """Node-clock stamp of the current tick [ns]."""
        return self.epoch_ns + self.tick_ns

    def shift_epoch(self, delta_ns: int) -> None:
        """Move the node-clock stamps of rig time forward by ``delta_ns`` (real-time resync)."""
        self.epoch_ns += int(delta_ns)

    # --- commands ---
    def offer_command(self, message: JointCommandMsg) -> None:
        """Post a received command (any thread); the next tick applies the newest one."""
        with self._lock:
            if self._mailbox is not None:
                self.counts["commands_superseded"] += 1
            self._mailbox = message
            self.counts["commands_received"] += 1
            self.latest_command_stamp_ns = max(self.latest_command_stamp_ns, message.stamp_ns)
            self._command_arrived.notify_all()

    def wait_for_command(self, stamp_ns: int, timeout: float) -> bool:
        """Wait until a command stamped >= ``stamp_ns`` [ns] has arrived, up to ``timeout`` [s]."""
        with self._command_arrived:
            return self._command_arrived.wait_for(
                lambda: self.latest_command_stamp_ns >= stamp_ns, timeout
            )

    def _step(self) -> Observation:
        with self._lock:
            message, self._mailbox = self._mailbox, None
        if message is None:
            return self.rig.step(self._command)
        candidate = ServoCommand(
            np.array(message.position, dtype=float), np.array(message.velocity, dtype=float)
        )
        try:
            observation = self.rig.step(candidate)
        except RigCommandError as error:
            self.counts["commands_rejected"] += 1
            self.last_rejection = str(error)
            return self.rig.step(self._command)
        self._command = candidate
        self.counts["commands_applied"] += 1
        return observation

    # --- publishing ---
    def publish_static(self) -> None:
        """Calibrations, camera transforms and the static scene, all stamped with the epoch
        of their first sending (identical bytes every time, so a consumer sees no change
        when they are re-sent, even after a real-time re-anchoring)."""
        if self._static_stamp_ns is None:
            self._static_stamp_ns = self.epoch_ns
        stamp = self._static_stamp_ns
        for renderer, pub in zip(self.renderers, self.calibration_pubs, strict=True):
            pub.put(renderer.camera.calibration_message(stamp), stamp_ns=stamp)
        if self.renderers:
            transforms = [r.camera.frame_transform_message(stamp) for r in self.renderers]
            self.tf_pub.put(FrameTransforms(transforms=transforms), stamp_ns=stamp)
        self.scene_pub.put(scene_update.static_scene(self.config.rig, stamp), stamp_ns=stamp)

    def publish_clock(self) -> None:
        """The current tick's Clock: everything stamped up to it has been published (in
        lockstep with the frame and joint-state counts, ``Clock.published``)."""
        published = (
            {p.key: p.next_seq for p in (self.state_pub, *self.image_pubs)}
            if self.config.lockstep
            else None
        )
        self.clock_pub.put(
            Clock(
                tick=self.tick,
                stamp_ns=self.stamp_ns,
                period_ns=self.period_ns,
                lockstep=self.config.lockstep,
                published=published,
            ),
            stamp_ns=self.stamp_ns,
        )

    def begin(self) -> None:
        """Publish tick 0 (the initial state, before any step); then call :meth:`publish_clock`."""
        self._publish_tick(self.rig.observation())

    def advance(self) -> None:
        """Run one tick: command, physics, serves, and everything due, except the Clock."""
        observation = self._step()
        self.tick += 1
        self.counts["ticks"] += 1
        self._publish_tick(observation)

    def _due(self, name: str) -> bool:
        period, next_ns = self._schedule[name]
        if period <= 0 or self.tick_ns < next_ns:
            return False
        self._schedule[name] = (period, next_ns + period * (1 + (self.tick_ns - next_ns) // period))
        return True

    def publish_state(self, observation: Observation | None = None) -> None:
        """The joint readings of the current tick (default: read them from the rig again)."""
        reading = self.rig.observation() if observation is None else observation
        stamp = self.stamp_ns
        self.state_pub.put(
            to_joint_states(stamp, reading.position, reading.velocity, reading.torque),
            stamp_ns=stamp,
        )

    def _publish_tick(self, observation: Observation) -> None:
        stamp = self.stamp_ns
        self.publish_state(observation)
        self._serve_events()
        if self._due("latch"):
            self.publish_static()
        frames_due = any(
            r.camera.mid_exposure_ns(i) <= self.tick_ns
            for r, i in zip(self.renderers, self._next_frame, strict=True)
        )
        truth_due = self._due("truth")
        scene_due = self._due("scene")
        if not (frames_due or truth_due or scene_due):
            return
        truth = self.rig.truth()
        occluders = self.rig.occluders() if frames_due or scene_due else []
        if frames_due:
            self._publish_frames(truth, occluders)
        if truth_due and self.serve_id >= 0:
            self.shuttle_pub.put(
                truth_messages.shuttle_truth(truth, self.serve_id, self.in_flight, self.epoch_ns),
                stamp_ns=stamp,
            )
        if truth_due:
            self.racket_pub.put(truth_messages.racket_truth(truth, self.epoch_ns), stamp_ns=stamp)
        if scene_due:
            shuttle = truth.shuttle_position if self.in_flight else None
            update = scene_update.dynamic_scene(
                stamp, shuttle, self.config.rig.shuttle.radius, truth.racket, occluders
            )
            self.scene_pub.put(update, stamp_ns=stamp)

    def _publish_frames(self, truth: Any, occluders: list[Any]) -> None:
        for k, renderer in enumerate(self.renderers):
            camera = renderer.camera
            while camera.mid_exposure_ns(self._next_frame[k]) <= self.tick_ns:
                index = self._next_frame[k]
                mid_ns = camera.mid_exposure_ns(index)
                if self.in_flight and mid_ns >= self._launched_ns:
                    lag = (mid_ns - self.tick_ns) * 1e-9
                    position = truth.shuttle_position + lag * truth.shuttle_velocity
                else:
                    position = self._absent[k]
                frame = renderer.render(
                    index, position, truth.shuttle_velocity, occluders, self._frame_rngs[k]
                )
                self._next_frame[k] += 1
                if frame.dropped:
                    self.counts["frames_dropped"] += 1
                    continue
                stamp = self.epoch_ns + frame.stamp_ns
                self.image_pubs[k].put(to_raw_image(frame, stamp), stamp_ns=stamp)
                self.counts["frames_published"] += 1

    def _serve_events(self) -> None:
        rig = self.rig
        if self.in_flight:
            result = rig.serve_result()
            for hit in result.hits[self._hits_sent :]:
                self.hit_pub.put(
                    truth_messages.hit_event(hit, self.serve_id, self.epoch_ns),
                    stamp_ns=truth_messages.stamp(self.epoch_ns, hit.time),
                )
                self.counts["hits"] += 1
            self._hits_sent = len(result.hits)
            if rig.done:
                self.in_flight = False
                self.counts["serves_landed"] += 1
                self.outcome_pub.put(
                    truth_messages.serve_outcome(result, self.serve_id, self.epoch_ns),
                    stamp_ns=self.stamp_ns,
                )
                serves = self.config.serves
                self.finished = serves > 0 and self.counts["serves_landed"] >= serves
        if self.in_flight or self.finished or self.tick_ns < self._launch_ns:
            return
        if self.tick_ns >= self._launch_ns + self.period_ns and self.serve_id >= 0:
            self.counts["serves_delayed"] += 1
        rig.launch()
        self.serve_id += 1
        self.in_flight = True
        self._hits_sent = 0
        self._launched_ns = self.tick_ns
        self._launch_ns = self.tick_ns + round(self.config.serve_interval_s * 1e9)
        self.counts["serves_launched"] += 1
        self.serve_pub.put(
            truth_messages.serve_start(rig.serve_result(), self.serve_id, self.epoch_ns),
            stamp_ns=self.stamp_ns,
        )
