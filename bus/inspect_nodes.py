"""``birdie nodes``: which nodes are alive (liveliness token) and progressing (heartbeat).

A node whose token is present but whose heartbeat is older than ``--stale`` seconds is
shown as STUCK: its process is up (Zenoh's threads keep the token) but its Python code is
not running, e.g. blocked holding the GIL.
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from dataclasses import dataclass

import zenoh

from birdie.bus import keys
from birdie.bus.pubsub import Received, Subscriber
from birdie.bus.schemas.birdie_pb2 import Heartbeat
from birdie.bus.session import SessionOptions, add_session_arguments, open_session


@dataclass
class NodeView:
    """What is known about one node."""

    name: str
    alive: bool
    heartbeat: Heartbeat | None
    heartbeat_age_s: float | None

    def status(self, stale_s: float) -> str:
        """ALIVE, STUCK (token, stale heartbeat), GONE (heartbeat, no token) or NO-HEARTBEAT."""
        if self.alive and self.heartbeat_age_s is not None and self.heartbeat_age_s <= stale_s:
            return "ALIVE"
        if self.alive and self.heartbeat is None:
            return "NO-HEARTBEAT"
        if self.alive:
            return "STUCK"
        return "GONE"


def survey(session: zenoh.Session, listen_s: float) -> list[NodeView]:
    """Query liveliness tokens and listen to heartbeats for ``listen_s`` seconds."""
    beats: dict[str, tuple[Heartbeat, float]] = {}
    lock = threading.Lock()

    def on_beat(received: Received[Heartbeat]) -> None:
        with lock:
            beats[received.message.node] = (received.message, time.monotonic())

    sub = Subscriber(session, keys.HEARTBEATS, Heartbeat, on_beat)
    alive = set()
    for reply in session.liveliness().get(keys.NODES_LIVELINESS, timeout=min(listen_s, 2.0)):
        if reply.ok is not None:
            alive.add(keys.node_name_from_liveliness(str(reply.ok.key_expr)))
    time.sleep(listen_s)
    sub.close()
    now = time.monotonic()
    views = []
    with lock:
        for name in sorted(alive | set(beats)):
            beat = beats.get(name)
            views.append(
                NodeView(
                    name, name in alive, beat[0] if beat else None, now - beat[1] if beat else None
                )
            )
    return views


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--wait", dest="listen_s", type=float, default=1.5, help="listen this long [s]"
    )
    parser.add_argument(
        "--stale", type=float, default=2.0, help="heartbeat older than this is stale [s]"
    )
    add_session_arguments(parser)


def run(args: argparse.Namespace) -> int:
    with open_session(SessionOptions.from_args(args)) as session:
        views = survey(session, args.listen_s)
    if not views:
        print("no birdie nodes found", file=sys.stderr)
        return 1
    print(
        f"{'node':<20} {'status':<13} {'pid':>7} {'state':<9} {'uptime':>8} {'loops':>9} {'missed':>7}"
    )
    for v in views:
        hb = v.heartbeat
        print(
            f"{v.name:<20} {v.status(args.stale):<13} {hb.pid if hb else '-':>7} {hb.state if hb else '-':<9} "
            f"{f'{hb.uptime_s:.0f}s' if hb else '-':>8} {hb.loop_iterations if hb else '-':>9} "
            f"{hb.missed_deadlines if hb else '-':>7}"
        )
    return 0
