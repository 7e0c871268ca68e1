"""The tracker node as a real process: rig frames in, observations and status out, bad input survived."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable

import numpy as np
import pytest
import zenoh
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage

from birdie.bus import keys
from birdie.bus.pubsub import Publisher, Received, Subscriber
from birdie.bus.schemas.birdie_pb2 import (
    BallDetections,
    BallObservation,
    Clock,
    DriverState,
    DriverStatus,
    LockstepAck,
)
from birdie.bus.session import RouterHost, SessionOptions, open_session
from birdie.drivers.camera.errors import CameraConfigError
from birdie.drivers.camera.node_config import TrackerNodeConfig
from birdie.simrig.camera_config import default_camera_set
from birdie.simrig.render import renderers_for, to_raw_image
from tests.conftest import free_tcp_port, kill_group, wait_alive

GRAVITY = np.array([0.0, 0.0, -9.81])


class RigStandIn:
    """Publishes what the rig would: calibrations, transforms and rendered frames of a serve."""

    def __init__(self, session: zenoh.Session, seed: int) -> None:
        self.renderers = renderers_for(default_camera_set())
        self.rng = np.random.default_rng(seed)
        self.truth: dict[int, np.ndarray] = {}
        ids = [r.camera.camera_id for r in self.renderers]
        self.calibrations = {
            c: Publisher(session, keys.camera_calibration(c), CameraCalibration) for c in ids
        }
        self.images = {c: Publisher(session, keys.camera_image(c), RawImage) for c in ids}
        self.tf = Publisher(session, keys.TF, FrameTransforms)

    def publish_calibration(self) -> None:
        for r in self.renderers:
            self.calibrations[r.camera.camera_id].put(r.camera.calibration_message(0))
        transforms = [r.camera.frame_transform_message(0) for r in self.renderers]
        self.tf.put(FrameTransforms(transforms=transforms))

    def publish_frame(self, index: int, cameras: tuple[str, ...] = ("0", "1")) -> int:
        """Render and publish frame ``index`` of ``cameras``; returns its stamp [ns]."""
        for r in (r for r in self.renderers if r.camera.camera_id in cameras):
            t = r.camera.mid_exposure_ns(index) * 1e-9 - 0.05
            start, velocity = np.array([6.5, 0.3, 2.2]), np.array([-9.0, -0.4, 2.0])
            position = start + velocity * t + 0.5 * GRAVITY * t * t
            if t < 0:
                position = np.array([50.0, 0.0, -30.0])
            rendered = r.render(index, position, np.zeros(3), [], self.rng)
            self.truth[rendered.stamp_ns] = position
            self.images[r.camera.camera_id].put(to_raw_image(rendered), stamp_ns=rendered.stamp_ns)
        return rendered.stamp_ns


def start_tracker(endpoint: str, params: dict) -> subprocess.Popen:
    env = {**os.environ, "BIRDIE_ZENOH_ROUTER": endpoint}
    return subprocess.Popen(
        [sys.executable, "-m", "birdie.launch.cli", "tracker", "--params-json", json.dumps(params)],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


def stop(proc: subprocess.Popen) -> None:
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=10)
    assert proc.returncode == 0, err


def status_where(
    status: Subscriber[DriverStatus], accept: Callable[[list[str]], bool], timeout: float
) -> DriverStatus | None:
    """The first status whose faults ``accept``, else the last one seen."""
    deadline = time.monotonic() + timeout
    latest = None
    while time.monotonic() < deadline:
        received = status.recv(timeout=0.1)
        if received is not None:
            latest = received.message
            if accept(list(latest.faults)):
                return latest
    return latest


def mentions(*needles: str) -> Callable[[list[str]], bool]:
    return lambda faults: all(needle in " | ".join(faults) for needle in needles)


def only_camera_1_silent(faults: list[str]) -> bool:
    silent = [text for text in faults if "no frame" in text]
    return bool(silent) and all(text.startswith("camera 1") for text in silent)


def camera_1_stopped(faults: list[str]) -> bool:
    return only_camera_1_silent(faults) and mentions("missed a camera")(faults)


def position_of(message: BallObservation) -> np.ndarray:
    return np.array([message.position.x, message.position.y, message.position.z])


@pytest.mark.integration
def test_tracker_node_tracks_rig_frames_and_reports_bad_input() -> None:
    """The node says it waits for calibration until it has one, turns published rig frames
    into observations within 5 mm (p50) of the truth, reports a wrong-size image, a wrong
    encoding and a camera that stopped (silent, its groups unpaired) as faults in its
    status while it keeps tracking,
    accounts for every frame it received (processed, dropped or rejected), and exits 0 on
    SIGINT."""
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    with RouterHost(endpoint), open_session(SessionOptions(connect=(endpoint,))) as session:
        balls = Subscriber(session, keys.TRACKER_BALL, BallObservation, queue_size=1000)
        detections = Subscriber(
            session, keys.tracker_detections("0"), BallDetections, queue_size=1000
        )
        status = Subscriber(session, keys.TRACKER_STATUS, DriverStatus, queue_size=100)
        rig = RigStandIn(session, seed=3)
        params = {"status_hz": 10.0, "queue_frames": 16, "stale_after_s": 0.3}
        proc = start_tracker(endpoint, params)
        try:
            wait_alive(session, "tracker", timeout=15.0)
            waiting = status.recv(timeout=3.0).message
            for _ in range(3):
                rig.publish_calibration()
                time.sleep(0.1)
            for index in range(60):
                rig.publish_frame(index)
                time.sleep(0.004)
            wrong_size = RawImage(
                frame_id="camera_0", width=320, height=240, encoding="mono8", step=320
            )
            wrong_size.data = bytes(320 * 240)
            rig.images["0"].put(wrong_size, stamp_ns=10**12)
            wrong_encoding = RawImage(
                frame_id="camera_1", width=2, height=2, encoding="rgb8", step=6, data=bytes(12)
            )
            rig.images["1"].put(wrong_encoding)
            report = status_where(status, mentions("(240, 320)", "rgb8"), 3.0)
            resumed = rig.renderers[0].camera.mid_exposure_ns(70)
            for index in range(60, 110):
                rig.publish_frame(index)
                time.sleep(0.004)
            time.sleep(0.5)
            received = [m.message for m in balls.drain()]
            counted = detections.drain()
            final = status.drain()[-1].message
            for index in range(110, 300):
                rig.publish_frame(index, cameras=("0",))
                time.sleep(0.005)
            stopped = status_where(status, camera_1_stopped, 2.0)
            stop(proc)
        finally:
            kill_group(proc)
    assert waiting.state == DriverState.DRIVER_DISABLED
    assert "waiting for calibration" in waiting.message
    assert report is not None and report.state == DriverState.DRIVER_FAULT
    text = " | ".join(report.faults)
    assert "(240, 320)" in text and "rgb8" in text, text
    errors_mm = [1e3 * np.linalg.norm(position_of(m) - rig.truth[m.stamp_ns]) for m in received]
    assert len(errors_mm) > 40
    assert np.median(errors_mm) <= 5.0
    assert any(m.stamp_ns > resumed for m in received), "tracking did not resume"
    assert all(len(m.covariance) == 9 and m.source_stamp_ns > 0 for m in received)
    counters = {c.name: c.value for c in final.counters}
    assert counters["queue_received"] == 2 * 110 + 1
    accounted = ("queue_dropped", "frames", "duplicate_frames", "stale_frames", "bad_frames")
    accounted += ("frames_without_calibration", "queue_pending")
    assert sum(counters[name] for name in accounted) == counters["queue_received"], counters
    assert counters["bad_frames"] == 1 and counters["bad_images"] == 1
    assert len(counted) >= 55, len(counted)
    assert camera_1_stopped(list(stopped.faults)), stopped.faults


def run_lockstep(
    seed: int, ticks: int, *, clock_first: bool = False
) -> tuple[list[BallObservation], list[int], dict]:
    """Drive a lockstep tracker tick by tick, waiting for each acknowledgement like the rig.

    clock_first: send each tick's Clock 20 ms before its frames (a Clock that overtook
    them); an acknowledgement must then still come after the frames.
    """
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    with RouterHost(endpoint), open_session(SessionOptions(connect=(endpoint,))) as session:
        balls = Subscriber(session, keys.TRACKER_BALL, BallObservation, queue_size=1000)
        arrivals: list[tuple[int, float]] = []
        arrived = threading.Condition()

        def on_ack(received: Received[LockstepAck]) -> None:
            with arrived:
                arrivals.append((received.message.tick, time.monotonic()))
                arrived.notify_all()

        acks = Subscriber(session, keys.lockstep_ack("tracker"), LockstepAck, on_ack)
        status = Subscriber(session, keys.TRACKER_STATUS, DriverStatus, queue_size=100)
        clock = Publisher(session, keys.SIMRIG_CLOCK, Clock)
        rig = RigStandIn(session, seed=seed)
        proc = start_tracker(endpoint, {"lockstep": True, "queue_frames": 4, "status_hz": 20.0})
        try:
            wait_alive(session, "tracker", timeout=15.0)
            for _ in range(3):
                rig.publish_calibration()
                time.sleep(0.1)
            for tick in range(ticks):
                stamp = rig.renderers[0].camera.mid_exposure_ns(tick)
                # The rig's count of frames per image key, this tick's frames included.
                published = {p.key: p.next_seq + 1 for p in rig.images.values()}
                tick_clock = Clock(
                    tick=tick,
                    stamp_ns=stamp,
                    period_ns=5_000_000,
                    lockstep=True,
                    published=published,
                )
                if clock_first:
                    clock.put(tick_clock)
                    time.sleep(0.02)
                publishing = time.monotonic()
                rig.publish_frame(tick)
                if not clock_first:
                    clock.put(tick_clock)
                with arrived:
                    done = arrived.wait_for(lambda k=tick: any(t >= k for t, _ in arrivals), 5.0)
                assert done, f"tick {tick} was not acknowledged"
                when = min(moment for t, moment in arrivals if t >= tick)
                assert when >= publishing, f"tick {tick} acknowledged before its frames"
            time.sleep(0.3)
            observations = [m.message for m in balls.drain()]
            counters = {c.name: c.value for c in status.drain()[-1].message.counters}
            stop(proc)
            acks.close()
        finally:
            kill_group(proc)
    acknowledged = [tick for tick, _ in arrivals]
    for observation in observations:
        assert np.linalg.norm(position_of(observation) - rig.truth[observation.stamp_ns]) < 0.02
    return observations, acknowledged, counters


@pytest.mark.integration
def test_lockstep_acknowledges_every_tick_and_is_deterministic() -> None:
    """In lockstep the node acknowledges each tick after its frames, drops nothing, and two
    runs on the same frames publish identical observations (apart from arrival times)."""
    first, acked, counters = run_lockstep(seed=5, ticks=50)
    second, _, _ = run_lockstep(seed=5, ticks=50)
    assert acked[-1] == 49 and acked == sorted(acked)
    assert counters["queue_dropped"] == 0 and counters["frames"] == 100
    assert len(first) > 20
    for message in (*first, *second):
        message.source_stamp_ns = 0  # wall-clock arrival time differs between runs
    assert [m.SerializeToString() for m in first] == [m.SerializeToString() for m in second]


@pytest.mark.integration
def test_lockstep_waits_for_frames_overtaken_by_the_clock() -> None:
    """When a tick's Clock arrives before its frames, the node acknowledges the tick only
    after those frames (the Clock counts them), with no late acks."""
    observations, acked, counters = run_lockstep(seed=6, ticks=20, clock_first=True)
    assert acked[-1] == 19 and counters["lockstep_late_acks"] == 0
    assert counters["frames"] == 40 and observations


def test_node_parameters_are_validated() -> None:
    """Unknown parameters and bad values raise CameraConfigError naming them."""
    with pytest.raises(CameraConfigError, match="unknown tracker parameter"):
        TrackerNodeConfig.from_params({"camera": ["0"]})
    with pytest.raises(CameraConfigError, match="cameras"):
        TrackerNodeConfig.from_params({"cameras": ["0"]})
    config = TrackerNodeConfig.from_params(
        {"cameras": ["a", "b", "c"], "gate_px": 3.0, "sync_tolerance_ms": 0.5}
    )
    assert config.cameras == ("a", "b", "c")
    assert config.pipeline.triangulation.gate_px == 3.0
    assert config.pipeline.sync_tolerance_ns == 500_000


def test_a_tick_acknowledged_without_its_frames_is_a_fault_naming_them() -> None:
    """A tick whose frames never come is acknowledged after lockstep_frame_wait_s, counted,
    and reported in the status: which tick, how many frames on which key are missing."""
    from birdie.drivers.camera.node import TrackerNode

    class Participant:
        def __init__(self) -> None:
            self.acked: list[int] = []

        def ack(self, tick: int) -> None:
            self.acked.append(tick)

    config = TrackerNodeConfig.from_params(
        {"cameras": ["0", "1"], "lockstep": True, "lockstep_frame_wait_s": 0.05}
    )
    node = TrackerNode(config)
    node.participant = participant = Participant()
    published = {keys.camera_image("0"): 3, keys.camera_image("1"): 3}
    for seq in range(3):
        node._frames_done.note(keys.camera_image("0"), seq)
    node._frames_done.note(keys.camera_image("1"), 0)
    node._ticks.append((7, published, time.monotonic()))
    node._acknowledge()
    assert participant.acked == [] and node.counts["lockstep_late_acks"] == 0
    time.sleep(0.06)
    node._acknowledge()
    assert participant.acked == [7] and node.counts["lockstep_late_acks"] == 1
    status = node.status_message()
    assert any(
        "tick 7 acknowledged after 0.05 s without 2 on birdie/camera/1/image" in fault
        for fault in status.faults
    ), status.faults
