"""Risk-sensitive policy search with the entropic risk measure (Nass, Belousov & Peters, IROS 2019).

- ``objectives``: the entropic risk J_γ = −(1/γ) log E exp(−γR) from samples, its weights and
  the stable likelihood-ratio gradient weights; per-θ (conditional) risk.
- ``distributions``: the Gaussian search distribution (diagonal or full Cholesky covariance).
- ``features`` and ``policy``: random Fourier features and the contextual linear-Gaussian
  policy θ ~ N(Mᵀφ(s) + θ₀, Σ) that the hitting controller loads (``policy_io``: the
  ``birdie.Policy`` message, .json, .npz, .pb).
- ``algorithms``: PG, NPG, PPO, REPS and RWR behind one ask/tell interface.
- ``experiments``: the paper's portfolio, exploration and toy-badminton experiments
  (``birdie experiment ...``); matplotlib and tqdm are imported only there.
"""

from birdie.learning.distributions import Gaussian
from birdie.learning.errors import LearningError
from birdie.learning.features import RandomFourierFeatures
from birdie.learning.objectives import entropic_risk, gradient_weights, risk_weights
from birdie.learning.policy import ContextualGaussianPolicy, PolicyInfo

__all__ = [
    "ContextualGaussianPolicy",
    "Gaussian",
    "LearningError",
    "PolicyInfo",
    "RandomFourierFeatures",
    "entropic_risk",
    "gradient_weights",
    "risk_weights",
]
