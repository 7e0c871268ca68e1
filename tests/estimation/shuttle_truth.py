"""Independent ground truth for the estimator tests: served flights integrated by scipy.

Nothing here uses birdie.estimation: the drag ODE is written again and integrated with
solve_ivp (DOP853, tight tolerances) with an event at the hitting plane.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

GRAVITY = 9.81
DRAG_LENGTH = 4.96
X_HIT = 0.7


def flight_rhs(_t: float, y: np.ndarray, drag_length: float = DRAG_LENGTH) -> np.ndarray:
    """d/dt [p, v] (6,) under gravity and quadratic drag a = −g e_z − |v| v / L."""
    v = y[3:6]
    return np.concatenate((v, -np.linalg.norm(v) * v / drag_length - (0.0, 0.0, GRAVITY)))


def plane_crossing(
    state: np.ndarray, *, x_hit: float = X_HIT, drag_length: float = DRAG_LENGTH, t_max: float = 5.0
) -> tuple[float, np.ndarray]:
    """Time [s] and state (6,) where the flight from state (6,) crosses x = x_hit."""

    def event(_t: float, y: np.ndarray, *_args: float) -> float:
        return y[0] - x_hit

    event.terminal = True
    result = solve_ivp(
        flight_rhs,
        (0.0, t_max),
        state[0:6],
        args=(drag_length,),
        method="DOP853",
        rtol=1e-12,
        atol=1e-12,
        events=event,
    )
    if result.t_events[0].size == 0:
        raise ValueError("the flight does not cross the plane")
    return float(result.t_events[0][0]), result.y_events[0][0]


def free_flight(state: np.ndarray, dt: float) -> np.ndarray:
    """State (6,) dt [s] after state (6,) in free flight."""
    result = solve_ivp(flight_rhs, (0.0, dt), state[0:6], method="DOP853", rtol=1e-12, atol=1e-12)
    return result.y[:, -1]


@dataclass
class Serve:
    """One simulated serve: dense truth, and the crossing of the hitting plane."""

    solution: object  #: solve_ivp dense output, solution.sol(t) -> (6,)
    crossing_time_s: float
    crossing_state: np.ndarray  #: (6,)

    def position(self, t: float) -> np.ndarray:
        """(3,) true position at t [s]."""
        return self.solution.sol(t)[0:3]


def random_serve(rng: np.random.Generator, kind: str = "flat") -> Serve:
    """A random serve that crosses x_hit at 0.5–2.5 m height no sooner than 0.5 s after launch.

    kind "flat": from 6–8 m out, 12–25 m/s, 0–25° up (a drive, crossing fast and level);
    kind "lob": from (6.5, ±0.3, 1.2) m at 18 m/s, 45–80° up, crossing on the way down near
    terminal velocity (the rig's serve machine shoots these).
    """
    if kind not in ("flat", "lob"):
        raise ValueError(f"kind must be 'flat' or 'lob', got {kind!r}")
    while True:
        if kind == "flat":
            p0 = np.array([rng.uniform(6.0, 8.0), rng.uniform(-0.5, 0.5), rng.uniform(1.0, 2.0)])
            speed = rng.uniform(12.0, 25.0)
            elevation = np.radians(rng.uniform(0.0, 25.0))
        else:
            p0 = np.array([6.5, rng.uniform(-0.3, 0.3), 1.2])
            speed = 18.0
            elevation = np.radians(rng.uniform(45.0, 80.0))
        azimuth = np.radians(rng.uniform(-5.0, 5.0))
        v0 = speed * np.array(
            [
                -np.cos(elevation) * np.cos(azimuth),
                np.cos(elevation) * np.sin(azimuth),
                np.sin(elevation),
            ]
        )

        def event(_t: float, y: np.ndarray, *_args: float) -> float:
            return y[0] - X_HIT

        event.terminal = True
        result = solve_ivp(
            flight_rhs,
            (0.0, 4.0),
            np.concatenate((p0, v0)),
            method="DOP853",
            rtol=1e-11,
            atol=1e-12,
            events=event,
            dense_output=True,
        )
        if result.t_events[0].size == 0:
            continue
        t_cross = float(result.t_events[0][0])
        crossing = result.y_events[0][0]
        if 0.5 <= crossing[2] <= 2.5 and t_cross >= 0.5:
            return Serve(result, t_cross, crossing)
