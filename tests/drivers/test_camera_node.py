"""The tracker node as a real process: rig frames in, observations and status out, bad input survived."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import zenoh
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage

from birdie.bus import keys
from birdie.bus.pubsub import Publisher, Subscriber
from birdie.bus.schemas.birdie_pb2 import BallDetections, BallObservation, DriverState, DriverStatus
from birdie.bus.session import RouterHost, SessionOptions, open_session
from birdie.drivers.camera.errors import CameraConfigError
from birdie.drivers.camera.node import TrackerNodeConfig
from birdie.simrig.camera_config import default_camera_set
from birdie.simrig.render import renderers_for, to_raw_image
from tests.conftest import free_tcp_port, kill_group

GRAVITY = np.array([0.0, 0.0, -9.81])


def _wait_alive(session: zenoh.Session, name: str, timeout: float = 15.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        replies = session.liveliness().get(keys.node_liveliness(name), timeout=0.5)
        if any(r.ok is not None for r in replies):
            return
        time.sleep(0.1)
    raise AssertionError(f"node {name} never became alive")


def _position(time_s: float) -> np.ndarray:
    t = time_s - 0.05
    return np.array([6.5, 0.3, 2.2]) + np.array([-9.0, -0.4, 2.0]) * t + 0.5 * GRAVITY * t * t


def _status_with(
    status: Subscriber[DriverStatus], needles: tuple[str, ...], timeout: float
) -> DriverStatus | None:
    """The first status whose faults mention every needle, else the last one seen."""
    deadline = time.monotonic() + timeout
    latest = None
    while time.monotonic() < deadline:
        received = status.recv(timeout=0.1)
        if received is not None:
            latest = received.message
            text = " | ".join(latest.faults)
            if all(needle in text for needle in needles):
                return latest
    return latest


@pytest.mark.integration
def test_tracker_node_tracks_rig_frames_and_reports_bad_input() -> None:
    """The node turns published rig frames into observations within 5 mm (p50) of the truth,
    reports a wrong-size image and a wrong encoding as faults in its status while it keeps
    tracking, accounts for every frame it received (processed, dropped or rejected), and
    exits 0 on SIGINT."""
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    renderers = renderers_for(default_camera_set())
    rng = np.random.default_rng(3)
    with RouterHost(endpoint), open_session(SessionOptions(connect=(endpoint,))) as session:
        balls = Subscriber(session, keys.TRACKER_BALL, BallObservation, queue_size=1000)
        detections = Subscriber(
            session, keys.tracker_detections("0"), BallDetections, queue_size=1000
        )
        status = Subscriber(session, keys.TRACKER_STATUS, DriverStatus, queue_size=100)
        calibrations = {
            r.camera.camera_id: Publisher(
                session, keys.camera_calibration(r.camera.camera_id), CameraCalibration
            )
            for r in renderers
        }
        images = {
            r.camera.camera_id: Publisher(session, keys.camera_image(r.camera.camera_id), RawImage)
            for r in renderers
        }
        tf = Publisher(session, keys.TF, FrameTransforms)
        env = {**os.environ, "BIRDIE_ZENOH_ROUTER": endpoint}
        params = json.dumps({"cameras": ["0", "1"], "status_hz": 10.0, "queue_frames": 16})
        proc = subprocess.Popen(
            [sys.executable, "-m", "birdie.launch.cli", "tracker", "--params-json", params],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=True,
        )
        try:
            _wait_alive(session, "tracker")
            for _ in range(3):
                for r in renderers:
                    calibrations[r.camera.camera_id].put(r.camera.calibration_message(0))
                tf.put(
                    FrameTransforms(
                        transforms=[r.camera.frame_transform_message(0) for r in renderers]
                    )
                )
                time.sleep(0.1)
            truth = {}

            def publish(first: int, last: int) -> None:
                for index in range(first, last):
                    for r in renderers:
                        time_s = r.camera.mid_exposure_ns(index) * 1e-9
                        position = (
                            _position(time_s) if time_s > 0.05 else np.array([50.0, 0.0, -30.0])
                        )
                        rendered = r.render(index, position, np.zeros(3), [], rng)
                        truth[rendered.stamp_ns] = position
                        images[r.camera.camera_id].put(
                            to_raw_image(rendered), stamp_ns=rendered.stamp_ns
                        )
                    time.sleep(0.004)

            publish(0, 60)
            wrong_size = RawImage(
                frame_id="camera_0",
                width=320,
                height=240,
                encoding="mono8",
                step=320,
                data=bytes(320 * 240),
            )
            images["0"].put(wrong_size, stamp_ns=10**12)
            wrong_encoding = RawImage(
                frame_id="camera_1", width=2, height=2, encoding="rgb8", step=6, data=bytes(12)
            )
            images["1"].put(wrong_encoding)
            report = _status_with(status, ("(240, 320)", "rgb8"), 3.0)
            publish(60, 110)
            time.sleep(0.5)
            received = balls.drain()
            counted = detections.drain()
            final = status.drain()[-1].message
            proc.send_signal(signal.SIGINT)
            _, err = proc.communicate(timeout=10)
            assert proc.returncode == 0, err
        finally:
            kill_group(proc)
    assert report is not None and report.state == DriverState.DRIVER_FAULT
    text = " | ".join(report.faults)
    assert "(240, 320)" in text and "rgb8" in text, text
    errors_mm = [
        1e3
        * np.linalg.norm(
            np.array([m.message.position.x, m.message.position.y, m.message.position.z])
            - truth[m.message.stamp_ns]
        )
        for m in received
    ]
    assert len(errors_mm) > 40
    assert np.median(errors_mm) <= 5.0
    after = [m for m in received if m.message.stamp_ns > renderers[0].camera.mid_exposure_ns(70)]
    assert after, "tracking did not continue after the bad images"
    assert all(len(m.message.covariance) == 9 and m.message.source_stamp_ns > 0 for m in received)
    counters = {c.name: c.value for c in final.counters}
    assert counters["queue_received"] == 2 * 110 + 1
    accounted = ("queue_dropped", "frames", "duplicate_frames", "stale_frames", "bad_frames")
    accounted += ("frames_without_calibration",)
    assert sum(counters[name] for name in accounted) == counters["queue_received"], counters
    assert counters["bad_frames"] == 1 and counters["bad_images"] == 1
    assert len(counted) >= 55, len(counted)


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
    assert (
        config.pipeline.triangulation.gate_px == 3.0
        and config.pipeline.sync_tolerance_ns == 500_000
    )
