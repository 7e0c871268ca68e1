"""The launch commands' output directories (``rally --out``, ``compare --out``): see
:mod:`birdie.bus.outdir`."""

from __future__ import annotations

from pathlib import Path

from birdie.bus.outdir import output_dir_problem
from birdie.launch.errors import LaunchError


def prepare_output_dir(path: Path) -> Path:
    """Create ``path`` if need be and check that a file can be written in it; returns it.

    Raises LaunchError naming the directory and the reason."""
    problem = output_dir_problem(path)
    if problem is not None:
        raise LaunchError(problem)
    return path
