"""bus.params.build_config: node settings from a parameter table."""

from __future__ import annotations

from dataclasses import dataclass, field

import pytest

from birdie.bus.params import build_config, flattened, merged_params


class TableError(ValueError):
    """The caller's error class."""


@dataclass(frozen=True, kw_only=True)
class Inner:
    gain: float = 1.0
    offsets: tuple[float, ...] = ()
    filled: float = 0.0


@dataclass(frozen=True, kw_only=True)
class Section:
    inner: Inner = field(default_factory=Inner)
    window_ns: int = 1000
    mode: str = "a"


@dataclass(frozen=True, kw_only=True)
class Node:
    rate_hz: float = 10.0
    ids: tuple[str, ...] = ("0",)
    section: Section = field(default_factory=Section)
    derived: int = 0

    def __post_init__(self) -> None:
        if self.rate_hz <= 0:
            raise TableError(f"`rate_hz` must be > 0, got {self.rate_hz}")


def build(params: dict, **options) -> Node:
    return build_config(Node, params, error=TableError, what="node", **options)


def test_defaults_sections_and_tuples() -> None:
    """An empty table gives the defaults; a nested table builds its section from the
    section's defaults; lists become tuples at any depth; the constructor checks values."""
    assert build({}) == Node()
    config = build({"ids": ["a", "b"], "section": {"inner": {"offsets": [1, [2, 3]]}}})
    assert config.ids == ("a", "b")
    assert config.section == Section(inner=Inner(offsets=(1, (2, 3))))
    with pytest.raises(TableError, match="`rate_hz` must be > 0"):
        build({"rate_hz": 0.0})


def test_unknown_names_at_any_depth_name_the_allowed() -> None:
    """An unknown name at the top or inside a section, a section given as a non-table and
    an excluded field are refused with the caller's error naming what is allowed there."""
    with pytest.raises(TableError, match=r"unknown node parameter\(s\) \['rat'\]; allowed: "):
        build({"rat": 1})
    with pytest.raises(
        TableError,
        match=r"unknown `section.inner` setting\(s\) \['gian'\]; allowed: \['filled', 'gain'",
    ):
        build({"section": {"inner": {"gian": 2.0}}})
    with pytest.raises(TableError, match="`section` must be a table, got int"):
        build({"section": 3})
    with pytest.raises(TableError, match=r"\['filled'\]; allowed: \['gain', 'offsets'\]"):
        build({"section": {"inner": {"filled": 1.0}}}, exclude=("section.inner.filled",))
    with pytest.raises(TableError, match=r"\['derived'\]"):
        build({"derived": 1}, exclude=("derived",))


def test_flat_names_convert_and_others() -> None:
    """Flat names set fields inside sections (after ``convert``) and win over the same field
    in a table; an excluded section is reachable only through them; ``others`` are allowed
    and left out; the given tables are not changed."""
    flat = {"gain": "section.inner.gain", "window_ms": "section.window_ns"}
    table = {"inner": {"gain": 5.0, "offsets": [1.0]}}
    params = {"section": table, "gain": 2.0, "window_ms": 0.5, "camera": {"x": 1}}
    config = build(
        params, flat=flat, convert={"window_ms": lambda ms: round(ms * 1e3)}, others=("camera",)
    )
    assert config.section == Section(inner=Inner(gain=2.0, offsets=(1.0,)), window_ns=500)
    assert table == {"inner": {"gain": 5.0, "offsets": [1.0]}}
    hidden = build({"gain": 3.0}, flat=flat, exclude=("section",))
    assert hidden.section.inner.gain == 3.0
    with pytest.raises(TableError, match=r"\['section'\]; allowed: \['derived', 'gain', 'ids'"):
        build({"section": {}}, flat=flat, exclude=("section",))


def test_flattened_and_base_and_overrides() -> None:
    """``flattened`` offers a section's fields (all or some); ``base`` keeps the fields not
    given; flags that are None leave the parameters as they are."""
    assert flattened("section", Section, ("mode",)) == {"mode": "section.mode"}
    assert set(flattened("section", Section)) == {"inner", "window_ns", "mode"}
    assert build({"mode": "b"}, flat=flattened("section", Section)).section.mode == "b"
    base = Node(rate_hz=50.0, ids=("x", "y"))
    assert build({"ids": ["z"]}, base=base) == Node(rate_hz=50.0, ids=("z",))
    assert merged_params({"a": 1, "b": 2}, {"a": None, "b": 3, "c": 4}) == {"a": 1, "b": 3, "c": 4}
