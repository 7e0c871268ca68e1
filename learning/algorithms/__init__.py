"""Risk-sensitive policy-search algorithms behind one ask/tell interface (see ``base``)."""

from birdie.learning.algorithms.base import Learner, RiskConfig, Update, Utilities, utilities
from birdie.learning.algorithms.npg import NaturalPolicyGradient
from birdie.learning.algorithms.pg import PolicyGradient
from birdie.learning.algorithms.ppo import ProximalPolicyOptimization
from birdie.learning.algorithms.reps import RelativeEntropyPolicySearch
from birdie.learning.algorithms.rwr import RewardWeightedRegression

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
    "utilities",
]
