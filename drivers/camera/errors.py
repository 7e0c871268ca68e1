"""Errors of the camera tracker: one root for the package, a subclass per kind of fault.

The tracker node turns each of these into a status message and keeps running; the
message always says what was wrong and what is allowed.
"""

from __future__ import annotations

from birdie import BirdieError


class CameraError(BirdieError):
    """Root of every error raised on purpose by ``birdie.drivers.camera``."""


class CameraConfigError(CameraError):
    """A configuration value is out of its allowed range."""


class FrameFormatError(CameraError):
    """An image has the wrong size, dtype, channel count or encoding for its camera."""


class CalibrationError(CameraError):
    """A camera calibration or extrinsic transform is missing, malformed or inconsistent."""


class SourceError(CameraError):
    """A frame source could not be opened or failed while reading."""
