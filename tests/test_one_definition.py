"""Each shared helper has one definition: the code that does its job lives in one module
of the package (tests may do it too, as independent references).

- ``bus.session.free_loopback_port``: the only socket bound to port 0 to find a free port;
- ``bus.stats.percentile_summary``: the only call of numpy's percentile or quantile;
- ``bus.mcap_chunks.ChunkedWriter``: the only use of the mcap Writer's private attribute
  (docs/decisions/mcap-writer-chunk-compression.md says why it stays).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("bus", "drivers", "estimation", "control", "learning", "simrig", "harness",
            "launch", "benchmarks")  # fmt: skip


def _modules() -> list[tuple[str, ast.Module]]:
    out = []
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            if path.name.endswith("_pb2.py"):
                continue
            out.append((path.relative_to(ROOT).as_posix(), ast.parse(path.read_text("utf-8"))))
    return out


MODULES = _modules()


def _where(predicate) -> set[str]:
    return {name for name, tree in MODULES if any(predicate(n) for n in ast.walk(tree))}


def _binds_port_zero(node: ast.AST) -> bool:
    if not (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)):
        return False
    if node.func.attr != "bind" or not node.args or not isinstance(node.args[0], ast.Tuple):
        return False
    port = node.args[0].elts[-1]
    return isinstance(port, ast.Constant) and port.value == 0


def _calls_numpy_percentile(node: ast.AST) -> bool:
    return (
        isinstance(node, ast.Attribute)
        and node.attr in {"percentile", "quantile", "nanpercentile", "nanquantile"}
        and getattr(node.value, "id", "") in {"np", "numpy"}
    )


def _private_mcap_attribute(node: ast.AST) -> bool:
    return (
        isinstance(node, ast.Constant)
        and isinstance(node.value, str)
        and ("_Writer__" in node.value)
    )


@pytest.mark.parametrize(
    ("helper", "predicate", "home"),
    [
        ("free_loopback_port", _binds_port_zero, {"bus/session.py"}),
        ("percentile_summary", _calls_numpy_percentile, {"bus/stats.py"}),
        ("ChunkedWriter", _private_mcap_attribute, {"bus/mcap_chunks.py"}),
    ],
)
def test_a_shared_helper_is_defined_once(helper: str, predicate, home: set[str]) -> None:
    """What the helper does is done in its own module and nowhere else."""
    found = _where(predicate)
    assert found - home == set(), (
        f"{helper}'s job done outside {sorted(home)}: {sorted(found - home)}"
    )
    assert found & home, f"{helper}: the check finds nothing in {sorted(home)} (a stale check)"


def test_the_checks_catch_a_copy() -> None:
    """A module that binds port 0 or calls np.percentile is found by the predicates."""
    tree = ast.parse("import numpy as np\ns.bind(('127.0.0.1', 0))\nnp.percentile(x, 50)\n")
    assert any(_binds_port_zero(n) for n in ast.walk(tree))
    assert any(_calls_numpy_percentile(n) for n in ast.walk(tree))
