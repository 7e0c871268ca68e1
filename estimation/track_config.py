"""Gating and life-cycle rules of the shuttle tracker."""

from __future__ import annotations

import math
from dataclasses import dataclass

from birdie.estimation.errors import ConfigError


@dataclass(frozen=True, kw_only=True)
class TrackConfig:
    """Gating and life-cycle rules of the tracker.

    gate_probability: probability mass of the χ²(3) gate, in (0.5, 1).
    confirm_updates: in-gate observations a candidate needs after its first two, in [1, 100].
    pair_window_s: longest gap between two observations that start (or feed) a candidate [s],
        in (0, 1].
    min_speed, max_speed: plausible shuttle speeds [m/s], 0 <= min < max <= 200.
    min_approach_speed: a serve has vx <= −this [m/s], >= 0 (the robot is at −x).
    lost_after_s: a track with no observation in its gate this long is LOST [s], > 0.
    drop_after_s: ... and dropped after this long [s], >= lost_after_s.
    hit_rejections: observations near the track but outside its gate, at distinct stamps in
        a row, that mean it was hit, in [1, 100].
    hit_radius_m: how near a rejected observation must be to count as hit evidence [m], > 0.
    max_candidates: EKF candidates kept (the best by updates, then by tighter start), >= 1.
    max_pending, max_pairs: unpaired observations and pairs kept (the newest), >= 1.
    max_new_pairs: pairs one observation may start (with the most recent partners), >= 1.
    """

    gate_probability: float = 0.9973
    confirm_updates: int = 5
    pair_window_s: float = 0.04
    min_speed: float = 2.0
    max_speed: float = 80.0
    min_approach_speed: float = 0.5
    lost_after_s: float = 0.05
    drop_after_s: float = 0.3
    hit_rejections: int = 3
    hit_radius_m: float = 0.5
    max_candidates: int = 16
    max_pending: int = 64
    max_pairs: int = 256
    max_new_pairs: int = 4

    def __post_init__(self) -> None:
        if not 0.5 < self.gate_probability < 1.0:
            raise ConfigError(
                f"TrackConfig.gate_probability must be in (0.5, 1), got {self.gate_probability}"
            )
        for name, low, high in (("confirm_updates", 1, 100), ("hit_rejections", 1, 100)):
            value = getattr(self, name)
            if not (isinstance(value, int) and low <= value <= high):
                raise ConfigError(
                    f"TrackConfig.{name} must be an integer in [{low}, {high}], got {value!r}"
                )
        for name in ("max_candidates", "max_pending", "max_pairs", "max_new_pairs"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value >= 1):
                raise ConfigError(f"TrackConfig.{name} must be an integer >= 1, got {value!r}")
        if not (math.isfinite(self.pair_window_s) and 0.0 < self.pair_window_s <= 1.0):
            raise ConfigError(
                f"TrackConfig.pair_window_s must be in (0, 1] s, got {self.pair_window_s}"
            )
        if not (0.0 <= self.min_speed < self.max_speed <= 200.0):
            raise ConfigError(
                "TrackConfig.min_speed and max_speed must satisfy 0 <= min_speed < max_speed <= 200 m/s, "
                f"got {self.min_speed}, {self.max_speed}"
            )
        if not (math.isfinite(self.min_approach_speed) and self.min_approach_speed >= 0.0):
            raise ConfigError(
                f"TrackConfig.min_approach_speed must be >= 0 m/s, got {self.min_approach_speed}"
            )
        if not (math.isfinite(self.lost_after_s) and self.lost_after_s > 0.0):
            raise ConfigError(f"TrackConfig.lost_after_s must be > 0 s, got {self.lost_after_s}")
        if not (math.isfinite(self.drop_after_s) and self.drop_after_s >= self.lost_after_s):
            raise ConfigError(
                f"TrackConfig.drop_after_s must be >= lost_after_s ({self.lost_after_s} s), got {self.drop_after_s}"
            )
        if not (math.isfinite(self.hit_radius_m) and self.hit_radius_m > 0.0):
            raise ConfigError(f"TrackConfig.hit_radius_m must be > 0 m, got {self.hit_radius_m}")
