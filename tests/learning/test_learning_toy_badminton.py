"""The toy badminton experiment: the landing model and the paper's trends."""

import time

import numpy as np
import pytest
from scipy.optimize import brentq

from birdie.learning.experiments import toy_badminton as tb


def test_landing_matches_an_independent_projectile_root():
    """x₁ equals x₀ + v_x·t* with t* the positive root of y₀ + v_y t − g t²/2 = 0 (brentq), also for y₀ > 0."""
    rng = np.random.default_rng(0)
    velocity = np.column_stack([rng.uniform(0.5, 8.0, 20), rng.uniform(0.5, 8.0, 20)])
    for x0, y0 in ((0.0, 0.0), (0.3, 1.2)):
        expected = []
        for vx, vy in velocity:
            t_star = brentq(
                lambda t, vy=vy, y0=y0: y0 + vy * t - 0.5 * tb.GRAVITY * t * t, 1e-9, 10.0
            )
            expected.append(x0 + vx * t_star)
        np.testing.assert_allclose(tb.landing_x(velocity, x0, y0), expected, rtol=1e-9)


def test_rollout_returns_minus_the_distance_to_the_target():
    """R = −|x_des − x₁|: a noiseless shot at the 45° target speed has R ≈ 0 when the noise is turned off."""
    speed = np.sqrt(tb.TARGET_X * tb.GRAVITY / 2.0)
    assert tb.landing_x(np.array([[speed, speed]]))[0] == pytest.approx(tb.TARGET_X)
    returns = tb.rollout(np.array([[speed, speed]] * 1000), np.random.default_rng(1))
    assert (returns <= 0).all() and -returns.mean() < 1.0


def test_reduced_sweep_shows_the_paper_trends():
    """2 seeds, 4 γ: speed falls from risk-seeking to risk-averse and γ = 100 undershoots by > 0.3 m."""
    trials = {
        g: [tb.run_trial(gamma=g, seed=s, iterations=150) for s in (0, 1)]
        for g in (-100.0, -1.0, 1.0, 100.0)
    }
    speed = [np.mean([t["velocity"] for t in trials[g]]) for g in sorted(trials)]
    assert speed[0] > speed[-1] and all(np.diff(speed[1:]) < 0)
    assert np.mean([t["error"] for t in trials[100.0]]) > 0.3
    assert abs(np.mean([t["error"] for t in trials[1.0]])) < 0.3


@pytest.mark.slow
def test_full_sweep_meets_the_goals(tmp_path):
    """14 γ × 10 seeds: Spearman(speed, γ) ≤ −0.7, every γ ≥ 10 undershoots by > 0.3 m, trials fit 2 min on 2 cores."""
    start = time.perf_counter()
    data = tb.run(tmp_path, seeds=10, jobs=2, progress=False)
    assert data["trial_cpu_s"] / 2 < 120.0
    assert time.perf_counter() - start < 300.0
    assert data["spearman_velocity_gamma"] <= -0.7
    assert all(r["error"]["mean"] > 0.3 for r in data["results"] if r["gamma"] >= 10.0)
    assert len(data["results"]) == 14
