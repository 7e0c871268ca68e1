"""``birdie hil F.mcap``: the deployment graph in real time, fed by a recorded log.

Replays only the camera images, their CameraCalibration and the TF of a log recorded with
``birdie rally --record-images`` (``birdie replay --restamp``: paced on their stamps, every
stamp moved onto the wall clock by one offset) into tracker, estimator, controller and the
WAM driver at 500 Hz on the kinematic arm, scheduled as ``launch/files/hil.toml`` says (as
``rally.toml`` schedules the same nodes; the router this command hosts runs at the
controller's priority, :mod:`birdie.launch.router_scheduling`). No rig runs, so no referee judges anything: HIL
has no outcomes. When the replay has played the log, the graph is stopped and

- ``DIR/hil.json``: ``latency_ms`` (camera → observation, intercept, first command: p50,
  p99, max, n, histogram; :mod:`birdie.launch.hil_report`), ``driver_loop`` (lateness
  p99 per 10 s window, the worst, missed deadlines), ``frames`` (replayed, processed,
  dropped and why), ``replay`` (the replayer's report: its lateness behind its deadlines,
  what it skipped), the regression against the log (``intercept_differences``,
  ``regression``: :mod:`birdie.launch.hil_regression`), ``cpu_s_per_node``, ``outcomes``
  (null, and why) and the run's settings;
- ``DIR/hil_differences.json``: each difference of the regression;
- ``DIR/hil.mcap``: every key but the camera images (the recorder of ``birdie rally``).

A log without images, without calibrations or TF, or with one camera only is refused with
one line before any process starts.
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from birdie.bus import keys
from birdie.bus.session import RouterHost
from birdie.launch.commands import stop_on_signals
from birdie.launch.cpu_usage import CpuSampler
from birdie.launch.errors import LaunchError
from birdie.launch.hil_log import HilError, check_hil_log, read_streams
from birdie.launch.hil_regression import compare
from birdie.launch.hil_report import LatencyMonitor, driver_windows, frame_accounting
from birdie.launch.output import OutputMux
from birdie.launch.rally import RECORDED, compile_kernels
from birdie.launch.router_scheduling import schedule_router_threads
from birdie.launch.spec import LaunchSpec, load_launch_file
from birdie.launch.states import NodeState
from birdie.launch.supervisor import Supervisor

HIL_LAUNCH = Path(__file__).with_name("files") / "hil.toml"
REPLAY_NODE = "replay"
#: The only keys the replayer may publish: what cameras put on the bus.
REPLAYED = (keys.CAMERA_IMAGES, keys.CAMERA_CALIBRATIONS, keys.TF)
#: After the replay's end, time for the last frames to go through and statuses to come [s].
SETTLE_S = 1.5
NO_OUTCOMES = (
    "none: HIL has no rig, so no truth and no referee; the controller's rig referee hears "
    "nothing, and no serve is judged"
)


def hil_spec(base: LaunchSpec, log: Path, out: Path, *, rate: float) -> LaunchSpec:
    """The launch of ``base`` with the replay node given the log, the rate, the replayed
    keys and its report file, and the recorder (no images)."""
    try:
        replay = base.node(REPLAY_NODE)
    except LaunchError as exc:
        raise HilError(f"{base.source} has no node named {REPLAY_NODE!r}: {exc}") from exc
    argv = (
        *replay.argv,
        "--rate",
        str(rate),
        "--report",
        str((out / "replay.json").resolve()),
        "--keys",
        *REPLAYED,
        "--",
        str(log.resolve()),
    )
    nodes = tuple(replace(n, argv=argv) if n is replay else n for n in base.nodes)
    return replace(base, nodes=nodes).with_recorder(out / "hil.mcap", RECORDED)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("log", help="MCAP log recorded with `birdie rally --record-images`")
    parser.add_argument("--rate", type=float, default=1.0, help="replay time scale (1.0)")
    parser.add_argument("--out", default="out/hil", help="output directory")
    parser.add_argument("--launch", default=None, help="launch file of the graph (hil.toml)")
    parser.add_argument("--router", default="tcp/127.0.0.1:7447", help="router endpoint to host")
    parser.add_argument("--timeout", type=float, default=600.0, help="wall-clock limit [s] (600)")


def run(args: argparse.Namespace) -> int:
    if not args.rate > 0:
        raise HilError(f"--rate must be > 0 (1.0: real time), got {args.rate}")
    log = Path(args.log)
    found = check_hil_log(log)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "replay.json").unlink(missing_ok=True)
    spec = hil_spec(load_launch_file(args.launch or HIL_LAUNCH), log, out, rate=args.rate)
    compile_kernels()
    output = OutputMux()
    started = time.monotonic()
    with RouterHost(args.router) as host:
        # In real time, as the controller (benchmarks/tracking_latency does the same).
        router = schedule_router_threads(spec.node("controller").realtime_priority or 25)
        output.launcher(f"hil: router threads {router}")
        monitor = LatencyMonitor(host.session)
        supervisor = Supervisor(spec, session=host.session, router=args.router, output=output)
        sampler = CpuSampler(lambda: [(r.name, r.pid) for r in supervisor.reports()])
        sampler.start()
        watcher = threading.Thread(
            target=_watch, args=(supervisor, sampler, args.timeout, output), daemon=True
        )
        watcher.start()
        with stop_on_signals(supervisor):
            result = supervisor.run()
        sampler.stop()
    wall_s = time.monotonic() - started
    summary = _summary(log, out, monitor, sampler.per_node())
    summary.update(
        cameras=list(found.cameras),
        log_truncated=found.truncated,
        rate=args.rate,
        wall_s=round(wall_s, 1),
        launch_exit_code=result.exit_code,
        stop_reason=result.stop_reason,
        cpu_dma_latency=supervisor.cpu_latency,
        router_scheduling=router,
        scheduling={r.name: r.scheduling for r in result.nodes},
    )
    differences = summary.pop("_differences")
    (out / "hil_differences.json").write_text(json.dumps(differences, indent=2) + "\n")
    (out / "hil.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(
        json.dumps(
            {
                "frames": summary["frames"]["replayed"],
                "intercept_differences": summary["intercept_differences"],
                "camera_to_intercept_p99_ms": summary["latency_ms"]["camera_to_intercept"]["p99"],
            }
        ),
        flush=True,
    )
    print(f"hil: wrote {out / 'hil.json'} and {out / 'hil.mcap'}", file=sys.stderr)
    played = summary["replay"] is not None
    return 0 if played and result.exit_code == 0 else 1


def _summary(
    log: Path, out: Path, monitor: LatencyMonitor, cpu: dict[str, float]
) -> dict[str, Any]:
    report_file = out / "replay.json"
    replay = json.loads(report_file.read_text()) if report_file.exists() else None
    offset = replay["offset_ns"] if replay else 0
    recorded, hil = read_streams(log), read_streams(out / "hil.mcap")
    frames, dropped = frame_accounting(
        recorded.frames,
        hil.frames,
        offset_ns=offset,
        replayed=sum(
            n for key, n in (replay or {}).get("sent_per_key", {}).items() if key.endswith("/image")
        ),
        replay_skipped=(replay or {}).get("skipped", {}),
        tracker_status=hil.tracker_status,
    )
    regression = compare(
        (recorded.observations, recorded.intercepts),
        (hil.observations, hil.intercepts),
        offset_ns=offset,
        dropped_stamps_ns=dropped,
        serve_stamps_ns=recorded.serve_stamps,
    )
    counts = regression.counts()
    return {
        "log": str(log),
        "outcomes": None,
        "referee": NO_OUTCOMES,
        "latency_ms": monitor.summary(),
        "driver_loop": driver_windows(hil.wam_status),
        "frames": frames,
        "intercept_differences": counts["intercept_differences"],
        "regression": {
            **counts,
            "time_rule_intercepts": regression.time_rule_intercepts,
            "tolerance": "bit for bit after the stamp offset; a difference after a dropped "
            "frame, or after a late frame of its serve, is counted as explained by it",
        },
        "replay": replay,
        "cpu_s_per_node": cpu,
        "_differences": regression.differences,
    }


def _watch(supervisor: Supervisor, sampler: CpuSampler, timeout: float, output: OutputMux) -> None:
    """Stop the graph once the replay has exited (after SETTLE_S), or at the timeout."""
    start = time.monotonic()
    while time.monotonic() - start < timeout:
        time.sleep(0.5)
        reports = {r.name: r for r in supervisor.reports()}
        replay = reports.get(REPLAY_NODE)
        if replay is not None and replay.state in (NodeState.EXITED, NodeState.FAILED):
            output.launcher(f"hil: the replay has {replay.state}; stopping in {SETTLE_S} s")
            time.sleep(SETTLE_S)
            sampler.sample()
            supervisor.request_stop(f"replay {replay.state}")
            return
    sampler.sample()
    supervisor.request_stop(f"hil timeout after {timeout:.0f} s")
