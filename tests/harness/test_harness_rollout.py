"""The in-process rollout: the truth context, one episode end to end, the default policy."""

from __future__ import annotations

import math

import numpy as np
import pytest

from birdie.bus.schemas.birdie_pb2 import Outcome
from birdie.control.default_policy import default_policy, default_stroke
from birdie.harness.rollout import Rollout, RolloutConfig, truth_intercept
from birdie.simrig.config import RigConfig, ServeConfig
from birdie.simrig.rig import JointCommand, Rig


def test_truth_context_is_the_rigs_own_plane_crossing() -> None:
    """The crossing predicted at launch from the rig's truth equals the crossing the rig
    records when the shuttle gets there (position within 1 µm, time within 1 µs)."""
    rig = Rig(RigConfig(seed=4))
    for _ in range(3):
        rig.reset()
        view = truth_intercept(rig, rig.config.x_hit)
        assert view is not None
        hold = JointCommand.hold(rig.config.arm.home_position)
        while rig.serve_result().crossing is None:
            rig.step(hold)
        crossing = rig.serve_result().crossing
        assert np.linalg.norm(view.position - crossing.position) < 1e-6
        assert np.linalg.norm(view.velocity - crossing.velocity) < 1e-6
        assert abs(view.hit_stamp_ns / 1e9 - crossing.time) < 1e-6


def test_an_episode_with_the_default_policy_commits_and_is_judged() -> None:
    """One fixed serve with the shipped policy: the policy saw the crossing as its context,
    θ has 14 entries, the safety filter refused nothing, the racket came within 0.1 m of
    the shuttle, the serve has an outcome and the reward is −L1 (+ bonus) of a real approach."""
    rollout = Rollout(
        RolloutConfig(rig=RigConfig(serve=ServeConfig(mode="fixed"))), promp=default_stroke()
    )
    policy = default_policy()
    result = rollout.episode(policy.theta)
    assert result.context is not None and result.theta is not None and result.theta.shape == (14,)
    assert result.context[0] == pytest.approx(0.7)
    assert result.rejected == 0
    assert result.min_distance_m < 0.1
    assert result.outcome != Outcome.OUTCOME_UNKNOWN
    assert math.isfinite(result.reward) and result.reward < 1.0 + 1e-9


@pytest.mark.slow
def test_default_policy_return_rates_over_the_serve_distributions() -> None:
    """The shipped policy's in-process figures (make_default_policy): at least 60 % of 200
    random serves and 95 % of 20 fixed serves returned over the net."""
    policy = default_policy()
    promp = default_stroke()
    rates = {}
    for mode, n in (("random", 200), ("fixed", 20)):
        rollout = Rollout(RolloutConfig(rig=RigConfig(serve=ServeConfig(mode=mode))), promp=promp)
        _, summary = rollout.run(policy.theta, n)
        rates[mode] = summary.return_rate
    assert rates["random"] >= 0.6, rates
    assert rates["fixed"] >= 0.95, rates
