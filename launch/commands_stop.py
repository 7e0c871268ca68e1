"""``birdie stop``: stop a detached launch in reverse start order and wait for it.

Exit status: 0 once stopped (or if it was not running), 1 if it did not stop in time.
"""

from __future__ import annotations

import argparse

from birdie.launch.daemon import find_run_dir, stop_run
from birdie.launch.errors import RunDirError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Flags of ``birdie stop``."""
    parser.add_argument("name", nargs="?", help="launch name (default: the only running one)")
    parser.add_argument("--run-dir", metavar="DIR", help="the launch's run directory")
    parser.add_argument(
        "--timeout",
        type=float,
        metavar="S",
        help="how long to wait [s] (default: the launch's worst-case stop plus 10 s)",
    )


def run(args: argparse.Namespace) -> int:
    """Stop one detached launch."""
    run_dir = find_run_dir(args.run_dir, args.name)
    pid = run_dir.supervisor_pid()
    if not stop_run(run_dir, timeout_s=args.timeout):
        print(f"birdie stop: no supervisor is running in {run_dir.path}")
        return 0
    try:
        state = run_dir.read_state()
    except RunDirError:
        print(f"birdie stop: supervisor pid {pid} stopped")
        return 0
    order = ", ".join(state.get("stop_sequence", [])) or "-"
    print(
        f"birdie stop: launch {state.get('launch')} stopped (supervisor pid {pid}, "
        f"exit {state.get('exit_code')}); stop order {order}"
    )
    return 0
