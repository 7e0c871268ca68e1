"""The serve machine: aims each serve through a chosen point of the robot's hitting plane.

With no wind and no lift the shuttle flies in the vertical plane of its launch direction, so
a serve through (y, z) on x = x_hit fixes the azimuth exactly and leaves one unknown, the
elevation. At construction the machine integrates a fan of planar flights at its launch
speed (the same RK4 step as the rig) and tabulates their height at the horizontal
distances the crossing area needs; a serve then takes the elevation on the high branch
(the lob, descending steeply near terminal velocity) by interpolating that table.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from birdie.simrig.config import ServeConfig, SystemNoise
from birdie.simrig.errors import SimRigConfigError

#: Elevations tabulated [rad] and their number (0.1° apart).
ELEVATION_RANGE = (math.radians(20.0), math.radians(88.0))
N_ELEVATIONS = 681
#: Horizontal distances tabulated across the crossing area.
N_DISTANCES = 24
#: Longest flight integrated [s].
MAX_FLIGHT = 8.0


@dataclass(frozen=True)
class Serve:
    """One serve: launch position [m] (3,), launch velocity [m/s] (3,) in the world frame,
    the point (y, z) [m] of the hitting plane it was aimed through, and this shuttle's drag
    length [m] and string-bed restitution (None: the rig's :class:`ShuttleConfig` values)."""

    position: tuple[float, float, float]
    velocity: tuple[float, float, float]
    aim: tuple[float, float]
    aero_length: float | None = None
    restitution: float | None = None


def launch_velocity(speed: float, elevation: float, azimuth: float) -> tuple[float, float, float]:
    """The launch velocity [m/s] (3,) of a speed [m/s], elevation and azimuth [rad]."""
    horizontal = speed * math.cos(elevation)
    return (
        horizontal * math.cos(azimuth),
        horizontal * math.sin(azimuth),
        speed * math.sin(elevation),
    )


def _planar_flights(
    speed: float,
    elevations: np.ndarray,
    h: float,
    gravity: float,
    inv_length: float,
    s_stop: float,
    z_stop: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Horizontal distance and height (n_steps, n) of planar flights from the origin, until
    each has flown past s_stop or fallen below z_stop [m]."""
    vs, vh = speed * np.cos(elevations), speed * np.sin(elevations)
    s = np.zeros_like(vs)
    z = np.zeros_like(vs)
    distances, heights = [s], [z]

    def accel(us: np.ndarray, uh: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        k = inv_length * np.sqrt(us * us + uh * uh)
        return -k * us, -gravity - k * uh

    for _ in range(int(MAX_FLIGHT / h)):
        a1 = accel(vs, vh)
        v2 = (vs + 0.5 * h * a1[0], vh + 0.5 * h * a1[1])
        a2 = accel(*v2)
        v3 = (vs + 0.5 * h * a2[0], vh + 0.5 * h * a2[1])
        a3 = accel(*v3)
        v4 = (vs + h * a3[0], vh + h * a3[1])
        a4 = accel(*v4)
        s = s + h / 6 * (vs + 2 * (v2[0] + v3[0]) + v4[0])
        z = z + h / 6 * (vh + 2 * (v2[1] + v3[1]) + v4[1])
        vs = vs + h / 6 * (a1[0] + 2 * (a2[0] + a3[0]) + a4[0])
        vh = vh + h / 6 * (a1[1] + 2 * (a2[1] + a3[1]) + a4[1])
        distances.append(s)
        heights.append(z)
        if np.all((s > s_stop) | (z < z_stop)):
            break
    return np.array(distances), np.array(heights)


class ServeMachine:
    """Draws serves from a :class:`ServeConfig`.

    x_hit: hitting plane [m]; gravity [m/s²]; aero_length: the shuttle's L [m]; step: the
    rig's control period [s] (the flight integrator's step); rng: the generator of random
    serves. Raises :class:`SimRigConfigError` if a corner of the crossing area cannot be
    reached at the configured launch speed. noise: the per-serve variation applied after
    aiming (launch speed and angles, the shuttle's drag length and restitution, whose
    nominal value is ``restitution``), drawn from ``noise_rng``.
    """

    def __init__(
        self,
        config: ServeConfig,
        *,
        x_hit: float,
        gravity: float,
        aero_length: float,
        step: float,
        rng: np.random.Generator,
        noise: SystemNoise | None = None,
        noise_rng: np.random.Generator | None = None,
        restitution: float = 0.6,
    ) -> None:
        self.config = config
        self._x_hit = float(x_hit)
        self._rng = rng
        self._noise = noise if noise is not None else SystemNoise()
        self._noise_rng = noise_rng if noise_rng is not None else np.random.default_rng(0)
        self._aero_length = float(aero_length)
        self._restitution = float(restitution)
        x0, y0, _ = config.launch_position
        (cy, cz), (wy, wz) = config.crossing_centre, config.crossing_size
        corners_y = (cy - wy / 2, cy + wy / 2)
        distances = [math.hypot(x0 - x_hit, y0 - y) for y in (*corners_y, cy)]
        lateral_min = (
            0.0 if corners_y[0] <= y0 <= corners_y[1] else min(abs(y - y0) for y in corners_y)
        )
        s_min = math.hypot(x0 - x_hit, lateral_min)
        s_max = max(distances)
        self._s_grid = np.linspace(s_min, s_max if s_max > s_min else s_min + 1e-6, N_DISTANCES)
        self._elevations = np.linspace(*ELEVATION_RANGE, N_ELEVATIONS)
        z_stop = cz - wz / 2 - config.launch_position[2] - 1.0
        s_traj, z_traj = _planar_flights(
            config.launch_speed,
            self._elevations,
            step,
            gravity,
            1.0 / aero_length,
            s_max + 0.01,
            z_stop,
        )
        self._heights = np.full((N_ELEVATIONS, N_DISTANCES), np.nan)
        for j, s_target in enumerate(self._s_grid):
            reached = s_traj >= s_target
            k = np.argmax(reached, axis=0)
            ok = reached[k, np.arange(N_ELEVATIONS)] & (k > 0)
            cols = np.arange(N_ELEVATIONS)[ok]
            k = k[ok]
            f = (s_target - s_traj[k - 1, cols]) / (s_traj[k, cols] - s_traj[k - 1, cols])
            self._heights[cols, j] = z_traj[k - 1, cols] + f * (
                z_traj[k, cols] - z_traj[k - 1, cols]
            )
        for y in corners_y:
            for z in (cz - wz / 2, cz + wz / 2):
                self._elevation(y, z)

    def _elevation(self, y: float, z: float) -> float:
        x0, y0, z0 = self.config.launch_position
        s = math.hypot(x0 - self._x_hit, y0 - y)
        column = np.interp(s, self._s_grid, np.arange(N_DISTANCES))
        j = min(int(column), N_DISTANCES - 2)
        f = column - j
        heights = (1 - f) * self._heights[:, j] + f * self._heights[:, j + 1]
        rise = z - z0
        valid = np.isfinite(heights)
        if not valid.any() or rise > np.nanmax(heights):
            raise SimRigConfigError(
                f"`serve.launch_speed` = {self.config.launch_speed} m/s cannot reach (y={y:.3f}, z={z:.3f}) on"
                f" x_hit={self._x_hit} from `serve.launch_position` {self.config.launch_position}"
            )
        top = int(np.nanargmax(heights))
        branch = heights[top:]
        last = (
            top + int(np.argmax(~np.isfinite(branch)))
            if not np.isfinite(branch).all()
            else N_ELEVATIONS
        )
        branch = heights[top:last]
        if rise < branch[-1]:
            raise SimRigConfigError(
                f"(y={y:.3f}, z={z:.3f}) is below every high serve at `serve.launch_speed` = {self.config.launch_speed} m/s"
            )
        return float(np.interp(rise, branch[::-1], self._elevations[top:last][::-1]))

    def aim(self, y: float, z: float) -> Serve:
        """The serve through (y, z) [m] on the hitting plane."""
        x0, y0, z0 = self.config.launch_position
        elevation = self._elevation(y, z)
        azimuth = math.atan2(y - y0, self._x_hit - x0)
        velocity = launch_velocity(self.config.launch_speed, elevation, azimuth)
        return Serve(
            position=(float(x0), float(y0), float(z0)), velocity=velocity, aim=(float(y), float(z))
        )

    def reseed(self, rng: np.random.Generator, noise_rng: np.random.Generator) -> None:
        """Draw the following aims from ``rng`` and the system noise from ``noise_rng``."""
        self._rng = rng
        self._noise_rng = noise_rng

    def next(self) -> Serve:
        """The next serve: uniform over the crossing area ("random") or through its centre
        ("fixed"), then varied by the system noise (if any)."""
        (cy, cz), (wy, wz) = self.config.crossing_centre, self.config.crossing_size
        if self.config.mode == "fixed":
            serve = self.aim(cy, cz)
        else:
            y = cy + wy * (self._rng.random() - 0.5)
            z = cz + wz * (self._rng.random() - 0.5)
            serve = self.aim(y, z)
        return self._varied(serve) if self._noise.active else serve

    def _varied(self, serve: Serve) -> Serve:
        """The serve with this shuttle's launch, drag length and restitution drawn."""
        noise, draw = self._noise, self._noise_rng.uniform
        speed_scale = 1.0 + draw(-noise.launch_speed_rel, noise.launch_speed_rel)
        d_elevation, d_azimuth = np.radians(
            draw(-noise.launch_angle_deg, noise.launch_angle_deg, size=2)
        )
        length = self._aero_length * (1.0 + draw(-noise.aero_length_rel, noise.aero_length_rel))
        restitution = self._restitution + draw(-noise.restitution_abs, noise.restitution_abs)
        vx, vy, vz = serve.velocity
        speed = math.sqrt(vx * vx + vy * vy + vz * vz) * speed_scale
        elevation = math.atan2(vz, math.hypot(vx, vy)) + float(d_elevation)
        azimuth = math.atan2(vy, vx) + float(d_azimuth)
        return Serve(
            position=serve.position,
            velocity=launch_velocity(speed, elevation, azimuth),
            aim=serve.aim,
            aero_length=float(length),
            restitution=float(min(max(restitution, 0.0), 1.0)),
        )
