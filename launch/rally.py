"""``birdie rally``: the main job — serve shuttles to the simulated WAM and return them.

Starts the full sim graph of ``launch/files/rally.toml`` through the launcher (rig, camera
tracker, estimator, WAM driver on the rig backend, hitting controller, recorder), shows
progress, stops the graph after the last serve's outcome, and writes

- ``DIR/rally.json``: ``serves``, ``returned``, ``return_rate``, ``in_target``,
  ``outcomes`` (count per outcome), ``racket_speed_at_hit`` {mean, std} over hits,
  ``latency_ms`` {camera_to_intercept, camera_to_command: {p50, p99, n}}, ``mode``,
  ``cpu_dma_latency`` (the launch's wake-up latency request), ``router_endpoint``,
  ``security`` ("none" or "mtls"), ``audit`` (``birdie audit``'s verdict on the log) and
  the run's settings;
- ``DIR/rally.mcap``: every key but the camera images (``--record-images`` adds them).

Outcomes come from the rig's truth (``birdie/simrig/truth/outcome``): this command is an
evaluation, one of the consumers truth exists for. ``camera_to_command`` is the wall time
from a camera frame's arrival at the tracker (``source_stamp_ns``, carried through the
observation, intercept and command) to the arrival of the first command planned from it
here, so it is an upper bound on the in-graph latency; ``camera_to_intercept`` the same to
each intercept's arrival here (the estimator's output, as the controller receives it).

``--secure DIR`` runs the same graph in secure mode with the keys of ``birdie keys init
DIR`` (:mod:`birdie.launch.security`): the router listens on ``tls/`` at ``--router``'s
address with mutual authentication and access control, every node joins it as a client
with its own certificate, and this process, which hosts the router, resets the driver.
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from birdie.bus import keys
from birdie.bus.pubsub import Publisher, Received, Subscriber
from birdie.bus.schemas.birdie_pb2 import (
    DriverState,
    DriverStatus,
    Episode,
    Intercept,
    JointCommand,
    Outcome,
    ServeOutcome,
    WamReset,
)
from birdie.bus.security import to_tls
from birdie.bus.session import RouterHost
from birdie.bus.stats import percentile_summary
from birdie.drivers.wam.audit.fk import AuditError
from birdie.drivers.wam.audit.report import audit
from birdie.launch.commands import stop_on_signals
from birdie.launch.errors import LaunchError
from birdie.launch.outdir import prepare_output_dir
from birdie.launch.output import OutputMux
from birdie.launch.security import LaunchSecurity
from birdie.launch.spec import LaunchSpec, NodeSpec, load_launch_file
from birdie.launch.supervisor import Supervisor

DEFAULT_LAUNCH = Path(__file__).with_name("files") / "rally.toml"
LEARN_LAUNCH = Path(__file__).with_name("files") / "learn.toml"
LEARNER_CHECKPOINT = "learner.ckpt"
RECORDED = (
    f"{keys.ROOT}/simrig/**",
    f"{keys.ROOT}/tracker/**",
    f"{keys.ROOT}/estimator/**",
    f"{keys.ROOT}/wam/**",
    f"{keys.ROOT}/controller/**",
    f"{keys.ROOT}/lockstep/**",
    f"{keys.ROOT}/heartbeat/**",
    keys.EPISODE,
    keys.POLICY,
    keys.CAMERA_CALIBRATIONS,
    keys.TF,
)
RETURNED = (Outcome.OUTCOME_RETURNED, Outcome.OUTCOME_IN_TARGET)


class RallyError(LaunchError):
    """The rally could not be set up (bad options, launch file without the rig)."""


class RallyMonitor:
    """Collects serve outcomes and command latencies while the graph runs.

    A driver fault (tracking error, e-stop) latches the arm until someone resets it; in the
    lab an operator does. Here, when a serve ends with the driver in FAULT, the monitor
    puts a ``WamReset`` on ``birdie/wam/reset`` (``reset``, when given) so the driver re-homes before the
    next serve, and reports each fault in rally.json (``driver_faults``); with
    ``reset`` None a fault stays latched.
    """

    def __init__(self, serves: int, reset: Callable[[], None] | None = None) -> None:
        self.serves = serves
        self.outcomes: dict[int, ServeOutcome] = {}
        self.latencies_ms: list[float] = []
        self.intercept_latencies_ms: list[float] = []
        self.done = threading.Event()
        self.driver_faults: list[str] = []
        self._reset = reset
        self._driver: DriverStatus | None = None
        self._driver_loop: dict[str, int] = {}
        self._last_source = 0
        self._lock = threading.Lock()
        self.episodes: list[Episode] = []

    def on_outcome(self, received: Received[ServeOutcome]) -> None:
        with self._lock:
            self.outcomes[received.message.serve_id] = received.message
            if self.serves and len(self.outcomes) >= self.serves:
                self.done.set()
            driver = self._driver
        if driver is not None and driver.state == DriverState.DRIVER_FAULT:
            self.driver_faults.append(
                f"serve {received.message.serve_id}: {'; '.join(driver.faults) or driver.message}"
            )
            if self._reset is not None:
                self._reset()

    def on_episode(self, received: Received[Episode]) -> None:
        with self._lock:
            self.episodes.append(received.message)

    def on_driver_status(self, received: Received[DriverStatus]) -> None:
        values = {c.name: c.value for c in received.message.counters}
        with self._lock:
            self._driver = received.message
            loop = self._driver_loop
            for name in ("lateness_p99_us", "lateness_max_us"):
                if name in values:
                    loop[name] = max(loop.get(name, 0), values[name])
            for name in ("missed_deadlines", "cycles"):
                if name in values:
                    loop[name] = values[name]

    def on_command(self, received: Received[JointCommand]) -> None:
        source = received.message.source_stamp_ns
        if source > 0 and source != self._last_source:
            self._last_source = source
            self.latencies_ms.append((received.recv_ns - source) / 1e6)

    def on_intercept(self, received: Received[Intercept]) -> None:
        source = received.message.source_stamp_ns
        if source > 0:
            self.intercept_latencies_ms.append((received.recv_ns - source) / 1e6)

    def returned(self) -> int:
        with self._lock:
            return sum(o.outcome in RETURNED for o in self.outcomes.values())

    def summary(self) -> dict[str, Any]:
        """The rally.json numbers."""
        with self._lock:
            outcomes = list(self.outcomes.values())
        names = Counter(Outcome.Name(o.outcome).removeprefix("OUTCOME_").lower() for o in outcomes)
        speeds = np.array([o.racket_speed_at_hit for o in outcomes if o.racket_speed_at_hit > 0])
        returned = sum(o.outcome in RETURNED for o in outcomes)
        return {
            "serves": len(outcomes),
            "returned": returned,
            "return_rate": returned / len(outcomes) if outcomes else 0.0,
            "in_target": sum(o.outcome == Outcome.OUTCOME_IN_TARGET for o in outcomes),
            "outcomes": dict(sorted(names.items())),
            "racket_speed_at_hit": {
                "mean": float(speeds.mean()) if speeds.size else 0.0,
                "std": float(speeds.std()) if speeds.size else 0.0,
                "n": int(speeds.size),
            },
            "latency_ms": {
                "camera_to_intercept": percentile_summary(self.intercept_latencies_ms, empty=0.0),
                "camera_to_command": percentile_summary(self.latencies_ms, empty=0.0),
            },
            "driver_faults": list(self.driver_faults),
            "driver_loop": self.driver_loop(),
            "per_serve": [
                {
                    "serve_id": int(o.serve_id),
                    "outcome": int(o.outcome),
                    "returned": o.outcome in RETURNED,
                }
                for o in sorted(outcomes, key=lambda o: o.serve_id)
            ],
            "learning": self.learning(),
        }

    def learning(self) -> dict[str, Any]:
        """The episodes: policy versions played, and the mean-action (evaluation) serves'
        return rate in the first and the last third of the run (the evaluation curve)."""
        with self._lock:
            episodes = list(self.episodes)
        evaluation = [e for e in episodes if e.evaluation]
        third = len(evaluation) // 3
        first, last = evaluation[:third], evaluation[len(evaluation) - third :]

        def rate(items: list[Episode]) -> float | None:
            return sum(e.outcome in RETURNED for e in items) / len(items) if items else None

        return {
            "episodes": len(episodes),
            "policy_versions": sorted({int(e.policy_version) for e in episodes}),
            "evaluation_serves": len(evaluation),
            "evaluation_return_rate_first_third": rate(first),
            "evaluation_return_rate_last_third": rate(last),
            "evaluation": [
                {
                    "serve_id": int(e.serve_id),
                    "policy_version": int(e.policy_version),
                    "returned": e.outcome in RETURNED,
                    "reward": float(e.reward),
                }
                for e in evaluation
            ],
        }

    def driver_loop(self) -> dict[str, int]:
        """The driver's 500 Hz loop over the run, from its statuses: the worst lateness p99
        of any status's window (an upper bound of the whole run's p99: every cycle lies in
        some window) and the worst lateness [µs], missed deadlines and cycles. Empty in
        lockstep, where the loop follows the rig's ticks and has no deadlines."""
        with self._lock:
            loop = dict(self._driver_loop)
        if "lateness_p99_us" not in loop:
            return {}
        return {
            "lateness_p99_us_worst_window": loop["lateness_p99_us"],
            "lateness_max_us": loop.get("lateness_max_us", 0),
            "missed_deadlines": loop.get("missed_deadlines", 0),
            "cycles": loop.get("cycles", 0),
        }


def normally_scheduled(node: NodeSpec) -> NodeSpec:
    """``node`` without real-time scheduling, for lockstep: the barrier paces the run, not
    the clock, so SCHED_FIFO buys nothing there and would only starve the rest of the
    machine. Drops the launch file's ``realtime_priority`` and the WAM driver's request for
    its loop thread (the ``realtime_priority`` param)."""
    params = dict(node.params)
    if "realtime_priority" in params or node.name == "wam":
        params["realtime_priority"] = 0
    return replace(node, realtime_priority=0, params=params)


def controller_policy_params(policy: str | Path) -> dict[str, Any]:
    """The controller's parameters for a policy file: the file, and the stroke it names
    (its ProMP and timing), checked before any process starts (RallyError: one line)."""
    from birdie.harness.policy_file import PolicyFileError, check_policy_file

    path = Path(policy).resolve()
    try:
        loaded = check_policy_file(path)
    except PolicyFileError as error:
        raise RallyError(str(error)) from error
    params: dict[str, Any] = {"policy": str(path)}
    if loaded.stroke_path is not None:
        params["stroke"] = str(loaded.stroke_path)
        params["duration_s"], params["hit_phase"] = loaded.stroke_timing
    return params


def rally_spec(
    base: LaunchSpec, args: argparse.Namespace, out: Path, *, policy_params: dict | None = None
) -> LaunchSpec:
    """The launch with the rig's serve options, the controller's policy (and, learning, the
    learner's settings) and the recorder of this run."""
    learning = getattr(args, "learn", False)
    try:
        rig = base.node("simrig")
    except LaunchError as exc:
        raise RallyError(f"{base.source} has no node named 'simrig': {exc}") from exc
    rig_args = [
        "--serves",
        str(args.serves),
        "--seed",
        str(args.seed),
        "--serve-mode",
        args.serve_mode,
    ]
    params = dict(rig.params)
    if args.lockstep:
        rig_args += ["--lockstep"]
    nodes = []
    for node in base.nodes:
        node_params = dict(node.params)
        if "lockstep" in node_params:
            node_params["lockstep"] = bool(args.lockstep)
        if node.name == "controller":
            node_params.update(policy_params or {})
            node_params["reward"] = getattr(args, "reward", "paper")
            if learning:
                node_params["learn_batch"] = args.batch
        if node.name == "learner":
            node_params.update(
                start=(policy_params or {}).get("policy", node_params.get("start")),
                checkpoint=str((out / LEARNER_CHECKPOINT).resolve()),
                algorithm=args.algorithm,
                gamma=args.gamma,
                batch=args.batch,
                seed=args.seed,
                options=learner_options(args.algorithm),
            )
        if node is rig:
            node = replace(node, argv=(*node.argv, *rig_args), params={**params, **node_params})
        else:
            node = replace(node, params=node_params)
        if args.lockstep:
            node = normally_scheduled(node)
        nodes.append(node)
    recorded = (*RECORDED, keys.CAMERA_IMAGES) if args.record_images else RECORDED
    if learning:
        recorded = (*recorded, f"{keys.ROOT}/learner/**")
    # The wake-up latency request, like SCHED_FIFO, is for real time (it costs power).
    latency = None if args.lockstep else base.cpu_dma_latency_us
    return replace(base, nodes=tuple(nodes), cpu_dma_latency_us=latency).with_recorder(
        out / "rally.mcap", recorded
    )


def compile_kernels() -> None:
    """Compile the estimator's and the detector's numba kernels into their cache before any
    node starts: on a fresh install every node would compile them at once, inside its
    readiness timeout, on a machine that the other nodes' start-up already loads."""
    from birdie.drivers.camera import compiled as camera_kernels
    from birdie.estimation import compiled as estimation_kernels

    estimation_kernels.warm_up()
    camera_kernels.warm_up()


def learner_options(algorithm: str) -> dict[str, float]:
    """The learner node's algorithm options: those ``birdie learn`` uses on the WAM."""
    from birdie.harness.learn import ALGORITHM_OPTIONS

    if algorithm not in ALGORITHM_OPTIONS:
        raise RallyError(
            f"unknown algorithm {algorithm!r}; choose one of {sorted(ALGORITHM_OPTIONS)}"
        )
    return dict(ALGORITHM_OPTIONS[algorithm])


def learning_start(start: str, out: Path, *, seed: int) -> Path:
    """The policy file the controller and the learner start from: ``demo`` (the
    demonstrations' start, written to ``out/start_policy.json`` with its stroke), ``default``
    (the shipped baseline) or a file."""
    if start == "default":
        from birdie.control.policy import DEFAULT_POLICY_PATH

        return DEFAULT_POLICY_PATH
    if start != "demo":
        return Path(start)
    from birdie.harness.episode import EpisodeConfig
    from birdie.harness.policy_file import save_policy_file
    from birdie.harness.start_policy import demo_start

    begun = demo_start(EpisodeConfig(), seed=seed)
    return save_policy_file(
        out / "start_policy.json",
        begun.policy,
        begun.promp,
        duration_s=begun.timing[0],
        hit_phase=begun.timing[1],
        provenance={"start": "demo", "seed": seed},
    )


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--serves", type=int, default=20, help="serves to play (>= 1)")
    parser.add_argument("--seed", type=int, default=0, help="rig seed (serves, camera noise)")
    parser.add_argument("--out", default="out/rally", help="output directory")
    parser.add_argument(
        "--lockstep", action="store_true", help="lockstep (deterministic, slower than real time)"
    )
    parser.add_argument("--serve-mode", choices=("random", "fixed"), default="random")
    parser.add_argument(
        "--policy", help="policy file for the controller (default: the shipped policy)"
    )
    parser.add_argument(
        "--launch", default=None, help="launch file of the graph (rally.toml; learn.toml)"
    )
    parser.add_argument("--reward", choices=("paper", "tradeoff"), default="paper")
    learn = parser.add_argument_group("learning in the graph (--learn: launch/files/learn.toml)")
    learn.add_argument("--learn", action="store_true", help="add the learner node")
    learn.add_argument("--algorithm", default="npg", help="ppo, pg, npg, reps or rwr (npg)")
    learn.add_argument("--gamma", type=float, default=0.0, help="risk factor γ (0)")
    learn.add_argument("--start", default="demo", help="demo, default or a policy file (demo)")
    learn.add_argument("--batch", type=int, default=10, help="episodes per update (10)")
    parser.add_argument("--router", default="tcp/127.0.0.1:7447", help="router endpoint to host")
    parser.add_argument(
        "--secure",
        metavar="DIR",
        help="secure mode with the keys in DIR (birdie keys init DIR): mTLS and access control",
    )
    parser.add_argument("--record-images", action="store_true", help="also record camera images")
    parser.add_argument(
        "--timeout", type=float, default=None, help="wall-clock limit [s] (default 60 + 20/serve)"
    )


def run(args: argparse.Namespace) -> int:
    if args.serves < 1:
        raise RallyError(f"--serves must be >= 1, got {args.serves}")
    if args.learn and args.batch < 1:
        raise RallyError(f"--batch must be >= 1, got {args.batch}")
    out = prepare_output_dir(Path(args.out))
    launch = args.launch or str(LEARN_LAUNCH if args.learn else DEFAULT_LAUNCH)
    if args.learn:
        policy_params = controller_policy_params(
            args.policy or learning_start(args.start, out, seed=args.seed)
        )
        for stale in (out / LEARNER_CHECKPOINT, out / f"{LEARNER_CHECKPOINT}.tmp"):
            stale.unlink(missing_ok=True)
    else:
        policy_params = controller_policy_params(args.policy) if args.policy else None
    spec = rally_spec(load_launch_file(launch), args, out, policy_params=policy_params)
    router, security = args.router, None
    if args.secure:
        router = to_tls(args.router)
        spec = replace(spec, router=router, security=LaunchSecurity(keys_dir=Path(args.secure)))
        security = spec.security.router()
    compile_kernels()
    timeout = args.timeout or 60.0 + 20.0 * args.serves * (3.0 if args.lockstep else 1.0)
    output = OutputMux()
    with RouterHost(router, security=security) as host:
        session = host.session

        reset_pub = Publisher(session, keys.WAM_RESET, WamReset)

        def reset_driver() -> None:
            output.launcher("rally: the driver is in FAULT after a serve; resetting it")
            reset_pub.put(
                WamReset(
                    stamp_ns=time.time_ns(),
                    requester="rally",
                    reason="the driver was in FAULT at the end of a serve",
                )
            )

        monitor = RallyMonitor(args.serves, reset=reset_driver)
        Subscriber(session, keys.SIMRIG_TRUTH_OUTCOME, ServeOutcome, monitor.on_outcome)
        Subscriber(session, keys.WAM_STATUS, DriverStatus, monitor.on_driver_status)
        Subscriber(session, keys.WAM_COMMAND, JointCommand, monitor.on_command)
        Subscriber(session, keys.ESTIMATOR_INTERCEPT, Intercept, monitor.on_intercept, direct=True)
        Subscriber(session, keys.EPISODE, Episode, monitor.on_episode)
        supervisor = Supervisor(spec, session=session, router=router, output=output)
        watcher = threading.Thread(
            target=_watch, args=(monitor, supervisor, timeout, output), daemon=True
        )
        watcher.start()
        with stop_on_signals(supervisor):
            result = supervisor.run()
    summary = monitor.summary()
    summary.update(
        mode="lockstep" if args.lockstep else "realtime",
        serve_mode=args.serve_mode,
        seed=args.seed,
        serves_requested=args.serves,
        launch_exit_code=result.exit_code,
        stop_reason=result.stop_reason,
        cpu_dma_latency=supervisor.cpu_latency,
        router_endpoint=router,
        security="mtls" if security is not None else "none",
    )
    summary["audit"] = audit_verdict(out / "rally.mcap")
    (out / "rally.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(
        json.dumps({k: summary[k] for k in ("serves", "returned", "return_rate", "in_target")}),
        flush=True,
    )
    print(f"rally: wrote {out / 'rally.json'} and {out / 'rally.mcap'}", file=sys.stderr)
    print(f"rally: audit {json.dumps(summary['audit'])}", file=sys.stderr)
    complete = summary["serves"] == args.serves
    return 0 if complete and result.exit_code == 0 else 1


def audit_verdict(log: Path) -> dict[str, Any]:
    """``birdie audit``'s verdict on the rally's log, for rally.json."""
    try:
        report = audit(log)
    except AuditError as exc:
        return {"verdict": "error", "error": str(exc)}
    failed = [c.name for c in report.checks if c.passed is False]
    return {"verdict": report.verdict, "failed": failed, "setpoints": report.setpoints}


def _watch(
    monitor: RallyMonitor, supervisor: Supervisor, timeout: float, output: OutputMux
) -> None:
    start = time.monotonic()
    shown = -1
    while not monitor.done.wait(1.0):
        if time.monotonic() - start > timeout:
            supervisor.request_stop(f"rally timeout after {timeout:.0f} s")
            return
        count = len(monitor.outcomes)
        if count != shown:
            output.launcher(
                f"rally: {count}/{monitor.serves} serves, {monitor.returned()} returned"
            )
            shown = count
    output.launcher(
        f"rally: {monitor.serves}/{monitor.serves} serves, {monitor.returned()} returned"
    )
    time.sleep(1.0)
    supervisor.request_stop("all serves played")
