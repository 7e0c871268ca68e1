"""A fake of the libbarrett shim's contract (:mod:`birdie.drivers.wam.barrett_binding`), for tests.

It keeps every call that reached it, so a test can compare what the backend says it sent
with what the "library" got, and it can be told to fail the way the real arm does: refuse
to connect, trip the safety module, or lag behind the reference.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from birdie.drivers.wam.barrett_binding import SAFETY_MODES

_DOF = 7


class FakeBarrettWam:
    """The arm: it follows the reference exactly while the safety module is active.

    start: joint positions at connect [rad], (7,).
    """

    def __init__(self, start: np.ndarray) -> None:
        self.q = np.array(start, dtype=float)
        self.qd = np.zeros(_DOF)
        self.mode = "active"
        self.tracking: np.ndarray | None = None
        self.references: list[tuple[np.ndarray, np.ndarray]] = []
        self.idled = 0

    def joint_positions(self) -> list[float]:
        return self.q.tolist()

    def joint_velocities(self) -> list[float]:
        return self.qd.tolist()

    def joint_torques(self) -> list[float]:
        return [0.0] * _DOF

    def start_tracking(self, position: Sequence[float]) -> None:
        if self.tracking is not None:
            raise RuntimeError("start_tracking called twice: the reference is already connected")
        self.tracking = _seven(position, "position")

    def set_reference(self, position: Sequence[float], velocity: Sequence[float]) -> None:
        if self.tracking is None:
            raise RuntimeError("set_reference before start_tracking")
        q, qd = _seven(position, "position"), _seven(velocity, "velocity")
        self.references.append((q, qd))
        if self.mode == "active":
            self.q, self.qd = q.copy(), qd.copy()

    def safety_mode(self) -> str:
        return self.mode

    def trip(self, mode: str = "estop") -> None:
        """The safety module leaves "active" (an e-stop or a velocity/torque fault)."""
        if mode not in SAFETY_MODES:
            raise ValueError(f"mode must be one of {SAFETY_MODES}, got {mode!r}")
        self.mode = mode
        self.qd = np.zeros(_DOF)

    def idle(self) -> None:
        self.tracking = None
        self.idled += 1


class FakeBarrett:
    """The shim module: ``connect`` returns :attr:`wam` (or raises ``connect_error``)."""

    def __init__(self, start: np.ndarray, connect_error: Exception | None = None) -> None:
        self.wam = FakeBarrettWam(start)
        self.connect_error = connect_error
        self.connects: list[tuple[str, bool]] = []

    def connect(self, config_path: str, wait_for_shift_activate: bool) -> FakeBarrettWam:
        self.connects.append((config_path, wait_for_shift_activate))
        if self.connect_error is not None:
            raise self.connect_error
        return self.wam


def _seven(values: Sequence[float], name: str) -> np.ndarray:
    """libbarrett's jp_type/jv_type are 7 doubles: anything else is a binding error."""
    array = np.array(values, dtype=float)
    if array.shape != (_DOF,) or not np.all(np.isfinite(array)):
        raise TypeError(f"{name} must be 7 finite doubles, got {values!r}")
    return array
