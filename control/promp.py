"""Joint-space probabilistic movement primitive (ProMP, Paraschos et al. 2013/2018).

Joint j follows q_j(z) = φ(z)ᵀ w_j over the phase z = t / T of a movement of duration T,
with the weights of all joints w = [w_0; …; w_{n_dof−1}] ∈ R^{n_dof·n_basis} (joint-major)
drawn from N(μ_w, Σ_w) with a full covariance across joints. Velocities use the chain rule
q̇_j = φ'(z)ᵀ w_j / T. This module holds the distribution (mean and covariance of the joint
state, sampling, time scaling, save/load) and learns it from demonstrations; conditioning
on position and velocity via-points is in ``birdie.control.promp_conditioning``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np

from birdie.control.basis import BasisValues, RbfBasis
from birdie.control.errors import PrompError
from birdie.control.promp_checks import check_duration, check_psd, finite_array
from birdie.control.promp_conditioning import LowRankUpdate, ViaPoint, condition_weights

_FORMAT_VERSION = 1


class Trajectory(NamedTuple):
    """Joint positions and velocities on a time grid.

    q: (..., n, n_dof) positions [rad]; qd: (..., n, n_dof) velocities [rad/s].
    """

    q: np.ndarray
    qd: np.ndarray


class StateDistribution(NamedTuple):
    """Marginal Gaussian of the joint state x = [q; q̇] at each point of a grid.

    phases: (n,) phases z.
    q_mean: (n, n_dof) [rad]; qd_mean: (n, n_dof) [rad/s].
    cov: (n, 2·n_dof, 2·n_dof) covariance of [q; q̇] (positions first) [rad², rad²/s, rad²/s²].
    """

    phases: np.ndarray
    q_mean: np.ndarray
    qd_mean: np.ndarray
    cov: np.ndarray


@dataclass(frozen=True, kw_only=True)
class LearnConfig:
    """Regularized maximum likelihood for learning a ProMP from demonstrations.

    ridge: λ ≥ 0 added to ΦᵀΦ in each demonstration's least-squares weight fit.
    prior_variance: σ₀² > 0 [rad²] of the isotropic prior weight covariance σ₀² I.
    prior_strength: κ ≥ 0, the prior's weight in pseudo-demonstrations:
        Σ_w = (Σ_i (w_i − μ_w)(w_i − μ_w)ᵀ + κ σ₀² I) / (M + κ) for M demonstrations.
    """

    ridge: float = 1e-8
    prior_variance: float = 1e-6
    prior_strength: float = 1.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.ridge) and self.ridge >= 0.0):
            raise PrompError(f"`ridge` must be finite and ≥ 0, got {self.ridge!r}")
        if not (math.isfinite(self.prior_variance) and self.prior_variance > 0.0):
            raise PrompError(
                f"`prior_variance` must be finite and > 0, got {self.prior_variance!r}"
            )
        if not (math.isfinite(self.prior_strength) and self.prior_strength >= 0.0):
            raise PrompError(
                f"`prior_strength` must be finite and ≥ 0, got {self.prior_strength!r}"
            )


class ProMP:
    """A Gaussian distribution over joint trajectories of a given duration.

    basis: the RBF basis over phase.
    n_dof: number of joints, ≥ 1.
    weight_mean: (n_dof·n_basis,) μ_w, joint-major.
    weight_cov: (n_dof·n_basis, n_dof·n_basis) symmetric positive semidefinite Σ_w.
    duration: movement duration T [s], > 0; the phase is z = t / T.
    """

    def __init__(
        self,
        *,
        basis: RbfBasis,
        n_dof: int,
        weight_mean: np.ndarray,
        weight_cov: np.ndarray,
        duration: float,
    ) -> None:
        if not isinstance(basis, RbfBasis):
            raise PrompError(f"`basis` must be an RbfBasis, got {type(basis).__name__}")
        if isinstance(n_dof, bool) or not isinstance(n_dof, int | np.integer) or n_dof < 1:
            raise PrompError(f"`n_dof` must be an integer ≥ 1, got {n_dof!r}")
        size = int(n_dof) * basis.n_basis
        mean = finite_array("weight_mean", weight_mean, (size,))
        cov = finite_array("weight_cov", weight_cov, (size, size))
        check_psd("weight_cov", cov)
        self._set(basis, int(n_dof), mean, 0.5 * (cov + cov.T), check_duration(duration))

    def _set(
        self,
        basis: RbfBasis,
        n_dof: int,
        mean: np.ndarray,
        cov: np.ndarray | LowRankUpdate,
        duration: float,
    ) -> None:
        """cov: Σ_w, or a LowRankUpdate Σ_w = Σ_prior − VᵀV formed on first use."""
        mean.setflags(write=False)
        self._basis, self._n_dof, self._mean, self._duration = basis, n_dof, mean, duration
        self._cov: np.ndarray | None = None
        self._cov_update: LowRankUpdate | None = None
        if isinstance(cov, LowRankUpdate):
            self._cov_update = cov
        else:
            cov.setflags(write=False)
            self._cov = cov

    def _derived(self, mean: np.ndarray, cov: np.ndarray | LowRankUpdate, duration: float) -> ProMP:
        """A ProMP of the same basis from already validated weights (skips the checks)."""
        promp = ProMP.__new__(ProMP)
        promp._set(self._basis, self._n_dof, mean, cov, duration)
        return promp

    def __repr__(self) -> str:
        return (
            f"ProMP(n_dof={self._n_dof}, n_basis={self._basis.n_basis},"
            f" duration={self._duration:.6g})"
        )

    @property
    def basis(self) -> RbfBasis:
        """The RBF basis over phase."""
        return self._basis

    @property
    def n_dof(self) -> int:
        """Number of joints."""
        return self._n_dof

    @property
    def duration(self) -> float:
        """Movement duration T [s]."""
        return self._duration

    @property
    def weight_mean(self) -> np.ndarray:
        """(n_dof·n_basis,) read-only μ_w."""
        return self._mean

    @property
    def weight_cov(self) -> np.ndarray:
        """(n_dof·n_basis, n_dof·n_basis) read-only Σ_w."""
        if self._cov is None:
            cov = self._cov_update.covariance()
            cov.setflags(write=False)
            self._cov, self._cov_update = cov, None
        return self._cov

    def with_duration(self, duration: float) -> ProMP:
        """The same shape in phase stretched to a movement of `duration` [s] (> 0)."""
        cov = self._cov if self._cov is not None else self._cov_update
        return self._derived(self._mean, cov, check_duration(duration))

    def phases(self, times: np.ndarray) -> np.ndarray:
        """Phases z = t / T of times (n,) [s] in [0, T]; raises PrompError outside."""
        t = np.atleast_1d(np.asarray(times, dtype=float))
        if t.ndim != 1 or not np.all(np.isfinite(t)):
            raise PrompError(f"`times` must be a finite 1-D array [s], got shape {t.shape}")
        low, high = float(t.min(initial=0.0)), float(t.max(initial=0.0))
        if low < 0.0 or high > self._duration * (1.0 + 1e-9):
            raise PrompError(
                f"`times` must lie in [0, duration={self._duration:.6g}] s,"
                f" got values in [{low:.6g}, {high:.6g}]"
            )
        return np.clip(t / self._duration, 0.0, 1.0)

    def grid(self, times: np.ndarray) -> BasisValues:
        """Basis values on a time grid (n,) [s], to reuse with trajectory_on / distribution_on."""
        return self._basis.evaluate(self.phases(times))

    def trajectory(self, times: np.ndarray) -> Trajectory:
        """Mean positions (n, n_dof) [rad] and velocities (n, n_dof) [rad/s] at times (n,) [s]."""
        return self.trajectory_on(self.grid(times))

    def trajectory_on(self, grid: BasisValues) -> Trajectory:
        """Mean trajectory on a precomputed basis grid (see `grid`)."""
        weights = self._mean.reshape(self._n_dof, -1).T.copy()  # contiguous: faster matmul
        q = grid.values @ weights
        weights *= 1.0 / self._duration
        return Trajectory(q=q, qd=grid.derivatives @ weights)

    def distribution(self, times: np.ndarray) -> StateDistribution:
        """Mean and covariance of [q; q̇] at times (n,) [s]."""
        return self.distribution_on(self.grid(times))

    def distribution_at_phase(self, phases: np.ndarray | float) -> StateDistribution:
        """Mean and covariance of [q; q̇] at phases (n,) in [0, 1]."""
        return self.distribution_on(self._basis.evaluate(phases))

    def distribution_on(self, grid: BasisValues) -> StateDistribution:
        """Mean and covariance of [q; q̇] on a precomputed basis grid."""
        mean = self.trajectory_on(grid)
        rows = np.stack([grid.values, grid.derivatives / self._duration], axis=1)
        cov4 = self.weight_cov.reshape(self._n_dof, self._basis.n_basis, self._n_dof, -1)
        left = np.tensordot(rows, cov4, axes=([2], [1]))  # (n, 2, i, j, c)
        cov = np.einsum("tsijc,tuc->tsiuj", left, rows, optimize=True)
        n = grid.values.shape[0]
        return StateDistribution(
            phases=grid.phases,
            q_mean=mean.q,
            qd_mean=mean.qd,
            cov=cov.reshape(n, 2 * self._n_dof, 2 * self._n_dof),
        )

    def condition(self, via_points: Sequence[ViaPoint]) -> ProMP:
        """The ProMP conditioned on via-points of position and/or velocity (one joint solve).

        With observations y = H w + ε, ε ~ N(0, R): K = Σ Hᵀ (H Σ Hᵀ + R)⁻¹,
        μ' = μ + K (y − H μ), Σ' = Σ − K H Σ (see ``birdie.control.promp_conditioning``).
        """
        mean, cov = condition_weights(
            self._mean, self.weight_cov, via_points, basis=self._basis, duration=self._duration
        )
        return self._derived(mean, cov, self._duration)

    def condition_hit(
        self,
        q_hit: np.ndarray,
        qd_hit: np.ndarray,
        hit_phase: float,
        duration: float,
        *,
        q_cov: np.ndarray | float = 0.0,
        qd_cov: np.ndarray | float = 0.0,
    ) -> ProMP:
        """The stroke of `duration` [s] that passes q_hit (n_dof,) [rad] with velocity
        qd_hit (n_dof,) [rad/s] at phase `hit_phase` (hit time hit_phase · duration)."""
        scaled = self.with_duration(duration)
        return scaled.condition(
            [ViaPoint(phase=hit_phase, q=q_hit, qd=qd_hit, q_cov=q_cov, qd_cov=qd_cov)]
        )

    def sample_weights(self, rng: np.random.Generator, n_samples: int) -> np.ndarray:
        """(n_samples, n_dof·n_basis) weight vectors drawn from N(μ_w, Σ_w)."""
        if not isinstance(rng, np.random.Generator):
            raise PrompError(f"`rng` must be a numpy.random.Generator, got {type(rng).__name__}")
        if isinstance(n_samples, bool) or not isinstance(n_samples, int) or n_samples < 1:
            raise PrompError(f"`n_samples` must be an integer ≥ 1, got {n_samples!r}")
        return rng.multivariate_normal(self._mean, self.weight_cov, size=n_samples, method="eigh")

    def sample_trajectories(
        self, times: np.ndarray, rng: np.random.Generator, n_samples: int
    ) -> Trajectory:
        """Sampled trajectories at times (n,) [s]: q, qd of shape (n_samples, n, n_dof)."""
        grid = self.grid(times)
        weights = self.sample_weights(rng, n_samples).reshape(n_samples, self._n_dof, -1)
        q = np.einsum("tb,sjb->stj", grid.values, weights)
        qd = np.einsum("tb,sjb->stj", grid.derivatives, weights) / self._duration
        return Trajectory(q=q, qd=qd)

    def save(self, path: str | Path) -> None:
        """Write the ProMP (basis, weights, duration) to `path` (npz format, name kept as is)."""
        with Path(path).open("wb") as handle:
            np.savez(
                handle,
                format_version=_FORMAT_VERSION,
                n_basis=self._basis.n_basis,
                width=self._basis.width,
                margin=self._basis.margin,
                n_dof=self._n_dof,
                duration=self._duration,
                weight_mean=self._mean,
                weight_cov=self.weight_cov,
            )

    @classmethod
    def load(cls, path: str | Path) -> ProMP:
        """Read a ProMP written by `save`; raises PrompError on a missing or malformed file."""
        keys = ("format_version", "n_basis", "width", "margin", "n_dof", "duration")
        try:
            with np.load(Path(path), allow_pickle=False) as data:
                fields = {key: data[key] for key in (*keys, "weight_mean", "weight_cov")}
        except (OSError, KeyError, ValueError) as error:
            raise PrompError(f"cannot read a ProMP from {path}: {error}") from error
        if int(fields["format_version"]) != _FORMAT_VERSION:
            raise PrompError(
                f"{path}: ProMP format_version {int(fields['format_version'])},"
                f" this code reads {_FORMAT_VERSION}"
            )
        basis = RbfBasis(
            n_basis=int(fields["n_basis"]),
            width=float(fields["width"]),
            margin=float(fields["margin"]),
        )
        return cls(
            basis=basis,
            n_dof=int(fields["n_dof"]),
            weight_mean=fields["weight_mean"],
            weight_cov=fields["weight_cov"],
            duration=float(fields["duration"]),
        )


def learn_promp(
    times: Sequence[np.ndarray],
    positions: Sequence[np.ndarray],
    *,
    basis: RbfBasis,
    config: LearnConfig | None = None,
) -> ProMP:
    """Learn a ProMP from demonstrations by ridge fits and a regularized ML Gaussian.

    times: per demonstration, (n_i,) strictly increasing times [s]; phase z = (t − t₀)/(t_end − t₀).
    positions: per demonstration, (n_i, n_dof) joint positions [rad].
    The duration is the mean demonstration duration.
    """
    config = config or LearnConfig()
    if len(times) != len(positions) or len(times) == 0:
        raise PrompError(
            f"need ≥ 1 demonstration and as many time arrays as position arrays,"
            f" got {len(times)} and {len(positions)}"
        )
    first = np.asarray(positions[0])
    if first.ndim != 2:
        raise PrompError(f"positions[0] must have shape (n, n_dof), got {first.shape}")
    n_dof = first.shape[1]
    weights, durations = [], []
    for index, (t_raw, q_raw) in enumerate(zip(times, positions, strict=True)):
        t = finite_array(f"times[{index}]", t_raw, (None,))
        if t.size < 2 or np.any(np.diff(t) <= 0.0):
            raise PrompError(f"times[{index}] must hold ≥ 2 strictly increasing times [s]")
        q = finite_array(f"positions[{index}]", q_raw, (t.size, n_dof))
        phi = basis.evaluate((t - t[0]) / (t[-1] - t[0])).values
        normal = phi.T @ phi + config.ridge * np.eye(basis.n_basis)
        weights.append(np.linalg.solve(normal, phi.T @ q).T.ravel())
        durations.append(t[-1] - t[0])
    stacked = np.array(weights)
    mean = stacked.mean(axis=0)
    centred = stacked - mean
    scatter = centred.T @ centred + config.prior_strength * config.prior_variance * np.eye(
        mean.size
    )
    cov = scatter / (len(weights) + config.prior_strength)
    return ProMP(
        basis=basis,
        n_dof=n_dof,
        weight_mean=mean,
        weight_cov=cov,
        duration=float(np.mean(durations)),
    )
