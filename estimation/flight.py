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
The step is written on Python floats: at 7 states, numpy's per-call overhead costs ~3× more.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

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
        x = state.tolist()
        p, v, blocks = rk4_step((x[0], x[1], x[2]), (x[3], x[4], x[5]), x[6], self.gravity, h)
        new_state = np.array((*p, *v, x[DRAG]))
        return FlowResult(new_state, stm_from_blocks(blocks))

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


def rk4_mean_step(
    p: tuple[float, float, float],
    v: tuple[float, float, float],
    k: float,
    gravity: float,
    h: float,
) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """One RK4 step of the flight alone (no transition matrix), on plain floats: the same
    stages and result as rk4_step's position and velocity, at a fifth of the cost."""
    half = 0.5 * h
    vx, vy, vz = v
    ks = k * math.sqrt(vx * vx + vy * vy + vz * vz)
    a1x, a1y, a1z = -ks * vx, -ks * vy, -ks * vz - gravity
    v2x, v2y, v2z = vx + half * a1x, vy + half * a1y, vz + half * a1z
    ks = k * math.sqrt(v2x * v2x + v2y * v2y + v2z * v2z)
    a2x, a2y, a2z = -ks * v2x, -ks * v2y, -ks * v2z - gravity
    v3x, v3y, v3z = vx + half * a2x, vy + half * a2y, vz + half * a2z
    ks = k * math.sqrt(v3x * v3x + v3y * v3y + v3z * v3z)
    a3x, a3y, a3z = -ks * v3x, -ks * v3y, -ks * v3z - gravity
    v4x, v4y, v4z = vx + h * a3x, vy + h * a3y, vz + h * a3z
    ks = k * math.sqrt(v4x * v4x + v4y * v4y + v4z * v4z)
    sixth = h / 6.0
    return (
        (
            p[0] + sixth * (vx + 2.0 * (v2x + v3x) + v4x),
            p[1] + sixth * (vy + 2.0 * (v2y + v3y) + v4y),
            p[2] + sixth * (vz + 2.0 * (v2z + v3z) + v4z),
        ),
        (
            vx + sixth * (a1x + 2.0 * (a2x + a3x) + -ks * v4x),
            vy + sixth * (a1y + 2.0 * (a2y + a3y) + -ks * v4y),
            vz + sixth * (a1z + 2.0 * (a2z + a3z) + (-ks * v4z - gravity)),
        ),
    )


def rk4_step(
    p: tuple[float, float, float],
    v: tuple[float, float, float],
    k: float,
    gravity: float,
    h: float,
) -> tuple[tuple[float, float, float], tuple[float, float, float], list[float]]:
    """One RK4 step of the flight and its variational equation, on plain floats.

    p: position [m]; v: velocity [m/s]; k: 1/L [1/m]; gravity [m/s²]; h: step [s].
    Returns the new position, the new velocity and the 6×4 row-major block
    ∂(p, v)_new/∂(v, k) (24 floats); the rest of Φ is [I 0] for p and e_k for k.
    """
    half = 0.5 * h
    vx, vy, vz = v
    # Stage i's block is M_i = [I | 0] + c_i r_{i-1} (c = h/2, h/2, h), with r_i = D M_i +
    # [0 | ∂a/∂k] its rate; at stage 1, M_1 = [I | 0] and r_1 = [D | ∂a/∂k].
    speed = math.sqrt(vx * vx + vy * vy + vz * vz)
    ks = k * speed
    a1 = (-ks * vx, -ks * vy, -ks * vz - gravity)
    if speed > 0.0:
        c = -k / speed
        d01, d02, d12 = c * vx * vy, c * vx * vz, c * vy * vz
        r1 = (
            c * vx * vx - ks, d01, d02, -speed * vx,
            d01, c * vy * vy - ks, d12, -speed * vy,
            d02, d12, c * vz * vz - ks, -speed * vz,
        )  # fmt: skip
    else:
        r1 = (0.0,) * 12
    v2 = (vx + half * a1[0], vy + half * a1[1], vz + half * a1[2])
    a2, r2 = _rates(v2, k, gravity, half, r1)
    v3 = (vx + half * a2[0], vy + half * a2[1], vz + half * a2[2])
    a3, r3 = _rates(v3, k, gravity, half, r2)
    v4 = (vx + h * a3[0], vy + h * a3[1], vz + h * a3[2])
    a4, r4 = _rates(v4, k, gravity, h, r3)
    sixth = h / 6.0
    new_p = (
        p[0] + sixth * (vx + 2.0 * (v2[0] + v3[0]) + v4[0]),
        p[1] + sixth * (vy + 2.0 * (v2[1] + v3[1]) + v4[1]),
        p[2] + sixth * (vz + 2.0 * (v2[2] + v3[2]) + v4[2]),
    )
    new_v = (
        vx + sixth * (a1[0] + 2.0 * (a2[0] + a3[0]) + a4[0]),
        vy + sixth * (a1[1] + 2.0 * (a2[1] + a3[1]) + a4[1]),
        vz + sixth * (a1[2] + 2.0 * (a2[2] + a3[2]) + a4[2]),
    )
    # h/6 (M1 + 2 M2 + 2 M3 + M4) = h [I | 0] + h²/6 (r1 + r2 + r3)
    c = h * sixth
    blocks = [c * (b1 + b2 + b3) for b1, b2, b3 in zip(r1, r2, r3)]  # noqa: B905 (fixed lengths)
    blocks[0] += h
    blocks[5] += h
    blocks[10] += h
    blocks += [
        sixth * (c1 + 2.0 * (c2 + c3) + c4)
        for c1, c2, c3, c4 in zip(r1, r2, r3, r4)  # noqa: B905 (hot loop; lengths fixed)
    ]
    blocks[12] += 1.0
    blocks[17] += 1.0
    blocks[22] += 1.0
    return new_p, new_v, blocks


def stm_from_blocks(blocks: list[float]) -> np.ndarray:
    """The (7, 7) Φ of one step from the 24 floats ∂(p, v)_new/∂(v, k) that rk4_step returns."""
    stm = np.eye(STATE_DIM)
    stm[0:6, 3:7].flat = blocks
    return stm


def _rates(
    v: tuple[float, float, float], k: float, gravity: float, scale: float, previous: tuple
) -> tuple[tuple[float, float, float], tuple]:
    """Acceleration (3,) and d/dt of the 3×4 block M = [I | 0] + scale · previous (12 floats
    row-major, M = [∂v/∂v0 | ∂v/∂k0]): D M + [0 | ∂a/∂k].

    D = ∂a/∂v = −k (|v| I + v vᵀ/|v|) (symmetric), ∂a/∂k = −|v| v.
    """
    vx, vy, vz = v
    speed = math.sqrt(vx * vx + vy * vy + vz * vz)
    ks = k * speed
    if speed > 0.0:
        c = -k / speed
        d00 = c * vx * vx - ks
        d11 = c * vy * vy - ks
        d22 = c * vz * vz - ks
        d01 = c * vx * vy
        d02 = c * vx * vz
        d12 = c * vy * vz
    else:
        d00 = d11 = d22 = d01 = d02 = d12 = 0.0
    q0, q1, q2, q3, q4, q5, q6, q7, q8, q9, q10, q11 = previous
    m0, m1, m2, m3 = scale * q0 + 1.0, scale * q1, scale * q2, scale * q3
    m4, m5, m6, m7 = scale * q4, scale * q5 + 1.0, scale * q6, scale * q7
    m8, m9, m10, m11 = scale * q8, scale * q9, scale * q10 + 1.0, scale * q11
    rate = (
        d00 * m0 + d01 * m4 + d02 * m8,
        d00 * m1 + d01 * m5 + d02 * m9,
        d00 * m2 + d01 * m6 + d02 * m10,
        d00 * m3 + d01 * m7 + d02 * m11 - speed * vx,
        d01 * m0 + d11 * m4 + d12 * m8,
        d01 * m1 + d11 * m5 + d12 * m9,
        d01 * m2 + d11 * m6 + d12 * m10,
        d01 * m3 + d11 * m7 + d12 * m11 - speed * vy,
        d02 * m0 + d12 * m4 + d22 * m8,
        d02 * m1 + d12 * m5 + d22 * m9,
        d02 * m2 + d12 * m6 + d22 * m10,
        d02 * m3 + d12 * m7 + d22 * m11 - speed * vz,
    )
    return (-ks * vx, -ks * vy, -ks * vz - gravity), rate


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
