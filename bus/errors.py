"""Errors of the message layer."""

from __future__ import annotations

from birdie import BirdieError


class BusError(BirdieError):
    """Root of the bus package's errors."""


class BusConfigError(BusError):
    """A Zenoh session configuration that cannot be used (names the key and what is allowed)."""


class DecodeError(BusError):
    """A payload that is not a valid message of the type its key declares."""

    def __init__(self, key: str, reason: str, detail: str) -> None:
        super().__init__(f"{key}: {reason}: {detail}")
        self.key = key
        self.reason = reason
        self.detail = detail


class RecordError(BusError):
    """A recording that cannot be started or written (unwritable path, bad arguments)."""


class ReplayError(BusError):
    """A file that cannot be replayed (not MCAP, truncated header, unknown keys)."""
