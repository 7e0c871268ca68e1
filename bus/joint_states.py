"""Foxglove JointStates ⇄ numpy for the WAM's 7 joints."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from foxglove_schemas_protobuf.JointStates_pb2 import JointStates

from birdie.bus.errors import BusError

WAM_JOINT_NAMES: tuple[str, ...] = tuple(f"wam_j{i}" for i in range(1, 8))


class JointArrays(NamedTuple):
    """Joint readings as arrays: position [rad], velocity [rad/s], effort [N m], stamp [ns]."""

    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray
    stamp_ns: int


def to_joint_states(
    stamp_ns: int,
    position: np.ndarray,
    velocity: np.ndarray,
    effort: np.ndarray | None = None,
    names: tuple[str, ...] = WAM_JOINT_NAMES,
) -> JointStates:
    """Build a JointStates message; arrays are (n,) with n == len(names)."""
    n = len(names)
    if len(position) != n or len(velocity) != n or (effort is not None and len(effort) != n):
        raise BusError(f"joint arrays must have {n} entries (one per name)")
    msg = JointStates()
    msg.timestamp.FromNanoseconds(int(stamp_ns))
    pos = np.asarray(position, dtype=float).tolist()
    vel = np.asarray(velocity, dtype=float).tolist()
    eff = np.asarray(effort, dtype=float).tolist() if effort is not None else [0.0] * n
    joints = msg.joints
    for i in range(n):
        joint = joints.add()
        joint.name = names[i]
        joint.position = pos[i]
        joint.velocity = vel[i]
        joint.effort = eff[i]
    return msg


def from_joint_states(msg: JointStates, n_joints: int = 7) -> JointArrays:
    """Arrays from a JointStates message; raise BusError if it does not hold ``n_joints``."""
    if len(msg.joints) != n_joints:
        raise BusError(f"JointStates holds {len(msg.joints)} joints, expected {n_joints}")
    joints = msg.joints
    position = np.array([j.position for j in joints])
    velocity = np.array([j.velocity for j in joints])
    effort = np.array([j.effort for j in joints])
    return JointArrays(position, velocity, effort, msg.timestamp.ToNanoseconds())
