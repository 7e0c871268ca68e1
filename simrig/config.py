"""Configuration of the rig's physics: arm servo, shuttle, serve machine and the court.

Frozen, keyword-only dataclasses validated on construction; every message names the field
and the allowed range. World-frame defaults come from :mod:`birdie.bus.frames`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from birdie.bus import frames
from birdie.simrig.errors import SimRigConfigError

N_JOINTS = 7

#: Quoted WAM joint ranges [rad] (PHYSICS.md): j1 ±150°, j2 ±113°, j3 ±157°, j4 −50…180°,
#: j5 −273…71°, j6 ±90°, j7 ±172°.
WAM_POSITION_MIN = tuple(
    math.radians(d) for d in (-150.0, -113.0, -157.0, -50.0, -273.0, -90.0, -172.0)
)
WAM_POSITION_MAX = tuple(math.radians(d) for d in (150.0, 113.0, 157.0, 180.0, 71.0, 90.0, 172.0))

#: Joint-space PD gains of libbarrett's default ``joint_position_control`` for the 7-DOF WAM
#: (kp [N m/rad], kd [N m s/rad]) and its ``control_signal_limit`` [N m], which caps the PD
#: output before gravity compensation is added.
LIBBARRETT_KP = (900.0, 2500.0, 600.0, 500.0, 50.0, 50.0, 8.0)
LIBBARRETT_KD = (10.0, 20.0, 5.0, 2.0, 0.5, 0.5, 0.05)
LIBBARRETT_TORQUE_LIMIT = (25.0, 20.0, 15.0, 15.0, 5.0, 5.0, 5.0)

#: Largest joint-velocity setpoint the rig accepts [rad/s]: an acceptance bound above what the
#: driver's safety filter lets through (drivers.wam.limits), not a tuning value. A setpoint
#: beyond it is a malformed command, as it would be for the real arm's driver.
RIG_VELOCITY_LIMIT = (4.0, 4.0, 5.0, 5.0, 8.0, 8.0, 8.0)

#: Home pose [rad]: ready for a lift, the racket hanging head-down in front of the robot with
#: the string-bed centre at ≈ (0.62, 0, 1.1) m and its face turned 40° up towards the net.
HOME_POSITION = (0.0, -0.25, 0.0, 1.9, 0.0, 0.8, 0.0)

#: Reflected motor (armature) inertia per joint [kg m²]. j1, j2, j4 are Barrett's published
#: reflected drive inertias of the 4-DOF arm (0.205, 0.094, 0.094); j3 takes j2's value and
#: the wrist values are an estimate for its smaller motors and lower gear ratios.
ARMATURE = (0.205, 0.094, 0.094, 0.094, 0.004, 0.004, 0.0008)


def _check_vector(name: str, values: tuple[float, ...], size: int) -> None:
    if len(values) != size:
        raise SimRigConfigError(f"`{name}` must have {size} entries, got {len(values)}")
    if not all(math.isfinite(v) for v in values):
        raise SimRigConfigError(f"`{name}` must be finite, got {values}")


def _check_positive(name: str, value: float) -> None:
    if not (math.isfinite(value) and value > 0.0):
        raise SimRigConfigError(f"`{name}` must be finite and > 0, got {value}")


def _check_non_negative(name: str, value: float) -> None:
    if not (math.isfinite(value) and value >= 0.0):
        raise SimRigConfigError(f"`{name}` must be finite and >= 0, got {value}")


@dataclass(frozen=True, kw_only=True)
class ArmConfig:
    """The WAM's joint servo as the real driver sees it (libbarrett's inner loop).

    kp: position gain per joint [N m/rad], (7,), > 0.
    kd: velocity gain per joint [N m s/rad], (7,), > 0. The servo torque is
        ``clip(kp (q_d − q) + kd (q̇_d − q̇), ±torque_limit) + g(q)`` with exact gravity
        compensation g(q), as libbarrett runs it.
    torque_limit: cap on the PD part of the torque [N m], (7,), > 0.
    position_min, position_max: accepted joint-position setpoints and joint stops [rad], (7,).
    velocity_limit: accepted joint-velocity setpoint magnitude [rad/s], (7,), > 0.
    home_position: joint positions after a reset [rad], (7,), inside the range.
    armature: reflected motor inertia [kg m²], (7,), >= 0.
    damping: viscous joint friction [N m s/rad], (7,), >= 0.
    """

    kp: tuple[float, ...] = LIBBARRETT_KP
    kd: tuple[float, ...] = LIBBARRETT_KD
    torque_limit: tuple[float, ...] = LIBBARRETT_TORQUE_LIMIT
    position_min: tuple[float, ...] = WAM_POSITION_MIN
    position_max: tuple[float, ...] = WAM_POSITION_MAX
    velocity_limit: tuple[float, ...] = RIG_VELOCITY_LIMIT
    home_position: tuple[float, ...] = HOME_POSITION
    armature: tuple[float, ...] = ARMATURE
    damping: tuple[float, ...] = (0.0,) * N_JOINTS

    def __post_init__(self) -> None:
        for name in (
            "kp", "kd", "torque_limit", "position_min", "position_max",
            "velocity_limit", "home_position", "armature", "damping",
        ):  # fmt: skip
            _check_vector(name, getattr(self, name), N_JOINTS)
        for name in ("kp", "kd", "torque_limit", "velocity_limit"):
            for i, value in enumerate(getattr(self, name)):
                _check_positive(f"{name}[{i}]", value)
        for name in ("armature", "damping"):
            for i, value in enumerate(getattr(self, name)):
                _check_non_negative(f"{name}[{i}]", value)
        for i in range(N_JOINTS):
            lo, hi = self.position_min[i], self.position_max[i]
            if not lo < hi:
                raise SimRigConfigError(
                    f"`position_min[{i}]` ({lo}) must be < `position_max[{i}]` ({hi})"
                )
            if not lo <= self.home_position[i] <= hi:
                raise SimRigConfigError(
                    f"`home_position[{i}]` must be in [{lo:.4f}, {hi:.4f}] rad, got {self.home_position[i]}"
                )


@dataclass(frozen=True, kw_only=True)
class ShuttleConfig:
    """The shuttlecock as a point mass with quadratic drag and its string-bed impact law.

    mass: [kg], > 0 (Cohen et al. 2015: ≈ 5 g).
    aero_length: L = 2M/(ρ S C_D) [m], > 0; the drag deceleration is |v| v / L (Cohen et al.:
        M = 5 g, ρ = 1.2 kg/m³, S = 28 cm², C_D = 0.6 give ≈ 4.96 m).
    radius: the shuttle's contact radius against the strings and its drawn size [m], > 0
        (S ≈ 28 cm² is a skirt of ≈ 0.03 m radius).
    restitution: normal coefficient of restitution against the strings, in [0, 1].
    friction: Coulomb coefficient of the tangential impulse at the strings, >= 0.

    A resting shuttle hit by a string bed moving at V along its normal leaves at
    (1 + e) V / (1 + m / m_eff), m_eff the racket's effective mass at the contact point
    (≈ 63 g at the bed centre for this WAM wrist and 85 g racket): 0.6 gives ≈ 1.48 V, and
    an incoming shuttle leaves faster still; racket sports report a shuttle leaving at about
    1.5× the racket-head speed, the top of the 1.1–1.5 V the issue asks for. (0.35, the
    first choice, gave 1.25 V, and the arm's derated speed could then not send a steeply
    falling shuttle over the net: see ``birdie.harness.make_ik_policy``.)
    Friction 0.3 lets the strings grip the feathers: a descending shuttle's sliding is
    mostly stopped, so it leaves close to the bed normal. Both values were chosen to land in
    that range; they are not fitted to a measurement of shuttle–string impacts.
    """

    mass: float = 0.005
    aero_length: float = 4.96
    radius: float = 0.03
    restitution: float = 0.6
    friction: float = 0.3

    def __post_init__(self) -> None:
        for name in ("mass", "aero_length", "radius"):
            _check_positive(name, getattr(self, name))
        if not (math.isfinite(self.restitution) and 0.0 <= self.restitution <= 1.0):
            raise SimRigConfigError(f"`restitution` must be in [0, 1], got {self.restitution}")
        _check_non_negative("friction", self.friction)


@dataclass(frozen=True, kw_only=True)
class SystemNoise:
    """Per-serve variation of the world that no sensor reports, drawn uniformly by the serve
    machine (its own generator, so the serves' aims stay the same with or without it).

    launch_speed_rel: the launch speed is scaled by 1 + U(−a, a), a in [0, 0.5].
    launch_angle_deg: elevation and azimuth each move by U(−a, a) [deg], a in [0, 10].
    aero_length_rel: each shuttle's drag length is L (1 + U(−a, a)), a in [0, 0.5].
    restitution_abs: each shuttle's string-bed restitution is e + U(−a, a), clipped to
        [0, 1], a in [0, 0.5].

    All zero (the default) is the deterministic rig. :meth:`unobservable` is the setting the
    learning experiments use: launch speed ±2 %, angles ±0.5°, L ±3 %, restitution ±0.05.
    """

    launch_speed_rel: float = 0.0
    launch_angle_deg: float = 0.0
    aero_length_rel: float = 0.0
    restitution_abs: float = 0.0

    def __post_init__(self) -> None:
        for name, high in (
            ("launch_speed_rel", 0.5),
            ("launch_angle_deg", 10.0),
            ("aero_length_rel", 0.5),
            ("restitution_abs", 0.5),
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0.0 <= value <= high):
                raise SimRigConfigError(f"`noise.{name}` must be in [0, {high}], got {value!r}")

    @property
    def active(self) -> bool:
        """Whether any variation is switched on."""
        return any(
            v > 0.0
            for v in (
                self.launch_speed_rel,
                self.launch_angle_deg,
                self.aero_length_rel,
                self.restitution_abs,
            )
        )

    @classmethod
    def unobservable(cls) -> SystemNoise:
        """The learning experiments' setting (see the class docstring)."""
        return cls(
            launch_speed_rel=0.02, launch_angle_deg=0.5, aero_length_rel=0.03, restitution_abs=0.05
        )


SERVE_MODES = ("random", "fixed")
INTEGRATORS = ("Euler", "implicitfast", "RK4")


@dataclass(frozen=True, kw_only=True)
class ServeConfig:
    """The serve machine on the far side of the net.

    mode: "random" draws each serve's crossing of the hitting plane uniformly from the
        crossing rectangle; "fixed" serves through ``crossing_centre`` every time.
    launch_position: where the shuttle leaves the machine, world frame [m], (3,).
    launch_speed: launch speed [m/s], > 0; the machine aims by elevation and azimuth.
    crossing_centre: (y, z) of the rectangle's centre on the plane x = x_hit [m].
    crossing_size: (width along y, height along z) of the rectangle [m], >= 0 each.
    """

    mode: str = "random"
    launch_position: tuple[float, float, float] = (6.5, 0.0, 1.2)
    launch_speed: float = 18.0
    crossing_centre: tuple[float, float] = (0.0, 1.5)
    crossing_size: tuple[float, float] = (1.0, 1.0)

    def __post_init__(self) -> None:
        if self.mode not in SERVE_MODES:
            raise SimRigConfigError(f"`mode` must be one of {SERVE_MODES}, got {self.mode!r}")
        _check_vector("launch_position", self.launch_position, 3)
        _check_positive("launch_speed", self.launch_speed)
        _check_vector("crossing_centre", self.crossing_centre, 2)
        _check_vector("crossing_size", self.crossing_size, 2)
        for i, value in enumerate(self.crossing_size):
            _check_non_negative(f"crossing_size[{i}]", value)
        if self.launch_position[2] <= 0.0:
            raise SimRigConfigError(
                f"`launch_position[2]` must be above the floor, got {self.launch_position[2]}"
            )


@dataclass(frozen=True, kw_only=True)
class RigConfig:
    """Everything the rig's physics needs.

    timestep: physics step [s], > 0 (1 ms).
    integrator: MuJoCo's integrator for the arm, one of ``INTEGRATORS``. The shuttle is not
        integrated by MuJoCo (its own RK4, :mod:`birdie.simrig.shuttle`), so PHYSICS.md's
        Euler drift does not apply; for the servoed arm at 1 ms semi-implicit Euler is
        stable (h·kd/I < 0.05 on every joint) and ≈ 30 % cheaper per step than
        implicitfast. Over a 3 m/s swing the string bed stays within 2.5 mm (Euler) and
        1.3 mm (implicitfast) of MuJoCo's RK4 (tested).
    control_period: one ``Rig.step`` [s], a whole multiple of ``timestep`` (libbarrett: 2 ms).
    gravity: [m/s²], > 0.
    base_height: WAM base frame height above the floor [m].
    x_hit: the hitting plane x = x_hit [m], between the base and the net.
    net_x, net_height_posts, net_height_centre, net_depth: the net plane, its top at the posts
        and at the centre, and its depth from the top tape down [m].
    court_half_length, court_width: court size [m].
    target_centre, target_size: (x, y) centre and (length, width) of the target rectangle on
        the far side [m].
    seed: seed of the serve machine's random generator.
    noise: per-serve variation no sensor reports (:class:`SystemNoise`; none by default).
    """

    timestep: float = 0.001
    integrator: str = "Euler"
    control_period: float = 0.002
    gravity: float = 9.81
    base_height: float = frames.WAM_BASE_HEIGHT
    x_hit: float = frames.DEFAULT_X_HIT
    net_x: float = frames.NET_X
    net_height_posts: float = frames.NET_HEIGHT_POSTS
    net_height_centre: float = frames.NET_HEIGHT_CENTRE
    net_depth: float = 0.76
    court_half_length: float = frames.COURT_HALF_LENGTH
    court_width: float = frames.COURT_WIDTH
    target_centre: tuple[float, float] = (6.5, 0.0)
    target_size: tuple[float, float] = (2.0, 2.0)
    seed: int = 0
    arm: ArmConfig = field(default_factory=ArmConfig)
    shuttle: ShuttleConfig = field(default_factory=ShuttleConfig)
    serve: ServeConfig = field(default_factory=ServeConfig)
    noise: SystemNoise = field(default_factory=SystemNoise)

    def __post_init__(self) -> None:
        for name in (
            "timestep", "control_period", "gravity", "base_height", "net_height_posts",
            "net_height_centre", "net_depth", "court_half_length", "court_width",
        ):  # fmt: skip
            _check_positive(name, getattr(self, name))
        if self.integrator not in INTEGRATORS:
            raise SimRigConfigError(
                f"`integrator` must be one of {INTEGRATORS}, got {self.integrator!r}"
            )
        ratio = self.control_period / self.timestep
        if round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-9:
            raise SimRigConfigError(
                f"`control_period` ({self.control_period}) must be a whole multiple of `timestep` ({self.timestep})"
            )
        if not (math.isfinite(self.x_hit) and 0.0 < self.x_hit < self.net_x):
            raise SimRigConfigError(
                f"`x_hit` must be in (0, net_x={self.net_x}) m, got {self.x_hit}"
            )
        if self.net_depth >= min(self.net_height_posts, self.net_height_centre):
            raise SimRigConfigError(
                f"`net_depth` must be below the net's top, got {self.net_depth}"
            )
        _check_vector("target_centre", self.target_centre, 2)
        _check_vector("target_size", self.target_size, 2)
        for i, value in enumerate(self.target_size):
            _check_positive(f"target_size[{i}]", value)
        if self.target_centre[0] - self.target_size[0] / 2 <= self.net_x:
            raise SimRigConfigError(
                f"`target_centre` must put the target beyond the net at x={self.net_x}"
            )
        if self.serve.launch_position[0] <= self.x_hit:
            raise SimRigConfigError(
                f"`serve.launch_position[0]` must be beyond x_hit={self.x_hit}, got {self.serve.launch_position[0]}"
            )
        if not isinstance(self.seed, int) or self.seed < 0:
            raise SimRigConfigError(f"`seed` must be an int >= 0, got {self.seed!r}")

    @property
    def substeps(self) -> int:
        """Physics steps per control period."""
        return round(self.control_period / self.timestep)

    def net_height(self, y: float) -> float:
        """Height of the net's top at lateral position y [m] (linear from centre to posts)."""
        half = self.court_width / 2
        share = min(abs(y), half) / half
        return self.net_height_centre + (self.net_height_posts - self.net_height_centre) * share
