"""Session configuration layers: defaults, JSON5 file, ZENOH_CONFIG, CLI flags."""

from __future__ import annotations

import argparse

import pytest

from birdie.bus.errors import BusConfigError
from birdie.bus.session import SessionOptions, add_session_arguments


def _args(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_session_arguments(parser)
    return parser.parse_args(list(argv))


def test_defaults_are_loopback_without_multicast(monkeypatch: pytest.MonkeyPatch) -> None:
    """A default peer listens on loopback only, connects to the router, multicast off."""
    monkeypatch.delenv("ZENOH_CONFIG", raising=False)
    monkeypatch.delenv("BIRDIE_ZENOH_ROUTER", raising=False)
    conf = SessionOptions().to_dict()
    assert conf["mode"] == "peer"
    assert conf["listen"]["endpoints"] == ["tcp/127.0.0.1:0"]
    assert conf["connect"]["endpoints"] == ["tcp/127.0.0.1:7447"]
    assert conf["scouting"]["multicast"]["enabled"] is False
    router = SessionOptions(mode="router").to_dict()
    assert router["listen"]["endpoints"] == ["tcp/127.0.0.1:7447"]
    assert router["scouting"]["multicast"]["enabled"] is False


def test_precedence_file_env_cli(tmp_path, monkeypatch: pytest.MonkeyPatch) -> None:
    """CLI flags beat the --zenoh-config file, which beats $ZENOH_CONFIG, which beats defaults."""
    env_file = tmp_path / "env.json5"
    env_file.write_text(
        "{ // lab router\n mode: 'client', connect: { endpoints: ['tcp/127.0.0.1:9001'] } }"
    )
    flag_file = tmp_path / "flag.json5"
    flag_file.write_text("{ connect: { endpoints: ['tcp/127.0.0.1:9002'] }, }")
    monkeypatch.setenv("ZENOH_CONFIG", str(env_file))
    monkeypatch.setenv("BIRDIE_ZENOH_ROUTER", "tcp/127.0.0.1:9000")

    from_env = SessionOptions.from_args(_args()).to_dict()
    assert from_env["mode"] == "client"
    assert from_env["connect"]["endpoints"] == ["tcp/127.0.0.1:9001"]
    assert from_env["scouting"]["multicast"]["enabled"] is False

    from_flag_file = SessionOptions.from_args(_args("--zenoh-config", str(flag_file))).to_dict()
    assert from_flag_file["mode"] == "peer"
    assert from_flag_file["connect"]["endpoints"] == ["tcp/127.0.0.1:9002"]

    from_cli = SessionOptions.from_args(
        _args(
            "--zenoh-config",
            str(flag_file),
            "--connect",
            "tcp/127.0.0.1:9003",
            "--listen",
            "tcp/127.0.0.1:9004",
        )
    ).to_dict()
    assert from_cli["connect"]["endpoints"] == ["tcp/127.0.0.1:9003"]
    assert from_cli["listen"]["endpoints"] == ["tcp/127.0.0.1:9004"]
    SessionOptions.from_args(_args("--connect", "tcp/127.0.0.1:9003")).to_config()


def test_router_env_sets_default_connect(monkeypatch: pytest.MonkeyPatch) -> None:
    """$BIRDIE_ZENOH_ROUTER moves the router every node connects to by default."""
    monkeypatch.delenv("ZENOH_CONFIG", raising=False)
    monkeypatch.setenv("BIRDIE_ZENOH_ROUTER", "tcp/127.0.0.1:7555")
    assert SessionOptions().to_dict()["connect"]["endpoints"] == ["tcp/127.0.0.1:7555"]


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"mode": "satellite"}, "`mode` must be one of"),
        ({"listen": ("127.0.0.1:7447",)}, "PROTO/ADDRESS"),
        ({"listen": ()}, "explicit listen endpoints"),
    ],
)
def test_bad_options_are_refused(kwargs, message, monkeypatch: pytest.MonkeyPatch) -> None:
    """Unknown modes, malformed endpoints and an empty peer listen list are clear errors."""
    monkeypatch.delenv("ZENOH_CONFIG", raising=False)
    with pytest.raises(BusConfigError, match=message):
        SessionOptions(**kwargs).to_dict()


def test_bad_config_file_is_a_clear_error(tmp_path) -> None:
    """A missing or non-JSON5 file names the file."""
    with pytest.raises(BusConfigError, match="cannot read"):
        SessionOptions(config_file=str(tmp_path / "none.json5")).to_dict()
    bad = tmp_path / "bad.json5"
    bad.write_text("{ mode: ")
    with pytest.raises(BusConfigError, match="not valid JSON5"):
        SessionOptions(config_file=str(bad)).to_dict()
