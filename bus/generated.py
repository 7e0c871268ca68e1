"""A file generated from code (``docs/messages.md``, the access-control policy): the one
command line that writes it or checks that it is current."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path


def write_or_check(
    prog: str, render: Callable[[], str], argv: list[str] | None = None, *, what: str = "file"
) -> int:
    """``--write PATH`` writes ``render()`` to PATH; ``--check PATH`` exits 1 (saying how to
    regenerate it) when PATH is missing or differs. Returns the exit code."""
    parser = argparse.ArgumentParser(prog=f"python -m {prog}")
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument("--write", metavar="PATH", help=f"write the {what} to PATH")
    group.add_argument("--check", metavar="PATH", help="exit 1 when PATH is not current")
    args = parser.parse_args(argv)
    text = render()
    if args.write:
        Path(args.write).write_text(text, encoding="utf-8")
        return 0
    path = Path(args.check)
    if not path.exists() or path.read_text(encoding="utf-8") != text:
        print(f"{path} is stale: run python -m {prog} --write {path}", file=sys.stderr)
        return 1
    return 0
