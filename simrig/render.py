"""Marker rendering: what a rig camera sees of the shuttle, frame by frame.

Each frame starts from the camera's static background (the hall, court lines and net;
:mod:`birdie.simrig.camera_background`), draws the optional distractor and clutter blobs
(:mod:`birdie.simrig.camera_defects`, as is the gain applied before the noise), then the
shuttle as a bright sphere at its apparent size, smeared along its image motion during the exposure, with
the arm and racket capsules drawn dark where they lie in its region (in front of the
shuttle they hide it: a per-pixel depth test of the viewing ray against each capsule).
Pixel noise comes from a precomputed Gaussian tile shifted by a random offset each
frame, so only the marker's region of interest is computed per frame.

The marker's intensity is an anti-aliased disc (a 1 px linear edge ramp, radially
symmetric, so its intensity centroid is the projected centre) averaged over sample
positions spaced <= 0.5 px along the exposure's image path. Projection uses exactly the
published calibration (``Camera.project``, i.e. ``cv2.projectPoints`` with K, D, rvec,
tvec).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import cv2
import numpy as np
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage

from birdie.bus.images import mono8_image
from birdie.simrig.camera_background import cached_background
from birdie.simrig.camera_config import CameraSetConfig, RigCameraError
from birdie.simrig.camera_defects import FrameDefects, apply_gain, clutter, draw_blob
from birdie.simrig.cameras import (
    Camera,
    clip_segments_to_front,
    point_segment_distances,
    ray_capsule_coverage,
)


class Occluder(NamedTuple):
    """A capsule that hides the shuttle (arm link, racket head), world frame.

    p0, p1: axis ends (3,) [m]; radius [m] > 0. Any (p0, p1, radius) triple is accepted
    where an Occluder is expected.
    """

    p0: np.ndarray
    p1: np.ndarray
    radius: float


_NOISE_MARGIN = 64
_ROI_PAD = 2
_MAX_BLUR_SAMPLES = 64


@dataclass(frozen=True)
class MarkerTruth:
    """Where the shuttle is in a frame, for tests and evaluation (not published).

    centre_px: (2,) projection of the mid-exposure position [px];
    radius_px: apparent radius [px]; depth_m: depth in the camera frame [m];
    in_image: the centre is in front of the camera and inside the image;
    visible_fraction: share of the marker's intensity not hidden by occluders, in [0, 1]
        (0 when not in the image).
    """

    centre_px: np.ndarray
    radius_px: float
    depth_m: float
    in_image: bool
    visible_fraction: float


@dataclass(frozen=True)
class RenderedFrame:
    """One camera frame.

    camera_id: the camera; frame_index: frame counter of the camera;
    stamp_ns: the frame's stamp on the rig clock [ns]: mid-exposure, early by the camera's
        stamp jitter when it has one (``stamp_ns - stamp_error_ns`` is mid-exposure);
    dropped: the frame was lost (the rig must not publish it); image is then None;
    image: (height, width) uint8 mono8, or None when dropped;
    marker: ground truth of the shuttle in this frame.
    """

    camera_id: str
    frame_index: int
    stamp_ns: int
    dropped: bool
    image: np.ndarray | None
    marker: MarkerTruth
    stamp_error_ns: int = 0


class _NoiseTiles:
    """Gaussian noise of std sigma split in a positive and a negative uint8 tile."""

    def __init__(self, width: int, height: int, sigma: float, rng: np.random.Generator) -> None:
        noise = np.round(rng.normal(0.0, sigma, (height + _NOISE_MARGIN, width + _NOISE_MARGIN)))
        self.positive = np.clip(noise, 0, 255).astype(np.uint8)
        self.negative = np.clip(-noise, 0, 255).astype(np.uint8)
        self.width, self.height = width, height

    def apply(self, image: np.ndarray, offset: np.ndarray) -> None:
        """Add the tile window at ``offset`` (row, column) to ``image`` in place, saturating."""
        r, c = int(offset[0]), int(offset[1])
        window = (slice(r, r + self.height), slice(c, c + self.width))
        cv2.add(image, self.positive[window], dst=image)
        cv2.subtract(image, self.negative[window], dst=image)


def _disc_coverage(
    us: np.ndarray, vs: np.ndarray, centres: np.ndarray, radius: float
) -> np.ndarray:
    """Mean anti-aliased coverage (len(vs), len(us)) of discs of ``radius`` [px] at centres (n, 2)."""
    du = us[None, None, :] - centres[:, 0, None, None]
    dv = vs[None, :, None] - centres[:, 1, None, None]
    distance = np.sqrt(du * du + dv * dv)
    return np.clip(radius + 0.5 - distance, 0.0, 1.0).mean(axis=0)


def _roi(
    points: np.ndarray, reach: float, width: int, height: int
) -> tuple[int, int, int, int] | None:
    """Integer pixel box (u0, u1, v0, v1), end-exclusive, covering points (n, 2) ± reach, clipped."""
    u0 = max(0, math.floor(points[:, 0].min() - reach))
    u1 = min(width, math.ceil(points[:, 0].max() + reach) + 1)
    v0 = max(0, math.floor(points[:, 1].min() - reach))
    v1 = min(height, math.ceil(points[:, 1].max() + reach) + 1)
    if u0 >= u1 or v0 >= v1:
        return None
    return u0, u1, v0, v1


class CameraRenderer:
    """Renders one camera's frames.

    camera: the calibrated camera; marker_radius_m: shuttle sphere radius [m];
    marker_intensity, occluder_intensity: grey levels [0, 255].
    """

    def __init__(
        self,
        camera: Camera,
        *,
        marker_radius_m: float,
        marker_intensity: float,
        occluder_intensity: float,
    ) -> None:
        self.camera = camera
        self.marker_radius_m = float(marker_radius_m)
        self.marker_intensity = float(marker_intensity)
        self.occluder_intensity = float(occluder_intensity)
        config = camera.config
        self.background = cached_background(camera)
        self._noise = (
            _NoiseTiles(
                camera.width,
                camera.height,
                config.noise_sigma,
                np.random.default_rng((config.background_seed, 1)),
            )
            if config.noise_sigma > 0.0
            else None
        )
        self._clutter = clutter(config)
        self._defects = FrameDefects(config)
        self._focal = 0.5 * (camera.K[0, 0] + camera.K[1, 1])
        self._cone_margin = 1.1 * math.sqrt(2.0) * camera.undistortion_stretch

    def render(
        self,
        frame_index: int,
        shuttle_position: np.ndarray,
        shuttle_velocity: np.ndarray,
        occluders: Sequence[Occluder],
        rng: np.random.Generator,
    ) -> RenderedFrame:
        """Render frame ``frame_index``.

        shuttle_position, shuttle_velocity: (3,) world state at the frame's mid-exposure
            instant ``camera.mid_exposure_ns(frame_index)`` [m], [m/s];
        occluders: world capsules (p0 (3,), p1 (3,), radius) of arm links and racket head;
        rng: draws the drop decision and the noise offset (the same draws whether or not
            the frame is dropped, so a drop never changes later frames).
        """
        if not isinstance(frame_index, int | np.integer) or frame_index < 0:
            raise RigCameraError(f"frame_index must be an integer >= 0, got {frame_index!r}")
        position = np.asarray(shuttle_position, dtype=float).reshape(3)
        velocity = np.asarray(shuttle_velocity, dtype=float).reshape(3)
        if not (np.all(np.isfinite(position)) and np.all(np.isfinite(velocity))):
            raise RigCameraError(
                f"shuttle state must be finite, got position {position}, velocity {velocity}"
            )
        config = self.camera.config
        dropped = bool(rng.random() < config.drop_probability)
        offset = rng.integers(0, _NOISE_MARGIN + 1, size=2)
        stamp_ns = self.camera.mid_exposure_ns(frame_index)
        gain, stamp_error_ns = self._defects.draw()
        canvas = self.background.copy()
        if config.distractor is not None:
            self._draw_distractor(canvas, stamp_ns * 1e-9)
        for blob in self._clutter:
            draw_blob(canvas, blob.centre_at(stamp_ns * 1e-9), blob.radius_px, blob.intensity)
        marker = self._draw_marker(canvas, position, velocity, occluders)
        apply_gain(canvas, gain, config.brightness)
        if self._noise is not None:
            self._noise.apply(canvas, offset)
        return RenderedFrame(
            camera_id=self.camera.camera_id,
            frame_index=frame_index,
            stamp_ns=stamp_ns + stamp_error_ns,
            dropped=dropped,
            image=None if dropped else canvas,
            marker=marker,
            stamp_error_ns=stamp_error_ns,
        )

    def _draw_distractor(self, canvas: np.ndarray, time_s: float) -> None:
        distractor = self.camera.config.distractor
        centre = distractor.centre_at(time_s)[None, :]
        box = _roi(centre, distractor.radius_px + _ROI_PAD, self.camera.width, self.camera.height)
        if box is None:
            return
        u0, u1, v0, v1 = box
        alpha = _disc_coverage(
            np.arange(u0, u1, dtype=float),
            np.arange(v0, v1, dtype=float),
            centre,
            distractor.radius_px,
        )
        region = canvas[v0:v1, u0:u1].astype(np.float64)
        canvas[v0:v1, u0:u1] = np.rint(region + alpha * (distractor.intensity - region))

    def _draw_marker(
        self,
        canvas: np.ndarray,
        position: np.ndarray,
        velocity: np.ndarray,
        occluders: Sequence[Occluder],
    ) -> MarkerTruth:
        camera = self.camera
        half = 0.5 * camera.config.exposure_s * velocity
        view = position - camera.position_world
        down = camera.rotation_world_camera[:, 1]
        side = np.array(
            [
                view[1] * down[2] - view[2] * down[1],
                view[2] * down[0] - view[0] * down[2],
                view[0] * down[1] - view[1] * down[0],
            ]
        )
        side *= self.marker_radius_m / max(math.sqrt(side @ side), 1e-12)
        points = np.array([position, position - half, position + half, position + side])
        projected = camera.project(points)
        centre = projected.pixels[0]
        depth = float(projected.depth[0])
        if not np.all(projected.valid[:3]):
            return MarkerTruth(
                centre_px=centre, radius_px=0.0, depth_m=depth, in_image=False, visible_fraction=0.0
            )
        radius = float(np.linalg.norm(projected.pixels[3] - centre))
        start, end = projected.pixels[1], projected.pixels[2]
        samples = int(min(_MAX_BLUR_SAMPLES, max(1, math.ceil(2.0 * np.linalg.norm(end - start)))))
        path = start + ((np.arange(samples) + 0.5) / samples)[:, None] * (end - start)
        in_image = bool(projected.in_image[0])
        box = _roi(path, radius + _ROI_PAD, camera.width, camera.height)
        fraction = 0.0
        if box is not None:
            local = camera.world_to_camera(points[:3])
            flat = local[:, :2] / local[:, 2:]
            cone = float(np.max(np.linalg.norm(flat[1:] - flat[0], axis=1)))
            cone += self._cone_margin * (radius + _ROI_PAD + 1.0) / self._focal
            front, behind = self._occluder_coverage(box, flat[0], cone, depth, occluders)
            fraction = self._composite(canvas, box, path, radius, front, behind)
        return MarkerTruth(
            centre_px=centre,
            radius_px=radius,
            depth_m=depth,
            in_image=in_image,
            visible_fraction=fraction if in_image else 0.0,
        )

    def _composite(
        self,
        canvas: np.ndarray,
        box: tuple[int, int, int, int],
        path: np.ndarray,
        radius: float,
        front: np.ndarray | None,
        behind: np.ndarray | None,
    ) -> float:
        """Draw capsules behind, the marker, capsules in front into ``box``; return the visible share."""
        u0, u1, v0, v1 = box
        alpha = _disc_coverage(
            np.arange(u0, u1, dtype=float), np.arange(v0, v1, dtype=float), path, radius
        )
        region = canvas[v0:v1, u0:u1].astype(np.float64)
        dark = self.occluder_intensity
        if behind is not None:
            region += behind * (dark - region)
        region += alpha * (self.marker_intensity - region)
        total = float(alpha.sum())
        visible = total
        if front is not None:
            region += front * (dark - region)
            visible = float((alpha * (1.0 - front)).sum())
        canvas[v0:v1, u0:u1] = np.rint(region)
        return visible / total if total > 0.0 else 0.0

    def _occluder_coverage(
        self,
        box: tuple[int, int, int, int],
        centre_ray: np.ndarray,
        cone: float,
        marker_depth: float,
        occluders: Sequence[Occluder],
    ) -> tuple[np.ndarray | None, np.ndarray | None]:
        """Coverage (h, w) of the ROI by capsules in front of and behind the marker (None: none).

        centre_ray: the marker's undistorted normalised image point (2,); cone: a radius
        around it, in the same units, that holds the whole ROI (capsules farther away
        are skipped before any per-pixel work).
        """
        if not occluders:
            return None, None
        p0 = np.array([o[0] for o in occluders], dtype=float).reshape(-1, 3)
        p1 = np.array([o[1] for o in occluders], dtype=float).reshape(-1, 3)
        radii = np.array([o[2] for o in occluders], dtype=float)
        if not (math.isfinite(float(p0.sum() + p1.sum())) and np.all(radii > 0.0)):
            raise RigCameraError(
                "occluders must have finite ends and radius > 0, got "
                f"p0 {p0.tolist()}, p1 {p1.tolist()}, radius {radii.tolist()}"
            )
        a, b, keep = clip_segments_to_front(
            self.camera.world_to_camera(p0), self.camera.world_to_camera(p1)
        )
        za, zb = np.where(keep, a[:, 2], 1.0), np.where(keep, b[:, 2], 1.0)
        gap = point_segment_distances(centre_ray, a[:, :2] / za[:, None], b[:, :2] / zb[:, None])
        near = keep & (gap <= cone + 1.5 * radii / np.minimum(za, zb))
        if not np.any(near):
            return None, None
        candidates = list(zip(a[near], b[near], radii[near].tolist(), strict=True))
        u0, u1, v0, v1 = box
        corners = np.array([[u0, v0], [u1 - 1, v0], [u0, v1 - 1], [u1 - 1, v1 - 1]], dtype=float)
        corner_rays = self.camera.normalized_rays(corners)[:, :2]
        h, w = v1 - v0, u1 - u0
        sx = np.linspace(0.0, 1.0, w) if w > 1 else np.zeros(1)
        sy = np.linspace(0.0, 1.0, h) if h > 1 else np.zeros(1)
        top = corner_rays[0] + sx[:, None] * (corner_rays[1] - corner_rays[0])
        bottom = corner_rays[2] + sx[:, None] * (corner_rays[3] - corner_rays[2])
        xy = top[None, :, :] + sy[:, None, None] * (bottom - top)[None, :, :]
        rays = np.concatenate([xy, np.ones((h, w, 1))], axis=2)
        front = np.zeros((h, w))
        behind = np.zeros((h, w))
        for a, b, radius in candidates:
            coverage, hit_depth = ray_capsule_coverage(rays, a, b, radius, self._focal)
            is_front = hit_depth < marker_depth
            np.maximum(front, np.where(is_front, coverage, 0.0), out=front)
            np.maximum(behind, np.where(is_front, 0.0, coverage), out=behind)
        return (front if front.any() else None), (behind if behind.any() else None)


def renderers_for(config: CameraSetConfig) -> tuple[CameraRenderer, ...]:
    """One renderer per camera of ``config``, in order."""
    return tuple(
        CameraRenderer(
            Camera(camera),
            marker_radius_m=config.marker_radius_m,
            marker_intensity=config.marker_intensity,
            occluder_intensity=config.occluder_intensity,
        )
        for camera in config.cameras
    )


def to_raw_image(frame: RenderedFrame, stamp_ns: int | None = None) -> RawImage:
    """Foxglove ``RawImage`` (mono8, step = width) of a frame, stamped ``stamp_ns`` (default: mid-exposure).

    Raises RigCameraError for a dropped frame, which has no image to publish.
    """
    if frame.dropped or frame.image is None:
        raise RigCameraError(
            f"frame {frame.frame_index} of camera {frame.camera_id!r} was dropped; nothing to publish"
        )
    stamp = frame.stamp_ns if stamp_ns is None else stamp_ns
    return mono8_image(frame.camera_id, frame.image, stamp)
