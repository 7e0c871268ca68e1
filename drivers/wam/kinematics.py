"""Forward kinematics of the 7-DOF Barrett WAM with a badminton racket on its tool plate.

Standard Denavit–Hartenberg convention (PHYSICS.md): the transform from frame i−1 to frame i
is ``Rot_z(q_i) · Trans_z(d_i) · Trans_x(a_i) · Rot_x(α_i)``. Frame 0 is the WAM base frame
(joint-1 axis vertical) placed at ``base_position`` in the world with identity rotation
(``birdie.bus.frames``); frame 7 is the tool plate. The racket shaft runs along the tool
plate's z axis, the string-bed centre sits ``RACKET_BED_OFFSET`` along it and the string-bed
normal is the tool plate's x axis.

Everything is batched: joint positions ``(n, 7)`` give frames ``(n, 8, 4, 4)``; a single
configuration ``(7,)`` gives ``(8, 4, 4)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from birdie.bus import frames as world
from birdie.drivers.wam.errors import KinematicsError

N_JOINTS = 7

#: Standard DH parameters per joint: link length a [m], twist α [rad], offset d [m].
DH_A = (0.0, 0.0, 0.045, -0.045, 0.0, 0.0, 0.0)
DH_ALPHA = (-math.pi / 2, math.pi / 2, -math.pi / 2, math.pi / 2, -math.pi / 2, math.pi / 2, 0.0)
DH_D = (0.0, 0.0, 0.55, 0.0, 0.3, 0.0, 0.06)


def _dh_basis() -> np.ndarray:
    """Constant (7, 3, 16): row-major ^{i−1}T_i = [cos q_i, sin q_i, 1] @ basis[i]."""
    cos_alpha = np.round(np.cos(DH_ALPHA), 15)
    sin_alpha = np.round(np.sin(DH_ALPHA), 15)
    basis = np.zeros((N_JOINTS, 3, 4, 4))
    basis[:, 0, 0, 0] = 1.0
    basis[:, 0, 0, 3] = DH_A
    basis[:, 0, 1, 1] = cos_alpha
    basis[:, 0, 1, 2] = -sin_alpha
    basis[:, 1, 0, 1] = -cos_alpha
    basis[:, 1, 0, 2] = sin_alpha
    basis[:, 1, 1, 0] = 1.0
    basis[:, 1, 1, 3] = DH_A
    basis[:, 2, 2, 1] = sin_alpha
    basis[:, 2, 2, 2] = cos_alpha
    basis[:, 2, 2, 3] = DH_D
    basis[:, 2, 3, 3] = 1.0
    return basis.reshape(N_JOINTS, 3, 16)


_DH_BASIS = _dh_basis()

#: Names of the points returned by :func:`link_points`, in order. ``upper_arm_end`` is where
#: the upper arm (d3 along joint 3's axis) meets the elbow offset a3; ``elbow`` is frame 4's
#: origin; ``wrist`` is where the wrist axes meet (frames 5 and 6); the racket points span
#: the head ellipse: its throat, centre, tip and the two sides along the tool plate's y axis.
LINK_POINTS = (
    "shoulder",
    "upper_arm_end",
    "elbow_offset",
    "elbow",
    "wrist",
    "tool_plate",
    "racket_throat",
    "racket_centre",
    "racket_tip",
    "racket_left",
    "racket_right",
)
POINT_INDEX = {name: i for i, name in enumerate(LINK_POINTS)}


@dataclass(frozen=True, kw_only=True)
class RacketGeometry:
    """Where the racket head sits on the tool plate (frame 7).

    bed_offset: string-bed centre along the tool plate's z axis [m], > 0.
    head_semi_z: head ellipse semi-axis along z (the shaft direction) [m], > 0.
    head_semi_y: head ellipse semi-axis along the tool plate's y axis [m], > 0.
    """

    bed_offset: float = world.RACKET_BED_OFFSET
    head_semi_z: float = world.RACKET_HEAD_SEMI_Z
    head_semi_y: float = world.RACKET_HEAD_SEMI_Y

    def __post_init__(self) -> None:
        for name in ("bed_offset", "head_semi_z", "head_semi_y"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise KinematicsError(f"`{name}` must be finite and > 0 [m], got {value}")
        if self.head_semi_z >= self.bed_offset:
            raise KinematicsError(
                f"`head_semi_z` ({self.head_semi_z}) must be < `bed_offset` ({self.bed_offset}) [m]"
            )

    def head_points(self) -> np.ndarray:
        """Homogeneous tool-plate coordinates of the racket points of :data:`LINK_POINTS`
        (throat, centre, tip, left, right), (4, 5)."""
        bed, semi_z, semi_y = self.bed_offset, self.head_semi_z, self.head_semi_y
        return np.array(
            [
                [0.0, 0.0, 0.0, 0.0, 0.0],
                [0.0, 0.0, 0.0, semi_y, -semi_y],
                [bed - semi_z, bed, bed + semi_z, bed, bed],
                [1.0, 1.0, 1.0, 1.0, 1.0],
            ]
        )


@dataclass(frozen=True)
class RacketPose:
    """Pose of the string bed in the world, batched like the joint positions.

    centre: string-bed centre [m], (..., 3).
    normal: unit string-bed normal (tool plate x axis), (..., 3).
    shaft: unit shaft direction, tool plate towards the head tip (tool plate z axis), (..., 3).
    width: unit axis across the head (tool plate y axis), (..., 3).
    """

    centre: np.ndarray
    normal: np.ndarray
    shaft: np.ndarray
    width: np.ndarray


DEFAULT_BASE = (0.0, 0.0, world.WAM_BASE_HEIGHT)


def _as_batch(q: np.ndarray) -> tuple[np.ndarray, bool]:
    q = np.asarray(q, dtype=float)
    single = q.ndim == 1
    batch = q[None, :] if single else q
    if batch.ndim != 2 or batch.shape[1] != N_JOINTS:
        raise KinematicsError(f"joint positions must have shape (7,) or (n, 7), got {q.shape}")
    if not np.isfinite(batch).all():
        raise KinematicsError("joint positions must be finite")
    return batch, single


def _local_joint_major(batch: np.ndarray) -> np.ndarray:
    """^{i−1}T_i for (n, 7) joint positions, laid out joint-major: (7, n, 4, 4)."""
    n = batch.shape[0]
    trig = np.empty((N_JOINTS, n, 3))
    trig[..., 0] = np.cos(batch.T)
    trig[..., 1] = np.sin(batch.T)
    trig[..., 2] = 1.0
    return (trig @ _DH_BASIS).reshape(N_JOINTS, n, 4, 4)


def _frames_joint_major(batch: np.ndarray, base_position: tuple[float, float, float]) -> np.ndarray:
    """World frames 0..7 for (n, 7) joint positions, joint-major: (8, n, 4, 4)."""
    n = batch.shape[0]
    prefix = np.empty((N_JOINTS + 1, n, 4, 4))
    prefix[0] = np.eye(4)
    prefix[1:] = _local_joint_major(batch)
    # Prefix products T_1 ⋯ T_k by a log-depth (Hillis–Steele) scan: 3 batched matmuls on
    # contiguous blocks instead of 7 sequential ones; call overhead is what costs here.
    shift = 1
    while shift <= N_JOINTS:
        prefix[shift + 1 :] = prefix[1 : N_JOINTS + 1 - shift] @ prefix[shift + 1 :]
        shift *= 2
    prefix[:, :, :3, 3] += base_position
    return prefix


def dh_transforms(q: np.ndarray) -> np.ndarray:
    """Local DH transforms ^{i−1}T_i of all joints.

    q: joint positions [rad], (7,) or (n, 7).
    Returns (7, 4, 4) or (n, 7, 4, 4).
    """
    batch, single = _as_batch(q)
    local = _local_joint_major(batch).transpose(1, 0, 2, 3)
    return local[0] if single else np.ascontiguousarray(local)


def joint_frames(
    q: np.ndarray, base_position: tuple[float, float, float] = DEFAULT_BASE
) -> np.ndarray:
    """World poses of DH frames 0 (base) to 7 (tool plate).

    q: joint positions [rad], (7,) or (n, 7).
    base_position: world position of frame 0 [m]; its rotation is the identity.
    Returns homogeneous transforms (8, 4, 4) or (n, 8, 4, 4).
    """
    batch, single = _as_batch(q)
    frames = _frames_joint_major(batch, base_position).transpose(1, 0, 2, 3)
    return frames[0] if single else np.ascontiguousarray(frames)


def racket_pose(frames: np.ndarray, racket: RacketGeometry = RacketGeometry()) -> RacketPose:
    """String-bed centre and axes from :func:`joint_frames` output.

    frames: (8, 4, 4) or (n, 8, 4, 4) world frames 0..7.
    """
    tool = frames[..., N_JOINTS, :, :]
    shaft = tool[..., :3, 2].copy()
    return RacketPose(
        centre=tool[..., :3, 3] + racket.bed_offset * shaft,
        normal=tool[..., :3, 0].copy(),
        shaft=shaft,
        width=tool[..., :3, 1].copy(),
    )


def link_points(
    q: np.ndarray,
    base_position: tuple[float, float, float] = DEFAULT_BASE,
    racket: RacketGeometry = RacketGeometry(),
) -> np.ndarray:
    """The points of :data:`LINK_POINTS` in the world (what keep-out checks look at).

    q: joint positions [rad], (7,) or (n, 7).
    Returns (11, 3) or (n, 11, 3) [m].
    """
    batch, single = _as_batch(q)
    points = _points_joint_major(_frames_joint_major(batch, base_position), racket.head_points())
    points = points.transpose(1, 0, 2)
    return points[0] if single else np.ascontiguousarray(points)


def _points_joint_major(frames: np.ndarray, head: np.ndarray) -> np.ndarray:
    """(11, n, 3) link points from joint-major frames (8, n, 4, 4) and head points (4, 5)."""
    n = frames.shape[1]
    points = np.empty((len(LINK_POINTS), n, 3))
    points[0] = frames[0, :, :3, 3]
    points[1] = frames[2, :, :3, 3] + DH_D[2] * frames[2, :, :3, 2]
    points[2:6] = frames[[3, 4, 5, 7], :, :3, 3]
    points[6:] = (frames[7, :, :3, :] @ head).transpose(2, 0, 1)
    return points
