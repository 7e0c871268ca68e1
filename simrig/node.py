"""``birdie simrig``: the sim rig node (WAM, racket, shuttle, serve machine, cameras) on the bus.

Publishes (keys of :mod:`birdie.bus.keys`):

- ``birdie/simrig/wam/state`` foxglove.JointStates, every control tick (2 ms): the raw
  joint readings (position, velocity, servo torque) of the simulated WAM;
- ``birdie/simrig/clock`` birdie.Clock, every tick, after everything stamped up to it;
- ``birdie/camera/{id}/image`` foxglove.RawImage mono8 per camera frame, stamped at
  mid-exposure (dropped frames of the camera model are not sent, and counted);
- ``birdie/camera/{id}/calibration`` foxglove.CameraCalibration, ``birdie/tf``
  foxglove.FrameTransforms (world → camera_{id}), ``birdie/simrig/scene`` static
  SceneUpdate: re-sent every ``latch_period_s`` of sim time for late joiners;
- ``birdie/simrig/scene`` dynamic SceneUpdate (shuttle, racket head, arm) at ``scene_hz``;
- ``birdie/simrig/truth/{shuttle,racket}`` ShuttleTruth / RacketTruth at ``truth_hz``,
  ``.../hit`` HitEvent, ``.../serve`` ServeStart, ``.../outcome`` ServeOutcome as they
  happen (truth is for tests, evaluation and the referee only);
- ``birdie/simrig/status`` birdie.DriverStatus at ``status_hz``, and whenever a command
  is rejected or a lockstep acknowledgement is missed (faults with their reason).

Subscribes ``birdie/simrig/wam/command`` (birdie.JointCommand, position and velocity (7,)),
and in lockstep ``birdie/lockstep/ack/*``.

Time: the node clock's stamps are ``epoch + rig time``. In real time (the default) the
epoch is the wall clock at the start, so stamps are comparable with ``time.time_ns()`` of
other processes (latency); the loop sleeps on :class:`~birdie.bus.rate.Rate` to each tick's
deadline, runs late ticks back to back to catch up (counted), and a lag beyond
``max_lag_s`` is a reported fault after which the clock is re-anchored (stamps jump): the
rig never silently slows. In lockstep (``--lockstep``) the epoch is 0 and ticks are gated
by :class:`~birdie.simrig.lockstep.LockstepGate` (the ordering is documented there).

The node exits 0 after the outcome of the last of ``--serves N`` serves (0: never), on
SIGINT/SIGTERM, and with status 3 after a missed lockstep acknowledgement (by default).
"""

from __future__ import annotations

import argparse
import sys
import time

from birdie.bus import keys
from birdie.bus.node import Node, NodeRuntime, add_node_arguments, node_options_from_args, run_node
from birdie.bus.pubsub import Received
from birdie.bus.rate import Rate
from birdie.bus.schemas.birdie_pb2 import Counter, DriverState, DriverStatus, JointCommand
from birdie.simrig.bus_rig import BusRig
from birdie.simrig.lockstep import EXIT_MISSED_ACK, LockstepGate
from birdie.simrig.node_config import SimRigNodeConfig

#: Shortest wall time between two extra status messages sent on a new fault [s].
_FAULT_STATUS_GAP_S = 0.1


class SimRigNode(Node):
    """The rig node (see the module docstring). ``exit_code`` is set when the run ends."""

    def __init__(self, config: SimRigNodeConfig) -> None:
        self.config = config
        self.name = "simrig"
        self.exit_code = 0
        self.gate: LockstepGate | None = None
        self.missing_commands = 0
        self._commander = config.lockstep and config.command_participant in config.participants
        self._faults: dict[str, tuple[str, float]] = {}
        self._seen_rejections = 0
        self._last_status = -float("inf")
        self._cpu_start = 0.0
        self._thread_cpu_start = 0.0
        self._wall_start = 0.0
        self._rate: Rate | None = None
        self.realtime = {"catchup_ticks": 0, "resyncs": 0, "max_lag_us": 0}

    # --- configure ---
    def configure(self, runtime: NodeRuntime) -> None:
        """Build the rig and cameras, declare publishers, the command subscriber, the barrier."""
        self.name = runtime.name
        self.bus = BusRig(self.config, runtime.publisher, epoch_ns=0)
        self.status_pub = runtime.publisher(keys.SIMRIG_STATUS, DriverStatus)
        # The rig checks each command itself (counted, reported in its status).
        runtime.subscriber(
            keys.SIMRIG_WAM_COMMAND,
            JointCommand,
            self._on_command,
            direct=True,
            check_content=False,
        )
        runtime.add_counters(self.counters)
        if self.config.lockstep:
            self.gate = runtime.close_later(
                LockstepGate(
                    runtime.session,
                    self.config.participants,
                    ack_timeout_s=self.config.ack_timeout_s,
                    start_timeout_s=self.config.start_timeout_s,
                    name=self.name,
                )
            )

    def _on_command(self, received: Received[JointCommand]) -> None:
        self.bus.offer_command(received.message)

    # --- run ---
    def run(self, runtime: NodeRuntime) -> None:
        """Run serves until the last outcome, a stop request, or a lockstep fault."""
        self._cpu_start = time.process_time()
        self._thread_cpu_start = time.thread_time()
        self._wall_start = time.monotonic()
        if self.gate is not None:
            self._run_lockstep(runtime)
        else:
            self._run_realtime(runtime)
        self.status_pub.put(self.status_message())
        sys.stderr.write(f"{self.name}: {self.summary()}\n")

    def _run_realtime(self, runtime: NodeRuntime) -> None:
        bus, config = self.bus, self.config
        period_ns = bus.period_ns
        rate = Rate(1e9 / period_ns, spin_s=config.spin_s)
        self._rate = runtime.rate = rate
        origin = rate.next_deadline - rate.period
        bus.epoch_ns = time.time_ns() - round((time.perf_counter() - origin) * 1e9)
        bus.begin()
        bus.publish_clock()
        while not runtime.stopping.is_set() and not bus.finished:
            rate.sleep()
            due = int((time.perf_counter() - origin) * 1e9) // period_ns
            burst = 0
            while bus.tick < due and burst < config.max_catchup_ticks and not bus.finished:
                bus.advance()
                bus.publish_clock()
                burst += 1
            self.realtime["catchup_ticks"] += max(0, burst - 1)
            lag_ns = round((time.perf_counter() - origin) * 1e9) - bus.tick_ns
            self.realtime["max_lag_us"] = max(self.realtime["max_lag_us"], lag_ns // 1000)
            if lag_ns > config.max_lag_s * 1e9:
                self.realtime["resyncs"] += 1
                self._fault(
                    "real time",
                    f"fell {lag_ns / 1e6:.1f} ms behind the wall clock at sim t = "
                    f"{bus.tick_ns / 1e9:.3f} s; clock re-anchored (stamps jump forward)",
                )
                origin += lag_ns * 1e-9
                bus.shift_epoch(lag_ns)
            self._maybe_status()
            runtime.loop_iterations += 1

    def _run_lockstep(self, runtime: NodeRuntime) -> None:
        bus, gate = self.bus, self.gate
        assert gate is not None

        def resend() -> None:
            bus.publish_static()
            bus.publish_state()
            bus.publish_clock()

        bus.begin()
        bus.publish_clock()
        while not runtime.stopping.is_set():
            result = gate.wait(bus.tick, resend, runtime.stopping.is_set)
            if not result.ok:
                if runtime.stopping.is_set():
                    return
                self._fault("lockstep", gate.missed[-1].describe())
                self._maybe_status(force=True)
                if self.config.stop_on_missed_ack:
                    self.exit_code = EXIT_MISSED_ACK
                    return
                continue
            if self._commander and not bus.wait_for_command(
                bus.stamp_ns, self.config.ack_timeout_s
            ):
                self._fault(
                    "lockstep",
                    f"{self.config.command_participant} acknowledged tick {bus.tick} but its "
                    f"command stamped {bus.stamp_ns} ns did not arrive within "
                    f"{self.config.ack_timeout_s} s",
                )
                self.missing_commands += 1
                sys.stderr.write(f"{self.name}: fault: {self._faults['lockstep'][0]}\n")
                self._maybe_status(force=True)
                if self.config.stop_on_missed_ack:
                    self.exit_code = EXIT_MISSED_ACK
                    return
                continue
            if bus.finished:
                return
            bus.advance()
            bus.publish_clock()
            self._maybe_status()
            runtime.loop_iterations += 1

    # --- status ---
    def _fault(self, source: str, text: str) -> None:
        self._faults[source] = (text, time.monotonic())

    def _maybe_status(self, force: bool = False) -> None:
        now = time.monotonic()
        rejections = self.bus.counts["commands_rejected"]
        if rejections != self._seen_rejections:
            self._seen_rejections = rejections
            self._fault(
                "command", f"command rejected, last command held: {self.bus.last_rejection}"
            )
            force = True
        gap = _FAULT_STATUS_GAP_S if force else 1.0 / self.config.status_hz
        if now - self._last_status >= gap:
            self._last_status = now
            self.status_pub.put(self.status_message())

    def cpu_per_sim_s(self) -> float:
        """Process CPU time (all threads) per second of sim time so far [s/s]."""
        sim_s = self.bus.tick_ns * 1e-9
        return (time.process_time() - self._cpu_start) / sim_s if sim_s > 0 else 0.0

    def _loop_cpu_per_sim_s(self, sim_s: float) -> float:
        """CPU time of the calling (rig-loop) thread per second of sim time [s/s]."""
        return (time.thread_time() - self._thread_cpu_start) / sim_s if sim_s > 0 else 0.0

    def counters(self) -> dict[str, int]:
        """Rig, real-time and lockstep counters by name."""
        values = dict(self.bus.counts)
        values["sim_time_ms"] = self.bus.tick_ns // 1_000_000
        values["cpu_us_per_sim_s"] = round(self.cpu_per_sim_s() * 1e6)
        if self._rate is not None:
            values.update(self.realtime)
            values["missed_deadlines"] = self._rate.missed
        if self.gate is not None:
            values["lockstep_missed_acks"] = len(self.gate.missed)
            values["lockstep_missing_commands"] = self.missing_commands
            values["lockstep_unknown_acks"] = self.gate.barrier.unknown_acks
            values["lockstep_resends"] = self.gate.resends
            values["lockstep_wait_us_mean"] = round(
                1e6 * self.gate.wait_s_total / max(1, self.gate.waits)
            )
        return values

    def summary(self) -> str:
        """One line: mode, sim time, wall time, CPU per sim second, lateness, serves."""
        sim_s = self.bus.tick_ns * 1e-9
        wall_s = time.monotonic() - self._wall_start
        counts = self.bus.counts
        text = (
            f"{'lockstep' if self.gate is not None else 'real time'}: {sim_s:.2f} s sim in "
            f"{wall_s:.2f} s wall, CPU {self.cpu_per_sim_s():.3f} s per sim s "
            f"({self._loop_cpu_per_sim_s(sim_s):.3f} in the rig loop), "
            f"{counts['frames_published']} frames, {counts['serves_landed']} serves landed, "
            f"{counts['commands_rejected']} commands rejected"
        )
        if self._rate is not None:
            stats = self._rate.stats()
            text += (
                f", wake-up lateness p50 {stats.p50_us:.0f} us p99 {stats.p99_us:.0f} us, "
                f"{stats.missed} missed deadlines, {self.realtime['catchup_ticks']} catch-up "
                f"ticks, {self.realtime['resyncs']} re-anchors"
            )
        if self.gate is not None:
            text += f", {len(self.gate.missed)} missed acknowledgements"
        return text

    def status_message(self) -> DriverStatus:
        """The rig's current DriverStatus."""
        now = time.monotonic()
        faults = sorted(
            (when, f"{source}: {text}")
            for source, (text, when) in self._faults.items()
            if now - when <= self.config.fault_hold_s
        )
        return DriverStatus(
            stamp_ns=time.time_ns(),
            node=self.name,
            state=DriverState.DRIVER_FAULT if faults else DriverState.DRIVER_RUNNING,
            faults=[text for _, text in faults],
            counters=[
                Counter(name=k, value=max(0, int(v))) for k, v in sorted(self.counters().items())
            ],
            last_rejection_reason=self.bus.last_rejection,
            message=self.summary(),
        )


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The node's flags (each overrides the parameter of the same meaning)."""
    add_node_arguments(parser, "simrig")
    group = parser.add_argument_group("rig")
    group.add_argument(
        "--lockstep", action="store_true", default=None, help="gate ticks on the participants"
    )
    group.add_argument(
        "--participants", default=None, help="lockstep participants, e.g. tracker,estimator,wam"
    )
    group.add_argument("--serves", type=int, default=None, help="serves before exit (0: forever)")
    group.add_argument("--seed", type=int, default=None, help="serve machine and camera seed")
    group.add_argument("--serve-mode", default=None, metavar="{random,fixed}")
    group.add_argument("--camera-rate", type=float, default=None, help="camera rate [Hz]")
    group.add_argument(
        "--no-cameras", action="store_true", default=None, help="physics and truth only"
    )
    group.add_argument(
        "--ack-timeout", type=float, default=None, help="lockstep acknowledgement timeout [s]"
    )


def config_from_args(args: argparse.Namespace, params: dict) -> SimRigNodeConfig:
    """The node's settings: ``params`` with the flags of :func:`add_arguments` over them."""
    overrides = {
        "lockstep": args.lockstep,
        "participants": args.participants,
        "serves": args.serves,
        "seed": args.seed,
        "serve_mode": args.serve_mode,
        "camera_rate_hz": args.camera_rate,
        "cameras_enabled": False if args.no_cameras else None,
        "ack_timeout_s": args.ack_timeout,
    }
    return SimRigNodeConfig.from_params(params, overrides)


def run(args: argparse.Namespace) -> int:
    """Run the rig node; the exit status is 0, or 3 after a missed acknowledgement."""
    options = node_options_from_args(args)
    node = SimRigNode(config_from_args(args, dict(options.params)))
    code = run_node(node, options)
    return node.exit_code or code
