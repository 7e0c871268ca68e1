"""θ from context: the policy the hitting controller draws its via-point from.

The context s = [p, v] (6,) is the predicted shuttle position [m] and velocity [m/s] at the
hitting plane; θ = [q_hit (7) [rad], q̇_hit (7) [rad/s]] is the ProMP's via-point at the hit.
:class:`HitPolicy` wraps a :class:`~birdie.learning.policy.ContextualGaussianPolicy` (its
random-Fourier-feature map included) with the controller's mode:

- evaluation: θ = mean Mᵀφ(s) + θ₀ on every serve;
- learning: θ = mean + L ε with ε ~ N(0, I) drawn once per serve (:meth:`HitPolicy.new_serve`)
  from a seeded generator, so re-plans of the same serve move with the prediction but keep
  their exploration; every ``eval_every``-th serve (0: none) is played with the mean and
  reported as an evaluation. ε is drawn on those serves too, so the exploration of the
  other serves does not depend on ``eval_every``.

It loads from a file (.json, .npz, .pb) and takes updates from ``birdie.Policy`` messages
on the bus. An update is checked when it arrives (:meth:`HitPolicy.update`: sizes, finite
numbers, a positive-definite covariance, and a version newer than the one held — the held
version again is "unchanged" with the same parameters and refused with others) and, if
good, held as pending; it is swapped in only when the controller says a serve is over
(:meth:`HitPolicy.activate_pending`), so a stroke and its re-plans use one policy.
"""

from __future__ import annotations

import threading
from pathlib import Path
from typing import NamedTuple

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


#: Why a policy from the bus is refused (:class:`PolicyUpdate` status, counted per reason).
REFUSAL_REASONS = (
    "malformed",
    "wrong_dimensions",
    "non_finite",
    "not_positive_definite",
    "older_version",
    "conflicting_version",
)


class PolicyRefused(PolicyError):
    """A ``birdie.Policy`` message the controller cannot use; ``reason`` is one of
    :data:`REFUSAL_REASONS`."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(detail)
        self.reason = reason


class PolicyUpdate(NamedTuple):
    """What :meth:`HitPolicy.update` did with one message.

    status: "pending" (held until the serve is over), "unchanged" (the version held already,
    with the same parameters) or a refusal reason of :data:`REFUSAL_REASONS`.
    version: the message's version. detail: why, for a refusal.
    """

    status: str
    version: int
    detail: str = ""

    @property
    def accepted(self) -> bool:
        """True unless the message was refused."""
        return self.status in ("pending", "unchanged")


def _checked(policy: ContextualGaussianPolicy, source: str) -> ContextualGaussianPolicy:
    if policy.features.input_dim != CONTEXT_DIM or policy.theta_dim != THETA_DIM:
        raise PolicyError(
            f"{source}: a hitting policy maps contexts of {CONTEXT_DIM} to θ of {THETA_DIM},"
            f" got {policy.features.input_dim} → {policy.theta_dim}"
        )
    return policy


def check_policy_message(message: Policy) -> ContextualGaussianPolicy:
    """The policy in a ``birdie.Policy`` from the bus, after checking that it fits the
    controller: contexts of 6 to θ of 14 with every array of its size, finite numbers, and
    a covariance L Lᵀ that is positive definite (L lower triangular with a positive
    diagonal). Raises :class:`PolicyRefused` naming the reason and the field."""
    if not isinstance(message, Policy):
        raise PolicyRefused("malformed", f"expected a birdie.Policy, got {type(message).__name__}")
    f = message.features
    if message.theta_dim != THETA_DIM or f.input_dim != CONTEXT_DIM:
        raise PolicyRefused(
            "wrong_dimensions",
            f"a hitting policy maps contexts of {CONTEXT_DIM} to θ of {THETA_DIM}, "
            f"got {f.input_dim} → {message.theta_dim}",
        )
    feature_dim = f.n_features + int(f.append_bias)
    arrays = {
        "features.weights": (f.weights, f.n_features * CONTEXT_DIM),
        "features.phases": (f.phases, f.n_features),
        "features.offset": (f.offset, CONTEXT_DIM),
        "features.scale": (f.scale, CONTEXT_DIM),
        "mean_weights": (message.mean_weights, feature_dim * THETA_DIM),
        "covariance_cholesky": (message.covariance_cholesky, THETA_DIM * THETA_DIM),
        "theta_offset": (message.theta_offset, THETA_DIM),
    }
    for name, (values, size) in arrays.items():
        if len(values) != size or size == 0:
            raise PolicyRefused(
                "wrong_dimensions", f"`{name}` must hold {size} numbers, got {len(values)}"
            )
    for name, (values, _) in {**arrays, "features.bandwidth": ([f.bandwidth], 1)}.items():
        if not np.isfinite(np.asarray(values, dtype=float)).all():
            raise PolicyRefused("non_finite", f"`{name}` must be finite numbers")
    factor = np.asarray(message.covariance_cholesky, dtype=float).reshape(THETA_DIM, THETA_DIM)
    if np.any(np.triu(factor, 1) != 0.0):
        raise PolicyRefused("malformed", "`covariance_cholesky` must be lower triangular")
    if not np.all(np.diag(factor) > 0.0):
        raise PolicyRefused(
            "not_positive_definite",
            "the covariance L Lᵀ is not positive definite: L's diagonal must be > 0, got min "
            f"{np.diag(factor).min():.3g}",
        )
    try:
        return ContextualGaussianPolicy.from_proto(message)
    except LearningError as error:
        raise PolicyRefused("malformed", str(error)) from error


def same_parameters(a: ContextualGaussianPolicy, b: ContextualGaussianPolicy) -> bool:
    """True when two policies have the same feature map, M, L and θ₀ (provenance aside)."""
    fa, fb = a.features, b.features
    return (
        fa.bandwidth == fb.bandwidth
        and fa.append_bias == fb.append_bias
        and all(
            np.array_equal(x, y)
            for x, y in (
                (fa.weights, fb.weights),
                (fa.phases, fb.phases),
                (fa.offset, fb.offset),
                (fa.scale, fb.scale),
                (a.mean_weights, b.mean_weights),
                (a.cholesky, b.cholesky),
                (a.theta_offset, b.theta_offset),
            )
        )
    )


class HitPolicy:
    """The controller's policy: mean (evaluation) or one sample per serve (learning).

    policy: the contextual Gaussian. mode: "evaluation" or "learning".
    rng: generator of the exploration noise (learning mode), seeded by the caller.
    eval_every: learning mode: every ``eval_every``-th serve is played with the mean, an
        integer ≥ 0 (0: none).
    Thread-safe: :meth:`update` may come from a bus callback. ``updates``: messages held as
    pending; ``activations``: pending policies swapped in; ``refused``: refusals per reason
    (``last_refusal`` the latest one's detail).
    """

    def __init__(
        self,
        policy: ContextualGaussianPolicy,
        *,
        mode: str = "evaluation",
        rng: np.random.Generator | None = None,
        eval_every: int = 0,
    ) -> None:
        if mode not in MODES:
            raise PolicyError(f"`mode` must be one of {MODES}, got {mode!r}")
        if mode == "learning" and not isinstance(rng, np.random.Generator):
            raise PolicyError("learning mode needs `rng`, a seeded numpy.random.Generator")
        if isinstance(eval_every, bool) or not isinstance(eval_every, int) or eval_every < 0:
            raise PolicyError(f"`eval_every` must be an integer >= 0, got {eval_every!r}")
        self._policy = _checked(policy, "policy")
        self._pending: ContextualGaussianPolicy | None = None
        self.mode = mode
        self.eval_every = eval_every
        self._rng = rng
        self._lock = threading.Lock()
        self._noise = np.zeros(THETA_DIM)
        self._serve = 0
        self._evaluation = mode == "evaluation"
        self.updates = 0
        self.activations = 0
        self.refused = dict.fromkeys(REFUSAL_REASONS, 0)
        self.last_refusal = ""

    @classmethod
    def load(
        cls,
        path: str | Path = DEFAULT_POLICY_PATH,
        *,
        mode: str = "evaluation",
        seed: int = 0,
        eval_every: int = 0,
    ) -> HitPolicy:
        """A policy read from ``path`` (.json, .npz or .pb); raises PolicyError if unreadable."""
        try:
            policy = ContextualGaussianPolicy.load(path)
        except (LearningError, OSError, ValueError) as error:
            raise PolicyError(f"cannot load a policy from {path}: {error}") from error
        return cls(
            _checked(policy, str(path)),
            mode=mode,
            rng=np.random.default_rng(seed),
            eval_every=eval_every,
        )

    @property
    def policy(self) -> ContextualGaussianPolicy:
        """The contextual Gaussian in use."""
        with self._lock:
            return self._policy

    @property
    def version(self) -> int:
        """The version of the policy in use (from its provenance)."""
        return self.policy.info.version

    @property
    def pending_version(self) -> int | None:
        """The version of the policy waiting for the end of the serve, or None."""
        with self._lock:
            return None if self._pending is None else self._pending.info.version

    @property
    def evaluation(self) -> bool:
        """True when this serve is played with the mean action (always in evaluation mode)."""
        return self._evaluation

    @property
    def refused_updates(self) -> int:
        """Bus policies refused, all reasons."""
        return sum(self.refused.values())

    def new_serve(self) -> None:
        """Start a serve: in learning mode draw its exploration noise and decide whether it
        is an evaluation (every ``eval_every``-th serve)."""
        self._serve += 1
        if self.mode == "learning":
            self._noise = self._rng.standard_normal(THETA_DIM)
            self._evaluation = bool(self.eval_every) and self._serve % self.eval_every == 0

    def theta(self, context: np.ndarray) -> np.ndarray:
        """θ (14,) for a context s (6,): the mean, plus L ε of this serve unless it is an
        evaluation."""
        values = np.asarray(context, dtype=float)
        if values.shape != (CONTEXT_DIM,) or not np.isfinite(values).all():
            raise PolicyError(f"context must be {CONTEXT_DIM} finite numbers [p, v], got {values}")
        with self._lock:
            policy = self._policy
        mean = policy.mean(values)
        if self._evaluation:
            return mean
        return mean + policy.cholesky @ self._noise

    def update(self, message: Policy) -> PolicyUpdate:
        """Check a ``birdie.Policy`` from the bus and hold it as pending (see the module
        docstring); a refusal is counted and keeps the policies held."""
        try:
            policy = check_policy_message(message)
        except PolicyRefused as refusal:
            return self._refuse(refusal.reason, int(getattr(message, "version", 0)), str(refusal))
        version = policy.info.version
        with self._lock:
            newest = self._pending if self._pending is not None else self._policy
            held = newest.info.version
            if version > held:
                self._pending = policy
                self.updates += 1
                return PolicyUpdate("pending", version)
            same = version == held and same_parameters(policy, newest)
        if same:
            return PolicyUpdate("unchanged", version)
        if version < held:
            return self._refuse(
                "older_version", version, f"version {version} is older than the held {held}"
            )
        return self._refuse(
            "conflicting_version",
            version,
            f"version {version} is held already with other parameters (learner and "
            "controller started from different policies?)",
        )

    def _refuse(self, reason: str, version: int, detail: str) -> PolicyUpdate:
        self.refused[reason] += 1
        self.last_refusal = f"policy v{version} refused ({reason}): {detail}"
        return PolicyUpdate(reason, version, detail)

    def activate_pending(self) -> int | None:
        """Swap the pending policy in (call between serves); its version, or None if none."""
        with self._lock:
            if self._pending is None:
                return None
            self._policy, self._pending = self._pending, None
            self.activations += 1
            return self._policy.info.version
