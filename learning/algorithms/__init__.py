"""Risk-sensitive policy-search algorithms behind one ask/tell interface (see ``base``)."""

from __future__ import annotations

from typing import Any

import numpy as np

from birdie.learning.algorithms.base import (
    Learner,
    RiskConfig,
    SearchDistribution,
    Update,
    Utilities,
    utilities,
)
from birdie.learning.algorithms.npg import NaturalPolicyGradient
from birdie.learning.algorithms.pg import PolicyGradient
from birdie.learning.algorithms.ppo import ProximalPolicyOptimization
from birdie.learning.algorithms.reps import RelativeEntropyPolicySearch
from birdie.learning.algorithms.rwr import RewardWeightedRegression
from birdie.learning.errors import InvalidParameterError

#: Learner classes by their short name.
LEARNERS: dict[str, type[Learner]] = {
    cls.name: cls
    for cls in (
        PolicyGradient,
        NaturalPolicyGradient,
        ProximalPolicyOptimization,
        RelativeEntropyPolicySearch,
        RewardWeightedRegression,
    )
}


def make_learner(
    name: str,
    distribution: SearchDistribution,
    *,
    gamma: float,
    rng: np.random.Generator,
    **options: Any,
) -> Learner:
    """The learner called ``name`` (one of :data:`LEARNERS`) on ``distribution``, maximising
    the entropic risk with factor ``gamma``; ``options`` go to its constructor (e.g.
    ``kl_bound``, ``learning_rate``). Raises InvalidParameterError for an unknown name."""
    cls = LEARNERS.get(name)
    if cls is None:
        raise InvalidParameterError(f"unknown algorithm {name!r}; choose one of {sorted(LEARNERS)}")
    return cls(distribution, risk=RiskConfig(gamma=gamma), rng=rng, **options)


__all__ = [
    "LEARNERS",
    "Learner",
    "NaturalPolicyGradient",
    "PolicyGradient",
    "ProximalPolicyOptimization",
    "RelativeEntropyPolicySearch",
    "RewardWeightedRegression",
    "RiskConfig",
    "Update",
    "Utilities",
    "make_learner",
    "utilities",
]
