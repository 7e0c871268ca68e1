"""Errors raised by ``birdie.drivers.wam`` (kinematics, limits, safety filter, backends)."""

from __future__ import annotations

from birdie import BirdieError


class WamError(BirdieError):
    """Root of every error raised on purpose by the WAM driver package."""


class LimitsError(WamError):
    """Joint limits were configured with invalid values (wrong size, non-finite, empty range)."""


class KinematicsError(WamError):
    """Forward kinematics was called with joint positions of the wrong shape or non-finite."""


class KeepOutError(WamError):
    """A keep-out configuration is invalid (negative margin or radius, bad geometry)."""


class SafetyConfigError(WamError):
    """The safety filter was configured with invalid values."""


class CommandRejected(WamError):
    """A joint command was refused by the safety filter.

    ``reason`` is one of the machine-readable codes in
    :data:`birdie.drivers.wam.safety.REJECTION_REASONS`; the message says what was wrong.
    """

    def __init__(self, reason: str, message: str) -> None:
        super().__init__(f"{reason}: {message}")
        self.reason = reason


class BackendError(WamError):
    """An arm backend could not be opened, read or commanded."""


class BackendUnavailable(BackendError):
    """The backend's hardware library or device is not present on this machine."""
