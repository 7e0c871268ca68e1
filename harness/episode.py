"""The in-process episode: one serve through the rig, the tracker's maths, the EKF, the stroke
planner and the driver's safety filter, with no bus.

One :meth:`EpisodeRunner.play` is one serve, tick by tick (2 ms) as a lockstep rally runs it:

1. the rig's cameras see the shuttle (:class:`~birdie.harness.sensing.SimulatedTracker`:
   the frames due by the tick, projected through the published calibrations, perturbed as
   the detector is, triangulated by the tracker's code);
2. the estimator (:class:`~birdie.estimation.estimator.Estimator`, the node's own class)
   fuses them and predicts the hitting-plane crossing; at the tick's end it applies its
   time rules, as the node does when it acknowledges a tick;
3. the stroke planner (:class:`~birdie.control.stroke.StrokePlanner`) is offered each
   prediction — the policy's context is the estimator's prediction, never the rig's truth —
   commits and re-plans, and gives the tick's setpoint from the arm's measured state;
4. the WAM driver's :class:`~birdie.drivers.wam.safety.SafetyFilter` passes it (limits,
   keep-out zones) and the rig applies it ``command_delay_ticks`` later.

Only the referee reads truth: the closest approach of shuttle and string bed during the
stroke (sampled every tick while the shuttle is within the racket's reach, the only place
it can be closest), the outcome and the landing point give the reward
(:func:`birdie.control.reward.reward`).

Three cuts keep it fast without changing what happens: until the planner first commits,
the arm rests where the reset put it (the rig advances the clock and the shuttle only,
:meth:`~birdie.simrig.rig.Rig.step_at_rest`, and the filter is reset at rest when the
stroke begins); after the planner has locked its plan no prediction can change it, so the
cameras and the estimator stop; and once the shuttle has left the racket's reach after the
stroke, it is flown to the floor with the arm frozen (:meth:`~birdie.simrig.rig.Rig.fly_out`).
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from birdie.bus.schemas.birdie_pb2 import Outcome as OutcomeMsg
from birdie.control.approach import ApproachTracker
from birdie.control.controller_messages import intercept_view
from birdie.control.promp import ProMP
from birdie.control.reward import RefereeConfig, reward
from birdie.control.smoothing import MotionState
from birdie.control.stroke import Decision, Phase, StrokeConfig, StrokePlanner
from birdie.drivers.wam.limits import JointLimits
from birdie.drivers.wam.safety import JointTarget, SafetyConfig, SafetyFilter
from birdie.estimation.estimator import Estimator, EstimatorConfig
from birdie.harness.errors import HarnessError
from birdie.harness.sensing import SimulatedTracker
from birdie.harness.sensor_model import SensorModel
from birdie.harness.truth_context import truth_intercept
from birdie.simrig.config import RigConfig
from birdie.simrig.rig import Rig, ServoCommand
from birdie.simrig.shuttle import Outcome

_NS = 1_000_000_000
_OUTCOMES = {
    Outcome.IN_FLIGHT: OutcomeMsg.OUTCOME_UNKNOWN,
    Outcome.MISSED: OutcomeMsg.OUTCOME_MISSED,
    Outcome.HIT_NOT_RETURNED: OutcomeMsg.OUTCOME_HIT_NOT_RETURNED,
    Outcome.RETURNED: OutcomeMsg.OUTCOME_RETURNED,
    Outcome.TARGET: OutcomeMsg.OUTCOME_IN_TARGET,
}

Policy = Callable[[np.ndarray], np.ndarray]
CONTEXTS = ("estimator", "truth")
STAGES = ("cameras", "estimator", "planner", "safety_filter", "rig_physics", "rig_at_rest")


@dataclass(frozen=True, kw_only=True)
class EpisodeConfig:
    """The in-process episode.

    rig: the rig (serve distribution, system noise, physics). stroke: the planner's rules.
    referee: the reward. estimator: the estimator's settings (the node's defaults).
    sensor: the detector's statistics. limits: the smoother's joint limits (None: its
    default, 5 % inside the driver's). safety: the driver's filter settings.
    command_delay_ticks: ticks between a setpoint's computation and its use, ≥ 0.
    max_serve_s: longest serve simulated [s], > 0.
    context: "estimator" (the policy's context is the estimator's prediction from the
        simulated cameras, as in the lab) or "truth" (the rig's exact crossing at the
        launch: a diagnostic, e.g. of what is returnable at all; never for learning).
    serve_times_s: (first, interval) [s]: the rig clock at which serve k is launched is
        first + k · interval, as the rig node schedules them (``rally.toml``: 4 s and 4 s);
        a seeded serve is always launched at ``first``.
    """

    rig: RigConfig = field(default_factory=RigConfig)
    stroke: StrokeConfig = field(default_factory=StrokeConfig)
    referee: RefereeConfig = field(default_factory=RefereeConfig)
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    sensor: SensorModel = field(default_factory=SensorModel)
    limits: JointLimits | None = None
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    command_delay_ticks: int = 1
    max_serve_s: float = 8.0
    context: str = "estimator"
    serve_times_s: tuple[float, float] = (4.0, 4.0)

    def __post_init__(self) -> None:
        first, interval = self.serve_times_s
        if not (math.isfinite(first) and first >= 0.0 and math.isfinite(interval) and interval > 0):
            raise HarnessError(
                f"`serve_times_s` must be (first ≥ 0, interval > 0) [s], got {self.serve_times_s!r}"
            )
        if self.context not in CONTEXTS:
            raise HarnessError(f"`context` must be one of {CONTEXTS}, got {self.context!r}")
        if not (isinstance(self.command_delay_ticks, int) and self.command_delay_ticks >= 0):
            raise HarnessError(
                f"`command_delay_ticks` must be an int ≥ 0, got {self.command_delay_ticks!r}"
            )
        if not (math.isfinite(self.max_serve_s) and self.max_serve_s > 0.0):
            raise HarnessError(f"`max_serve_s` must be > 0 [s], got {self.max_serve_s!r}")


@dataclass(frozen=True)
class EpisodeResult:
    """One serve.

    context (6,), theta (14,): what the policy saw and chose last (None if it never
    committed); reward: R (finite); outcome: ``birdie.Outcome`` value; min_distance_m:
    closest approach during the stroke [m] (inf without a stroke); racket_speed_at_hit
    [m/s] (0 without a hit); landing_point [m] (3,) or None; hit_time_s: planned hit, from
    the launch [s] (nan without a stroke); rejected: setpoints the safety filter refused;
    ticks: control ticks simulated with the arm moving; seconds: wall time of the episode.
    """

    context: np.ndarray | None
    theta: np.ndarray | None
    reward: float
    outcome: int
    min_distance_m: float
    racket_speed_at_hit: float
    landing_point: np.ndarray | None
    hit_time_s: float
    rejected: int
    ticks: int = 0
    seconds: float = 0.0

    @property
    def committed(self) -> bool:
        """Whether the planner committed to a stroke."""
        return self.theta is not None

    @property
    def hit(self) -> bool:
        """Whether the racket touched the shuttle."""
        return self.racket_speed_at_hit > 0.0

    @property
    def returned(self) -> bool:
        """Crossed the net and landed in the far half (target included)."""
        return self.outcome in (OutcomeMsg.OUTCOME_RETURNED, OutcomeMsg.OUTCOME_IN_TARGET)

    @property
    def in_target(self) -> bool:
        """Landed in the target area."""
        return self.outcome == OutcomeMsg.OUTCOME_IN_TARGET

    def landing_depth_m(self, net_x: float) -> float:
        """How far beyond the net's plane it landed [m] (negative: short; nan: no landing)."""
        return math.nan if self.landing_point is None else float(self.landing_point[0]) - net_x


class EpisodeRunner:
    """Plays serves in-process against a policy θ = policy(s) (see the module docstring).

    config: see :class:`EpisodeConfig`. promp: the stroke ProMP the policy's θ is a
    via-point of. The rig's serves follow its seed's sequence, as the rig node's do;
    :meth:`play` with ``seed`` draws that serve (aim, system noise) and the sensor noise
    from it alone, so an episode can be replayed anywhere from its seed.
    """

    def __init__(self, config: EpisodeConfig | None = None, *, promp: ProMP) -> None:
        self.config = config if config is not None else EpisodeConfig()
        self.rig = Rig(self.config.rig)
        self.promp = promp
        self.sensing = SimulatedTracker(sensor=self.config.sensor)
        rest = MotionState(np.array(self.config.rig.arm.home_position), np.zeros(7), np.zeros(7))
        probe = StrokePlanner(promp, rest, config=self.config.stroke, limits=self.config.limits)
        self.rest_position = probe.rest_position
        self._serves = 0
        #: Wall time spent per stage over every episode played [s]: simulated cameras and
        #: triangulation, estimator, planner (decisions and setpoints), safety filter, rig
        #: physics with the arm moving, rig at rest (clock and shuttle only).
        self.stage_seconds = dict.fromkeys(STAGES, 0.0)

    def play(self, policy: Policy, *, seed: int | None = None) -> EpisodeResult:
        """One serve with θ from ``policy(context)``.

        seed: the serve's own seed (its aim, the system noise, the sensor noise); None: the
        rig's next serve, with sensor noise seeded by (rig seed, serve number).
        """
        start = time.perf_counter()
        config, rig = self.config, self.rig
        if seed is not None:
            rig.reseed(seed)
            sensor_rng = np.random.default_rng([seed, 2])
        else:
            sensor_rng = np.random.default_rng([config.rig.seed, self._serves, 2])
        self._serves += 1
        rest = self.rest_position
        first_s, interval_s = config.serve_times_s
        clock_s = first_s + (0 if seed is not None else self._serves - 1) * interval_s
        rig.reset(arm_position=rest, clock_s=clock_s)
        self.sensing.start(rig, sensor_rng)
        estimator = Estimator(config.estimator)
        planner = StrokePlanner(
            self.promp,
            MotionState(rest.copy(), np.zeros(7), np.zeros(7)),
            config=config.stroke,
            limits=config.limits,
        )
        launch_ns = round(rig.time * _NS)
        end_ns = launch_ns + round(config.max_serve_s * _NS)
        safety = SafetyFilter(rest, config.safety)
        approach = ApproachTracker()
        delay = deque([ServoCommand.hold(rest)] * config.command_delay_ticks)
        lock_ns = config.stroke.lock_s * _NS
        truth = truth_intercept(rig, config.stroke.x_hit) if config.context == "truth" else None
        rejected = seq = ticks = 0
        moving = False
        measured: MotionState | None = None
        stages = self.stage_seconds
        clock = time.perf_counter
        while not rig.done and round(rig.time * _NS) < end_ns:
            now_ns = round(rig.time * _NS)
            record = planner.record
            t0 = clock()
            if truth is not None:
                views = [] if record is not None else [truth]
            elif record is None or record.hit_stamp_ns - now_ns >= lock_ns:
                observations = self.sensing.observe(rig)
                t1 = clock()
                stages["cameras"] += t1 - t0
                views = _predictions(estimator, observations, now_ns)
                t0 = clock()
                stages["estimator"] += t0 - t1
            else:
                views = []
            for view in views:
                if planner.offer(view, policy, now_ns) is Decision.COMMITTED:
                    stroke_end = planner.record.start_ns + round(config.stroke.duration_s * _NS)
                    approach.window(planner.record.start_ns, stroke_end)
            if not moving:
                if planner.phase is Phase.IDLE:
                    t1 = clock()
                    stages["planner"] += t1 - t0
                    rig.step_at_rest()
                    stages["rig_at_rest"] += clock() - t1
                    continue
                moving = True
                safety.reset(rest, now_ns=now_ns)
            setpoint = planner.step(now_ns, measured)
            t1 = clock()
            stages["planner"] += t1 - t0
            out = safety.step(
                now_ns,
                JointTarget(
                    setpoint.position, setpoint.velocity, now_ns, seq, setpoint.acceleration
                ),
            )
            seq += 1
            rejected += out.rejection is not None
            delay.append(
                ServoCommand(np.asarray(out.setpoint.position), np.asarray(out.setpoint.velocity))
            )
            t0 = clock()
            stages["safety_filter"] += t0 - t1
            observation = rig.step(delay.popleft())
            stages["rig_physics"] += clock() - t0
            ticks += 1
            measured = MotionState(observation.position, observation.velocity, np.zeros(7))
            t_ns = round(rig.time * _NS)
            near = rig.near_racket()
            if near:
                approach.add_racket(t_ns, rig.bed_centre())
                approach.add_shuttle(t_ns, rig.shuttle_state().position)
            record = planner.record
            if (record is None or t_ns > record.hit_stamp_ns) and not near:
                rig.fly_out((end_ns - t_ns) / _NS)
                break
        return self._result(planner, approach, launch_ns, rejected, ticks, start)

    def _result(
        self,
        planner: StrokePlanner,
        tracker: ApproachTracker,
        launch_ns: int,
        rejected: int,
        ticks: int,
        start: float,
    ) -> EpisodeResult:
        result = self.rig.serve_result()
        outcome = _OUTCOMES[result.outcome]
        approach = tracker.closest
        record = planner.finish_serve()
        speed = float(np.linalg.norm(result.hits[0].racket_velocity)) if result.hits else 0.0
        landing = None if result.landing is None else np.asarray(result.landing.position)
        return EpisodeResult(
            context=None if record is None else record.context,
            theta=None if record is None else record.theta,
            reward=reward(approach, outcome, landing, self.config.referee),
            outcome=outcome,
            min_distance_m=math.inf if approach is None else approach.distance,
            racket_speed_at_hit=speed,
            landing_point=landing,
            hit_time_s=math.nan if record is None else (record.hit_stamp_ns - launch_ns) / _NS,
            rejected=rejected,
            ticks=ticks,
            seconds=time.perf_counter() - start,
        )


def _predictions(estimator: Estimator, observations: list, now_ns: int) -> list:
    """The planner's views of what the estimator publishes for a tick: one per observation,
    then its time rules at the tick's end (as the node does when it acknowledges a tick)."""
    outputs = [estimator.observe(message) for message in observations]
    outputs.append(estimator.advance(now_ns))
    return [intercept_view(o.intercept) for o in outputs if o is not None]
