"""``birdie controller``: the hitting controller node.

Subscribes the estimator's ``Intercept`` (``birdie/estimator/intercept``), the WAM driver's
joint state (``birdie/wam/state``: the driver's output, never the rig's raw state) and
policy updates (``birdie/policy``). Every control cycle (500 Hz) it publishes one
``JointCommand`` (position, velocity, acceleration feed-forward, stamp, seq, and the
intercept's ``source_stamp_ns`` while a stroke runs, for latency) on ``birdie/wam/command``:
the stroke planner's setpoint (:mod:`birdie.control.stroke`) during a stroke and its
retract, and the rest posture otherwise — the controller always commands, so the driver's
watchdog only fires when the controller is gone. After each serve it publishes one
``Episode`` on ``birdie/episode`` (context, θ, reward and outcome from the referee seam,
closest approach, racket speed at the hit, evaluation flag) and a ``DriverStatus`` on
``birdie/controller/status`` at ``status_hz``.

Clock: ``clock = "sim"`` follows the rig's ``birdie/simrig/clock`` (what the cameras, the
estimator and the driver stamp with in the sim); ``"wall"`` uses the wall clock (the lab).
Lockstep (``lockstep: true``, sim clock): for each rig tick the controller waits for the
``upstream`` participant's acknowledgement and for the intercepts it counts
(``LockstepAck.published``) and the driver's joint state stamped with the tick, processes
them, publishes the tick's command and then acknowledges the tick as ``participant``.

Parameters: ``mode`` (evaluation | learning), ``policy`` (file; "" = the shipped default),
``stroke`` (ProMP .npz; "" = the default policy's stroke), ``seed``, ``referee`` (rig | lab),
``clock`` (sim | wall), ``lockstep``, ``participant``, ``upstream``, ``rate_hz``,
``status_hz``, ``target_bonus``, and the stroke planner's fields (``t_min_s``, ``t_max_s``,
``max_position_std_m``, ``lock_s``, ``duration_s``, ``hit_phase``, ``x_hit``, ...).
"""

from __future__ import annotations

import argparse
import dataclasses
import threading
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import zenoh
from foxglove_schemas_protobuf.JointStates_pb2 import JointStates

from birdie.bus import keys
from birdie.bus.clock import LockstepParticipant, SeqWatermark, SimClock, WallClock
from birdie.bus.errors import BusError
from birdie.bus.joint_states import from_joint_states
from birdie.bus.node import Node, NodeRuntime, add_node_arguments, node_options_from_args, run_node
from birdie.bus.pubsub import Received
from birdie.bus.rate import Rate
from birdie.bus.schemas.birdie_pb2 import (
    Clock,
    Counter,
    DriverState,
    DriverStatus,
    Episode,
    Intercept,
    JointCommand,
    LockstepAck,
    Policy,
    Vec3,
)
from birdie.control.default_policy import DEFAULT_STROKE_PATH
from birdie.control.errors import ControlError
from birdie.control.lab_referee import LabReferee
from birdie.control.policy import DEFAULT_POLICY_PATH, MODES, HitPolicy
from birdie.control.prediction import InterceptView
from birdie.control.promp import ProMP
from birdie.control.referee import Referee, Verdict
from birdie.control.reward import RefereeConfig
from birdie.control.rig_referee import RigReferee
from birdie.control.smoothing import MotionState
from birdie.control.stroke import Phase, StrokeConfig, StrokePlanner

#: Lockstep: the longest wait for the joint state of a tick [s] before going on without it.
LOCKSTEP_STATE_WAIT_S = 1.0

_NODE_PARAMS = (
    "mode", "policy", "stroke", "seed", "referee", "clock", "lockstep", "participant",
    "upstream", "rate_hz", "status_hz", "target_bonus",
)  # fmt: skip


class ControllerConfigError(ControlError):
    """The controller node was given invalid parameters."""


@dataclass(frozen=True, kw_only=True)
class ControllerConfig:
    """Controller node settings (see the module docstring for each parameter)."""

    mode: str = "evaluation"
    policy: str = ""
    stroke: str = ""
    seed: int = 0
    referee: str = "rig"
    clock: str = "sim"
    lockstep: bool = False
    participant: str = "controller"
    upstream: str = "estimator"
    rate_hz: float = 500.0
    status_hz: float = 2.0
    target_bonus: float = 1.0
    planner: StrokeConfig = field(default_factory=StrokeConfig)

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ControllerConfigError(f"`mode` must be one of {MODES}, got {self.mode!r}")
        if self.referee not in ("rig", "lab"):
            raise ControllerConfigError(f"`referee` must be 'rig' or 'lab', got {self.referee!r}")
        if self.clock not in ("sim", "wall"):
            raise ControllerConfigError(f"`clock` must be 'sim' or 'wall', got {self.clock!r}")
        if self.lockstep and self.clock != "sim":
            raise ControllerConfigError("`lockstep` needs `clock` = 'sim' (the rig's ticks)")
        for name in ("rate_hz", "status_hz"):
            if not getattr(self, name) > 0:
                raise ControllerConfigError(f"`{name}` must be > 0 Hz, got {getattr(self, name)!r}")
        try:
            keys.check_participants(participant=self.participant, upstream=self.upstream)
        except ValueError as exc:
            raise ControllerConfigError(str(exc)) from exc

    @classmethod
    def from_params(cls, params: Mapping[str, Any]) -> ControllerConfig:
        """Node settings and stroke-planner fields from one parameter table."""
        own = {k: params[k] for k in _NODE_PARAMS if k in params}
        planner_fields = {f.name for f in dataclasses.fields(StrokeConfig)}
        rest = {k: v for k, v in params.items() if k not in _NODE_PARAMS}
        unknown = sorted(set(rest) - planner_fields)
        if unknown:
            raise ControllerConfigError(
                f"unknown controller parameters {unknown}; allowed: {sorted(_NODE_PARAMS)}"
                f" and the stroke planner's {sorted(planner_fields)}"
            )
        if "rest_position" in rest and rest["rest_position"] is not None:
            rest["rest_position"] = tuple(rest["rest_position"])
        return cls(planner=StrokeConfig(**rest), **own)


def intercept_view(message: Intercept) -> InterceptView:
    """The planner's view of a ``birdie.Intercept`` (valid only from a confirmed track)."""
    covariance = np.asarray(message.covariance, dtype=float)
    cov = covariance.reshape(6, 6) if covariance.size == 36 else np.full((6, 6), np.inf)
    return InterceptView(
        track_id=int(message.track_id),
        valid=bool(message.valid) and covariance.size == 36 and bool(np.isfinite(cov).all()),
        stamp_ns=int(message.stamp_ns),
        hit_stamp_ns=int(message.hit_stamp_ns),
        position=np.array([message.position.x, message.position.y, message.position.z]),
        velocity=np.array([message.velocity.x, message.velocity.y, message.velocity.z]),
        covariance=cov,
        source_stamp_ns=int(message.source_stamp_ns),
    )


class ControllerNode(Node):
    """The hitting controller (see the module docstring)."""

    def __init__(self, config: ControllerConfig) -> None:
        self.config = config
        self.policy = HitPolicy.load(
            config.policy or DEFAULT_POLICY_PATH, mode=config.mode, seed=config.seed
        )
        self.promp = ProMP.load(config.stroke or DEFAULT_STROKE_PATH)
        self.name = "controller"
        self._lock = threading.Lock()
        self._intercepts: list[InterceptView] = []
        self._state: tuple[int, np.ndarray, np.ndarray] | None = None
        self._upstream_tick = -1
        self._upstream_published: dict[str, int] = {}
        self._consumed = SeqWatermark([keys.ESTIMATOR_INTERCEPT])
        self.planner: StrokePlanner | None = None
        self.referee: Referee | None = None
        self.participant: LockstepParticipant | None = None
        self.counts = dict.fromkeys(
            ("commands", "episodes", "commits", "replans", "bad_intercepts", "bad_states",
             "policy_updates", "policy_refused", "no_state_cycles", "lockstep_state_late"), 0,
        )  # fmt: skip
        self._decisions: dict[str, int] = {}
        self._episode_id = 0
        self._next_status = 0.0

    # --- configure ---
    def configure(self, runtime: NodeRuntime) -> None:
        """Publishers, subscriptions, clock, referee and (in lockstep) the barrier's hooks."""
        self.name = runtime.name
        session = runtime.session
        fast = {"express": True, "priority": zenoh.Priority.REAL_TIME}
        if self.config.clock == "sim":
            self.clock = runtime.close_later(SimClock(session, direct=True))
        else:
            self.clock = WallClock()
        self.command_pub = runtime.publisher(keys.WAM_COMMAND, JointCommand, **fast)
        self.episode_pub = runtime.publisher(keys.EPISODE, Episode)
        self.status_pub = runtime.publisher(keys.CONTROLLER_STATUS, DriverStatus)
        runtime.subscriber(keys.ESTIMATOR_INTERCEPT, Intercept, self._on_intercept, direct=True)
        runtime.subscriber(keys.WAM_STATE, JointStates, self._on_state, direct=True)
        runtime.subscriber(keys.POLICY, Policy, self._on_policy)
        referee_config = RefereeConfig(target_bonus=self.config.target_bonus)
        referee_type = RigReferee if self.config.referee == "rig" else LabReferee
        self.referee = runtime.close_later(referee_type(session, referee_config))
        runtime.add_counters(self.counters)
        if self.config.lockstep:
            self.participant = runtime.close_later(
                LockstepParticipant(session, self.config.participant, outputs=[self.command_pub])
            )
            if self.config.upstream:
                runtime.subscriber(
                    keys.lockstep_ack(self.config.upstream),
                    LockstepAck,
                    self._on_upstream,
                    direct=True,
                )

    def _on_intercept(self, received: Received[Intercept]) -> None:
        try:
            view = intercept_view(received.message)
        except (ValueError, TypeError):
            self.counts["bad_intercepts"] += 1
            view = None
        with self._lock:
            if view is not None:
                self._intercepts.append(view)
            self._consumed.note(received.key, received.seq)

    def _on_state(self, received: Received[JointStates]) -> None:
        try:
            arrays = from_joint_states(received.message)
        except BusError:
            self.counts["bad_states"] += 1
            return
        with self._lock:
            self._state = (arrays.stamp_ns, arrays.position, arrays.velocity)
        if self.referee is not None:
            self.referee.observe_arm(arrays.stamp_ns, arrays.position)

    def _on_policy(self, received: Received[Policy]) -> None:
        key = "policy_updates" if self.policy.update(received.message) else "policy_refused"
        self.counts[key] += 1

    def _on_upstream(self, received: Received[LockstepAck]) -> None:
        ack = received.message
        with self._lock:
            if self._upstream_tick < 0:
                self._consumed.seed(ack.published)
            if ack.tick > self._upstream_tick:
                self._upstream_tick = int(ack.tick)
                self._upstream_published = dict(ack.published)

    # --- run ---
    def run(self, runtime: NodeRuntime) -> None:
        """Command every cycle until stopped (the planner starts from the first joint state)."""
        self.policy.new_serve()
        if self.config.lockstep:
            self._run_lockstep(runtime)
        else:
            self._run_realtime(runtime)

    def _run_realtime(self, runtime: NodeRuntime) -> None:
        rate = Rate(self.config.rate_hz)
        runtime.rate = rate
        while not runtime.stopping.is_set():
            self._cycle(self.clock.now_ns())
            runtime.loop_iterations += 1
            rate.sleep()

    def _run_lockstep(self, runtime: NodeRuntime) -> None:
        """Per rig tick: wait for the upstream's acknowledgement, run the tick's cycles,
        acknowledge. Ticks before the first joint state are acknowledged with no command."""
        tick = -1
        while not runtime.stopping.is_set():
            clock = self.clock.wait_for_tick(tick, timeout=0.1)
            if clock is None:
                continue
            target = clock.tick
            if tick < 0:
                tick = target - 1
            self._wait_for_tick_inputs(clock, runtime)
            for k in range(tick + 1, target + 1):
                self._cycle(clock.stamp_ns - (target - k) * clock.period_ns)
            tick = target
            self.participant.ack(target)
            runtime.loop_iterations += 1

    def _wait_for_tick_inputs(self, clock: Clock, runtime: NodeRuntime) -> None:
        """Lockstep: wait until the upstream acknowledged the tick and its intercepts up to
        then (``LockstepAck.published``) have arrived, and, once the driver is up, for the
        joint state stamped with the tick (the driver publishes it before it waits for this
        tick's command). Matching by sequence number and stamp, never by arrival order,
        makes a run the same whatever the load; a joint state later than
        ``LOCKSTEP_STATE_WAIT_S`` (a driver that is restarting) is counted and not waited for.
        """
        deadline = time.monotonic() + LOCKSTEP_STATE_WAIT_S
        while not runtime.stopping.is_set():
            with self._lock:
                upstream_done = not self.config.upstream or (
                    self._upstream_tick >= clock.tick
                    and self._consumed.covers(self._upstream_published)
                )
                state = self._state
            state_done = state is None or state[0] >= clock.stamp_ns
            if upstream_done and not state_done and time.monotonic() > deadline:
                self.counts["lockstep_state_late"] += 1
                return
            if upstream_done and state_done:
                return
            time.sleep(0.0002)

    def _measured(self) -> tuple[int, np.ndarray, np.ndarray] | None:
        with self._lock:
            return self._state

    def _cycle(self, now_ns: int) -> None:
        """One control cycle at ``now_ns``: decisions, the setpoint, episodes, status."""
        measured = self._measured()
        if self.planner is None:
            if measured is None:
                self.counts["no_state_cycles"] += 1
                self._publish_status(time.monotonic())
                return
            self.planner = StrokePlanner(
                self.promp,
                MotionState(measured[1], measured[2], np.zeros(7)),
                config=self.config.planner,
                dt=1.0 / self.config.rate_hz,
            )
        planner = self.planner
        with self._lock:
            intercepts, self._intercepts = self._intercepts, []
        for view in intercepts:
            decision = planner.offer(view, self.policy.theta, now_ns)
            self._decisions[decision.value] = self._decisions.get(decision.value, 0) + 1
            if decision.value == "committed":
                self.counts["commits"] += 1
                record = planner.record
                end = record.start_ns + round(self.config.planner.duration_s * 1e9)
                self.referee.stroke(record.start_ns, end)
            elif decision.value == "replanned":
                self.counts["replans"] += 1
        state = None if measured is None else MotionState(measured[1], measured[2], np.zeros(7))
        setpoint = planner.step(now_ns, state)
        streaming = planner.phase is Phase.STROKE and planner.record is not None
        self.command_pub.put(
            JointCommand(
                stamp_ns=now_ns,
                seq=self.counts["commands"],
                position=setpoint.position.tolist(),
                velocity=setpoint.velocity.tolist(),
                acceleration=setpoint.acceleration.tolist(),
                source_stamp_ns=planner.record.source_stamp_ns if streaming else 0,
            ),
            stamp_ns=now_ns,
        )
        self.counts["commands"] += 1
        while (verdict := self.referee.poll()) is not None:
            self._publish_episode(verdict, now_ns)
        self._publish_status(time.monotonic())

    def _publish_episode(self, verdict: Verdict, now_ns: int) -> None:
        record = self.planner.finish_serve()
        if record is not None and record.committed_ns < verdict.serve_start_ns:
            record = None
        approach = verdict.approach
        landing = verdict.landing_point
        episode = Episode(
            stamp_ns=now_ns,
            episode_id=self._episode_id,
            serve_id=verdict.serve_id,
            policy_version=self.policy.version,
            context=[] if record is None else record.context.tolist(),
            theta=[] if record is None else record.theta.tolist(),
            reward=verdict.reward if np.isfinite(verdict.reward) else -1e9,
            outcome=verdict.outcome,
            min_distance_m=approach.distance if approach is not None else float("inf"),
            racket_speed_at_hit=verdict.racket_speed_at_hit,
            evaluation=self.policy.evaluation,
            hit_time_s=self.config.planner.hit_phase * self.config.planner.duration_s,
        )
        if landing is not None:
            episode.landing_point.CopyFrom(Vec3(x=landing[0], y=landing[1], z=landing[2]))
        self.episode_pub.put(episode, stamp_ns=now_ns)
        self._episode_id += 1
        self.counts["episodes"] += 1
        self.policy.new_serve()

    # --- status ---
    def counters(self) -> dict[str, int]:
        """Controller counters by name (decisions as ``decision_<name>``)."""
        values = dict(self.counts)
        values.update({f"decision_{k}": v for k, v in self._decisions.items()})
        if self.planner is not None:
            values["clipped_cycles"] = self.planner.clipped_cycles
            values["smoother_fallbacks"] = self.planner.smoother.fallbacks
        return values

    def _publish_status(self, now: float) -> None:
        if now < self._next_status:
            return
        self._next_status = now + 1.0 / self.config.status_hz
        planner = self.planner
        if planner is None:
            state, summary = DriverState.DRIVER_READY, "waiting for the arm's joint state"
        elif planner.phase is Phase.STROKE:
            state, summary = DriverState.DRIVER_STREAMING, "stroke"
        else:
            state, summary = DriverState.DRIVER_HOLD, planner.phase.value
        self.status_pub.put(
            DriverStatus(
                stamp_ns=time.time_ns(),
                node=self.name,
                state=state,
                counters=[
                    Counter(name=k, value=max(0, int(v)))
                    for k, v in sorted(self.counters().items())
                ],
                message=f"{summary}; policy v{self.policy.version} ({self.policy.mode})",
            )
        )


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The node's flags: name, parameters and Zenoh session."""
    add_node_arguments(parser, "controller")


def run(args: argparse.Namespace) -> int:
    """Run the controller node until SIGINT/SIGTERM."""
    options = node_options_from_args(args)
    return run_node(ControllerNode(ControllerConfig.from_params(options.params)), options)
