"""What the camera tracker delivers per frame, as a statistical model of its detector.

The in-process episode does not render images: it projects the shuttle's true position
through each camera's published calibration and perturbs the pixel as the detector would,
then triangulates with the tracker's own code (:func:`birdie.drivers.camera.triangulate.
triangulate_best`). :class:`SensorModel` holds the per-camera figures of the detector
(:class:`~birdie.drivers.camera.detect.MarkerDetector` in the
:class:`~birdie.drivers.camera.pipeline.TrackerPipeline`) on frames rendered by the rig's
cameras; :mod:`birdie.harness.sensor_fit` measures them and a test checks that the shipped
defaults match a fresh measurement.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from birdie.harness.errors import HarnessError


@dataclass(frozen=True, kw_only=True)
class SensorModel:
    """The detector's output per camera frame, as measured on rendered frames.

    pixel_sigma_px: standard deviation of the detected centroid about the projection of
        the marker's true centre, per image axis [px], ≥ 0.
    reported_sigma_px: the centroid σ the detector reports with its candidates [px], > 0
        (``triangulate_best`` combines it with ``TriangulationConfig.min_sigma_px``, 0.1 px
        by default, which dominates it).
    detection_probability: chance that a frame in which the marker is in the image and not
        hidden by the arm or racket yields the marker as a candidate, in [0, 1].
    occluded_coverage: a marker whose disc is covered by the arm or racket beyond this
        share gives no usable candidate, in [0, 1]: the detector still finds its visible
        part up to ≈ 0.9, but the tracker's size check refuses a blob showing less than
        ``TriangulationConfig.min_visible_fraction`` (0.8) of the marker's disc, whose
        centroid is pulled towards the visible part.

    The defaults are ``python -m birdie.harness.sensor_fit --serves 10 --seed 123``: 7946
    frames with the marker in view of the two default cameras, the arm at home; 7867 of
    them at or below the coverage limit, every one detected. σ is 1.4826 · MAD; the plain
    std is 0.0147 px over the 7815 frames with nothing in front of the marker and
    0.021 / 0.016 px (u / v) with the 52 partly hidden ones, whose centroids are pulled up
    to 0.4 px; the bias is < 0.001 px.
    """

    pixel_sigma_px: float = 0.0133
    reported_sigma_px: float = 0.0082
    detection_probability: float = 1.0
    occluded_coverage: float = 0.18

    def __post_init__(self) -> None:
        if not (math.isfinite(self.pixel_sigma_px) and self.pixel_sigma_px >= 0.0):
            raise HarnessError(
                f"`pixel_sigma_px` must be finite and ≥ 0, got {self.pixel_sigma_px!r}"
            )
        if not (math.isfinite(self.reported_sigma_px) and self.reported_sigma_px > 0.0):
            raise HarnessError(
                f"`reported_sigma_px` must be finite and > 0, got {self.reported_sigma_px!r}"
            )
        for name in ("detection_probability", "occluded_coverage"):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0.0 <= value <= 1.0):
                raise HarnessError(f"`{name}` must be in [0, 1], got {value!r}")
