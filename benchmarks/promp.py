"""ProMP: condition on a via-point + mean trajectory (7 DOF, 500 points), vs movement_primitives.

Both sides hold the same prior (learned from the shipped strokes with movement_primitives'
basis: 10 RBFs per joint, overlap 0.7), condition it on a position via-point (a fresh
phase and target each call, drawn in advance) and evaluate the conditioned mean over a
500-point time grid. The cases take turns in blocks of 100 calls. Per call, in µs (p50, p99):

- ``theirs``: ``movement_primitives.promp.ProMP.condition_position`` + ``mean_trajectory``.
- ``ours``: ``ProMP.condition`` + ``trajectory_on`` a basis grid precomputed for the time
  grid (the controller's use); the conditioned covariance is left for first use.
- ``ours_with_cov``: the same, also forming the conditioned covariance (as theirs always does).
- ``ours_fresh_grid``: ``ProMP.condition`` + ``trajectory(times)`` (basis evaluated per call).
- ``ours_hit``: ``condition_hit`` on position and velocity (no peer: theirs cannot).

movement_primitives is a test-only dependency (``birdie[test]``), imported only when this
runs. ``max_abs_diff_rad`` is the largest difference between the two mean trajectories (every
50th problem).
"""

from __future__ import annotations

import gc
import time

import numpy as np

from birdie.bus.stats import percentile_summary
from birdie.control.basis import RbfBasis
from birdie.control.demos import load_strokes
from birdie.control.errors import ControlError
from birdie.control.promp import ProMP, learn_promp
from birdie.control.promp_conditioning import ViaPoint

NAME = "promp"

N_POINTS = 500
N_BASIS = 10
_BLOCK = 100


def _stats(samples_ns: list[int]) -> dict[str, float]:
    return percentile_summary(np.array(samples_ns) * 1e-3, unit="us", digits=2, count=False)


def _prior() -> ProMP:
    strokes = load_strokes()
    return learn_promp(
        [strokes.times] * len(strokes.q),
        list(strokes.q),
        basis=RbfBasis.from_overlap(n_basis=N_BASIS),
    )


def run(*, quick: bool) -> dict:
    """Time both libraries on the same conditioning problems; see the module doc."""
    try:
        from movement_primitives.promp import ProMP as ReferenceProMP
    except ImportError as error:
        raise ControlError(
            "benchmark 'promp' compares with movement_primitives, a test-only dependency:"
            " install birdie[test]"
        ) from error
    prior = _prior()
    n_dof, duration = prior.n_dof, prior.duration
    theirs = ReferenceProMP(n_dims=n_dof, n_weights_per_dim=N_BASIS)
    theirs.from_weight_distribution(prior.weight_mean.copy(), prior.weight_cov.copy())
    times = np.linspace(0.0, duration, N_POINTS)
    grid = prior.grid(times)
    rng = np.random.default_rng(0)
    n_iterations = 300 if quick else 5000
    phases = rng.uniform(0.05, 0.95, n_iterations)
    q_targets = prior.trajectory(phases * duration).q + rng.normal(0.0, 0.05, (n_iterations, n_dof))
    qd_targets = rng.normal(0.0, 1.0, (n_iterations, n_dof))

    cases = {
        "theirs": lambda z, q, qd: theirs.condition_position(
            q, t=z * duration, t_max=duration
        ).mean_trajectory(times.copy()),
        "ours": lambda z, q, qd: prior.condition([ViaPoint(phase=z, q=q)]).trajectory_on(grid),
        "ours_with_cov": lambda z, q, qd: _with_cov(
            prior.condition([ViaPoint(phase=z, q=q)]), grid
        ),
        "ours_fresh_grid": lambda z, q, qd: prior.condition([ViaPoint(phase=z, q=q)]).trajectory(
            times
        ),
        "ours_hit": lambda z, q, qd: prior.condition_hit(q, qd, z, duration).trajectory_on(grid),
    }
    samples: dict[str, list[int]] = {name: [] for name in cases}
    results: dict[str, list] = {name: [] for name in ("theirs", "ours")}
    gc.disable()
    try:
        # Blocks of _BLOCK calls per case, cases taking turns: each is timed in its own
        # steady state (theirs allocates megabytes per call, which would evict ours from the
        # cache), while load changes on the machine still reach every case alike.
        for first in range(0, n_iterations, _BLOCK):
            block = range(first, min(first + _BLOCK, n_iterations))
            for name, case in cases.items():
                for index in block:
                    z, q, qd = float(phases[index]), q_targets[index], qd_targets[index]
                    start = time.perf_counter_ns()
                    result = case(z, q, qd)
                    samples[name].append(time.perf_counter_ns() - start)
                    if name in results and index % 50 == 0:
                        results[name].append(result)
    finally:
        gc.enable()
    largest_difference = max(
        float(np.abs(ours.q - reference).max())
        for ours, reference in zip(results["ours"], results["theirs"], strict=True)
    )
    stats = {name: _stats(values) for name, values in samples.items()}
    theirs_p50 = stats["theirs"]["p50_us"]
    return {
        "n_dof": n_dof,
        "n_points": N_POINTS,
        "n_basis": N_BASIS,
        "iterations": n_iterations,
        **stats,
        "speedup_p50": round(theirs_p50 / stats["ours"]["p50_us"], 2),
        "speedup_with_cov_p50": round(theirs_p50 / stats["ours_with_cov"]["p50_us"], 2),
        "goal_speedup": 4.0,
        "max_abs_diff_rad": float(f"{largest_difference:.3g}"),
    }


def _with_cov(conditioned: ProMP, grid):
    """Mean trajectory after forming the conditioned covariance."""
    conditioned.weight_cov  # noqa: B018 -- forces the deferred Σ' = Σ − VᵀV
    return conditioned.trajectory_on(grid)
