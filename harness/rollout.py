"""The fast in-process episode: the rig, the stroke planner and the referee's reward, no bus.

One :meth:`Rollout.episode` is one serve: the rig launches it with the arm at rest, the
planner is offered the hitting-plane prediction every control tick and streams its
setpoints, optionally through the WAM driver's safety filter (limits and keep-out zones, as
the driver node runs it), with ``command_delay_ticks`` of latency, until the shuttle lands.
The reward is :func:`birdie.control.reward.reward` on the closest approach seen in the
rig's truth during the stroke.

Context (say which): the prediction is the rig's truth — the shuttle's current state flown
to the plane x = x_hit with the rig's own drag model — so it is exact from the launch; the
bus graph instead gets the estimator's prediction from camera observations.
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
from birdie.control.demos import stroke_promp
from birdie.control.prediction import InterceptView
from birdie.control.promp import ProMP
from birdie.control.reward import RefereeConfig, reward
from birdie.control.smoothing import MotionState
from birdie.control.stroke import Decision, StrokeConfig, StrokePlanner
from birdie.drivers.wam.limits import JointLimits
from birdie.drivers.wam.safety import JointTarget, SafetyConfig, SafetyFilter
from birdie.simrig.config import RigConfig
from birdie.simrig.rig import JointCommand, Rig
from birdie.simrig.shuttle import Outcome, flight_step

_NS = 1_000_000_000
_OUTCOMES = {
    Outcome.IN_FLIGHT: OutcomeMsg.OUTCOME_UNKNOWN,
    Outcome.MISSED: OutcomeMsg.OUTCOME_MISSED,
    Outcome.HIT_NOT_RETURNED: OutcomeMsg.OUTCOME_HIT_NOT_RETURNED,
    Outcome.RETURNED: OutcomeMsg.OUTCOME_RETURNED,
    Outcome.TARGET: OutcomeMsg.OUTCOME_IN_TARGET,
}


@dataclass(frozen=True, kw_only=True)
class RolloutConfig:
    """The in-process episode.

    rig: the rig (serve distribution, physics). stroke: the planner's rules.
    referee: reward settings. limits: the smoother's joint limits (None: its default, 5 %
    inside the driver's). safety: the driver's filter settings, None to skip the filter.
    command_delay_ticks: ticks between a setpoint's computation and its use, ≥ 0.
    max_serve_s: longest serve simulated [s], > 0.
    """

    rig: RigConfig = field(default_factory=RigConfig)
    stroke: StrokeConfig = field(default_factory=StrokeConfig)
    referee: RefereeConfig = field(default_factory=RefereeConfig)
    limits: JointLimits | None = None
    safety: SafetyConfig | None = field(default_factory=SafetyConfig)
    command_delay_ticks: int = 1
    max_serve_s: float = 8.0

    def __post_init__(self) -> None:
        if not (isinstance(self.command_delay_ticks, int) and self.command_delay_ticks >= 0):
            raise ValueError(
                f"`command_delay_ticks` must be an int ≥ 0, got {self.command_delay_ticks!r}"
            )
        if not (math.isfinite(self.max_serve_s) and self.max_serve_s > 0.0):
            raise ValueError(f"`max_serve_s` must be > 0 [s], got {self.max_serve_s!r}")


@dataclass(frozen=True)
class EpisodeResult:
    """One in-process serve.

    context (6,), theta (14,): what the policy saw and chose (None if it never committed);
    reward; outcome: ``birdie.Outcome`` value; min_distance_m: closest approach [m];
    racket_speed_at_hit [m/s] (0 without a hit); landing_point [m] (3,) or None;
    hit_time_s: planned hit, from the launch [s]; rejected: setpoints the safety filter refused.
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

    @property
    def returned(self) -> bool:
        """Crossed the net and landed in the far half (target included)."""
        return self.outcome in (OutcomeMsg.OUTCOME_RETURNED, OutcomeMsg.OUTCOME_IN_TARGET)

    @property
    def in_target(self) -> bool:
        """Landed in the target area."""
        return self.outcome == OutcomeMsg.OUTCOME_IN_TARGET


@dataclass(frozen=True)
class RolloutSummary:
    """Many serves: count, return and in-target rates, mean reward, episodes per second."""

    serves: int
    return_rate: float
    in_target_rate: float
    mean_reward: float
    mean_racket_speed_at_hit: float
    episodes_per_s: float


def truth_intercept(rig: Rig, x_hit: float) -> InterceptView | None:
    """The exact plane crossing of the rig's shuttle from its state now (None if it will not
    reach x = x_hit before the floor)."""
    state = rig.shuttle_state()
    s = (*state.position.tolist(), *state.velocity.tolist())
    if s[0] <= x_hit or s[3] >= 0.0:
        return None
    config = rig.config
    h, g, k = config.control_period, config.gravity, 1.0 / config.shuttle.aero_length
    t = 0.0
    while True:
        nxt = flight_step(s, h, g, k)
        if nxt[2] <= 0.0 or nxt[3] >= 0.0:
            return None
        if nxt[0] <= x_hit:
            f = (s[0] - x_hit) / (s[0] - nxt[0])
            crossing = np.array(s) + f * (np.array(nxt) - np.array(s))
            t += f * h
            break
        s, t = nxt, t + h
    now_ns = round(state.time * _NS)
    return InterceptView(
        track_id=rig.serve_result().index,
        valid=True,
        stamp_ns=now_ns,
        hit_stamp_ns=now_ns + round(t * _NS),
        position=crossing[:3],
        velocity=crossing[3:],
        covariance=np.zeros((6, 6)),
    )


class Rollout:
    """Serves in-process against a policy function θ = policy(s).

    config: see :class:`RolloutConfig`. promp: the stroke ProMP (default: the shipped one).
    """

    def __init__(self, config: RolloutConfig | None = None, promp: ProMP | None = None) -> None:
        self.config = config if config is not None else RolloutConfig()
        self.rig = Rig(self.config.rig)
        self.promp = promp if promp is not None else stroke_promp()
        self.planner: StrokePlanner | None = None

    def episode(self, policy: Callable[[np.ndarray], np.ndarray]) -> EpisodeResult:
        """One serve from the rig's serve machine, θ from ``policy(context)``."""
        config, rig = self.config, self.rig
        if self.planner is None:
            probe = StrokePlanner(
                self.promp, _rest_state(rig), config=config.stroke, limits=config.limits
            )
            rest = probe.rest_position
        else:
            rest = self.planner.rest_position
        rig.reset(arm_position=rest)
        initial = MotionState(rest.copy(), np.zeros(7), np.zeros(7))
        planner = StrokePlanner(self.promp, initial, config=config.stroke, limits=config.limits)
        self.planner = planner
        launch_ns = round(rig.time * _NS)
        filt = None
        if config.safety is not None:
            filt = SafetyFilter(rest, config.safety)
            filt.reset(rest, now_ns=launch_ns)
        tracker = ApproachTracker()
        delay: deque[JointCommand] = deque([JointCommand.hold(rest)] * config.command_delay_ticks)
        rejected = 0
        seq = 0
        end_ns = launch_ns + round(config.max_serve_s * _NS)
        view = truth_intercept(rig, config.stroke.x_hit)
        while not rig.done and round(rig.time * _NS) < end_ns:
            now_ns = round(rig.time * _NS)
            if planner.record is None and view is not None:
                decision = planner.offer(view, policy, now_ns)
                if decision is Decision.COMMITTED:
                    record = planner.record
                    stroke_end = record.start_ns + round(config.stroke.duration_s * _NS)
                    tracker.window(record.start_ns, stroke_end)
            setpoint = planner.step(now_ns)
            command = JointCommand(setpoint.position, setpoint.velocity)
            if filt is not None:
                out = filt.step(
                    now_ns,
                    JointTarget(
                        setpoint.position, setpoint.velocity, now_ns, seq, setpoint.acceleration
                    ),
                )
                seq += 1
                rejected += out.rejection is not None
                command = JointCommand(
                    np.asarray(out.setpoint.position), np.asarray(out.setpoint.velocity)
                )
            delay.append(command)
            rig.step(delay.popleft())
            if planner.busy:
                t_ns = round(rig.time * _NS)
                tracker.add_racket(t_ns, rig.racket_state().position)
                tracker.add_shuttle(t_ns, rig.shuttle_state().position)
        return self._result(planner, tracker, launch_ns, rejected)

    def _result(
        self, planner: StrokePlanner, tracker: ApproachTracker, launch_ns: int, rejected: int
    ) -> EpisodeResult:
        result = self.rig.serve_result()
        outcome = _OUTCOMES[result.outcome]
        in_target = result.outcome is Outcome.TARGET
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
        )

    def run(
        self, policy: Callable[[np.ndarray], np.ndarray], n: int
    ) -> tuple[list[EpisodeResult], RolloutSummary]:
        """``n`` serves; the episodes and their summary (rates over the n serves)."""
        start = time.perf_counter()
        episodes = [self.episode(policy) for _ in range(n)]
        elapsed = time.perf_counter() - start
        finite = [e.reward for e in episodes if math.isfinite(e.reward)]
        speeds = [e.racket_speed_at_hit for e in episodes if e.racket_speed_at_hit > 0.0]
        return episodes, RolloutSummary(
            serves=n,
            return_rate=sum(e.returned for e in episodes) / n,
            in_target_rate=sum(e.in_target for e in episodes) / n,
            mean_reward=float(np.mean(finite)) if finite else -math.inf,
            mean_racket_speed_at_hit=float(np.mean(speeds)) if speeds else 0.0,
            episodes_per_s=n / elapsed,
        )


def _rest_state(rig: Rig) -> MotionState:
    return MotionState(np.array(rig.config.arm.home_position), np.zeros(7), np.zeros(7))


def main() -> None:
    """``python -m birdie.harness.rollout``: the shipped policy over N in-process serves."""
    import argparse

    from birdie.control.default_policy import default_policy, default_stroke
    from birdie.simrig.config import ServeConfig

    parser = argparse.ArgumentParser(description=main.__doc__)
    parser.add_argument("--serves", type=int, default=200)
    parser.add_argument("--mode", choices=("random", "fixed"), default="random")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-safety", action="store_true", help="skip the driver's filter")
    args = parser.parse_args()
    config = RolloutConfig(
        rig=RigConfig(seed=args.seed, serve=ServeConfig(mode=args.mode)),
        safety=None if args.no_safety else SafetyConfig(),
    )
    rollout = Rollout(config, promp=default_stroke())
    episodes, summary = rollout.run(default_policy().theta, args.serves)
    landings = [e.landing_point[0] for e in episodes if e.landing_point is not None]
    print(
        f"{args.mode}: {summary.serves} serves, return rate {summary.return_rate:.1%},"
        f" in target {summary.in_target_rate:.1%}, hit {sum(e.racket_speed_at_hit > 0 for e in episodes)}"
        f", racket speed at hit {summary.mean_racket_speed_at_hit:.2f} m/s,"
        f" landing x median {np.median(landings):.2f} m, filter rejections"
        f" {sum(e.rejected for e in episodes)}, {summary.episodes_per_s:.2f} episodes/s"
    )


if __name__ == "__main__":
    main()
