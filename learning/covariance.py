"""Covariance parameterizations shared by the Gaussian search distributions.

A covariance Σ = L Lᵀ is held by its lower-triangular Cholesky factor L with a positive
diagonal. Its free parameters are, in this order,

- "diagonal": log L_aa for a = 0..d−1 (L = diag(σ); the covariant parameterization
  σ = exp(ω) of Wierstra et al. that the paper uses), d numbers;
- "full": the entries of L below and on the diagonal in row-major order
  (``numpy.tril_indices``), with the diagonal ones stored as log L_aa, d(d+1)/2 numbers.

The log keeps every parameter vector a valid (positive-definite) covariance.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from scipy.linalg import cho_solve, solve_triangular

from birdie.learning.errors import InvalidParameterError, NotPositiveDefiniteError, ShapeError

CovarianceType = Literal["diagonal", "full"]
COVARIANCE_TYPES: tuple[str, ...] = ("diagonal", "full")


def check_covariance_type(covariance_type: str) -> str:
    """Return `covariance_type` after checking it is "diagonal" or "full"."""
    if covariance_type not in COVARIANCE_TYPES:
        raise InvalidParameterError(
            f"`covariance_type` must be one of {COVARIANCE_TYPES}, got {covariance_type!r}"
        )
    return covariance_type


def check_cholesky(cholesky: np.ndarray, dim: int, covariance_type: str) -> np.ndarray:
    """Return a copy of a Cholesky factor (dim, dim) after checking it is valid.

    It must be finite, lower triangular (diagonal for "diagonal") with a positive diagonal.
    """
    factor = np.array(cholesky, dtype=float)
    if factor.shape != (dim, dim):
        raise ShapeError(f"Cholesky factor must have shape ({dim}, {dim}), got {factor.shape}")
    if not np.isfinite(factor).all():
        raise NotPositiveDefiniteError("Cholesky factor has non-finite entries")
    off = factor - np.diag(np.diag(factor))
    allowed = np.zeros_like(factor) if covariance_type == "diagonal" else np.tril(off)
    if np.any(off != allowed):
        shape = "diagonal" if covariance_type == "diagonal" else "lower triangular"
        raise NotPositiveDefiniteError(f"Cholesky factor must be {shape}")
    diagonal = np.diag(factor)
    if np.any(diagonal <= 0.0):
        raise NotPositiveDefiniteError(
            f"Cholesky factor must have a positive diagonal, got min {diagonal.min():.3g}; "
            "the covariance would not be positive definite"
        )
    return factor


def cholesky_of(covariance: np.ndarray, covariance_type: str) -> np.ndarray:
    """The Cholesky factor of a symmetric positive-definite covariance (d, d).

    For "diagonal" only the diagonal of `covariance` is used (it must be a diagonal matrix).
    Raises NotPositiveDefiniteError otherwise.
    """
    cov = np.asarray(covariance, dtype=float)
    if cov.ndim != 2 or cov.shape[0] != cov.shape[1]:
        raise ShapeError(f"covariance must be a square matrix, got shape {cov.shape}")
    if not np.isfinite(cov).all() or not np.allclose(cov, cov.T, rtol=1e-10, atol=1e-12):
        raise NotPositiveDefiniteError("covariance must be finite and symmetric")
    if covariance_type == "diagonal":
        if np.any(cov != np.diag(np.diag(cov))):
            raise NotPositiveDefiniteError(
                "a diagonal covariance must have zero off-diagonal entries"
            )
        variances = np.diag(cov)
        if np.any(variances <= 0.0):
            raise NotPositiveDefiniteError(
                f"covariance must be positive definite; smallest variance {variances.min():.3g}"
            )
        return np.diag(np.sqrt(variances))
    try:
        return np.linalg.cholesky(cov)
    except np.linalg.LinAlgError as exc:
        smallest = float(np.linalg.eigvalsh(cov).min())
        raise NotPositiveDefiniteError(
            f"covariance must be positive definite; smallest eigenvalue {smallest:.3g}"
        ) from exc


def n_covariance_params(dim: int, covariance_type: str) -> int:
    """Number of free covariance parameters for dimension `dim`."""
    return dim if covariance_type == "diagonal" else dim * (dim + 1) // 2


def params_of(cholesky: np.ndarray, covariance_type: str) -> np.ndarray:
    """The free parameters (see the module docstring) of a Cholesky factor."""
    if covariance_type == "diagonal":
        return np.log(np.diag(cholesky))
    rows, cols = np.tril_indices(cholesky.shape[0])
    values = cholesky[rows, cols].copy()
    on_diagonal = rows == cols
    values[on_diagonal] = np.log(values[on_diagonal])
    return values


def cholesky_from(params: np.ndarray, dim: int, covariance_type: str) -> np.ndarray:
    """The Cholesky factor (dim, dim) given by free parameters (inverse of `params_of`)."""
    values = np.asarray(params, dtype=float)
    expected = n_covariance_params(dim, covariance_type)
    if values.shape != (expected,):
        raise ShapeError(f"covariance parameters must have shape ({expected},), got {values.shape}")
    if covariance_type == "diagonal":
        return np.diag(np.exp(values))
    rows, cols = np.tril_indices(dim)
    factor = np.zeros((dim, dim))
    factor[rows, cols] = np.where(rows == cols, np.exp(values), values)
    return factor


def whiten(
    cholesky: np.ndarray, deviations: np.ndarray, covariance_type: str = "full"
) -> np.ndarray:
    """z = L⁻¹ (θ − μ) for deviations (n, d); returns (n, d)."""
    if covariance_type == "diagonal":
        return deviations / np.diag(cholesky)
    return solve_triangular(cholesky, deviations.T, lower=True).T


def precision_times(
    cholesky: np.ndarray, deviations: np.ndarray, covariance_type: str = "full"
) -> np.ndarray:
    """Σ⁻¹ (θ − μ) for deviations (n, d) and Σ = L Lᵀ; returns (n, d)."""
    if covariance_type == "diagonal":
        return deviations / np.diag(cholesky) ** 2
    return cho_solve((cholesky, True), deviations.T).T


def covariance_score(cholesky: np.ndarray, white: np.ndarray, covariance_type: str) -> np.ndarray:
    """∂ log N(θ | μ, L Lᵀ) / ∂(covariance parameters), shape (n, P), from z = L⁻¹(θ − μ).

    With respect to L the gradient is tril(L⁻ᵀ z zᵀ) − diag(1 / L_aa); the log-diagonal
    parameters multiply its diagonal by L_aa, giving z_a (L⁻ᵀ z)_a L_aa − 1.
    """
    if covariance_type == "diagonal":
        return white * white - 1.0
    lifted = solve_triangular(cholesky, white.T, lower=True, trans="T").T
    rows, cols = np.tril_indices(cholesky.shape[0])
    score = lifted[:, rows] * white[:, cols]
    on_diagonal = rows == cols
    diagonal = np.diag(cholesky)[rows[on_diagonal]]
    score[:, on_diagonal] = score[:, on_diagonal] * diagonal - 1.0
    return score


def covariance_fisher(cholesky: np.ndarray, covariance_type: str) -> np.ndarray:
    """Fisher information of the covariance parameters, (P, P), in closed form.

    F_pq = ½ tr(Σ⁻¹ ∂_pΣ Σ⁻¹ ∂_qΣ); for "diagonal" this is 2·I.
    """
    dim = cholesky.shape[0]
    if covariance_type == "diagonal":
        return 2.0 * np.eye(dim)
    rows, cols = np.tril_indices(dim)
    n_params = rows.size
    basis = np.zeros((n_params, dim, dim))
    basis[np.arange(n_params), rows, cols] = 1.0
    basis[rows == cols] *= np.diag(cholesky)[rows[rows == cols]][:, None, None]
    derivative = basis @ cholesky.T
    derivative = derivative + np.swapaxes(derivative, 1, 2)
    precision = np.linalg.inv(cholesky @ cholesky.T)
    scaled = precision @ derivative
    return 0.5 * np.einsum("pab,qba->pq", scaled, scaled)
