"""``birdie view``: a Foxglove WebSocket server on the live bus, with a 3D scene of the rally.

Joins a running graph (``--connect ENDPOINT``, e.g. the router of ``birdie rally --router
tcp/127.0.0.1:7447``) as a Zenoh *client* of its router, so the nodes' own links are
untouched, and serves on ``ws://HOST:PORT`` (loopback by default) every key of ``--keys``
as a channel with its protobuf schema, camera images thinned to ``--image-hz``, and the
scene of :mod:`birdie.launch.view_bridge` (``view/scene``, ``view/tf``). Open it in
Foxglove with "Open connection" → ``ws://127.0.0.1:8765``, and load the layout
``docs/foxglove_layout.json``. Runs until Ctrl-C or SIGTERM (or ``--duration``), then
prints what it served.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
import time

import foxglove

from birdie.bus import keys
from birdie.bus.errors import BusConfigError
from birdie.bus.session import SessionOptions, add_session_arguments, open_session
from birdie.launch.view_bridge import BusBridge, ViewConfig, ViewError
from birdie.launch.view_scene import SceneConfig

DEFAULT_PORT = 8765


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Flags of ``birdie view``."""
    parser.add_argument("--port", type=int, default=DEFAULT_PORT, help="WebSocket port (0: any)")
    parser.add_argument(
        "--host", default="127.0.0.1", help="address to serve on (default loopback only)"
    )
    parser.add_argument(
        "--keys",
        nargs="+",
        default=[keys.ALL],
        metavar="KEYEXPR",
        help=f"key expressions to serve (default {keys.ALL})",
    )
    parser.add_argument(
        "--image-hz", type=float, default=10.0, help="camera images served per second (10)"
    )
    parser.add_argument(
        "--scene-hz", type=float, default=30.0, help="3D scene updates per second (30)"
    )
    parser.add_argument(
        "--x-hit", type=float, default=None, help="hitting plane before an intercept"
    )
    parser.add_argument("--duration", type=float, default=None, metavar="S", help="stop after S s")
    add_session_arguments(parser)


def config_from_args(args: argparse.Namespace) -> ViewConfig:
    """ViewConfig from the command line (ViewError on a bad value)."""
    if not 0 <= args.port <= 65535:
        raise ViewError(f"--port must be in [0, 65535], got {args.port}")
    if args.duration is not None and not args.duration > 0:
        raise ViewError(f"--duration must be > 0 [s], got {args.duration}")
    scene = SceneConfig() if args.x_hit is None else SceneConfig(x_hit=args.x_hit)
    return ViewConfig(
        keyexprs=tuple(args.keys),
        image_hz=args.image_hz,
        scene_hz=args.scene_hz,
        scene=scene,
    )


def run(args: argparse.Namespace) -> int:
    """Serve until stopped; print what was served as one JSON line on stderr."""
    config = config_from_args(args)
    options = SessionOptions(
        mode="client",
        listen=tuple(args.listen) if args.listen else None,
        connect=tuple(args.connect) if args.connect else None,
        config_file=args.zenoh_config,
    )
    stop = threading.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, lambda *_: stop.set())
    context = foxglove.Context()
    try:
        server = foxglove.start_server(
            name="birdie", host=args.host, port=args.port, context=context
        )
    except RuntimeError as exc:
        raise ViewError(f"cannot serve on {args.host}:{args.port}: {exc}") from exc
    started = time.monotonic()
    bridge: BusBridge | None = None
    try:
        with open_session(options) as session:
            bridge = BusBridge(session, context, config)
            print(
                f"view: serving {', '.join(config.keyexprs)} on ws://{args.host}:{server.port} "
                f"(images {config.image_hz:g} Hz, scene {config.scene_hz:g} Hz)",
                file=sys.stderr,
                flush=True,
            )
            try:
                stop.wait(args.duration)
            finally:
                bridge.close()
    except BusConfigError as exc:
        raise ViewError(str(exc)) from exc
    finally:
        server.stop()
    assert bridge is not None
    summary = {
        "elapsed_s": round(time.monotonic() - started, 3),
        "received": bridge.received,
        "thinned_images": bridge.thinned,
        "dropped": bridge.dropped,
        "bad_scene_inputs": bridge.bad_inputs,
        "served": dict(sorted(bridge.served.items())),
        "not_served": dict(sorted(bridge.unknown_types.items())),
    }
    print("view: " + json.dumps(summary), file=sys.stderr, flush=True)
    return 0
