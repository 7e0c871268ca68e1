"""``birdie status``: the nodes of a detached launch — state, pid, restarts, liveliness.

Exit status: 0 while the supervisor runs, 1 when it does not (the last recorded state is
still shown).
"""

from __future__ import annotations

import argparse
import json
import time

from birdie.bus.session import SessionOptions, add_session_arguments
from birdie.launch.daemon import RunStatus, find_run_dir, query_status


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Flags of ``birdie status``."""
    parser.add_argument("name", nargs="?", help="launch name (default: the only running one)")
    parser.add_argument("--run-dir", metavar="DIR", help="the launch's run directory")
    parser.add_argument("--json", action="store_true", help="print the status as JSON")
    add_session_arguments(parser)


def run(args: argparse.Namespace) -> int:
    """Print the status of one detached launch."""
    run_dir = find_run_dir(args.run_dir, args.name)
    options = None
    if args.connect or args.zenoh_config:
        options = SessionOptions(
            mode="client",
            listen=tuple(args.listen) if args.listen else None,
            connect=tuple(args.connect) if args.connect else None,
            config_file=args.zenoh_config,
        )
    status = query_status(run_dir, options)
    if args.json:
        print(json.dumps(_as_json(status), indent=2))
    else:
        print(_as_table(status))
    return 0 if status.running else 1


def _as_json(status: RunStatus) -> dict:
    nodes = [
        {**node, "liveliness": node["name"] in status.live_nodes}
        for node in status.state.get("nodes", [])
    ]
    return {
        **status.state,
        "run_dir": str(status.run_dir.path),
        "supervisor_running": status.running,
        "nodes": nodes,
    }


def _as_table(status: RunStatus) -> str:
    state = status.state
    supervisor = "running" if status.running else "not running"
    exit_code = state.get("exit_code")
    if not status.running and exit_code is not None:
        supervisor += f", exit {exit_code}"
    latency = state.get("cpu_dma_latency", "not requested")
    lines = [
        f"launch {state.get('launch')}: {state.get('phase')} (supervisor pid "
        f"{status.supervisor_pid}, {supervisor}); router {state.get('router')}"
        + (f"; cpu wake-up latency {latency}" if latency != "not requested" else ""),
        f"run dir {status.run_dir.path}",
        f"{'NODE':<16} {'STATE':<9} {'PID':>7} {'RESTARTS':>8} {'EXIT':>5} {'LIVE':<4} "
        f"{'UP':>8}  NOTE",
    ]
    now = time.time()
    for node in state.get("nodes", []):
        running = node["state"] in ("starting", "ready", "stopping")
        up = f"{now - node['started_at']:.0f} s" if running and node["started_at"] else "-"
        live = "yes" if node["name"] in status.live_nodes else "no" if status.running else "-"
        exit_code = "-" if node["exit_code"] is None else str(node["exit_code"])
        pid = str(node["pid"]) if node["pid"] else "-"
        scheduling = node.get("scheduling", "normal")
        note = "; ".join(
            n for n in (node["reason"], "" if scheduling == "normal" else scheduling) if n
        )
        lines.append(
            f"{node['name']:<16} {node['state']:<9} {pid:>7} {node['restarts']:>8} "
            f"{exit_code:>5} {live:<4} {up:>8}  {note}"
        )
    return "\n".join(lines)
