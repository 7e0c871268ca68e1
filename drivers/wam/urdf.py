"""A URDF of the WAM with its racket, generated from the DH table of :mod:`.kinematics`.

For URDF tools (RViz, MoveIt, pinocchio, Foxglove's URDF layer): the same kinematics the
driver, the safety filter and the controller use, written out, never edited by hand. Run
``birdie urdf -o FILE`` (or ``python -m birdie.drivers.wam.urdf -o FILE``); the checked-in
:data:`URDF_PATH` is this module's output, and a test fails when it is stale.

Standard DH puts the joint rotation first, ``^{i−1}T_i = Rot_z(q_i) · C_i`` with the
constant ``C_i = Trans_z(d_i) · Trans_x(a_i) · Rot_x(α_i)``, while a URDF joint applies its
constant origin first and its rotation last. So joint i turns about the z axis of link
``wam_link{i}`` (whose frame is DH frame i−1 turned by q_i), and ``C_i`` becomes the origin
of the next joint (``xyz = (a_i, 0, d_i)``, ``rpy = (α_i, 0, 0)``). The fixed joint
``wam_tool_plate`` carries ``C_7``: link ``wam_tool_plate`` is DH frame 7. Below it,
``racket_string_bed`` sits at the string-bed centre with the tool plate's axes (normal x,
across y, shaft z), as :func:`~.kinematics.racket_pose` has it. The root link ``world`` is
the world frame of ``birdie.bus.frames`` and ``wam_base`` is DH frame 0.

Geometry (visual and collision alike) is the keep-out model's capsules as cylinders with
their radii (:data:`~.keepout.DEFAULT_SEGMENT_RADII`), the shoulder housing as a sphere,
and the racket's shaft and head (an elliptic head drawn as a thin box). Joint limits are
the safety filter's defaults (:class:`~.limits.JointLimits`): what birdie commands, inside
the mechanical stops. The effort limit is 0: birdie commands positions and models no torque.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from xml.sax.saxutils import quoteattr

from birdie.bus import frames as world
from birdie.drivers.wam import kinematics as kin
from birdie.drivers.wam.keepout import SEGMENTS, KeepOutConfig
from birdie.drivers.wam.limits import JointLimits

#: The checked-in URDF (the output of :func:`urdf_text` with the defaults).
URDF_PATH = Path(__file__).with_name("wam_racket.urdf")
ROBOT_NAME = "wam_racket"
#: Thickness of the racket-head box along the string-bed normal [m].
HEAD_THICKNESS = 0.01
#: Minimum length of a DH offset drawn as a link cylinder [m].
_MIN_LENGTH = 1e-9


def link_name(joint: int) -> str:
    """The URDF link joint ``joint`` (1..7) turns: its frame is DH frame ``joint − 1``
    rotated by ``q_joint`` about z."""
    return f"wam_link{joint}"


def joint_name(joint: int) -> str:
    """The URDF joint of WAM joint ``joint`` (1..7), as in ``birdie/wam/state``."""
    return f"wam_j{joint}"


def _num(value: float) -> str:
    """The shortest text that reads back as exactly ``value`` (no rounding in the file)."""
    value = float(value)
    return "0" if value == 0.0 else repr(value)


def _vec(values: tuple[float, ...]) -> str:
    return " ".join(_num(v) for v in values)


def _origin(xyz: tuple[float, float, float], rpy: tuple[float, float, float]) -> str:
    return f'<origin xyz="{_vec(xyz)}" rpy="{_vec(rpy)}"/>'


def _geometry(shape: str, origin: str, material: str) -> list[str]:
    """A visual and a collision element with the same ``shape`` at ``origin``."""
    return [
        "    <visual>",
        f"      {origin}",
        f"      <geometry>{shape}</geometry>",
        f'      <material name="{material}"/>',
        "    </visual>",
        "    <collision>",
        f"      {origin}",
        f"      <geometry>{shape}</geometry>",
        "    </collision>",
    ]


def _cylinder_along(axis: str, start: float, length: float, radius: float, at: tuple) -> list[str]:
    """A cylinder of ``length`` from ``start`` along local ``axis`` ("x" or "z"), offset
    by ``at`` (3,) [m]; URDF cylinders are centred and run along z."""
    centre = start + length / 2
    if axis == "z":
        xyz, rpy = (at[0], at[1], at[2] + centre), (0.0, 0.0, 0.0)
    else:
        xyz, rpy = (at[0] + centre, at[1], at[2]), (0.0, math.pi / 2, 0.0)
    shape = f'<cylinder radius="{_num(radius)}" length="{_num(abs(length))}"/>'
    return _geometry(shape, _origin(xyz, rpy), "wam_grey")


#: The keep-out capsule each nonzero DH offset of a link stands for: (joint, "d" or "a").
_CAPSULE_OF_OFFSET = {
    (3, "d"): "upper_arm",
    (3, "a"): "elbow_out",
    (4, "a"): "elbow_in",
    (5, "d"): "forearm",
    (7, "d"): "wrist",
}


def _link_geometry(joint: int, radii: dict[str, float]) -> list[str]:
    """Cylinders of the DH offsets of link ``joint``: d along z from the origin, then a
    along x, each with the radius of the keep-out capsule it stands for."""
    a, d = kin.DH_A[joint - 1], kin.DH_D[joint - 1]
    out: list[str] = []
    if abs(d) > _MIN_LENGTH:
        radius = radii[_CAPSULE_OF_OFFSET[joint, "d"]]
        out += _cylinder_along("z", 0.0, d, radius, (0.0, 0.0, 0.0))
    if abs(a) > _MIN_LENGTH:
        radius = radii[_CAPSULE_OF_OFFSET[joint, "a"]]
        out += _cylinder_along("x", 0.0, a, radius, (0.0, 0.0, d))
    return out


def urdf_text(
    *,
    base_position: tuple[float, float, float] = kin.DEFAULT_BASE,
    racket: kin.RacketGeometry | None = None,
    limits: JointLimits | None = None,
    keepout: KeepOutConfig | None = None,
) -> str:
    """The URDF document of the WAM and its racket.

    base_position: world position of DH frame 0 [m]; racket: the head on the tool plate;
    limits: joint ranges [rad] and speeds [rad/s]; keepout: capsule radii of the links [m]
    (None: the defaults of each).
    """
    racket = racket or kin.RacketGeometry()
    limits = limits or JointLimits()
    keepout = keepout or KeepOutConfig()
    radii = dict(zip((name for name, _, _ in SEGMENTS), keepout.segment_radii, strict=True))
    lines = [
        '<?xml version="1.0"?>',
        "<!-- Generated by birdie.drivers.wam.urdf from the DH table of"
        " birdie.drivers.wam.kinematics: do not edit; run `birdie urdf -o FILE`. -->",
        f"<robot name={quoteattr(ROBOT_NAME)}>",
        '  <material name="wam_grey"><color rgba="0.6 0.6 0.65 1"/></material>',
        '  <material name="racket_red"><color rgba="0.9 0.2 0.2 0.8"/></material>',
        f'  <link name="{world.WORLD_FRAME}"/>',
        '  <link name="wam_base">',
        *_geometry(
            f'<sphere radius="{_num(keepout.shoulder_radius)}"/>',
            _origin((0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
            "wam_grey",
        ),
        "  </link>",
        '  <joint name="wam_base" type="fixed">',
        f'    <parent link="{world.WORLD_FRAME}"/>',
        '    <child link="wam_base"/>',
        f"    {_origin(tuple(base_position), (0.0, 0.0, 0.0))}",
        "  </joint>",
    ]
    parent = "wam_base"
    xyz, rpy = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    for joint in range(1, kin.N_JOINTS + 1):
        i = joint - 1
        geometry = _link_geometry(joint, radii)
        lines += [f'  <link name="{link_name(joint)}">', *geometry, "  </link>"]
        lines += [
            f'  <joint name="{joint_name(joint)}" type="revolute">',
            f'    <parent link="{parent}"/>',
            f'    <child link="{link_name(joint)}"/>',
            f"    {_origin(xyz, rpy)}",
            '    <axis xyz="0 0 1"/>',
            f'    <limit lower="{_num(limits.position_min[i])}" '
            f'upper="{_num(limits.position_max[i])}" '
            f'velocity="{_num(limits.velocity[i])}" effort="0"/>',
            "  </joint>",
        ]
        parent = link_name(joint)
        xyz, rpy = (kin.DH_A[i], 0.0, kin.DH_D[i]), (kin.DH_ALPHA[i], 0.0, 0.0)
    shaft = racket.bed_offset - racket.head_semi_z
    head = (
        f'<box size="{_num(HEAD_THICKNESS)} {_num(2 * racket.head_semi_y)} '
        f'{_num(2 * racket.head_semi_z)}"/>'
    )
    lines += [
        '  <link name="wam_tool_plate">',
        *_geometry(
            f'<cylinder radius="{_num(radii["racket_shaft"])}" length="{_num(shaft)}"/>',
            _origin((0.0, 0.0, shaft / 2), (0.0, 0.0, 0.0)),
            "racket_red",
        ),
        "  </link>",
        '  <joint name="wam_tool_plate" type="fixed">',
        f'    <parent link="{parent}"/>',
        '    <child link="wam_tool_plate"/>',
        f"    {_origin(xyz, rpy)}",
        "  </joint>",
        '  <link name="racket_string_bed">',
        *_geometry(head, _origin((0.0, 0.0, 0.0), (0.0, 0.0, 0.0)), "racket_red"),
        "  </link>",
        '  <joint name="racket_string_bed" type="fixed">',
        '    <parent link="wam_tool_plate"/>',
        '    <child link="racket_string_bed"/>',
        f"    {_origin((0.0, 0.0, racket.bed_offset), (0.0, 0.0, 0.0))}",
        "  </joint>",
        "</robot>",
    ]
    return "\n".join(lines) + "\n"


def is_current(path: Path = URDF_PATH) -> bool:
    """True when the file at ``path`` is exactly what :func:`urdf_text` generates."""
    return path.is_file() and path.read_text(encoding="utf-8") == urdf_text()


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Flags of ``birdie urdf``."""
    parser.add_argument(
        "-o",
        "--output",
        metavar="FILE",
        help=f"write the URDF here (default: print it); the shipped copy is {URDF_PATH.name}",
    )


def run(args: argparse.Namespace) -> int:
    """Write (or print) the URDF."""
    text = urdf_text()
    if args.output is None:
        sys.stdout.write(text)
        return 0
    out = Path(args.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text, encoding="utf-8")
    print(f"urdf: wrote {out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    parser = argparse.ArgumentParser(prog="python -m birdie.drivers.wam.urdf", description=__doc__)
    add_arguments(parser)
    sys.exit(run(parser.parse_args()))
