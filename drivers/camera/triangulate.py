"""From per-camera marker candidates to one 3D observation with covariance.

(Which frames go together is decided in :mod:`birdie.drivers.camera.association`.)

* :func:`triangulate` solves one choice of pixels: linear DLT on undistorted normalized
  points (any number of views; for two it equals ``cv2.triangulatePoints``), then
  Gauss-Newton on the distorted-pixel reprojection error, weighted by each pixel's σ.
  The covariance is (Jᵀ W J)⁻¹ at the solution: pixel noise propagated to first order
  through the triangulation (the Jacobian of the weighted least-squares estimate).
* :func:`triangulate_best` chooses among several candidates per camera (distractors,
  reflections): every combination is tried with a cheap DLT first, the consistent ones are
  refined and gated on the reprojection error (in pixels and as χ² against the pixel σ),
  and the one using the most cameras, then the smallest χ², wins.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import cv2
import numpy as np

from birdie.drivers.camera.calibration import CameraModel
from birdie.drivers.camera.errors import CameraConfigError


@dataclass(frozen=True, kw_only=True)
class TriangulationConfig:
    """Triangulation settings.

    gate_px: largest reprojection error accepted in any camera [px], > 0.
    gate_chi2: largest Σ (residual / σ)² accepted, > 0 (σ: each pixel's σ with the
        min_sigma_px floor; with two cameras the χ² has one degree of freedom, so 25 is a
        5σ gate). It catches a centroid pulled off by a blob merged with the marker, which
        the pixel gate alone lets through.
    min_views: cameras needed for a 3D point, >= 2.
    max_candidates_per_camera: best-scored candidates tried per camera, >= 1.
    max_refinements: combinations refined after the DLT pre-gate, >= 1.
    refine_iterations: Gauss-Newton iterations, >= 0 (0: DLT only).
    min_sigma_px: floor on each pixel's σ (renderer, blur and calibration error) [px], > 0.
    min_depth_m: the point must be at least this far in front of every camera [m], > 0.
    marker_radius_m: radius of the spherical marker [m]; each blob's visible area over the
        disc the marker would show at the triangulated depth must lie in
        [min_visible_fraction, max_size_ratio]: a partly hidden marker (its centroid is
        pulled towards the visible part, consistently in all cameras, so the reprojection
        gates cannot see it) and merged or oversized blobs give no point. 0: no size check.
    """

    gate_px: float = 2.0
    gate_chi2: float = 25.0
    min_views: int = 2
    max_candidates_per_camera: int = 4
    max_refinements: int = 3
    refine_iterations: int = 5
    min_sigma_px: float = 0.1
    min_depth_m: float = 0.1
    marker_radius_m: float = 0.03
    min_visible_fraction: float = 0.8
    max_size_ratio: float = 2.5

    def __post_init__(self) -> None:
        checks = [
            ("gate_px", self.gate_px > 0, "> 0"),
            ("gate_chi2", self.gate_chi2 > 0, "> 0"),
            ("min_views", self.min_views >= 2, ">= 2"),
            ("max_candidates_per_camera", self.max_candidates_per_camera >= 1, ">= 1"),
            ("max_refinements", self.max_refinements >= 1, ">= 1"),
            ("refine_iterations", self.refine_iterations >= 0, ">= 0"),
            ("min_sigma_px", self.min_sigma_px > 0, "> 0"),
            ("min_depth_m", self.min_depth_m > 0, "> 0"),
            ("marker_radius_m", self.marker_radius_m >= 0, ">= 0 (0: no size check)"),
            ("min_visible_fraction", 0 <= self.min_visible_fraction <= 1, "in [0, 1]"),
            ("max_size_ratio", self.max_size_ratio >= 1, ">= 1"),
        ]
        for name, ok, allowed in checks:
            if not ok:
                raise CameraConfigError(
                    f"TriangulationConfig.{name} = {getattr(self, name)!r} must be {allowed}"
                )


class PixelObservation(NamedTuple):
    """One marker position in one camera: distorted pixel (u, v), its σ [px], and the
    blob's visible area [px²] (0: unknown, no size check)."""

    u: float
    v: float
    sigma_px: float
    coverage_px: float = 0.0


class Triangulation(NamedTuple):
    """A triangulated point.

    position: (3,) world [m]; covariance: (3, 3) [m²] from the pixel σ;
    residuals_px: (n, 2) reprojection residuals, projected minus observed [px];
    rms_px: RMS reprojection error over the n cameras [px]; chi2: Σ (residual/σ)².
    """

    position: np.ndarray
    covariance: np.ndarray
    residuals_px: np.ndarray
    rms_px: float
    chi2: float


@dataclass(frozen=True)
class Observation3D:
    """A 3D marker observation in the world frame.

    stamp_ns: mid-exposure stamp of the frames used [ns]; position: (3,) [m];
    covariance: (3, 3) [m²]; reprojection_error_px: RMS over the cameras used [px];
    camera_ids: cameras used; candidate_indices: which candidate of each camera.
    """

    stamp_ns: int
    position: np.ndarray
    covariance: np.ndarray
    reprojection_error_px: float
    camera_ids: tuple[str, ...]
    candidate_indices: tuple[int, ...]


class BestTriangulation(NamedTuple):
    """The outcome of :func:`triangulate_best`: an observation, or None and why.

    reason: "ok", "too_few_views" (fewer than min_views cameras have a candidate),
    "gated" (no combination passed the reprojection and depth gates) or "size" (the
    consistent ones had a blob of the wrong size: partly hidden or merged).
    """

    observation: Observation3D | None
    reason: str


def dlt(cameras: Sequence[CameraModel], normalized: np.ndarray) -> np.ndarray | None:
    """Linear triangulation (3,) [m] of normalized image points (n, 2), n >= 2; None if degenerate."""
    rows = np.empty((2 * len(cameras), 4))
    for index, (camera, (x, y)) in enumerate(zip(cameras, normalized, strict=True)):
        extrinsic = camera.extrinsic
        rows[2 * index] = x * extrinsic[2] - extrinsic[0]
        rows[2 * index + 1] = y * extrinsic[2] - extrinsic[1]
    _, _, vt = cv2.SVDecomp(rows)
    homogeneous = vt[3]
    if abs(homogeneous[3]) < 1e-12:
        return None
    return homogeneous[:3] / homogeneous[3]


def triangulate(
    cameras: Sequence[CameraModel],
    pixels: Sequence[PixelObservation],
    *,
    iterations: int = 5,
    initial: np.ndarray | None = None,
) -> Triangulation | None:
    """Triangulate one pixel per camera (distorted coordinates) and propagate its σ.

    cameras, pixels: n >= 2 of each, in the same order. iterations: Gauss-Newton steps.
    initial: (3,) starting point [m], e.g. a DLT already computed; default: the DLT of
    the undistorted pixels. Returns None if the views are degenerate (parallel rays).
    """
    position = initial
    if position is None:
        normalized = np.vstack(
            [c.undistort(np.array([[p.u, p.v]])) for c, p in zip(cameras, pixels, strict=True)]
        )
        position = dlt(cameras, normalized)
        if position is None:
            return None
    observed = np.array([(p.u, p.v) for p in pixels]).ravel()
    scale = np.repeat(1.0 / np.array([p.sigma_px for p in pixels]), 2)
    for _ in range(iterations):
        projected, jacobian = _project_all(cameras, position)
        weighted = jacobian * scale[:, None]
        normal = weighted.T @ weighted
        gradient = weighted.T @ ((projected - observed) * scale)
        try:
            delta = np.linalg.solve(normal, -gradient)
        except np.linalg.LinAlgError:
            return None
        position = position + delta
        if delta @ delta < 1e-20:
            break
    projected, jacobian = _project_all(cameras, position)
    weighted = jacobian * scale[:, None]
    try:
        covariance = np.linalg.inv(weighted.T @ weighted)
    except np.linalg.LinAlgError:
        return None
    residuals = (projected - observed).reshape(-1, 2)
    squared = np.sum(residuals**2, axis=1)
    return Triangulation(
        position=position,
        covariance=0.5 * (covariance + covariance.T),
        residuals_px=residuals,
        rms_px=float(np.sqrt(np.mean(squared))),
        chi2=float(np.sum(((projected - observed) * scale) ** 2)),
    )


def _project_all(
    cameras: Sequence[CameraModel], position: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Stacked distorted pixels (2n,) and Jacobians (2n, 3) of one point in n cameras."""
    projected = np.empty(2 * len(cameras))
    jacobian = np.empty((2 * len(cameras), 3))
    for index, camera in enumerate(cameras):
        pixel, block = camera.project_with_jacobian(position)
        projected[2 * index : 2 * index + 2] = pixel
        jacobian[2 * index : 2 * index + 2] = block
    return projected, jacobian


def triangulate_best(
    views: Mapping[str, tuple[CameraModel, Sequence[PixelObservation]]],
    *,
    stamp_ns: int,
    config: TriangulationConfig | None = None,
) -> BestTriangulation:
    """The most consistent 3D point from candidates in several cameras.

    views: camera id -> (camera model, its candidates best first; may be empty).
    stamp_ns: stamp given to the observation [ns].
    """
    config = config or TriangulationConfig()
    usable = {
        camera_id: (camera, list(candidates)[: config.max_candidates_per_camera])
        for camera_id, (camera, candidates) in views.items()
        if candidates
    }
    if len(usable) < config.min_views:
        return BestTriangulation(None, "too_few_views")
    normalized = {
        camera_id: camera.undistort(np.array([[c.u, c.v] for c in candidates]))
        for camera_id, (camera, candidates) in usable.items()
    }
    ids = sorted(usable)
    missized = False
    for size in range(len(ids), config.min_views - 1, -1):
        ranked = []
        for subset in itertools.combinations(ids, size):
            cameras = [usable[i][0] for i in subset]
            for choice in itertools.product(*(range(len(usable[i][1])) for i in subset)):
                points = np.array([normalized[i][k] for i, k in zip(subset, choice, strict=True)])
                ranking = _dlt_cost(cameras, points, config)
                if ranking is not None:
                    ranked.append((*ranking, subset, choice))
        ranked.sort(key=lambda entry: entry[0])
        best: tuple[Triangulation, tuple[str, ...], tuple[int, ...]] | None = None
        for _, initial, subset, choice in ranked[: config.max_refinements]:
            cameras = [usable[i][0] for i in subset]
            pixels = [
                _floored(usable[i][1][k], config) for i, k in zip(subset, choice, strict=True)
            ]
            solution = triangulate(
                cameras, pixels, iterations=config.refine_iterations, initial=initial
            )
            if solution is None or not _passes(cameras, solution, config):
                continue
            if not _sized(cameras, pixels, solution.position, config):
                missized = True
                continue
            if best is None or solution.chi2 < best[0].chi2:
                best = (solution, subset, choice)
        if best is not None:
            solution, subset, choice = best
            observation = Observation3D(
                stamp_ns=int(stamp_ns),
                position=solution.position,
                covariance=solution.covariance,
                reprojection_error_px=solution.rms_px,
                camera_ids=subset,
                candidate_indices=choice,
            )
            return BestTriangulation(observation, "ok")
    return BestTriangulation(None, "size" if missized else "gated")


def _floored(candidate: object, config: TriangulationConfig) -> PixelObservation:
    sigma = float(np.hypot(getattr(candidate, "sigma_px", 0.0), config.min_sigma_px))
    coverage = float(getattr(candidate, "coverage_px", 0.0))
    return PixelObservation(float(candidate.u), float(candidate.v), sigma, coverage)


def _dlt_cost(
    cameras: Sequence[CameraModel], points: np.ndarray, config: TriangulationConfig
) -> tuple[float, np.ndarray] | None:
    """The DLT point and its largest undistorted reprojection error [px]; None if it fails the pre-gate."""
    position = dlt(cameras, points)
    if position is None:
        return None
    worst = 0.0
    for camera, (x, y) in zip(cameras, points, strict=True):
        p_cam = camera.R_cw @ position + camera.t_cw
        if p_cam[2] < config.min_depth_m:
            return None
        error = np.hypot(p_cam[0] / p_cam[2] - x, p_cam[1] / p_cam[2] - y) * camera.K[0, 0]
        worst = max(worst, float(error))
    # Undistorted and distorted pixel errors differ by the local distortion scale.
    return (worst, position) if worst <= 2.0 * config.gate_px else None


def _passes(
    cameras: Sequence[CameraModel], solution: Triangulation, config: TriangulationConfig
) -> bool:
    if np.max(np.hypot(solution.residuals_px[:, 0], solution.residuals_px[:, 1])) > config.gate_px:
        return False
    if solution.chi2 > config.gate_chi2:
        return False
    return all(camera.depth(solution.position) >= config.min_depth_m for camera in cameras)


def visible_fraction(
    camera: CameraModel, position: np.ndarray, coverage_px: float, radius_m: float
) -> float:
    """A blob's visible area over the disc a sphere of ``radius_m`` at ``position`` would show.

    ~1 for a whole marker (blur keeps the summed coverage), below for a partly hidden one,
    well above for a merged blob or a larger distractor.
    """
    depth = camera.depth(position)
    focal = 0.5 * (camera.K[0, 0] + camera.K[1, 1])
    radius_px = focal * radius_m / np.sqrt(max(depth * depth - radius_m * radius_m, 1e-12))
    return coverage_px / (np.pi * radius_px * radius_px)


def _sized(
    cameras: Sequence[CameraModel],
    pixels: Sequence[PixelObservation],
    position: np.ndarray,
    config: TriangulationConfig,
) -> bool:
    if config.marker_radius_m == 0:
        return True
    for camera, pixel in zip(cameras, pixels, strict=True):
        if pixel.coverage_px > 0:
            fraction = visible_fraction(camera, position, pixel.coverage_px, config.marker_radius_m)
            if not config.min_visible_fraction <= fraction <= config.max_size_ratio:
                return False
    return True
