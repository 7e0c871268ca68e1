"""Tests of the normalized RBF basis over phase (birdie.control.basis)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from movement_primitives.promp import ProMP as ReferenceProMP

from birdie.control.basis import PHASE_TOLERANCE, RbfBasis, check_phases
from birdie.control.errors import BasisError, ControlError

PHASES = np.linspace(0.0, 1.0, 201)


def test_partition_of_unity() -> None:
    """The activations sum to 1 and their phase derivatives to 0 at every phase."""
    grid = RbfBasis(n_basis=12, width=0.07, margin=0.1).evaluate(PHASES)
    assert grid.values.shape == (PHASES.size, 12)
    assert grid.derivatives.shape == (PHASES.size, 12)
    np.testing.assert_allclose(grid.values.sum(axis=1), 1.0, atol=1e-14)
    np.testing.assert_allclose(grid.derivatives.sum(axis=1), 0.0, atol=1e-11)
    assert np.all(grid.values > 0.0)


@pytest.mark.parametrize("margin", [0.0, 0.2])
def test_derivative_matches_finite_differences(margin: float) -> None:
    """dφ/dz equals central finite differences of φ(z) to 1e-6 relative."""
    basis = RbfBasis(n_basis=10, width=0.06, margin=margin)
    step = 1e-6
    inner = PHASES[1:-1]
    forward = basis.evaluate(inner + step).values
    backward = basis.evaluate(inner - step).values
    numeric = (forward - backward) / (2.0 * step)
    analytic = basis.evaluate(inner).derivatives
    scale = np.abs(analytic).max()
    np.testing.assert_allclose(analytic, numeric, atol=1e-6 * scale)


def test_matches_movement_primitives_basis() -> None:
    """from_overlap reproduces movement_primitives' basis and its derivative to 1e-12."""
    n_basis = 10
    reference = ReferenceProMP(n_dims=1, n_weights_per_dim=n_basis)
    times = np.linspace(0.0, 1.0, 57)
    # The reference divides the caller's array in place: give it copies.
    ref_values = reference._rbfs_1d_sequence(times.copy()).T
    ref_derivatives = reference._rbfs_derivative_1d_sequence(times.copy()).T
    grid = RbfBasis.from_overlap(n_basis=n_basis, overlap=0.7).evaluate(times)
    np.testing.assert_allclose(grid.values, ref_values, rtol=0, atol=1e-12)
    np.testing.assert_allclose(grid.derivatives, ref_derivatives, rtol=0, atol=1e-10)


def test_at_phase_matches_grid() -> None:
    """The single-phase path gives the same values as the grid path."""
    basis = RbfBasis(n_basis=9, width=0.05, margin=0.05)
    grid = basis.evaluate(PHASES)
    for index in (0, 37, 100, 200):
        values, derivatives = basis.at_phase(float(PHASES[index]))
        np.testing.assert_allclose(values, grid.values[index], atol=1e-15)
        np.testing.assert_allclose(derivatives, grid.derivatives[index], atol=1e-12)


def test_centres_span_the_margin() -> None:
    """Centres are evenly spaced from −margin to 1 + margin."""
    centres = RbfBasis(n_basis=5, width=0.1, margin=0.25).centres
    np.testing.assert_allclose(centres, [-0.25, 0.125, 0.5, 0.875, 1.25])


def test_narrow_basis_stays_finite_between_centres() -> None:
    """A width far below the centre spacing does not underflow: midway it splits 50/50."""
    basis = RbfBasis(n_basis=3, width=0.005)
    values, derivatives = basis.at_phase(0.25)
    assert math.exp(-0.5 * (0.25 / 0.005) ** 2) == 0.0  # the naive formula would give 0/0
    np.testing.assert_allclose(values, [0.5, 0.5, 0.0], atol=1e-12)
    assert np.all(np.isfinite(derivatives))


def test_phase_tolerance_clips_round_off() -> None:
    """Phases a hair outside [0, 1] are clipped; the basis there equals the end value."""
    z = check_phases(np.array([-0.5 * PHASE_TOLERANCE, 1.0 + 0.5 * PHASE_TOLERANCE]))
    np.testing.assert_array_equal(z, [0.0, 1.0])


@pytest.mark.parametrize(
    ("phases", "message"),
    [
        (1.5, r"phase must be in \[0, 1\]"),
        (np.array([0.2, -0.1]), r"phase must be in \[0, 1\]"),
        (np.array([0.2, np.nan]), "finite"),
        (np.zeros((2, 2)), "1-D"),
        (np.array([]), "empty"),
    ],
)
def test_bad_phases_are_rejected(phases: object, message: str) -> None:
    """Phases outside [0, 1], non-finite, multi-dimensional or empty raise BasisError."""
    basis = RbfBasis(n_basis=4, width=0.1)
    with pytest.raises(BasisError, match=message):
        basis.evaluate(phases)
    if np.ndim(phases) == 0:
        with pytest.raises(BasisError, match=message):
            basis.at_phase(phases)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"n_basis": 1, "width": 0.1}, "`n_basis` must be ≥ 2"),
        ({"n_basis": 3.0, "width": 0.1}, "`n_basis` must be an integer"),
        ({"n_basis": 4, "width": 0.0}, "`width`"),
        ({"n_basis": 4, "width": float("nan")}, "`width`"),
        ({"n_basis": 4, "width": 0.1, "margin": -0.1}, "`margin`"),
    ],
)
def test_bad_configuration_is_rejected(kwargs: dict, message: str) -> None:
    """Invalid n_basis, width or margin raise a BasisError naming the field."""
    with pytest.raises(BasisError, match=message):
        RbfBasis(**kwargs)


def test_bad_overlap_is_rejected() -> None:
    """An overlap outside (0, 1) raises a BasisError, which is a ControlError."""
    with pytest.raises(ControlError, match="`overlap` must be in"):
        RbfBasis.from_overlap(n_basis=5, overlap=1.0)
