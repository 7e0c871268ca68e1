"""The ArmBackend seam: what the WAM driver needs from an arm, simulated or real.

A backend is opened once, read and commanded at the control rate, and closed. ``send``
returns the setpoint the arm was actually given, exactly as it reached the arm (a backend
may clip fields, and drops the acceleration when its arm takes no feed-forward), so the
driver publishes the truth. Implementations: the rig backend (the simulated arm on the bus),
:class:`~birdie.drivers.wam.barrett_backend.BarrettBackend` (libbarrett on the real WAM) and
:class:`~birdie.drivers.wam.fake_backend.FakeBackend` (unit tests).
"""

from __future__ import annotations

import abc
from types import TracebackType
from typing import NamedTuple, Self

import numpy as np


class ArmReading(NamedTuple):
    """One measurement of the arm.

    q: joint positions [rad], (7,).
    qd: joint velocities [rad/s], (7,).
    tau: joint torques [N·m], (7,).
    stamp_ns: time of the measurement on the backend's clock [ns].
    """

    q: np.ndarray
    qd: np.ndarray
    tau: np.ndarray
    stamp_ns: int


class ArmSetpoint(NamedTuple):
    """A joint-space setpoint for the arm's low-level controller.

    position: [rad], (7,). velocity: [rad/s], (7,). acceleration: feed-forward [rad/s²], (7,);
    in a setpoint returned by :meth:`ArmBackend.send`, (0,) when the arm was given none.
    """

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray


class ArmBackend(abc.ABC):
    """An arm the driver can open, read, command and close; a context manager."""

    n_joints: int = 7

    @abc.abstractmethod
    def open(self) -> None:
        """Connect to the arm; raises :class:`~birdie.drivers.wam.errors.BackendError`."""

    @abc.abstractmethod
    def close(self) -> None:
        """Release the arm; safe to call more than once."""

    @abc.abstractmethod
    def read(self) -> ArmReading:
        """The latest measurement of the arm."""

    @abc.abstractmethod
    def send(self, setpoint: ArmSetpoint) -> ArmSetpoint:
        """Command the arm; returns the setpoint actually sent, field for field."""

    def __enter__(self) -> Self:
        self.open()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.close()
