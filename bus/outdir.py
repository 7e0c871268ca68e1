"""Output directories of the commands that write results (``rally --out``, ``compare --out``,
``learn --out``): checked before any work starts, so a directory that cannot be created or
written to (read-only, or a path through a regular file) is one error line instead of a
traceback when the results are ready."""

from __future__ import annotations

from pathlib import Path

_PROBE = ".birdie-write-check"


def output_dir_problem(path: Path) -> str | None:
    """Create ``path`` if need be and write a probe file in it; None if that works, else
    one line naming the directory and the reason."""
    probe = path / _PROBE
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        reason = exc.strerror or str(exc)
        if isinstance(exc, FileExistsError) and not path.is_dir():
            reason = "it is a file, not a directory"
        return f"cannot write to the output directory {path}: {reason}"
    return None
