"""Conditioning ProMP weights on via-points of joint position and/or velocity.

Joint j follows q_j(z) = φ(z)ᵀ w_j and q̇_j = φ'(z)ᵀ w_j / T over the phase z = t / T of a
movement of duration T, with the joint-major weights w ~ N(μ, Σ). A via-point observes the
positions and/or velocities at one phase, y = H w + ε with ε ~ N(0, R): per joint, a
position contributes the row φ(z)ᵀ and a velocity the row φ'(z)ᵀ / T. All observations are
conditioned on at once (one joint solve):

    K = Σ Hᵀ (H Σ Hᵀ + R)⁻¹,   μ' = μ + K (y − H μ),   Σ' = Σ − K H Σ.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy.linalg import lapack

from birdie.control.basis import RbfBasis, check_phases
from birdie.control.errors import PrompError
from birdie.control.promp_checks import check_psd, finite_array


@dataclass(frozen=True, kw_only=True, eq=False)
class ViaPoint:
    """An observation of the joint state at one phase, to condition a ProMP on.

    phase: z in [0, 1].
    q: (n_dof,) positions [rad] or None; qd: (n_dof,) velocities [rad/s] or None
        (at least one of the two).
    q_cov, qd_cov: observation noise, a variance (scalar, isotropic) or an (n_dof, n_dof)
        positive semidefinite covariance [rad², rad²/s²]; 0 makes the via-point exact.
    """

    phase: float
    q: np.ndarray | None = None
    qd: np.ndarray | None = None
    q_cov: np.ndarray | float = 0.0
    qd_cov: np.ndarray | float = 0.0

    def __post_init__(self) -> None:
        if self.q is None and self.qd is None:
            raise PrompError("a ViaPoint needs `q`, `qd` or both; got neither")
        phase = self.phase
        # The common case checked here: check_phases would build an array only to drop it.
        if not (
            isinstance(phase, (float, int)) and not isinstance(phase, bool) and 0.0 <= phase <= 1.0
        ):
            check_phases(phase)


class LowRankUpdate(NamedTuple):
    """The conditioned covariance Σ' = Σ − VᵀV, kept factored until it is needed.

    prior_cov: (size, size) Σ; whitened: (m·n_dof, size) V = L⁻¹ H Σ with L Lᵀ = H Σ Hᵀ + R.
    """

    prior_cov: np.ndarray
    whitened: np.ndarray

    def covariance(self) -> np.ndarray:
        """(size, size) Σ − VᵀV (exactly symmetric)."""
        return self.prior_cov - self.whitened.T @ self.whitened


class ConditionedWeights(NamedTuple):
    """The weight distribution after conditioning.

    mean: (size,) μ'; cov: (size, size) Σ', or its LowRankUpdate form.
    """

    mean: np.ndarray
    cov: np.ndarray | LowRankUpdate


def condition_weights(
    mean: np.ndarray,
    cov: np.ndarray,
    via_points: Sequence[ViaPoint],
    *,
    basis: RbfBasis,
    duration: float,
) -> ConditionedWeights:
    """Condition the weights N(mean (size,), cov (size, size)) of a ProMP over `basis` and
    a movement of `duration` [s] on `via_points` (size = n_dof·n_basis); raises PrompError
    naming a bad via-point or field.

    H = kron(I_{n_dof}, rows) is never formed: observation j·m + k (joint j, observation
    k) reads the joint-j block of w, so Σ Hᵀ and H Σ Hᵀ are products with `rows` alone.
    H Σ Hᵀ + R is factored by Cholesky; when it is singular (zero noise on a direction the
    prior already fixes) a pseudo-inverse is used.
    """
    n_basis = basis.n_basis
    n_dof = mean.size // n_basis
    rows, targets, noises = _observations(via_points, basis, n_dof, duration)
    m, size = rows.shape[0], cov.shape[0]
    cross = (cov.reshape(size * n_dof, n_basis) @ rows.T).reshape(size, n_dof * m)
    innovation_cov = (rows @ cross.reshape(n_dof, n_basis, n_dof * m)).reshape(n_dof * m, -1)
    for k, block in enumerate(noises):
        if block is not None:
            innovation_cov[k::m, k::m] += block
    residual = targets.T.ravel() - (mean.reshape(n_dof, n_basis) @ rows.T).ravel()
    chol, info = lapack.dpotrf(innovation_cov, lower=1, clean=1)
    if info == 0:
        # With V = L⁻¹ H Σ: μ' = μ + Vᵀ L⁻¹ (y − H μ) and Σ' = Σ − VᵀV (exactly symmetric,
        # formed when first needed: a stroke only streams the mean).
        chol_inv, _ = lapack.dtrtri(chol, lower=1)
        whitened = chol_inv @ cross.T
        return ConditionedWeights(
            mean + (chol_inv @ residual) @ whitened, LowRankUpdate(cov, whitened)
        )
    gain_t = np.linalg.pinv(innovation_cov, hermitian=True) @ cross.T
    conditioned = cov - cross @ gain_t
    return ConditionedWeights(mean + residual @ gain_t, 0.5 * (conditioned + conditioned.T))


def _observations(
    via_points: Sequence[ViaPoint], basis: RbfBasis, n_dof: int, duration: float
) -> tuple[np.ndarray, np.ndarray, list[np.ndarray | None]]:
    """The m observed joint vectors of `via_points`: rows (m, n_basis), φ(z)ᵀ for a position
    and φ'(z)ᵀ / T for a velocity; targets (m, n_dof) [rad or rad/s]; noises, per observation
    an (n_dof, n_dof) covariance or None for an exact one."""
    if len(via_points) == 0:
        raise PrompError("`via_points` must hold at least one ViaPoint")
    rows, targets, noises = [], [], []
    for index, point in enumerate(via_points):
        if not isinstance(point, ViaPoint):
            raise PrompError(f"via_points[{index}] must be a ViaPoint, got {type(point).__name__}")
        values, derivatives = basis.at_phase(point.phase)
        if point.q is not None:
            rows.append(values)
            targets.append(point.q)
            noises.append(_noise(index, "q_cov", point.q_cov, n_dof))
        if point.qd is not None:
            rows.append(derivatives / duration)
            targets.append(point.qd)
            noises.append(_noise(index, "qd_cov", point.qd_cov, n_dof))
    return np.array(rows), _stack_targets(via_points, targets, n_dof), noises


def _stack_targets(
    via_points: Sequence[ViaPoint], targets: Sequence[np.ndarray], n_dof: int
) -> np.ndarray:
    """The observed joint vectors `targets` of `via_points` stacked to (m, n_dof); raises
    PrompError naming a bad one."""
    try:
        stacked = np.array(targets, dtype=float)
    except (TypeError, ValueError):
        stacked = np.empty(0)
    # A finite sum means every entry is finite; otherwise look for the culprit. (The few
    # entries are summed as Python floats: a third of the time of a NumPy reduction.)
    if stacked.shape != (len(targets), n_dof) or not math.isfinite(sum(stacked.ravel().tolist())):
        for index, point in enumerate(via_points):
            for field, target in (("q", point.q), ("qd", point.qd)):
                if target is not None:
                    finite_array(f"via_points[{index}].{field}", target, (n_dof,))
    return stacked


def _noise(index: int, field: str, value: np.ndarray | float, n_dof: int) -> np.ndarray | None:
    """via_points[index].field as an (n_dof, n_dof) covariance; None for zero noise."""
    if isinstance(value, (float, int)) and not isinstance(value, bool) and value == 0.0:
        return None
    name = f"via_points[{index}].{field}"
    array = np.asarray(value, dtype=float)
    if array.ndim == 0:
        variance = float(array)
        if not (math.isfinite(variance) and variance >= 0.0):
            raise PrompError(f"`{name}` as a variance must be finite and ≥ 0, got {value!r}")
        return variance * np.eye(n_dof) if variance > 0.0 else None
    matrix = finite_array(name, array, (n_dof, n_dof))
    check_psd(name, matrix)
    return 0.5 * (matrix + matrix.T)
