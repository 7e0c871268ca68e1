"""The ``birdie`` command: one entry point, one subcommand per tool or node.

Each subcommand lives in its own module, which defines

    def add_arguments(parser: argparse.ArgumentParser) -> None
    def run(args: argparse.Namespace) -> int

Only the chosen subcommand's module is imported, so ``birdie --help`` and light
commands (``birdie status``) start fast and do not load MuJoCo or OpenCV.
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
import threading
from typing import NamedTuple

from birdie import BirdieError, __version__


class Command(NamedTuple):
    """A subcommand: its name, one line of help, and the module that implements it."""

    name: str
    help: str
    module: str


COMMANDS: tuple[Command, ...] = (
    Command(
        "launch",
        "run a launch file's graph of nodes (foreground or --detach)",
        "birdie.launch.commands",
    ),
    Command("status", "show the nodes of a detached launch", "birdie.launch.commands_status"),
    Command("stop", "stop a detached launch in reverse start order", "birdie.launch.commands_stop"),
    Command("record", "record bus traffic to MCAP", "birdie.bus.record"),
    Command("replay", "republish an MCAP file on its original keys", "birdie.bus.replay"),
    Command(
        "info",
        "summarise an MCAP file: channels, counts, rates, gaps, provenance",
        "birdie.bus.info",
    ),
    Command(
        "audit",
        "safety audit of a log's sent setpoints: limits, keep-out, watchdog, pacing",
        "birdie.drivers.wam.audit.report",
    ),
    Command("topic", "live keys: list, echo KEY, hz KEY", "birdie.bus.inspect"),
    Command("nodes", "live nodes: liveliness and heartbeat", "birdie.bus.inspect_nodes"),
    Command(
        "fuzz", "put garbage on every key seen under birdie/** (robustness)", "birdie.bus.fuzz"
    ),
    Command(
        "view",
        "Foxglove WebSocket server on the live bus, with a 3D scene of the rally",
        "birdie.launch.view",
    ),
    Command(
        "router", "host the embedded Zenoh router for a single-machine graph", "birdie.bus.router"
    ),
    Command(
        "keys", "secure mode's certificates: keys init DIR, keys check DIR", "birdie.launch.keys"
    ),
    Command("demo-talker", "demo node: publish JointStates at 500 Hz", "birdie.bus.demo_talker"),
    Command(
        "demo-listener", "demo node: subscribe JointStates and report", "birdie.bus.demo_listener"
    ),
    Command(
        "simrig",
        "the MuJoCo sim rig node (cameras, WAM, shuttle, serve machine)",
        "birdie.simrig.node",
    ),
    Command(
        "simrig-views", "write a PNG strip or MP4 of the rig cameras' views", "birdie.simrig.views"
    ),
    Command(
        "tracker",
        "camera tracker driver node: detect, undistort, triangulate",
        "birdie.drivers.camera.node",
    ),
    Command(
        "camera",
        "camera node: a real camera (OpenCV device or file) on the bus",
        "birdie.drivers.camera.camera_node",
    ),
    Command(
        "calibrate",
        "camera calibration from target images: intrinsics, registration, report",
        "birdie.drivers.camera.calibrate_cli",
    ),
    Command("estimator", "shuttle EKF and interception predictor node", "birdie.estimation.node"),
    Command("wam", "WAM joint driver node with the safety filter", "birdie.drivers.wam.node"),
    Command(
        "urdf",
        "write the URDF of the WAM and racket (from the DH table)",
        "birdie.drivers.wam.urdf",
    ),
    Command(
        "controller", "hitting controller node (policy -> ProMP -> Ruckig)", "birdie.control.node"
    ),
    Command("learner", "live learner node: episodes -> policies", "birdie.learning.learner_node"),
    Command(
        "rally",
        "the main job: serve shuttles to the simulated WAM and return them",
        "birdie.launch.rally",
    ),
    Command(
        "compare",
        "two policies on the same serves, paired (McNemar), in process or --bus",
        "birdie.launch.compare",
    ),
    Command(
        "hil",
        "the deployment graph in real time on a recorded rally's camera streams",
        "birdie.launch.hil",
    ),
    Command(
        "eval",
        "evaluations against rig ground truth (eval tracking)",
        "birdie.launch.evaluate_tracking",
    ),
    Command(
        "experiment",
        "the paper's experiments: portfolio, exploration, toy-badminton, wam-badminton",
        "birdie.harness.experiment_cli",
    ),
    Command(
        "learn",
        "risk-sensitive policy search on the WAM in process (or from a log's episodes)",
        "birdie.harness.learn_cli",
    ),
    Command("bench", "run benchmarks and print one JSON object", "birdie.benchmarks.cli"),
)


def _top_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="birdie",
        description="birdie: Zenoh-connected drivers, estimator, controller and learner for a "
        "badminton-playing Barrett WAM, with a MuJoCo sim rig.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="commands:\n"
        + "\n".join(f"  {c.name:<14} {c.help}" for c in COMMANDS)
        + "\n\n'birdie COMMAND --help' shows a command's options.",
    )
    parser.add_argument("--version", action="version", version=f"birdie {__version__}")
    parser.add_argument("command", nargs="?", help="one of the commands below")
    return parser


def _exit_quietly(signum: int, _frame: object) -> None:
    os._exit(128 + signum)


def _quiet_sigint_while_loading() -> object | None:
    """Until the command is imported and parsed, SIGINT exits at once with 130 and no
    traceback (nothing is open yet). The launcher starts children with SIGINT blocked
    (:mod:`birdie.launch.process`): a stop that came during start-up fires here. Returns
    the handler to restore, or None when left alone (not the main thread; SIGINT ignored,
    as for a background job)."""
    if threading.current_thread() is not threading.main_thread():
        return None
    previous = signal.getsignal(signal.SIGINT)
    if previous is not signal.SIG_IGN:
        signal.signal(signal.SIGINT, _exit_quietly)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    return None if previous is signal.SIG_IGN else previous


def main(argv: list[str] | None = None) -> int:
    """Run ``birdie COMMAND ...`` and return the process exit code."""
    previous_sigint = _quiet_sigint_while_loading()
    argv = list(sys.argv[1:] if argv is None else argv)
    by_name = {c.name: c for c in COMMANDS}
    if not argv or argv[0].startswith("-"):
        parser = _top_parser()
        parser.parse_args(argv)
        parser.print_help()
        return 0 if argv else 2
    name, rest = argv[0], argv[1:]
    command = by_name.get(name)
    if command is None:
        print(
            f"birdie: unknown command {name!r}; choose one of: {', '.join(by_name)}",
            file=sys.stderr,
        )
        return 2
    module = importlib.import_module(command.module)
    parser = argparse.ArgumentParser(prog=f"birdie {name}", description=command.help)
    module.add_arguments(parser)
    args = parser.parse_args(rest)
    if previous_sigint is not None:
        signal.signal(signal.SIGINT, previous_sigint)
    try:
        return int(module.run(args) or 0)
    except BirdieError as exc:
        print(f"birdie {name}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
