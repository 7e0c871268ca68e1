"""The rig node: configuration, the bus rig's tick in-process, and the node as a real process."""

from __future__ import annotations

import math
import os
import subprocess
import sys
import time
from collections import defaultdict

import numpy as np
import pytest
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.JointStates_pb2 import JointStates
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation

from birdie.bus import keys
from birdie.bus.joint_states import from_joint_states
from birdie.bus.pubsub import Publisher, Subscriber
from birdie.bus.schemas.birdie_pb2 import (
    Clock,
    DriverState,
    DriverStatus,
    Heartbeat,
    JointCommand,
    ServeOutcome,
)
from birdie.bus.session import RouterHost, SessionOptions, open_session
from birdie.simrig.bus_rig import BusRig
from birdie.simrig.config import HOME_POSITION, RigConfig
from birdie.simrig.errors import SimRigConfigError
from birdie.simrig.node_config import SimRigNodeConfig
from birdie.simrig.rig import Rig
from birdie.simrig.rig import ServoCommand as RigCommand
from birdie.simrig.scene_update import dynamic_scene, quaternion, static_scene, z_to_direction
from birdie.simrig.serve import Serve
from tests.conftest import free_tcp_port, kill_group


class RecordingPublisher:
    """Stands in for a Publisher: keeps (message, stamp) per key."""

    def __init__(self, store: dict, key: str, message_type: type, **_: object) -> None:
        self.key, self.store = key, store

    def put(self, message: object, stamp_ns: int | None = None) -> None:
        self.store[self.key].append((message, stamp_ns))


def bus_rig(params: dict) -> tuple[BusRig, dict]:
    store: dict = defaultdict(list)
    rig = BusRig(
        SimRigNodeConfig.from_params(params),
        lambda key, kind, **kw: RecordingPublisher(store, key, kind, **kw),
        epoch_ns=10**15,
    )
    return rig, store


def command(position: list[float], velocity: list[float] | None = None) -> JointCommand:
    return JointCommand(position=position, velocity=velocity or [0.0] * 7)


# --- configuration ---
@pytest.mark.parametrize(
    ("params", "field"),
    [
        ({"camera_rate_hz": -5.0}, "camera_rate_hz"),
        ({"serve_mode": "lob"}, "serve_mode"),
        ({"camera_overrides": [{"look_at": [-20.0, 0.0, 3.8]}]}, r"cameras\[0\]"),
        ({"serve_interval_s": 0.0}, "serve_interval_s"),
        ({"lockstep": True}, "participants"),
        ({"participants": "tracker,bad name"}, "participants"),
        ({"rig": {"x_hit": 5.0}}, "x_hit"),
        ({"rig": {"serve": {"speed": 3.0}}}, r"rig\.serve"),
        ({"camera": {"rate": 100}}, "camera"),
        ({"serves": -1}, "serves"),
        ({"frobnicate": 1}, "unknown simrig parameter"),
    ],
)
def test_invalid_configuration_fails_naming_the_field(params: dict, field: str) -> None:
    """A negative rate, an unknown serve mode, a camera that does not see the court, and other
    bad values raise SimRigConfigError naming the field."""
    with pytest.raises(SimRigConfigError, match=field):
        SimRigNodeConfig.from_params(params)


def test_flags_override_parameters() -> None:
    """Command-line overrides win over parameters; participants parse from "a,b"."""
    config = SimRigNodeConfig.from_params(
        {"seed": 1, "serve_mode": "random", "camera_rate_hz": 100.0},
        {"seed": 4, "serve_mode": "fixed", "lockstep": True, "participants": "tracker, wam"},
    )
    assert config.rig.seed == 4 and config.rig.serve.mode == "fixed"
    assert config.participants == ("tracker", "wam") and config.lockstep
    assert config.truth_hz == 100.0
    assert all(c.rate_hz == 100.0 for c in config.cameras.cameras)


# --- the tick, in-process ---
def test_invalid_commands_are_rejected_reported_and_not_integrated() -> None:
    """Non-finite, out-of-range and wrongly sized commands are counted with their reason and
    the arm follows exactly the trajectory of a rig holding the last good command; a valid
    command after them is applied."""
    rig, store = bus_rig({"cameras_enabled": False, "first_serve_s": 10.0})
    reference = Rig(RigConfig())
    machine = RigConfig().serve.launch_position
    reference.reset(Serve(position=(machine[0], machine[1], 0.0), velocity=(0, 0, 0), aim=(0, 0)))
    hold = RigCommand.hold(HOME_POSITION)
    bad = [
        command([math.nan, *HOME_POSITION[1:]]),
        command([*HOME_POSITION[:3], 4.0, *HOME_POSITION[4:]]),
        command(list(HOME_POSITION), [0.0, 0.0, 99.0, 0.0, 0.0, 0.0, 0.0]),
        command(list(HOME_POSITION[:6])),
    ]
    reasons = []
    for message in bad:
        rig.offer_command(message)
        rig.advance()
        reference.step(hold)
        reasons.append(rig.last_rejection)
    assert rig.counts["commands_rejected"] == 4 and rig.counts["commands_applied"] == 0
    assert "not finite" in reasons[0] and "position[3]" in reasons[1]
    assert "velocity[2]" in reasons[2] and "shape" in reasons[3]
    target = [0.1, *HOME_POSITION[1:]]
    rig.offer_command(command(target))
    for _ in range(200):
        rig.advance()
        reference.step(RigCommand.hold(target))
    state = from_joint_states(store[keys.SIMRIG_WAM_STATE][-1][0])
    np.testing.assert_array_equal(state.position, reference.observation().position)
    assert abs(state.position[0] - 0.1) < 0.01 and rig.counts["commands_applied"] == 1


def test_frames_clock_and_state_are_stamped_on_the_node_clock() -> None:
    """Over 0.1 s every camera publishes 20 frames stamped epoch + mid-exposure, the
    calibrations and transforms go out at the start, and one JointStates per 2 ms tick is
    stamped epoch + tick time."""
    rig, store = bus_rig({"first_serve_s": 0.0})
    rig.begin()
    for _ in range(50):
        rig.advance()
    for renderer in rig.renderers:
        camera = renderer.camera
        frames = store[keys.camera_image(camera.camera_id)]
        assert [s for _, s in frames] == [10**15 + camera.mid_exposure_ns(i) for i in range(20)]
        image = frames[0][0]
        assert (image.width, image.height, image.encoding) == (640, 480, "mono8")
        assert len(image.data) == 640 * 480
        assert len(store[keys.camera_calibration(camera.camera_id)]) == 1
    transforms = store[keys.TF][0][0]
    assert {t.child_frame_id for t in transforms.transforms} == {"camera_0", "camera_1"}
    stamps = [s for _, s in store[keys.SIMRIG_WAM_STATE]]
    assert stamps == [10**15 + 2_000_000 * k for k in range(51)]
    assert len(store[keys.SIMRIG_TRUTH_SERVE]) == 1


def test_a_run_of_serves_ends_after_the_last_outcome() -> None:
    """With serves = 2 the rig launches at first_serve_s and serve_interval_s later (or when
    the first lands), publishes both outcomes with landing points on the floor, then is done."""
    rig, store = bus_rig(
        {"cameras_enabled": False, "serves": 2, "first_serve_s": 0.1, "serve_interval_s": 1.0}
    )
    rig.begin()
    while not rig.finished and rig.tick < 10_000:
        rig.advance()
    starts = [m.stamp_ns - 10**15 for m, _ in store[keys.SIMRIG_TRUTH_SERVE]]
    outcomes = [m for m, _ in store[keys.SIMRIG_TRUTH_OUTCOME]]
    assert rig.finished and len(outcomes) == 2 and starts[0] == 100_000_000
    assert starts[1] >= starts[0] + 1_000_000_000
    assert all(isinstance(m, ServeOutcome) and m.landing_point.z == 0.0 for m in outcomes)
    assert all(m.outcome != 0 for m in outcomes)
    assert outcomes[0].stamp_ns < 10**15 + starts[1] + 2_000_000
    assert rig.counts["serves_delayed"] == 1  # a flight lasts longer than the 1 s interval


def test_two_rigs_with_the_same_seed_publish_identical_frames() -> None:
    """Same seed, same (absent) commands: the frames of a serve are byte-identical, so in
    lockstep the images are as reproducible as the truth; another seed changes them."""
    runs = []
    for seed in (3, 3, 4):
        rig, store = bus_rig({"first_serve_s": 0.0, "seed": seed, "scene_hz": 0})
        rig.begin()
        for _ in range(30):
            rig.advance()
        runs.append([m.data for m, _ in store[keys.camera_image("0")]])
    assert len(runs[0]) == 12 and runs[0] == runs[1]
    assert runs[0] != runs[2]


def test_frames_show_the_shuttle_where_an_independent_flight_puts_it_at_their_stamp() -> None:
    """At zero noise and exposure, the marker centroid of each published frame lies within
    0.15 px of the projection of the served shuttle at the frame's stamp, integrated
    independently (scipy DOP853 of the same drag ODE from the ServeStart message)."""
    rig, store = bus_rig(
        {
            "first_serve_s": 0.01,
            "seed": 5,
            "scene_hz": 0,
            "camera": {"noise_sigma": 0.0, "exposure_s": 0.0},
        }
    )
    rig.begin()
    for _ in range(300):
        rig.advance()
    start = store[keys.SIMRIG_TRUTH_SERVE][0][0]
    length, gravity = RigConfig().shuttle.aero_length, RigConfig().gravity

    def drag(_: float, s: np.ndarray) -> np.ndarray:
        v = s[3:]
        return np.concatenate([v, [0.0, 0.0, -gravity] - np.linalg.norm(v) * v / length])

    launch = [start.position.x, start.position.y, start.position.z]
    launch += [start.velocity.x, start.velocity.y, start.velocity.z]
    flight = solve_ivp(
        drag, (0.0, 0.6), launch, method="DOP853", rtol=1e-11, atol=1e-12, dense_output=True
    )
    errors = []
    for renderer in rig.renderers:
        camera = renderer.camera
        background = renderer.background.astype(float)
        for image, stamp in store[keys.camera_image(camera.camera_id)]:
            t = (stamp - start.stamp_ns) * 1e-9
            if t <= 0.0:
                continue
            expected = camera.project(flight.sol(t)[:3][None, :]).pixels[0]
            pixels = np.frombuffer(image.data, np.uint8).reshape(480, 640).astype(float)
            alpha = np.clip((pixels - background) / (250.0 - background), 0.0, 1.0)
            rows, cols = np.nonzero(alpha > 0.0)
            weights = alpha[rows, cols]
            centroid = np.array([cols @ weights, rows @ weights]) / weights.sum()
            errors.append(float(np.linalg.norm(centroid - expected)))
    assert len(errors) >= 200 and max(errors) < 0.15, max(errors)


# --- scene update ---
def test_scene_update_orientations_match_scipy() -> None:
    """quaternion() agrees with scipy's from_matrix (up to sign) on random rotations, and
    z_to_direction maps +z onto the direction."""
    rng = np.random.default_rng(2)
    for matrix in Rotation.random(50, random_state=3).as_matrix():
        q = np.array(quaternion(matrix))
        expected = Rotation.from_matrix(matrix).as_quat()
        assert min(np.linalg.norm(q - expected), np.linalg.norm(q + expected)) < 1e-9
    for direction in [*rng.normal(size=(20, 3)), [0, 0, -1.0], [0, 0, 1.0]]:
        rotated = Rotation.from_quat(z_to_direction(direction)).apply([0.0, 0.0, 1.0])
        np.testing.assert_allclose(rotated, direction / np.linalg.norm(direction), atol=1e-9)


def test_scene_has_court_net_target_and_moving_parts() -> None:
    """The static scene holds court, net and target; the dynamic one the shuttle (or its
    deletion when none is in flight), the racket head on the string bed and the arm."""
    config = RigConfig()
    static = static_scene(config, 5)
    assert [e.id for e in static.entities] == ["court", "net", "target"]
    rig = Rig(config)
    rig.reset()
    truth = rig.truth()
    moving = dynamic_scene(7, truth.shuttle_position, 0.03, truth.racket, rig.occluders())
    assert [e.id for e in moving.entities] == ["shuttle", "racket", "arm"]
    disc = moving.entities[1].cylinders[0]
    normal = Rotation.from_quat(
        [disc.pose.orientation.x, disc.pose.orientation.y, disc.pose.orientation.z,
         disc.pose.orientation.w]
    ).apply([0.0, 0.0, 1.0])  # fmt: skip
    np.testing.assert_allclose(normal, truth.racket.normal, atol=1e-9)
    gone = dynamic_scene(7, None, 0.03, truth.racket, [])
    assert gone.deletions[0].id == "shuttle"


# --- the node as a process ---
def start_rig(endpoint: str, *args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "birdie.launch.cli", "simrig", *args],
        env={**os.environ, "BIRDIE_ZENOH_ROUTER": endpoint},
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


def test_invalid_configuration_fails_the_process_at_start() -> None:
    """``birdie simrig --camera-rate -5`` exits 1 at once, naming the field on stderr."""
    proc = start_rig(f"tcp/127.0.0.1:{free_tcp_port()}", "--camera-rate", "-5")
    try:
        _, err = proc.communicate(timeout=30)
    finally:
        kill_group(proc)
    assert proc.returncode == 1
    assert "camera_rate_hz" in err


@pytest.mark.integration
def test_node_publishes_calibrations_images_clock_state_and_rejects_bad_commands() -> None:
    """In real time the node publishes both cameras' calibrations and transforms, 640x480
    mono8 frames stamped at the wall clock, a rising Clock and 7-joint states; a NaN command
    is rejected with its reason in the status while the arm keeps its pose; SIGINT exits 0."""
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    with RouterHost(endpoint), open_session(SessionOptions(connect=(endpoint,))) as session:
        calibrations = Subscriber(session, keys.CAMERA_CALIBRATIONS, CameraCalibration)
        tf = Subscriber(session, keys.TF, FrameTransforms)
        got_images = []
        images = Subscriber(session, keys.CAMERA_IMAGES, RawImage, got_images.append)
        clock = Subscriber(session, keys.SIMRIG_CLOCK, Clock, queue_size=2000)
        states = Subscriber(session, keys.SIMRIG_WAM_STATE, JointStates, queue_size=2000)
        status = Subscriber(session, keys.SIMRIG_STATUS, DriverStatus, queue_size=100)
        commands = Publisher(session, keys.SIMRIG_WAM_COMMAND, JointCommand)
        proc = start_rig(endpoint, "--params-json", '{"status_hz": 10.0, "latch_period_s": 0.5}')
        try:
            deadline = time.monotonic() + 30.0
            while not got_images and time.monotonic() < deadline:
                time.sleep(0.05)
            assert got_images, "no image"
            time.sleep(1.0)
            commands.put(command([math.nan, *HOME_POSITION[1:]]))
            deadline = time.monotonic() + 5.0
            report = None
            while time.monotonic() < deadline and report is None:
                received = status.recv(timeout=0.2)
                if received is not None and "not finite" in received.message.last_rejection_reason:
                    report = received.message
            images.close()
            got_clock = [r.message for r in clock.drain()]
            got_states = [r.message for r in states.drain()]
            frame_ids = {r.message.frame_id for r in calibrations.drain()}
            children = {t.child_frame_id for r in tf.drain() for t in r.message.transforms}
            proc.send_signal(2)
            _, err = proc.communicate(timeout=10)
        finally:
            kill_group(proc)
    assert proc.returncode == 0, err
    assert report is not None, "the rejection was not reported"
    assert any("command rejected" in f for f in report.faults)
    counters = {c.name: c.value for c in report.counters}
    assert counters["commands_rejected"] == 1 and counters["commands_applied"] == 0
    assert frame_ids == {"camera_0", "camera_1"} and children == {"camera_0", "camera_1"}
    assert len(got_images) > 50
    assert all(
        (r.message.width, r.message.height, r.message.encoding) == (640, 480, "mono8")
        for r in got_images
    )
    latency_ms = sorted((r.recv_ns - r.stamp_ns) / 1e6 for r in got_images)
    assert 0.0 < latency_ms[0] < 100.0, latency_ms  # wall-clock stamps, never in the future
    ticks = [c.tick for c in got_clock]
    assert ticks == sorted(ticks) and len(ticks) > 200
    positions = np.array([[j.position for j in s.joints] for s in got_states])
    assert positions.shape[1] == 7 and np.all(np.isfinite(positions))
    assert np.max(np.abs(positions - np.array(HOME_POSITION))) < 0.02


@pytest.mark.integration
def test_a_rig_that_cannot_keep_real_time_says_so() -> None:
    """Two cameras at 2 kHz are more rendering than real time allows: the status reports the
    lag as a fault with missed deadlines and re-anchorings counted, and the heartbeat carries
    the missed deadlines (the rig never slows down silently)."""
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    with RouterHost(endpoint), open_session(SessionOptions(connect=(endpoint,))) as session:
        status = Subscriber(session, keys.SIMRIG_STATUS, DriverStatus, queue_size=100)
        heartbeats = Subscriber(session, keys.node_heartbeat("simrig"), Heartbeat, queue_size=100)
        params = '{"max_lag_s": 0.05, "status_hz": 5.0, "camera": {"exposure_s": 0.0002}}'
        proc = start_rig(endpoint, "--camera-rate", "2000", "--params-json", params)
        try:
            report = None
            deadline = time.monotonic() + 40.0
            while time.monotonic() < deadline and report is None:
                received = status.recv(timeout=0.2)
                if received is not None and any("behind" in f for f in received.message.faults):
                    report = received.message
            beat = None
            deadline = time.monotonic() + 5.0
            while report is not None and beat is None and time.monotonic() < deadline:
                received = heartbeats.recv(timeout=0.2)
                if received is not None and received.message.missed_deadlines > 0:
                    beat = received.message
        finally:
            kill_group(proc)
    assert report is not None, "the lag was never reported"
    counters = {c.name: c.value for c in report.counters}
    assert counters["missed_deadlines"] > 0 and counters["resyncs"] >= 1
    assert report.state == DriverState.DRIVER_FAULT
    assert beat is not None and beat.missed_deadlines > 0
