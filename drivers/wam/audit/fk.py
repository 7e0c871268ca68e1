"""Forward kinematics for the audit, read from the URDF: no code shared with the DH model.

:class:`UrdfArm` parses ``wam_racket.urdf`` (origin = Trans(xyz) · Rz(yaw) · Ry(pitch) ·
Rx(roll), then a revolute joint turns about its axis) and gives the world points the
keep-out zones are checked on, for batches of joint positions. The points are named as in
the log's keep-out record (``link_points``): the shoulder is link ``wam_link1``'s origin
(the base frame), ``upper_arm_end`` the point of ``wam_link3`` at the height of joint 4's
origin, ``elbow_offset``, ``elbow`` and ``wrist`` the origins of ``wam_link4``, ``wam_link5``
and ``wam_link6``, ``tool_plate`` the tool plate's origin, and the racket points sit on the
tool plate at the recorded racket geometry (throat, centre, tip along z; left, right along y).
The base is placed at the recorded ``base_position``, not the URDF's default.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from birdie.drivers.wam.errors import WamError

URDF = Path(__file__).resolve().parent.parent / "wam_racket.urdf"
ARM_JOINTS = tuple(f"wam_j{i}" for i in range(1, 8))
POINTS = (
    "shoulder", "upper_arm_end", "elbow_offset", "elbow", "wrist", "tool_plate",
    "racket_throat", "racket_centre", "racket_tip", "racket_left", "racket_right",
)  # fmt: skip


class AuditError(WamError):
    """The audit cannot judge a log: unreadable, missing keys, or no recorded limits."""


def _rotation(roll: float, pitch: float, yaw: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = (f(a) for a in (roll, pitch, yaw) for f in (math.cos, math.sin))
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return rz @ ry @ rx


class UrdfArm:
    """The WAM chain from ``wam_base`` to ``wam_tool_plate``.

    text: URDF XML (default: the checked-in ``wam_racket.urdf``).
    """

    def __init__(self, text: str | None = None) -> None:
        root = ET.fromstring(text if text is not None else URDF.read_text(encoding="utf-8"))
        joints = {}
        for joint in root.findall("joint"):
            origin = joint.find("origin")
            xyz = np.array([float(v) for v in origin.get("xyz", "0 0 0").split()])
            rpy = [float(v) for v in origin.get("rpy", "0 0 0").split()]
            axis = joint.find("axis")
            joints[joint.find("child").get("link")] = (
                joint.get("name"),
                joint.find("parent").get("link"),
                joint.get("type"),
                xyz,
                _rotation(*rpy),
                None if axis is None else np.array([float(v) for v in axis.get("xyz").split()]),
            )
        chain, link = [], "wam_tool_plate"
        while link != "wam_base":
            if link not in joints:
                raise AuditError(f"the URDF has no joint chain from wam_base to {link!r}")
            chain.append(joints[link])
            link = joints[link][1]
        self.chain = chain[::-1]
        names = [c[0] for c in self.chain if c[2] == "revolute"]
        if tuple(names) != ARM_JOINTS:
            raise AuditError(f"the URDF's revolute joints are {names}, expected {ARM_JOINTS}")
        for name, _, kind, _, _, axis in self.chain:
            if kind == "revolute" and not np.allclose(axis, (0.0, 0.0, 1.0)):
                raise AuditError(f"joint {name} turns about {axis}; this reader takes z axes")

    def points(self, q: np.ndarray, base: np.ndarray, racket: dict[str, float]) -> np.ndarray:
        """World points of :data:`POINTS` for joint positions (n, 7) [rad]: (n, 11, 3) [m].

        base: world position of the base frame (3,) [m]; racket: ``bed_offset``,
        ``head_semi_z``, ``head_semi_y`` [m].
        """
        q = np.atleast_2d(np.asarray(q, dtype=float))
        n = q.shape[0]
        rot = np.broadcast_to(np.eye(3), (n, 3, 3)).copy()
        pos = np.broadcast_to(np.asarray(base, dtype=float), (n, 3)).copy()
        origins: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        joint = 0
        for name, _, kind, xyz, fixed, _ in self.chain:
            pos = pos + rot @ xyz
            rot = rot @ fixed
            if kind == "revolute":
                c, s = np.cos(q[:, joint]), np.sin(q[:, joint])
                turn = np.zeros((n, 3, 3))
                turn[:, 0, 0], turn[:, 0, 1], turn[:, 1, 0], turn[:, 1, 1] = c, -s, s, c
                turn[:, 2, 2] = 1.0
                rot = rot @ turn
                joint += 1
            origins[name] = (pos, rot)
        j4_height = next(c[3][2] for c in self.chain if c[0] == "wam_j4")
        link3_pos, link3_rot = origins["wam_j3"]
        plate_pos, plate_rot = origins["wam_tool_plate"]
        bed, semi_z, semi_y = racket["bed_offset"], racket["head_semi_z"], racket["head_semi_y"]
        on_plate = np.array(
            [[0, 0, bed - semi_z], [0, 0, bed], [0, 0, bed + semi_z], [0, semi_y, bed],
             [0, -semi_y, bed]], dtype=float,
        )  # fmt: skip
        out = np.empty((n, len(POINTS), 3))
        out[:, 0] = origins["wam_j1"][0]
        out[:, 1] = link3_pos + j4_height * link3_rot[:, :, 2]
        out[:, 2] = origins["wam_j4"][0]
        out[:, 3] = origins["wam_j5"][0]
        out[:, 4] = origins["wam_j6"][0]
        out[:, 5] = plate_pos
        out[:, 6:] = plate_pos[:, None, :] + np.einsum("nij,kj->nki", plate_rot, on_plate)
        return out
