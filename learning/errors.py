"""Errors raised by ``birdie.learning`` (objectives, distributions, algorithms, experiments)."""

from birdie import BirdieError


class LearningError(BirdieError):
    """Root of every error raised on purpose by ``birdie.learning``."""


class InvalidReturnsError(LearningError):
    """Returns were not finite, or had a shape that does not match the samples."""


class ShapeError(LearningError):
    """An array had a shape that does not match the distribution or the other arrays."""


class InvalidParameterError(LearningError):
    """A scalar setting (risk factor, KL bound, step size, ...) is outside its valid range."""


class NotPositiveDefiniteError(LearningError):
    """A covariance that must be symmetric positive definite is not."""


class PolicyFormatError(LearningError):
    """A stored policy (protobuf message, .json or .npz file) is malformed or inconsistent."""


class CheckpointError(LearningError):
    """A learner checkpoint cannot be written or read, or does not fit the learner asked for."""
