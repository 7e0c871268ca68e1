"""Process noise of the flight model: white random acceleration and a random walk of k = 1/L.

The drag law is a model: the shuttle's L is only known to ~10 % (hence k is estimated),
it flips after a hit, and air moves. The EKF and the interception predictor share this
noise model so the covariance the predictor extrapolates is the one the filter was tuned
with.

The defaults are tuned for the sim rig, whose shuttle follows the drag law exactly: any
process noise there only throws information away, and the rig's steep lobs amplify an
along-x error about |v_z / v_x| ≈ 4 times into height at the plane (at 300 ms before
arrival, 2 mm observation noise: q_a = 1e-5 gives ≈ 5 mm p95, 1e-4 ≈ 8 mm, 5e-4 ≈ 12 mm).
Real shuttles (lift, spin, wind, flipping) need q_a raised until the innovations'
normalised squares average 3 again.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from birdie.estimation.errors import ConfigError
from birdie.estimation.flight import DRAG, STATE_DIM


@dataclass(frozen=True, kw_only=True)
class ProcessNoise:
    """Continuous-time process noise of the state [p, v, k].

    acceleration_density: spectral density q_a of a white acceleration on each axis
        [m²/s³], in [0, 1e4]; velocity variance grows by q_a per second.
    drag_density: spectral density q_k of a random walk of k = 1/L [1/(m²·s)], in [0, 1].
    """

    acceleration_density: float = 1e-5
    drag_density: float = 1e-7

    def __post_init__(self) -> None:
        if not (
            math.isfinite(self.acceleration_density) and 0.0 <= self.acceleration_density <= 1e4
        ):
            raise ConfigError(
                "ProcessNoise.acceleration_density must be in [0, 1e4] m²/s³, "
                f"got {self.acceleration_density}"
            )
        if not (math.isfinite(self.drag_density) and 0.0 <= self.drag_density <= 1.0):
            raise ConfigError(
                f"ProcessNoise.drag_density must be in [0, 1] 1/(m²·s), got {self.drag_density}"
            )

    def discrete(self, h: float) -> np.ndarray:
        """Q (7, 7) accumulated over a step of |h| [s] (white-acceleration kinematics per axis)."""
        dt = abs(h)
        q = self.acceleration_density
        weights = np.array((q * dt**3 / 3.0, q * dt**2 / 2.0, q * dt, self.drag_density * dt))
        return (weights @ _Q_BASIS).reshape(STATE_DIM, STATE_DIM)

    def add_discrete(self, covariance: np.ndarray, h: float) -> None:
        """covariance (7, 7) (C-contiguous, float) += discrete(h), in place: the same sums,
        without building Q."""
        dt = abs(h)
        q = self.acceleration_density
        position, cross, velocity = q * dt**3 / 3.0, q * dt**2 / 2.0, q * dt
        covariance.reshape(-1)[_Q_INDEX] += (
            (position,) * 3 + (cross,) * 6 + (velocity,) * 3 + (self.drag_density * dt,)
        )


def _q_basis() -> np.ndarray:
    """(4, 49): the patterns of Q multiplying dt³/3, dt²/2 and dt (per q_a), and dt (q_k)."""
    basis = np.zeros((4, STATE_DIM, STATE_DIM))
    for axis in range(3):
        basis[0, axis, axis] = 1.0
        basis[1, axis, axis + 3] = basis[1, axis + 3, axis] = 1.0
        basis[2, axis + 3, axis + 3] = 1.0
    basis[3, DRAG, DRAG] = 1.0
    return basis.reshape(4, STATE_DIM * STATE_DIM)


_Q_BASIS = _q_basis()
#: Flat indices of Q's non-zero entries, in add_discrete's order: pp, pv and vp, vv, kk.
_Q_INDEX = np.array(
    [8 * i for i in range(3)]
    + [i * STATE_DIM + i + 3 for i in range(3)]
    + [(i + 3) * STATE_DIM + i for i in range(3)]
    + [8 * (i + 3) for i in range(3)]
    + [8 * DRAG]
)
