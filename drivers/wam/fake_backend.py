"""A perfect-tracking arm for unit tests: it is wherever it was last told to be."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from birdie.drivers.wam.backend import ArmBackend, ArmReading, ArmSetpoint
from birdie.drivers.wam.errors import BackendError


class FakeBackend(ArmBackend):
    """Pure-Python arm that tracks every setpoint exactly (tests only).

    initial_position: joint positions at open [rad], (7,).
    clock_ns: time source for reading stamps [ns].
    """

    def __init__(self, initial_position: np.ndarray, clock_ns: Callable[[], int]) -> None:
        position = np.array(initial_position, dtype=float)
        if position.shape != (self.n_joints,):
            raise BackendError(f"`initial_position` must have shape (7,), got {position.shape}")
        self._q = position
        self._qd = np.zeros(self.n_joints)
        self._clock_ns = clock_ns
        self._open = False
        self.sent: list[ArmSetpoint] = []

    def open(self) -> None:
        """Mark the arm open."""
        self._open = True

    def close(self) -> None:
        """Mark the arm closed."""
        self._open = False

    def _require_open(self) -> None:
        if not self._open:
            raise BackendError(
                "FakeBackend is not open; call open() or use it as a context manager"
            )

    def read(self) -> ArmReading:
        """The last commanded position and velocity, zero torque."""
        self._require_open()
        return ArmReading(
            self._q.copy(), self._qd.copy(), np.zeros(self.n_joints), self._clock_ns()
        )

    def send(self, setpoint: ArmSetpoint) -> ArmSetpoint:
        """Move to the setpoint instantly; record and return it."""
        self._require_open()
        self._q = np.array(setpoint.position, dtype=float)
        self._qd = np.array(setpoint.velocity, dtype=float)
        self.sent.append(setpoint)
        return setpoint
