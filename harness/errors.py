"""Errors raised by ``birdie.harness`` (episodes, learning runs, experiments, evaluations)."""

from birdie import BirdieError


class HarnessError(BirdieError):
    """Root of every error raised on purpose by ``birdie.harness``."""
