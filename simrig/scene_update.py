"""The rig as Foxglove ``SceneUpdate`` messages, for the 3D panel of a live or recorded run.

Two kinds of update, all in the ``world`` frame of DESIGN.md:

- :func:`static_scene`: court lines, the net and its posts, and the target area (entities
  ``court``, ``net``, ``target`` with no lifetime: they stay until replaced; the rig re-sends
  them with the calibrations so late joiners and recordings have them);
- :func:`dynamic_scene`: the shuttle (a sphere, entity ``shuttle``, removed while no serve
  is in flight), the racket head (an elliptic disc on the string bed, ``racket``) and the
  arm's link capsules (cylinders, ``arm``), each replaced by the next update.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.CubePrimitive_pb2 import CubePrimitive
from foxglove_schemas_protobuf.CylinderPrimitive_pb2 import CylinderPrimitive
from foxglove_schemas_protobuf.LinePrimitive_pb2 import LinePrimitive
from foxglove_schemas_protobuf.Point3_pb2 import Point3
from foxglove_schemas_protobuf.Pose_pb2 import Pose
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneEntityDeletion_pb2 import SceneEntityDeletion
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from foxglove_schemas_protobuf.SpherePrimitive_pb2 import SpherePrimitive

from birdie.bus import frames
from birdie.simrig.config import RigConfig
from birdie.simrig.scene import Capsule, RacketState

#: Short service line distance from the net [m] (badminton court markings).
SHORT_SERVICE = 1.98
#: Thickness of the racket-head disc [m] and of the net [m].
HEAD_THICKNESS = 0.01
NET_THICKNESS = 0.02
POST_RADIUS = 0.02

WHITE = Color(r=1.0, g=1.0, b=1.0, a=1.0)
NET_COLOUR = Color(r=0.9, g=0.9, b=0.9, a=0.5)
TARGET_COLOUR = Color(r=0.1, g=0.8, b=0.2, a=0.35)
SHUTTLE_COLOUR = Color(r=1.0, g=0.85, b=0.1, a=1.0)
RACKET_COLOUR = Color(r=0.9, g=0.2, b=0.2, a=0.8)
ARM_COLOUR = Color(r=0.6, g=0.6, b=0.65, a=1.0)


def _entity(entity_id: str, stamp_ns: int) -> SceneEntity:
    entity = SceneEntity(frame_id=frames.WORLD_FRAME, id=entity_id, frame_locked=False)
    entity.timestamp.FromNanoseconds(int(stamp_ns))
    return entity


def quaternion(rotation: np.ndarray) -> tuple[float, float, float, float]:
    """Unit quaternion (x, y, z, w) of a rotation matrix (3, 3) (Shepperd's method: the
    largest of the four squared components is taken first, so it is stable everywhere)."""
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = np.asarray(rotation, float).tolist()
    trace = m00 + m11 + m22
    if trace >= max(m00, m11, m22):
        s = 2.0 * math.sqrt(max(1.0 + trace, 1e-300))
        q = ((m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s, 0.25 * s)
    elif m00 >= m11 and m00 >= m22:
        s = 2.0 * math.sqrt(max(1.0 + m00 - m11 - m22, 1e-300))
        q = (0.25 * s, (m01 + m10) / s, (m02 + m20) / s, (m21 - m12) / s)
    elif m11 >= m22:
        s = 2.0 * math.sqrt(max(1.0 + m11 - m00 - m22, 1e-300))
        q = ((m01 + m10) / s, 0.25 * s, (m12 + m21) / s, (m02 - m20) / s)
    else:
        s = 2.0 * math.sqrt(max(1.0 + m22 - m00 - m11, 1e-300))
        q = ((m02 + m20) / s, (m12 + m21) / s, 0.25 * s, (m10 - m01) / s)
    norm = math.sqrt(sum(c * c for c in q))
    return q[0] / norm, q[1] / norm, q[2] / norm, q[3] / norm


def z_to_direction(direction: Sequence[float]) -> tuple[float, float, float, float]:
    """Unit quaternion (x, y, z, w) of the shortest rotation taking +z onto ``direction`` (3,)."""
    dx, dy, dz = (float(v) for v in direction)
    length = math.sqrt(dx * dx + dy * dy + dz * dz)
    dx, dy, dz = dx / length, dy / length, dz / length
    if dz < -1.0 + 1e-12:
        return 1.0, 0.0, 0.0, 0.0
    x, y, w = -dy, dx, 1.0 + dz
    norm = math.sqrt(x * x + y * y + w * w)
    return x / norm, y / norm, 0.0, w / norm


def _pose(
    position: Sequence[float], orientation: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
) -> Pose:
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in position)
    o = pose.orientation
    o.x, o.y, o.z, o.w = orientation
    return pose


def court_lines(config: RigConfig) -> list[tuple[float, float]]:
    """Floor line segments as consecutive (x, y) end pairs [m]: the doubles boundary, the net
    line, the centre line and both short service lines."""
    x0, x1 = config.net_x - config.court_half_length, config.net_x + config.court_half_length
    half = config.court_width / 2
    corners = [(x0, -half), (x1, -half), (x1, half), (x0, half)]
    lines = []
    for i in range(4):
        lines += [corners[i], corners[(i + 1) % 4]]
    lines += [(config.net_x, -half), (config.net_x, half), (x0, 0.0), (x1, 0.0)]
    for side in (-1.0, 1.0):
        x = config.net_x + side * SHORT_SERVICE
        lines += [(x, -half), (x, half)]
    return lines


def static_scene(config: RigConfig, stamp_ns: int) -> SceneUpdate:
    """Court lines, net (with posts) and target area of ``config``."""
    court = _entity("court", stamp_ns)
    court.lines.append(
        LinePrimitive(
            type=LinePrimitive.LINE_LIST,
            pose=_pose((0.0, 0.0, 0.002)),
            thickness=0.04,
            scale_invariant=False,
            points=[Point3(x=x, y=y, z=0.0) for x, y in court_lines(config)],
            color=WHITE,
        )
    )
    net = _entity("net", stamp_ns)
    top = config.net_height_centre
    net.cubes.append(
        CubePrimitive(
            pose=_pose((config.net_x, 0.0, top - config.net_depth / 2)),
            color=NET_COLOUR,
        )
    )
    net.cubes[0].size.x, net.cubes[0].size.y, net.cubes[0].size.z = (
        NET_THICKNESS,
        config.court_width,
        config.net_depth,
    )
    for side in (-1.0, 1.0):
        post = CylinderPrimitive(
            pose=_pose((config.net_x, side * config.court_width / 2, config.net_height_posts / 2)),
            bottom_scale=1.0,
            top_scale=1.0,
            color=WHITE,
        )
        post.size.x = post.size.y = 2 * POST_RADIUS
        post.size.z = config.net_height_posts
        net.cylinders.append(post)
    target = _entity("target", stamp_ns)
    (tx, ty), (lx, ly) = config.target_centre, config.target_size
    area = CubePrimitive(pose=_pose((tx, ty, 0.005)), color=TARGET_COLOUR)
    area.size.x, area.size.y, area.size.z = lx, ly, 0.01
    target.cubes.append(area)
    return SceneUpdate(entities=[court, net, target])


def dynamic_scene(
    stamp_ns: int,
    shuttle_position: np.ndarray | None,
    shuttle_radius: float,
    racket: RacketState,
    capsules: Sequence[Capsule],
) -> SceneUpdate:
    """Shuttle sphere (deleted when ``shuttle_position`` is None), racket head and arm links.

    shuttle_position: (3,) [m] or None; shuttle_radius [m]; racket: the string bed's pose
    (rotation columns: bed normal, head y axis, shaft); capsules: the arm's link capsules.
    """
    update = SceneUpdate()
    if shuttle_position is None:
        deletion = SceneEntityDeletion(type=SceneEntityDeletion.MATCHING_ID, id="shuttle")
        deletion.timestamp.FromNanoseconds(int(stamp_ns))
        update.deletions.append(deletion)
    else:
        shuttle = _entity("shuttle", stamp_ns)
        sphere = SpherePrimitive(pose=_pose(shuttle_position), color=SHUTTLE_COLOUR)
        sphere.size.x = sphere.size.y = sphere.size.z = 2 * shuttle_radius
        shuttle.spheres.append(sphere)
        update.entities.append(shuttle)
    head = _entity("racket", stamp_ns)
    normal, across, shaft = (racket.rotation[:, i] for i in range(3))
    disc = CylinderPrimitive(
        pose=_pose(racket.position, quaternion(np.column_stack([across, shaft, normal]))),
        bottom_scale=1.0,
        top_scale=1.0,
        color=RACKET_COLOUR,
    )
    disc.size.x = 2 * frames.RACKET_HEAD_SEMI_Y
    disc.size.y = 2 * frames.RACKET_HEAD_SEMI_Z
    disc.size.z = HEAD_THICKNESS
    head.cylinders.append(disc)
    arm = _entity("arm", stamp_ns)
    for capsule in capsules:
        p0, p1 = np.asarray(capsule.p0, float).tolist(), np.asarray(capsule.p1, float).tolist()
        axis = [b - a for a, b in zip(p0, p1, strict=True)]
        length = math.sqrt(sum(c * c for c in axis))
        if length < 1e-9:
            continue
        link = CylinderPrimitive(
            pose=_pose([(a + b) / 2 for a, b in zip(p0, p1, strict=True)], z_to_direction(axis)),
            bottom_scale=1.0,
            top_scale=1.0,
            color=ARM_COLOUR,
        )
        link.size.x = link.size.y = 2 * float(capsule.radius)
        link.size.z = length
        arm.cylinders.append(link)
    update.entities.extend([head, arm])
    return update
