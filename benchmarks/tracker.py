"""Tracker speed per core: marker detection frames/s vs a naive full-frame threshold + CC.

Frames come from the rig's renderer (default cameras: textured background, σ = 2 noise,
1 ms motion blur, a moving distractor) for a serve crossing the view, at 640×480 and
1280×1024. On the same frames, in the same run, interleaved round by round:

* ``naive``: ``cv2.threshold`` at a fixed level + ``cv2.connectedComponentsWithStats``
  over the full frame, centroid from the component statistics;
* ``detector_full``: :class:`MarkerDetector` searching the whole frame (no track);
* ``detector_window``: the same with an 80×80 search window around the marker (a track);
* ``pipeline``: :class:`TrackerPipeline` over both cameras (detection in the predicted
  window, synchronisation, triangulation), frames/s counted per camera frame, after the
  background has been learned.

``cv2.setNumThreads(1)`` makes the figures per core; ``frames_per_cpu_s`` divides by this
process's CPU time, which a loaded machine disturbs less than wall time. Also reported:
the pipeline's per-frame processing time, the centroid error of the detector and of
the naive peer against the renderer's truth [px], and the latency from an image put to
the ``BallObservation`` through a real ``birdie tracker`` process on loopback.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import cv2
import numpy as np
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage

from birdie.benchmarks.cli import BenchmarkError
from birdie.bus import keys
from birdie.bus.frames import camera_frame
from birdie.bus.pubsub import Publisher, Received, Subscriber
from birdie.bus.schemas.birdie_pb2 import BallObservation
from birdie.bus.session import RouterHost, SessionOptions, free_loopback_port, open_session
from birdie.bus.stats import percentile_summary
from birdie.drivers.camera.calibration import CameraModel
from birdie.drivers.camera.detect import MarkerDetector, SearchWindow
from birdie.drivers.camera.pipeline import TrackerPipeline
from birdie.drivers.camera.source import Frame
from birdie.simrig.camera_config import DistractorConfig, default_camera_set
from birdie.simrig.render import renderers_for

NAME = "tracker"
NAIVE_THRESHOLD = 200
GRAVITY = np.array([0.0, 0.0, -9.81])


def _serve(time_s: float) -> tuple[np.ndarray, np.ndarray]:
    start, velocity = np.array([7.0, 0.3, 2.4]), np.array([-10.0, -0.5, 2.5])
    return start + velocity * time_s + 0.5 * GRAVITY * time_s**2, velocity + GRAVITY * time_s


def _render(
    width: int, height: int, count: int
) -> tuple[list[CameraModel], list[list[Frame]], list[np.ndarray]]:
    """Background frames, then ``count`` frames per camera of a serve, and the marker truth of camera 0."""
    distractor = DistractorConfig(
        centre_px=(0.5 * width, 0.45 * height),
        amplitude_px=(0.1 * width, 0.05 * height),
        period_s=0.4,
    )
    config = default_camera_set(width=width, height=height, distractor=distractor)
    renderers = renderers_for(config)
    cameras = [
        CameraModel.from_foxglove(
            r.camera.calibration_message(0), r.camera.frame_transform_message(0)
        )
        for r in renderers
    ]
    rng = np.random.default_rng(0)
    streams: list[list[Frame]] = [[] for _ in renderers]
    truth = []
    for index in range(count):
        for camera_index, renderer in enumerate(renderers):
            time_s = renderer.camera.mid_exposure_ns(index) * 1e-9
            position, velocity = _serve(0.6 * time_s * 200 / count)
            rendered = renderer.render(index, position, velocity, [], rng)
            streams[camera_index].append(
                Frame(
                    camera_id=renderer.camera.camera_id,
                    stamp_ns=rendered.stamp_ns,
                    seq=index,
                    image=rendered.image,
                )
            )
            if camera_index == 0:
                truth.append(rendered.marker.centre_px)
    return cameras, streams, truth


def _naive(image: np.ndarray) -> list[tuple[float, float]]:
    _, mask = cv2.threshold(image, NAIVE_THRESHOLD, 255, cv2.THRESH_BINARY)
    count, _, stats, centroids = cv2.connectedComponentsWithStats(mask)
    return [tuple(centroids[i]) for i in range(1, count) if 3 <= stats[i, cv2.CC_STAT_AREA] <= 5000]


def _learned(camera: CameraModel, background: list[Frame]) -> MarkerDetector:
    detector = MarkerDetector(width=camera.width, height=camera.height)
    for frame in background:
        detector.detect(frame.image)
    return detector


def _rates(run_once, frames: int) -> tuple[float, float]:
    """Frames per wall-clock second and per CPU second of this process, for one pass."""
    wall, cpu = time.perf_counter(), time.process_time()
    run_once()
    return frames / (time.perf_counter() - wall), frames / (time.process_time() - cpu)


def _errors(found: list[list[tuple[float, float]]], truth: list[np.ndarray]) -> dict[str, float]:
    errors = []
    for candidates, centre in zip(found, truth, strict=True):
        if candidates:
            errors.append(min(np.hypot(u - centre[0], v - centre[1]) for u, v in candidates))
    errors = np.array(errors)
    return {
        "found_fraction": round(float(len(errors) / len(truth)), 3),
        **percentile_summary(errors, (50, 95), unit="px", digits=4, count=False),
    }


def _measure(width: int, height: int, *, count: int, rounds: int) -> dict[str, object]:
    cameras, streams, truth = _render(width, height, count + 9)
    background = [stream[:9] for stream in streams]
    frames = [stream[9:] for stream in streams]
    truth = truth[9:]
    images = [f.image for f in frames[0]]
    detector = _learned(cameras[0], background[0])
    windows = [SearchWindow(float(c[0]), float(c[1]), 40.0, 40.0) for c in truth]

    def naive() -> None:
        for image in images:
            _naive(image)

    def full() -> None:
        for image in images:
            detector.detect(image)

    def windowed() -> None:
        for image, window in zip(images, windows, strict=True):
            detector.detect(image, window)

    tracker = TrackerPipeline(cameras)
    for background_pair in zip(*background, strict=True):
        for frame in background_pair:
            tracker.process(frame)
    passes = iter(range(10**6))

    processing_us: list[float] = []

    def pipeline() -> None:
        shift = next(passes) * len(images)
        for pair in zip(*frames, strict=True):
            for frame in pair:
                outcome = tracker.process(
                    Frame(
                        camera_id=frame.camera_id,
                        stamp_ns=frame.stamp_ns + shift * 5_000_000,
                        seq=frame.seq + shift,
                        image=frame.image,
                    )
                )
                processing_us.append(outcome.processing_ns / 1e3)

    runs = {
        "naive": naive,
        "detector_full": full,
        "detector_window": windowed,
        "pipeline": pipeline,
    }
    counts = {name: len(images) for name in runs} | {"pipeline": 2 * len(images)}
    wall: dict[str, list[float]] = {name: [] for name in runs}
    cpu: dict[str, list[float]] = {name: [] for name in runs}
    for _ in range(rounds):
        for name, run_once in runs.items():
            per_wall, per_cpu = _rates(run_once, counts[name])
            wall[name].append(per_wall)
            cpu[name].append(per_cpu)
    medians = {name: round(float(np.median(values)), 1) for name, values in wall.items()}
    cpu_medians = {name: round(float(np.median(values)), 1) for name, values in cpu.items()}
    ours = [[(c.u, c.v) for c in detector.detect(image).candidates] for image in images]
    return {
        "frames_per_s": medians,
        "frames_per_cpu_s": cpu_medians,
        "speedup_full_vs_naive": round(medians["detector_full"] / medians["naive"], 2),
        "pipeline_processing_us": percentile_summary(processing_us, digits=1, count=False),
        "pipeline_counters": tracker.counters.as_dict(),
        "centroid_error": {
            "detector": _errors(ours, truth),
            "naive": _errors([_naive(image) for image in images], truth),
        },
    }


def _raw_image(frame: Frame) -> RawImage:
    height, width = frame.image.shape
    message = RawImage(
        frame_id=camera_frame(frame.camera_id),
        width=width,
        height=height,
        encoding="mono8",
        step=width,
        data=frame.image.tobytes(),
    )
    message.timestamp.FromNanoseconds(frame.stamp_ns)
    return message


def _node_latency(count: int) -> dict[str, object]:
    """Image put -> BallObservation received, through a ``birdie tracker`` process on loopback.

    Frames of both cameras are published at 200 Hz; the latency of a group is counted from
    the put of its second image (the one that lets the tracker triangulate).
    """
    cameras, streams, _ = _render(640, 480, count + 9)
    endpoint = f"tcp/127.0.0.1:{free_loopback_port()}"
    arrivals: dict[int, int] = {}
    with RouterHost(endpoint), open_session(SessionOptions(connect=(endpoint,))) as session:

        def on_ball(received: Received[BallObservation]) -> None:
            arrivals[received.message.stamp_ns] = time.time_ns()

        balls = Subscriber(session, keys.TRACKER_BALL, BallObservation, on_ball)
        images = {
            c.camera_id: Publisher(session, keys.camera_image(c.camera_id), RawImage)
            for c in cameras
        }
        calibrations = {
            c.camera_id: Publisher(session, keys.camera_calibration(c.camera_id), CameraCalibration)
            for c in cameras
        }
        tf = Publisher(session, keys.TF, FrameTransforms)
        env = {**os.environ, "BIRDIE_ZENOH_ROUTER": endpoint}
        proc = subprocess.Popen(
            [sys.executable, "-m", "birdie.launch.cli", "tracker"],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            start_new_session=True,
        )
        sent: dict[int, int] = {}
        try:
            deadline = time.monotonic() + 20.0
            while not any(
                r.ok is not None
                for r in session.liveliness().get(keys.node_liveliness("tracker"), timeout=0.5)
            ):
                if time.monotonic() > deadline or proc.poll() is not None:
                    raise BenchmarkError("the tracker node did not come up")
            for _ in range(3):
                messages = [c.to_foxglove() for c in cameras]
                for camera, (calibration, _) in zip(cameras, messages, strict=True):
                    calibrations[camera.camera_id].put(calibration)
                tf.put(FrameTransforms(transforms=[transform for _, transform in messages]))
                time.sleep(0.1)
            messages = [[_raw_image(f) for f in pair] for pair in zip(*streams, strict=True)]
            tick = time.perf_counter()
            for pair, raw in zip(zip(*streams, strict=True), messages, strict=True):
                for frame, message in zip(pair, raw, strict=True):
                    sent[frame.stamp_ns] = time.time_ns()
                    images[frame.camera_id].put(message, stamp_ns=frame.stamp_ns)
                tick += 0.005
                time.sleep(max(0.0, tick - time.perf_counter()))
            time.sleep(0.5)
        finally:
            balls.close()
            try:
                os.killpg(proc.pid, signal.SIGINT)
                proc.wait(timeout=5.0)
            except (ProcessLookupError, subprocess.TimeoutExpired):
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(timeout=5.0)
    latencies = np.array([arrivals[s] - sent[s] for s in arrivals if s in sent]) / 1e6
    if latencies.size == 0:
        raise BenchmarkError("the tracker node published no observation")
    return {
        "observations": int(latencies.size),
        "groups_sent": count + 9,
        **percentile_summary(latencies, unit="ms", digits=3, count=False),
    }


def run(*, quick: bool) -> dict:
    """Frames/s of the detector and the naive peer at 640×480 and 1280×1024, one core."""
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        count, rounds = (60, 3) if quick else (300, 7)
        return {
            "threads": 1,
            "frames": count,
            "rounds": rounds,
            "640x480": _measure(640, 480, count=count, rounds=rounds),
            "1280x1024": _measure(1280, 1024, count=count, rounds=rounds),
            "goal_frames_per_s": {"640x480": 1500, "1280x1024": 400},
            "node_latency_640x480": _node_latency(100 if quick else 400),
        }
    finally:
        cv2.setNumThreads(threads)
