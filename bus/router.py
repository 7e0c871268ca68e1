"""``birdie router``: host the embedded Zenoh router of a single-machine graph.

``birdie launch`` hosts one itself; this command is for running nodes by hand.
"""

from __future__ import annotations

import argparse
import signal
import threading

from birdie.bus.session import RouterHost, router_endpoint


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--listen",
        default=None,
        metavar="ENDPOINT",
        help=f"endpoint to listen on (default {router_endpoint()})",
    )
    parser.add_argument(
        "--zenoh-config", metavar="FILE", help="Zenoh JSON5 config layered over the defaults"
    )


def run(args: argparse.Namespace) -> int:
    stop = threading.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.set())
    with RouterHost(args.listen, config_file=args.zenoh_config) as host:
        print(f"router: listening on {host.endpoint} (multicast scouting off)", flush=True)
        stop.wait()
    return 0
