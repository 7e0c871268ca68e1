"""``birdie eval tracking``: rig + tracker + estimator in lockstep, scored against the rig's truth.

Hosts a loopback router, starts ``birdie simrig --lockstep`` (participants: tracker and
estimator, ``--serves K --seed S``), ``birdie tracker`` and ``birdie estimator`` in lockstep
(the estimator's drag length is the rig's times ``--drag-error F``) and ``birdie record``,
collects truth, observations, estimates and intercepts, and writes ``DIR/tracking.json``:

- ``observation_error_mm`` {p50, p95, n}: observations vs the truth interpolated to them;
- ``intercept_position_error_mm``, ``intercept_time_error_ms``: "400", "300", "200", "100"
  (ms before the true crossing) → {p50, p95, n, missing};
- ``detection_rate``: in-flight truth samples observed (within half a camera period, 5 cm);
- ``false_track_rate``: tracks confirmed outside every flight, per serve; ``serves``.

The run's MCAP (``DIR/tracking.mcap``) holds every key but the camera images unless
``--record-images`` (two 640×480 cameras at 200 Hz are ≈ 120 MB per simulated second).
Every process runs in its own process group and is stopped (SIGINT, then SIGKILL) on exit.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from birdie.bus import keys
from birdie.bus.pubsub import Received, Subscriber
from birdie.bus.schemas import birdie_pb2
from birdie.bus.session import RouterHost, SessionOptions, open_session
from birdie.estimation import scoring
from birdie.estimation.errors import EstimationError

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


def evaluate_tracking(
    *, serves: int, seed: int, drag_error: float, out: Path, record_images: bool, timeout_s: float
) -> tuple[dict[str, Any], bool]:
    """Run the graph and score it; returns the report and whether the rig finished cleanly."""
    from birdie.simrig.config import RigConfig

    rig = RigConfig()
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    env = {**os.environ, "BIRDIE_ZENOH_ROUTER": endpoint}
    estimator_params = {
        "lockstep": True,
        "upstream": "tracker",
        "flight": {"gravity": rig.gravity, "drag_length": rig.shuttle.aero_length * drag_error},
        "intercept": {"x_hit": rig.x_hit},
    }
    record_keys = (keys.ALL,) if record_images else _RECORDED_KEYS
    with RouterHost(endpoint), open_session(SessionOptions(connect=(endpoint,))) as session:
        streams = _Streams(session)
        processes: list[subprocess.Popen] = []
        try:
            processes.append(
                _start(
                    env, ["record", "-o", str(out / "tracking.mcap"), *record_keys], out, "record"
                )
            )
            processes.append(
                _start(
                    env,
                    ["estimator", "--params-json", json.dumps(estimator_params)],
                    out,
                    "estimator",
                )
            )
            processes.append(
                _start(
                    env,
                    ["tracker", "--params-json", json.dumps({"lockstep": True})],
                    out,
                    "tracker",
                )
            )
            rig_proc = _start(
                env,
                [
                    "simrig",
                    "--lockstep",
                    "--participants",
                    "tracker,estimator",
                    "--serves",
                    str(serves),
                    "--seed",
                    str(seed),
                ],
                out,
                "simrig",
            )
            processes.append(rig_proc)
            try:
                rig_code = rig_proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                rig_code = None
            time.sleep(0.5)
        finally:
            for proc in reversed(processes):
                _stop(proc)
            streams.close()
    report = score(streams, serves_requested=serves)
    report["rig_exit_code"] = rig_code if rig_code is not None else -1
    report["drag_error"] = drag_error
    report["seed"] = seed
    return report, rig_code == 0 and report["serves"] == serves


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
        crossing = scoring.PlaneCrossing(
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


def _start(env: dict[str, str], argv: list[str], out: Path, name: str) -> subprocess.Popen:
    """Start ``birdie ARGV...`` in its own process group, output to DIR/NAME.log."""
    with (out / f"{name}.log").open("w", encoding="utf-8") as log:
        return subprocess.Popen(
            [sys.executable, "-m", "birdie.launch.cli", *argv],
            env=env,
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )


def _stop(proc: subprocess.Popen, timeout_s: float = 5.0) -> None:
    """SIGINT the process group, then SIGKILL it if it has not exited within timeout_s."""
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, signal.SIGINT)
            proc.wait(timeout=timeout_s)
        except ProcessLookupError:
            return
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=timeout_s)


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def _number(value: float) -> float | None:
    return None if value != value else round(float(value), 4)
