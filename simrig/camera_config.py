"""Configuration of the rig's cameras: intrinsics, distortion, pose, timing, image defects.

Everything is a frozen keyword-only dataclass checked at construction; an error names the
field and the allowed range. :class:`CameraSetConfig` also checks that every camera sees
the whole watch volume (the volume between the hitting plane and the net where the
tracker must follow the shuttle) and :func:`default_camera_set` places N cameras as a
lab would: high on the side walls behind the robot, looking past it towards the net.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import numpy as np

from birdie.bus.frames import DEFAULT_X_HIT, NET_X
from birdie.simrig.cameras import Camera, field_radius
from birdie.simrig.errors import SimRigConfigError, SimRigError

_CAMERA_ID = re.compile(r"^[A-Za-z0-9_-]{1,32}$")

#: Mild barrel distortion of a wide-angle machine-vision lens (k1, k2, p1, p2, k3).
DEFAULT_DISTORTION = (-0.11, 0.045, 0.0004, -0.0003, -0.006)

#: Default placement: an arc of cameras around (x, y) = pivot, behind and beside the robot.
_ARC_PIVOT = np.array([1.5, 0.0])
_ARC_RADIUS = 6.05
_ARC_HALF_ANGLE = math.radians(42.0)
_HEIGHT = 3.8


class RigCameraError(SimRigError):
    """Root of the rig cameras' errors (configuration, rendering input)."""


class CameraConfigError(RigCameraError, SimRigConfigError):
    """A camera or camera-set configuration is invalid (the message names the field)."""


def _vector(owner: object, attribute: str, size: int, name: str | None = None) -> None:
    """Check that ``owner.attribute`` is ``size`` finite numbers and store it as a float tuple."""
    value = getattr(owner, attribute)
    try:
        numbers = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        numbers = ()
    if len(numbers) != size or not all(math.isfinite(v) for v in numbers):
        raise CameraConfigError(
            f"`{name or attribute}` must be {size} finite numbers, got {value!r}"
        )
    object.__setattr__(owner, attribute, numbers)


def _in_range(name: str, value: float, low: float, high: float, *, open_low: bool = False) -> None:
    try:
        number = float(value)
    except (TypeError, ValueError):
        number = math.nan
    ok = math.isfinite(number) and (number > low if open_low else number >= low) and number <= high
    if not ok:
        bracket = "(" if open_low else "["
        raise CameraConfigError(f"`{name}` must be in {bracket}{low}, {high}], got {value!r}")


@dataclass(frozen=True, kw_only=True)
class DistractorConfig:
    """A bright blob that is not the shuttle (a lamp, a reflection), in image coordinates.

    centre_px: (u, v) mean position [px]; radius_px: blob radius [px];
    intensity: grey level [0, 255]; amplitude_px: (du, dv) sinusoidal excursion [px]
    (zeros: a static blob); period_s: period of the motion [s].
    """

    centre_px: tuple[float, float]
    radius_px: float = 4.0
    intensity: float = 240.0
    amplitude_px: tuple[float, float] = (0.0, 0.0)
    period_s: float = 1.0

    def __post_init__(self) -> None:
        _vector(self, "centre_px", 2, "distractor.centre_px")
        _vector(self, "amplitude_px", 2, "distractor.amplitude_px")
        _in_range("distractor.radius_px", self.radius_px, 0.0, 200.0, open_low=True)
        _in_range("distractor.intensity", self.intensity, 0.0, 255.0)
        _in_range("distractor.period_s", self.period_s, 0.0, 3600.0, open_low=True)

    def centre_at(self, time_s: float) -> np.ndarray:
        """Blob centre (2,) [px] at rig time ``time_s`` [s]."""
        phase = math.sin(2.0 * math.pi * time_s / self.period_s)
        return np.array(self.centre_px) + phase * np.array(self.amplitude_px)


@dataclass(frozen=True, kw_only=True)
class CameraConfig:
    """One camera.

    camera_id: name used in keys and frames (``camera_{id}``), [A-Za-z0-9_-]{1,32};
    position, look_at: optical centre and a point on the optical axis, world frame [m];
    up: world direction that appears upwards in the image;
    width, height: resolution [px]; fx, fy, cx, cy: intrinsics [px];
    distortion: plumb_bob (k1, k2, p1, p2, k3), radially monotonic over the image;
    rate_hz: frame rate [Hz]; phase_s: trigger offset of frame 0 [s], in [0, 1/rate);
    exposure_s: exposure time [s], in [0, 1/rate) (motion blur over this interval);
    noise_sigma: Gaussian pixel noise [grey levels]; drop_probability: chance that a frame
    is lost, in [0, 1); distractor: an optional non-shuttle bright blob;
    background_seed: seed of the procedural static background, the noise tiles and the
    defects below (their draws never touch the frame generator's, so turning a defect on
    changes no other frame content);
    gain_range: each frame's gain is drawn uniformly in [1 - gain_range, 1 + gain_range],
        in [0, 0.9] (0: unity gain, the frame untouched); brightness: grey levels added to
        every pixel after the gain, in [-100, 100];
    clutter_blobs: static bright blobs that look like markers, in [0, 64], at seeded
        positions; clutter_radius_px: their radius [px] (0.1, 200];
    stamp_jitter_s: each frame's stamp is early by a uniform draw in [0, stamp_jitter_s]
        [s], in [0, 1/rate) (never late, so no frame is stamped after the rig tick that
        publishes it).
    """

    camera_id: str
    position: tuple[float, float, float]
    look_at: tuple[float, float, float]
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)
    width: int = 640
    height: int = 480
    fx: float
    fy: float
    cx: float
    cy: float
    distortion: tuple[float, float, float, float, float] = DEFAULT_DISTORTION
    rate_hz: float = 200.0
    phase_s: float = 0.0
    exposure_s: float = 0.001
    noise_sigma: float = 2.0
    drop_probability: float = 0.0
    distractor: DistractorConfig | None = None
    background_seed: int = 0
    gain_range: float = 0.0
    brightness: float = 0.0
    clutter_blobs: int = 0
    clutter_radius_px: float = 2.5
    stamp_jitter_s: float = 0.0

    def __post_init__(self) -> None:
        if not isinstance(self.camera_id, str) or not _CAMERA_ID.match(self.camera_id):
            raise CameraConfigError(
                f"`camera_id` must match [A-Za-z0-9_-]{{1,32}}, got {self.camera_id!r}"
            )
        for name in ("width", "height"):
            value = getattr(self, name)
            if not isinstance(value, int) or not 16 <= value <= 8192:
                raise CameraConfigError(f"`{name}` must be an integer in [16, 8192], got {value!r}")
        _vector(self, "position", 3)
        _vector(self, "look_at", 3)
        _vector(self, "up", 3)
        _vector(self, "distortion", 5)
        forward = np.subtract(self.look_at, self.position)
        if np.linalg.norm(forward) < 1e-6:
            raise CameraConfigError("`look_at` must differ from `position`")
        up = np.asarray(self.up, float)
        sine = np.linalg.norm(np.cross(forward, up)) / (
            np.linalg.norm(forward) * np.linalg.norm(up) + 1e-300
        )
        if not sine > 1e-3:
            raise CameraConfigError("`up` must be non-zero and not parallel to look_at - position")
        _in_range("fx", self.fx, 0.0, 1e5, open_low=True)
        _in_range("fy", self.fy, 0.0, 1e5, open_low=True)
        _in_range("cx", self.cx, 0.0, self.width - 1.0)
        _in_range("cy", self.cy, 0.0, self.height - 1.0)
        _in_range("rate_hz", self.rate_hz, 0.0, 10000.0, open_low=True)
        period = 1.0 / self.rate_hz
        if not (math.isfinite(self.phase_s) and 0.0 <= self.phase_s < period):
            raise CameraConfigError(
                f"`phase_s` must be in [0, 1/rate_hz = {period}), got {self.phase_s!r}"
            )
        if not (math.isfinite(self.exposure_s) and 0.0 <= self.exposure_s < period):
            raise CameraConfigError(
                f"`exposure_s` must be in [0, 1/rate_hz = {period}), got {self.exposure_s!r}"
            )
        _in_range("noise_sigma", self.noise_sigma, 0.0, 50.0)
        if not (math.isfinite(self.drop_probability) and 0.0 <= self.drop_probability < 1.0):
            raise CameraConfigError(
                f"`drop_probability` must be in [0, 1), got {self.drop_probability!r}"
            )
        if not isinstance(self.background_seed, int) or self.background_seed < 0:
            raise CameraConfigError(
                f"`background_seed` must be an integer >= 0, got {self.background_seed!r}"
            )
        _in_range("gain_range", self.gain_range, 0.0, 0.9)
        _in_range("brightness", self.brightness, -100.0, 100.0)
        if not isinstance(self.clutter_blobs, int) or not 0 <= self.clutter_blobs <= 64:
            raise CameraConfigError(
                f"`clutter_blobs` must be an integer in [0, 64], got {self.clutter_blobs!r}"
            )
        _in_range("clutter_radius_px", self.clutter_radius_px, 0.1, 200.0)
        if not (math.isfinite(self.stamp_jitter_s) and 0.0 <= self.stamp_jitter_s < period):
            raise CameraConfigError(
                f"`stamp_jitter_s` must be in [0, 1/rate_hz = {period}), got {self.stamp_jitter_s!r}"
            )
        self._check_distortion_monotonic()

    def _check_distortion_monotonic(self) -> None:
        """Radial distortion must not fold back inside the image (else projection is ambiguous)."""
        k1, k2, _, _, k3 = self.distortion
        corners = np.array(
            [[0, 0], [self.width - 1, 0], [0, self.height - 1], [self.width - 1, self.height - 1]]
        )
        radius_image = float(
            np.max(
                np.hypot((corners[:, 0] - self.cx) / self.fx, (corners[:, 1] - self.cy) / self.fy)
            )
        )
        field = field_radius(np.array(self.distortion))
        r2 = field * field
        if (
            math.isfinite(field)
            and field * (1 + k1 * r2 + k2 * r2**2 + k3 * r2**3) < 1.05 * radius_image
        ):
            raise CameraConfigError(
                f"`distortion` {self.distortion} folds back before the image corner "
                f"(normalised radius {radius_image:.3f}); use milder k1, k2, k3"
            )


@dataclass(frozen=True, kw_only=True)
class WatchVolume:
    """Axis-aligned world box [m] every camera must see entirely (all 8 corners in the image)."""

    minimum: tuple[float, float, float] = (DEFAULT_X_HIT, -1.5, 0.5)
    maximum: tuple[float, float, float] = (NET_X, 1.5, 3.0)

    def __post_init__(self) -> None:
        _vector(self, "minimum", 3, "watch_volume.minimum")
        _vector(self, "maximum", 3, "watch_volume.maximum")
        if not all(lo < hi for lo, hi in zip(self.minimum, self.maximum, strict=True)):
            raise CameraConfigError(
                f"`watch_volume.minimum` {self.minimum} must be below `maximum` {self.maximum} on every axis"
            )

    def corners(self) -> np.ndarray:
        """The 8 corners (8, 3) [m]."""
        lo, hi = np.array(self.minimum), np.array(self.maximum)
        return np.array(
            [
                [(lo, hi)[i][0], (lo, hi)[j][1], (lo, hi)[k][2]]
                for i in (0, 1)
                for j in (0, 1)
                for k in (0, 1)
            ]
        )


@dataclass(frozen=True, kw_only=True)
class CameraSetConfig:
    """The rig's cameras and the marker they look for.

    cameras: two or more cameras with distinct ids, each seeing all of ``watch_volume``;
    marker_radius_m: radius of the bright sphere standing in for the shuttle [m];
    marker_intensity: grey level of the marker [0, 255];
    occluder_intensity: grey level of arm and racket where they are drawn [0, 255].
    """

    cameras: tuple[CameraConfig, ...]
    marker_radius_m: float = 0.03
    marker_intensity: float = 250.0
    occluder_intensity: float = 20.0
    watch_volume: WatchVolume = field(default_factory=WatchVolume)

    def __post_init__(self) -> None:
        if not isinstance(self.cameras, tuple) or len(self.cameras) < 2:
            raise CameraConfigError(
                "`cameras` must be a tuple of at least 2 CameraConfig (triangulation)"
            )
        ids = [c.camera_id for c in self.cameras]
        if len(set(ids)) != len(ids):
            raise CameraConfigError(f"`cameras` must have distinct camera_id values, got {ids}")
        _in_range("marker_radius_m", self.marker_radius_m, 0.0, 0.5, open_low=True)
        _in_range("marker_intensity", self.marker_intensity, 0.0, 255.0)
        _in_range("occluder_intensity", self.occluder_intensity, 0.0, 255.0)
        corners = self.watch_volume.corners()
        for index, config in enumerate(self.cameras):
            seen = Camera(config).project(corners)
            if not np.all(seen.in_image):
                bad = int(np.argmin(seen.in_image))
                raise CameraConfigError(
                    f"`cameras[{index}]` ({config.camera_id!r}) does not see the watch volume: corner "
                    f"{corners[bad].tolist()} projects to {np.round(seen.pixels[bad], 1).tolist()} "
                    f"(depth {seen.depth[bad]:.2f} m), outside {config.width}x{config.height}; "
                    "change position, look_at or fx/fy, or the watch_volume"
                )


def default_camera_set(
    *,
    count: int = 2,
    width: int = 640,
    height: int = 480,
    rate_hz: float = 200.0,
    exposure_s: float = 0.001,
    noise_sigma: float = 2.0,
    drop_probability: float = 0.0,
    distractor: DistractorConfig | None = None,
    watch_volume: WatchVolume | None = None,
) -> CameraSetConfig:
    """``count`` cameras placed as a lab would place them.

    The cameras sit 3.8 m high on an arc of radius 6.05 m around (1.5, 0) behind and
    beside the robot, from the left wall (-3.0, +4.05) to the right wall (-3.0, -4.05),
    evenly spaced, all aimed at (3.2, 0, 1.9) just beyond the net. With two cameras the
    rays meet at ≈ 86° at the hitting plane, ≈ 65° at the net and ≈ 40° at x = 8 m. The
    focal length is chosen so the watch volume and the approach beyond the net
    (x = 6.5 m, |y| <= 1.5 m, z in [1, 4] m) fill 85 % of the half-image;
    ``distractor`` (if given) goes to the first camera only. Ids are "0", "1", ...
    """
    if not isinstance(count, int) or not 2 <= count <= 16:
        raise CameraConfigError(f"`count` must be an integer in [2, 16], got {count!r}")
    volume = watch_volume or WatchVolume()
    target = np.array([3.2, 0.0, 1.9])
    framing = np.vstack([volume.corners(), [[6.5, y, z] for y in (-1.5, 1.5) for z in (1.0, 4.0)]])
    cameras = []
    for index in range(count):
        azimuth = math.pi - _ARC_HALF_ANGLE * (1.0 - 2.0 * index / (count - 1))
        position = np.array(
            [
                *(_ARC_PIVOT + _ARC_RADIUS * np.array([math.cos(azimuth), math.sin(azimuth)])),
                _HEIGHT,
            ]
        )
        cx, cy = (width - 1) / 2.0, (height - 1) / 2.0
        probe = CameraConfig(
            camera_id=str(index),
            position=tuple(position.tolist()),
            look_at=tuple(target.tolist()),
            width=width,
            height=height,
            fx=1.0,
            fy=1.0,
            cx=cx,
            cy=cy,
            distortion=(0.0,) * 5,
        )
        camera = Camera(probe)
        local = camera.world_to_camera(framing)
        spread = np.max(np.abs(local[:, :2] / local[:, 2:3]) / np.array([cx, cy]))
        focal = 0.85 / spread
        cameras.append(
            CameraConfig(
                camera_id=str(index),
                position=probe.position,
                look_at=probe.look_at,
                width=width,
                height=height,
                fx=focal,
                fy=focal,
                cx=cx + 3.1 * (index % 2 - 0.5) * width / 640,
                cy=cy - 2.3 * (index % 2 - 0.5) * height / 480,
                rate_hz=rate_hz,
                exposure_s=exposure_s,
                noise_sigma=noise_sigma,
                drop_probability=drop_probability,
                distractor=distractor if index == 0 else None,
                background_seed=1000 + index,
            )
        )
    return CameraSetConfig(cameras=tuple(cameras), watch_volume=volume)
