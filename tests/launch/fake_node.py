"""A stand-in birdie node for the launcher's tests, run as a plain command.

It opens a session with birdie's defaults (so it connects to ``$BIRDIE_ZENOH_ROUTER``),
declares the liveliness token of ``$BIRDIE_NODE_NAME`` and sleeps until SIGINT/SIGTERM.
Flags make the misbehaving variants the tests need; ``--events FILE`` appends one line per
life event (``<name> <event> <pid> <time_ns>``) so a test can check orders across processes.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import threading
import time

from birdie.bus import keys
from birdie.bus.session import SessionOptions, open_session


def _event(path: str | None, name: str, what: str) -> None:
    if path:
        with open(path, "a", encoding="utf-8") as file:
            file.write(f"{name} {what} {os.getpid()} {time.time_ns()}\n")


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--events", default=None)
    parser.add_argument("--ready-delay", type=float, default=0.0)
    parser.add_argument("--no-token", action="store_true")
    parser.add_argument("--ignore-sigint", action="store_true")
    parser.add_argument("--ignore-sigterm", action="store_true")
    parser.add_argument("--exit-after", type=float, default=None)
    parser.add_argument("--exit-code", type=int, default=1)
    parser.add_argument("--grandchild-pid-file", default=None)
    args = parser.parse_args()
    name = os.environ["BIRDIE_NODE_NAME"]
    stop = threading.Event()

    def on_signal(signum: int, _frame: object) -> None:
        _event(args.events, name, f"signal-{signal.Signals(signum).name}")
        stop.set()

    signal.signal(signal.SIGINT, signal.SIG_IGN if args.ignore_sigint else on_signal)
    signal.signal(signal.SIGTERM, signal.SIG_IGN if args.ignore_sigterm else on_signal)
    _event(args.events, name, "start")
    print(f"fake node {name} up, params={os.environ.get('BIRDIE_NODE_PARAMS')}", flush=True)
    grandchild = None
    if args.grandchild_pid_file:
        grandchild = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(600)"])
        with open(args.grandchild_pid_file, "w", encoding="utf-8") as file:
            file.write(str(grandchild.pid))
    with open_session(SessionOptions()) as session:
        if stop.wait(args.ready_delay):
            return 0
        token = None
        if not args.no_token:
            token = session.liveliness().declare_token(keys.node_liveliness(name))
            _event(args.events, name, "token")
        deadline = None if args.exit_after is None else time.monotonic() + args.exit_after
        while not stop.is_set():
            if deadline is not None and time.monotonic() >= deadline:
                _event(args.events, name, f"exit-{args.exit_code}")
                print(f"fake node {name} failing with {args.exit_code}", file=sys.stderr)
                return args.exit_code
            stop.wait(0.05)
        if token is not None:
            token.undeclare()
    _event(args.events, name, "stopped")
    return 0


if __name__ == "__main__":
    sys.exit(main())
