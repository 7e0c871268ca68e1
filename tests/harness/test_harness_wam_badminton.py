"""`birdie experiment wam-badminton`: the JSON contract, the figure, the same runs on a local
Ray instance, and the across-γ statistics against an independent answer."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from scipy.stats import spearmanr

from birdie.harness.errors import HarnessError
from birdie.harness.learn import LearnSettings
from birdie.harness.wam_badminton import (
    SweepSettings,
    permutation_p,
    run_sweep,
    spearman,
)
from birdie.launch.cli import main

TINY = LearnSettings(
    start="default", serve_mode="fixed", iterations=1, rollouts_per_iteration=2, algorithm="npg"
)


def test_quick_sweep_writes_the_contract_and_the_four_panels(tmp_path, capsys) -> None:
    """`--quick` writes wam_badminton.json with the reward hash and, per (γ, seed), the curve
    and the mean-action finals (numbers, not strings), and the four-panel figure."""
    assert main(["experiment", "wam-badminton", "--quick", "--out", str(tmp_path)]) == 0
    data = json.loads((tmp_path / "wam_badminton.json").read_text())
    assert isinstance(data["reward_hash"], str) and len(data["reward_hash"]) == 16
    assert {(r["gamma"], r["seed"]) for r in data["results"]} == {(0.0, 0), (1.0, 0)}
    for entry in data["results"]:
        assert all(isinstance(v, float) for v in entry["curve"]) and len(entry["curve"]) == 2
        final = entry["final"]
        for key in ("mean_return", "var_return", "racket_speed_at_hit", "return_rate"):
            assert isinstance(final[key], float), key
        assert final["landing_depth_m"] is None or isinstance(final["landing_depth_m"], float)
        assert final["serves"] == data["eval_serves"]
    assert (tmp_path / "wam_badminton.png").stat().st_size > 20_000
    assert "wam-badminton" in capsys.readouterr().out


def test_the_same_runs_on_a_local_ray_instance_match_the_pool(tmp_path) -> None:
    """Two tiny (γ, seed) jobs on a local Ray instance give the results the local pool gives
    (the runs are deterministic, wherever they run)."""
    ray = pytest.importorskip("ray", reason="ray is installed by the test extra")
    sweep = SweepSettings(gammas=(0.0, 2.0), seeds=1, base=TINY, eval_serves=2, jobs=2)
    try:
        on_ray = run_sweep(replace(sweep, ray="local"), tmp_path / "ray", progress=False)
    finally:
        ray.shutdown()
    on_pool = run_sweep(sweep, tmp_path / "pool", progress=False)
    assert on_ray["results"] == on_pool["results"]


def test_spearman_and_its_permutation_p_against_scipy_and_a_null() -> None:
    """ρ equals scipy's; a perfectly monotone relation over 30 points has p < 0.01 and an
    independent one does not (p > 0.05 for this seed)."""
    rng = np.random.default_rng(0)
    x = np.repeat([-2.0, -1.0, 0.0, 1.0, 2.0, 5.0], 5)
    y = -x + 0.1 * rng.standard_normal(30)
    assert spearman(x, y) == pytest.approx(spearmanr(x, y).statistic)
    assert permutation_p(x, y, n=2000) < 0.01
    assert permutation_p(x, rng.standard_normal(30), n=2000) > 0.05


def test_bad_sweep_settings_are_refused() -> None:
    """No γ, zero seeds and |γ| > 1000 are refused with the setting's name."""
    with pytest.raises(HarnessError, match="gamma"):
        SweepSettings(gammas=())
    with pytest.raises(HarnessError, match="seeds"):
        SweepSettings(seeds=0, base=TINY)
    with pytest.raises(HarnessError, match="gamma"):
        SweepSettings(gammas=(2000.0,), base=TINY)


def test_mcnemar_matches_the_exact_binomial_of_the_discordant_pairs() -> None:
    """12 serves returned by the first only and 3 by the second only: McNemar's exact p is
    the two-sided binomial p of 12 of 15 (0.0352); equal lists give p = 1."""
    from birdie.harness.compare import mcnemar

    first = [True] * 12 + [False] * 3 + [True] * 80 + [False] * 5
    second = [False] * 12 + [True] * 3 + [True] * 80 + [False] * 5
    result = mcnemar(first, second)
    assert (result["only_first"], result["only_second"]) == (12, 3)
    assert result["p_mcnemar"] == pytest.approx(0.03515625)
    assert mcnemar(first, first)["p_mcnemar"] == 1.0
    with pytest.raises(HarnessError):
        mcnemar(first, second[:-1])
