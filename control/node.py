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
closest approach, racket speed at the hit, evaluation flag, the policy version the stroke
was committed with) and a ``DriverStatus`` on ``birdie/controller/status`` at ``status_hz``.

Episodes and policies (the learning loop, :mod:`birdie.learning.learner_node`):

- Episode ids are unique across restarts: a 32-bit incarnation drawn at random at
  start-up in the high bits, the count of episodes published in the low bits. Only the
  learner's duplicate check reads them; a lockstep run is the same whatever they are,
  except for the ids themselves (and a learned policy's ``last_episode_id``).
- The episode publisher keeps the last ``EPISODE_CACHE`` episodes in a Zenoh cache, so a
  learner that starts late or restarts gets those it missed; the policy subscription asks
  the learner's cache for its current policy at start-up.
- A ``birdie.Policy`` is checked when it arrives (sizes, finite numbers, a positive-definite
  covariance, its version; :meth:`~birdie.control.policy.HitPolicy.update`): a refusal is
  counted per reason and named in the status, and the controller keeps its policy. A good
  one is held and swapped in at the next serve boundary (:mod:`birdie.control.serve_gate`),
  so a stroke and its re-plans use one policy and its episode carries the commit's version.
- Learning mode with ``learn_batch`` > 0 in lockstep: after ``learn_batch`` learning
  episodes of version v the controller holds its acknowledgement of the tick — the rig and
  every participant wait — until a newer version has arrived, and swaps it in; so a
  lockstep run learns the same policies whatever the load. No newer version within
  ``policy_wait_s`` is a fault (status, stderr) and the controller plays on with v. In
  real time nothing waits: episodes of v played after the batch reach the learner as stale.

Clock: ``clock = "sim"`` follows the rig's ``birdie/simrig/clock`` (what the cameras, the
estimator and the driver stamp with in the sim); ``"wall"`` uses the wall clock (the lab).
Lockstep (``lockstep: true``, sim clock): for each rig tick the controller waits for the
``upstream`` participant's acknowledgement and for the intercepts it counts
(``LockstepAck.published``) and the driver's joint state stamped with the tick, processes
them, publishes the tick's command and then acknowledges the tick as ``participant``.

Parameters: :class:`~birdie.control.controller_config.ControllerConfig` (each one is
described in :mod:`birdie.control.controller_config`).
"""

from __future__ import annotations

import argparse
import secrets
import sys
import threading
import time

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
)
from birdie.control.controller_config import ControllerConfig
from birdie.control.controller_messages import episode_message, intercept_view, serve_record
from birdie.control.default_policy import DEFAULT_STROKE_PATH
from birdie.control.lab_referee import LabReferee
from birdie.control.policy import DEFAULT_POLICY_PATH, REFUSAL_REASONS, HitPolicy
from birdie.control.prediction import InterceptView
from birdie.control.promp import ProMP
from birdie.control.referee import Referee, Verdict
from birdie.control.reward import RefereeConfig
from birdie.control.rig_referee import RigReferee
from birdie.control.serve_gate import ServeGate
from birdie.control.smoothing import MotionState
from birdie.control.stroke import Phase, StrokePlanner
from birdie.estimation import compiled

#: Lockstep: the longest wait for the joint state of a tick [s] before going on without it.
LOCKSTEP_STATE_WAIT_S = 1.0
#: Episodes the episode publisher keeps for a learner that (re)starts late.
EPISODE_CACHE = 1024


class ControllerNode(Node):
    """The hitting controller (see the module docstring)."""

    def __init__(self, config: ControllerConfig) -> None:
        self.config = config
        self.policy = HitPolicy.load(
            config.policy or DEFAULT_POLICY_PATH,
            mode=config.mode,
            seed=config.seed,
            eval_every=config.eval_every,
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
             "no_state_cycles", "lockstep_state_late", "policy_unchanged", "policy_waits",
             "policy_wait_timeouts"), 0,
        )  # fmt: skip
        self.gate = ServeGate(self.policy, learn_batch=config.learn_batch, wait=config.lockstep)
        self._decisions: dict[str, int] = {}
        self._incarnation = secrets.randbits(32)
        self._next_status = 0.0
        self._faults: list[str] = []

    # --- configure ---
    def configure(self, runtime: NodeRuntime) -> None:
        """Publishers, subscriptions, clock, referee and (in lockstep) the barrier's hooks."""
        self.name = runtime.name
        compiled.warm_up()  # the flight model's steps, before the first intercept needs them
        session = runtime.session
        fast = {"express": True, "priority": zenoh.Priority.REAL_TIME}
        if self.config.clock == "sim":
            self.clock = runtime.close_later(SimClock(session, direct=True))
        else:
            self.clock = WallClock()
        self.command_pub = runtime.publisher(keys.WAM_COMMAND, JointCommand, **fast)
        self.episode_pub = runtime.publisher(keys.EPISODE, Episode, cache=EPISODE_CACHE)
        self.status_pub = runtime.publisher(keys.CONTROLLER_STATUS, DriverStatus)
        runtime.subscriber(keys.ESTIMATOR_INTERCEPT, Intercept, self._on_intercept, direct=True)
        runtime.subscriber(keys.WAM_STATE, JointStates, self._on_state, direct=True)
        # The policy's own checks (HitPolicy: dimensions, finiteness, positive definite
        # covariance) refuse a bad version and say why in the status, so the generic content
        # check, which would drop it unnamed, is off here.
        runtime.subscriber(keys.POLICY, Policy, self._on_policy, history=1, check_content=False)
        referee_config = RefereeConfig(
            kind=self.config.reward, target_bonus=self.config.target_bonus
        )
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
                    validate=self.participant.upstream_check(
                        self.clock if isinstance(self.clock, SimClock) else None
                    ),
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
        if self.policy.update(received.message).status == "unchanged":
            self.counts["policy_unchanged"] += 1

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
            if self.gate.closed:
                self._wait_for_policy(runtime)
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
        intercepts: list[InterceptView] = []
        if self.gate.before_offer():
            with self._lock:
                intercepts, self._intercepts = self._intercepts, []
        for view in intercepts:
            decision = planner.offer(view, self.policy.theta, now_ns)
            self._decisions[decision.value] = self._decisions.get(decision.value, 0) + 1
            if decision.value == "committed":
                self.counts["commits"] += 1
                self.gate.committed()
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
        """Publish the serve's episode, stamped with the version its stroke was committed
        with, and pass the serve boundary (:meth:`ServeGate.serve_over`)."""
        record = serve_record(verdict, self.planner.finish_serve())
        episode = episode_message(
            verdict,
            record,
            stamp_ns=now_ns,
            episode_id=(self._incarnation << 32) | (self.counts["episodes"] & 0xFFFFFFFF),
            policy_version=self.gate.episode_version(record is not None),
            evaluation=self.policy.evaluation,
            hit_time_s=self.config.planner.hit_phase * self.config.planner.duration_s,
        )
        self.episode_pub.put(episode, stamp_ns=now_ns)
        self.counts["episodes"] += 1
        self.gate.serve_over(episode)

    def _wait_for_policy(self, runtime: NodeRuntime) -> None:
        """Lockstep, learning gate closed: hold the tick until a newer policy is pending and
        swapped in, or for ``policy_wait_s`` (then a fault, and play on). A status goes out
        as the wait starts and as it ends."""
        self.counts["policy_waits"] += 1
        self._next_status = 0.0
        deadline = time.monotonic() + self.config.policy_wait_s
        while not runtime.stopping.is_set() and not self.gate.release():
            if time.monotonic() > deadline:
                waited = f"waited policy_wait_s = {self.config.policy_wait_s:g} s"
                fault = f"{self.gate.give_up()} ({waited})"
                self._faults = [fault]
                self.counts["policy_wait_timeouts"] += 1
                sys.stderr.write(f"{self.name}: fault: {fault}\n")
                break
            self._publish_status(time.monotonic())
            time.sleep(0.002)
        self._next_status = 0.0
        self._publish_status(time.monotonic())

    # --- status ---
    def counters(self) -> dict[str, int]:
        """Controller counters by name (decisions as ``decision_<name>``)."""
        values = dict(self.counts)
        values.update(self.gate.counts)
        values.update({f"decision_{k}": v for k, v in self._decisions.items()})
        values["policy_updates"] = self.policy.updates
        values["policy_refused"] = self.policy.refused_updates
        values.update({f"policy_refused_{k}": self.policy.refused[k] for k in REFUSAL_REASONS})
        values["policy_version"] = self.policy.version
        if self.planner is not None:
            values["clipped_cycles"] = self.planner.clipped_cycles
            values["smoother_fallbacks"] = self.planner.smoother.fallbacks
            values["aborted_strokes"] = self.planner.aborted_strokes
            values["resyncs"] = self.planner.resyncs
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
        policy = self.policy
        notes = [f"policy v{policy.version} ({policy.mode})"]
        if (pending := policy.pending_version) is not None:
            notes.append(f"v{pending} pending")
        if self.gate.awaiting is not None:
            notes.append(f"waiting for policy v{self.gate.awaiting}")
        self.status_pub.put(
            DriverStatus(
                stamp_ns=time.time_ns(),
                node=self.name,
                state=state,
                faults=self._faults,
                counters=[
                    Counter(name=k, value=max(0, int(v)))
                    for k, v in sorted(self.counters().items())
                ],
                last_rejection_reason=policy.last_refusal,
                message="; ".join([summary, *notes]),
            )
        )


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The node's flags: name, parameters and Zenoh session."""
    add_node_arguments(parser, "controller")


def run(args: argparse.Namespace) -> int:
    """Run the controller node until SIGINT/SIGTERM."""
    options = node_options_from_args(args)
    return run_node(ControllerNode(ControllerConfig.from_params(options.params)), options)
