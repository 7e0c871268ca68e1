"""Reading one TOML table of a launch file, with errors that name the file, the table and
the field, say what was wrong and what is allowed."""

from __future__ import annotations

import difflib
import string
from collections.abc import Mapping, Sequence
from typing import Any, NoReturn

from birdie.launch.errors import LaunchFileError

_REQUIRED = object()


class TomlTable:
    """A TOML table being validated.

    raw: the parsed table; source: the file it came from; label: how errors name the
    table (``[launch]``, ``[[node]] #2 'talker'``); variables: ``${VAR}`` substitutions.
    Every getter returns the field's value or its default, and raises
    :class:`LaunchFileError` for a missing required field or a value of the wrong type.
    """

    def __init__(self, raw: Any, source: str, label: str, variables: Mapping[str, str]) -> None:
        self.raw: dict[str, Any] = raw
        self.source = source
        self.label = label
        self.variables = variables

    def fail(self, field_name: str, message: str) -> NoReturn:
        """Raise the error ``<file>: <table>: `<field>` <message>``."""
        raise LaunchFileError(f"{self.source}: {self.label}: `{field_name}` {message}")

    def check_fields(self, allowed: Sequence[str]) -> None:
        """Reject a field not in ``allowed``, suggesting the closest allowed name."""
        for key in self.raw:
            if key not in allowed:
                close = difflib.get_close_matches(key, allowed, n=1)
                hint = f"did you mean `{close[0]}`? " if close else ""
                self.fail(key, f"is not a known field; {hint}allowed: {', '.join(allowed)}")

    def _get(self, name: str, default: Any, kinds: tuple[type, ...], what: str) -> Any:
        if name not in self.raw:
            if default is _REQUIRED:
                self.fail(name, "is required")
            return default
        value = self.raw[name]
        if isinstance(value, bool) and bool not in kinds:
            self.fail(name, f"must be {what}, got {value!r}")
        if not isinstance(value, kinds):
            self.fail(name, f"must be {what}, got {type(value).__name__} {value!r}")
        return value

    def table(self, name: str) -> dict[str, Any]:
        """A sub-table (default empty)."""
        return self._get(name, {}, (dict,), "a table")

    def string(self, name: str, default: str | None = None) -> str:
        """A string; required when ``default`` is None."""
        return self._get(name, _REQUIRED if default is None else default, (str,), "a string")

    def number(self, name: str, default: float) -> float:
        """An integer or float, as a float."""
        return float(self._get(name, default, (int, float), "a number"))

    def integer(self, name: str, default: int) -> int:
        """An integer (a bool is not one)."""
        return self._get(name, default, (int,), "an integer")

    def boolean(self, name: str, default: bool) -> bool:
        """true or false."""
        return self._get(name, default, (bool,), "true or false")

    def string_list(self, name: str, default: list[str] | None = None) -> list[str]:
        """A list of strings; required when ``default`` is None."""
        value = self._get(name, _REQUIRED if default is None else default, (list,), "a list")
        if not all(isinstance(item, str) for item in value):
            self.fail(name, f"must be a list of strings, got {value!r}")
        return value

    def string_table(self, name: str) -> dict[str, str]:
        """A table whose values are all strings (default empty)."""
        value = self._get(name, {}, (dict,), "a table of strings")
        for key, item in value.items():
            if not isinstance(item, str):
                self.fail(name, f"value of {key} must be a string (quote it), got {item!r}")
        return value

    def substituted(self, name: str, text: str) -> str:
        """``text`` with ``${VAR}`` replaced from :attr:`variables` (``$$`` is ``$``)."""
        try:
            return string.Template(text).substitute(self.variables)
        except KeyError as exc:
            self.fail(name, f"uses ${{{exc.args[0]}}}, which is not set in the environment")
        except ValueError:
            self.fail(name, f"has a bad substitution in {text!r}; write $$ for a literal $")
