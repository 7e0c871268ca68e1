"""The default-policy maker's stroke ramp and the shipped policy it made."""

from __future__ import annotations

import numpy as np
import pytest

from birdie.control.default_policy import default_policy, default_stroke
from birdie.drivers.wam.limits import JointLimits
from birdie.harness.episode import EpisodeConfig, EpisodeRunner
from birdie.harness.ik_policy_config import MakerConfig
from birdie.harness.nominal_stroke import ramp_time, stroke_of
from birdie.simrig.config import RigConfig, ServeConfig


def test_stroke_ramp_stays_inside_its_share_of_the_acceleration_and_jerk_limits() -> None:
    """A stroke of the default maker's ramp, differentiated numerically (1 ms steps), passes
    θ's q_hit with q̇_hit at the hit and peaks within accel_fraction of the acceleration and
    jerk_fraction of the jerk limits (the closed forms 1.5|q̇|/t_a and 6|q̇|/t_a² that
    :func:`ramp_time` budgets with), and reaches at least 90 % of the binding share."""
    config = MakerConfig()
    limits = JointLimits.wam(scale=0.95).arrays()
    theta = np.r_[np.zeros(7), 0.9 * limits.velocity * np.array([1, -1, 1, -1, 1, -1, 1])]
    h = 1e-3
    times = np.arange(0.0, config.duration_s + h / 2, h)
    q = stroke_of(theta, config, times, limits)
    qd, qdd = np.gradient(q, h, axis=0), np.gradient(np.gradient(q, h, axis=0), h, axis=0)
    jerk = np.diff(qdd[2:-2], axis=0) / h
    k = round(config.hit_phase * config.duration_s / h)
    assert np.allclose(q[k], theta[:7], atol=1e-9)
    assert np.allclose(qd[k], theta[7:], rtol=1e-3, atol=1e-3)
    acceleration_share = np.abs(qdd[2:-2]).max(axis=0) / limits.acceleration
    jerk_share = np.abs(jerk).max(axis=0) / limits.jerk
    assert acceleration_share.max() <= config.accel_fraction * 1.01
    assert jerk_share.max() <= config.jerk_fraction * 1.02
    t_a = ramp_time(theta[7:], limits, config)
    binding = max(
        acceleration_share.max() / config.accel_fraction, jerk_share.max() / config.jerk_fraction
    )
    assert binding >= 0.9, (t_a, acceleration_share, jerk_share)


def test_shipped_policy_returns_the_fixed_serve_in_process() -> None:
    """Three fixed serves in process (truth context, the driver's safety filter) with the
    shipped policy and stroke: every one is returned over the net and no command refused."""
    config = EpisodeConfig(rig=RigConfig(serve=ServeConfig(mode="fixed")), context="truth")
    runner = EpisodeRunner(config, promp=default_stroke())
    episodes = [runner.play(default_policy().theta) for _ in range(3)]
    assert all(e.returned for e in episodes), [e.outcome for e in episodes]
    assert all(e.rejected == 0 for e in episodes)


@pytest.mark.slow
def test_shipped_policy_return_rates_meet_the_issue() -> None:
    """The shipped policy's in-process figures (make_default_policy's docstring; its fit's
    contexts are serves of rig seed 100, so seed 0's are held out): at least 76 % of 200
    random serves (rig seed 0) and 95 % of 20 fixed serves returned."""
    policy, promp = default_policy(), default_stroke()
    rates = {}
    for mode, n in (("random", 200), ("fixed", 20)):
        config = EpisodeConfig(rig=RigConfig(serve=ServeConfig(mode=mode)), context="truth")
        runner = EpisodeRunner(config, promp=promp)
        rates[mode] = sum(runner.play(policy.theta).returned for _ in range(n)) / n
    assert rates["random"] >= 0.76, rates
    assert rates["fixed"] >= 0.95, rates
