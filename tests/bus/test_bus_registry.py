"""The key registry: complete, declared once, true to the code, and its document current."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest
import zenoh

from birdie.bus import keys, registry

PACKAGE = Path(registry.__file__).resolve().parents[1]
DOC = PACKAGE / "docs" / "messages.md"
#: keys.py functions that build one key of a per-id family, with a sample id.
KEY_FUNCTIONS = (
    "camera_image",
    "camera_calibration",
    "tracker_detections",
    "lockstep_ack",
    "node_liveliness",
    "node_heartbeat",
)
_SOURCE_DIRS = ("bus", "drivers", "estimation", "control", "simrig", "learning", "launch")


def _key_constants() -> dict[str, str]:
    return {
        name: value
        for name, value in vars(keys).items()
        if name.isupper() and isinstance(value, str) and value.startswith(f"{keys.ROOT}/")
    }


def test_document_is_current() -> None:
    """docs/messages.md is what the registry renders (regenerate with --write when not)."""
    assert DOC.read_text(encoding="utf-8") == registry.render(), (
        "docs/messages.md is stale: run python -m birdie.bus.registry --write docs/messages.md"
    )


def test_check_flag_fails_on_a_stale_document(tmp_path: Path) -> None:
    """--check exits 1 for a stale file and 0 for a freshly written one."""
    path = tmp_path / "messages.md"
    path.write_text("# stale\n", encoding="utf-8")
    assert registry.main(["--check", str(path)]) == 1
    assert registry.main(["--write", str(path)]) == 0
    assert registry.main(["--check", str(path)]) == 0


def test_every_key_constant_is_declared() -> None:
    """Each key constant of bus/keys.py is a registry entry or a spanning subscription."""
    declared = {info.key for info in registry.REGISTRY} | set(registry.SUBSCRIPTIONS)
    constants = _key_constants()
    assert len(constants) > 30
    missing = {name: value for name, value in constants.items() if value not in declared}
    assert not missing, f"keys.py constants missing from birdie.bus.registry: {missing}"


@pytest.mark.parametrize("function", KEY_FUNCTIONS)
def test_every_key_function_is_declared(function: str) -> None:
    """A key built by a keys.py function falls under exactly one registry entry."""
    key = getattr(keys, function)("x0")
    matches = [i for i in registry.REGISTRY if zenoh.KeyExpr(i.key).includes(zenoh.KeyExpr(key))]
    assert len(matches) == 1, (key, [m.key for m in matches])


def test_entries_do_not_overlap() -> None:
    """No two entries declare intersecting keys, so each key has one declaration."""
    entries = registry.REGISTRY
    for i, a in enumerate(entries):
        for b in entries[i + 1 :]:
            assert not zenoh.KeyExpr(a.key).intersects(zenoh.KeyExpr(b.key)), (a.key, b.key)


def test_names_are_known_processes() -> None:
    """Every producer and consumer is a declared node or tool name."""
    known = set(registry.NODES) | set(registry.TOOLS)
    for info in registry.REGISTRY:
        assert info.producers <= known, (info.key, info.producers - known)
        assert info.consumers <= known, (info.key, info.consumers - known)
        assert info.kind in (registry.PUT, registry.LIVELINESS)


def test_publishers_and_subscribers_for_access_control() -> None:
    """publishers/subscribers answer for concrete keys, wildcards and unknown keys."""
    assert registry.publishers(keys.WAM_COMMAND) == {registry.CONTROLLER}
    assert registry.publishers(keys.POLICY) == {registry.LEARNER}
    assert registry.publishers(keys.camera_image("0")) == {registry.SIMRIG}
    assert registry.subscribers(keys.camera_image("0")) == {registry.TRACKER}
    assert registry.publishers(keys.lockstep_ack("wam")) >= {registry.WAM, registry.TRACKER}
    assert registry.publishers(keys.SIMRIG_TRUTH) == {registry.SIMRIG}
    assert registry.publishers(f"{keys.ROOT}/no/such/key") == set()
    with pytest.raises(KeyError, match="no/such/key"):
        registry.lookup(f"{keys.ROOT}/no/such/key")
    with pytest.raises(ValueError, match="not a valid key expression"):
        registry.publishers("birdie//bad")


def _typed_calls(tree: ast.Module) -> list[tuple[ast.expr, str]]:
    """(key expression, message type name) of each publisher/subscriber declared on a
    ``keys.*`` key in a module, with import aliases resolved to the imported name."""
    aliases = {
        alias.asname or alias.name: alias.name
        for node in ast.walk(tree)
        if isinstance(node, ast.ImportFrom)
        for alias in node.names
    }
    found = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.Call):
            continue
        func = node.func
        name = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", "")
        if name not in {"publisher", "subscriber", "Publisher", "Subscriber", "make_publisher"}:
            continue
        args = [a for a in node.args if not (isinstance(a, ast.Name) and a.id == "session")]
        if len(args) < 2 or not isinstance(args[1], ast.Name):
            continue
        target = args[0].func if isinstance(args[0], ast.Call) else args[0]
        if isinstance(target, ast.Attribute) and getattr(target.value, "id", "") == "keys":
            found.append((args[0], aliases.get(args[1].id, args[1].id)))
    return found


def _key_of(expr: ast.expr) -> str:
    if isinstance(expr, ast.Call):
        return getattr(keys, expr.func.attr)("x0")  # type: ignore[union-attr]
    return getattr(keys, expr.attr)  # type: ignore[attr-defined]


def test_registry_types_match_the_code() -> None:
    """Every typed publisher and subscriber the nodes declare on a keys.* key is on a
    declared key with the same message type."""
    checked = 0
    for folder in _SOURCE_DIRS:
        for path in sorted((PACKAGE / folder).rglob("*.py")):
            for expr, type_name in _typed_calls(ast.parse(path.read_text(encoding="utf-8"))):
                key = _key_of(expr)
                if key in registry.SUBSCRIPTIONS:
                    continue
                info = registry.lookup(key)
                assert info.message is not None, (path.name, key)
                assert info.message.__name__ == type_name, (path.name, key, type_name)
                checked += 1
    assert checked > 40
