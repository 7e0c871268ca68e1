"""The import layers of DESIGN.md hold: imports point down only (every import in every
module, including those inside functions)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: What each package may import of birdie (besides itself and the root package).
ALLOWED: dict[str, set[str]] = {
    "bus": set(),
    "simrig": {"bus"},
    "learning": {"bus"},
    "drivers": {"bus"},
    "estimation": {"bus"},
    "control": {"bus", "drivers", "estimation", "learning"},
    "harness": {"bus", "drivers", "estimation", "learning", "simrig", "control"},
    "launch": {"bus", "drivers", "estimation", "learning", "simrig", "control", "harness"},
    "benchmarks": {
        "bus",
        "drivers",
        "estimation",
        "learning",
        "simrig",
        "control",
        "harness",
        "launch",
    },
}


def birdie_imports(source: str) -> set[str]:
    """The birdie subpackages a module's source imports (``birdie.X...`` → X)."""
    found = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module]
        else:
            continue
        for name in names:
            parts = name.split(".")
            if parts[0] == "birdie" and len(parts) > 1:
                found.add(parts[1])
    return found


def crossings(root: Path) -> list[str]:
    """Every import of a package its layer does not allow, as 'file: X imports Y'."""
    problems = []
    for package, allowed in ALLOWED.items():
        for path in sorted((root / package).rglob("*.py")):
            if "schemas" in path.parts and path.name.endswith("_pb2.py"):
                continue
            for target in birdie_imports(path.read_text(encoding="utf-8")):
                if target in ALLOWED and target != package and target not in allowed:
                    problems.append(f"{path.relative_to(root)}: {package} imports {target}")
    return problems


def test_imports_point_down_only() -> None:
    """No module imports a package above or beside it that its layer does not allow."""
    assert crossings(ROOT) == []


def test_a_deliberate_crossing_is_caught(tmp_path: Path) -> None:
    """A control module importing the rig, and a lazy import of the launcher inside a
    learning function, are both reported."""
    for package in ALLOWED:
        (tmp_path / package).mkdir()
    (tmp_path / "control" / "bad.py").write_text("from birdie.simrig.rig import Rig\n")
    (tmp_path / "learning" / "worse.py").write_text(
        "def f():\n    import birdie.launch.cli\n    return birdie.launch.cli\n"
    )
    assert sorted(crossings(tmp_path)) == [
        "control/bad.py: control imports simrig",
        "learning/worse.py: learning imports launch",
    ]


@pytest.mark.parametrize("node", ["control/node.py", "estimation/node.py", "drivers/wam/node.py"])
def test_a_node_module_never_imports_the_rig(node: str) -> None:
    """The nodes that run in the lab import nothing of the sim rig."""
    assert "simrig" not in birdie_imports((ROOT / node).read_text(encoding="utf-8"))
