"""The contextual linear-Gaussian policy π(θ | s) = N(θ | Mᵀφ(s) + θ₀, L Lᵀ).

φ is a ``RandomFourierFeatures`` map of the context s (for the WAM: the predicted shuttle
position and velocity at the hitting plane), M is (feature_dim, theta_dim), θ₀ a fixed
offset (e.g. a nominal via-point) and L the Cholesky factor of the exploration covariance.
The parameter vector ω is [M row-major (feature_dim·theta_dim), covariance parameters].
Instances are immutable. ``birdie.learning.policy_io`` stores them as the ``birdie.Policy``
protobuf message, .json or .npz.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from scipy.linalg import cho_solve

from birdie.learning import covariance as cov
from birdie.learning.distributions import check_theta, check_weights
from birdie.learning.errors import InvalidParameterError, ShapeError
from birdie.learning.features import RandomFourierFeatures

if TYPE_CHECKING:
    from birdie.bus.schemas import birdie_pb2


@dataclass(frozen=True, kw_only=True)
class PolicyInfo:
    """Provenance stored with a policy: name, version, the γ and algorithm it was learned with,
    the learner's iteration and the last episode it learned from (0 before any update)."""

    name: str = ""
    version: int = 0
    gamma: float = 0.0
    algorithm: str = ""
    stamp_ns: int = 0
    iteration: int = 0
    last_episode_id: int = 0

    def __post_init__(self) -> None:
        for name in ("version", "iteration", "last_episode_id"):
            if getattr(self, name) < 0:
                raise InvalidParameterError(f"`{name}` must be ≥ 0, got {getattr(self, name)}")
        if not math.isfinite(self.gamma):
            raise InvalidParameterError(f"`gamma` must be finite, got {self.gamma}")


class ContextualGaussianPolicy:
    """θ ~ N(Mᵀφ(s) + θ₀, L Lᵀ) over random Fourier features φ.

    features: the feature map φ. mean_weights: (feature_dim, theta_dim) M.
    cholesky: (theta_dim, theta_dim) L. theta_offset: (theta_dim,) θ₀ (default 0).
    covariance_type: "diagonal" or "full". info: provenance (name, version, γ, algorithm).
    """

    def __init__(
        self,
        *,
        features: RandomFourierFeatures,
        mean_weights: np.ndarray,
        cholesky: np.ndarray,
        theta_offset: np.ndarray | None = None,
        covariance_type: str = "full",
        info: PolicyInfo | None = None,
    ) -> None:
        self.features = features
        self.covariance_type = cov.check_covariance_type(covariance_type)
        self.mean_weights = np.array(mean_weights, dtype=float)
        if self.mean_weights.ndim != 2 or self.mean_weights.shape[0] != features.feature_dim:
            raise ShapeError(
                f"mean_weights must be (feature_dim={features.feature_dim}, theta_dim), "
                f"got {self.mean_weights.shape}"
            )
        if not np.isfinite(self.mean_weights).all():
            raise InvalidParameterError("mean_weights must be finite")
        dim = self.mean_weights.shape[1]
        offset = np.zeros(dim) if theta_offset is None else np.array(theta_offset, dtype=float)
        if offset.shape != (dim,) or not np.isfinite(offset).all():
            raise ShapeError(f"theta_offset must be a finite vector ({dim},), got {offset.shape}")
        self.theta_offset = offset
        self.cholesky = cov.check_cholesky(cholesky, dim, self.covariance_type)
        self.info = info if info is not None else PolicyInfo()
        for array in (self.mean_weights, self.theta_offset, self.cholesky):
            array.flags.writeable = False

    @classmethod
    def initial(
        cls,
        features: RandomFourierFeatures,
        theta_offset: np.ndarray,
        std: np.ndarray | float,
        *,
        covariance_type: str = "full",
        info: PolicyInfo | None = None,
    ) -> ContextualGaussianPolicy:
        """A policy with M = 0 (mean θ₀ everywhere) and exploration std per θ entry."""
        offset = np.asarray(theta_offset, dtype=float)
        stds = np.broadcast_to(np.asarray(std, dtype=float), offset.shape)
        return cls(
            features=features,
            mean_weights=np.zeros((features.feature_dim, offset.size)),
            cholesky=np.diag(stds),
            theta_offset=offset,
            covariance_type=covariance_type,
            info=info,
        )

    @property
    def theta_dim(self) -> int:
        """Dimension of θ."""
        return self.mean_weights.shape[1]

    @property
    def covariance(self) -> np.ndarray:
        """Exploration covariance Σ = L Lᵀ, (theta_dim, theta_dim)."""
        return self.cholesky @ self.cholesky.T

    @property
    def n_params(self) -> int:
        """Length of the parameter vector ω."""
        return self.mean_weights.size + cov.n_covariance_params(
            self.theta_dim, self.covariance_type
        )

    def params(self) -> np.ndarray:
        """ω = [M row-major, covariance parameters]."""
        return np.concatenate(
            [self.mean_weights.ravel(), cov.params_of(self.cholesky, self.covariance_type)]
        )

    def with_params(self, params: np.ndarray) -> ContextualGaussianPolicy:
        """The same policy with parameter vector ω (n_params,)."""
        values = np.asarray(params, dtype=float)
        if values.shape != (self.n_params,):
            raise ShapeError(f"params must have shape ({self.n_params},), got {values.shape}")
        n_mean = self.mean_weights.size
        factor = cov.cholesky_from(values[n_mean:], self.theta_dim, self.covariance_type)
        return self._replace(values[:n_mean].reshape(self.mean_weights.shape), factor)

    def with_info(self, info: PolicyInfo) -> ContextualGaussianPolicy:
        """The same policy with new provenance."""
        return ContextualGaussianPolicy(
            features=self.features,
            mean_weights=self.mean_weights,
            cholesky=self.cholesky,
            theta_offset=self.theta_offset,
            covariance_type=self.covariance_type,
            info=info,
        )

    def mean(self, contexts: np.ndarray) -> np.ndarray:
        """Mean θ for contexts (n, input_dim) → (n, theta_dim), or (input_dim,) → (theta_dim,)."""
        return self.features(contexts) @ self.mean_weights + self.theta_offset

    def sample(self, contexts: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """One θ ~ π(θ | s) per context: (n, input_dim) → (n, theta_dim), (input_dim,) → (theta_dim,)."""
        means = self.mean(contexts)
        noise = rng.standard_normal(means.shape)
        return means + noise @ self.cholesky.T

    def log_prob(self, theta: np.ndarray, contexts: np.ndarray) -> np.ndarray:
        """log π(θ_i | s_i) for θ (n, theta_dim) and contexts (n, input_dim); returns (n,)."""
        deviations = self._deviations(theta, contexts)
        white = cov.whiten(self.cholesky, deviations, self.covariance_type)
        log_det = 2.0 * np.log(np.diag(self.cholesky)).sum()
        return -0.5 * (
            np.sum(white * white, axis=1) + log_det + self.theta_dim * math.log(2 * math.pi)
        )

    def score(self, theta: np.ndarray, contexts: np.ndarray) -> np.ndarray:
        """∇_ω log π(θ_i | s_i), (n, n_params); ∂/∂M_fj = φ_f(s) (Σ⁻¹(θ − μ(s)))_j."""
        phi = self.features(self._contexts(contexts, np.asarray(theta).shape[0]))
        deviations = self._deviations(theta, contexts)
        precision_dev = cov.precision_times(self.cholesky, deviations, self.covariance_type)
        mean_score = (phi[:, :, None] * precision_dev[:, None, :]).reshape(phi.shape[0], -1)
        white = cov.whiten(self.cholesky, deviations, self.covariance_type)
        return np.hstack(
            [mean_score, cov.covariance_score(self.cholesky, white, self.covariance_type)]
        )

    def fisher(self, contexts: np.ndarray) -> np.ndarray:
        """Fisher information averaged over contexts (n, input_dim): (n_params, n_params).

        Mean block E_s[φφᵀ] ⊗ Σ⁻¹ (row-major M), covariance block as for a Gaussian.
        """
        phi = self.features(self._contexts(contexts, None))
        second_moment = phi.T @ phi / phi.shape[0]
        precision = cho_solve((self.cholesky, True), np.eye(self.theta_dim))
        n_mean = self.mean_weights.size
        fisher = np.zeros((self.n_params, self.n_params))
        fisher[:n_mean, :n_mean] = np.kron(second_moment, precision)
        fisher[n_mean:, n_mean:] = cov.covariance_fisher(self.cholesky, self.covariance_type)
        return fisher

    def natural_direction(self, gradient: np.ndarray, contexts: np.ndarray) -> np.ndarray:
        """F⁻¹ g using the Fisher's block structure.

        For the mean block (E_s[φφᵀ] ⊗ Σ⁻¹)⁻¹ vec(G) = vec(E_s[φφᵀ]⁺ G Σ), with a least-squares
        pseudo-inverse where fewer contexts than features leave E_s[φφᵀ] singular.
        """
        values = np.asarray(gradient, dtype=float)
        if values.shape != (self.n_params,):
            raise ShapeError(f"gradient must have shape ({self.n_params},), got {values.shape}")
        phi = self.features(self._contexts(contexts, None))
        second_moment = phi.T @ phi / phi.shape[0]
        n_mean = self.mean_weights.size
        mean_gradient = values[:n_mean].reshape(self.mean_weights.shape)
        mean_direction = np.linalg.lstsq(
            second_moment, mean_gradient @ self.covariance, rcond=1e-10
        )[0]
        cov_fisher = cov.covariance_fisher(self.cholesky, self.covariance_type)
        cov_direction = np.linalg.solve(cov_fisher, values[n_mean:])
        return np.concatenate([mean_direction.ravel(), cov_direction])

    def fit(
        self,
        theta: np.ndarray,
        weights: np.ndarray,
        contexts: np.ndarray,
        *,
        ridge: float = 1e-6,
        min_variance: float = 0.0,
    ) -> ContextualGaussianPolicy:
        """Weighted maximum likelihood: weighted ridge regression of θ − θ₀ on φ(s), then Σ.

        ridge: Tikhonov term added to ΦᵀWΦ, ≥ 0. min_variance: added to Σ's diagonal, ≥ 0.
        """
        samples = check_theta(theta, self.theta_dim)
        w = check_weights(weights, samples.shape[0])
        if not (math.isfinite(ridge) and ridge >= 0.0):
            raise InvalidParameterError(f"`ridge` must be finite and ≥ 0, got {ridge}")
        if not (math.isfinite(min_variance) and min_variance >= 0.0):
            raise InvalidParameterError(
                f"`min_variance` must be finite and ≥ 0, got {min_variance}"
            )
        w = w / w.sum()
        phi = self.features(self._contexts(contexts, samples.shape[0]))
        gram = (phi * w[:, None]).T @ phi + ridge * np.eye(phi.shape[1])
        weights_new = np.linalg.solve(gram, (phi * w[:, None]).T @ (samples - self.theta_offset))
        residuals = samples - self.theta_offset - phi @ weights_new
        if self.covariance_type == "diagonal":
            covariance = np.diag(w @ (residuals * residuals) + min_variance)
        else:
            covariance = (residuals * w[:, None]).T @ residuals
            covariance = 0.5 * (covariance + covariance.T) + min_variance * np.eye(self.theta_dim)
        return self._replace(weights_new, cov.cholesky_of(covariance, self.covariance_type))

    def kl(self, other: ContextualGaussianPolicy, contexts: np.ndarray) -> float:
        """E_s KL(π_self(·|s) ‖ π_other(·|s)) over contexts (n, input_dim), in nats."""
        if other.theta_dim != self.theta_dim:
            raise ShapeError(
                f"KL between policies of theta_dim {self.theta_dim} and {other.theta_dim}"
            )
        batch = self._contexts(contexts, None)
        ratio = np.linalg.solve(other.cholesky, self.cholesky)
        shift = cov.whiten(
            other.cholesky, other.mean(batch) - self.mean(batch), other.covariance_type
        )
        log_det = 2.0 * (
            np.log(np.diag(other.cholesky)).sum() - np.log(np.diag(self.cholesky)).sum()
        )
        mahalanobis = np.mean(np.sum(shift * shift, axis=1))
        return float(0.5 * (np.sum(ratio * ratio) + mahalanobis - self.theta_dim + log_det))

    def to_proto(self) -> birdie_pb2.Policy:
        """This policy as a ``birdie.Policy`` protobuf message."""
        from birdie.learning import policy_io

        return policy_io.policy_to_proto(self)

    @classmethod
    def from_proto(cls, message: birdie_pb2.Policy) -> ContextualGaussianPolicy:
        """The policy stored in a ``birdie.Policy`` message; raises PolicyFormatError if malformed."""
        from birdie.learning import policy_io

        return policy_io.policy_from_proto(message)

    def save(self, path: str | Path) -> Path:
        """Write to `path` (.json, .npz or .pb by suffix); returns the path."""
        from birdie.learning import policy_io

        return policy_io.save_policy(self, path)

    @classmethod
    def load(cls, path: str | Path) -> ContextualGaussianPolicy:
        """Read a policy written by `save` (.json, .npz or .pb)."""
        from birdie.learning import policy_io

        return policy_io.load_policy(path)

    def _replace(self, mean_weights: np.ndarray, cholesky: np.ndarray) -> ContextualGaussianPolicy:
        return ContextualGaussianPolicy(
            features=self.features,
            mean_weights=mean_weights,
            cholesky=cholesky,
            theta_offset=self.theta_offset,
            covariance_type=self.covariance_type,
            info=self.info,
        )

    def _contexts(self, contexts: np.ndarray, n: int | None) -> np.ndarray:
        values = np.asarray(contexts, dtype=float)
        if (
            values.ndim != 2
            or values.shape[1] != self.features.input_dim
            or (n is not None and values.shape[0] != n)
        ):
            rows = "n" if n is None else str(n)
            raise ShapeError(
                f"contexts must have shape ({rows}, {self.features.input_dim}), got {values.shape}"
            )
        return values

    def _deviations(self, theta: np.ndarray, contexts: np.ndarray) -> np.ndarray:
        samples = check_theta(theta, self.theta_dim)
        batch = self._contexts(contexts, samples.shape[0])
        return samples - self.mean(batch)

    def __repr__(self) -> str:
        return (
            f"ContextualGaussianPolicy(theta_dim={self.theta_dim}, features={self.features!r}, "
            f"covariance_type={self.covariance_type!r}, info={self.info!r})"
        )
