"""Errors of the launcher: bad launch files, and graphs that cannot be started or stopped."""

from __future__ import annotations

from birdie import BirdieError


class LaunchError(BirdieError):
    """Root of the launch package's errors."""


class LaunchFileError(LaunchError):
    """A launch file that cannot be run; the message names the file, the node and the field."""


class RunDirError(LaunchError):
    """A run directory that is missing, unreadable, or already in use by a live supervisor."""
