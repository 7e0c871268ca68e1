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

The loop runs compiled (:func:`birdie.estimation.compiled.plane_crossing`): ≈ 4 µs where
CPython took ≈ 160 µs per prediction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from birdie.bus.frames import DEFAULT_X_HIT
from birdie.bus.schemas import birdie_pb2
from birdie.estimation import compiled
from birdie.estimation.errors import ConfigError, StateError
from birdie.estimation.flight import STATE_DIM, FlightModel, as_state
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
        noise = config.process_noise
        values = {
            **{name: getattr(config, name) for name in compiled.CROSSING_SETTINGS[1:7]},
            "gravity": model.gravity,
            "acceleration_density": noise.acceleration_density,
            "drag_density": noise.drag_density,
        }
        self._settings = np.array([float(values[name]) for name in compiled.CROSSING_SETTINGS])

    def predict(
        self, mean: np.ndarray, covariance: np.ndarray, *, stamp_ns: int = 0
    ) -> InterceptPrediction:
        """Crossing of x = x_hit from the state mean (7,) with covariance (7, 7) at stamp_ns."""
        mean = np.ascontiguousarray(mean, dtype=float)
        covariance = np.ascontiguousarray(covariance, dtype=float)
        if mean.shape != (STATE_DIM,):
            as_state("mean", mean)  # raises, naming the problem
        if covariance.shape != (STATE_DIM, STATE_DIM):
            raise StateError(
                f"covariance must be a finite ({STATE_DIM}, {STATE_DIM}) matrix, got shape {covariance.shape}"
            )
        cfg = self.config
        plane_cov = np.empty((6, 6))
        outcome, t, px, py, pz, vx, vy, vz, time_variance = compiled.plane_crossing(
            mean, covariance, self._settings, plane_cov
        )
        if outcome == compiled.BAD_INPUT:
            as_state("mean", mean)  # raises for a non-finite mean or k < 0
            raise StateError(f"covariance must be a finite ({STATE_DIM}, {STATE_DIM}) matrix")
        k = float(mean[6])
        drag_length = 1.0 / k if k > 0.0 else math.inf

        def invalid(reason: str) -> InterceptPrediction:
            return InterceptPrediction(
                valid=False,
                stamp_ns=stamp_ns,
                x_hit=cfg.x_hit,
                drag_length=drag_length,
                reason=reason,
            )

        if outcome == compiled.PAST:
            return invalid(f"already at or past the plane: x = {px:.3f} m <= x_hit = {cfg.x_hit} m")
        if outcome == compiled.AWAY:
            return invalid(f"moving away from the plane: vx = {vx:.3f} m/s >= 0")
        if outcome == compiled.LANDED:
            return invalid(f"lands before the plane (z < {cfg.floor_z} m at x = {px:.3f} m)")
        if outcome == compiled.HORIZON:
            return invalid(f"does not reach the plane within {cfg.max_horizon_s} s")
        if outcome == compiled.LANDS_AT_PLANE:
            return invalid(f"lands before the plane (z = {pz:.3f} m at the plane)")
        return InterceptPrediction(
            valid=True,
            stamp_ns=stamp_ns,
            x_hit=cfg.x_hit,
            time_to_plane_s=t,
            position=np.array((px, py, pz)),
            velocity=np.array((vx, vy, vz)),
            covariance=plane_cov,
            time_variance_s2=time_variance,
            drag_length=drag_length,
        )
