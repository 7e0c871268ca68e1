"""``birdie eval tracking``: rig + tracker + estimator in lockstep, scored against the rig's truth.

Hosts a loopback router and runs ``launch/files/tracking.toml`` through the launcher
(:class:`~birdie.launch.supervisor.Supervisor`): ``birdie simrig --lockstep`` (participants:
tracker and estimator, ``--serves K --seed S``), ``birdie tracker`` and ``birdie estimator``
in lockstep (the estimator's drag length is the rig's times ``--drag-error F``) and
``birdie record``; collects truth, observations, estimates and intercepts, stops the graph
once the rig has played its serves, and writes ``DIR/tracking.json``:

- ``observation_error_mm`` {p50, p95, n}: observations vs the truth interpolated to them;
- ``intercept_position_error_mm``, ``intercept_time_error_ms``: "400", "300", "200", "100"
  (ms before the true crossing) → {p50, p95, n, missing};
- ``detection_rate``: in-flight truth samples observed (within half a camera period, 5 cm);
- ``false_track_rate``: tracks confirmed outside every flight, per serve; ``serves``.

The run's MCAP (``DIR/tracking.mcap``) holds every key but the camera images unless
``--record-images`` (two 640×480 cameras at 200 Hz are ≈ 120 MB per simulated second).
The launcher stops the graph in reverse start order (SIGINT, SIGTERM, SIGKILL); its output
goes to stderr with node-name prefixes, the report to stdout.
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from birdie.bus import keys
from birdie.bus.pubsub import Received, Subscriber
from birdie.bus.schemas import birdie_pb2
from birdie.bus.session import RouterHost, free_loopback_port
from birdie.estimation import scoring
from birdie.estimation.errors import EstimationError
from birdie.launch.commands import stop_on_signals
from birdie.launch.output import OutputMux
from birdie.launch.spec import LaunchSpec, load_launch_file
from birdie.launch.states import FINAL_STATES, NodeState
from birdie.launch.supervisor import Supervisor

#: The graph: rig, tracker and estimator in lockstep.
DEFAULT_LAUNCH = Path(__file__).with_name("files") / "tracking.toml"

_CAMERA_PERIOD_NS = 5_000_000
_RECORDED_KEYS = (
    f"{keys.ROOT}/simrig/**",
    f"{keys.ROOT}/tracker/**",
    f"{keys.ROOT}/estimator/**",
    f"{keys.ROOT}/lockstep/**",
    keys.CAMERA_CALIBRATIONS,
    keys.TF,
)


class EvaluationError(EstimationError):
    """The evaluation could not run to the end (a process failed or timed out)."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``tracking`` and its options."""
    parser.add_argument("what", choices=("tracking",), help="what to evaluate")
    parser.add_argument("--serves", type=int, default=10, help="serves to run (>= 1)")
    parser.add_argument("--seed", type=int, default=0, help="rig seed (serves, camera noise)")
    parser.add_argument("--out", default="eval-tracking", help="output directory")
    parser.add_argument(
        "--drag-error", type=float, default=1.0, help="estimator's L / rig's L (e.g. 0.9, 1.1)"
    )
    parser.add_argument("--record-images", action="store_true", help="also record camera images")
    parser.add_argument(
        "--timeout", type=float, default=None, help="wall-clock limit [s] (default 120 + 90/serve)"
    )


def run(args: argparse.Namespace) -> int:
    """Run the evaluation; 0 when every serve ran, else 1 (the JSON is written either way)."""
    if args.serves < 1:
        raise EvaluationError(f"--serves must be >= 1, got {args.serves}")
    if not 0.5 <= args.drag_error <= 2.0:
        raise EvaluationError(f"--drag-error must be in [0.5, 2], got {args.drag_error}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    timeout = args.timeout if args.timeout is not None else 120.0 + 90.0 * args.serves
    report, ok = evaluate_tracking(
        serves=args.serves,
        seed=args.seed,
        drag_error=args.drag_error,
        out=out,
        record_images=args.record_images,
        timeout_s=timeout,
    )
    (out / "tracking.json").write_text(json.dumps(report, indent=2, allow_nan=False) + "\n")
    print(json.dumps(report, indent=2, allow_nan=False))
    return 0 if ok else 1


def tracking_spec(
    base: LaunchSpec, *, serves: int, seed: int, drag_error: float, out: Path, record_images: bool
) -> LaunchSpec:
    """The tracking launch (``launch/files/tracking.toml``) with this run's serves, seed,
    the estimator's drag length (the rig's times ``drag_error``) and its recorder."""
    from birdie.simrig.config import RigConfig

    rig = RigConfig()
    nodes = []
    for node in base.nodes:
        if node.name == "simrig":
            node = replace(
                node,
                argv=(*node.argv, "--serves", str(serves), "--seed", str(seed)),
                params={**node.params, "seed": seed},
            )
        elif node.name == "estimator":
            flight = {"gravity": rig.gravity, "drag_length": rig.shuttle.aero_length * drag_error}
            node = replace(
                node, params={**node.params, "flight": flight, "intercept": {"x_hit": rig.x_hit}}
            )
        nodes.append(node)
    missing = {"simrig", "estimator", "tracker"} - {node.name for node in nodes}
    if missing:
        raise EvaluationError(f"{base.source} has no node named {', '.join(sorted(missing))}")
    recorded = (keys.ALL,) if record_images else _RECORDED_KEYS
    return replace(base, nodes=tuple(nodes)).with_recorder(out / "tracking.mcap", recorded)


def evaluate_tracking(
    *, serves: int, seed: int, drag_error: float, out: Path, record_images: bool, timeout_s: float
) -> tuple[dict[str, Any], bool]:
    """Run the graph through the launcher and score it; returns the report and whether the
    rig finished cleanly. The graph's output goes to stderr with node-name prefixes."""
    spec = tracking_spec(
        load_launch_file(DEFAULT_LAUNCH),
        serves=serves,
        seed=seed,
        drag_error=drag_error,
        out=out,
        record_images=record_images,
    )
    from birdie.launch.rally import compile_kernels

    compile_kernels()
    router = f"tcp/127.0.0.1:{free_loopback_port()}"
    output = OutputMux(sys.stderr)
    with RouterHost(router) as host:
        streams = _Streams(host.session)
        supervisor = Supervisor(spec, session=host.session, router=router, output=output)
        watcher = threading.Thread(
            target=_stop_after_rig, args=(supervisor, timeout_s), daemon=True
        )
        watcher.start()
        try:
            with stop_on_signals(supervisor):
                supervisor.run()
        finally:
            streams.close()
    rig_report = next(r for r in supervisor.reports() if r.name == "simrig")
    rig_code = rig_report.exit_code if rig_report.state == NodeState.EXITED else None
    report = score(streams, serves_requested=serves)
    report["rig_exit_code"] = rig_code if rig_code is not None else -1
    report["drag_error"] = drag_error
    report["seed"] = seed
    return report, rig_code == 0 and report["serves"] == serves


def _stop_after_rig(supervisor: Supervisor, timeout_s: float) -> None:
    """Stop the graph once the rig has finished (its last serve scored) or at the timeout."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        rig = next(r for r in supervisor.reports() if r.name == "simrig")
        if rig.state in FINAL_STATES:
            time.sleep(0.5)  # the last estimates and intercepts are still on their way
            supervisor.request_stop(f"the rig {rig.state} ({rig.reason or 'done'})")
            return
        time.sleep(0.2)
    supervisor.request_stop(f"evaluation timeout after {timeout_s:.0f} s")


def score(streams: _Streams, *, serves_requested: int) -> dict[str, Any]:
    """The report's figures from the collected streams."""
    outcomes = sorted(streams.get("outcome"), key=lambda m: m.serve_id)
    starts = {m.serve_id: m for m in streams.get("serve")}
    intercepts = streams.get("intercept")
    per_serve = []
    flights = []
    for outcome in outcomes:
        start = starts.get(outcome.serve_id)
        launch_ns = start.stamp_ns if start is not None else 0
        flights.append((launch_ns, outcome.stamp_ns))
        if outcome.plane_crossing_stamp_ns == 0:
            continue
        crossing = scoring.TrueCrossing(
            stamp_ns=outcome.plane_crossing_stamp_ns,
            position=np.array(
                (outcome.plane_crossing.x, outcome.plane_crossing.y, outcome.plane_crossing.z)
            ),
        )
        window = [m for m in intercepts if launch_ns <= m.stamp_ns <= crossing.stamp_ns]
        per_serve.append(scoring.intercept_errors(window, crossing))
    observations = streams.get("observation")
    truth = streams.get("truth")
    report: dict[str, Any] = {
        "observation_error_mm": scoring.summary(scoring.observation_errors_mm(observations, truth)),
        **scoring.intercept_report(per_serve),
        "detection_rate": _number(
            scoring.detection_rate(observations, truth, tolerance_ns=_CAMERA_PERIOD_NS // 2)
        ),
        "false_track_rate": _number(
            scoring.false_tracks(streams.get("estimate"), flights) / len(outcomes)
            if outcomes
            else float("nan")
        ),
        "serves": len(outcomes),
        "serves_requested": serves_requested,
        "serves_crossing_plane": len(per_serve),
    }
    return report


class _Streams:
    """Every message of the scored keys, collected on Zenoh's threads."""

    _KEYS: ClassVar[dict[str, tuple[str, type]]] = {
        "truth": (keys.SIMRIG_TRUTH_SHUTTLE, birdie_pb2.ShuttleTruth),
        "serve": (keys.SIMRIG_TRUTH_SERVE, birdie_pb2.ServeStart),
        "outcome": (keys.SIMRIG_TRUTH_OUTCOME, birdie_pb2.ServeOutcome),
        "observation": (keys.TRACKER_BALL, birdie_pb2.BallObservation),
        "estimate": (keys.ESTIMATOR_BALL, birdie_pb2.BallEstimate),
        "intercept": (keys.ESTIMATOR_INTERCEPT, birdie_pb2.Intercept),
    }

    def __init__(self, session: Any) -> None:
        self._lock = threading.Lock()
        self._messages: dict[str, list[Any]] = {name: [] for name in self._KEYS}
        self._subscribers = [
            Subscriber(session, key, message_type, self._collector(name))
            for name, (key, message_type) in self._KEYS.items()
        ]

    def _collector(self, name: str) -> Callable[[Received[Any]], None]:
        def collect(received: Received[Any]) -> None:
            with self._lock:
                self._messages[name].append(received.message)

        return collect

    def get(self, name: str) -> list[Any]:
        """A copy of the messages collected under name."""
        with self._lock:
            return list(self._messages[name])

    def close(self) -> None:
        """Stop collecting."""
        for subscriber in self._subscribers:
            subscriber.close()


def _number(value: float) -> float | None:
    return None if value != value else round(float(value), 4)
