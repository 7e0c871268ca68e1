"""Launch files: the TOML schema, its validation, and the start order.

A launch file is TOML with one ``[launch]`` table and one ``[[node]]`` table per process::

    [launch]
    name = "demo"                      # run-directory name; default: the file's stem
    router = "tcp/127.0.0.1:7447"      # default: $BIRDIE_ZENOH_ROUTER or tcp/127.0.0.1:7447
    host_router = true                 # the launcher hosts the router there (default true)
    readiness_timeout_s = 10.0         # default for every node
    stop_signal_timeout_s = 3.0        # default for every node
    cpu_dma_latency_us = 0             # hold a PM QoS CPU wake-up latency request [µs]
                                       # while the launch runs (default: none; needs root)
    security = "none"                  # "mtls", with `keys` (and `access_control`): see
                                       # birdie.launch.security

    [[node]]
    name = "talker"                    # letters, digits, '_' or '-' (it is a Zenoh key part)
    birdie = ["demo-talker"]           # exactly one of `birdie`, `module`, `command`
    args = ["--rate", "500"]           # appended to the argv
    env = { OMP_NUM_THREADS = "1" }    # added to the launcher's environment
    params = { joints = 7 }            # JSON in $BIRDIE_NODE_PARAMS, read by the node runtime
    after = []                         # names of nodes that must be ready first
    ready = "liveliness"               # or "started" (for non-birdie programs)
    readiness_timeout_s = 10.0
    restart = "on-failure"             # "never" (default) | "on-failure" | "always"
    max_restarts = 3
    backoff_initial_s = 0.5            # the k-th restart waits min(initial * 2**(k-1), max)
    backoff_max_s = 10.0
    required = true                    # default true: its final failure fails the launch
    stop_signal_timeout_s = 3.0        # SIGINT, then SIGTERM, then SIGKILL, this long each
    realtime_priority = 0              # 1–99: SCHED_FIFO for the whole process (as chrt -f)
    nice = 0                           # -20–19 (as nice -n); below 0 needs privileges
    identity = "talker"                # secure mode: the certificate it presents (its name)

The three ways to name the program, each followed by ``args``:

- ``birdie = ["simrig", "--lockstep"]`` runs ``sys.executable -m birdie.launch.cli simrig
  --lockstep``: a ``birdie`` subcommand, checked against the CLI's command list.
- ``module = "pkg.mod"`` runs ``sys.executable -m pkg.mod`` (checked with ``find_spec``).
- ``command = ["prog", "arg", ...]`` runs a program found on ``PATH``; a name containing
  ``/`` is a path, relative to the launch file's directory.

Strings in ``birdie``, ``command``, ``args``, ``env`` and ``router`` take ``${VAR}``
substitutions from the environment, plus ``${PYTHON}`` (the launcher's interpreter) and
``${LAUNCH_DIR}`` (the launch file's directory); ``$$`` is a literal ``$``.

Every error is raised before any process starts, as one :class:`LaunchFileError` naming the
file, the node and the field.
"""

from __future__ import annotations

import difflib
import importlib.util
import json
import math
import os
import re
import shutil
import sys
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from birdie.bus import keys
from birdie.bus.node import NAME_ENV, PARAMS_ENV
from birdie.bus.pki import RECORDER_IDENTITY
from birdie.bus.security import ACCESS_CONTROL_ENV, IDENTITY_ENV, KEYS_ENV
from birdie.bus.session import ROUTER_ENV, router_endpoint
from birdie.launch import order
from birdie.launch.cpu_latency import check_latency_us
from birdie.launch.errors import LaunchError, LaunchFileError
from birdie.launch.fields import TomlTable
from birdie.launch.process import Scheduling
from birdie.launch.security import LAUNCH_FIELDS as SECURITY_FIELDS
from birdie.launch.security import LaunchSecurity, check_launch_security, parse_security

READY_MODES = ("liveliness", "started")
RESTART_POLICIES = ("never", "on-failure", "always")
RESERVED_ENV = (NAME_ENV, PARAMS_ENV, ROUTER_ENV, KEYS_ENV, IDENTITY_ENV, ACCESS_CONTROL_ENV)
RECORDER_NODE = "record"
CLI_MODULE = "birdie.launch.cli"
LAUNCH_FIELDS = (
    "name",
    "router",
    "host_router",
    "readiness_timeout_s",
    "stop_signal_timeout_s",
    "cpu_dma_latency_us",
    *SECURITY_FIELDS,
)
PROGRAM_FIELDS = ("birdie", "module", "command")
NODE_FIELDS = (
    *PROGRAM_FIELDS,
    "name",
    "args",
    "env",
    "params",
    "after",
    "ready",
    "readiness_timeout_s",
    "restart",
    "max_restarts",
    "backoff_initial_s",
    "backoff_max_s",
    "required",
    "stop_signal_timeout_s",
    "realtime_priority",
    "nice",
    "identity",
)
_LAUNCH_NAME = re.compile(r"^[A-Za-z0-9_.\-]+$")
_ENDPOINT = re.compile(r"^[a-z0-9]+/\S+$")


@dataclass(frozen=True, kw_only=True)
class NodeSpec:
    """One node of a launch: what to run and how to supervise it.

    name: node name, a Zenoh key part; the child gets it as ``$BIRDIE_NODE_NAME``.
    argv: the full command line, interpreter included.
    program: a short description of the program for humans (``birdie demo-talker``).
    env: variables added to the launcher's environment for this child.
    params: node parameters, passed as JSON in ``$BIRDIE_NODE_PARAMS``.
    after: nodes that must be ready before this one starts.
    ready: "liveliness" (wait for the node's token) or "started" (ready once spawned).
    readiness_timeout_s: how long a start may take to become ready [s], > 0.
    restart: "never", "on-failure" (non-zero exit, signal, readiness timeout) or "always".
    max_restarts: restarts allowed over the whole launch, >= 0.
    backoff_initial_s: delay before the first restart [s], > 0; doubles per restart.
    backoff_max_s: cap on the restart delay [s], >= backoff_initial_s.
    required: when this node fails for good, the launch stops and exits non-zero.
    stop_signal_timeout_s: wait after each of SIGINT, SIGTERM, SIGKILL [s], > 0.
    realtime_priority: 1–99 starts the process under SCHED_FIFO at that priority, every
        thread it starts included (0: the normal class). nice: −20–19, 0 leaves it.
        Both are asked for where the OS permits; a refusal is reported, not fatal.
    identity: the certificate identity the node runs as in secure mode ("": its name).
    """

    name: str
    argv: tuple[str, ...]
    program: str
    env: Mapping[str, str] = field(default_factory=dict)
    params: Mapping[str, Any] = field(default_factory=dict)
    after: tuple[str, ...] = ()
    ready: str = "liveliness"
    readiness_timeout_s: float = 10.0
    restart: str = "never"
    max_restarts: int = 3
    backoff_initial_s: float = 0.5
    backoff_max_s: float = 10.0
    required: bool = True
    stop_signal_timeout_s: float = 3.0
    realtime_priority: int = 0
    nice: int = 0
    identity: str = ""

    def __post_init__(self) -> None:
        try:
            keys.node_liveliness(self.name)
        except ValueError as exc:
            raise LaunchError(f"`name`: {exc}") from exc
        if not self.argv:
            raise LaunchError("`argv` must not be empty")
        for key in self.env:
            if key in RESERVED_ENV:
                raise LaunchError(
                    f"`env` must not set {key}: the launcher sets it (use `name`, `params` "
                    "or the launch's `router`)"
                )
        if self.ready not in READY_MODES:
            raise LaunchError(f"`ready` must be one of {READY_MODES}, got {self.ready!r}")
        if self.restart not in RESTART_POLICIES:
            raise LaunchError(f"`restart` must be one of {RESTART_POLICIES}, got {self.restart!r}")
        if self.max_restarts < 0:
            raise LaunchError(f"`max_restarts` must be >= 0, got {self.max_restarts}")
        for name in ("readiness_timeout_s", "backoff_initial_s", "stop_signal_timeout_s"):
            value = getattr(self, name)
            if not (value > 0 and math.isfinite(value)):
                raise LaunchError(f"`{name}` must be a finite number > 0 [s], got {value}")
        if not (self.backoff_max_s >= self.backoff_initial_s and math.isfinite(self.backoff_max_s)):
            raise LaunchError(
                f"`backoff_max_s` must be finite and >= `backoff_initial_s` "
                f"({self.backoff_initial_s}), got {self.backoff_max_s}"
            )
        if not 0 <= self.realtime_priority <= 99:
            raise LaunchError(
                "`realtime_priority` must be 0 (normal scheduling) or a SCHED_FIFO priority "
                f"1–99, got {self.realtime_priority}"
            )
        if not -20 <= self.nice <= 19:
            raise LaunchError(f"`nice` must be in -20–19, got {self.nice}")
        try:
            json.dumps(self.params, allow_nan=False)
        except (TypeError, ValueError) as exc:
            raise LaunchError(f"`params` must be JSON-representable: {exc}") from exc

    @property
    def secure_identity(self) -> str:
        """The identity the node presents in secure mode."""
        return self.identity or self.name

    def backoff_s(self, restart_number: int) -> float:
        """Delay before restart number ``restart_number`` (1 for the first) [s]."""
        return min(self.backoff_initial_s * 2.0 ** (restart_number - 1), self.backoff_max_s)

    @property
    def runs_birdie_cli(self) -> bool:
        """True when the program is a ``birdie`` subcommand (``-m birdie.launch.cli``),
        which the launcher starts with SIGINT held (:mod:`birdie.launch.process`)."""
        return self.argv[1:3] == ("-m", CLI_MODULE)

    @property
    def scheduling(self) -> Scheduling:
        """The scheduling class the node starts with."""
        return Scheduling(self.realtime_priority, self.nice)

    def params_json(self) -> str:
        """The parameters as the JSON text the child finds in ``$BIRDIE_NODE_PARAMS``."""
        return json.dumps(self.params, allow_nan=False, sort_keys=True)


@dataclass(frozen=True, kw_only=True)
class LaunchSpec:
    """A validated launch: its nodes in start order (topological in ``after``, stable on
    file order).

    name: the launch's name (names the run directory).
    source: the launch file's path, or a label for text.
    router: the Zenoh router endpoint the nodes connect to.
    host_router: whether the launcher hosts that router itself.
    nodes: the nodes, in start order.
    cpu_dma_latency_us: the CPU wake-up latency [µs] the launcher asks the kernel for while
        the graph runs (:mod:`birdie.launch.cpu_latency`); None asks for nothing.
    security: secure mode (:mod:`birdie.launch.security`), checked on construction; None:
        plain mode.
    """

    name: str
    source: str
    router: str
    host_router: bool = True
    nodes: tuple[NodeSpec, ...] = ()
    cpu_dma_latency_us: int | None = None
    security: LaunchSecurity | None = None

    def __post_init__(self) -> None:
        if self.security is not None:
            check_launch_security(
                self.security,
                source=self.source,
                router=self.router,
                identities=[(n.name, n.secure_identity) for n in self.nodes],
            )

    def node(self, name: str) -> NodeSpec:
        """The node called ``name``."""
        for node in self.nodes:
            if node.name == name:
                return node
        raise LaunchError(f"launch {self.name!r} has no node {name!r}")

    @property
    def start_order(self) -> tuple[str, ...]:
        """Node names in the order they are started (shutdown is the reverse)."""
        return tuple(node.name for node in self.nodes)

    def with_recorder(
        self, path: str | os.PathLike[str], keyexprs: tuple[str, ...] = ()
    ) -> LaunchSpec:
        """This launch plus a recorder node (``birdie record -o PATH [KEYEXPR ...]``; no key
        expressions: the recorder's default) started first, which every other node waits
        for, so it is also stopped last."""
        if any(node.name == RECORDER_NODE for node in self.nodes):
            raise LaunchFileError(
                f"{self.source}: --record adds a node named {RECORDER_NODE!r}, but the "
                "launch file already has one; rename it"
            )
        output = str(Path(path).expanduser().resolve())
        recorder = NodeSpec(
            name=RECORDER_NODE,
            argv=(sys.executable, "-m", "birdie.launch.cli", "record", "-o", output, *keyexprs),
            program=" ".join(("birdie record -o", output, *keyexprs)),
            readiness_timeout_s=max((n.readiness_timeout_s for n in self.nodes), default=10.0),
            stop_signal_timeout_s=5.0,
            identity=RECORDER_IDENTITY,
        )
        others = tuple(replace(node, after=(RECORDER_NODE, *node.after)) for node in self.nodes)
        return replace(self, nodes=(recorder, *others))


def load_launch_file(path: str | os.PathLike[str]) -> LaunchSpec:
    """Read and validate a launch file (raises :class:`LaunchFileError`)."""
    file = Path(path)
    try:
        text = file.read_text(encoding="utf-8")
    except OSError as exc:
        raise LaunchFileError(f"{file}: cannot read the launch file: {exc.strerror}") from exc
    return parse_launch(text, source=str(file), base_dir=file.resolve().parent, stem=file.stem)


def parse_launch(
    text: str, *, source: str = "<launch>", base_dir: Path | None = None, stem: str = "launch"
) -> LaunchSpec:
    """Validate launch-file text; ``base_dir`` resolves relative program paths."""
    try:
        document = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise LaunchFileError(f"{source}: not valid TOML: {exc}") from exc
    base = base_dir or Path.cwd()
    variables = {**os.environ, "PYTHON": sys.executable, "LAUNCH_DIR": str(base)}
    top = TomlTable(document, source, "top level", variables)
    top.check_fields(("launch", "node"))
    launch = TomlTable(top.table("launch"), source, "[launch]", variables)
    launch.check_fields(LAUNCH_FIELDS)
    name = launch.string("name", stem)
    if not _LAUNCH_NAME.match(name):
        launch.fail("name", f"must use letters, digits, '_', '-' or '.', got {name!r}")
    security = parse_security(launch, base)
    default_router = router_endpoint() if security is None else "tls/127.0.0.1:7447"
    router = launch.substituted("router", launch.string("router", default_router))
    if not _ENDPOINT.match(router):
        launch.fail("router", f"must be an endpoint like tcp/127.0.0.1:7447, got {router!r}")
    defaults = {
        "readiness_timeout_s": launch.number("readiness_timeout_s", 10.0),
        "stop_signal_timeout_s": launch.number("stop_signal_timeout_s", 3.0),
    }
    nodes_raw = document.get("node", [])
    if not isinstance(nodes_raw, list) or not all(isinstance(n, dict) for n in nodes_raw):
        top.fail("node", "must be an array of tables: write each node as [[node]]")
    nodes: list[NodeSpec] = []
    for index, raw in enumerate(nodes_raw, start=1):
        label = f"[[node]] #{index}"
        if isinstance(raw.get("name"), str):
            label += f" {raw['name']!r}"
        node = _parse_node(TomlTable(raw, source, label, variables), defaults, base)
        if any(other.name == node.name for other in nodes):
            TomlTable(raw, source, label, variables).fail(
                "name", "duplicates the name of an earlier node; node names must be unique"
            )
        nodes.append(node)
    if not nodes:
        top.fail("node", "the launch file has no [[node]] tables")
    ordered = order.start_order(nodes, source)
    host_router = launch.boolean("host_router", True)
    latency = None
    if "cpu_dma_latency_us" in launch.raw:
        latency = launch.integer("cpu_dma_latency_us", 0)
        try:
            check_latency_us(latency)
        except ValueError as exc:
            launch.fail("cpu_dma_latency_us", str(exc))
    return LaunchSpec(
        name=name,
        source=source,
        router=router,
        host_router=host_router,
        nodes=ordered,
        cpu_dma_latency_us=latency,
        security=security,
    )


def _parse_node(node: TomlTable, defaults: Mapping[str, float], base: Path) -> NodeSpec:
    node.check_fields(NODE_FIELDS)
    name = node.string("name")
    programs = [f for f in PROGRAM_FIELDS if f in node.raw]
    if len(programs) != 1:
        node.fail(
            "/".join(PROGRAM_FIELDS),
            f"exactly one of {', '.join(PROGRAM_FIELDS)} must be given, got "
            f"{', '.join(programs) or 'none'}",
        )
    args = tuple(node.substituted("args", a) for a in node.string_list("args", []))
    if programs[0] == "module":
        module = node.string("module")
        _check_module(node, "module", module)
        argv = (sys.executable, "-m", module, *args)
        program = f"python -m {module}"
    elif programs[0] == "birdie":
        words = [node.substituted("birdie", w) for w in node.string_list("birdie")]
        if not words:
            node.fail("birdie", "must name a birdie subcommand, e.g. ['simrig']")
        _check_birdie_command(node, words[0])
        argv = (sys.executable, "-m", "birdie.launch.cli", *words, *args)
        program = "birdie " + " ".join(words)
    else:
        words = [node.substituted("command", w) for w in node.string_list("command")]
        if not words:
            node.fail("command", "must hold the program and its arguments, e.g. ['ls', '-l']")
        argv = (_resolve_program(node, words[0], base), *words[1:], *args)
        program = " ".join(words)
    env = {k: node.substituted("env", v) for k, v in node.string_table("env").items()}
    params = node.raw.get("params", {})
    if not isinstance(params, dict):
        node.fail("params", f"must be a table, got {type(params).__name__}")
    try:
        return NodeSpec(
            name=name,
            argv=argv,
            program=program,
            env=env,
            params=params,
            after=tuple(node.string_list("after", [])),
            ready=node.string("ready", "liveliness"),
            readiness_timeout_s=node.number("readiness_timeout_s", defaults["readiness_timeout_s"]),
            restart=node.string("restart", "never"),
            max_restarts=node.integer("max_restarts", 3),
            backoff_initial_s=node.number("backoff_initial_s", 0.5),
            backoff_max_s=node.number("backoff_max_s", 10.0),
            required=node.boolean("required", True),
            stop_signal_timeout_s=node.number(
                "stop_signal_timeout_s", defaults["stop_signal_timeout_s"]
            ),
            realtime_priority=node.integer("realtime_priority", 0),
            nice=node.integer("nice", 0),
            identity=node.string("identity", ""),
        )
    except LaunchError as exc:
        raise LaunchFileError(f"{node.source}: {node.label}: {exc}") from exc


def _check_module(node: TomlTable, field_name: str, module: str) -> None:
    try:
        found = importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):
        found = False
    if not found:
        node.fail(field_name, f"module {module!r} cannot be found by {sys.executable}")


def _check_birdie_command(node: TomlTable, command: str) -> None:
    from birdie.launch.cli import COMMANDS

    by_name = {c.name: c for c in COMMANDS}
    if command not in by_name:
        close = difflib.get_close_matches(command, list(by_name), n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        node.fail("birdie", f"{command!r} is not a birdie command{hint}")
    _check_module(node, "birdie", by_name[command].module)


def _resolve_program(node: TomlTable, program: str, base: Path) -> str:
    if "/" in program:
        path = Path(program) if Path(program).is_absolute() else base / program
        if not (path.is_file() and os.access(path, os.X_OK)):
            node.fail("command", f"program {str(path)!r} is not an executable file")
        return str(path)
    found = shutil.which(program)
    if found is None:
        node.fail("command", f"program {program!r} is not on PATH")
    return found
