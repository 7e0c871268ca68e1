"""Shuttle flight model: gravity + quadratic drag, RK4 in coarse steps, state-transition matrix.

The shuttle is a point mass with a = −g e_z − k |v| v, where k = 1/L is the inverse
aerodynamic length (Cohen et al., New J. Phys. 17, 063001, 2015: L = 2M/(ρ S C_D) ≈ 4.96 m).
The estimator's state is the flight state augmented with k,

    x = [px, py, pz, vx, vy, vz, k]   (7,)   [m, m/s, 1/m],

so that the drag can be estimated online (a lab never knows its shuttles' L exactly);
with zero variance on k it is the plain [p, v] model with the configured L.

The state-transition matrix Φ = ∂x(t+h)/∂x(t) comes from RK4 applied to the augmented
system (x, Φ) with Φ' = A(x) Φ. For Runge–Kutta methods this equals the Jacobian of the
discrete RK4 step, so the EKF's F and the predictor's Φ P Φᵀ match the mean they propagate.
The step (:func:`birdie.estimation.compiled.rk4_step`) is compiled with numba: at 7 states,
numpy's per-call overhead would cost more than the arithmetic. It returns Φ as the 6×4
block ∂(p, v)_new/∂(v, k); the rest of Φ is [I 0] for p and e_k for k.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from birdie.estimation import compiled
from birdie.estimation.errors import ConfigError, StateError

STATE_DIM = 7
POSITION = slice(0, 3)
VELOCITY = slice(3, 6)
DRAG = 6


class FlowResult(NamedTuple):
    """A state propagated over a time span, with its state-transition matrix."""

    state: np.ndarray  #: (7,) propagated state [p, v, k]
    stm: np.ndarray  #: (7, 7) ∂state(t+h)/∂state(t)


@dataclass(frozen=True, kw_only=True)
class FlightModel:
    """Point-mass shuttle under gravity and quadratic drag.

    gravity: gravitational acceleration along −z [m/s²], in [0, 20].
    drag_length: aerodynamic length L [m] (drag a = −|v| v / L), in (0.1, 1000].
    """

    gravity: float = 9.81
    drag_length: float = 4.96

    def __post_init__(self) -> None:
        if not (math.isfinite(self.gravity) and 0.0 <= self.gravity <= 20.0):
            raise ConfigError(f"FlightModel.gravity must be in [0, 20] m/s², got {self.gravity}")
        if not (math.isfinite(self.drag_length) and 0.1 < self.drag_length <= 1000.0):
            raise ConfigError(
                f"FlightModel.drag_length must be in (0.1, 1000] m, got {self.drag_length}"
            )

    @property
    def drag_coefficient(self) -> float:
        """k = 1/L [1/m]."""
        return 1.0 / self.drag_length

    def state(self, position: np.ndarray, velocity: np.ndarray) -> np.ndarray:
        """The (7,) state [p, v, k] with this model's k, from position (3,) [m], velocity (3,) [m/s]."""
        out = np.empty(STATE_DIM)
        out[POSITION] = as_vector3("position", position)
        out[VELOCITY] = as_vector3("velocity", velocity)
        out[DRAG] = self.drag_coefficient
        return out

    def derivative(self, state: np.ndarray) -> np.ndarray:
        """dx/dt (7,) of a state (7,): [v, −g e_z − k |v| v, 0]."""
        v = state[VELOCITY]
        out = np.zeros(STATE_DIM)
        out[POSITION] = v
        out[VELOCITY] = -state[DRAG] * math.sqrt(v @ v) * v
        out[5] -= self.gravity
        return out

    def step_with_stm(self, state: np.ndarray, h: float) -> FlowResult:
        """One RK4 step of length h [s] (may be negative) of a state (7,), with its Φ (7, 7)."""
        new_state = np.array(state, dtype=float)
        blocks = np.empty(24)
        compiled.rk4_step(new_state, new_state[DRAG], self.gravity, h, blocks)
        stm = np.empty((STATE_DIM, STATE_DIM))
        compiled.transition_matrix(blocks, stm)
        return FlowResult(new_state, stm)

    def step(self, state: np.ndarray, h: float) -> np.ndarray:
        """One RK4 step of length h [s] of a state (7,): the state of :meth:`step_with_stm`,
        without forming Φ (a new array; ``state`` is not checked: use on states this model
        made)."""
        new_state = np.array(state, dtype=float)
        compiled.rk4_step(new_state, new_state[DRAG], self.gravity, h, np.empty(24))
        return new_state

    def propagate(self, state: np.ndarray, duration: float, *, max_step: float) -> FlowResult:
        """Propagate a state (7,) over duration [s] in equal RK4 steps of at most max_step [s].

        Returns the state and the transition matrix of the whole span (product of the steps').
        """
        if not (math.isfinite(max_step) and max_step > 0.0):
            raise ConfigError(f"max_step must be a positive number of seconds, got {max_step}")
        if not math.isfinite(duration):
            raise StateError(f"duration must be a finite number of seconds, got {duration}")
        state = as_state("state", state)
        n_steps = max(1, math.ceil(abs(duration) / max_step))
        h = duration / n_steps
        stm = np.eye(STATE_DIM)
        for _ in range(n_steps):
            state, step_stm = self.step_with_stm(state, h)
            stm = step_stm @ stm
        return FlowResult(state, stm)


def as_vector3(name: str, value: np.ndarray) -> np.ndarray:
    """value as a finite float (3,) array, or StateError naming it."""
    out = np.asarray(value, dtype=float)
    if out.shape != (3,) or not np.all(np.isfinite(out)):
        raise StateError(f"{name} must be a finite (3,) vector, got {np.asarray(value)!r}")
    return out


def as_state(name: str, value: np.ndarray) -> np.ndarray:
    """value as a finite float (7,) state [p, v, k] with k ≥ 0, or StateError naming it."""
    out = np.asarray(value, dtype=float)
    if out.shape != (STATE_DIM,) or not np.all(np.isfinite(out)):
        raise StateError(
            f"{name} must be a finite ({STATE_DIM},) vector [p, v, k], got shape {out.shape}"
        )
    if out[DRAG] < 0.0:
        raise StateError(f"{name}[6] = k = 1/L must be >= 0 [1/m], got {out[DRAG]}")
    return out
