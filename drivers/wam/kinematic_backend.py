"""A kinematic arm: the setpoint sent in one cycle is the state measured in the next.

It stands in for the arm where no arm and no rig run, as in log-driven hardware-in-the-loop
(``birdie hil``): the driver, its safety filter and everyone upstream run as they do on the
WAM, on the wall clock, and the arm itself costs no CPU. It has no dynamics and no
tracking error: the driver sends a setpoint, and its next read measures exactly that
position and velocity, stamped with the read's wall time, zero torque.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from birdie.drivers.wam.backend import ArmBackend, ArmReading, ArmSetpoint
from birdie.drivers.wam.errors import BackendError


class KinematicBackend(ArmBackend):
    """An arm that is where it was last told to be, one cycle later.

    initial_position: joint positions [rad] measured before the first send, (7,).
    clock_ns: the reading's time source [ns] (default: the wall clock, as the lab's arm).
    ``counts``: ``kinematic_reads`` and ``kinematic_sends`` (merged into the driver's status).
    """

    def __init__(
        self, initial_position: np.ndarray, clock_ns: Callable[[], int] = time.time_ns
    ) -> None:
        position = np.array(initial_position, dtype=float)
        if position.shape != (self.n_joints,) or not np.all(np.isfinite(position)):
            raise BackendError(
                f"`initial_position` must be (7,) finite joint positions [rad], got {position!r}"
            )
        self._q = position
        self._qd = np.zeros(self.n_joints)
        self._clock_ns = clock_ns
        self._open = False
        self.counts = {"kinematic_reads": 0, "kinematic_sends": 0}

    def open(self) -> None:
        """Start measuring (nothing to connect to)."""
        self._open = True

    def close(self) -> None:
        """Stop; safe to call more than once."""
        self._open = False

    def _require_open(self, what: str) -> None:
        if not self._open:
            raise BackendError(f"KinematicBackend.{what}: the arm is not open; call open()")

    def read(self) -> ArmReading:
        """The last sent position and velocity (the initial pose at rest before any send)."""
        self._require_open("read")
        self.counts["kinematic_reads"] += 1
        return ArmReading(
            self._q.copy(), self._qd.copy(), np.zeros(self.n_joints), self._clock_ns()
        )

    def send(self, setpoint: ArmSetpoint) -> ArmSetpoint:
        """Take the setpoint as the next measured state; returns position and velocity as
        taken and the acceleration as given (a kinematic arm follows any feed-forward)."""
        self._require_open("send")
        position = np.array(setpoint.position, dtype=float)
        velocity = np.array(setpoint.velocity, dtype=float)
        for name, value in (("position", position), ("velocity", velocity)):
            if value.shape != (self.n_joints,) or not np.all(np.isfinite(value)):
                raise BackendError(f"setpoint {name} must be (7,) finite values, got {value!r}")
        self._q, self._qd = position, velocity
        self.counts["kinematic_sends"] += 1
        return ArmSetpoint(position.copy(), velocity.copy(), np.array(setpoint.acceleration))
