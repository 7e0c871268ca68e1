"""Each shared helper has one definition: the code that does its job lives in one module
of the package (tests may do it too, as independent references).

- ``bus.session.free_loopback_port``: the only socket bound to port 0 to find a free port;
- ``bus.stats.percentile_summary``: the only call of numpy's percentile or quantile;
- ``bus.mcap_chunks.ChunkedWriter``: the only use of the mcap Writer's private attribute
  (docs/decisions/mcap-writer-chunk-compression.md says why it stays);
- ``bus.params.build_config``: the only code that matches a table's names against a
  dataclass's fields, and every node config's ``from_params`` is a call into it.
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


def _calls_fields(node: ast.AST) -> bool:
    if not isinstance(node, ast.Call):
        return False
    func = node.func
    if isinstance(func, ast.Attribute):
        return func.attr == "fields" and getattr(func.value, "id", "") == "dataclasses"
    return isinstance(func, ast.Name) and func.id == "fields"


def _set_difference(node: ast.AST) -> bool:
    return (
        isinstance(node, ast.BinOp)
        and isinstance(node.op, ast.Sub)
        and isinstance(node.left, ast.Call)
        and getattr(node.left.func, "id", "") == "set"
    )


def _checks_names_against_fields(node: ast.AST) -> bool:
    """A function that takes a dataclass's fields and a set difference: a hand-written
    "unknown parameter" check."""
    if not isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
        return False
    inner = list(ast.walk(node))
    return any(_calls_fields(n) for n in inner) and any(_set_difference(n) for n in inner)


def _hand_written_from_params(node: ast.AST) -> bool:
    """A ``from_params`` that does not go through build_config, or also reads the fields or
    builds ``cls(...)`` itself."""
    if not (isinstance(node, ast.FunctionDef) and node.name == "from_params"):
        return False
    calls = [n for n in ast.walk(node) if isinstance(n, ast.Call)]
    through_builder = any(getattr(c.func, "id", "") == "build_config" for c in calls)
    builds_itself = any(getattr(c.func, "id", "") == "cls" for c in calls)
    return not through_builder or builds_itself or _checks_names_against_fields(node)


@pytest.mark.parametrize(
    ("helper", "predicate", "home"),
    [
        ("free_loopback_port", _binds_port_zero, {"bus/session.py"}),
        ("percentile_summary", _calls_numpy_percentile, {"bus/stats.py"}),
        ("ChunkedWriter", _private_mcap_attribute, {"bus/mcap_chunks.py"}),
        ("build_config", _checks_names_against_fields, {"bus/params.py"}),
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


def test_every_node_config_is_built_by_the_one_builder() -> None:
    """Each ``from_params`` in the package is a call into bus.params.build_config: none
    matches names against fields or constructs its class by hand."""
    defined = _where(lambda n: isinstance(n, ast.FunctionDef) and n.name == "from_params")
    assert len(defined) >= 7, f"the check finds too few node configs: {sorted(defined)}"
    assert _where(_hand_written_from_params) == set()


def test_the_config_checks_catch_a_hand_written_parser() -> None:
    """An "unknown parameter" check written by hand, and a from_params that builds its
    class itself, are found by the predicates."""
    tree = ast.parse(
        "class C:\n"
        "    @classmethod\n"
        "    def from_params(cls, params):\n"
        "        known = {f.name for f in dataclasses.fields(cls)}\n"
        "        if set(params) - known:\n"
        "            raise ValueError('unknown')\n"
        "        return cls(**params)\n"
    )
    assert any(_checks_names_against_fields(n) for n in ast.walk(tree))
    assert any(_hand_written_from_params(n) for n in ast.walk(tree))
    thin = ast.parse("def from_params(cls, params):\n    return build_config(cls, params)\n")
    assert not any(_hand_written_from_params(n) for n in ast.walk(thin))
