"""A paired comparison of two policies on the same serves, with McNemar's exact test.

:func:`returned` plays a policy's mean action on given serves in process; :func:`mcnemar`
pairs two such lists. ``birdie compare`` (:mod:`birdie.launch.compare`) is the command,
in process or through the bus.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from scipy.stats import binomtest

from birdie.harness.episode import EpisodeConfig
from birdie.harness.errors import HarnessError
from birdie.harness.rollouts import RolloutPool
from birdie.harness.start_policy import StartPolicy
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
