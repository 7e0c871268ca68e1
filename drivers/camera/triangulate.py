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
import math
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
    # Plain floats: at 2-4 cameras and 3 unknowns, numpy's per-call cost is most of the work.
    views = [(c, p.u, p.v, 1.0 / p.sigma_px) for c, p in zip(cameras, pixels, strict=True)]
    x, y, z = (float(value) for value in position)
    for _ in range(iterations):
        normal, gradient, _, _ = _normal_equations(views, x, y, z)
        delta = _solve_symmetric(normal, gradient)
        if delta is None:
            return None
        x, y, z = x - delta[0], y - delta[1], z - delta[2]
        if delta[0] * delta[0] + delta[1] * delta[1] + delta[2] * delta[2] < 1e-20:
            break
    normal, _, residuals, chi2 = _normal_equations(views, x, y, z)
    covariance = _inverse_symmetric(normal)
    if covariance is None:
        return None
    squared = [du * du + dv * dv for du, dv in residuals]
    return Triangulation(
        position=np.array((x, y, z)),
        covariance=covariance,
        residuals_px=np.array(residuals),
        rms_px=math.sqrt(sum(squared) / len(squared)),
        chi2=chi2,
    )


def _normal_equations(
    views: list[tuple[CameraModel, float, float, float]], x: float, y: float, z: float
) -> tuple[tuple[float, ...], tuple[float, float, float], list[tuple[float, float]], float]:
    """At the point (x, y, z): JᵀWJ (upper triangle n00 n01 n02 n11 n12 n22), JᵀW r, the
    residuals projected − observed [px] per view and Σ (r/σ)², for views (camera, u, v, 1/σ)."""
    n00 = n01 = n02 = n11 = n12 = n22 = g0 = g1 = g2 = chi2 = 0.0
    residuals = []
    for camera, u_obs, v_obs, scale in views:
        u, v, (j0, j1, j2, j3, j4, j5) = camera.project_point(x, y, z)
        du, dv = u - u_obs, v - v_obs
        residuals.append((du, dv))
        w = scale * scale
        n00 += w * (j0 * j0 + j3 * j3)
        n01 += w * (j0 * j1 + j3 * j4)
        n02 += w * (j0 * j2 + j3 * j5)
        n11 += w * (j1 * j1 + j4 * j4)
        n12 += w * (j1 * j2 + j4 * j5)
        n22 += w * (j2 * j2 + j5 * j5)
        g0 += w * (j0 * du + j3 * dv)
        g1 += w * (j1 * du + j4 * dv)
        g2 += w * (j2 * du + j5 * dv)
        chi2 += w * (du * du + dv * dv)
    return (n00, n01, n02, n11, n12, n22), (g0, g1, g2), residuals, chi2


def _adjugate(m: tuple[float, ...]) -> tuple[float, tuple[float, ...]]:
    """Determinant and adjugate (upper triangle) of a symmetric 3×3 (upper triangle)."""
    a, b, c, d, e, f = m
    c00, c01, c02 = d * f - e * e, c * e - b * f, b * e - c * d
    c11, c12, c22 = a * f - c * c, b * c - a * e, a * d - b * b
    return a * c00 + b * c01 + c * c02, (c00, c01, c02, c11, c12, c22)


def _solve_symmetric(
    m: tuple[float, ...], rhs: tuple[float, float, float]
) -> tuple[float, float, float] | None:
    """M⁻¹ rhs for a symmetric 3×3 M (upper triangle); None if M is singular."""
    det, (c00, c01, c02, c11, c12, c22) = _adjugate(m)
    if not det > 0.0 and not det < 0.0:
        return None
    r0, r1, r2 = rhs
    return (
        (c00 * r0 + c01 * r1 + c02 * r2) / det,
        (c01 * r0 + c11 * r1 + c12 * r2) / det,
        (c02 * r0 + c12 * r1 + c22 * r2) / det,
    )


def _inverse_symmetric(m: tuple[float, ...]) -> np.ndarray | None:
    """M⁻¹ (3, 3) of a symmetric 3×3 M (upper triangle); None if M is singular."""
    det, (c00, c01, c02, c11, c12, c22) = _adjugate(m)
    if not det > 0.0 and not det < 0.0:
        return None
    return np.array(((c00, c01, c02), (c01, c11, c12), (c02, c12, c22))) / det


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
    px, py, pz = position.tolist()
    for camera, (x, y) in zip(cameras, points.tolist(), strict=True):
        cam_x, cam_y, cam_z = camera.camera_point(px, py, pz)
        if cam_z < config.min_depth_m:
            return None
        error = math.hypot(cam_x / cam_z - x, cam_y / cam_z - y) * camera.K[0, 0]
        worst = max(worst, float(error))
    # Undistorted and distorted pixel errors differ by the local distortion scale.
    return (worst, position) if worst <= 2.0 * config.gate_px else None


def _passes(
    cameras: Sequence[CameraModel], solution: Triangulation, config: TriangulationConfig
) -> bool:
    if max(math.hypot(du, dv) for du, dv in solution.residuals_px.tolist()) > config.gate_px:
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
