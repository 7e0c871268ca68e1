"""A 3D shuttle observation in the world frame, as the estimator consumes it."""

from __future__ import annotations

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
        if cov.shape != (3, 3) or not np.all(np.isfinite(cov)):
            raise StateError(
                f"Observation.covariance must be a finite (3, 3) matrix, got shape {cov.shape}"
            )
        if np.abs(cov - cov.T).max() > 1e-6 * np.abs(cov).max():
            raise StateError("Observation.covariance must be symmetric")
        cov = 0.5 * (cov + cov.T)
        try:
            np.linalg.cholesky(cov)
        except np.linalg.LinAlgError as error:
            raise StateError(
                f"Observation.covariance must be positive definite, eigenvalues {np.linalg.eigvalsh(cov)}"
            ) from error
        object.__setattr__(self, "covariance", cov)

    @classmethod
    def from_msg(
        cls, msg: birdie_pb2.BallObservation, *, default_std_m: float | None = None
    ) -> Observation:
        """From a BallObservation; an empty covariance takes default_std_m [m] per axis if given."""
        if len(msg.covariance) == 9:
            covariance = np.array(msg.covariance, dtype=float).reshape(3, 3)
        elif len(msg.covariance) == 0 and default_std_m is not None:
            covariance = np.eye(3) * default_std_m**2
        else:
            raise StateError(
                f"BallObservation.covariance must hold 9 numbers (3x3 row-major), got {len(msg.covariance)}"
            )
        position = np.array((msg.position.x, msg.position.y, msg.position.z))
        return cls(
            stamp_ns=msg.stamp_ns,
            position=position,
            covariance=covariance,
            source_stamp_ns=msg.source_stamp_ns,
        )
