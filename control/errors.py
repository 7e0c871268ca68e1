"""Errors raised by ``birdie.control`` (ProMP, smoothing, hitting controller)."""

from birdie import BirdieError


class ControlError(BirdieError):
    """Root of every error raised on purpose by ``birdie.control``."""


class BasisError(ControlError):
    """An RBF basis was configured or evaluated with invalid arguments."""


class PrompError(ControlError):
    """A ProMP was configured, trained, conditioned or evaluated with invalid arguments."""


class NotPositiveDefiniteError(PrompError):
    """A covariance matrix that must be symmetric positive (semi)definite is not."""
