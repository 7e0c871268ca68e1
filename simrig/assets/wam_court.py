"""MJCF of the rig, generated from the WAM's standard DH table: arm, racket, shuttle, court.

Body ``link{i}`` is DH frame i−1 turned by joint i about its z axis, so its joint axis is
the body's z axis and its child sits at the constant offset ``Trans_z(d_i) Trans_x(a_i)
Rot_x(α_i)``; site ``tool_plate`` is DH frame 7. Link i's inertial parameters are Barrett's
(WAM inertial specifications, given in DH frame i) moved into body ``link{i}``.

The servo: one ``position`` actuator per joint with kp and kv, driven with the control
q_d + (kd/kp) q̇_d, gives kp (q_d − q) + kd (q̇_d − q̇), clamped to the PD torque limit;
``gravcomp`` on every moving body with ``actuatorgravcomp`` adds exact gravity compensation
to the actuator torque (libbarrett adds its gravity term after its PD limit, as here).
The integrator is the configuration's (semi-implicit Euler at 1 ms by default, see
:class:`~birdie.simrig.config.RigConfig`); MuJoCo's contacts are disabled because nothing
in the rig uses them: the shuttle is a kinematic (mocap) marker whose flight and contacts
:mod:`birdie.simrig.shuttle` integrates.

``python -m birdie.simrig.assets.wam_court`` rewrites ``wam_court.xml`` (the default
configuration) next to this file; the rig itself compiles :func:`build_mjcf` of its own
configuration, and a test keeps the shipped file current.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from birdie.bus import frames
from birdie.simrig.config import N_JOINTS, RigConfig

#: Standard DH parameters of the 7-DOF WAM (PHYSICS.md): a [m], α [rad], d [m].
DH_A = (0.0, 0.0, 0.045, -0.045, 0.0, 0.0, 0.0)
DH_ALPHA = (-math.pi / 2, math.pi / 2, -math.pi / 2, math.pi / 2, -math.pi / 2, math.pi / 2, 0.0)
DH_D = (0.0, 0.0, 0.55, 0.0, 0.3, 0.0, 0.06)

#: Barrett WAM 7-DOF inertial specifications per link i, in DH frame i: mass [kg],
#: centre of mass (3,) [m] and inertia about it (Ixx, Iyy, Izz, Ixy, Ixz, Iyz) [kg m²].
#: The masses match the public WAM models (base 9.97 kg, not simulated: it is fixed).
LINK_INERTIALS = (
    (10.76768767, (-0.00443422, 0.12189039, -0.00066489),
     (0.13488033, 0.11328369, 0.09046330, -0.00213041, -0.00012485, 0.00068555)),
    (3.87493756, (-0.00236983, 0.03105614, 0.01542114),
     (0.02140958, 0.01558906, 0.01377875, 0.00027172, 0.00002461, -0.00181920)),
    (1.80228141, (-0.03825858, 0.20750770, 0.00003309),
     (0.05911077, 0.00324550, 0.05927043, -0.00249612, 0.00000738, -0.00001767)),
    (2.40016804, (0.00498512, -0.00022942, 0.13271662),
     (0.01491672, 0.01482922, 0.00294463, 0.00001741, -0.00150604, -0.00002109)),
    (0.12376019, (0.00008921, 0.00511217, 0.00435824),
     (0.00005029, 0.00007582, 0.00006270, 0.00000020, -0.00000005, 0.00000359)),
    (0.41797364, (-0.00012262, -0.01703194, 0.02468336),
     (0.00055516, 0.00024367, 0.00045358, 0.00000061, -0.00000074, -0.00004590)),
    (0.06864753, (-0.00007974, 0.00016313, -0.00323552),
     (0.00003773, 0.00003806, 0.00007408, -0.00000019, 0.0, 0.0)),
)  # fmt: skip

#: Occluder capsules per body, in body coordinates: (from (3,), to (3,), radius) [m].
#: Rough WAM outer shapes: base pedestal and shoulder housing, upper arm, elbow, forearm,
#: wrist; the cameras treat them as what can hide the shuttle.
LINK_CAPSULES = {
    "world": (
        ((0.0, 0.0, 0.05), (0.0, 0.0, 0.60), 0.08),
        ((0.0, 0.0, 0.62), (0.0, 0.0, 0.66), 0.12),
    ),
    "link1": (
        ((0.0, 0.0, -0.33), (0.0, 0.0, -0.10), 0.10),
        ((0.0, -0.09, 0.0), (0.0, 0.09, 0.0), 0.08),
    ),
    "link3": (((0.0, 0.0, 0.06), (0.0, 0.0, 0.50), 0.06),),
    "link4": (((0.0, 0.0, -0.06), (0.0, 0.0, 0.06), 0.06),),
    "link5": (((0.0, 0.0, 0.05), (0.0, 0.0, 0.25), 0.05),),
    "link6": (((0.0, 0.0, -0.045), (0.0, 0.0, 0.045), 0.045),),
    "link7": (((0.0, 0.0, 0.0), (0.0, 0.0, 0.05), 0.04),),
}

#: Racket parts on the tool plate (z along the shaft): handle and shaft as solid cylinders
#: (mass [kg], z from, z to, radius [m]) and the head frame as an elliptic ring at the
#: string-bed centre. ≈ 85 g in all, a typical strung badminton racket.
RACKET_HANDLE = (0.030, 0.0, 0.20, 0.015)
RACKET_SHAFT = (0.012, 0.20, frames.RACKET_BED_OFFSET - frames.RACKET_HEAD_SEMI_Z, 0.005)
RACKET_HEAD_MASS = 0.043

#: The racket's occluders in body ``racket`` (the tool plate): handle, and the head as the
#: capsule spanning its ellipse (radius the smaller semi-axis).
_HEAD_HALF = frames.RACKET_HEAD_SEMI_Z - frames.RACKET_HEAD_SEMI_Y
LINK_CAPSULES["racket"] = (
    ((0.0, 0.0, RACKET_HANDLE[1]), (0.0, 0.0, RACKET_HANDLE[2]), RACKET_HANDLE[3]),
    (
        (0.0, 0.0, frames.RACKET_BED_OFFSET - _HEAD_HALF),
        (0.0, 0.0, frames.RACKET_BED_OFFSET + _HEAD_HALF),
        frames.RACKET_HEAD_SEMI_Y,
    ),
)

#: Geom groups: 0 court, 1 racket visuals, 2 link and racket capsules, 3 shuttle.
GROUP_OCCLUDER = 2


def _fmt(values: object) -> str:
    return " ".join(f"{float(v):.12g}" for v in np.ravel(values))


def _rot_x(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _inertia_matrix(six: tuple[float, ...]) -> np.ndarray:
    ixx, iyy, izz, ixy, ixz, iyz = six
    return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])


def _link_inertial_in_body(i: int) -> tuple[float, np.ndarray, np.ndarray]:
    """Link i+1's mass, COM (3,) and inertia (3, 3) in body link{i+1} (DH frame i+1 → body)."""
    mass, com, six = LINK_INERTIALS[i]
    rotation = _rot_x(DH_ALPHA[i])
    offset = np.array([DH_A[i], 0.0, DH_D[i]])
    return mass, offset + rotation @ np.asarray(com), rotation @ _inertia_matrix(six) @ rotation.T


def racket_inertial() -> tuple[float, np.ndarray, np.ndarray]:
    """The racket's mass [kg], COM (3,) [m] and inertia about the COM (3, 3) on the tool plate."""
    parts: list[tuple[float, np.ndarray, np.ndarray]] = []
    for mass, z0, z1, radius in (RACKET_HANDLE, RACKET_SHAFT):
        length = z1 - z0
        side = mass * (3 * radius**2 + length**2) / 12
        parts.append(
            (mass, np.array([0.0, 0.0, (z0 + z1) / 2]), np.diag([side, side, mass * radius**2 / 2]))
        )
    b, c = frames.RACKET_HEAD_SEMI_Y, frames.RACKET_HEAD_SEMI_Z
    m = RACKET_HEAD_MASS
    parts.append(
        (
            m,
            np.array([0.0, 0.0, frames.RACKET_BED_OFFSET]),
            np.diag([m * (b**2 + c**2) / 2, m * c**2 / 2, m * b**2 / 2]),
        )
    )
    total = sum(p[0] for p in parts)
    com = sum(p[0] * p[1] for p in parts) / total
    inertia = np.zeros((3, 3))
    for mass, centre, own in parts:
        r = centre - com
        inertia += own + mass * (np.dot(r, r) * np.eye(3) - np.outer(r, r))
    return total, com, inertia


def _full_inertia(inertia: np.ndarray) -> str:
    return _fmt(
        [inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2], inertia[1, 2]]
    )


def _capsules(body: str, indent: str, visuals: bool) -> list[str]:
    if not visuals:
        return []
    return [
        f'{indent}<geom name="occ_{body}_{k}" class="occluder" fromto="{_fmt(p0)} {_fmt(p1)}" size="{radius:.12g}"/>'
        for k, (p0, p1, radius) in enumerate(LINK_CAPSULES.get(body, ()))
    ]


def _arm(config: RigConfig, visuals: bool) -> list[str]:
    arm = config.arm
    lines: list[str] = []
    indent = "    "
    for i in range(N_JOINTS):
        name = f"link{i + 1}"
        if i == 0:
            placement = f'pos="0 0 {config.base_height:.12g}"'
        else:
            quat = [math.cos(DH_ALPHA[i - 1] / 2), math.sin(DH_ALPHA[i - 1] / 2), 0.0, 0.0]
            placement = f'pos="{_fmt([DH_A[i - 1], 0.0, DH_D[i - 1]])}" quat="{_fmt(quat)}"'
        mass, com, inertia = _link_inertial_in_body(i)
        lines += [
            f'{indent}<body name="{name}" {placement} gravcomp="1">',
            f'{indent}  <inertial pos="{_fmt(com)}" mass="{mass:.12g}" fullinertia="{_full_inertia(inertia)}"/>',
            f'{indent}  <joint name="j{i + 1}" axis="0 0 1" range="{arm.position_min[i]:.12g} {arm.position_max[i]:.12g}"'
            f' armature="{arm.armature[i]:.12g}" damping="{arm.damping[i]:.12g}" actuatorgravcomp="true"/>',
            *_capsules(name, indent + "  ", visuals),
        ]
        indent += "  "
    racket_mass, racket_com, racket_inertia = racket_inertial()
    b, c = frames.RACKET_HEAD_SEMI_Y, frames.RACKET_HEAD_SEMI_Z
    bed = frames.RACKET_BED_OFFSET
    handle, shaft = RACKET_HANDLE, RACKET_SHAFT
    lines += [
        f'{indent}<site name="tool_plate" pos="{_fmt([DH_A[6], 0.0, DH_D[6]])}"/>',
        f'{indent}<body name="racket" pos="{_fmt([DH_A[6], 0.0, DH_D[6]])}" gravcomp="1">',
        f'{indent}  <inertial pos="{_fmt(racket_com)}" mass="{racket_mass:.12g}" fullinertia="{_full_inertia(racket_inertia)}"/>',
        *(
            [
                f'{indent}  <geom name="racket_handle" class="visual" type="capsule" fromto="0 0 {handle[1]:.12g} 0 0 {handle[2]:.12g}" size="{handle[3]:.12g}"/>',
                f'{indent}  <geom name="racket_shaft" class="visual" type="capsule" fromto="0 0 {shaft[1]:.12g} 0 0 {shaft[2]:.12g}" size="{shaft[3]:.12g}"/>',
                f'{indent}  <geom name="racket_head" class="visual" type="ellipsoid" pos="0 0 {bed:.12g}" size="0.004 {b:.12g} {c:.12g}" rgba="0.9 0.9 0.9 0.5"/>',
            ]
            if visuals
            else []
        ),
        *_capsules("racket", indent + "  ", visuals),
        f'{indent}  <site name="string_bed" pos="0 0 {bed:.12g}"/>',
        f"{indent}</body>",
    ]
    for _ in range(N_JOINTS):
        indent = indent[:-2]
        lines.append(f"{indent}</body>")
    return lines


def _court(config: RigConfig) -> list[str]:
    width, half = config.court_width, config.court_half_length
    net_x, line = config.net_x, 0.04
    far, near = net_x + half, net_x - half
    lines = [
        '    <geom name="floor" class="court" type="plane" size="20 20 0.1" rgba="0.25 0.45 0.3 1"/>',
        f'    <geom name="net" class="court" type="box" pos="{net_x:.12g} 0 {config.net_height_posts - config.net_depth / 2:.12g}"'
        f' size="0.002 {width / 2:.12g} {config.net_depth / 2:.12g}" rgba="0.1 0.1 0.1 0.6"/>',
    ]
    for sign, tag in ((1, "left"), (-1, "right")):
        lines.append(
            f'    <geom name="post_{tag}" class="court" type="cylinder" fromto="{net_x:.12g} {sign * width / 2:.12g} 0'
            f' {net_x:.12g} {sign * width / 2:.12g} {config.net_height_posts:.12g}" size="0.02" rgba="0.8 0.8 0.8 1"/>'
        )
    segments = {
        "baseline_near": ((near, -width / 2), (near, width / 2)),
        "baseline_far": ((far, -width / 2), (far, width / 2)),
        "sideline_left": ((near, width / 2), (far, width / 2)),
        "sideline_right": ((near, -width / 2), (far, -width / 2)),
        "short_service_near": ((net_x - 1.98, -width / 2), (net_x - 1.98, width / 2)),
        "short_service_far": ((net_x + 1.98, -width / 2), (net_x + 1.98, width / 2)),
        "centre_near": ((near, 0.0), (net_x - 1.98, 0.0)),
        "centre_far": ((net_x + 1.98, 0.0), (far, 0.0)),
    }
    for name, ((x0, y0), (x1, y1)) in segments.items():
        centre = ((x0 + x1) / 2, (y0 + y1) / 2)
        size = (max(abs(x1 - x0) / 2, line / 2), max(abs(y1 - y0) / 2, line / 2))
        lines.append(
            f'    <geom name="line_{name}" class="court" type="box" pos="{centre[0]:.12g} {centre[1]:.12g} 0.0005"'
            f' size="{size[0]:.12g} {size[1]:.12g} 0.0005" rgba="1 1 1 1"/>'
        )
    (tx, ty), (lx, ly) = config.target_centre, config.target_size
    lines.append(
        f'    <geom name="target" class="court" type="box" pos="{tx:.12g} {ty:.12g} 0.001"'
        f' size="{lx / 2:.12g} {ly / 2:.12g} 0.001" rgba="0.9 0.6 0.1 0.6"/>'
    )
    return lines


def _actuators(config: RigConfig) -> list[str]:
    arm = config.arm
    return [
        f'    <position name="servo{i + 1}" joint="j{i + 1}" kp="{arm.kp[i]:.12g}" kv="{arm.kd[i]:.12g}"'
        f' ctrllimited="false" forcelimited="true" forcerange="{-arm.torque_limit[i]:.12g} {arm.torque_limit[i]:.12g}"/>'
        for i in range(N_JOINTS)
    ]


def build_mjcf(config: RigConfig, *, visuals: bool = True) -> str:
    """The rig's MJCF for a configuration, as a string.

    visuals: include the court, link capsules, racket and shuttle geoms. They are massless
    and contact-free, so leaving them out changes no dynamics; the rig compiles without them
    (MuJoCo would place every geom at every step) and computes occluders from
    :data:`LINK_CAPSULES` itself.
    """
    shuttle = config.shuttle
    x0, y0, z0 = config.serve.launch_position
    return "\n".join(
        [
            '<mujoco model="birdie_wam_court">',
            '  <compiler angle="radian" autolimits="true"/>',
            f'  <option timestep="{config.timestep:.12g}" integrator="{config.integrator}" gravity="0 0 {-config.gravity:.12g}">',
            '    <flag contact="disable"/>',
            "  </option>",
            "  <default>",
            '    <geom contype="0" conaffinity="0"/>',
            '    <default class="visual"><geom group="1" mass="0" rgba="0.3 0.3 0.35 1"/></default>',
            f'    <default class="occluder"><geom group="{GROUP_OCCLUDER}" type="capsule" mass="0" rgba="0.6 0.6 0.65 0.3"/></default>',
            '    <default class="court"><geom group="0"/></default>',
            "  </default>",
            "  <worldbody>",
            *(_court(config) if visuals else []),
            *_capsules("world", "    ", visuals),
            *_arm(config, visuals),
            f'    <body name="shuttle" mocap="true" pos="{_fmt([x0, y0, z0])}">',
            *(
                [
                    f'      <geom name="shuttle" type="sphere" size="{shuttle.radius:.12g}" group="3" rgba="1 1 1 1"/>'
                ]
                if visuals
                else []
            ),
            "    </body>",
            "  </worldbody>",
            "  <actuator>",
            *_actuators(config),
            "  </actuator>",
            f'  <keyframe><key name="home" qpos="{_fmt(config.arm.home_position)}" ctrl="{_fmt(config.arm.home_position)}"/></keyframe>',
            "</mujoco>",
            "",
        ]
    )


#: The shipped MJCF of the default configuration.
DEFAULT_MJCF_PATH = Path(__file__).with_name("wam_court.xml")


def main() -> None:
    """Rewrite the shipped ``wam_court.xml`` from the default configuration."""
    DEFAULT_MJCF_PATH.write_text(build_mjcf(RigConfig()), encoding="utf-8")


if __name__ == "__main__":
    main()
