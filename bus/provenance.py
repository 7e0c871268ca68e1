"""Provenance of a run: birdie's version and git revision, and the versions of its stack."""

from __future__ import annotations

import functools
import platform
import subprocess
import sys
from importlib import metadata
from pathlib import Path

from birdie import __version__

PACKAGES = (
    "eclipse-zenoh",
    "numpy",
    "scipy",
    "mujoco",
    "opencv-python-headless",
    "filterpy",
    "ruckig",
    "mcap",
    "protobuf",
    "foxglove-schemas-protobuf",
)


@functools.cache
def git_revision() -> str:
    """The git revision of birdie's source tree ("+dirty" when modified), or "unknown"."""
    root = Path(__file__).resolve().parent.parent
    try:
        rev = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return rev + ("+dirty" if dirty else "")


@functools.cache
def provenance() -> dict[str, str]:
    """Strings for MCAP metadata: versions, revision, interpreter, command line."""
    info = {
        "birdie_version": __version__,
        "git_revision": git_revision(),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "argv": " ".join(sys.argv),
    }
    for name in PACKAGES:
        try:
            info[f"pkg:{name}"] = metadata.version(name)
        except metadata.PackageNotFoundError:
            info[f"pkg:{name}"] = "not installed"
    return info
