"""Seeds of new tracks: pairs of observations that could be the start of a serve.

A burst of distractor blobs pairs up in many ways, so pairs are kept as plain arrays and
gated in bulk; only a pair that a third observation confirms (inside a conservative
isotropic gate around its extrapolation) is handed to the tracker to become an EKF
candidate. Unpaired observations wait `pair_window_s` for a partner.
"""

from __future__ import annotations

import numpy as np

from birdie.estimation.flight import FlightModel
from birdie.estimation.observation import Observation
from birdie.estimation.track_config import TrackConfig

#: Drag acceleration of a seed is uncertain by this fraction of itself (L known to ~20 %).
_DRAG_MARGIN = 0.3


def plausible_velocities(velocities: np.ndarray, config: TrackConfig) -> np.ndarray:
    """Mask (n,) of velocities (n, 3) [m/s] that a serve towards the robot could have."""
    speed = np.linalg.norm(velocities, axis=1)
    return (
        (speed >= config.min_speed)
        & (speed <= config.max_speed)
        & (velocities[:, 0] <= -config.min_approach_speed)
    )


class SeedPool:
    """Unpaired observations and observation pairs waiting for a third observation.

    model: flight model for the pairs' extrapolation; config: pairing window and bounds;
    gate: squared distance of the (isotropic, 3-dof) gate a third observation must pass.
    """

    def __init__(self, *, model: FlightModel, config: TrackConfig, gate: float) -> None:
        self.model = model
        self.config = config
        self.gate = gate
        self._singles: list[Observation] = []
        self._pairs: list[tuple[Observation, Observation]] = []
        self._position = np.empty((0, 3))  # second observation of each pair
        self._velocity = np.empty((0, 3))  # difference quotient (midpoint velocity)
        self._stamp_ns = np.empty(0, dtype=np.int64)  # second observation's stamp
        self._dt = np.empty(0)  # gap between the pair's observations [s]
        self._var_first = np.empty(0)  # largest variance of each observation [m²]
        self._var_second = np.empty(0)

    def __len__(self) -> int:
        return len(self._pairs)

    def clear(self) -> None:
        """Forget every single and pair."""
        self._singles.clear()
        self._keep(np.zeros(len(self._pairs), dtype=bool))

    def expire(self, stamp_ns: int) -> None:
        """Drop singles and pairs whose newest observation is older than pair_window_s."""
        horizon = stamp_ns - round(self.config.pair_window_s * 1e9)
        self._singles = [s for s in self._singles if s.stamp_ns >= horizon]
        if len(self._pairs):
            self._keep(self._stamp_ns >= horizon)

    def match(self, observation: Observation) -> tuple[Observation, Observation] | None:
        """The pair whose extrapolation best fits observation (removed from the pool), or None."""
        if not self._pairs:
            return None
        lead = (observation.stamp_ns - self._stamp_ns) * 1e-9
        speed = np.linalg.norm(self._velocity, axis=1, keepdims=True)
        drag = -self.model.drag_coefficient * speed * self._velocity
        acceleration = drag - (0.0, 0.0, self.model.gravity)
        reach = 0.5 * (lead * lead + lead * self._dt)
        predicted = self._position + self._velocity * lead[:, None] + acceleration * reach[:, None]
        ratio = lead / self._dt
        variance = (
            self._var_second * (1.0 + ratio) ** 2
            + self._var_first * ratio**2
            + (_DRAG_MARGIN * np.linalg.norm(drag, axis=1) * reach) ** 2
            + float(np.max(np.diag(observation.covariance)))
        )
        distance2 = np.sum((observation.position - predicted) ** 2, axis=1) / variance
        distance2[lead <= 0.0] = np.inf
        best = int(np.argmin(distance2))
        if distance2[best] > self.gate:
            return None
        pair = self._pairs[best]
        keep = np.ones(len(self._pairs), dtype=bool)
        keep[best] = False
        self._keep(keep)
        return pair

    def add(self, observation: Observation) -> int:
        """Pair observation with waiting singles into plausible pairs (the most recent
        max_new_pairs of them); keep it as a single too. Returns the number of new pairs."""
        cfg = self.config
        earlier = [s for s in self._singles if s.stamp_ns < observation.stamp_ns]
        new_pairs = 0
        if earlier:
            positions = np.array([s.position for s in earlier])
            dt = (observation.stamp_ns - np.array([s.stamp_ns for s in earlier])) * 1e-9
            velocity = (observation.position - positions) / dt[:, None]
            plausible = np.flatnonzero(plausible_velocities(velocity, cfg))
            chosen = plausible[np.argsort(dt[plausible], kind="stable")][: cfg.max_new_pairs]
            for i in chosen:
                self._append(earlier[i], observation, velocity[i], dt[i])
            new_pairs = len(chosen)
        self._singles.append(observation)
        del self._singles[: max(0, len(self._singles) - cfg.max_pending)]
        excess = len(self._pairs) - cfg.max_pairs
        if excess > 0:
            keep = np.ones(len(self._pairs), dtype=bool)
            keep[:excess] = False
            self._keep(keep)
        return new_pairs

    def _append(
        self, first: Observation, second: Observation, velocity: np.ndarray, dt: float
    ) -> None:
        self._pairs.append((first, second))
        self._position = np.vstack((self._position, second.position))
        self._velocity = np.vstack((self._velocity, velocity))
        self._stamp_ns = np.append(self._stamp_ns, second.stamp_ns)
        self._dt = np.append(self._dt, dt)
        self._var_first = np.append(self._var_first, np.max(np.diag(first.covariance)))
        self._var_second = np.append(self._var_second, np.max(np.diag(second.covariance)))

    def _keep(self, mask: np.ndarray) -> None:
        self._pairs = [p for p, k in zip(self._pairs, mask, strict=True) if k]
        self._position = self._position[mask]
        self._velocity = self._velocity[mask]
        self._stamp_ns = self._stamp_ns[mask]
        self._dt = self._dt[mask]
        self._var_first = self._var_first[mask]
        self._var_second = self._var_second[mask]
