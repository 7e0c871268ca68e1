"""Rig camera rendering: time per camera frame (p50/p99) at 640x480 and 1280x1024, with and without noise and blur."""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from birdie.bus.stats import percentile_summary
from birdie.simrig.camera_config import default_camera_set
from birdie.simrig.render import renderers_for, to_raw_image

NAME = "simrig_render"


def _serve_path(frames: int, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """A drag-free serve from (8, 0.3, 3) towards the hitting plane: positions and velocities (frames, 3)."""
    t = np.arange(frames)[:, None] / rate_hz % 0.6
    start, velocity = np.array([8.0, 0.3, 3.0]), np.array([-12.0, -0.5, 1.0])
    gravity = np.array([0.0, 0.0, -9.81])
    return start + velocity * t + 0.5 * gravity * t * t, velocity + gravity * t


def _occluders(step: int) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """Eleven capsules as many as the rig's arm: base, a 7-link chain swinging near the
    hitting plane, racket handle and head (the renderer tests every one each frame)."""
    angle = 0.02 * step
    joints = [np.array([0.0, 0.0, 1.0])]
    for k in range(8):
        direction = np.array([0.6, 0.4 * np.sin(angle + k), 0.5 + 0.1 * k])
        joints.append(joints[-1] + 0.12 * direction / np.linalg.norm(direction))
    hand = joints[-1]
    head = hand + np.array([0.35, 0.3 * np.cos(angle), 0.2])
    capsules = [(np.array([0.0, 0.0, 0.0]), joints[0], 0.12)]
    capsules += [(joints[k], joints[k + 1], 0.06) for k in range(8)]
    capsules += [(hand, hand + 0.4 * (head - hand), 0.02), (hand + 0.6 * (head - hand), head, 0.11)]
    return capsules


def _time_renderer(width: int, height: int, *, noisy: bool, frames: int) -> dict[str, float]:
    config = default_camera_set(width=width, height=height)
    if not noisy:
        config = replace(
            config,
            cameras=tuple(replace(c, noise_sigma=0.0, exposure_s=0.0) for c in config.cameras),
        )
    renderer = renderers_for(config)[0]
    positions, velocities = _serve_path(frames, config.cameras[0].rate_hz)
    rng = np.random.default_rng(0)
    wall = np.empty(frames)
    cpu = np.empty(frames)
    visible = 0
    for index in range(frames):
        occluders = _occluders(index)
        start, start_cpu = time.perf_counter(), time.thread_time()
        frame = renderer.render(index, positions[index], velocities[index], occluders, rng)
        wall[index] = time.perf_counter() - start
        cpu[index] = time.thread_time() - start_cpu
        visible += frame.marker.in_image
    message_start = time.perf_counter()
    for _ in range(20):
        to_raw_image(frame)
    message_ms = (time.perf_counter() - message_start) / 20 * 1e3
    return {
        **percentile_summary(wall * 1e3, unit="ms", digits=4, count=False),
        **percentile_summary(cpu * 1e3, unit="ms", prefix="cpu_", digits=4, count=False),
        "marker_in_image_share": round(visible / frames, 3),
        "to_raw_image_ms": round(message_ms, 4),
    }


def run(*, quick: bool) -> dict:
    """Render one camera's frames of repeated serves (arm and racket capsules as occluders)."""
    frames = 300 if quick else 4000
    result: dict[str, object] = {
        "frames_per_case": frames,
        "target_p50_ms_640x480": 1.0,
        "note": "p50/p99 wall clock per frame; cpu_* is this thread's CPU time (excludes preemption by other processes)",
    }
    for width, height in ((640, 480), (1280, 1024)):
        for noisy in (True, False):
            label = f"{width}x{height}_{'noise_blur' if noisy else 'clean'}"
            result[label] = _time_renderer(width, height, noisy=noisy, frames=frames)
    return result
