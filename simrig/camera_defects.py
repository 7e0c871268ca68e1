"""Camera defects a lab has and the ideal rig does not: gain, clutter, stamp jitter; profiles.

Each defect is a :class:`~birdie.simrig.camera_config.CameraConfig` field whose default
leaves the frame untouched (lens distortion, exposure blur, dropped frames and the arm and
racket as occluders are fields of their own, drawn by :mod:`birdie.simrig.render`). The
defects draw from generators seeded by the camera's ``background_seed``, never from the
frame generator, so switching one on changes nothing else in any frame.

:func:`apply_profile` turns a camera set into a named profile: ``ideal`` (the rig's
default, unchanged) or ``realistic`` (:data:`REALISTIC`, the values a lab camera shows).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from birdie.simrig.camera_config import (
    CameraConfig,
    CameraConfigError,
    CameraSetConfig,
    DistractorConfig,
)

#: The realistic profile's camera fields (applied to every camera; the distortion replaces
#: k1 only, keeping the camera's k2, p1, p2, k3).
REALISTIC = {
    "k1": -0.2,
    "exposure_s": 0.001,
    "gain_range": 0.2,
    "clutter_blobs": 5,
    "drop_probability": 0.005,
    "stamp_jitter_s": 0.0002,
}
PROFILES = ("ideal", "realistic")

_ROI_PAD = 2
_CLUTTER_EXCURSION_PX = 20.0


def apply_profile(cameras: CameraSetConfig, profile: str) -> CameraSetConfig:
    """``cameras`` under the named profile (see :data:`PROFILES`). In ``realistic`` the
    clutter blobs are the size of the marker at the watch volume's middle; the arm and
    racket are drawn as occluders in every profile."""
    if profile not in PROFILES:
        raise CameraConfigError(f"`profile` must be one of {PROFILES}, got {profile!r}")
    if profile == "ideal":
        return cameras
    middle = 0.5 * (np.array(cameras.watch_volume.minimum) + np.array(cameras.watch_volume.maximum))
    changed = []
    for config in cameras.cameras:
        distance = float(np.linalg.norm(middle - np.array(config.position)))
        fields = {k: v for k, v in REALISTIC.items() if k != "k1"}
        changed.append(
            dataclasses.replace(
                config,
                distortion=(REALISTIC["k1"], *config.distortion[1:]),
                clutter_radius_px=cameras.marker_radius_m * config.fx / distance,
                **fields,
            )
        )
    return dataclasses.replace(cameras, cameras=tuple(changed))


def clutter(config: CameraConfig) -> tuple[DistractorConfig, ...]:
    """The camera's clutter blobs: ``clutter_blobs`` marker-like bright spots, seeded by
    ``background_seed``, each drifting up to 20 px on a sine of period 0.5–3 s (reflections
    and lamps seen past people moving), so a background model does not absorb them."""
    rng = np.random.default_rng((config.background_seed, 2))
    blobs = []
    for _ in range(config.clutter_blobs):
        centre = rng.uniform([0.0, 0.0], [config.width - 1.0, config.height - 1.0])
        blobs.append(
            DistractorConfig(
                centre_px=tuple(centre.tolist()),
                radius_px=config.clutter_radius_px,
                intensity=float(rng.uniform(220.0, 255.0)),
                amplitude_px=tuple(rng.uniform(-1.0, 1.0, 2) * _CLUTTER_EXCURSION_PX),
                period_s=float(rng.uniform(0.5, 3.0)),
            )
        )
    return tuple(blobs)


class FrameDefects:
    """Per-frame draws of one camera's gain and stamp error (its own seeded generator)."""

    def __init__(self, config: CameraConfig) -> None:
        self.config = config
        self._rng = np.random.default_rng((config.background_seed, 3))

    def draw(self) -> tuple[float, int]:
        """The next frame's gain (in [1 - gain_range, 1 + gain_range]) and stamp error [ns]
        (in [-stamp_jitter_s, 0])."""
        gain, error = 1.0, 0
        if self.config.gain_range > 0.0:
            gain = float(
                self._rng.uniform(1.0 - self.config.gain_range, 1.0 + self.config.gain_range)
            )
        if self.config.stamp_jitter_s > 0.0:
            error = -round(float(self._rng.uniform(0.0, self.config.stamp_jitter_s)) * 1e9)
        return gain, error


def apply_gain(canvas: np.ndarray, gain: float, brightness: float) -> None:
    """``canvas`` (mono8) ← clip(gain · canvas + brightness) in place, rounded."""
    if gain == 1.0 and brightness == 0.0:
        return
    scaled = canvas.astype(np.float64) * gain + brightness
    canvas[...] = np.clip(np.rint(scaled), 0, 255).astype(np.uint8)


def draw_blob(canvas: np.ndarray, centre: np.ndarray, radius: float, intensity: float) -> None:
    """Blend an anti-aliased disc (1 px edge ramp) of ``radius`` [px] at ``centre`` (2,)
    [px] and grey level ``intensity`` into ``canvas`` (mono8) in place."""
    height, width = canvas.shape
    reach = radius + _ROI_PAD
    u0, u1 = max(0, math.floor(centre[0] - reach)), min(width, math.ceil(centre[0] + reach) + 1)
    v0, v1 = max(0, math.floor(centre[1] - reach)), min(height, math.ceil(centre[1] + reach) + 1)
    if u0 >= u1 or v0 >= v1:
        return
    du = np.arange(u0, u1, dtype=float)[None, :] - centre[0]
    dv = np.arange(v0, v1, dtype=float)[:, None] - centre[1]
    alpha = np.clip(radius + 0.5 - np.sqrt(du * du + dv * dv), 0.0, 1.0)
    region = canvas[v0:v1, u0:u1].astype(np.float64)
    canvas[v0:v1, u0:u1] = np.rint(region + alpha * (intensity - region))
