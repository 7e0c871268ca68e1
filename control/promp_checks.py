"""Argument checks shared by the ProMP modules, raising PrompError with the allowed values.

A duration in seconds, finite float arrays of a required shape, and symmetric positive
semidefinite covariances (weights, via-point noise).
"""

from __future__ import annotations

import math

import numpy as np

from birdie.control.errors import NotPositiveDefiniteError, PrompError


def check_duration(duration: float) -> float:
    """`duration` [s] as a float; raises PrompError unless it is finite and > 0."""
    if not (isinstance(duration, int | float | np.floating) and math.isfinite(duration)):
        raise PrompError(f"`duration` must be a finite number of seconds > 0, got {duration!r}")
    if duration <= 0.0:
        raise PrompError(f"`duration` must be > 0 s, got {duration!r}")
    return float(duration)


def finite_array(name: str, value: np.ndarray, shape: tuple[int | None, ...]) -> np.ndarray:
    """A float copy of `value` with the given shape (None: any length); raises PrompError."""
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError) as error:
        raise PrompError(f"`{name}` must be a numeric array: {error}") from error
    if array.ndim != len(shape) or any(
        want is not None and got != want for got, want in zip(array.shape, shape, strict=True)
    ):
        wanted = tuple("n" if want is None else want for want in shape)
        raise PrompError(f"`{name}` must have shape {wanted}, got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise PrompError(f"`{name}` must be finite, got NaN or infinity")
    return array


def check_psd(name: str, matrix: np.ndarray) -> None:
    """Raise NotPositiveDefiniteError unless `matrix` is symmetric positive semidefinite."""
    scale = max(1.0, float(np.max(np.abs(matrix))))
    asymmetry = float(np.max(np.abs(matrix - matrix.T)))
    if asymmetry > 1e-9 * scale:
        raise NotPositiveDefiniteError(
            f"`{name}` must be symmetric, largest |A − Aᵀ| entry is {asymmetry:.3g}"
        )
    smallest = float(np.linalg.eigvalsh(0.5 * (matrix + matrix.T))[0])
    if smallest < -1e-10 * scale:
        raise NotPositiveDefiniteError(
            f"`{name}` must be positive semidefinite, its smallest eigenvalue is {smallest:.3g}"
        )
