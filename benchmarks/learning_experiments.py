"""The paper's experiments: wall time of the portfolio and toy-badminton sweeps, gaps to the QP optimum.

Runs the portfolio sweep (4 γ, best and plain method) and the toy-badminton sweep (14 γ) on
two worker processes and reports, per γ, the relative gap of the learned mean portfolio to
the optimum of the constrained problem for the best method ("npg-separated-crn"), the
separated method without common scenarios ("npg-separated") and the paper's plain
risk-sensitive PG ("pg"), and the toy-badminton trend figures.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

NAME = "experiments"


def run(*, quick: bool) -> dict:
    """quick: 2 seeds and short runs (smoke test); otherwise the full 10-seed sweeps."""
    from birdie.learning.experiments import portfolio, toy_badminton

    seeds = 2 if quick else 10
    portfolio_iterations = 200 if quick else portfolio.DEFAULT_ITERATIONS
    toy_iterations = 50 if quick else toy_badminton.DEFAULT_ITERATIONS
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder)
        timings = {}
        gaps: dict[str, dict[str, float]] = {}
        l1: dict[str, dict[str, float]] = {}
        for method in (portfolio.BEST_METHOD, "npg-separated", "pg"):
            start = time.perf_counter()
            data = portfolio.run(
                out,
                seeds=seeds,
                jobs=2,
                iterations=portfolio_iterations,
                methods=(method,),
                progress=False,
                figure=False,
            )
            timings[f"portfolio_{method}_s"] = round(time.perf_counter() - start, 2)
            gaps[method] = {
                f"{r['gamma']:g}": round(100 * r["relative_gap"]["mean"], 3)
                for r in data["results"]
            }
            l1[method] = {
                f"{r['gamma']:g}": round(r["l1_to_optimum"]["mean"], 3) for r in data["results"]
            }
        start = time.perf_counter()
        toy = toy_badminton.run(
            out, seeds=seeds, jobs=2, iterations=toy_iterations, progress=False, figure=False
        )
        timings["toy_badminton_s"] = round(time.perf_counter() - start, 2)
    return {
        "seeds": seeds,
        "portfolio_iterations": portfolio_iterations,
        "toy_badminton_iterations": toy_iterations,
        **timings,
        "portfolio_gap_percent": gaps,
        "portfolio_l1": l1,
        "portfolio_goal_gap_percent": {"0.1": 0.5, "1": 0.5, "5": 1.0, "10": 2.0},
        "toy_badminton_spearman_speed_gamma": round(toy["spearman_velocity_gamma"], 3),
        "toy_badminton_min_undershoot_gamma_ge_10_m": round(toy["min_undershoot_gamma_ge_10"], 3),
        "goals_s": {"portfolio": 20.0, "toy_badminton": 120.0},
    }
