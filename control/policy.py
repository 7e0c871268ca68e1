"""θ from context: the policy the hitting controller draws its via-point from.

The context s = [p, v] (6,) is the predicted shuttle position [m] and velocity [m/s] at the
hitting plane; θ = [q_hit (7) [rad], q̇_hit (7) [rad/s]] is the ProMP's via-point at the hit.
:class:`HitPolicy` wraps a :class:`~birdie.learning.policy.ContextualGaussianPolicy` (its
random-Fourier-feature map included) with the controller's mode:

- evaluation: θ = mean Mᵀφ(s) + θ₀;
- learning: θ = mean + L ε with ε ~ N(0, I) drawn once per serve (:meth:`HitPolicy.new_serve`)
  from a seeded generator, so re-plans of the same serve move with the prediction but keep
  their exploration.

It loads from a file (.json, .npz, .pb) and takes updates from ``birdie.Policy`` messages
on the bus (a message of an older version than the one held is refused).
"""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np

from birdie.bus.schemas.birdie_pb2 import Policy
from birdie.control.demos import STROKES_PATH
from birdie.control.errors import ControlError
from birdie.learning.errors import LearningError
from birdie.learning.policy import ContextualGaussianPolicy

#: The policy shipped with the project (written by ``birdie.harness.make_ik_policy``).
DEFAULT_POLICY_PATH = STROKES_PATH.with_name("default_policy.json")
CONTEXT_DIM = 6
THETA_DIM = 14
MODES = ("evaluation", "learning")


class PolicyError(ControlError):
    """A policy could not be loaded or does not fit the controller (context 6, θ 14)."""


def _checked(policy: ContextualGaussianPolicy, source: str) -> ContextualGaussianPolicy:
    if policy.features.input_dim != CONTEXT_DIM or policy.theta_dim != THETA_DIM:
        raise PolicyError(
            f"{source}: a hitting policy maps contexts of {CONTEXT_DIM} to θ of {THETA_DIM},"
            f" got {policy.features.input_dim} → {policy.theta_dim}"
        )
    return policy


class HitPolicy:
    """The controller's policy: mean (evaluation) or one sample per serve (learning).

    policy: the contextual Gaussian. mode: "evaluation" or "learning".
    rng: generator of the exploration noise (learning mode), seeded by the caller.
    Thread-safe: :meth:`update` may come from a bus callback.
    """

    def __init__(
        self,
        policy: ContextualGaussianPolicy,
        *,
        mode: str = "evaluation",
        rng: np.random.Generator | None = None,
    ) -> None:
        if mode not in MODES:
            raise PolicyError(f"`mode` must be one of {MODES}, got {mode!r}")
        if mode == "learning" and not isinstance(rng, np.random.Generator):
            raise PolicyError("learning mode needs `rng`, a seeded numpy.random.Generator")
        self._policy = _checked(policy, "policy")
        self.mode = mode
        self._rng = rng
        self._lock = threading.Lock()
        self._noise = np.zeros(THETA_DIM)
        self.updates = 0
        self.refused_updates = 0

    @classmethod
    def load(
        cls, path: str | Path = DEFAULT_POLICY_PATH, *, mode: str = "evaluation", seed: int = 0
    ) -> HitPolicy:
        """A policy read from ``path`` (.json, .npz or .pb); raises PolicyError if unreadable."""
        try:
            policy = ContextualGaussianPolicy.load(path)
        except (LearningError, OSError, ValueError) as error:
            raise PolicyError(f"cannot load a policy from {path}: {error}") from error
        return cls(_checked(policy, str(path)), mode=mode, rng=np.random.default_rng(seed))

    @property
    def policy(self) -> ContextualGaussianPolicy:
        """The contextual Gaussian in use."""
        with self._lock:
            return self._policy

    @property
    def version(self) -> int:
        """The policy's version (from its provenance)."""
        return self.policy.info.version

    @property
    def evaluation(self) -> bool:
        """True in evaluation mode (mean actions)."""
        return self.mode == "evaluation"

    def new_serve(self) -> None:
        """Draw this serve's exploration noise (learning mode; a no-op when evaluating)."""
        if self.mode == "learning":
            self._noise = self._rng.standard_normal(THETA_DIM)

    def theta(self, context: np.ndarray) -> np.ndarray:
        """θ (14,) for a context s (6,): the mean, plus L ε of this serve in learning mode."""
        values = np.asarray(context, dtype=float)
        if values.shape != (CONTEXT_DIM,) or not np.isfinite(values).all():
            raise PolicyError(f"context must be {CONTEXT_DIM} finite numbers [p, v], got {values}")
        with self._lock:
            policy = self._policy
        mean = policy.mean(values)
        if self.mode == "evaluation":
            return mean
        return mean + policy.cholesky @ self._noise

    def update(self, message: Policy) -> bool:
        """Take a ``birdie.Policy`` from the bus; False (counted) if malformed or older."""
        try:
            policy = _checked(ContextualGaussianPolicy.from_proto(message), "bus policy")
        except (LearningError, PolicyError, ValueError):
            self.refused_updates += 1
            return False
        with self._lock:
            if policy.info.version < self._policy.info.version:
                self.refused_updates += 1
                return False
            self._policy = policy
            self.updates += 1
        return True
