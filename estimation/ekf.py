"""Extended Kalman filter of the shuttle's flight state [p, v, k] on filterpy.

Why the EKF and not filterpy's UKF: the flight is smooth and nearly linear over a camera
period (5 ms), the RK4 step already yields its exact Jacobian at the cost of one step, and
the predictor needs that same transition matrix to carry the covariance to the hitting
plane. A UKF would integrate 15 sigma points per update for no gain in accuracy here.

The filter is filterpy's ExtendedKalmanFilter, whose x, P, F, Q and K it keeps, with its
two steps replaced where filterpy's do not fit:

- filterpy's predict() is linear (x = F x + B u): here predict integrates the drag ODE by
  one RK4 step, sets F to that step's Jacobian and then does filterpy's P = F P Fᵀ + Q, so
  mean and covariance are propagated by the same discrete map;
- the update is filterpy's (Joseph form) written out for H = [I 0], so that the gate's S⁻¹
  also gives the gain: filterpy's update would invert S again and copy z, x and P.

Both run compiled (:mod:`birdie.estimation.compiled`): on a 7-state filter numpy's
per-call overhead, not the arithmetic, is the cost, and it triples when the estimator
wakes with cold caches every camera period. ``EkfConfig(kernels="filterpy")`` runs
filterpy's own ``predict`` (with ``predict_x`` the same RK4 step and its Jacobian) and
``update`` instead, the reference the compiled kernels are tested against
(``tests/estimation/test_estimation_filterpy.py``); the estimator node takes it as the
parameter ``ekf = { kernels = "filterpy" }``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from birdie.estimation import compiled
from birdie.estimation.errors import ConfigError, StateError
from birdie.estimation.flight import DRAG, STATE_DIM, FlightModel, as_state
from birdie.estimation.noise import ProcessNoise
from birdie.estimation.observation import Observation

#: What runs the EKF's predict and update (see :class:`EkfConfig`).
KERNELS = ("compiled", "filterpy")
#: H of a position observation, (3, 7): z = H x = p.
_POSITION_JACOBIAN = np.hstack([np.eye(3), np.zeros((3, STATE_DIM - 3))])


@dataclass(frozen=True, kw_only=True)
class EkfConfig:
    """Tuning of the shuttle EKF.

    process_noise: continuous process noise (random acceleration, random walk of k).
    drag_prior_relative_std: prior standard deviation of k = 1/L relative to the model's,
        in [0, 1]; 0 fixes the drag at the model's value (a plain [p, v] filter).
    max_step_s: longest RK4 sub-step of one predict [s], in (0, 0.1].
    kernels: ``"compiled"`` (the compiled predict and update) or ``"filterpy"``
        (filterpy's own ExtendedKalmanFilter.predict and update, slower).
    """

    process_noise: ProcessNoise = field(default_factory=ProcessNoise)
    drag_prior_relative_std: float = 0.2
    max_step_s: float = 0.01
    kernels: str = "compiled"

    def __post_init__(self) -> None:
        if not (
            math.isfinite(self.drag_prior_relative_std)
            and 0.0 <= self.drag_prior_relative_std <= 1.0
        ):
            raise ConfigError(
                "EkfConfig.drag_prior_relative_std must be in [0, 1], "
                f"got {self.drag_prior_relative_std}"
            )
        if not (math.isfinite(self.max_step_s) and 0.0 < self.max_step_s <= 0.1):
            raise ConfigError(f"EkfConfig.max_step_s must be in (0, 0.1] s, got {self.max_step_s}")
        if self.kernels not in KERNELS:
            raise ConfigError(f"EkfConfig.kernels must be one of {KERNELS}, got {self.kernels!r}")


class Innovation(NamedTuple):
    """An observation compared with the predicted position."""

    residual: np.ndarray  #: (3,) observed − predicted position [m]
    covariance: np.ndarray  #: (3, 3) S = H P Hᵀ + R [m²]
    distance2: float  #: squared Mahalanobis distance rᵀ S⁻¹ r (χ² with 3 dof if consistent)


class _DragEKF(ExtendedKalmanFilter):
    """filterpy's EKF with the drag ODE as the (nonlinear) transition.

    predict is one RK4 step of ``step_s`` [s] with F its Jacobian, then filterpy's
    P = F P Fᵀ + Q. Compiled (the default), x (7, 1), P, F and Q are updated in place and
    filterpy's copies of the prior (x_prior, P_prior) are not kept: nothing reads them.
    With ``reference``, filterpy's own predict runs, with :meth:`predict_x` as the flow.
    """

    def __init__(self, model: FlightModel, *, reference: bool = False) -> None:
        super().__init__(dim_x=STATE_DIM, dim_z=3)
        self.K = np.zeros((STATE_DIM, 3))  # filterpy starts it (dim_x, 1); the gain is (7, 3)
        self.model = model
        self.step_s = 0.0
        self.reference = reference

    def predict_x(self, u: object = 0) -> None:
        """x ← its RK4 step of ``step_s`` [s]; F ← the step's Jacobian at the prior x."""
        flow = self.model.step_with_stm(self.x[:, 0], self.step_s)
        self.x = flow.state.reshape(STATE_DIM, 1)
        self.F = flow.stm

    def predict(self, u: object = 0) -> None:
        if self.reference:
            super().predict(u)
            return
        compiled.ekf_predict(
            self.x.reshape(STATE_DIM), self.P, self.F, self.Q, self.model.gravity, self.step_s
        )


class ShuttleEkf:
    """EKF over x = [p, v, k] (7,) with 3D position observations of per-observation covariance.

    model: flight model (gravity, and the prior on L); config: tuning;
    stamp_ns: time of the initial state [ns]; mean (7,); covariance (7, 7).
    """

    def __init__(
        self,
        *,
        model: FlightModel,
        config: EkfConfig,
        stamp_ns: int,
        mean: np.ndarray,
        covariance: np.ndarray,
    ) -> None:
        covariance = np.asarray(covariance, dtype=float)
        if covariance.shape != (STATE_DIM, STATE_DIM) or not np.all(np.isfinite(covariance)):
            raise StateError(
                f"covariance must be a finite ({STATE_DIM}, {STATE_DIM}) matrix, got shape {covariance.shape}"
            )
        self.model = model
        self.config = config
        self._stamp_ns = int(stamp_ns)
        self._filter = _DragEKF(model, reference=config.kernels == "filterpy")
        self._filter.x = as_state("mean", mean).reshape(STATE_DIM, 1).copy()
        self._filter.P = 0.5 * (covariance + covariance.T)

    @classmethod
    def from_observations(
        cls, first: Observation, second: Observation, *, model: FlightModel, config: EkfConfig
    ) -> ShuttleEkf:
        """Start at the second of two observations, velocity from their difference.

        The difference quotient is the velocity at the midpoint; half a period of the model's
        acceleration brings it to the second stamp. Its covariance is (R₀ + R₁)/dt².
        """
        dt = (second.stamp_ns - first.stamp_ns) * 1e-9
        if dt <= 0.0:
            raise StateError(f"observations must be in time order, got dt = {dt} s")
        velocity = (second.position - first.position) / dt
        mean = model.state(second.position, velocity)
        mean[3:6] += model.derivative(mean)[3:6] * (0.5 * dt)
        k_std = config.drag_prior_relative_std * model.drag_coefficient
        covariance = np.zeros((STATE_DIM, STATE_DIM))
        covariance[0:3, 0:3] = second.covariance
        covariance[0:3, 3:6] = covariance[3:6, 0:3] = second.covariance / dt
        covariance[3:6, 3:6] = (first.covariance + second.covariance) / dt**2 + np.eye(3) * (
            config.process_noise.acceleration_density * dt
        )
        covariance[DRAG, DRAG] = k_std**2
        return cls(
            model=model, config=config, stamp_ns=second.stamp_ns, mean=mean, covariance=covariance
        )

    @property
    def stamp_ns(self) -> int:
        """Time of the current estimate [ns]."""
        return self._stamp_ns

    @property
    def mean(self) -> np.ndarray:
        """(7,) [p, v, k] at stamp_ns (a copy)."""
        return self._filter.x[:, 0].copy()

    @property
    def covariance(self) -> np.ndarray:
        """(7, 7) covariance at stamp_ns (a copy)."""
        return self._filter.P.copy()

    @property
    def transition(self) -> np.ndarray:
        """F (7, 7) of the last predict sub-step: the Jacobian of the RK4 step at its prior."""
        return self._filter.F.copy()

    def predict_to(self, stamp_ns: int) -> None:
        """Propagate mean and covariance to stamp_ns [ns] (not earlier than the current stamp)."""
        duration = (int(stamp_ns) - self._stamp_ns) * 1e-9
        if duration < 0.0:
            raise StateError(
                f"cannot predict backwards: stamp {stamp_ns} ns is {-duration * 1e3:.3f} ms "
                f"before the estimate's {self._stamp_ns} ns"
            )
        if duration > 0.0:
            n_steps = math.ceil(duration / self.config.max_step_s)
            step = duration / n_steps
            if step != self._filter.step_s:  # a camera's period repeats: Q is the same
                self._filter.step_s = step
                self._filter.Q = self.config.process_noise.discrete(step)
            for _ in range(n_steps):
                self._filter.predict()
        self._stamp_ns = int(stamp_ns)

    @property
    def position(self) -> np.ndarray:
        """(3,) estimated position [m] at stamp_ns (a copy)."""
        return self._filter.x[0:3, 0].copy()

    @property
    def velocity(self) -> np.ndarray:
        """(3,) estimated velocity [m/s] at stamp_ns (a copy)."""
        return self._filter.x[3:6, 0].copy()

    def distance2(self, observation: Observation, *, bound: float = math.inf) -> float:
        """Squared Mahalanobis distance of an observation at the current stamp.

        Returns inf without solving when |r|² > bound · tr S, which implies rᵀS⁻¹r > bound
        (λ_max(S) ≤ tr S): the cheap exit for distractors far from the track.
        """
        residual = observation.position - self._filter.x[0:3, 0]
        covariance = self._filter.P[0:3, 0:3] + observation.covariance
        squared = float(residual @ residual)
        if squared > bound * float(np.trace(covariance)):
            return math.inf
        return float(residual @ np.linalg.solve(covariance, residual))

    def within_gate(self, observation: Observation, gate: float) -> bool:
        """Whether the observation's squared Mahalanobis distance is at most gate."""
        return self.distance2(observation, bound=gate) <= gate

    def innovation(self, observation: Observation) -> Innovation:
        """Compare an observation at the current stamp with the predicted position."""
        residual = observation.position - self._filter.x[0:3, 0]
        covariance = self._filter.P[0:3, 0:3] + observation.covariance
        distance2 = float(residual @ np.linalg.solve(covariance, residual))
        return Innovation(residual, covariance, distance2)

    def update(self, observation: Observation) -> None:
        """Predict to the observation's stamp and fuse its position (no gating here)."""
        self.gated_update(observation, math.inf)

    def gated_update(self, observation: Observation, gate: float) -> bool:
        """Predict to the observation's stamp and fuse it if its squared Mahalanobis
        distance is at most gate; whether it did. One S⁻¹ serves gate and gain."""
        self.predict_to(observation.stamp_ns)
        ekf = self._filter
        if ekf.reference:
            if self.distance2(observation, bound=gate) > gate:
                return False
            ekf.update(
                observation.position.reshape(3, 1),
                lambda x: _POSITION_JACOBIAN,
                lambda x: x[0:3],
                R=observation.covariance,
            )
            ekf.x[DRAG, 0] = max(ekf.x[DRAG, 0], 0.0)  # k = 1/L >= 0, as the compiled update
            return True
        fused, _ = compiled.ekf_gated_update(
            ekf.x.reshape(STATE_DIM),
            ekf.P,
            observation.position,
            observation.covariance,
            gate,
            ekf.K,
        )
        return fused
