"""Settings of the default-policy maker (:mod:`birdie.harness.make_ik_policy`).

One frozen dataclass shared by the maker's parts: the hit's IK and hitting velocity
(:mod:`birdie.harness.hit_solver`), the nominal stroke through θ
(:mod:`birdie.harness.nominal_stroke`), and the fit. The measurements behind the defaults
are in those modules' docstrings (ramp fractions; IK posture pull, hitting velocity) and
in the maker's (elevation, posture-pull weight, features, bandwidth, ridge, context seed).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from birdie.control.errors import ControlError
from birdie.control.stroke import StrokeConfig


@dataclass(frozen=True, kw_only=True)
class MakerConfig:
    """Settings of the default-policy maker.

    elevation_deg: string-bed normal above the horizontal at the hit, at z = 1 m [deg].
    elevation_slope_deg_per_m: change of that elevation per metre of hit height [deg/m]
        (higher hits need less lift, and the wrist cannot tilt the bed up as far there).
    speed_fraction: share of each joint's velocity limit q̇_hit may use, in (0, 1].
    n_contexts: serves sampled for the fit. n_features: random Fourier features.
    exploration_std: added exploration standard deviation of θ [rad, rad/s].
    duration_s, hit_phase: the stroke's duration [s] and hit phase.
    normal_weight: weight of the normal error against the position error [m per unit].
    accel_fraction, jerk_fraction, min_ramp_s: the stroke's speed-up
        (:func:`birdie.harness.nominal_stroke.ramp_time`).
    n_seeds: IK starts per context (the neighbour's posture and perturbations of it).
    keepout_margin_m: clearance every stroke keeps from the driver's keep-out zones [m].
    bandwidth_factor: RFF bandwidth as a share of the contexts' average pairwise distance
        (the contexts fill a 2-D surface of the 6-D space: the full distance underfits).
    ridge: ridge term of the fit.
    posture_weight: pull of the IK towards ``SEED_POSTURE`` per radian, ≥ 0 (a smooth
        choice among the arm's redundant postures instead of the warm start's).
    feature_dims: context dimensions the features depend on (None: all six; (1, 2): the
        crossing's y, z, which parametrize the serve machine's crossings).
    context_seed: seed of the rig whose serves are the fit's contexts (not 0: the rollout's
        figures are measured on the serves of seed 0, which must not be the fit's own).
    seed: generator seed (features, IK perturbations).
    """

    elevation_deg: float = 55.0
    elevation_slope_deg_per_m: float = 0.0
    speed_fraction: float = 0.9
    n_contexts: int = 1000
    n_features: int = 500
    exploration_std: float = 0.02
    duration_s: float = StrokeConfig.duration_s
    hit_phase: float = StrokeConfig.hit_phase
    normal_weight: float = 0.15
    accel_fraction: float = 0.8
    jerk_fraction: float = 0.6
    min_ramp_s: float = 0.15
    keepout_margin_m: float = 0.03
    n_seeds: int = 1
    bandwidth_factor: float = 0.17
    ridge: float = 1e-5
    posture_weight: float = 0.03
    feature_dims: tuple[int, ...] | None = (1, 2)
    context_seed: int = 100
    seed: int = 0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.posture_weight) and self.posture_weight >= 0.0):
            raise ControlError(f"`posture_weight` must be ≥ 0, got {self.posture_weight!r}")
