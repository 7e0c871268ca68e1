"""Marker detection in one camera's mono8 frames: candidates with sub-pixel centroids.

Method, chosen for speed (``benchmarks/tracker.py`` measures it against a naive
full-frame threshold + ``cv2.connectedComponentsWithStats``):

1. Foreground = I − B, saturating (``cv2.subtract``), against a background B: the
   per-pixel median of the first ``background_frames`` frames, then a running average
   updated every ``background_update_interval`` frames (time constant interval / rate
   frames, 2.5 s by default at 200 Hz), one band of 1/interval of the rows per frame.
   The marker is brighter than what it covers, so the signed difference ignores dark
   occluders (arm, racket), and a textured background costs nothing: one SIMD
   subtraction, ~10 µs at 640×480 here, and ~5 µs per frame for the update. With ``background_frames=0`` the detector thresholds plain brightness
   instead (fastest, but any bright background texture becomes a candidate).
2. Threshold at ``max(threshold, noise_sigmas · σ)`` (σ: pixel noise estimated while
   learning the background) and count foreground pixels; an empty mask ends the search.
3. Blobs from ``cv2.findContours`` (external contours): on a sparse 640×480 mask it takes
   ~35 µs here where ``cv2.connectedComponentsWithStats`` takes ~2 ms (single thread), and
   a 4× downsampled pre-search would itself cost more (``cv2.resize`` INTER_AREA ~110 µs,
   plus components on the small image ~120 µs) and lose markers of 1-2 px radius; a search
   window around the predicted position, when given, shrinks every step to the window.
4. Per blob, in its bounding box only: size gate on the pixel count, shape gate on a
   moment-based circularity A²/(2π(μ20 + μ02 + A/6)) (1 for a filled disc, robust for
   blobs of a few pixels where a contour perimeter is not) and on the axis ratio (motion
   blur stretches the disc), then the centroid weighted by the estimated coverage
   (I − B)/(peak − B), which is exact for an anti-aliased or blurred uniform marker over a
   textured background.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import cv2
import numpy as np

from birdie.drivers.camera import compiled
from birdie.drivers.camera.errors import CameraConfigError, FrameFormatError

_KERNEL_3X3 = np.ones((3, 3), dtype=np.uint8)
#: Variance of a uniform unit pixel about its centre, per axis [px²].
_PIXEL_VARIANCE = 1.0 / 12.0


@dataclass(frozen=True, kw_only=True)
class DetectorConfig:
    """Marker detector settings.

    threshold: minimum foreground I − B of a marker pixel [grey levels], in [1, 254].
    noise_sigmas: the threshold is raised to this many noise σ, >= 0.
    noise_sigma: pixel noise σ [grey levels] for the centroid uncertainty; None: estimate it
        from the background frames (2.0 when thresholding plain brightness).
    min_area_px, max_area_px: accepted blob size [px] (pixels above threshold).
    min_circularity: moment circularity gate in [0, 1] (1 = disc).
    max_aspect: axis-ratio gate >= 1 (blur elongates the marker).
    background_frames: frames whose median is the background; 0 thresholds brightness.
    background_update_interval: frames between running-average background updates; 0 = never.
    background_update_rate: weight of the new frame in an update, in (0, 1].
    max_foreground_fraction: above this fraction of the searched area the scene is taken
        to have changed (light, camera moved): no candidates, and after
        ``relearn_after_overflow`` such frames in a row the background is learned again.
    max_candidates: at most this many candidates per frame, best score first.
    window_fallback: search the full frame when a search window holds no candidate (a blob
        cut by the window's edge always sends the search to the full frame).
    """

    threshold: int = 40
    noise_sigmas: float = 6.0
    noise_sigma: float | None = None
    min_area_px: int = 3
    max_area_px: int = 5000
    min_circularity: float = 0.5
    max_aspect: float = 4.0
    background_frames: int = 9
    background_update_interval: int = 25
    background_update_rate: float = 0.05
    max_foreground_fraction: float = 0.02
    relearn_after_overflow: int = 100
    max_candidates: int = 8
    window_fallback: bool = True

    def __post_init__(self) -> None:
        checks = [
            ("threshold", 1 <= self.threshold <= 254, "in [1, 254]"),
            ("noise_sigmas", self.noise_sigmas >= 0, ">= 0"),
            ("noise_sigma", self.noise_sigma is None or self.noise_sigma > 0, "None or > 0"),
            ("min_area_px", self.min_area_px >= 1, ">= 1"),
            ("max_area_px", self.max_area_px >= self.min_area_px, ">= min_area_px"),
            ("min_circularity", 0 <= self.min_circularity <= 1, "in [0, 1]"),
            ("max_aspect", self.max_aspect >= 1, ">= 1"),
            ("background_frames", self.background_frames >= 0, ">= 0"),
            ("background_update_interval", self.background_update_interval >= 0, ">= 0"),
            ("background_update_rate", 0 < self.background_update_rate <= 1, "in (0, 1]"),
            ("max_foreground_fraction", 0 < self.max_foreground_fraction <= 1, "in (0, 1]"),
            ("relearn_after_overflow", self.relearn_after_overflow >= 1, ">= 1"),
            ("max_candidates", self.max_candidates >= 1, ">= 1"),
        ]
        for name, ok, allowed in checks:
            if not ok:
                raise CameraConfigError(
                    f"DetectorConfig.{name} = {getattr(self, name)!r} must be {allowed}"
                )


class SearchWindow(NamedTuple):
    """A rectangle to search [px]: centre (u, v) and half sizes."""

    u: float
    v: float
    half_width: float
    half_height: float


@dataclass(frozen=True, slots=True)
class Candidate:
    """One marker candidate in distorted pixel coordinates.

    u, v: coverage-weighted centroid [px]. area_px: pixels above threshold.
    circularity: moment circularity (1 = disc). aspect: axis ratio >= 1.
    contrast: peak I − B [grey levels]. score: confidence in [0, 1].
    sigma_px: standard deviation of the centroid from pixel noise alone [px].
    coverage_px: the blob's summed coverage, i.e. its visible area in pixels (motion blur
        spreads it but keeps the sum; occlusion reduces it).
    """

    u: float
    v: float
    area_px: int
    circularity: float
    aspect: float
    contrast: float
    score: float
    sigma_px: float
    coverage_px: float


class DetectionResult(NamedTuple):
    """Candidates of one frame, best first, and how they were searched.

    mode: "learning" (background not yet known), "window", "full", or "overflow" (too much
    foreground: scene change). foreground_px: pixels above threshold in the searched area.
    """

    candidates: tuple[Candidate, ...]
    mode: str
    foreground_px: int


def _touches(
    box: tuple[int, int, int, int], shape: tuple[int, int], inner: tuple[bool, bool, bool, bool]
) -> bool:
    """Whether a bounding box (x, y, w, h) touches an edge of a window that is not the image's."""
    x, y, w, h = box
    height, width = shape
    left, top, right, bottom = inner
    return (
        (left and x == 0)
        or (top and y == 0)
        or (right and x + w == width)
        or (bottom and y + h == height)
    )


def per_pixel_median(frames: list[np.ndarray]) -> np.ndarray:
    """Per-pixel median (H, W) uint8 of frames (H, W) uint8 (upper median for an even count).

    Odd-even transposition sort with ``cv2.min``/``cv2.max``: n passes of SIMD
    compare-exchanges, a few ms for 9 frames at 640×480 where ``np.median`` takes ~80 ms
    (a pause that would drop a dozen 200 Hz frames).
    """
    rows = [frame.copy() for frame in frames]
    spare = np.empty_like(rows[0])
    for sweep in range(len(rows)):
        for i in range(sweep % 2, len(rows) - 1, 2):
            cv2.min(rows[i], rows[i + 1], dst=spare)
            cv2.max(rows[i], rows[i + 1], dst=rows[i + 1])
            rows[i], spare = spare, rows[i]
    return rows[len(rows) // 2]


class MarkerDetector:
    """Finds bright disc markers in the frames of one camera of size ``width`` × ``height``."""

    def __init__(self, *, width: int, height: int, config: DetectorConfig | None = None) -> None:
        if width <= 0 or height <= 0:
            raise CameraConfigError(f"detector image size must be > 0, got {width}x{height}")
        compiled.warm_up()
        self.width, self.height = width, height
        self.config = config or DetectorConfig()
        self._learning: list[np.ndarray] = []
        self._background: np.ndarray | None = None
        self._background_f32: np.ndarray | None = None
        self._noise_sigma = self.config.noise_sigma or 2.0
        self._threshold = self.config.threshold
        self._frames_since_update = 0
        self._overflow_run = 0
        self.relearned = 0

    @property
    def background(self) -> np.ndarray | None:
        """The background image (H, W) uint8, or None while learning or in brightness mode."""
        return self._background

    @property
    def noise_sigma(self) -> float:
        """Pixel noise σ used for thresholds and centroid uncertainty [grey levels]."""
        return self._noise_sigma

    @property
    def threshold(self) -> int:
        """Effective foreground threshold [grey levels]."""
        return self._threshold

    @property
    def learning(self) -> bool:
        """True until the background model is ready."""
        return self.config.background_frames > 0 and self._background is None

    def reset_background(self) -> None:
        """Forget the background and learn it again from the next frames."""
        self._learning.clear()
        self._background = None
        self._background_f32 = None

    def detect(self, image: np.ndarray, window: SearchWindow | None = None) -> DetectionResult:
        """Marker candidates in ``image`` (H, W) uint8, searched in ``window`` if given.

        Raises FrameFormatError if the image does not match the detector's size or dtype.
        """
        if image.ndim != 2 or image.dtype != np.uint8 or image.shape != (self.height, self.width):
            raise FrameFormatError(
                f"image is {image.shape} {image.dtype}; the detector expects "
                f"({self.height}, {self.width}) uint8 (mono8)"
            )
        if self.learning:
            self._learn(image)
            return DetectionResult((), "learning", 0)
        result = None
        if window is not None:
            rect = self._window_rect(window)
            if rect is not None:
                result = self._search(image, rect, "window")
                if result is not None and not result.candidates and self.config.window_fallback:
                    result = None
        if result is None:
            result = self._search(image, (0, 0, self.width, self.height), "full")
        self._after_frame(image, result)
        return result

    def _learn(self, image: np.ndarray) -> None:
        self._learning.append(image.copy())
        if len(self._learning) < self.config.background_frames:
            return
        frames, self._learning = self._learning, []
        self._background = per_pixel_median(frames)
        self._background_f32 = self._background.astype(np.float32)
        if self.config.noise_sigma is None and len(frames) > 1:
            stack = np.stack([frame[::4, ::4] for frame in frames]).astype(np.float32)
            residual = stack - self._background_f32[::4, ::4]
            mad = float(np.median(np.abs(residual)))
            # Median of an odd number of frames has zero residual in one frame per pixel.
            correction = len(stack) / (len(stack) - 1) if len(stack) % 2 else 1.0
            self._noise_sigma = max(0.5, 1.4826 * mad * correction)
        noise_threshold = int(np.ceil(self.config.noise_sigmas * self._noise_sigma))
        self._threshold = int(min(254, max(self.config.threshold, noise_threshold)))

    def _after_frame(self, image: np.ndarray, result: DetectionResult) -> None:
        if result.mode == "overflow":
            self._overflow_run += 1
            if (
                self._overflow_run >= self.config.relearn_after_overflow
                and self._background is not None
            ):
                self._overflow_run = 0
                self.relearned += 1
                self.reset_background()
            return
        self._overflow_run = 0
        interval = self.config.background_update_interval
        if self._background is None or interval == 0:
            return
        # One band of rows per frame, each row once per `interval` frames: the same update
        # per pixel as a full-frame pass every interval-th frame, whose ~120 us (640×480)
        # would land on the latency of one frame in `interval`.
        band = self._frames_since_update % interval
        self._frames_since_update = band + 1
        rows = -(-self.height // interval)
        y0, y1 = band * rows, min(self.height, (band + 1) * rows)
        if y0 >= y1:
            return
        # Every pixel, the marker's too: a passing marker adds rate × contrast once and
        # fades, while things that stay (a lamp switched on, an arm parked, a ghost left
        # by either) join or leave the background within interval / rate frames.
        average = self._background_f32[y0:y1]
        cv2.accumulateWeighted(image[y0:y1], average, self.config.background_update_rate)
        cv2.convertScaleAbs(average, dst=self._background[y0:y1])

    def _window_rect(self, window: SearchWindow) -> tuple[int, int, int, int] | None:
        x0 = max(0, int(np.floor(window.u - window.half_width)))
        y0 = max(0, int(np.floor(window.v - window.half_height)))
        x1 = min(self.width, int(np.ceil(window.u + window.half_width)) + 1)
        y1 = min(self.height, int(np.ceil(window.v + window.half_height)) + 1)
        if x1 - x0 < 3 or y1 - y0 < 3:
            return None
        return x0, y0, x1, y1

    def _search(
        self, image: np.ndarray, rect: tuple[int, int, int, int], mode: str
    ) -> DetectionResult | None:
        """Candidates in ``rect``; None when a blob touches an inner edge of a window (cut off)."""
        x0, y0, x1, y1 = rect
        region = image[y0:y1, x0:x1]
        background = None if self._background is None else self._background[y0:y1, x0:x1]
        foreground = region if background is None else cv2.subtract(region, background)
        _, mask = cv2.threshold(foreground, self._threshold - 1, 255, cv2.THRESH_BINARY)
        count = cv2.countNonZero(mask)
        if count == 0:
            return DetectionResult((), mode, 0)
        if count > self.config.max_foreground_fraction * self.width * self.height:
            return DetectionResult((), "overflow", count)
        contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        candidates = []
        inner = (x0 > 0, y0 > 0, x1 < self.width, y1 < self.height)
        for contour in contours:
            if mode == "window" and _touches(cv2.boundingRect(contour), mask.shape, inner):
                return None
            candidate = self._measure(region, background, mask, contour, x0, y0)
            if candidate is not None:
                candidates.append(candidate)
        candidates.sort(key=lambda c: c.score, reverse=True)
        return DetectionResult(tuple(candidates[: self.config.max_candidates]), mode, count)

    def _measure(
        self,
        region: np.ndarray,
        background: np.ndarray | None,
        mask: np.ndarray,
        contour: np.ndarray,
        x_offset: int,
        y_offset: int,
    ) -> Candidate | None:
        config = self.config
        bx, by, bw, bh = cv2.boundingRect(contour)
        if bw * bh < config.min_area_px or min(bw, bh) * min(bw, bh) > 2 * config.max_area_px:
            return None
        height, width = mask.shape
        x0, y0 = max(0, bx - 2), max(0, by - 2)
        x1, y1 = min(width, bx + bw + 2), min(height, by + bh + 2)
        support = np.zeros((y1 - y0, x1 - x0), dtype=np.uint8)
        cv2.drawContours(support, [contour], -1, 255, thickness=cv2.FILLED, offset=(-x0, -y0))
        pixels = region[y0:y1, x0:x1]
        if background is None:
            cv2.bitwise_and(support, mask[y0:y1, x0:x1], dst=support)
            halo = cv2.dilate(support, _KERNEL_3X3)
            outside = pixels[halo == 0]
            level = np.full(pixels.shape, np.median(outside) if outside.size else 0, np.float32)
        else:
            level = background[y0:y1, x0:x1].astype(np.float32)
        # In one compiled pass: the support ∩ foreground, its area and central moments; the
        # coverage (intensity − level) / max(peak − level, threshold) in [0, 1] on the halo
        # (the support dilated by 3×3), its moments and the halo's.
        (area, mu20, mu02, mu11, peak, total, m10, m01, n_halo, sx, sy, sxx, syy, mean_span,
         mean_level) = compiled.blob_moments(
            pixels, level, support, mask[y0:y1, x0:x1], self._threshold
        )  # fmt: skip
        if not config.min_area_px <= area <= config.max_area_px:
            return None
        mu20 = mu20 / area + _PIXEL_VARIANCE
        mu02 = mu02 / area + _PIXEL_VARIANCE
        mu11 = mu11 / area
        circularity = area / (2 * math.pi * (mu20 + mu02))
        spread = math.sqrt(((mu20 - mu02) / 2) ** 2 + mu11**2)
        major, minor = (mu20 + mu02) / 2 + spread, (mu20 + mu02) / 2 - spread
        aspect = math.sqrt(major / max(minor, 1e-9))
        if circularity < config.min_circularity or aspect > config.max_aspect:
            return None
        if total <= 0:
            return None
        cu, cv = m10 / total, m01 / total
        # Noise of coverage is σ/span per pixel: var(cu) = Σ (σ/span)² (x − cu)² / total²,
        # with Σ over the halo (x − cu)² = Σ (x − hu)² + n (hu − cu)².
        hu, hv = sx / n_halo, sy / n_halo
        spread_u = (sxx - n_halo * hu * hu) + n_halo * (hu - cu) ** 2
        spread_v = (syy - n_halo * hv * hv) + n_halo * (hv - cv) ** 2
        sigma = self._noise_sigma / mean_span * math.sqrt((spread_u + spread_v) / 2) / total
        contrast = peak - mean_level
        score = min(1.0, circularity) * min(1.0, contrast / (2.0 * self._threshold))
        return Candidate(
            u=float(cu + x0 + x_offset),
            v=float(cv + y0 + y_offset),
            area_px=int(area),
            circularity=float(circularity),
            aspect=aspect,
            contrast=contrast,
            score=float(score),
            sigma_px=float(sigma),
            coverage_px=float(total),
        )
