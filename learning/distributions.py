"""A Gaussian search distribution N(θ | μ, L Lᵀ) over policy parameters θ.

Its parameter vector ω is [μ (d), covariance parameters (see ``birdie.learning.covariance``)],
so a "diagonal" Gaussian is ω = (μ, log σ) — the paper's covariant parameterization.
Instances are immutable: updates return a new distribution.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.linalg import cho_solve

from birdie.learning import covariance as cov
from birdie.learning.errors import InvalidParameterError, ShapeError


def check_theta(theta: np.ndarray, dim: int) -> np.ndarray:
    """Return θ samples as a float array (n, dim); raise ShapeError naming the shapes otherwise."""
    values = np.asarray(theta, dtype=float)
    if values.ndim != 2 or values.shape[1] != dim:
        raise ShapeError(f"theta must have shape (n, {dim}), got {values.shape}")
    return values


def check_weights(weights: np.ndarray, n: int) -> np.ndarray:
    """Return non-negative sample weights (n,) with a positive sum."""
    values = np.asarray(weights, dtype=float)
    if values.shape != (n,):
        raise ShapeError(f"weights must have shape ({n},) to match theta, got {values.shape}")
    if not np.isfinite(values).all() or np.any(values < 0.0) or values.sum() <= 0.0:
        raise InvalidParameterError("weights must be finite, non-negative and not all zero")
    return values


class Gaussian:
    """N(θ | mean, cholesky·choleskyᵀ) with a "diagonal" or "full" covariance.

    mean: (d,) mean μ. cholesky: (d, d) lower-triangular factor L with positive diagonal
    (diagonal for "diagonal").
    """

    def __init__(
        self, *, mean: np.ndarray, cholesky: np.ndarray, covariance_type: str = "diagonal"
    ) -> None:
        self.covariance_type = cov.check_covariance_type(covariance_type)
        self.mean = np.array(mean, dtype=float)
        if self.mean.ndim != 1 or self.mean.size == 0 or not np.isfinite(self.mean).all():
            raise ShapeError(
                f"mean must be a finite non-empty vector (d,), got shape {self.mean.shape}"
            )
        self.cholesky = cov.check_cholesky(cholesky, self.mean.size, self.covariance_type)
        self.mean.flags.writeable = False
        self.cholesky.flags.writeable = False

    @classmethod
    def isotropic(cls, mean: np.ndarray, std: float, covariance_type: str = "diagonal") -> Gaussian:
        """N(mean, std²·I); std: standard deviation in θ units, > 0."""
        if not (math.isfinite(std) and std > 0.0):
            raise InvalidParameterError(f"`std` must be finite and > 0, got {std!r}")
        mean = np.asarray(mean, dtype=float)
        return cls(mean=mean, cholesky=std * np.eye(mean.size), covariance_type=covariance_type)

    @classmethod
    def from_covariance(
        cls, mean: np.ndarray, covariance: np.ndarray, covariance_type: str = "full"
    ) -> Gaussian:
        """N(mean, covariance); raises NotPositiveDefiniteError for a non-PD covariance."""
        cov.check_covariance_type(covariance_type)
        return cls(
            mean=mean,
            cholesky=cov.cholesky_of(covariance, covariance_type),
            covariance_type=covariance_type,
        )

    @property
    def dim(self) -> int:
        """Dimension d of θ."""
        return self.mean.size

    @property
    def covariance(self) -> np.ndarray:
        """Σ = L Lᵀ, (d, d)."""
        return self.cholesky @ self.cholesky.T

    @property
    def n_params(self) -> int:
        """Length of the parameter vector ω."""
        return self.dim + cov.n_covariance_params(self.dim, self.covariance_type)

    def params(self) -> np.ndarray:
        """ω = [μ, covariance parameters], (n_params,)."""
        return np.concatenate([self.mean, cov.params_of(self.cholesky, self.covariance_type)])

    def with_params(self, params: np.ndarray) -> Gaussian:
        """The Gaussian of the same kind with parameter vector ω (n_params,)."""
        values = np.asarray(params, dtype=float)
        if values.shape != (self.n_params,):
            raise ShapeError(f"params must have shape ({self.n_params},), got {values.shape}")
        factor = cov.cholesky_from(values[self.dim :], self.dim, self.covariance_type)
        return Gaussian(
            mean=values[: self.dim], cholesky=factor, covariance_type=self.covariance_type
        )

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """n samples θ ~ N(μ, Σ), (n, d)."""
        noise = rng.standard_normal((n, self.dim))
        if self.covariance_type == "diagonal":
            return self.mean + noise * np.diag(self.cholesky)
        return self.mean + noise @ self.cholesky.T

    def log_prob(self, theta: np.ndarray) -> np.ndarray:
        """log N(θ_i | μ, Σ) for θ (n, d); returns (n,)."""
        deviations = check_theta(theta, self.dim) - self.mean
        white = cov.whiten(self.cholesky, deviations, self.covariance_type)
        log_det = 2.0 * np.log(np.diag(self.cholesky)).sum()
        return -0.5 * (np.sum(white * white, axis=1) + log_det + self.dim * math.log(2 * math.pi))

    def score(self, theta: np.ndarray) -> np.ndarray:
        """∇_ω log N(θ_i | ω) for θ (n, d); returns (n, n_params)."""
        deviations = check_theta(theta, self.dim) - self.mean
        white = cov.whiten(self.cholesky, deviations, self.covariance_type)
        score = np.empty((deviations.shape[0], self.n_params))
        score[:, : self.dim] = cov.precision_times(self.cholesky, deviations, self.covariance_type)
        score[:, self.dim :] = cov.covariance_score(self.cholesky, white, self.covariance_type)
        return score

    def fisher(self) -> np.ndarray:
        """Fisher information E[score scoreᵀ] in closed form, (n_params, n_params).

        Block diagonal: Σ⁻¹ for the mean, ``covariance.covariance_fisher`` for the rest.
        """
        fisher = np.zeros((self.n_params, self.n_params))
        fisher[: self.dim, : self.dim] = cho_solve((self.cholesky, True), np.eye(self.dim))
        fisher[self.dim :, self.dim :] = cov.covariance_fisher(self.cholesky, self.covariance_type)
        return fisher

    def natural_direction(self, gradient: np.ndarray) -> np.ndarray:
        """F⁻¹ g for a gradient g with respect to ω (n_params,)."""
        if self.covariance_type == "diagonal":
            variances = np.diag(self.cholesky) ** 2
            return np.concatenate([variances * gradient[: self.dim], gradient[self.dim :] / 2.0])
        return np.linalg.solve(self.fisher(), gradient)

    def fit(self, theta: np.ndarray, weights: np.ndarray, *, min_variance: float = 0.0) -> Gaussian:
        """Weighted maximum-likelihood Gaussian of the same kind (the M-projection).

        theta: (n, d) samples. weights: (n,) non-negative weights.
        min_variance: added to the fitted variances [θ units²], ≥ 0, to keep them positive
        when few samples carry the weight.
        """
        samples = check_theta(theta, self.dim)
        w = check_weights(weights, samples.shape[0])
        if not (math.isfinite(min_variance) and min_variance >= 0.0):
            raise InvalidParameterError(
                f"`min_variance` must be finite and ≥ 0, got {min_variance}"
            )
        w = w / w.sum()
        mean = w @ samples
        deviations = samples - mean
        if self.covariance_type == "diagonal":
            covariance = np.diag(w @ (deviations * deviations) + min_variance)
        else:
            covariance = (deviations * w[:, None]).T @ deviations
            covariance = 0.5 * (covariance + covariance.T) + min_variance * np.eye(self.dim)
        return Gaussian.from_covariance(mean, covariance, self.covariance_type)

    def kl(self, other: Gaussian) -> float:
        """KL(self ‖ other) in nats, in closed form."""
        if other.dim != self.dim:
            raise ShapeError(f"KL between Gaussians of dimension {self.dim} and {other.dim}")
        if self.covariance_type == other.covariance_type == "diagonal":
            other_std = np.diag(other.cholesky)
            ratio = np.diag(self.cholesky) / other_std
            shift = (other.mean - self.mean) / other_std
        else:
            ratio = np.linalg.solve(other.cholesky, self.cholesky)
            shift = np.linalg.solve(other.cholesky, other.mean - self.mean)
        log_det = 2.0 * (
            np.log(np.diag(other.cholesky)).sum() - np.log(np.diag(self.cholesky)).sum()
        )
        return float(0.5 * (np.sum(ratio * ratio) + shift @ shift - self.dim + log_det))

    def entropy(self) -> float:
        """Differential entropy in nats."""
        return float(
            0.5 * self.dim * (1.0 + math.log(2 * math.pi)) + np.log(np.diag(self.cholesky)).sum()
        )

    def __repr__(self) -> str:
        return f"Gaussian(dim={self.dim}, covariance_type={self.covariance_type!r})"
