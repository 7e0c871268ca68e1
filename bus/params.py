"""Node settings from parameter tables: the one builder every node's config goes through.

A node's settings are a frozen, keyword-only dataclass, declared once as its fields. The
launch file's ``params`` table (or ``--params-json``) becomes one by :func:`build_config`:

- a field whose default is a dataclass is a section, given as a nested table (recursively);
- lists become tuples (recursively), as TOML and JSON have no tuples;
- a section's fields may also be offered flat, beside the node's own (``flat``: the
  controller takes its stroke planner's fields that way, the tracker a chosen few of its
  pipeline's, one of them in other units through ``convert``);
- an unknown name, at any depth, raises the caller's error class naming it and every name
  allowed there; the dataclasses check the values themselves.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Collection, Mapping
from typing import Any, TypeVar

T = TypeVar("T")


def build_config(
    cls: type[T],
    params: Mapping[str, Any],
    *,
    error: type[Exception],
    what: str,
    flat: Mapping[str, str] | None = None,
    exclude: Collection[str] = (),
    convert: Mapping[str, Callable[[Any], Any]] | None = None,
    others: Collection[str] = (),
    base: T | None = None,
) -> T:
    """The dataclass ``cls`` built from ``params`` (see the module docstring).

    Args:
        cls: a dataclass whose fields not given in ``params`` have defaults (or come from
            ``base``).
        params: parameter name → value, as read from a launch file or JSON.
        error: the exception class raised for an unknown name or a section that is not a
            table (the caller's package error).
        what: what the table configures, for messages ("unknown wam parameter(s) ...").
        flat: flat parameter name → dotted path of the field it sets inside a section,
            e.g. ``"threshold"`` → ``"pipeline.detector.threshold"`` (see :func:`flattened`);
            it wins over the same field given in the section's table.
        exclude: dotted field paths that are not parameters: a section reached only
            through ``flat`` names, or a field the config fills in itself.
        convert: parameter name → function applied to its value first (units, parsing).
        others: names the caller reads itself: allowed, and left out of the config.
        base: the instance whose fields the parameters replace (default: ``cls``'s
            defaults); a section given as a table starts from its own class's defaults.

    Returns:
        The config, checked by its own constructor.
    """
    flat = flat or {}
    convert = convert or {}
    allowed = _names(cls, "", exclude) | set(flat) | set(others)
    unknown = sorted(set(params) - allowed)
    if unknown:
        raise error(f"unknown {what} parameter(s) {unknown}; allowed: {sorted(allowed)}")
    tree: dict[str, Any] = {}
    direct = [(name, name) for name in params if name not in flat and name not in others]
    aliased = [(name, flat[name]) for name in params if name in flat]
    for name, path in [*direct, *aliased]:
        value = convert[name](params[name]) if name in convert else params[name]
        _put(tree, path.split("."), value, error)
    return _construct(cls, tree, "", exclude, error, base)


def flattened(section: str, cls: type, names: Collection[str] | None = None) -> dict[str, str]:
    """``flat`` entries offering the fields of ``section`` (a field of type ``cls``) at the
    top level: all of them, or only ``names``."""
    return {
        f.name: f"{section}.{f.name}"
        for f in dataclasses.fields(cls)
        if names is None or f.name in names
    }


def merged_params(params: Mapping[str, Any], overrides: Mapping[str, Any] | None) -> dict[str, Any]:
    """``params`` with ``overrides`` (command-line flags; None = not given) over them."""
    return {**params, **{k: v for k, v in (overrides or {}).items() if v is not None}}


def _section(f: dataclasses.Field) -> type | None:
    """The dataclass type of a section field, or None for a plain value."""
    if f.default_factory is not dataclasses.MISSING and dataclasses.is_dataclass(f.default_factory):
        return f.default_factory  # type: ignore[return-value]
    if dataclasses.is_dataclass(f.default) and not isinstance(f.default, type):
        return type(f.default)
    return None


def _names(cls: type, path: str, exclude: Collection[str]) -> set[str]:
    return {f.name for f in dataclasses.fields(cls) if _join(path, f.name) not in exclude}


def _join(path: str, name: str) -> str:
    return f"{path}.{name}" if path else name


def _put(
    tree: dict[str, Any], parts: list[str], value: Any, error: type[Exception], path: str = ""
) -> None:
    """Set ``value`` at ``parts`` in ``tree`` (copying, never changing, the given tables);
    two tables for one section merge, and the later value wins."""
    head, *rest = parts
    here = _join(path, head)
    if rest:
        node = tree.get(head, {})
        if not isinstance(node, Mapping):
            raise error(f"`{here}` must be a table, got {type(node).__name__}")
        tree[head] = node = dict(node)
        _put(node, rest, value, error, here)
    elif isinstance(value, Mapping) and isinstance(tree.get(head), Mapping):
        tree[head] = node = dict(tree[head])
        for key, item in value.items():
            _put(node, [key], item, error, here)
    else:
        tree[head] = value


def _construct(
    cls: type[T],
    table: Any,
    path: str,
    exclude: Collection[str],
    error: type[Exception],
    base: T | None = None,
) -> T:
    if not isinstance(table, Mapping):
        raise error(f"`{path}` must be a table, got {type(table).__name__}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    if path:
        allowed = _names(cls, path, exclude)
        unknown = sorted(set(table) - allowed)
        if unknown:
            raise error(f"unknown `{path}` setting(s) {unknown}; allowed: {sorted(allowed)}")
    kwargs = {}
    for name, value in table.items():
        section = _section(fields[name])
        if section is None:
            kwargs[name] = _tupled(value)
        elif isinstance(value, section):
            kwargs[name] = value
        else:
            kwargs[name] = _construct(section, value, _join(path, name), exclude, error)
    if base is not None:
        return dataclasses.replace(base, **kwargs)  # type: ignore[type-var]
    return cls(**kwargs)


def _tupled(value: Any) -> Any:
    if isinstance(value, list | tuple):
        return tuple(_tupled(v) for v in value)
    return value
