"""Small builders of Foxglove scene primitives for :mod:`birdie.launch.view_scene`.

Positions are (3,) [m] in the entity's frame, rotations (3, 3) matrices; sizes are full
extents (diameters, box sides) [m], as Foxglove's primitives take them.
"""

from __future__ import annotations

import math

import numpy as np
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.CubePrimitive_pb2 import CubePrimitive
from foxglove_schemas_protobuf.CylinderPrimitive_pb2 import CylinderPrimitive
from foxglove_schemas_protobuf.Pose_pb2 import Pose
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneEntityDeletion_pb2 import SceneEntityDeletion
from foxglove_schemas_protobuf.SpherePrimitive_pb2 import SpherePrimitive
from foxglove_schemas_protobuf.TextPrimitive_pb2 import TextPrimitive

from birdie.bus import frames
from birdie.drivers.camera.calibration import matrix_to_quaternion


def entity(entity_id: str, stamp_ns: int, frame_id: str = frames.WORLD_FRAME) -> SceneEntity:
    entity = SceneEntity(frame_id=frame_id, id=entity_id)
    entity.timestamp.FromNanoseconds(int(stamp_ns))
    return entity


def pose(position, rotation: np.ndarray | None = None) -> Pose:
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in position)
    qx, qy, qz, qw = (0.0, 0.0, 0.0, 1.0) if rotation is None else matrix_to_quaternion(rotation)
    pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = qx, qy, qz, qw
    return pose


def frame_with_z(direction: np.ndarray) -> np.ndarray:
    """A rotation (3, 3) whose z column is the unit ``direction`` (3,)."""
    z = direction / np.linalg.norm(direction)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def cylinder(p0: np.ndarray, p1: np.ndarray, diameter: float, color: Color) -> CylinderPrimitive:
    axis = p1 - p0
    cylinder = CylinderPrimitive(
        pose=pose((p0 + p1) / 2, frame_with_z(axis)), bottom_scale=1, top_scale=1, color=color
    )
    cylinder.size.x = cylinder.size.y = diameter
    cylinder.size.z = float(np.linalg.norm(axis))
    return cylinder


def sphere(centre, diameters, color: Color, rotation: np.ndarray | None = None) -> SpherePrimitive:
    sphere = SpherePrimitive(pose=pose(centre, rotation), color=color)
    sphere.size.x, sphere.size.y, sphere.size.z = (float(d) for d in diameters)
    return sphere


def label(position, text: str, color: Color) -> TextPrimitive:
    return TextPrimitive(
        pose=pose(position),
        billboard=True,
        font_size=14,
        scale_invariant=True,
        color=color,
        text=text,
    )


def cube(low, high, color: Color) -> CubePrimitive:
    low, high = np.asarray(low, float), np.asarray(high, float)
    cube = CubePrimitive(pose=pose((low + high) / 2), color=color)
    cube.size.x, cube.size.y, cube.size.z = (float(v) for v in high - low)
    return cube


def ellipsoid(centre: np.ndarray, covariance: np.ndarray, sigma: float, color: Color):
    """A sphere primitive scaled and turned to the ``sigma`` ellipsoid of a 3×3 covariance."""
    values, vectors = np.linalg.eigh(0.5 * (covariance + covariance.T))
    if np.linalg.det(vectors) < 0:
        vectors[:, 0] = -vectors[:, 0]
    return sphere(centre, 2 * sigma * np.sqrt(np.clip(values, 0.0, None)), color, vectors)


def plane_ellipse(covariance_yz: np.ndarray, sigma: float, n: int = 48) -> np.ndarray:
    """Points (n + 1, 2) [m] of the closed ``sigma`` ellipse of a 2×2 covariance, centred at 0."""
    values, vectors = np.linalg.eigh(0.5 * (covariance_yz + covariance_yz.T))
    angles = np.linspace(0.0, 2 * math.pi, n + 1)
    circle = np.stack([np.cos(angles), np.sin(angles)])
    return (vectors @ (sigma * np.sqrt(np.clip(values, 0.0, None))[:, None] * circle)).T


#: Turns an arrow's +x (Foxglove arrows point along x) onto the +z of ``frame_with_z``.
Z_TO_X = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])


def deletion(entity_id: str, stamp_ns: int) -> SceneEntityDeletion:
    deletion = SceneEntityDeletion(type=SceneEntityDeletion.MATCHING_ID, id=entity_id)
    deletion.timestamp.FromNanoseconds(int(stamp_ns))
    return deletion
