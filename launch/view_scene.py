"""The 3D scene of ``birdie view``, built from what the stack publishes (no rig code).

:class:`SceneBuilder` keeps the newest of each input and turns them into Foxglove messages,
all in the ``world`` frame of ``birdie.bus.frames``:

- :meth:`~SceneBuilder.dynamic`: the arm's links (the keep-out model's capsules, from forward
  kinematics of ``birdie/wam/state``), the racket's shaft and head and its string bed, the
  estimated shuttle (``birdie/estimator/ball``, with its 2σ position ellipsoid), the rig's
  true shuttle when one is in flight (``birdie/simrig/truth/shuttle``, labelled "truth";
  absent in the lab), and the predicted crossing of the hitting plane
  (``birdie/estimator/intercept``) with its 2σ covariance ellipse in the plane;
- :meth:`~SceneBuilder.static`: the hitting plane ``x = x_hit`` (from the newest intercept,
  else the configured default), the keep-out zones of :mod:`birdie.drivers.wam.keepout`, and
  each camera's frustum (from its CameraCalibration and its ``world → camera_{id}``
  FrameTransform on ``birdie/tf``);
- :meth:`~SceneBuilder.transforms`: FrameTransforms of the URDF's links
  (:mod:`birdie.drivers.wam.urdf`), so the generated URDF and the TF tree name the same frames.

Entities carry no lifetime: each update replaces the entity of the same id.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.CylinderPrimitive_pb2 import CylinderPrimitive
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.LinePrimitive_pb2 import LinePrimitive
from foxglove_schemas_protobuf.Point3_pb2 import Point3
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

from birdie.bus import frames
from birdie.bus.schemas.birdie_pb2 import BallEstimate, Intercept, ShuttleTruth
from birdie.drivers.camera.calibration import CameraModel, matrix_to_quaternion
from birdie.drivers.wam import kinematics as kin
from birdie.drivers.wam import urdf
from birdie.drivers.wam.keepout import SEGMENTS, KeepOutConfig
from birdie.launch import view_primitives as prim

ARM = Color(r=0.6, g=0.6, b=0.65, a=1.0)
RACKET = Color(r=0.9, g=0.2, b=0.2, a=0.9)
STRING_BED = Color(r=1.0, g=1.0, b=1.0, a=0.35)
ESTIMATE = Color(r=0.1, g=0.6, b=1.0, a=1.0)
ESTIMATE_SPREAD = Color(r=0.1, g=0.6, b=1.0, a=0.25)
TRUTH = Color(r=1.0, g=0.85, b=0.1, a=1.0)
INTERCEPT = Color(r=1.0, g=0.3, b=1.0, a=1.0)
PLANE = Color(r=0.3, g=0.8, b=1.0, a=0.12)
KEEPOUT = Color(r=1.0, g=0.2, b=0.1, a=0.15)
FRUSTUM = Color(r=0.2, g=1.0, b=0.4, a=1.0)
_UP = np.array([0.0, 0.0, 1.0])
_RACKET_PARTS = [name.startswith("racket") for name, _, _ in SEGMENTS]
_POINTS = [kin.POINT_INDEX[a] for _, a, _ in SEGMENTS], [kin.POINT_INDEX[b] for _, _, b in SEGMENTS]


@dataclass(frozen=True, kw_only=True)
class SceneConfig:
    """What the scene draws and how big.

    x_hit: hitting plane [m] until an intercept names one. plane_y, plane_z: its extent
    (min, max) [m]. frustum_depth: how far each frustum is drawn along the optical axis [m].
    shuttle_radius [m]. sigma: the covariance ellipses' size in standard deviations.
    keepout: the zones (and the arm's capsule radii) drawn.
    """

    x_hit: float = frames.DEFAULT_X_HIT
    plane_y: tuple[float, float] = (-1.5, 1.5)
    plane_z: tuple[float, float] = (0.3, 2.7)
    frustum_depth: float = 1.0
    shuttle_radius: float = 0.03
    sigma: float = 2.0
    keepout: KeepOutConfig = field(default_factory=KeepOutConfig)


class SceneBuilder:
    """The newest inputs, and the scene, TF and static updates drawn from them."""

    def __init__(self, config: SceneConfig | None = None) -> None:
        self.config = config or SceneConfig()
        self.q: np.ndarray | None = None
        self.estimate: BallEstimate | None = None
        self.intercept: Intercept | None = None
        self.truth: ShuttleTruth | None = None
        self.calibrations: dict[str, CameraCalibration] = {}
        self.camera_poses: dict[str, FrameTransform] = {}
        self._radii = np.array(self.config.keepout.segment_radii)

    def set_joints(self, q: np.ndarray) -> None:
        """Joint positions (7,) [rad] of ``birdie/wam/state``."""
        self.q = np.asarray(q, dtype=float)

    def set_transforms(self, message: FrameTransforms) -> None:
        """Camera poses (``world → camera_{id}``) from ``birdie/tf``; other frames are ignored."""
        prefix = frames.camera_frame("")
        for transform in message.transforms:
            if (
                transform.parent_frame_id == frames.WORLD_FRAME
                and transform.child_frame_id.startswith(prefix)
            ):
                self.camera_poses[transform.child_frame_id] = transform

    def set_calibration(self, message: CameraCalibration) -> None:
        """A camera's intrinsics (``birdie/camera/{id}/calibration``)."""
        self.calibrations[message.frame_id] = message

    @property
    def x_hit(self) -> float:
        """The hitting plane [m]: the newest intercept's, else the configured one."""
        return self.intercept.x_hit if self.intercept is not None else self.config.x_hit

    def dynamic(self, stamp_ns: int) -> SceneUpdate:
        """Arm, racket, string bed, shuttle (estimate and truth) and predicted crossing."""
        update = SceneUpdate()
        if self.q is not None:
            update.entities.extend(self._arm(stamp_ns))
        self._shuttle(update, stamp_ns)
        self._crossing(update, stamp_ns)
        return update

    def _arm(self, stamp_ns: int) -> list[SceneEntity]:
        points = kin.link_points(
            self.q, self.config.keepout.base_position, self.config.keepout.racket
        )
        arm = prim.entity("arm", stamp_ns)
        parts = zip(points[_POINTS[0]], points[_POINTS[1]], self._radii, _RACKET_PARTS, strict=True)
        for start, end, radius, is_racket in parts:
            if np.linalg.norm(end - start) > 1e-9:
                color = RACKET if is_racket else ARM
                arm.cylinders.append(prim.cylinder(start, end, 2 * radius, color))
        arm.spheres.append(
            prim.sphere(points[0], [2 * self.config.keepout.shoulder_radius] * 3, ARM)
        )
        pose = kin.racket_pose(
            kin.joint_frames(self.q, self.config.keepout.base_position), self.config.keepout.racket
        )
        racket = self.config.keepout.racket
        bed = prim.entity("string_bed", stamp_ns)
        rotation = np.column_stack([pose.width, pose.shaft, pose.normal])
        disc = CylinderPrimitive(
            pose=prim.pose(pose.centre, rotation), bottom_scale=1, top_scale=1, color=STRING_BED
        )
        disc.size.x, disc.size.y, disc.size.z = (
            2 * racket.head_semi_y,
            2 * racket.head_semi_z,
            0.004,
        )
        bed.cylinders.append(disc)
        bed.arrows.add(
            pose=prim.pose(pose.centre, prim.frame_with_z(pose.normal) @ prim.Z_TO_X),
            shaft_length=0.12,
            shaft_diameter=0.008,
            head_length=0.03,
            head_diameter=0.02,
            color=RACKET,
        )
        return [arm, bed]

    def _shuttle(self, update: SceneUpdate, stamp_ns: int) -> None:
        radius = self.config.shuttle_radius
        if self.estimate is not None and len(self.estimate.mean) >= 3 and self.estimate.track_id:
            mean = np.array(self.estimate.mean[:3])
            entity = prim.entity("shuttle_estimate", stamp_ns)
            entity.spheres.append(prim.sphere(mean, [2 * radius] * 3, ESTIMATE))
            if len(self.estimate.covariance) == 36:
                covariance = np.array(self.estimate.covariance).reshape(6, 6)[:3, :3]
                entity.spheres.append(
                    prim.ellipsoid(mean, covariance, self.config.sigma, ESTIMATE_SPREAD)
                )
            entity.texts.append(
                prim.label(mean + 0.08 * _UP, f"estimate #{self.estimate.track_id}", ESTIMATE)
            )
            update.entities.append(entity)
        else:
            update.deletions.append(prim.deletion("shuttle_estimate", stamp_ns))
        if self.truth is not None and self.truth.in_flight:
            position = np.array(
                [self.truth.position.x, self.truth.position.y, self.truth.position.z]
            )
            entity = prim.entity("shuttle_truth", stamp_ns)
            entity.spheres.append(prim.sphere(position, [2 * radius] * 3, TRUTH))
            entity.texts.append(prim.label(position - 0.08 * _UP, "truth", TRUTH))
            update.entities.append(entity)
        else:
            update.deletions.append(prim.deletion("shuttle_truth", stamp_ns))

    def _crossing(self, update: SceneUpdate, stamp_ns: int) -> None:
        intercept = self.intercept
        if intercept is None or not intercept.valid:
            update.deletions.append(prim.deletion("intercept", stamp_ns))
            return
        centre = np.array([intercept.position.x, intercept.position.y, intercept.position.z])
        entity = prim.entity("intercept", stamp_ns)
        entity.spheres.append(prim.sphere(centre, [2 * self.config.shuttle_radius] * 3, INTERCEPT))
        if len(intercept.covariance) == 36:
            covariance = np.array(intercept.covariance).reshape(6, 6)[1:3, 1:3]
            ring = prim.plane_ellipse(covariance, self.config.sigma)
            entity.lines.add(
                type=LinePrimitive.LINE_STRIP,
                pose=prim.pose((0.0, 0.0, 0.0)),
                thickness=3.0,
                scale_invariant=True,
                points=[Point3(x=centre[0], y=centre[1] + dy, z=centre[2] + dz) for dy, dz in ring],
                color=INTERCEPT,
            )
        entity.texts.append(
            prim.label(
                centre + 0.1 * _UP,
                f"crossing in {intercept.time_to_plane_s * 1e3:.0f} ms",
                INTERCEPT,
            )
        )
        update.entities.append(entity)

    def static(self, stamp_ns: int) -> SceneUpdate:
        """Hitting plane, keep-out zones and camera frusta."""
        cfg, zones = self.config, self.config.keepout
        plane = prim.entity("hitting_plane", stamp_ns)
        plane.cubes.append(
            prim.cube(
                (self.x_hit - 0.002, cfg.plane_y[0], cfg.plane_z[0]),
                (self.x_hit + 0.002, cfg.plane_y[1], cfg.plane_z[1]),
                PLANE,
            )
        )
        keepout = prim.entity("keepout", stamp_ns)
        bx, by, _ = zones.base_position
        keepout.cubes.append(
            prim.cube((bx - 2.0, by - 2.0, 0.0), (bx + 2.0, by + 2.0, zones.floor_margin), KEEPOUT)
        )
        net = zones.net_half_thickness + zones.net_margin
        keepout.cubes.append(
            prim.cube(
                (zones.net_x - net, -frames.COURT_WIDTH / 2, 0.0),
                (zones.net_x + net, frames.COURT_WIDTH / 2, zones.net_height + zones.net_margin),
                KEEPOUT,
            )
        )
        top = zones.column_top + zones.column_margin
        column = zones.column_radius + zones.column_margin
        keepout.cylinders.append(
            prim.cylinder(np.array([bx, by, 0.0]), np.array([bx, by, top]), 2 * column, KEEPOUT)
        )
        shoulder = 2 * (zones.shoulder_radius + zones.self_margin)
        keepout.spheres.append(prim.sphere(zones.base_position, [shoulder] * 3, KEEPOUT))
        update = SceneUpdate(entities=[plane, keepout])
        for frame_id, calibration in sorted(self.calibrations.items()):
            transform = self.camera_poses.get(frame_id)
            if transform is not None:
                update.entities.append(self._frustum(calibration, transform, stamp_ns))
        return update

    def _frustum(
        self, calibration: CameraCalibration, transform: FrameTransform, stamp_ns: int
    ) -> SceneEntity:
        camera = CameraModel.from_foxglove(calibration, transform)
        corners_px = np.array(
            [[0, 0], [camera.width, 0], [camera.width, camera.height], [0, camera.height]], float
        )
        rays = np.linalg.solve(camera.K, np.vstack([corners_px.T, np.ones(4)]))
        far = (camera.R_cw.T @ (rays * self.config.frustum_depth - camera.t_cw[:, None])).T
        apex = camera.center_world
        points = []
        for i in range(4):
            points += [apex, far[i], far[i], far[(i + 1) % 4]]
        entity = prim.entity(f"frustum_{frame_id_suffix(calibration.frame_id)}", stamp_ns)
        entity.lines.add(
            type=LinePrimitive.LINE_LIST,
            pose=prim.pose((0.0, 0.0, 0.0)),
            thickness=2.0,
            scale_invariant=True,
            points=[Point3(x=p[0], y=p[1], z=p[2]) for p in points],
            color=FRUSTUM,
        )
        entity.texts.append(prim.label(apex + 0.1 * _UP, calibration.frame_id, FRUSTUM))
        return entity

    def transforms(self, stamp_ns: int) -> FrameTransforms:
        """World poses of the URDF's links (``wam_base``, ``wam_link1..7``, ``wam_tool_plate``,
        ``racket_string_bed``), each a child of ``world``; empty before the first state."""
        out = FrameTransforms()
        if self.q is None:
            return out
        dh = kin.joint_frames(self.q, self.config.keepout.base_position)
        poses = {"wam_base": dh[0], "wam_tool_plate": dh[7]}
        for joint in range(1, kin.N_JOINTS + 1):
            turned = dh[joint - 1].copy()
            c, s = math.cos(self.q[joint - 1]), math.sin(self.q[joint - 1])
            turned[:3, :3] = turned[:3, :3] @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
            poses[urdf.link_name(joint)] = turned
        bed = dh[7].copy()
        bed[:3, 3] += self.config.keepout.racket.bed_offset * dh[7][:3, 2]
        poses["racket_string_bed"] = bed
        for child, pose in poses.items():
            transform = out.transforms.add(parent_frame_id=frames.WORLD_FRAME, child_frame_id=child)
            transform.timestamp.FromNanoseconds(int(stamp_ns))
            transform.translation.x, transform.translation.y, transform.translation.z = pose[
                :3, 3
            ].tolist()
            r = transform.rotation
            r.x, r.y, r.z, r.w = matrix_to_quaternion(pose[:3, :3])
        return out


def frame_id_suffix(frame_id: str) -> str:
    """The camera id of a ``camera_{id}`` frame."""
    return frame_id.removeprefix(frames.camera_frame(""))
