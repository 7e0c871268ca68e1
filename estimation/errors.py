"""Errors raised by ``birdie.estimation`` (flight model, EKF, tracks, interception)."""

from birdie import BirdieError


class EstimationError(BirdieError):
    """Root of every error raised on purpose by ``birdie.estimation``."""


class ConfigError(EstimationError):
    """A configuration dataclass was given a value outside its allowed range."""


class StateError(EstimationError):
    """A state, covariance or observation has the wrong shape or is not finite."""
