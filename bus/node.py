"""The node runtime every birdie process stands on.

Lifecycle: configure → run → shutdown. :func:`run_node` drives a :class:`Node` through it
inside a :class:`NodeRuntime`, which owns the Zenoh session, the node's liveliness token
(declared once configured: that is what the launcher's readiness check waits for), a
heartbeat thread, and SIGINT/SIGTERM handling with a bounded exit.

Once configured, the objects the node has built (modules, config, declared keys) are
collected once and frozen (``gc.freeze()``): a full collection then walks only what the
node allocated since, instead of ≈ 75,000 long-lived objects (≈ 15–30 ms here, a stall
of every callback in the process).

The liveliness token lives in Zenoh's own threads, so a process stuck holding the GIL keeps
its token; its heartbeat then stops, which is how ``birdie nodes`` tells "alive but stuck"
from "alive and progressing".
"""

from __future__ import annotations

import argparse
import gc
import json
import logging
import os
import signal
import sys
import threading
import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, TypeVar

import zenoh
from google.protobuf.message import Message

from birdie.bus import keys
from birdie.bus.errors import BusConfigError, BusError
from birdie.bus.pubsub import Publisher, Received, Subscriber
from birdie.bus.rate import Rate
from birdie.bus.schemas.birdie_pb2 import Counter, Heartbeat
from birdie.bus.session import SessionOptions, add_session_arguments, open_session

M = TypeVar("M", bound=Message)
log = logging.getLogger("birdie.node")

NAME_ENV = "BIRDIE_NODE_NAME"
PARAMS_ENV = "BIRDIE_NODE_PARAMS"
EXIT_FORCED = 124
GIL_SWITCH_ENV = "BIRDIE_GIL_SWITCH_S"
#: The thread switch interval nodes run with [s] (Python's own default; see tracking_latency).
DEFAULT_GIL_SWITCH_S = 0.005


@dataclass(frozen=True, kw_only=True)
class NodeOptions:
    """What a node process needs to start.

    name: node name (key-safe: letters, digits, '_' and '-').
    session: how to open the Zenoh session.
    params: node parameters (from the launch file or ``--params-json``).
    heartbeat_hz: heartbeat rate [Hz], > 0.
    shutdown_timeout_s: after SIGINT/SIGTERM the process exits within this time [s],
        forcibly if shutdown hangs.
    gil_switch_s: the interpreter's thread switch interval [s], > 0: a message callback on
        Zenoh's thread waits about this long for the GIL while the node's loop runs Python.
        Python's 5 ms is kept by default: 0.5 ms measured no better in ``tracking_latency``
        (``$BIRDIE_GIL_SWITCH_S`` overrides it).
    """

    name: str
    session: SessionOptions = field(default_factory=SessionOptions)
    params: Mapping[str, Any] = field(default_factory=dict)
    heartbeat_hz: float = 2.0
    shutdown_timeout_s: float = 3.0
    gil_switch_s: float = DEFAULT_GIL_SWITCH_S

    def __post_init__(self) -> None:
        try:
            keys.node_liveliness(self.name)
        except ValueError as exc:
            raise BusConfigError(f"`name`: {exc}") from exc
        if not self.heartbeat_hz > 0:
            raise BusConfigError(f"`heartbeat_hz` must be > 0, got {self.heartbeat_hz}")
        if not self.shutdown_timeout_s > 0:
            raise BusConfigError(f"`shutdown_timeout_s` must be > 0, got {self.shutdown_timeout_s}")
        if not self.gil_switch_s > 0:
            raise BusConfigError(f"`gil_switch_s` must be > 0 [s], got {self.gil_switch_s}")


def add_node_arguments(parser: argparse.ArgumentParser, default_name: str) -> None:
    """Add ``--name``, ``--params-json`` and the session flags to a node's parser."""
    parser.add_argument(
        "--name",
        default=None,
        help=f"node name (default ${NAME_ENV} or {default_name!r})",
    )
    parser.add_argument(
        "--params-json",
        default=None,
        metavar="JSON",
        help=f"node parameters as a JSON object (merged over ${PARAMS_ENV})",
    )
    # Not a flag: the parser carries the node's default name to node_options_from_args.
    parser.set_defaults(node_default_name=default_name)
    add_session_arguments(parser)


def _parse_params(text: str | None, source: str) -> dict[str, Any]:
    if not text:
        return {}
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise BusConfigError(f"{source} is not valid JSON: {exc}") from exc
    if not isinstance(value, dict):
        raise BusConfigError(f"{source} must be a JSON object, got {type(value).__name__}")
    return value


def node_options_from_args(args: argparse.Namespace) -> NodeOptions:
    """NodeOptions from the flags of :func:`add_node_arguments` and the environment."""
    params = _parse_params(os.environ.get(PARAMS_ENV), f"${PARAMS_ENV}")
    params.update(_parse_params(args.params_json, "--params-json"))
    name = args.name or os.environ.get(NAME_ENV) or args.node_default_name
    switch = os.environ.get(GIL_SWITCH_ENV)
    try:
        gil_switch_s = float(switch) if switch else DEFAULT_GIL_SWITCH_S
    except ValueError as exc:
        raise BusConfigError(
            f"${GIL_SWITCH_ENV} must be a number of seconds, got {switch!r}"
        ) from exc
    return NodeOptions(
        name=name, session=SessionOptions.from_args(args), params=params, gil_switch_s=gil_switch_s
    )


def _force_exit(name: str, timeout_s: float) -> None:
    sys.stderr.write(f"{name}: shutdown did not finish within {timeout_s} s, exiting forcibly\n")
    sys.stderr.flush()
    os._exit(EXIT_FORCED)


class NodeRuntime:
    """Session, liveliness, heartbeat and signals of one node process (a context manager).

    Use :meth:`publisher` and :meth:`subscriber` so they are closed with the runtime, and
    :attr:`stopping` / :meth:`wait` to end the run phase on a signal.
    """

    def __init__(self, options: NodeOptions) -> None:
        self.options = options
        self.name = options.name
        self.session: zenoh.Session | None = None
        self.stopping = threading.Event()
        self.state = "configure"
        self.rate: Rate | None = None
        self.loop_iterations = 0
        self._counter_sources: list[Callable[[], Mapping[str, int]]] = []
        self._closables: list[Any] = []
        self._token: zenoh.LivelinessToken | None = None
        self._heartbeat_thread: threading.Thread | None = None
        self._started = time.monotonic()
        self._previous_handlers: dict[int, Any] = {}

    # --- context ---
    def __enter__(self) -> NodeRuntime:
        if threading.current_thread() is threading.main_thread():
            for signum in (signal.SIGINT, signal.SIGTERM):
                self._previous_handlers[signum] = signal.signal(signum, self._on_signal)
        self.session = open_session(self.options.session)
        return self

    def __exit__(self, *exc: object) -> None:
        self.state = "shutdown"
        self.stopping.set()

        if self._heartbeat_thread is not None:
            self._heartbeat_thread.join(timeout=2.0)
        for item in reversed(self._closables):
            close = getattr(item, "close", None) or item.undeclare
            close()
        self._closables.clear()
        if self._token is not None:
            self._token.undeclare()
            self._token = None
        if self.session is not None:
            self.session.close()
            self.session = None
        for signum, handler in self._previous_handlers.items():
            signal.signal(signum, handler)

    def _on_signal(self, signum: int, _frame: object) -> None:
        if self.stopping.is_set():
            sys.stderr.write(f"{self.name}: second signal {signum}, exiting now\n")
            os._exit(128 + signum)
        self.stopping.set()
        # The timer holds only plain values, not the runtime: it still bounds the interpreter's
        # own teardown, without keeping the node's objects alive until then.
        timer = threading.Timer(
            self.options.shutdown_timeout_s,
            _force_exit,
            args=(self.name, self.options.shutdown_timeout_s),
        )
        timer.daemon = True
        timer.start()

    # --- resources ---
    def _require_session(self) -> zenoh.Session:
        if self.session is None:
            raise BusError("the node runtime is not open: use it in a `with` block")
        return self.session

    def publisher(self, key: str, message_type: type[M], **kwargs: Any) -> Publisher[M]:
        """A :class:`Publisher` closed with the runtime (kwargs as Publisher)."""
        pub = Publisher(self._require_session(), key, message_type, **kwargs)
        self._closables.append(pub)
        return pub

    def subscriber(
        self,
        keyexpr: str,
        message_type: type[M],
        callback: Callable[[Received[M]], None] | None = None,
        **kwargs: Any,
    ) -> Subscriber[M]:
        """A :class:`Subscriber` closed with the runtime; its counters go into the heartbeat."""
        sub = Subscriber(self._require_session(), keyexpr, message_type, callback, **kwargs)
        self._closables.append(sub)
        self.add_counters(
            lambda: {
                f"{keyexpr}:{name}": sub.total(name)
                for name in (
                    "delivered",
                    "malformed",
                    "wrong_type",
                    "no_attachment",
                    "invalid",
                    "queue_drops",
                    "seq_gaps",
                )
            }
        )
        return sub

    def add_counters(self, source: Callable[[], Mapping[str, int]]) -> None:
        """Register a function whose counters are reported in every heartbeat."""
        self._counter_sources.append(source)

    def close_later(self, item: Any) -> Any:
        """Close ``item`` (anything with ``close()`` or Zenoh's ``undeclare()``) at exit."""
        self._closables.append(item)
        return item

    def counters(self) -> dict[str, int]:
        """All registered counters, merged."""
        merged: dict[str, int] = {}
        for source in self._counter_sources:
            merged.update(source())
        return merged

    # --- health ---
    def declare_alive(self) -> None:
        """Declare the liveliness token and start the heartbeat (the node is ready)."""
        session = self._require_session()
        if self._token is None:
            self._token = session.liveliness().declare_token(keys.node_liveliness(self.name))
        if self._heartbeat_thread is None:
            heartbeat = Publisher(session, keys.node_heartbeat(self.name), Heartbeat)
            self._closables.insert(0, heartbeat)
            self._heartbeat_thread = threading.Thread(
                target=self._heartbeat_loop,
                args=(heartbeat,),
                name=f"{self.name}-heartbeat",
                daemon=True,
            )
            self._heartbeat_thread.start()

    def heartbeat_message(self) -> Heartbeat:
        """The heartbeat this node would send now."""
        missed = self.rate.missed if self.rate is not None else 0
        return Heartbeat(
            node=self.name,
            stamp_ns=time.time_ns(),
            pid=os.getpid(),
            state=self.state,
            uptime_s=time.monotonic() - self._started,
            counters=[
                Counter(name=k, value=max(0, int(v))) for k, v in sorted(self.counters().items())
            ],
            loop_iterations=self.loop_iterations,
            missed_deadlines=missed,
        )

    def _heartbeat_loop(self, publisher: Publisher[Heartbeat]) -> None:
        period = 1.0 / self.options.heartbeat_hz
        while not self.stopping.wait(period):
            publisher.put(self.heartbeat_message())

    def wait(self, timeout: float | None = None) -> bool:
        """Sleep until a stop is requested or ``timeout`` [s] passes; True when stopping."""
        return self.stopping.wait(timeout)


class Node(ABC):
    """A birdie node: subclass, implement :meth:`configure` and :meth:`run`, call :func:`run_node`."""

    @abstractmethod
    def configure(self, runtime: NodeRuntime) -> None:
        """Declare publishers/subscribers, open devices; raise to refuse to start."""

    @abstractmethod
    def run(self, runtime: NodeRuntime) -> None:
        """The run phase: return when ``runtime.stopping`` is set."""

    def shutdown(self, runtime: NodeRuntime) -> None:  # noqa: B027 (optional hook)
        """Release what configure acquired beyond the runtime's own resources."""


def run_node(node: Node, options: NodeOptions) -> int:
    """Drive ``node`` through configure → run → shutdown; return the exit code."""
    logging.basicConfig(level=logging.INFO, format=f"%(levelname)s {options.name}: %(message)s")
    sys.setswitchinterval(options.gil_switch_s)
    with NodeRuntime(options) as runtime:
        runtime.state = "configure"
        node.configure(runtime)
        gc.collect()
        gc.freeze()
        runtime.declare_alive()
        runtime.state = "run"
        try:
            node.run(runtime)
        finally:
            runtime.state = "shutdown"
            node.shutdown(runtime)
    return 0
