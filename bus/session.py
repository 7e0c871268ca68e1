"""Zenoh session configuration: defaults, a JSON5 file, the environment and the CLI, in layers.

Precedence, lowest first:

1. birdie's defaults: a *peer* on loopback — listens on ``tcp/127.0.0.1:0`` (never on
   every interface, which is Zenoh's own default), connects to the single-machine router
   at ``tcp/127.0.0.1:7447`` (or ``$BIRDIE_ZENOH_ROUTER``), multicast scouting **off**,
   gossip on (peers learn each other through the router and link directly).
2. A JSON5 file: ``--zenoh-config FILE``, else ``$ZENOH_CONFIG``. Keys it sets replace the
   defaults (deep merge), so a lab can point the same nodes at its own router, TLS, ACL.
3. ``--listen ENDPOINT`` / ``--connect ENDPOINT`` on the command line (repeatable).

Whatever the layers say, multicast scouting stays off unless the file turns it on
explicitly, and an empty listen list is only allowed in client mode. A peer gives up
opening when none of its connect endpoints answers within :data:`CONNECT_TIMEOUT_S`
(a node started without its router says so instead of waiting silently).

Secure mode (:mod:`birdie.bus.security`: ``SessionOptions.security``, else what the
launcher put in the environment) layers TLS with mutual authentication over the defaults;
a peer becomes a client of the router, and any plain endpoint is refused.
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import re
import socket
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import json5
import zenoh

from birdie.bus.errors import BusConfigError
from birdie.bus.security import Security

DEFAULT_ROUTER_ENDPOINT = "tcp/127.0.0.1:7447"
ROUTER_ENV = "BIRDIE_ZENOH_ROUTER"
CONFIG_ENV = "ZENOH_CONFIG"
LOOPBACK_ANY_PORT = "tcp/127.0.0.1:0"
MODES = ("peer", "client", "router")
#: How long a peer's session waits for one of its connect endpoints to answer before
#: opening fails [s] (Zenoh's own peer default waits for ever, silently).
CONNECT_TIMEOUT_S = 5.0
#: Where Zenoh's errors name their Rust source line (nothing a user can act on).
_RUST_LOCATION = re.compile(r"\s*at /\S+\.rs:\d+\.?")


def router_endpoint() -> str:
    """The router endpoint nodes connect to by default (``$BIRDIE_ZENOH_ROUTER`` or 7447)."""
    return os.environ.get(ROUTER_ENV) or DEFAULT_ROUTER_ENDPOINT


def _deep_merge(base: dict[str, Any], override: Mapping[str, Any]) -> dict[str, Any]:
    out = copy.deepcopy(base)
    for key, value in override.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), dict):
            out[key] = _deep_merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def _check_endpoint(endpoint: str, what: str) -> str:
    proto, sep, address = endpoint.partition("/")
    if not sep or not proto or not address:
        raise BusConfigError(
            f"{what} endpoint {endpoint!r} is not of the form PROTO/ADDRESS, "
            "e.g. tcp/127.0.0.1:7447"
        )
    return endpoint


@dataclass(frozen=True, kw_only=True)
class SessionOptions:
    """How a birdie process opens its Zenoh session.

    mode: "peer" (default for nodes), "client" or "router".
    listen: endpoints to listen on; None means birdie's loopback default.
    connect: endpoints to connect to; None means the single-machine router.
    config_file: a Zenoh JSON5 config file layered over the defaults.
    overrides: extra config keys (dotted paths, JSON values) applied last, for tests.
    security: secure mode; None takes it from the environment (plain mode when unset).
    """

    mode: str = "peer"
    listen: tuple[str, ...] | None = None
    connect: tuple[str, ...] | None = None
    config_file: str | None = None
    overrides: Mapping[str, Any] = field(default_factory=dict)
    security: Security | None = None

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise BusConfigError(f"`mode` must be one of {MODES}, got {self.mode!r}")
        for endpoint in self.listen or ():
            _check_endpoint(endpoint, "listen")
        for endpoint in self.connect or ():
            _check_endpoint(endpoint, "connect")

    @classmethod
    def from_args(cls, args: argparse.Namespace, *, mode: str = "peer") -> SessionOptions:
        """Options from the flags added by :func:`add_session_arguments`."""
        return cls(
            mode=mode,
            listen=tuple(args.listen) if args.listen else None,
            connect=tuple(args.connect) if args.connect else None,
            config_file=args.zenoh_config,
        )

    def to_dict(self) -> dict[str, Any]:
        """The merged configuration as a plain dict (what :meth:`to_config` loads)."""
        security = self.security or Security.from_env()
        mode = "client" if security is not None and self.mode == "peer" else self.mode
        if mode == "router":
            defaults: dict[str, Any] = {
                "mode": "router",
                "listen": {"endpoints": [router_endpoint()]},
                "connect": {"endpoints": []},
            }
        else:
            defaults = {
                "mode": mode,
                "listen": {"endpoints": [] if mode == "client" else [LOOPBACK_ANY_PORT]},
                "connect": {"endpoints": [router_endpoint()]},
            }
            if mode == "peer":
                defaults["connect"]["timeout_ms"] = int(CONNECT_TIMEOUT_S * 1000)
                defaults["connect"]["exit_on_failure"] = True
        defaults["scouting"] = {
            "multicast": {"enabled": False},
            "gossip": {"enabled": mode != "client"},
        }
        merged = defaults if security is None else security.apply(defaults, mode)
        path = self.config_file or os.environ.get(CONFIG_ENV)
        if path:
            merged = _deep_merge(merged, load_json5(path))
        if self.listen is not None:
            merged["listen"] = {**merged.get("listen", {}), "endpoints": list(self.listen)}
        if self.connect is not None:
            merged["connect"] = {**merged.get("connect", {}), "endpoints": list(self.connect)}
        for dotted, value in self.overrides.items():
            node = merged
            *parents, leaf = dotted.split("/")
            for part in parents:
                node = node.setdefault(part, {})
            node[leaf] = value
        if security is not None:
            security.check(merged)
        mode = merged.get("mode", mode)
        if mode not in MODES:
            raise BusConfigError(f"zenoh config `mode` must be one of {MODES}, got {mode!r}")
        if mode != "client" and not merged.get("listen", {}).get("endpoints"):
            raise BusConfigError(
                f"a {mode} session needs explicit listen endpoints (Zenoh's default listens "
                "on every interface); pass --listen tcp/127.0.0.1:PORT or use client mode"
            )
        return merged

    def to_config(self) -> zenoh.Config:
        """A ``zenoh.Config`` built from the layers."""
        return _zenoh_config(self.to_dict())


def _zenoh_config(merged: Mapping[str, Any]) -> zenoh.Config:
    text = json.dumps(merged)
    try:
        return zenoh.Config.from_json5(text)
    except zenoh.ZError as exc:
        raise BusConfigError(f"zenoh rejected the configuration {text}: {exc}") from exc


def load_json5(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read a Zenoh JSON5 configuration file into a dict, with a clear error."""
    file = Path(path)
    try:
        text = file.read_text(encoding="utf-8")
    except OSError as exc:
        raise BusConfigError(f"cannot read zenoh config file {file}: {exc.strerror}") from exc
    try:
        value = json5.loads(text)
    except ValueError as exc:
        raise BusConfigError(f"zenoh config file {file} is not valid JSON5: {exc}") from exc
    if not isinstance(value, dict):
        raise BusConfigError(
            f"zenoh config file {file} must hold an object, not {type(value).__name__}"
        )
    return value


def add_session_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--listen``, ``--connect`` and ``--zenoh-config`` to a command's parser."""
    group = parser.add_argument_group("zenoh session")
    group.add_argument(
        "--listen",
        action="append",
        metavar="ENDPOINT",
        help=f"endpoint to listen on (repeatable; default {LOOPBACK_ANY_PORT})",
    )
    group.add_argument(
        "--connect",
        action="append",
        metavar="ENDPOINT",
        help=f"endpoint to connect to (repeatable; default ${ROUTER_ENV} or {DEFAULT_ROUTER_ENDPOINT})",
    )
    group.add_argument(
        "--zenoh-config",
        metavar="FILE",
        help=f"Zenoh JSON5 config file layered over birdie's defaults (default ${CONFIG_ENV})",
    )


def open_session(options: SessionOptions | None = None) -> zenoh.Session:
    """Open a Zenoh session from layered options (use it in a ``with`` block).

    A listen endpoint already in use, or connect endpoints of which none answers within
    the connect timeout (a peer's: :data:`CONNECT_TIMEOUT_S`), raise a one-line
    BusConfigError naming the endpoints."""
    merged = (options or SessionOptions()).to_dict()
    config = _zenoh_config(merged)
    try:
        return zenoh.open(config)
    except zenoh.ZError as exc:
        raise BusConfigError(_open_failure(merged, exc)) from exc


def _open_failure(config: Mapping[str, Any], exc: zenoh.ZError) -> str:
    """What went wrong opening a session with ``config``, in one line."""
    reason = " ".join(_RUST_LOCATION.sub("", str(exc)).split())
    listen = ", ".join(config.get("listen", {}).get("endpoints", []))
    connect = config.get("connect", {})
    if "Address already in use" in reason:
        reason = (
            f"cannot listen on {listen}: the address is already in use (another router or "
            "launch holds it; choose a free port)"
        )
    elif "Unable to connect" in reason:
        timeout = connect.get("timeout_ms")
        waited = f" within {timeout / 1000:g} s" if isinstance(timeout, int | float) else ""
        reason = (
            f"no router accepted a connection at {', '.join(connect.get('endpoints', []))}"
            f"{waited} (is it running? start one with `birdie router` or `birdie launch`, "
            "or pass --connect ENDPOINT)"
        )
    return f"cannot open zenoh session: {reason}"


class RouterHost:
    """The embedded router session of the single-machine set-up (no external zenohd).

    ``with RouterHost("tcp/127.0.0.1:7447"):`` hosts it for the block's duration; nodes
    connect to it by default.
    """

    def __init__(
        self,
        endpoint: str | None = None,
        *,
        config_file: str | None = None,
        security: Security | None = None,
    ) -> None:
        listen: Sequence[str] = (endpoint or router_endpoint(),)
        self.endpoint = listen[0]
        self.options = SessionOptions(
            mode="router", listen=tuple(listen), config_file=config_file, security=security
        )
        self.session: zenoh.Session | None = None

    def __enter__(self) -> RouterHost:
        self.session = open_session(self.options)
        return self

    def __exit__(self, *exc: object) -> None:
        if self.session is not None:
            self.session.close()
            self.session = None


def free_loopback_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago (for an explicit loopback endpoint)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]
