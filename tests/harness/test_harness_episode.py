"""The in-process episode: its context comes from the estimator, its reward from the referee,
its shortcuts change nothing, and a seeded episode replays exactly."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from birdie.bus.schemas.birdie_pb2 import Outcome
from birdie.control.default_policy import default_policy, default_stroke
from birdie.control.stroke import StrokeConfig
from birdie.harness.episode import EpisodeConfig, EpisodeRunner
from birdie.harness.errors import HarnessError
from birdie.harness.truth_context import truth_intercept
from birdie.simrig.config import RigConfig, ServeConfig, SystemNoise
from birdie.simrig.rig import Rig, ServoCommand

FIXED = RigConfig(serve=ServeConfig(mode="fixed"))


@pytest.fixture(scope="module")
def stroke():
    return default_stroke()


def test_truth_context_is_the_rigs_own_plane_crossing() -> None:
    """The crossing predicted at launch from the rig's truth equals the crossing the rig
    records when the shuttle gets there (position within 1 µm, time within 1 µs), also for a
    shuttle with its own drag length."""
    rig = Rig(RigConfig(seed=4, noise=SystemNoise.unobservable()))
    for _ in range(3):
        rig.reset()
        view = truth_intercept(rig, rig.config.x_hit)
        assert view is not None
        hold = ServoCommand.hold(rig.config.arm.home_position)
        while rig.serve_result().crossing is None:
            rig.step(hold)
        crossing = rig.serve_result().crossing
        assert np.linalg.norm(view.position - crossing.position) < 1e-6
        assert np.linalg.norm(view.velocity - crossing.velocity) < 1e-6
        assert abs(view.hit_stamp_ns / 1e9 - crossing.time) < 1e-6


def test_the_policy_sees_the_estimators_prediction_not_the_truth(stroke) -> None:
    """A fixed serve with the shipped policy: the context the policy committed with is the
    estimator's crossing — within 5 mm and 5 cm/s of the truth but not equal to it — θ has
    14 entries, the filter refused nothing, the racket met the shuttle and the reward is
    the referee's finite −L1 + return bonus."""
    runner = EpisodeRunner(EpisodeConfig(rig=FIXED), promp=stroke)
    seen = []

    def policy(context: np.ndarray) -> np.ndarray:
        seen.append(context.copy())
        return default_policy().theta(context)

    result = runner.play(policy)
    rig = Rig(FIXED)
    rig.reset()
    truth = truth_intercept(rig, rig.config.x_hit).context
    assert result.context is not None and result.theta is not None and result.theta.shape == (14,)
    assert np.array_equal(result.context, seen[-1])
    error = np.abs(result.context - truth)
    assert 0.0 < error[:3].max() < 0.005 and error[3:].max() < 0.05, error
    assert result.rejected == 0 and result.hit and result.min_distance_m < 0.1
    assert result.outcome == Outcome.OUTCOME_RETURNED
    assert result.reward == pytest.approx(1.0 - min(result.min_distance_m * 3, 3.0), abs=0.3)


def test_a_serve_without_a_stroke_scores_the_stated_floor(stroke) -> None:
    """A planner that never commits (its window closes before any prediction arrives) plays
    no stroke: the serve is not returned (the fixed serve drops onto the resting racket) and
    its reward is −floor_m, finite; the arm never moved."""
    never = StrokeConfig(t_min_s=0.0, t_max_s=1e-4)
    runner = EpisodeRunner(EpisodeConfig(rig=FIXED, stroke=never), promp=stroke)
    result = runner.play(default_policy().theta)
    assert not result.committed and not result.returned
    assert result.reward == -runner.config.referee.floor_m and math.isfinite(result.reward)
    assert result.ticks == 0


def test_a_seeded_episode_replays_exactly_and_seeds_differ(stroke) -> None:
    """play(seed=s) gives the same serve, context, θ and reward wherever it runs (a fresh
    runner, after other serves), and another seed another serve."""
    config = EpisodeConfig(rig=RigConfig(noise=SystemNoise.unobservable()))
    policy = default_policy().theta
    first = EpisodeRunner(config, promp=stroke)
    a = first.play(policy, seed=7)
    second = EpisodeRunner(config, promp=stroke)
    second.play(policy, seed=3)
    b = second.play(policy, seed=7)
    c = second.play(policy, seed=8)
    assert np.array_equal(a.context, b.context) and np.array_equal(a.theta, b.theta)
    assert a.reward == b.reward and a.outcome == b.outcome
    assert not np.array_equal(a.context, c.context)


def test_the_arm_at_rest_needs_no_integration() -> None:
    """Holding the arm at rest for 500 ticks moves it by round-off only (< 1e-9 rad), which
    is what lets the episode skip its integration until the first stroke; after a real step,
    step_at_rest is refused."""
    rig = Rig(FIXED)
    rest = np.array(rig.config.arm.home_position)
    rig.reset(arm_position=rest)
    for _ in range(500):
        observation = rig.step(ServoCommand.hold(rest))
    assert np.abs(observation.position - rest).max() < 1e-9
    assert np.abs(observation.velocity).max() < 1e-9
    with pytest.raises(Exception, match="at rest"):
        rig.step_at_rest()


def test_an_episode_config_with_an_unknown_context_is_refused() -> None:
    """Only the estimator's and the truth context exist; anything else names the choices."""
    with pytest.raises(HarnessError, match="estimator"):
        EpisodeConfig(context="oracle")


@pytest.mark.slow
def test_shipped_policy_return_rate_with_the_estimators_context(stroke) -> None:
    """The shipped (IK-fit) policy with the estimator's context: at least 76 % of 200 random
    serves of rig seed 0 returned, as with the truth context it was fitted on."""
    runner = EpisodeRunner(EpisodeConfig(), promp=stroke)
    policy = default_policy().theta
    results = [runner.play(policy) for _ in range(200)]
    rate = sum(r.returned for r in results) / len(results)
    assert rate >= 0.76, rate


def test_the_truth_context_is_a_switch_of_the_same_episode(stroke) -> None:
    """With context "truth" the policy sees the rig's exact crossing (the IK baseline's
    diagnostic), and the serve is played by the same loop."""
    config = dataclasses.replace(EpisodeConfig(rig=FIXED), context="truth")
    result = EpisodeRunner(config, promp=stroke).play(default_policy().theta)
    rig = Rig(FIXED)
    rig.reset()
    assert np.allclose(result.context, truth_intercept(rig, rig.config.x_hit).context)
    assert result.returned


def test_the_ceiling_diagnostic_counts_a_serve_the_baseline_returns() -> None:
    """The per-serve search on truth: a serve the IK baseline's θ returns is returnable
    after one try; the figures are consistent."""
    from birdie.harness.ceiling import ceiling

    result = ceiling(serves=2, seed=11, iterations=1, population=2)
    assert result.serves == 2 and result.returned_by_baseline <= result.returnable <= 2
    assert result.tries >= 2 and result.as_dict()["returnable_share"] == result.returnable / 2
