"""Settings of the tracker node, and how they are read from node parameters.

Parameters (launch file ``params`` or ``--params-json``): ``cameras`` (ids, default
["0", "1"]), ``lockstep``, ``participant``, ``queue_frames``, ``status_hz``,
``stale_after_s``, ``fault_hold_s``, ``incomplete_fault_fraction``,
``lockstep_frame_wait_s``, ``calibration`` (a calibration file, written by ``birdie
calibrate``, used instead of the bus's calibrations), ``image_size`` ([width, height]
[px] the file must calibrate at), and pipeline settings
``threshold``, ``background_frames``, ``gate_px``, ``gate_chi2``, ``min_sigma_px``
(pixel σ floor: 0.1 px by default, conservative for a lab; about 0.02-0.03 px makes the
covariance consistent on the rig's rendered frames), ``marker_radius_m`` (0.03; 0 turns
the size check off), ``search_window_px``, ``sync_tolerance_ms``, ``association``
("nearest" for synchronised cameras, "interpolate" for free-running ones).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from birdie.bus import keys
from birdie.bus.params import build_config
from birdie.drivers.camera.errors import CameraConfigError
from birdie.drivers.camera.pipeline import PipelineConfig

#: The pipeline settings a tracker's parameters offer flat, and the field each sets.
_PIPELINE_PARAMS = {
    "threshold": "pipeline.detector.threshold",
    "background_frames": "pipeline.detector.background_frames",
    "gate_px": "pipeline.triangulation.gate_px",
    "gate_chi2": "pipeline.triangulation.gate_chi2",
    "min_sigma_px": "pipeline.triangulation.min_sigma_px",
    "marker_radius_m": "pipeline.triangulation.marker_radius_m",
    "search_window_px": "pipeline.search_window_px",
    "sync_tolerance_ms": "pipeline.sync_tolerance_ns",
    "association": "pipeline.association",
}


@dataclass(frozen=True, kw_only=True)
class TrackerNodeConfig:
    """Tracker node settings.

    cameras: ids of the cameras to track with (>= 2). lockstep: acknowledge rig ticks.
    participant: lockstep participant name. queue_frames: frame queue capacity (>= 1).
    status_hz: status rate [Hz] (> 0). stale_after_s: a camera silent this long while
    another delivers is reported stopped [s] (> 0). fault_hold_s: a fault stays in the
    status this long after it last happened [s] (> 0). incomplete_fault_fraction: when
    more than this fraction of the frame groups closed since the last status (at least
    10) missed a camera, the status reports that the cameras do not pair (unsynchronised
    beyond the sync tolerance, or dropping frames), in (0, 1]. lockstep_frame_wait_s: how
    long a tick waits for a frame the rig's Clock counts for it [s] (> 0); after that the
    frame is taken as lost and the tick is acknowledged late (counted).
    calibration: path of a calibration file
    (:mod:`birdie.drivers.camera.calibration_file`) for every camera, checked at start and
    used instead of the calibrations and transforms on the bus; "" = take them from the bus.
    image_size: (width, height) [px] of the cameras' images, checked against the file at
    start; () = checked on the first frame only.
    pipeline: processing settings.
    """

    cameras: tuple[str, ...] = ("0", "1")
    lockstep: bool = False
    participant: str = "tracker"
    queue_frames: int = 8
    status_hz: float = 2.0
    stale_after_s: float = 1.0
    fault_hold_s: float = 2.0
    incomplete_fault_fraction: float = 0.5
    lockstep_frame_wait_s: float = 1.0
    calibration: str = ""
    image_size: tuple[int, ...] = ()
    pipeline: PipelineConfig = field(default_factory=PipelineConfig)

    def __post_init__(self) -> None:
        if len(set(self.cameras)) != len(self.cameras) or len(self.cameras) < 2:
            raise CameraConfigError(
                f"`cameras` must list >= 2 distinct ids, got {list(self.cameras)}"
            )
        for camera_id in self.cameras:
            try:
                keys.camera_image(camera_id)
            except ValueError as exc:
                raise CameraConfigError(f"`cameras`: {exc}") from exc
        if len(self.image_size) not in (0, 2) or not all(
            isinstance(v, int) and v > 0 for v in self.image_size
        ):
            raise CameraConfigError(
                f"`image_size` must be [width, height] in px (> 0) or empty, got {self.image_size!r}"
            )
        checks = [
            ("queue_frames", self.queue_frames >= 1, ">= 1"),
            ("status_hz", self.status_hz > 0, "> 0"),
            ("stale_after_s", self.stale_after_s > 0, "> 0"),
            ("fault_hold_s", self.fault_hold_s > 0, "> 0"),
            ("incomplete_fault_fraction", 0 < self.incomplete_fault_fraction <= 1, "in (0, 1]"),
            ("lockstep_frame_wait_s", self.lockstep_frame_wait_s > 0, "> 0"),
        ]
        for name, ok, allowed in checks:
            if not ok:
                raise CameraConfigError(f"`{name}` = {getattr(self, name)!r} must be {allowed}")

    @classmethod
    def from_params(cls, params: Mapping[str, Any]) -> TrackerNodeConfig:
        """Settings from node parameters; unknown names raise CameraConfigError listing the known ones."""
        return build_config(
            cls,
            params,
            error=CameraConfigError,
            what="tracker",
            flat=_PIPELINE_PARAMS,
            exclude=("pipeline",),
            convert={"cameras": _camera_ids, "sync_tolerance_ms": _ms_to_ns},
        )


def _camera_ids(ids: Any) -> tuple[str, ...]:
    return tuple(str(camera_id) for camera_id in ids)


def _ms_to_ns(milliseconds: Any) -> int:
    return round(float(milliseconds) * 1e6)
