"""``birdie wam``: the WAM joint driver node — state machine, safety filter, backend.

Keys (:mod:`birdie.bus.keys`):

- in ``birdie/wam/command`` (birdie.JointCommand: position, velocity, optional acceleration
  (7,), stamp_ns, seq), read from a bounded queue; each cycle takes the newest;
- in ``birdie/wam/estop``: any put, whatever its payload, latches an e-stop (FAULT);
- in ``birdie/wam/reset``: a valid ``birdie.WamReset`` (requester, reason, a stamp not in
  the future) clears the e-stop or fault once the arm is at a standstill, and the driver
  homes again (commands stamped before the reset are ignored); any other put is dropped
  and counted;
- out ``birdie/wam/state`` foxglove.JointStates of the backend's reading, every cycle;
- out ``birdie/wam/sent`` birdie.JointCommand actually sent to the arm, every cycle;
- out ``birdie/wam/limits`` birdie.WamLimits, the limits, watchdog and keep-out zones it
  enforces, at start and once a second (:mod:`birdie.drivers.wam.limits_message`);
- out ``birdie/wam/status`` birdie.DriverStatus at ``status_hz`` and on every state change
  (:mod:`birdie.drivers.wam.node_status`): state, faults, counters (every rejection reason,
  watchdog stops, ignored commands, filter calculation time p50/p99/max, time from the
  cycle's start (the read) to the send done p50/p99, loop lateness p50/p99/max and missed
  deadlines, GC passes), the last rejection reason and message, the real-time settings
  granted and denied.

Per cycle: read the backend → take the newest command
(:mod:`birdie.drivers.wam.command_intake`) → :class:`DriverStateMachine`
(:mod:`birdie.drivers.wam.states`) and its safety filter → ``backend.send`` → publish the
joint state and what was sent (and the status when due). In lockstep the joint state goes
out right after the read, before waiting for the tick's command, for the commander.
Real time: 500 Hz on :class:`~birdie.bus.rate.Rate` (absolute deadlines), commands judged
on the arm's clock (the rig's stamps, as the controller stamps its commands) or the wall
clock (``clock``). Lockstep (rig backend only): one cycle per rig tick, on the rig's clock,
following :mod:`birdie.drivers.wam.rig_backend`; with ``wait_for_command`` each tick first
waits (up to ``command_timeout_s``) for the commander's command stamped for the tick, so
the same commands give the same arm motion whatever the load. A tick whose joint state does
not come is a backend fault, but its (braking) setpoint is still sent and acknowledged, so
the rig is never left waiting; only before the very first reading is nothing sent.

Real-time hygiene, at the start of the loop, each where the OS permits (recorded in the
status, never fatal): ``gc.freeze()`` + ``gc.disable()``; ``mlockall(MCL_CURRENT |
MCL_FUTURE)`` (``lock_memory``); ``SCHED_FIFO`` at ``realtime_priority`` for the loop's
thread. With the collector off, reference counting still frees all acyclic garbage, but a
reference cycle made by any thread would stay; every ``gc_collect_period_s`` the loop runs
``gc.collect(1)`` right after a cycle's sends and publications (outside the critical part,
its longest pass in ``gc_collect_max_us``, the unreachable objects it found in
``gc_collected``): the young generations hold only what was allocated since the last pass,
so a pass is short, and far rarer than the interpreter's own (every 700 allocations).
Cyclic garbage that survives into the oldest generation waits for the end of the run.

Parameters (launch ``params`` or ``--params-json``; flags override): see
:class:`WamNodeConfig`.
"""

from __future__ import annotations

import argparse
import gc
import logging
import math
import sys
import threading
import time
import weakref

import zenoh
from foxglove_schemas_protobuf.JointStates_pb2 import JointStates

from birdie.bus import keys
from birdie.bus.joint_states import to_joint_states
from birdie.bus.node import Node, NodeRuntime, add_node_arguments, node_options_from_args, run_node
from birdie.bus.pubsub import Received
from birdie.bus.rate import Rate
from birdie.bus.schemas.birdie_pb2 import DriverStatus, JointCommand, WamLimits, WamReset
from birdie.drivers.wam.backend import ArmBackend, ArmReading
from birdie.drivers.wam.barrett_backend import BarrettBackend
from birdie.drivers.wam.command_intake import CommandIntake, command_target
from birdie.drivers.wam.errors import BackendError
from birdie.drivers.wam.kinematic_backend import KinematicBackend
from birdie.drivers.wam.limits_message import limits_message
from birdie.drivers.wam.node_config import (
    BACKENDS,
    CLOCKS,
    WamConfigError,
    WamNodeConfig,
    config_from_args,
)
from birdie.drivers.wam.node_status import StatusReport
from birdie.drivers.wam.realtime import apply_realtime_hygiene, release_gc
from birdie.drivers.wam.rig_backend import RigBackend
from birdie.drivers.wam.states import DriverState as State
from birdie.drivers.wam.states import DriverStateMachine

log = logging.getLogger("birdie.wam")


#: How often the driver re-publishes its limits for late recorders [s].
LIMITS_PERIOD_S = 1.0
#: A reset stamped further ahead of this machine's wall clock is refused [ns].
RESET_MAX_FUTURE_NS = 5_000_000_000


class WamNode(Node):
    """The driver node (see the module docstring)."""

    def __init__(self, config: WamNodeConfig) -> None:
        self.config = config
        self.name = "wam"
        self.machine = DriverStateMachine(config.safety(), config.machine())
        self.backend: ArmBackend | None = None
        self.period_ns = round(1e9 / config.rate_hz)
        self.report = StatusReport(self.machine, config.stats_window)
        self.counts = self.report.counts  # the node writes its own counters straight in
        self.intake: CommandIntake | None = None
        self._estop = threading.Event()
        self._reset = threading.Event()
        self._last_status = -math.inf
        self._last_limits = -math.inf
        self._limits = WamLimits()
        self._last_state: State | None = None
        self._last_gc = time.monotonic()
        self._source_stamp_ns = 0
        self._arm_stamp = (0, time.monotonic_ns())
        self._arm_now_ns = 0

    # --- configure ---
    def configure(self, runtime: NodeRuntime) -> None:
        """Open the backend (fails clearly without it), declare the keys."""
        self.name = runtime.name
        config = self.config
        if config.backend == "rig":
            backend: ArmBackend = RigBackend(
                runtime.session,
                lockstep=config.lockstep,
                participant=config.participant,
                open_timeout_s=config.open_timeout_s,
                state_timeout_s=(
                    config.lockstep_state_timeout_s if config.lockstep else config.state_timeout_s
                ),
            )
        elif config.backend == "kinematic":
            backend = KinematicBackend(config.home_position)
        else:
            backend = BarrettBackend(config.barrett_config or None)
        backend.open()
        self.backend = self.report.backend = backend
        fast = {"express": True, "priority": zenoh.Priority.REAL_TIME, "drop": not config.lockstep}
        self.state_pub = runtime.publisher(keys.WAM_STATE, JointStates, **fast)
        self.sent_pub = runtime.publisher(keys.WAM_SENT, JointCommand, **fast)
        self.status_pub = runtime.publisher(keys.WAM_STATUS, DriverStatus)
        self.limits_pub = runtime.publisher(keys.WAM_LIMITS, WamLimits)
        self._limits = limits_message(config, self.name, 0)
        self.intake = CommandIntake(
            # The safety filter checks each command itself, each reason counted in the
            # status, so the bus checks only its structure.
            runtime.subscriber(
                keys.WAM_COMMAND, JointCommand, queue_size=config.queue_size, check_content=False
            ),
            self.counts,
            config.command_timeout_s if config.lockstep and config.wait_for_command else None,
        )
        counts, latch, reset = self.counts, self._estop, self._reset

        # A plain closure, not a bound method: Zenoh may keep a callback alive past its
        # undeclaration, and it must not keep the node (and its Ruckig objects) with it.
        def on_estop(_sample: zenoh.Sample) -> None:
            counts["estop_requests"] += 1
            latch.set()

        def on_reset(_received: Received[WamReset]) -> None:
            counts["reset_requests"] += 1
            reset.set()

        runtime.close_later(runtime.session.declare_subscriber(keys.WAM_ESTOP, on_estop))
        runtime.subscriber(
            keys.WAM_RESET,
            WamReset,
            on_reset,
            clock=time.time_ns,
            max_future_ns=RESET_MAX_FUTURE_NS,
        )
        # Weakly: the runtime outlives the run in its shutdown timer thread, and a node still
        # alive at exit makes nanobind report its Ruckig objects as leaked.
        counters = weakref.WeakMethod(self.report.counters)
        runtime.add_counters(lambda: counters()() if counters() is not None else {})

    def shutdown(self, runtime: NodeRuntime) -> None:
        """Close the backend."""
        if self.backend is not None:
            self.backend.close()

    # --- run ---
    def run(self, runtime: NodeRuntime) -> None:
        """The control loop until stopped, with the real-time hygiene the OS grants."""
        self.report.granted, self.report.denied = apply_realtime_hygiene(
            self.config.realtime_priority, self.config.lock_memory
        )
        try:
            if self.config.lockstep:
                self._run_lockstep(runtime)
            else:
                self._run_realtime(runtime)
        finally:
            release_gc()
            self.report.timing(refresh=True)
            self._publish_status(force=True)
            sys.stderr.write(f"{self.name}: {self.report.summary()}\n")

    def _run_realtime(self, runtime: NodeRuntime) -> None:
        rate = Rate(self.config.rate_hz, spin_s=self.config.spin_s, window=self.config.stats_window)
        self.report.rate = runtime.rate = rate
        wall = self.config.clock == "wall"
        while not runtime.stopping.is_set():
            rate.sleep()
            self._cycle(time.time_ns() if wall else None)
            runtime.loop_iterations += 1

    def _run_lockstep(self, runtime: NodeRuntime) -> None:
        backend = self.backend
        while not runtime.stopping.is_set():
            clock = backend.next_tick(0.1)
            if clock is None:
                self._publish_status()
                continue
            if clock.period_ns != self.period_ns:
                raise WamConfigError(
                    f"`rate_hz` {self.config.rate_hz} Hz does not match the rig's tick of "
                    f"{clock.period_ns} ns: in lockstep the driver runs one cycle per tick"
                )
            self._cycle(clock.stamp_ns)
            runtime.loop_iterations += 1

    def _cycle(self, now_ns: int | None) -> None:
        """One cycle at ``now_ns`` [ns] (None: on the arm's clock, see :meth:`_arm_now`)."""
        start = time.perf_counter_ns()
        machine, backend = self.machine, self.backend
        reading: ArmReading | None = None
        try:
            reading = backend.read()
        except BackendError as exc:
            self._backend_failed(exc)
        if now_ns is None:
            now_ns = self._arm_now(reading)
        if machine.state is State.DISABLED:
            if reading is None:
                self._publish_status()
                return
            machine.enable(reading, now_ns)
        lockstep = self.config.lockstep
        if reading is not None and lockstep:
            # First in lockstep, so that a commander computing this tick's command sees it.
            self._publish_reading(reading)
        if self._estop.is_set():
            self._estop.clear()
            machine.estop()
        if self._reset.is_set() and reading is not None:
            self._reset.clear()
            counts_key = "resets" if machine.reset(reading, now_ns) else "resets_refused"
            self.counts[counts_key] += 1
        received = self.intake.newest(now_ns)
        command = None if received is None else command_target(received.message)
        cycle = machine.cycle(now_ns, reading, command)
        try:
            sent = backend.send(cycle.setpoint)
        except BackendError as exc:
            self._backend_failed(exc)
            sent = None
        to_send_ns = time.perf_counter_ns() - start
        if cycle.step.accepted and command is not None and cycle.forwarded is command:
            self._source_stamp_ns = int(received.message.source_stamp_ns)
        seq = self.counts["cycles"]
        if reading is not None and not lockstep:
            self._publish_reading(reading)
        if sent is not None:
            self.sent_pub.put(
                JointCommand(
                    stamp_ns=now_ns,
                    seq=seq,
                    position=sent.position.tolist(),
                    velocity=sent.velocity.tolist(),
                    acceleration=sent.acceleration.tolist(),
                    source_stamp_ns=self._source_stamp_ns,
                ),
                stamp_ns=now_ns,
            )
        self.report.record_cycle(cycle.step.calc_ns, to_send_ns)
        changed = cycle.state is not self._last_state
        if changed and cycle.state in (State.READY, State.FAULT):
            # Rare transitions only (a stderr write can block on a full pipe).
            level = logging.WARNING if cycle.state is State.FAULT else logging.INFO
            log.log(level, "%s", self.report.status_message(self.name).message)
        self._publish_status(force=changed)
        self._last_state = cycle.state
        self._maybe_collect()

    def _publish_reading(self, reading: ArmReading) -> None:
        self.state_pub.put(
            to_joint_states(reading.stamp_ns, reading.q, reading.qd, reading.tau),
            stamp_ns=reading.stamp_ns,
        )

    def _arm_now(self, reading: ArmReading | None) -> int:
        """The arm's clock [ns]: the newest reading's stamp plus the wall time since this
        driver first saw it (so a reading that reached this thread late, or a silent arm,
        does not stop the clock), never going backwards."""
        now = time.monotonic_ns()
        if reading is not None and reading.stamp_ns != self._arm_stamp[0]:
            self._arm_stamp = (reading.stamp_ns, now)
        stamp, seen_at = self._arm_stamp
        self._arm_now_ns = max(self._arm_now_ns, stamp + now - seen_at)
        return self._arm_now_ns

    def _backend_failed(self, exc: BackendError) -> None:
        self.counts["backend_errors"] += 1
        if self.machine.state is not State.DISABLED:
            self.machine.backend_failed(str(exc))

    def _maybe_collect(self) -> None:
        period = self.config.gc_collect_period_s
        if period <= 0 or time.monotonic() - self._last_gc < period:
            return
        start = time.perf_counter_ns()
        self.counts["gc_collected"] += gc.collect(1)
        took_us = (time.perf_counter_ns() - start) // 1000
        self._last_gc = time.monotonic()
        self.counts["gc_collections"] += 1
        self.counts["gc_collect_max_us"] = max(self.counts["gc_collect_max_us"], took_us)

    def _publish_status(self, force: bool = False) -> None:
        now = time.monotonic()
        if now - self._last_limits >= LIMITS_PERIOD_S:
            self._last_limits = now
            self._limits.stamp_ns = time.time_ns()
            self.limits_pub.put(self._limits)
        if force or now - self._last_status >= 1.0 / self.config.status_hz:
            self._last_status = now
            self.status_pub.put(self.report.status_message(self.name))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The node's flags (each overrides the parameter of the same meaning)."""
    add_node_arguments(parser, "wam")
    group = parser.add_argument_group("wam driver")
    group.add_argument("--backend", choices=BACKENDS, default=None, help="arm backend")
    group.add_argument(
        "--lockstep", action="store_true", default=None, help="one cycle per rig tick"
    )
    group.add_argument("--participant", default=None, help="lockstep participant name")
    group.add_argument("--rate", type=float, default=None, help="control rate [Hz]")
    group.add_argument(
        "--home", default=None, metavar="Q1,...,Q7", help="home pose [rad], 7 comma-separated"
    )
    group.add_argument("--limits-scale", type=float, default=None, help="speed scale in (0, 1]")
    group.add_argument("--watchdog-timeout", type=float, default=None, help="[s]")
    group.add_argument("--max-command-age", type=float, default=None, help="[s]")
    group.add_argument("--tracking-error-bound", type=float, default=None, help="[rad]")
    group.add_argument(
        "--start-tolerance",
        type=float,
        default=None,
        help="largest gap [rad] between the held arm and a stream's first command",
    )
    group.add_argument("--clock", choices=CLOCKS, default=None, help="real-time command clock")


def run(args: argparse.Namespace) -> int:
    """Run the driver node until SIGINT/SIGTERM."""
    options = node_options_from_args(args)
    return run_node(WamNode(config_from_args(args, dict(options.params))), options)
