"""How many serves are returnable at all with this planner: a per-serve search of θ on truth.

A diagnostic, never a policy: for each serve of the rig's random distribution, the episode
is played with the rig's exact crossing as the context (``EpisodeConfig(context="truth")``,
the planner's ``max_hit_height_m`` and every other rule unchanged) and θ is searched for
that one serve by the cross-entropy method, starting from the shipped IK baseline's θ(s):
the serve counts as returnable if any θ tried returns it. Every try replays the same seeded
serve, so the search sees one deterministic world per serve.

    python -m birdie.harness.ceiling --serves 50 --seed 11 [--iterations 3 --population 8]

prints the JSON: serves, returnable (count and share), returned by the IK baseline's own θ,
and the tries spent.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass

import numpy as np

from birdie.control.default_policy import default_policy, default_stroke
from birdie.harness.episode import EpisodeConfig, EpisodeRunner
from birdie.harness.errors import HarnessError
from birdie.harness.rollouts import EVALUATION, rollout_seed

#: The search's initial standard deviation of q_hit [rad] and q̇_hit [rad/s].
INITIAL_STD = np.array([0.05] * 7 + [0.3] * 7)


@dataclass(frozen=True)
class Ceiling:
    """The diagnostic's result: serves searched, how many some θ returned, how many the IK
    baseline's θ(s) returned, and the episodes played."""

    serves: int
    returnable: int
    returned_by_baseline: int
    tries: int

    def as_dict(self) -> dict[str, float | int]:
        """The JSON figures."""
        return {
            "serves": self.serves,
            "returnable": self.returnable,
            "returnable_share": self.returnable / self.serves,
            "returned_by_ik_baseline": self.returned_by_baseline,
            "tries": self.tries,
        }


def search_serve(
    runner: EpisodeRunner, seed: int, *, iterations: int, population: int
) -> tuple[bool, bool, int]:
    """(returnable, returned by the baseline, tries) for the serve of ``seed``."""
    baseline = default_policy().theta
    contexts: list[np.ndarray] = []

    def recording(context: np.ndarray) -> np.ndarray:
        contexts.append(np.array(context))
        return baseline(context)

    first = runner.play(recording, seed=seed)
    if first.returned:
        return True, True, 1
    if first.theta is None:
        return False, False, 1
    mean, std = first.theta.copy(), INITIAL_STD.copy()
    rng = np.random.default_rng([seed, 9])
    tries = 1
    for _ in range(iterations):
        candidates = mean + std * rng.standard_normal((population, mean.size))
        scores = []
        for theta in candidates:
            result = runner.play(lambda _context, t=theta: t, seed=seed)
            tries += 1
            if result.returned:
                return True, False, tries
            scores.append(result.reward)
        elite = candidates[np.argsort(scores)[-max(2, population // 4) :]]
        mean, std = elite.mean(axis=0), np.maximum(elite.std(axis=0), 0.2 * INITIAL_STD)
    return False, False, tries


def ceiling(*, serves: int, seed: int, iterations: int = 3, population: int = 8) -> Ceiling:
    """The diagnostic over ``serves`` serves of the evaluation stream of ``seed``."""
    if serves < 1 or iterations < 0 or population < 2:
        raise HarnessError("need serves >= 1, iterations >= 0, population >= 2")
    runner = EpisodeRunner(EpisodeConfig(context="truth"), promp=default_stroke())
    found = baseline = tries = 0
    for index in range(serves):
        ok, by_baseline, spent = search_serve(
            runner,
            rollout_seed(seed, EVALUATION, index),
            iterations=iterations,
            population=population,
        )
        found += ok
        baseline += by_baseline
        tries += spent
    return Ceiling(serves, found, baseline, tries)


def main() -> None:
    """The command line (see the module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--serves", type=int, default=50)
    parser.add_argument("--seed", type=int, default=11)
    parser.add_argument("--iterations", type=int, default=3)
    parser.add_argument("--population", type=int, default=8)
    args = parser.parse_args()
    result = ceiling(
        serves=args.serves, seed=args.seed, iterations=args.iterations, population=args.population
    )
    print(json.dumps(result.as_dict()))


if __name__ == "__main__":
    main()
