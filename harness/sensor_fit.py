"""Measures the camera tracker's detector on the rig's rendered frames, as a :class:`SensorModel`.

:func:`measure_sensor_model` runs the rig as the bus rig does (``birdie simrig --seed S``:
the default cameras, the shuttle parked until the first serve at ``first_serve_s``, a
serve every ``serve_interval_s`` after that, frames rendered on each camera's clock at
mid-exposure with the shuttle moved back from the tick's end along its velocity, the arm
and racket as occluders) with the arm held at home, and feeds every frame, the empty ones
the detector learns its background from included, to a
:class:`~birdie.drivers.camera.pipeline.TrackerPipeline` built as the tracker node builds
it from the published calibrations.

For each frame of a serve's flight whose marker centre projects into the image it records
the candidate nearest the centre's projection through the published calibration
(:meth:`~birdie.drivers.camera.calibration.CameraModel.project` of the position drawn), if
within :data:`MATCH_RADIUS_PX`; whether that candidate passes the triangulation's size
check (:func:`~birdie.drivers.camera.triangulate.visible_fraction` at the drawn position
inside ``[min_visible_fraction, max_size_ratio]``: a partly hidden marker's centroid is
pulled towards its visible part, and the tracker refuses it there); and the share of the
marker hidden by the arm and racket in front of it, ``1 − MarkerTruth.visible_fraction``
(the renderer's own coverage, averaged over the exposure's blur).

A candidate is *usable* when it is matched and passes the size check: the in-process episode
triangulates without a size check, so its ``occluded_coverage`` is where usable candidates
stop (:func:`step_threshold`), and ``detection_probability`` counts usable candidates in
the frames at or below it. ``pixel_sigma_px`` is 1.4826 · MAD of the usable candidates'
centroid errors (u and v of every camera pooled), ``reported_sigma_px`` the median σ the
detector reported with them.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
from dataclasses import asdict, dataclass
from typing import NamedTuple

import numpy as np

from birdie.drivers.camera.calibration import CameraModel
from birdie.drivers.camera.detect import DetectionResult
from birdie.drivers.camera.node_config import TrackerNodeConfig
from birdie.drivers.camera.pipeline import TrackerPipeline
from birdie.drivers.camera.source import Frame
from birdie.drivers.camera.triangulate import TriangulationConfig, visible_fraction
from birdie.harness.errors import HarnessError
from birdie.harness.sensor_model import SensorModel
from birdie.simrig.node_config import SimRigNodeConfig
from birdie.simrig.render import renderers_for
from birdie.simrig.rig import Rig, ServoCommand
from birdie.simrig.serve import Serve

#: A candidate this close to the marker centre's projection is the marker [px].
MATCH_RADIUS_PX = 3.0
#: Edges of the coverage bins reported [share of the marker hidden].
COVERAGE_EDGES = (0.0, 1e-9, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0)
#: A serve still in flight this long after its launch ends the measurement [s].
MAX_FLIGHT_S = 20.0
_MAD_TO_SIGMA = 1.4826


class FrameRecord(NamedTuple):
    """One in-view flight frame: camera index; coverage in [0, 1]; matched (a candidate
    within MATCH_RADIUS_PX); usable (matched and passing the size check); error (u, v) of
    the matched candidate minus the projection [px] (NaN if unmatched); its reported σ [px]."""

    camera: int
    coverage: float
    matched: bool
    usable: bool
    error_u: float
    error_v: float
    sigma_px: float


@dataclass(frozen=True)
class CameraFit:
    """One camera's usable candidates at coverage ≤ the fitted ``occluded_coverage``.

    frames: such frames; detections: those with a usable candidate; bias_px, std_px,
    robust_sigma_px: mean, plain std and 1.4826 · MAD of the centroid error per axis
    (u, v) [px]; median_reported_sigma_px: median of the candidates' ``sigma_px`` [px].
    """

    camera_id: str
    frames: int
    detections: int
    bias_px: tuple[float, float]
    std_px: tuple[float, float]
    robust_sigma_px: tuple[float, float]
    median_reported_sigma_px: float


@dataclass(frozen=True)
class CoverageBin:
    """In-view flight frames with coverage in [low, high) (the last bin includes 1):
    frames; matched and usable candidates; median |error| of the matched ones [px] (None: none)."""

    low: float
    high: float
    frames: int
    matched: int
    usable: int
    median_error_px: float | None


@dataclass(frozen=True)
class SensorFit:
    """A measured :class:`SensorModel` and the figures behind it.

    model: the fit. serves, seed: what was run. match_radius_px: see MATCH_RADIUS_PX.
    frames_rendered: every frame fed to the tracker (idle and learning frames included).
    frames_in_view: flight frames with the marker centre inside the image.
    frames_occluded: those with any coverage (> 0).
    frames_considered: in view with coverage ≤ model.occluded_coverage; detections: those
    with a usable candidate; matched_detections: those with any matched candidate.
    unmatched_candidates: candidates farther than match_radius_px in in-view flight frames.
    pixel_bias_px, pixel_std_px: mean and plain std of the pooled centroid errors (u, v) [px].
    detector_coverage_limit: the step threshold of matched candidates (the detector alone;
    None: no matched candidate was lost); model.occluded_coverage is that of usable ones. cameras: per-camera figures;
    coverage_bins: the detection rates by coverage.
    """

    model: SensorModel
    serves: int
    seed: int
    match_radius_px: float
    frames_rendered: int
    frames_in_view: int
    frames_occluded: int
    frames_considered: int
    detections: int
    matched_detections: int
    unmatched_candidates: int
    pixel_bias_px: tuple[float, float]
    pixel_std_px: tuple[float, float]
    detector_coverage_limit: float | None
    cameras: tuple[CameraFit, ...]
    coverage_bins: tuple[CoverageBin, ...]


def step_threshold(coverage: np.ndarray, ok: np.ndarray) -> float | None:
    """The coverage c that best predicts ``ok`` as ``coverage ≤ c``.

    coverage: (n,) shares in [0, 1]; ok: (n,) bool. Minimises the frames predicted wrongly;
    c lies midway between neighbouring observed coverages (0 or 1 at the ends); ties go to
    the smallest c. None when no frame fails above the lowest coverage seen (the threshold
    is then not measured).
    """
    order = np.argsort(coverage, kind="stable")
    values, good = np.asarray(coverage, float)[order], np.asarray(ok, bool)[order]
    distinct = np.unique(values)
    if not np.any(~good & (values > distinct[0])):
        return None
    cuts = np.concatenate([[0.0], 0.5 * (distinct[:-1] + distinct[1:]), [1.0]])
    above = np.searchsorted(values, cuts, side="right")
    good_above = np.concatenate([np.cumsum(good[::-1])[::-1], [0]])[above]
    bad_below = np.concatenate([[0], np.cumsum(~good)])[above]
    return float(cuts[int(np.argmin(good_above + bad_below))])


class _Run(NamedTuple):
    """What one measurement saw: the in-view flight frames, every frame fed to the tracker,
    candidates farther than MATCH_RADIUS_PX in in-view flight frames, the camera ids."""

    records: list[FrameRecord]
    frames_rendered: int
    unmatched_candidates: int
    camera_ids: tuple[str, ...]


def _run(serves: int, seed: int) -> _Run:
    """Run the rig as the bus rig does, with the tracker on every frame (see the module)."""
    config = SimRigNodeConfig.from_params({"seed": seed})
    rig = Rig(config.rig)
    machine = config.rig.serve.launch_position
    rig.reset(Serve(position=(machine[0], machine[1], 0.0), velocity=(0.0,) * 3, aim=(0, 0)))
    renderers = renderers_for(config.cameras)
    models = [
        CameraModel.from_foxglove(
            r.camera.calibration_message(0), r.camera.frame_transform_message(0)
        )
        for r in renderers
    ]
    pipeline = TrackerPipeline(models, config=TrackerNodeConfig().pipeline)
    rngs = [np.random.default_rng((seed, 7, k)) for k in range(len(renderers))]
    absent = [r.camera.position_world - r.camera.rotation_world_camera[:, 2] for r in renderers]
    hold = ServoCommand.hold(config.rig.arm.home_position)
    next_frame = [0] * len(renderers)
    records: list[FrameRecord] = []
    tick = landed = rendered = unmatched = 0
    in_flight, launch_ns, launched_ns = False, round(config.first_serve_s * 1e9), 0
    while landed < serves:
        rig.step(hold)
        tick += 1
        tick_ns = tick * config.period_ns
        if in_flight and rig.done:
            in_flight, landed = False, landed + 1
        elif in_flight and tick_ns - launched_ns > MAX_FLIGHT_S * 1e9:
            raise HarnessError(f"serve {landed} still in flight after {MAX_FLIGHT_S} s")
        if not in_flight and landed < serves and tick_ns >= launch_ns:
            rig.launch()
            in_flight, launched_ns = True, tick_ns
            launch_ns = tick_ns + round(config.serve_interval_s * 1e9)
        if not any(
            r.camera.mid_exposure_ns(i) <= tick_ns
            for r, i in zip(renderers, next_frame, strict=True)
        ):
            continue
        truth, occluders = rig.truth(), rig.occluders()
        for k, renderer in enumerate(renderers):
            camera = renderer.camera
            while camera.mid_exposure_ns(next_frame[k]) <= tick_ns:
                index = next_frame[k]
                mid_ns = camera.mid_exposure_ns(index)
                flying = in_flight and mid_ns >= launched_ns
                position = absent[k]
                if flying:
                    position = (
                        truth.shuttle_position + (mid_ns - tick_ns) * 1e-9 * truth.shuttle_velocity
                    )
                frame = renderer.render(index, position, truth.shuttle_velocity, occluders, rngs[k])
                next_frame[k] += 1
                if frame.dropped:
                    continue
                rendered += 1
                outcome = pipeline.process(
                    Frame(camera.camera_id, frame.stamp_ns, index, frame.image)
                )
                if flying and frame.marker.in_image:
                    record, extra = _record(
                        k,
                        models[k],
                        position,
                        frame.marker.visible_fraction,
                        outcome.detections,
                        pipeline.config.triangulation,
                        config.cameras.marker_radius_m,
                    )
                    records.append(record)
                    unmatched += extra
    return _Run(records, rendered, unmatched, tuple(m.camera_id for m in models))


def _record(
    index: int,
    model: CameraModel,
    position: np.ndarray,
    visible: float,
    detections: DetectionResult | None,
    sizes: TriangulationConfig,
    radius_m: float,
) -> tuple[FrameRecord, int]:
    """The frame's record and its count of candidates farther than MATCH_RADIUS_PX.

    index: camera index; model: its published calibration; position: (3,) the shuttle as
    drawn [m]; visible: the renderer's ``MarkerTruth.visible_fraction``; detections: the
    frame's candidates; sizes: the pipeline's triangulation settings (the size check);
    radius_m: the marker's radius [m].
    """
    u, v = model.project(position[None, :])[0].tolist()
    candidates = detections.candidates if detections is not None else ()
    gaps = [math.hypot(c.u - u, c.v - v) for c in candidates]
    unmatched = sum(gap > MATCH_RADIUS_PX for gap in gaps)
    coverage = 1.0 - visible
    if not gaps or min(gaps) > MATCH_RADIUS_PX:
        nan = math.nan
        return FrameRecord(index, coverage, False, False, nan, nan, nan), unmatched
    c = candidates[int(np.argmin(gaps))]
    shown = visible_fraction(model, position, c.coverage_px, radius_m)
    usable = bool(sizes.min_visible_fraction <= shown <= sizes.max_size_ratio)
    return FrameRecord(index, coverage, True, usable, c.u - u, c.v - v, c.sigma_px), unmatched


def _robust_sigma(values: np.ndarray) -> float:
    return float(_MAD_TO_SIGMA * np.median(np.abs(values - np.median(values))))


def _camera_fit(index: int, camera_id: str, considered: list[FrameRecord]) -> CameraFit:
    """Camera ``index``'s figures over its considered frames; raises if none was usable."""
    own = [r for r in considered if r.camera == index]
    usable = [r for r in own if r.usable]
    if not usable:
        raise HarnessError(f"camera {camera_id!r} gave no usable candidate in {len(own)} frames")
    errors = np.array([(r.error_u, r.error_v) for r in usable])
    return CameraFit(
        camera_id=camera_id,
        frames=len(own),
        detections=len(usable),
        bias_px=(float(errors[:, 0].mean()), float(errors[:, 1].mean())),
        std_px=(float(errors[:, 0].std()), float(errors[:, 1].std())),
        robust_sigma_px=(_robust_sigma(errors[:, 0]), _robust_sigma(errors[:, 1])),
        median_reported_sigma_px=float(np.median([r.sigma_px for r in usable])),
    )


def _bins(records: list[FrameRecord]) -> tuple[CoverageBin, ...]:
    bins = []
    for low, high in itertools.pairwise(COVERAGE_EDGES):
        inside = [
            r for r in records if low <= r.coverage < high or (high == 1.0 and r.coverage == 1.0)
        ]
        errors = [math.hypot(r.error_u, r.error_v) for r in inside if r.matched]
        bins.append(
            CoverageBin(
                low=low,
                high=high,
                frames=len(inside),
                matched=sum(r.matched for r in inside),
                usable=sum(r.usable for r in inside),
                median_error_px=float(np.median(errors)) if errors else None,
            )
        )
    return tuple(bins)


def measure_sensor_model(*, serves: int, seed: int) -> SensorFit:
    """Measure the detector over ``serves`` serves of the rig seeded ``seed`` (see the module).

    Raises HarnessError for serves < 1 or seed < 0, when a camera gives no usable candidate,
    and when the occlusion threshold is not measured (no frame lost the marker to the arm
    or racket).
    """
    if not (isinstance(serves, int) and serves >= 1):
        raise HarnessError(f"`serves` must be an integer ≥ 1, got {serves!r}")
    if not (isinstance(seed, int) and seed >= 0):
        raise HarnessError(f"`seed` must be an integer ≥ 0, got {seed!r}")
    run = _run(serves, seed)
    records = run.records
    coverage = np.array([r.coverage for r in records])
    limit = step_threshold(coverage, np.array([r.usable for r in records]))
    if limit is None:
        raise HarnessError(
            f"no usable candidate was lost to the arm or racket in {len(records)} frames in view "
            f"({int(np.sum(coverage > 0.0))} partly hidden): the occlusion threshold is not "
            "measured; run more serves"
        )
    detector_limit = step_threshold(coverage, np.array([r.matched for r in records]))
    considered = [r for r in records if r.coverage <= limit]
    usable = [r for r in considered if r.usable]
    errors = np.array([(r.error_u, r.error_v) for r in usable])
    cameras = tuple(
        _camera_fit(k, camera_id, considered) for k, camera_id in enumerate(run.camera_ids)
    )
    model = SensorModel(
        pixel_sigma_px=_robust_sigma(errors.ravel()),
        reported_sigma_px=float(np.median([r.sigma_px for r in usable])),
        detection_probability=len(usable) / len(considered),
        occluded_coverage=limit,
    )
    return SensorFit(
        model=model,
        serves=serves,
        seed=seed,
        match_radius_px=MATCH_RADIUS_PX,
        frames_rendered=run.frames_rendered,
        frames_in_view=len(records),
        frames_occluded=int(np.sum(coverage > 0.0)),
        frames_considered=len(considered),
        detections=len(usable),
        matched_detections=sum(r.matched for r in considered),
        unmatched_candidates=run.unmatched_candidates,
        pixel_bias_px=tuple(errors.mean(axis=0).tolist()),
        pixel_std_px=tuple(errors.std(axis=0).tolist()),
        detector_coverage_limit=detector_limit,
        cameras=cameras,
        coverage_bins=_bins(records),
    )


def main() -> None:
    """``python -m birdie.harness.sensor_fit``: measure the detector and print the fit as JSON."""
    parser = argparse.ArgumentParser(description=main.__doc__)
    parser.add_argument("--serves", type=int, default=10, help="serves to measure over (≥ 1)")
    parser.add_argument("--seed", type=int, default=123, help="rig seed (serves, camera noise)")
    args = parser.parse_args()
    fit = measure_sensor_model(serves=args.serves, seed=args.seed)
    print(json.dumps(asdict(fit), indent=2))


if __name__ == "__main__":
    main()
