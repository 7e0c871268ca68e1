"""Errors of the sim rig: one root for the package and a subclass per kind of misuse."""

from __future__ import annotations

from birdie import BirdieError


class SimRigError(BirdieError):
    """Root of every error the sim rig raises on purpose."""


class SimRigConfigError(SimRigError, ValueError):
    """A rig, serve or shuttle configuration value is out of range; the message names the field."""


class RigCommandError(SimRigError, ValueError):
    """A joint command is malformed, non-finite or out of range; it was not integrated."""


class RigStateError(SimRigError):
    """The rig was used out of order (e.g. stepped before the first reset)."""


class UnreachablePoseError(SimRigError, ValueError):
    """No joint configuration inside the range puts the string bed where it was asked."""
