"""``birdie launch FILE.toml``: run a launch file's graph of nodes.

In the foreground the launcher hosts the Zenoh router (unless the launch file says
``host_router = false`` or ``--connect`` names another router), starts the nodes in order,
prints their output with ``[name]`` prefixes, and stops them in reverse order on Ctrl-C,
SIGTERM or SIGHUP (a second one skips to SIGKILL), after ``--duration`` seconds, or when a
required node fails. Exit status: 0, or 1 when a required node failed for good.

``--detach`` runs the same in the background with a run directory; see
:mod:`birdie.launch.daemon`.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import signal
import sys
from collections.abc import Iterator
from pathlib import Path

import zenoh

from birdie.bus.errors import BusConfigError
from birdie.bus.session import RouterHost, SessionOptions, add_session_arguments, open_session
from birdie.launch import daemon
from birdie.launch.errors import LaunchError
from birdie.launch.output import OutputMux
from birdie.launch.rundir import RunDir
from birdie.launch.spec import LaunchSpec, load_launch_file
from birdie.launch.supervisor import Supervisor

RECORDER_MODULE = "birdie.bus.record"
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Flags of ``birdie launch``."""
    parser.add_argument("file", help="launch file (TOML)")
    parser.add_argument(
        "--check", action="store_true", help="validate the file, print the start order, exit"
    )
    parser.add_argument(
        "--router",
        metavar="ENDPOINT",
        help="router endpoint to host and give the nodes (overrides the file's `router`)",
    )
    parser.add_argument(
        "--duration", type=float, metavar="S", help="stop the graph after S seconds"
    )
    parser.add_argument(
        "--record",
        metavar="FILE.mcap",
        help="also run `birdie record -o FILE.mcap`, started first and stopped last",
    )
    parser.add_argument(
        "--detach", action="store_true", help="run in the background with a run directory"
    )
    parser.add_argument(
        "--run-dir",
        metavar="DIR",
        help="keep pid, state.json and logs/ here (with --detach the default is "
        "$BIRDIE_RUN_DIR/<launch name>; $BIRDIE_RUN_DIR defaults to ~/.local/state/birdie/runs)",
    )
    add_session_arguments(parser)


def run(args: argparse.Namespace) -> int:
    """Run (or check, or detach) the launch; return the exit status."""
    if args.duration is not None and not args.duration > 0:
        raise LaunchError(f"--duration must be > 0 [s], got {args.duration}")
    spec = load_launch_file(args.file)
    if args.record:
        if importlib.util.find_spec(RECORDER_MODULE) is None:
            raise LaunchError(f"--record needs {RECORDER_MODULE}, which is not installed")
        spec = spec.with_recorder(args.record)
    router = args.connect[0] if args.connect else (args.router or spec.router)
    if args.check:
        _print_plan(spec, router)
        return 0
    if args.detach:
        run_dir = RunDir(args.run_dir) if args.run_dir else RunDir.for_launch(spec.name)
        startup = sum(n.readiness_timeout_s + n.backoff_max_s for n in spec.nodes) + 15.0
        return daemon.detach(_daemon_argv(args, run_dir), run_dir, startup_timeout_s=startup)
    run_dir = None
    if args.run_dir:
        run_dir = RunDir(args.run_dir)
        run_dir.prepare()
    host = spec.host_router and not args.connect
    output = OutputMux()
    with contextlib.ExitStack() as stack:
        session = stack.enter_context(_open(args, spec, router, host))
        supervisor = Supervisor(
            spec,
            session=session,
            router=router,
            output=output,
            run_dir=run_dir,
            duration_s=args.duration,
        )
        output.launcher(
            f"launch {spec.name!r} from {spec.source}: router {router} "
            f"({'hosted here' if host else 'external'}), start order " + ", ".join(spec.start_order)
        )
        with stop_on_signals(supervisor):
            result = supervisor.run()
    return result.exit_code


@contextlib.contextmanager
def _open(
    args: argparse.Namespace, spec: LaunchSpec, router: str, host: bool
) -> Iterator[zenoh.Session]:
    """The launcher's session: the hosted router's, or a peer of the external router."""
    if spec.security is not None and not host:
        raise LaunchError(
            "secure mode needs the launcher to host the router (host_router = true, no "
            "--connect): the launcher has no identity of its own to join another router"
        )
    try:
        if host:
            security = spec.security.router() if spec.security is not None else None
            with RouterHost(
                router, config_file=args.zenoh_config, security=security
            ) as router_host:
                assert router_host.session is not None
                yield router_host.session
            return
        options = SessionOptions(
            mode="peer",
            listen=tuple(args.listen) if args.listen else None,
            connect=tuple(args.connect) if args.connect else (router,),
            config_file=args.zenoh_config,
        )
        with open_session(options) as session:
            yield session
    except BusConfigError as exc:
        hint = " (to host the router elsewhere, pass --router tcp/127.0.0.1:PORT)" if host else ""
        raise LaunchError(f"{exc}{hint}") from exc


@contextlib.contextmanager
def stop_on_signals(supervisor: Supervisor) -> Iterator[None]:
    """While running, SIGINT/SIGTERM/SIGHUP ask the supervisor for an ordered stop."""

    def on_signal(signum: int, _frame: object) -> None:
        supervisor.request_stop(f"{signal.Signals(signum).name} received")

    previous = {s: signal.signal(s, on_signal) for s in STOP_SIGNALS}
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


def _print_plan(spec: LaunchSpec, router: str) -> None:
    print(f"launch {spec.name!r} ({spec.source}): router {router}, host_router {spec.host_router}")
    for index, node in enumerate(spec.nodes, start=1):
        after = f" after {', '.join(node.after)}" if node.after else ""
        print(
            f"{index:>3}. {node.name}: {node.program}{after} [ready={node.ready}, "
            f"restart={node.restart}, required={str(node.required).lower()}]"
        )


def _daemon_argv(args: argparse.Namespace, run_dir: RunDir) -> list[str]:
    """The foreground ``birdie launch`` command the detached supervisor runs."""
    argv = [sys.executable, "-m", "birdie.launch.cli", "launch", str(Path(args.file).resolve())]
    argv += ["--run-dir", str(run_dir.path)]
    if args.router:
        argv += ["--router", args.router]
    if args.duration is not None:
        argv += ["--duration", repr(args.duration)]
    if args.record:
        argv += ["--record", str(Path(args.record).resolve())]
    for endpoint in args.listen or ():
        argv += ["--listen", endpoint]
    for endpoint in args.connect or ():
        argv += ["--connect", endpoint]
    if args.zenoh_config:
        argv += ["--zenoh-config", str(Path(args.zenoh_config).resolve())]
    return argv
