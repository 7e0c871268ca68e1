"""A 3D shuttle observation in the world frame, as the estimator consumes it."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from birdie.bus.schemas import birdie_pb2
from birdie.estimation.errors import StateError
from birdie.estimation.flight import as_vector3


@dataclass(frozen=True, kw_only=True)
class Observation:
    """One triangulated shuttle position.

    stamp_ns: mid-exposure time of the frames it came from [ns].
    position: (3,) world-frame position [m].
    covariance: (3, 3) symmetric positive-definite position covariance [m²].
    source_stamp_ns: wall-clock time the newest frame reached the tracker [ns] (latency).
    """

    stamp_ns: int
    position: np.ndarray
    covariance: np.ndarray
    source_stamp_ns: int = 0

    def __post_init__(self) -> None:
        if not isinstance(self.stamp_ns, int | np.integer):
            raise StateError(f"Observation.stamp_ns must be an integer [ns], got {self.stamp_ns!r}")
        object.__setattr__(self, "stamp_ns", int(self.stamp_ns))
        object.__setattr__(self, "position", as_vector3("Observation.position", self.position))
        cov = np.asarray(self.covariance, dtype=float)
        if cov.shape != (3, 3):
            raise StateError(
                f"Observation.covariance must be a finite (3, 3) matrix, got shape {cov.shape}"
            )
        object.__setattr__(self, "covariance", _checked_covariance(cov.ravel().tolist()))

    @classmethod
    def from_msg(
        cls, msg: birdie_pb2.BallObservation, *, default_std_m: float | None = None
    ) -> Observation:
        """From a BallObservation; an empty covariance takes default_std_m [m] per axis if given.

        The same checks as the constructor's, on the message's plain floats."""
        if len(msg.covariance) == 9:
            covariance = _checked_covariance(list(msg.covariance))
        elif len(msg.covariance) == 0 and default_std_m is not None:
            covariance = np.eye(3) * default_std_m**2
        else:
            raise StateError(
                f"BallObservation.covariance must hold 9 numbers (3x3 row-major), got {len(msg.covariance)}"
            )
        point = msg.position
        position = (point.x, point.y, point.z)
        if not all(map(math.isfinite, position)):
            raise StateError(f"Observation.position must be a finite (3,) vector, got {position}")
        observation = object.__new__(cls)
        for name, value in (
            ("stamp_ns", msg.stamp_ns),
            ("position", np.array(position)),
            ("covariance", covariance),
            ("source_stamp_ns", msg.source_stamp_ns),
        ):
            object.__setattr__(observation, name, value)
        return observation


def _checked_covariance(c: list[float]) -> np.ndarray:
    """The symmetric part (3, 3) of a row-major 3×3 covariance c (9 floats), checked on plain
    floats (a tenth of numpy's cost at this size): finite, symmetric to 1e-6 of its largest
    entry, positive definite (leading minors > 0, Sylvester); else StateError saying which."""
    if not all(map(math.isfinite, c)):
        raise StateError(f"Observation.covariance must be finite, got {c}")
    c00, c01, c02, c10, c11, c12, c20, c21, c22 = c
    largest = max(map(abs, c))
    if max(abs(c01 - c10), abs(c02 - c20), abs(c12 - c21)) > 1e-6 * largest:
        raise StateError("Observation.covariance must be symmetric")
    s01, s02, s12 = 0.5 * (c01 + c10), 0.5 * (c02 + c20), 0.5 * (c12 + c21)
    minor2 = c00 * c11 - s01 * s01
    det = (
        c00 * (c11 * c22 - s12 * s12)
        - s01 * (s01 * c22 - s12 * s02)
        + s02 * (s01 * s12 - c11 * s02)
    )
    symmetric = np.array(((c00, s01, s02), (s01, c11, s12), (s02, s12, c22)))
    if not (c00 > 0.0 and minor2 > 0.0 and det > 0.0):
        raise StateError(
            "Observation.covariance must be positive definite, eigenvalues "
            f"{np.linalg.eigvalsh(symmetric)}"
        )
    return symmetric
