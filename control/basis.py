"""Normalized Gaussian radial basis functions over the movement phase z ∈ [0, 1].

A ProMP writes each joint as y(z) = φ(z)ᵀ w with φ_b(z) = g_b(z) / Σ_k g_k(z),
g_b(z) = exp(−(z − c_b)² / (2 σ²)). The phase is z = t / T for a movement of duration T,
so time derivatives follow the chain rule dy/dt = φ'(z)ᵀ w / T; this module only
works in phase and leaves 1/T to the ProMP.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import NamedTuple

import numpy as np

from birdie.control.errors import BasisError

#: Phases may exceed [0, 1] by this much (floating-point round-off in t / T) and are clipped.
PHASE_TOLERANCE = 1e-9


class BasisValues(NamedTuple):
    """The basis and its phase derivative on a grid of phases.

    phases: (n,) phases z in [0, 1].
    values: (n, n_basis) normalized activations φ(z); each row sums to 1.
    derivatives: (n, n_basis) dφ/dz [1/phase]; each row sums to 0.
    """

    phases: np.ndarray
    values: np.ndarray
    derivatives: np.ndarray


@dataclass(frozen=True, kw_only=True)
class RbfBasis:
    """Normalized RBF basis with centres evenly spaced over [−margin, 1 + margin].

    n_basis: number of basis functions per joint, ≥ 2.
    width: standard deviation σ of each Gaussian in phase units, > 0.
    margin: how far the first and last centres lie outside [0, 1] in phase units, ≥ 0
        (a margin keeps the basis from flattening at the ends of the movement).
    """

    n_basis: int
    width: float
    margin: float = 0.0

    def __post_init__(self) -> None:
        if isinstance(self.n_basis, bool) or not isinstance(self.n_basis, int | np.integer):
            raise BasisError(f"`n_basis` must be an integer ≥ 2, got {self.n_basis!r}")
        if self.n_basis < 2:
            raise BasisError(f"`n_basis` must be ≥ 2, got {self.n_basis}")
        if not (math.isfinite(self.width) and self.width > 0.0):
            raise BasisError(f"`width` must be a finite phase width > 0, got {self.width!r}")
        if not (math.isfinite(self.margin) and self.margin >= 0.0):
            raise BasisError(f"`margin` must be finite and ≥ 0, got {self.margin!r}")

    @classmethod
    def from_overlap(cls, *, n_basis: int, overlap: float = 0.7, margin: float = 0.0) -> RbfBasis:
        """The basis of ``movement_primitives.promp.ProMP``: σ² = −1 / (8 n_basis² ln overlap).

        overlap: in (0, 1); how much neighbouring Gaussians overlap (0.7 in that library).
        """
        if not (0.0 < overlap < 1.0):
            raise BasisError(f"`overlap` must be in (0, 1), got {overlap!r}")
        variance = -1.0 / (8.0 * n_basis**2 * math.log(overlap))
        return cls(n_basis=n_basis, width=math.sqrt(variance), margin=margin)

    @cached_property
    def centres(self) -> np.ndarray:
        """(n_basis,) read-only centres c_b in phase units."""
        centres = np.linspace(-self.margin, 1.0 + self.margin, self.n_basis)
        centres.setflags(write=False)
        return centres

    def evaluate(self, phases: np.ndarray | float) -> BasisValues:
        """φ(z) and dφ/dz at each phase.

        phases: scalar or (n,) phases in [0, 1] (values within PHASE_TOLERANCE outside are
            clipped); anything else raises BasisError.
        """
        z = check_phases(phases)
        values, derivatives = self._activations(z - self.centres[:, None])
        return BasisValues(
            phases=z,
            values=np.ascontiguousarray(values.T),
            derivatives=np.ascontiguousarray(derivatives.T),
        )

    def at_phase(self, phase: float) -> tuple[np.ndarray, np.ndarray]:
        """φ(z) (n_basis,) and dφ/dz (n_basis,) at one phase z in [0, 1]."""
        if not (
            isinstance(phase, float | int) and not isinstance(phase, bool) and 0.0 <= phase <= 1.0
        ):
            phase = float(check_phases(phase)[0])
        return self._activations(phase - self.centres)

    def _activations(self, offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """φ and dφ/dz from offsets z − c_b of shape (n_basis,) or (n_basis, n), basis first
        (so the sums over the basis run along contiguous rows)."""
        inv_var = 1.0 / (self.width * self.width)
        # Exponents shifted by their maximum: the normalization cancels the shift,
        # so the basis stays finite even far from every centre.
        values = (-0.5 * inv_var) * (offsets * offsets)
        values -= values.max(axis=0)
        np.exp(values, out=values)
        values *= 1.0 / values.sum(axis=0)
        # d/dz of g_b / Σg = φ_b (a_b − Σ_k φ_k a_k) with a_b = g'_b / g_b = −(z − c_b) / σ².
        derivatives = offsets * (-inv_var)
        if offsets.ndim == 1:
            derivatives -= values @ derivatives
        else:
            derivatives -= np.sum(values * derivatives, axis=0)
        derivatives *= values
        return values, derivatives


def check_phases(phases: np.ndarray | float) -> np.ndarray:
    """Phases as a float (n,) array in [0, 1]; raises BasisError naming the bad values.

    phases: scalar or (n,) array; values within PHASE_TOLERANCE outside [0, 1] are clipped.
    """
    if isinstance(phases, float | int) and not isinstance(phases, bool) and 0.0 <= phases <= 1.0:
        return np.array([float(phases)])
    z = np.atleast_1d(np.asarray(phases, dtype=float))
    if z.ndim != 1:
        raise BasisError(f"phases must be a scalar or a 1-D array, got shape {z.shape}")
    if z.size == 0:
        raise BasisError("phases must not be empty")
    if not np.all(np.isfinite(z)):
        raise BasisError("phases must be finite, got NaN or infinity")
    low, high = float(z.min()), float(z.max())
    if low < -PHASE_TOLERANCE or high > 1.0 + PHASE_TOLERANCE:
        raise BasisError(f"phase must be in [0, 1], got values in [{low:.6g}, {high:.6g}]")
    return np.clip(z, 0.0, 1.0)
