"""Output directories of the commands that write results (``rally --out``, ``compare --out``).

They are checked before any work starts: a directory that cannot be created or written to
(read-only, or a path through a regular file) is one :class:`LaunchError`, instead of a
traceback when the results are ready to be written.
"""

from __future__ import annotations

from pathlib import Path

from birdie.launch.errors import LaunchError

_PROBE = ".birdie-write-check"


def prepare_output_dir(path: Path) -> Path:
    """Create ``path`` if need be and check that a file can be written in it; returns it.

    Raises LaunchError naming the directory and the reason."""
    probe = path / _PROBE
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        reason = exc.strerror or str(exc)
        if isinstance(exc, FileExistsError) and not path.is_dir():
            reason = "it is a file, not a directory"
        raise LaunchError(f"cannot write to the output directory {path}: {reason}") from exc
    return path
