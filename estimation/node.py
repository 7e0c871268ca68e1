"""``birdie estimator``: the shuttle estimator node.

Subscribes the tracker's ``BallObservation`` (``birdie/tracker/ball``); for every
observation publishes the ``BallEstimate`` (``birdie/estimator/ball``) and the predicted
hitting-plane ``Intercept`` (``birdie/estimator/intercept``, valid=False with a reason when
there is no confirmed track or the shuttle will not reach the plane), both stamped with the
estimate's time and carrying the observation's ``source_stamp_ns`` for latency. A
``DriverStatus`` goes to ``birdie/estimator/status``. A malformed observation is counted,
reported in the status and dropped; the node keeps running.

Observations wait in a bounded queue (the oldest is dropped and counted when full).

Time rules (a track turns LOST, then is dropped) run on the observations' clock: in
lockstep on each rig tick's stamp, otherwise on the last observation's stamp plus the
wall time elapsed since it arrived. A change of track state is published at once.

Lockstep (``lockstep: true``): tick T is acknowledged once the upstream participant (the
tracker, ``upstream``) has acknowledged T and every observation it had published by then
(``LockstepAck.published``, matched by sequence number: Zenoh delivers the acknowledgement
and the observations on different threads, in either order) has been processed; with
``upstream: ""`` the rig's Clock message plays that role, matched by arrival. Tick 0 (the
initial state, before any frame) is acknowledged on the rig's Clock: the upstream may have
acknowledged it before this node subscribed. Each acknowledgement carries the number of
estimates and intercepts published so far, for the controller's side of the same rule.

Parameters: ``lockstep``, ``participant``, ``upstream``, ``status_hz``,
``queue_observations``, and the estimator's own sections ``flight``, ``noise``, ``ekf``,
``track``, ``intercept``, ``observation_std_m`` (see EstimatorConfig.from_params).
"""

from __future__ import annotations

import argparse
import threading
import time
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import zenoh

from birdie.bus import keys
from birdie.bus.clock import LockstepParticipant, SeqWatermark, SimClock
from birdie.bus.node import Node, NodeRuntime, add_node_arguments, node_options_from_args, run_node
from birdie.bus.params import build_config, flattened
from birdie.bus.pubsub import Received
from birdie.bus.schemas.birdie_pb2 import (
    BallEstimate,
    BallObservation,
    Clock,
    Counter,
    DriverState,
    DriverStatus,
    Intercept,
    LockstepAck,
)
from birdie.estimation.errors import ConfigError
from birdie.estimation.estimator import (
    FILLED_IN,
    PARAM_CONVERSIONS,
    Estimator,
    EstimatorConfig,
    EstimatorOutput,
)

#: A malformed observation stays in the status this long [s].
_FAULT_HOLD_S = 2.0


@dataclass(frozen=True, kw_only=True)
class EstimatorNodeConfig:
    """Estimator node settings.

    estimator: the estimator's configuration. lockstep: acknowledge rig ticks.
    participant: this node's lockstep name. upstream: the participant whose
    acknowledgement closes a tick's observations ("" for the rig's Clock).
    status_hz: status rate [Hz] (> 0). queue_observations: queue capacity (>= 1).
    """

    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    lockstep: bool = False
    participant: str = "estimator"
    upstream: str = "tracker"
    status_hz: float = 2.0
    queue_observations: int = 256

    def __post_init__(self) -> None:
        if not self.status_hz > 0:
            raise ConfigError(f"`status_hz` must be > 0 Hz, got {self.status_hz}")
        if not (isinstance(self.queue_observations, int) and self.queue_observations >= 1):
            raise ConfigError(
                f"`queue_observations` must be an integer >= 1, got {self.queue_observations!r}"
            )
        try:
            keys.check_participants(participant=self.participant, upstream=self.upstream)
        except ValueError as exc:
            raise ConfigError(str(exc)) from exc

    @classmethod
    def from_params(cls, params: Mapping[str, Any]) -> EstimatorNodeConfig:
        """Node settings and, beside them, the estimator's sections from one parameter table."""
        return build_config(
            cls,
            params,
            error=ConfigError,
            what="estimator",
            flat=flattened("estimator", EstimatorConfig),
            exclude=("estimator", *(f"estimator.{path}" for path in FILLED_IN)),
            convert=PARAM_CONVERSIONS,
        )


class EstimatorNode(Node):
    """The estimator node (see the module docstring)."""

    def __init__(self, config: EstimatorNodeConfig) -> None:
        self.config = config
        self.estimator = Estimator(config.estimator)
        self.name = "estimator"
        self._cond = threading.Condition()
        self._queue: deque[Received[BallObservation]] = deque()
        self._received = 0
        self._processed = 0
        self._queue_drops = 0
        # (tick, observations received by then, the upstream's published counts)
        self._closing: deque[tuple[int, int, Mapping[str, int]]] = deque()
        self._consumed = SeqWatermark([keys.TRACKER_BALL])
        self._upstream_seen = False
        self._tick_stamps: dict[int, int] = {}
        self._last_stamp_ns: int | None = None
        self._last_arrival = 0.0
        self._fault_at = -float("inf")
        self.participant: LockstepParticipant | None = None

    # --- configure ---
    def configure(self, runtime: NodeRuntime) -> None:
        """Declare the observation subscription, the publishers and the lockstep hooks."""
        self.name = runtime.name
        fast = {"express": True, "priority": zenoh.Priority.REAL_TIME}
        self.ball_pub = runtime.publisher(keys.ESTIMATOR_BALL, BallEstimate, **fast)
        self.intercept_pub = runtime.publisher(keys.ESTIMATOR_INTERCEPT, Intercept, **fast)
        self.status_pub = runtime.publisher(keys.ESTIMATOR_STATUS, DriverStatus)
        # The estimator checks each observation itself (Estimator.observe: counted and
        # reported in its status), so the bus checks only its structure.
        runtime.subscriber(
            keys.TRACKER_BALL,
            BallObservation,
            self._on_observation,
            direct=True,
            check_content=False,
        )
        runtime.add_counters(self.counters)
        if self.config.lockstep:
            session = runtime.session
            self.participant = runtime.close_later(
                LockstepParticipant(
                    session, self.config.participant, outputs=[self.ball_pub, self.intercept_pub]
                )
            )
            clock = runtime.close_later(SimClock(session, on_tick=self._on_clock, direct=True))
            if self.config.upstream:
                runtime.subscriber(
                    keys.lockstep_ack(self.config.upstream),
                    LockstepAck,
                    self._on_upstream_ack,
                    direct=True,
                    validate=self.participant.upstream_check(clock),
                )

    def _on_observation(self, received: Received[BallObservation]) -> None:
        with self._cond:
            if len(self._queue) >= self.config.queue_observations:
                dropped = self._queue.popleft()
                self._queue_drops += 1
                self._processed += 1
                self._consumed.note(dropped.key, dropped.seq)
            self._queue.append(received)
            self._received += 1
            self._cond.notify()

    def _on_clock(self, clock: Clock) -> None:
        with self._cond:
            self._tick_stamps[clock.tick] = clock.stamp_ns
            if not self.config.upstream or clock.tick == 0:
                self._closing.append((clock.tick, self._received, {}))
            self._cond.notify()

    def _on_upstream_ack(self, received: Received[LockstepAck]) -> None:
        with self._cond:
            published = dict(received.message.published)
            if not self._upstream_seen:
                self._upstream_seen = True
                self._consumed.seed(published)
            self._closing.append((received.message.tick, self._received, published))
            self._cond.notify()

    # --- run ---
    def run(self, runtime: NodeRuntime) -> None:
        """Process observations until stopped; acknowledge ticks; publish status."""
        period = 1.0 / self.config.status_hz
        next_status = time.monotonic()
        while not runtime.stopping.is_set():
            with self._cond:
                if not self._queue and not self._closing:
                    self._cond.wait(0.01)
                item = self._queue.popleft() if self._queue else None
            if item is not None:
                self._process(item)
            if self.participant is not None:
                self._acknowledge()
            now = time.monotonic()
            if not self.config.lockstep and self._last_stamp_ns is not None:
                elapsed_ns = round((now - self._last_arrival) * 1e9)
                self._publish(self.estimator.advance(self._last_stamp_ns + elapsed_ns))
            if now >= next_status:
                self.status_pub.put(self.status_message())
                next_status = now + period
            runtime.loop_iterations += 1

    def _process(self, received: Received[BallObservation]) -> None:
        output = self.estimator.observe(received.message)
        with self._cond:
            self._processed += 1
            self._consumed.note(received.key, received.seq)
        if output is None:
            self._fault_at = time.monotonic()
            return
        self._last_stamp_ns = received.message.stamp_ns
        self._last_arrival = time.monotonic()
        self._publish(output)

    def _publish(self, output: EstimatorOutput | None) -> None:
        """Publish intercept and estimate (None: a time step that changed nothing). The
        intercept goes first: it is what the controller waits for."""
        if output is None:
            return
        self.intercept_pub.put(output.intercept, stamp_ns=output.intercept.stamp_ns)
        self.ball_pub.put(output.estimate, stamp_ns=output.estimate.stamp_ns)

    def _acknowledge(self) -> None:
        assert self.participant is not None
        latest = None
        with self._cond:
            while self._closing:
                tick, received, published = self._closing[0]
                if received > self._processed or not self._consumed.covers(published):
                    break
                self._closing.popleft()
                latest = tick
            stamp = self._tick_stamps.get(latest) if latest is not None else None
            for tick in [t for t in self._tick_stamps if latest is not None and t <= latest]:
                del self._tick_stamps[tick]
        if latest is None:
            return
        if stamp is not None:
            self._publish(self.estimator.advance(stamp))
        self.participant.ack(latest)

    # --- status ---
    def counters(self) -> dict[str, int]:
        """Estimator and queue counters by name."""
        values = self.estimator.counters()
        with self._cond:
            values["queue_received"] = self._received
            values["queue_dropped"] = self._queue_drops
        return values

    def status_message(self) -> DriverStatus:
        """The estimator's current DriverStatus."""
        current = self.estimator.tracker.current()
        if current is None:
            summary = "no track"
        else:
            summary = f"track {current.track_id} {current.state.name.lower()}"
        recent = time.monotonic() - self._fault_at <= _FAULT_HOLD_S
        faults = [self.estimator.last_error] if recent else []
        return DriverStatus(
            stamp_ns=time.time_ns(),
            node=self.name,
            state=DriverState.DRIVER_FAULT if faults else DriverState.DRIVER_RUNNING,
            faults=faults,
            counters=[
                Counter(name=k, value=max(0, int(v))) for k, v in sorted(self.counters().items())
            ],
            last_rejection_reason=self.estimator.tracker.last_drop_reason,
            message=summary,
        )


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The node's flags: name, parameters and Zenoh session."""
    add_node_arguments(parser, "estimator")


def run(args: argparse.Namespace) -> int:
    """Run the estimator node until SIGINT/SIGTERM."""
    options = node_options_from_args(args)
    return run_node(EstimatorNode(EstimatorNodeConfig.from_params(options.params)), options)
