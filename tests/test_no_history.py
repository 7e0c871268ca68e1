"""README, docs and docstrings say what the code does now, not how it was developed: no
"session N" and no "(issue N)" (Zenoh sessions and the past tense of what a run did are
fine; revisions stay where docs/results.md records what a figure was measured at)."""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PATTERN = re.compile(r"\b[Ss]ession \d+\b|\(issue \d+\)|\bissue #\d+")
#: A commit hash (7-40 hex digits with a letter and a digit): README and docstrings only.
HASH = re.compile(r"\b(?=[0-9a-f]*[a-f])(?=[0-9a-f]*[0-9])[0-9a-f]{7,40}\b")
PACKAGES = ("bus", "drivers", "estimation", "control", "learning", "simrig", "harness",
            "launch", "benchmarks")  # fmt: skip


def _docstrings(path: Path) -> list[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    nodes = [tree, *(n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef))]  # fmt: skip
    return [doc for n in nodes if (doc := ast.get_docstring(n))]


def _texts() -> list[tuple[str, str]]:
    texts = [("README.md", (ROOT / "README.md").read_text(encoding="utf-8"))]
    for path in sorted((ROOT / "docs").rglob("*")):
        if path.suffix in {".md", ".json", ".toml"}:
            texts.append((path.relative_to(ROOT).as_posix(), path.read_text(encoding="utf-8")))
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            if not path.name.endswith("_pb2.py"):
                name = path.relative_to(ROOT).as_posix()
                texts += [(name, doc) for doc in _docstrings(path)]
    return texts


def test_no_history_in_readme_docs_and_docstrings() -> None:
    """No line of README, docs or any docstring names a work session or an issue number."""
    hits = [
        f"{name}: {line.strip()}"
        for name, text in _texts()
        for line in text.splitlines()
        if PATTERN.search(line)
    ]
    assert not hits, "history in the docs:\n" + "\n".join(hits)


def test_no_commit_hashes_in_readme_and_docstrings() -> None:
    """README and docstrings name no commit (docs/ keeps the revisions figures were measured at)."""
    hits = [
        f"{name}: {line.strip()}"
        for name, text in _texts()
        if not name.startswith("docs/")
        for line in text.splitlines()
        if HASH.search(line)
    ]
    assert not hits, "commit hashes:\n" + "\n".join(hits)


def test_the_pattern_catches_history_and_spares_zenoh_sessions() -> None:
    """The pattern finds "session 6" and "(issue 5)" but not "a Zenoh session"."""
    assert PATTERN.search("session 6's table") and PATTERN.search("heading (issue 5)")
    assert not PATTERN.search("every Zenoh session opens on loopback")
    assert HASH.search("at revision c138f80")
    assert not HASH.search("a 1234567 ns stamp")
