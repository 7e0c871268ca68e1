"""The camera tracker without images: the shuttle seen through the rig's calibrated cameras.

:class:`SimulatedTracker` produces, tick by tick, the ``BallObservation`` messages the
tracker node would publish in a lockstep rally: each camera frame whose mid-exposure falls
in the tick (the rig's camera clocks, as ``simrig/bus_rig.py`` renders them) sees the
shuttle's true position at the tick's end moved back along its velocity to mid-exposure; the
marker's centre is projected through the camera's *published* calibration (the same
``CameraCalibration`` and ``FrameTransform`` messages the tracker receives), perturbed and
dropped as :class:`~birdie.harness.sensor_model.SensorModel` says the detector does, hidden
where the arm or racket covers it, and the frames of a tick are triangulated with the
tracker's own :func:`~birdie.drivers.camera.triangulate.triangulate` (the DLT and
Gauss-Newton refinement that :func:`~birdie.drivers.camera.triangulate.triangulate_best`
runs for each candidate pair; with one candidate per camera its search and gates, which
reject distractors and merged blobs, have nothing to choose between). Only the shuttle's
truth enters, as the photons would; what comes out carries the tracker's errors.
"""

from __future__ import annotations

import math

import numpy as np

from birdie.bus.schemas.birdie_pb2 import BallObservation
from birdie.drivers.camera.calibration import CameraModel
from birdie.drivers.camera.node import observation_message
from birdie.drivers.camera.triangulate import (
    Observation3D,
    PixelObservation,
    TriangulationConfig,
    triangulate,
)
from birdie.harness.sensor_model import SensorModel
from birdie.simrig.camera_config import CameraSetConfig, default_camera_set
from birdie.simrig.cameras import Camera
from birdie.simrig.rig import Rig

#: The arm and racket are checked as occluders only for a shuttle this close to the
#: WAM's base (x below it) [m]; farther out no link lies between it and a camera.
_OCCLUSION_X = 2.0


class SimulatedTracker:
    """Observations of the rig's shuttle from its cameras, frame by frame (module docstring).

    cameras: the rig's camera set (default: the rig node's, :func:`default_camera_set`).
    sensor: the detector's statistics. triangulation: the tracker's triangulation settings.
    """

    def __init__(
        self,
        cameras: CameraSetConfig | None = None,
        *,
        sensor: SensorModel | None = None,
        triangulation: TriangulationConfig | None = None,
    ) -> None:
        config = cameras if cameras is not None else default_camera_set()
        self.sensor = sensor if sensor is not None else SensorModel()
        self.triangulation = triangulation if triangulation is not None else TriangulationConfig()
        self._cameras = [Camera(c) for c in config.cameras]
        self._models = [
            CameraModel.from_foxglove(c.calibration_message(0), c.frame_transform_message(0))
            for c in self._cameras
        ]
        self._marker_radius = config.marker_radius_m
        # The tracker floors each candidate's σ by the triangulation's min_sigma_px (renderer,
        # blur and calibration error) before it triangulates: so do we.
        self._sigma_px = math.hypot(self.sensor.reported_sigma_px, self.triangulation.min_sigma_px)
        self._next_frame = [0] * len(self._cameras)
        self._launch_ns = 0
        self._rng = np.random.default_rng(0)
        self.frames = 0
        self.detections = 0

    def start(self, rig: Rig, rng: np.random.Generator) -> None:
        """A serve was just launched at the rig's current time; ``rng`` draws its noise."""
        now_ns = round(rig.time * 1e9)
        self._launch_ns = now_ns
        self._rng = rng
        for k, camera in enumerate(self._cameras):
            index = max(0, (now_ns - camera.mid_exposure_ns(0)) // camera.period_ns)
            while camera.mid_exposure_ns(index) < now_ns:
                index += 1
            self._next_frame[k] = index

    def observe(self, rig: Rig) -> list[BallObservation]:
        """The observations of the frames due by the rig's current tick (oldest first)."""
        tick_ns = round(rig.time * 1e9)
        due: dict[int, dict[str, tuple[CameraModel, list[PixelObservation]]]] = {}
        state = None
        occluders = None
        for k, camera in enumerate(self._cameras):
            while camera.mid_exposure_ns(self._next_frame[k]) <= tick_ns:
                mid_ns = camera.mid_exposure_ns(self._next_frame[k])
                self._next_frame[k] += 1
                if state is None:
                    state = rig.shuttle_state()
                lag = (mid_ns - tick_ns) * 1e-9
                position = state.position + lag * state.velocity
                if occluders is None and position[0] < _OCCLUSION_X:
                    occluders = _Occluders(rig.occluders())
                pixels = self._detect(k, position, occluders)
                due.setdefault(mid_ns, {})[camera.camera_id] = (self._models[k], pixels)
        observations = []
        for stamp_ns in sorted(due):
            seen = [(cid, view) for cid, view in sorted(due[stamp_ns].items()) if view[1]]
            if len(seen) < self.triangulation.min_views:
                continue
            cameras = [view[0] for _, view in seen]
            pixels = [view[1][0] for _, view in seen]
            solution = triangulate(cameras, pixels, iterations=self.triangulation.refine_iterations)
            if solution is None:
                continue
            point = Observation3D(
                stamp_ns=stamp_ns,
                position=solution.position,
                covariance=solution.covariance,
                reprojection_error_px=solution.rms_px,
                camera_ids=tuple(cid for cid, _ in seen),
                candidate_indices=(0,) * len(seen),
            )
            observations.append(observation_message(point, source_stamp_ns=0))
        return observations

    def _detect(self, k: int, position: np.ndarray, occluders: _Occluders | None) -> list:
        """The detector's candidates (0 or 1) for camera k seeing the marker at ``position``."""
        self.frames += 1
        model = self._models[k]
        sensor = self.sensor
        px, py, pz = position.tolist()
        u, v, _ = model.project_point(px, py, pz)
        if not (0.0 <= u <= model.width - 1 and 0.0 <= v <= model.height - 1):
            return []
        draw = self._rng.random(3)
        if draw[0] >= sensor.detection_probability:
            return []
        if occluders is not None and self._hidden(k, position, occluders):
            return []
        # Box-Muller from the two remaining uniforms: one draw per frame, whatever happens.
        radius = sensor.pixel_sigma_px * math.sqrt(-2.0 * math.log(1.0 - draw[1]))
        angle = 2.0 * math.pi * draw[2]
        u += radius * math.cos(angle)
        v += radius * math.sin(angle)
        self.detections += 1
        return [PixelObservation(u, v, self._sigma_px)]

    def _hidden(self, k: int, position: np.ndarray, occluders: _Occluders) -> bool:
        """Whether the arm or racket covers more than ``occluded_coverage`` of the marker's
        disc in camera k: each capsule in front of the marker is a band of its angular
        width at the point of its axis nearest the marker's ray; the covered share is the
        band's over the marker's angular disc (the largest over the capsules). Plain floats:
        about ten capsules, where numpy's per-call cost would be most of the work."""
        cx, cy, cz = self._cameras[k].position_world.tolist()
        rx, ry, rz = position[0] - cx, position[1] - cy, position[2] - cz
        depth = math.sqrt(rx * rx + ry * ry + rz * rz)
        dx, dy, dz = rx / depth, ry / depth, rz / depth
        marker = self._marker_radius / depth
        limit = self.sensor.occluded_coverage
        for (px, py, pz), (ux, uy, uz), length_sq, radius in occluders.capsules:
            ax, ay, az = px - cx, py - cy, pz - cz
            ab = ax * ux + ay * uy + az * uz
            ad = ax * dx + ay * dy + az * dz
            bd = ux * dx + uy * dy + uz * dz
            denominator = length_sq - bd * bd
            s = (bd * ad - ab) / denominator if denominator > 1e-12 else 0.0
            s = min(max(s, 0.0), 1.0)
            qx, qy, qz = ax + s * ux, ay + s * uy, az + s * uz
            t = qx * dx + qy * dy + qz * dz
            if not 0.0 < t < depth:
                continue
            ex, ey, ez = qx - t * dx, qy - t * dy, qz - t * dz
            gap = math.sqrt(ex * ex + ey * ey + ez * ez) / t
            half = radius / t
            if gap - half < marker and _band_share(gap, half, marker) > limit:
                return True
        return False


class _Occluders:
    """The rig's occluding capsules as plain floats: per capsule its axis start (3), axis
    p1 − p0 (3), squared axis length and radius [m]."""

    def __init__(self, capsules: list) -> None:
        self.capsules = []
        for capsule in capsules:
            start = tuple(capsule.p0.tolist())
            axis = tuple((capsule.p1 - capsule.p0).tolist())
            length_sq = axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]
            self.capsules.append((start, axis, length_sq, float(capsule.radius)))


def _band_share(gap: float, half: float, radius: float) -> float:
    """Share of a disc of ``radius`` covered by a straight band of half-width ``half`` whose
    centre line lies ``gap`` from the disc's centre (all in the same angular units)."""
    return _below(gap + half, radius) - _below(gap - half, radius)


def _below(x: float, radius: float) -> float:
    """Share of a disc of ``radius`` (centre 0) on the side x' < x of a chord at x."""
    if x <= -radius:
        return 0.0
    if x >= radius:
        return 1.0
    u = x / radius
    return 0.5 + (u * math.sqrt(1.0 - u * u) + math.asin(u)) / math.pi
