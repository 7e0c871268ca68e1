"""Interception prediction: where and when the shuttle crosses the hitting plane x = x_hit.

The mean is carried forward in coarse RK4 steps (a fraction of the drag time scale L/|v|,
so the step adapts to the speed; at most 40 ms); the covariance follows in steps of
`covariance_substeps` of those with their state-transition matrix, P ← Φ P Φᵀ + Q. The
mean must be right to 0.1 mm, the covariance to about 1 % (3 substeps change its standard
deviations by 0.2 %), and this halves the cost. In the step that crosses the plane, the
crossing time is the root of the cubic Hermite interpolant of x(t) (Newton), the state
there comes from one partial RK4 step, and a last Newton correction along the flow
removes the interpolant's error.

At the crossing the state covariance is projected onto the plane along the flow,
P_plane = M P Mᵀ with M = I − f e_xᵀ / v_x (f the state derivative), and the crossing time
has variance P_xx / v_x² (first order: δt = −δx / v_x).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from birdie.bus.frames import DEFAULT_X_HIT
from birdie.bus.schemas import birdie_pb2
from birdie.estimation.errors import ConfigError, StateError
from birdie.estimation.flight import (
    STATE_DIM,
    FlightModel,
    as_state,
    rk4_mean_step,
    rk4_step,
)
from birdie.estimation.noise import ProcessNoise


@dataclass(frozen=True, kw_only=True)
class InterceptConfig:
    """Configuration of the hitting-plane predictor.

    x_hit: hitting plane x = x_hit in the world frame [m].
    step_fraction: RK4 step as a fraction of the drag time scale L/|v|, in (0, 0.5].
    max_step_s: longest RK4 step [s], in (0, 0.2].
    max_horizon_s: give up if the plane is not reached within this time [s], in (0, 30].
    covariance_substeps: mean steps per transition-matrix step of the covariance, in [1, 20]
        (1: both on the same steps).
    floor_z: the shuttle has landed when z drops below this height [m].
    process_noise: process noise added on the way (should match the EKF's).
    """

    x_hit: float = DEFAULT_X_HIT
    step_fraction: float = 0.1
    max_step_s: float = 0.04
    max_horizon_s: float = 3.0
    covariance_substeps: int = 3
    floor_z: float = 0.0
    process_noise: ProcessNoise = field(default_factory=ProcessNoise)

    def __post_init__(self) -> None:
        for name, low, high in (
            ("step_fraction", 0.0, 0.5),
            ("max_step_s", 0.0, 0.2),
            ("max_horizon_s", 0.0, 30.0),
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and low < value <= high):
                raise ConfigError(f"InterceptConfig.{name} must be in ({low}, {high}], got {value}")
        if not (isinstance(self.covariance_substeps, int) and 1 <= self.covariance_substeps <= 20):
            raise ConfigError(
                "InterceptConfig.covariance_substeps must be an integer in [1, 20], "
                f"got {self.covariance_substeps!r}"
            )
        for name in ("x_hit", "floor_z"):
            if not math.isfinite(getattr(self, name)):
                raise ConfigError(f"InterceptConfig.{name} must be a finite number of metres")


@dataclass(frozen=True, kw_only=True)
class InterceptPrediction:
    """The predicted crossing of the hitting plane (or why there is none).

    valid: False when the shuttle will not reach the plane (reason says why).
    stamp_ns: time of the estimate the prediction starts from [ns].
    x_hit: the plane [m].
    time_to_plane_s: crossing time after stamp_ns [s].
    position, velocity: (3,) state at the crossing [m], [m/s].
    covariance: (6, 6) covariance of [p, v] on the plane (x row and column are zero).
    time_variance_s2: variance of the crossing time [s²].
    drag_length: the L [m] the prediction used (the estimate's 1/k).
    """

    valid: bool
    stamp_ns: int
    x_hit: float
    time_to_plane_s: float = math.nan
    position: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    velocity: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    covariance: np.ndarray = field(default_factory=lambda: np.full((6, 6), np.nan))
    time_variance_s2: float = math.nan
    drag_length: float = math.nan
    reason: str = ""

    @property
    def hit_stamp_ns(self) -> int:
        """stamp_ns + time_to_plane [ns] (0 when not valid)."""
        return self.stamp_ns + round(self.time_to_plane_s * 1e9) if self.valid else 0

    def to_msg(self, *, track_id: int, source_stamp_ns: int = 0) -> birdie_pb2.Intercept:
        """As a birdie.Intercept message."""
        msg = birdie_pb2.Intercept(
            stamp_ns=self.stamp_ns,
            track_id=track_id,
            valid=self.valid,
            x_hit=self.x_hit,
            source_stamp_ns=source_stamp_ns,
            reason=self.reason,
        )
        if self.valid:
            msg.time_to_plane_s = self.time_to_plane_s
            msg.hit_stamp_ns = self.hit_stamp_ns
            msg.position.x, msg.position.y, msg.position.z = self.position.tolist()
            msg.velocity.x, msg.velocity.y, msg.velocity.z = self.velocity.tolist()
            msg.covariance.extend(self.covariance.ravel().tolist())
            msg.time_variance_s2 = self.time_variance_s2
        return msg


class InterceptPredictor:
    """Predicts the hitting-plane crossing of a flight state [p, v, k] with its covariance.

    model: flight model (gravity; k comes from the state); config: plane and step control.
    """

    def __init__(self, model: FlightModel, config: InterceptConfig) -> None:
        self.model = model
        self.config = config

    def predict(
        self, mean: np.ndarray, covariance: np.ndarray, *, stamp_ns: int = 0
    ) -> InterceptPrediction:
        """Crossing of x = x_hit from the state mean (7,) with covariance (7, 7) at stamp_ns."""
        mean = as_state("mean", mean)
        covariance = np.asarray(covariance, dtype=float)
        if covariance.shape != (STATE_DIM, STATE_DIM) or not np.all(np.isfinite(covariance)):
            raise StateError(
                f"covariance must be a finite ({STATE_DIM}, {STATE_DIM}) matrix, got shape {covariance.shape}"
            )
        cfg = self.config
        gravity = self.model.gravity
        x = mean.tolist()
        p, v, k = (x[0], x[1], x[2]), (x[3], x[4], x[5]), x[6]
        drag_length = 1.0 / k if k > 0.0 else math.inf

        def invalid(reason: str) -> InterceptPrediction:
            return InterceptPrediction(
                valid=False,
                stamp_ns=stamp_ns,
                x_hit=cfg.x_hit,
                drag_length=drag_length,
                reason=reason,
            )

        if p[0] <= cfg.x_hit:
            return invalid(
                f"already at or past the plane: x = {p[0]:.3f} m <= x_hit = {cfg.x_hit} m"
            )
        if v[0] >= 0.0:
            return invalid(f"moving away from the plane: vx = {v[0]:.3f} m/s >= 0")
        max_step, fraction, x_hit, floor_z = (
            cfg.max_step_s,
            cfg.step_fraction,
            cfg.x_hit,
            cfg.floor_z,
        )
        noise = cfg.process_noise
        px, py, pz = p
        vx, vy, vz = v
        cov = covariance
        stm = np.eye(STATE_DIM)
        stm_blocks, stm_t = stm[0:6, 3:7], stm.T
        t = 0.0
        crossed = False
        while not crossed:
            # The covariance needs ~1 %, the mean 0.1 mm: one transition-matrix step from
            # the interval's start spans covariance_substeps mean steps.
            start_p, start_v, span = (px, py, pz), (vx, vy, vz), 0.0
            for _ in range(cfg.covariance_substeps):
                # rk4_mean_step written out: its first stage's k |v| also sets the step.
                ks = k * math.sqrt(vx * vx + vy * vy + vz * vz)
                h = min(max_step, fraction / ks) if ks > 0.0 else max_step
                half = 0.5 * h
                a1x, a1y, a1z = -ks * vx, -ks * vy, -ks * vz - gravity
                v2x, v2y, v2z = vx + half * a1x, vy + half * a1y, vz + half * a1z
                ks = k * math.sqrt(v2x * v2x + v2y * v2y + v2z * v2z)
                a2x, a2y, a2z = -ks * v2x, -ks * v2y, -ks * v2z - gravity
                v3x, v3y, v3z = vx + half * a2x, vy + half * a2y, vz + half * a2z
                ks = k * math.sqrt(v3x * v3x + v3y * v3y + v3z * v3z)
                a3x, a3y, a3z = -ks * v3x, -ks * v3y, -ks * v3z - gravity
                v4x, v4y, v4z = vx + h * a3x, vy + h * a3y, vz + h * a3z
                ks = k * math.sqrt(v4x * v4x + v4y * v4y + v4z * v4z)
                sixth = h / 6.0
                new_px = px + sixth * (vx + 2.0 * (v2x + v3x) + v4x)
                new_vx = vx + sixth * (a1x + 2.0 * (a2x + a3x) + -ks * v4x)
                if new_px <= x_hit:
                    crossed = True
                    break
                px, py, pz = (
                    new_px,
                    py + sixth * (vy + 2.0 * (v2y + v3y) + v4y),
                    pz + sixth * (vz + 2.0 * (v2z + v3z) + v4z),
                )
                vx, vy, vz = (
                    new_vx,
                    vy + sixth * (a1y + 2.0 * (a2y + a3y) + -ks * v4y),
                    vz + sixth * (a1z + 2.0 * (a2z + a3z) + (-ks * v4z - gravity)),
                )
                t, span = t + h, span + h
                if pz < floor_z:
                    return invalid(f"lands before the plane (z < {floor_z} m at x = {px:.3f} m)")
                if t > cfg.max_horizon_s:
                    return invalid(f"does not reach the plane within {cfg.max_horizon_s} s")
            if crossed:
                part = _hermite_root(px, vx * h, new_px, new_vx * h, x_hit) * h
                (px, py, pz), (vx, vy, vz) = rk4_mean_step(
                    (px, py, pz), (vx, vy, vz), k, gravity, part
                )
                t, span = t + part, span + part
            if span > 0.0:
                stm_blocks.flat = rk4_step(start_p, start_v, k, gravity, span)[2]
                cov = np.dot(np.dot(stm, cov), stm_t)
                noise.add_discrete(cov, span)
        # Last Newton correction along the flow f = [v, a, 0], then f there (plain floats).
        c = -k * math.sqrt(vx * vx + vy * vy + vz * vz)
        correction = (x_hit - px) / vx
        px, py, pz = px + vx * correction, py + vy * correction, pz + vz * correction
        vx, vy, vz = (
            vx + c * vx * correction,
            vy + c * vy * correction,
            vz + (c * vz - gravity) * correction,
        )
        if pz < floor_z:
            return invalid(f"lands before the plane (z = {pz:.3f} m at the plane)")
        c = -k * math.sqrt(vx * vx + vy * vy + vz * vz)
        # P_plane = M P Mᵀ, M = I − f e_xᵀ / f_x: column 0 of M is −f / f_x but for its 0.
        projection = np.eye(STATE_DIM)
        projection[:, 0] = (
            0.0,
            -(vy / vx),
            -(vz / vx),
            -(c * vx / vx),
            -(c * vy / vx),
            -((c * vz - gravity) / vx),
            0.0,
        )
        plane_cov = np.dot(np.dot(projection, cov), projection.T)
        return InterceptPrediction(
            valid=True,
            stamp_ns=stamp_ns,
            x_hit=x_hit,
            time_to_plane_s=t + correction,
            position=np.array((px, py, pz)),
            velocity=np.array((vx, vy, vz)),
            covariance=plane_cov[0:6, 0:6],
            time_variance_s2=float(cov[0, 0] / (vx * vx)),
            drag_length=drag_length,
        )


def _hermite_root(x0: float, d0: float, x1: float, d1: float, target: float) -> float:
    """θ in [0, 1] where the cubic Hermite through (x0, d0) at 0 and (x1, d1) at 1 hits target.

    d0, d1 are the slopes per unit θ (velocity × step). x0 > target >= x1 and the slopes are
    negative, so the cubic is monotone enough on the step for Newton from the linear guess.
    """
    theta = (x0 - target) / (x0 - x1)
    for _ in range(8):
        t2 = theta * theta
        t3 = t2 * theta
        value = (
            (2 * t3 - 3 * t2 + 1) * x0
            + (t3 - 2 * t2 + theta) * d0
            + (-2 * t3 + 3 * t2) * x1
            + (t3 - t2) * d1
            - target
        )
        slope = (
            (6 * t2 - 6 * theta) * (x0 - x1)
            + (3 * t2 - 4 * theta + 1) * d0
            + (3 * t2 - 2 * theta) * d1
        )
        step = value / slope
        theta = min(1.0, max(0.0, theta - step))
        if abs(step) < 1e-12:
            break
    return theta
