"""A paired comparison of two policies on the same serves, with McNemar's exact test.

    python -m birdie.harness.compare out/learn/policy.json [--against default] \\
        [--serves 200] [--seed 21] [--noise] [--jobs 2]

plays both policies with the mean action on the same serves of the evaluation stream of
``seed`` (which no learning run draws from) in process, and prints the JSON: both return
rates, the discordant pairs (returned by one only) and McNemar's exact two-sided p-value
(the binomial test of the discordant pairs).
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from typing import Any

from scipy.stats import binomtest

from birdie.harness.episode import EpisodeConfig
from birdie.harness.errors import HarnessError
from birdie.harness.rollouts import EVALUATION, RolloutPool, rollout_seed
from birdie.harness.start_policy import StartPolicy, make_start
from birdie.simrig.config import RigConfig, SystemNoise


def mcnemar(first: list[bool], second: list[bool]) -> dict[str, Any]:
    """Return rates of two paired outcome lists and McNemar's exact two-sided p-value."""
    if len(first) != len(second) or not first:
        raise HarnessError(
            f"need two equally long, non-empty lists, got {len(first)}, {len(second)}"
        )
    only_first = sum(a and not b for a, b in zip(first, second, strict=True))
    only_second = sum(b and not a for a, b in zip(first, second, strict=True))
    discordant = only_first + only_second
    p = 1.0 if discordant == 0 else binomtest(only_first, discordant, 0.5).pvalue
    return {
        "serves": len(first),
        "first_return_rate": sum(first) / len(first),
        "second_return_rate": sum(second) / len(second),
        "only_first": only_first,
        "only_second": only_second,
        "p_mcnemar": float(p),
    }


def returned(start: StartPolicy, seeds: list[int], *, noise: bool, jobs: int) -> list[bool]:
    """Which of the serves of ``seeds`` the policy returns with the mean action."""
    config = EpisodeConfig(
        rig=RigConfig(noise=SystemNoise.unobservable() if noise else SystemNoise())
    )
    config = replace(config, stroke=start.stroke_config(config.stroke))
    with RolloutPool(config, start.promp, jobs=jobs) as pool:
        return [r.returned for r in pool.play(start.policy, seeds, mean_action=True)]


def main() -> None:
    """The command line (see the module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("policy", help="a policy file (or demo, default)")
    parser.add_argument("--against", default="default", help="the other policy (default)")
    parser.add_argument("--serves", type=int, default=200)
    parser.add_argument("--seed", type=int, default=21)
    parser.add_argument("--noise", action="store_true")
    parser.add_argument("--jobs", type=int, default=1)
    args = parser.parse_args()
    seeds = [rollout_seed(args.seed, EVALUATION, i) for i in range(args.serves)]
    base = EpisodeConfig()
    first = returned(make_start(args.policy, base, seed=0), seeds, noise=args.noise, jobs=args.jobs)
    second = returned(
        make_start(args.against, base, seed=0), seeds, noise=args.noise, jobs=args.jobs
    )
    print(json.dumps({"policy": args.policy, "against": args.against, **mcnemar(first, second)}))


if __name__ == "__main__":
    main()
