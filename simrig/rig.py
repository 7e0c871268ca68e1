"""The rig's physics in-process: reset(serve), step(command), observation, truth.

One :meth:`Rig.step` is one control tick of the WAM's servo (2 ms by default, as
libbarrett's 500 Hz loop): the joint position and velocity setpoints are held while MuJoCo
advances ``control_period / timestep`` steps with the servo's PD and gravity compensation
done by its actuators (no Python in the inner loop), then the shuttle flies the same tick
(:mod:`birdie.simrig.shuttle`). The rig node wraps this class; the learner uses it directly.

Commands are checked before anything moves: a malformed, non-finite or out-of-range command
raises :class:`RigCommandError` and the state is left exactly as it was.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import mujoco
import numpy as np

from birdie.simrig.config import N_JOINTS, RigConfig
from birdie.simrig.court import Landing, NetCrossing
from birdie.simrig.errors import RigCommandError, RigStateError, SimRigConfigError
from birdie.simrig.scene import Capsule, RacketState, Scene
from birdie.simrig.serve import Serve, ServeMachine
from birdie.simrig.shuttle import (
    ClosestApproach,
    Outcome,
    PlaneCrossing,
    ShuttleFlight,
    flight_step,
)
from birdie.simrig.string_bed import HitEvent


class ServoCommand(NamedTuple):
    """Joint setpoints for one tick: position [rad] (7,) and velocity [rad/s] (7,)."""

    position: np.ndarray
    velocity: np.ndarray

    @classmethod
    def hold(cls, position: Sequence[float]) -> ServoCommand:
        """Hold ``position`` [rad] (7,) with zero velocity."""
        return cls(np.asarray(position, dtype=float), np.zeros(N_JOINTS))


class Observation(NamedTuple):
    """The arm's joint readings after a tick, as the real driver reads them.

    time: rig clock [s]; position [rad] (7,); velocity [rad/s] (7,); torque: servo torque
    including gravity compensation over the tick's last physics step [N m] (7,).
    """

    time: float
    position: np.ndarray
    velocity: np.ndarray
    torque: np.ndarray


@dataclass(frozen=True)
class ServeResult:
    """One serve from launch to landing.

    index: serve number since the rig was made (0, 1, ...); launch_time [s]; serve: its
    launch state and aim; outcome; hits: string-bed contacts in order; crossing: the first
    crossing of x = x_hit towards the robot (None if hit before it or never reached);
    net_crossings: every passage of the net's plane; landing: None while in flight;
    closest: smallest shuttle–bed-centre distance seen near the racket.
    """

    index: int
    launch_time: float
    serve: Serve
    outcome: Outcome
    hits: tuple[HitEvent, ...]
    crossing: PlaneCrossing | None
    net_crossings: tuple[NetCrossing, ...]
    landing: Landing | None
    closest: ClosestApproach | None


class ShuttleState(NamedTuple):
    """The shuttle at one instant: time [s], position [m] (3,), velocity [m/s] (3,)."""

    time: float
    position: np.ndarray
    velocity: np.ndarray


@dataclass(frozen=True)
class Truth:
    """Ground truth now: time [s]; shuttle position [m] (3,) and velocity [m/s] (3,);
    racket: the string bed's pose and velocity; serve: the current serve so far."""

    time: float
    shuttle_position: np.ndarray
    shuttle_velocity: np.ndarray
    racket: RacketState
    serve: ServeResult


class Rig:
    """The WAM, racket, shuttle and serve machine, stepped in-process.

    config: the rig's configuration (defaults: :class:`RigConfig`). The serve machine's
    generator is seeded with ``config.seed``: two rigs with the same configuration and the
    same calls give identical observations and truth.
    """

    def __init__(self, config: RigConfig | None = None) -> None:
        self.config = config if config is not None else RigConfig()
        cfg = self.config
        self.scene = Scene(cfg)
        self.serve_machine = ServeMachine(
            cfg.serve,
            x_hit=cfg.x_hit,
            gravity=cfg.gravity,
            aero_length=cfg.shuttle.aero_length,
            step=cfg.control_period,
            rng=np.random.default_rng(cfg.seed),
            noise=cfg.noise,
            noise_rng=np.random.default_rng([cfg.seed, 1]),
            restitution=cfg.shuttle.restitution,
        )
        arm = cfg.arm
        self._lo = np.array(arm.position_min)
        self._hi = np.array(arm.position_max)
        self._vmax = np.array(arm.velocity_limit)
        ratio = np.array(arm.kd) / np.array(arm.kp)
        #: Per joint (position min, position max, velocity limit, kd/kp) as Python floats.
        self._bounds = tuple(
            zip(arm.position_min, arm.position_max, arm.velocity_limit, ratio.tolist(), strict=True)
        )
        self._period = cfg.control_period
        self._model, self._data = self.scene.model, self.scene.data
        data = self._data
        self._ctrl = data.ctrl
        self._q = data.qpos
        self._qd = data.qvel
        self._tau = data.qfrc_actuator
        self._substeps = cfg.substeps
        self._ticks = 0
        self._serves = 0
        self._flight: ShuttleFlight | None = None
        self._serve: Serve | None = None
        self._launch_time = 0.0
        self._at_rest = False

    @property
    def time(self) -> float:
        """Rig clock [s]: control periods elapsed since the rig was made."""
        return self._ticks * self.config.control_period

    @property
    def done(self) -> bool:
        """Whether the current serve has landed (its outcome is decided)."""
        return self._flight is not None and not self._flight.active

    def reset(
        self,
        serve: Serve | None = None,
        *,
        arm_position: Sequence[float] | None = None,
        clock_s: float | None = None,
    ) -> Observation:
        """Put the arm at rest at ``arm_position`` (default: home) and launch ``serve``
        (default: the serve machine's next). The clock keeps running, or is set to
        ``clock_s`` [s] (≥ 0, rounded to a control period): a serve launched at the same
        clock then meets the same camera frames whatever came before it."""
        position = np.array(
            self.config.arm.home_position if arm_position is None else arm_position, dtype=float
        )
        if position.shape != (N_JOINTS,) or not (
            np.all(position >= self._lo) and np.all(position <= self._hi)
        ):
            raise SimRigConfigError(
                f"`arm_position` must be ({N_JOINTS},) inside the joint range, got {position}"
            )
        model, data = self.scene.model, self.scene.data
        mujoco.mj_resetDataKeyframe(model, data, self.scene.home_key)
        data.qpos[:] = position
        data.ctrl[:] = position
        mujoco.mj_forward(model, data)
        self._at_rest = True
        if clock_s is not None:
            if not (math.isfinite(clock_s) and clock_s >= 0.0):
                raise SimRigConfigError(f"`clock_s` must be finite and ≥ 0, got {clock_s!r}")
            self._ticks = round(clock_s / self._period)
        self.launch(serve)
        return self.observation()

    def reseed(self, seed: int) -> None:
        """Draw the following serves (aims and system noise) from generators seeded with
        ``seed`` (≥ 0), as a rig made with that seed would."""
        if not isinstance(seed, int | np.integer) or seed < 0:
            raise SimRigConfigError(f"`seed` must be an int >= 0, got {seed!r}")
        self.serve_machine.reseed(np.random.default_rng(seed), np.random.default_rng([seed, 1]))

    def launch(self, serve: Serve | None = None) -> None:
        """Launch ``serve`` (default: the serve machine's next) now, leaving the arm as it is."""
        serve = self.serve_machine.next() if serve is None else serve
        self._serve = serve
        self._launch_time = self.time
        self._flight = ShuttleFlight(
            self.config,
            time=self.time,
            position=serve.position,
            velocity=serve.velocity,
            shoulder=self.scene.shoulder,
            reach=self.scene.reach,
            aero_length=serve.aero_length,
            restitution=serve.restitution,
        )
        self._serves += 1

    def step(self, command: ServoCommand) -> Observation:
        """Hold ``command`` for one control period and return the joint readings after it.

        Raises :class:`RigCommandError` (nothing integrated) for a command that is not two
        (7,) finite arrays inside the joint range and velocity limit; :class:`RigStateError`
        before the first :meth:`reset`.
        """
        flight = self._flight
        if flight is None:
            raise RigStateError("Rig.step called before Rig.reset")
        self._ctrl[:] = self._servo_setpoint(command)
        mujoco.mj_step(self._model, self._data, self._substeps)
        self._at_rest = False
        self._ticks += 1
        if flight.active:
            flight.advance(self.scene)
        return Observation(
            self._ticks * self._period, self._q.copy(), self._qd.copy(), self._tau.copy()
        )

    def step_at_rest(self) -> None:
        """One control period with the arm still at rest where :meth:`reset` put it: the
        clock and the shuttle advance, the arm is not integrated (held at rest with exact
        gravity compensation it stays within round-off of its posture; the offline episode
        uses this until its first command that moves). Raises :class:`RigStateError` once
        the arm has been stepped since the reset."""
        flight = self._flight
        if flight is None or not self._at_rest:
            raise RigStateError("Rig.step_at_rest needs the arm at rest since the last reset")
        self._ticks += 1
        if flight.active:
            flight.advance(self.scene)

    def fly_out(self, max_s: float) -> None:
        """Fly the shuttle until it lands, at most ``max_s`` [s] of rig time, with the arm
        frozen where it is (for a shuttle that has left the racket's reach: the racket can
        no longer change its outcome)."""
        flight = self._flight
        if flight is None:
            raise RigStateError("Rig.fly_out called before Rig.reset")
        for _ in range(max(0, round(max_s / self._period))):
            if not flight.active:
                return
            self._ticks += 1
            flight.advance(self.scene)

    def near_racket(self) -> bool:
        """Whether the shuttle is within the neighbourhood where it can meet the racket."""
        flight = self._flight
        return flight is not None and flight.active and flight.near_racket()

    def _servo_setpoint(self, command: ServoCommand) -> list[float]:
        """The position actuators' control q_d + (kd/kp) q̇_d (7,) of a valid command.

        Scalar loops: cheaper than numpy's per-call overhead on (7,) arrays; NaN fails every
        comparison, so it is caught with the out-of-range values.
        """
        try:
            position, velocity = command
            position = np.asarray(position, dtype=float)
            velocity = np.asarray(velocity, dtype=float)
        except (TypeError, ValueError) as error:
            raise RigCommandError(
                f"command must be (position (7,), velocity (7,)) numbers: {error}"
            ) from error
        if position.shape == (N_JOINTS,) and velocity.shape == (N_JOINTS,):
            setpoint = []
            for (lo, hi, limit, ratio), x, v in zip(
                self._bounds, position.tolist(), velocity.tolist(), strict=True
            ):
                if not (lo <= x <= hi and -limit <= v <= limit):
                    break
                setpoint.append(x + ratio * v)
            else:
                return setpoint
        raise RigCommandError(self._complaint(position, velocity))

    def _complaint(self, position: np.ndarray, velocity: np.ndarray) -> str:
        for name, values in (("position", position), ("velocity", velocity)):
            if values.shape != (N_JOINTS,):
                return f"command.{name} must have shape ({N_JOINTS},), got {values.shape}"
            bad = np.flatnonzero(~np.isfinite(values))
            if bad.size:
                return f"command.{name}[{bad[0]}] = {values[bad[0]]} is not finite"
        for i in range(N_JOINTS):
            if not self._lo[i] <= position[i] <= self._hi[i]:
                return f"command.position[{i}] = {position[i]:.4f} rad is outside [{self._lo[i]:.4f}, {self._hi[i]:.4f}]"
            if not abs(velocity[i]) <= self._vmax[i]:
                return f"command.velocity[{i}] = {velocity[i]:.4f} rad/s exceeds the limit ±{self._vmax[i]:.4f}"
        return "command rejected"

    def observation(self) -> Observation:
        """The joint readings now (as :meth:`step` returns them)."""
        return Observation(
            self._ticks * self._period, self._q.copy(), self._qd.copy(), self._tau.copy()
        )

    def serve_result(self) -> ServeResult:
        """The current serve's record so far."""
        flight = self._flight
        if flight is None or self._serve is None:
            raise RigStateError("no serve yet: call Rig.reset first")
        return ServeResult(
            index=self._serves - 1,
            launch_time=self._launch_time,
            serve=self._serve,
            outcome=flight.outcome,
            hits=tuple(flight.hits),
            crossing=flight.crossing,
            net_crossings=tuple(flight.net_crossings),
            landing=flight.landing,
            closest=flight.closest,
        )

    def truth(self) -> Truth:
        """Ground truth now: shuttle state, string-bed pose and velocity, the serve so far."""
        result = self.serve_result()
        state = self._flight.state if self._flight is not None else (0.0,) * 6
        self.scene.set_shuttle_marker(state)
        self.scene.refresh()
        return Truth(
            time=self.time,
            shuttle_position=np.array(state[:3]),
            shuttle_velocity=np.array(state[3:]),
            racket=self.scene.racket_state(),
            serve=result,
        )

    def shuttle_state(self, at: float | None = None) -> ShuttleState:
        """The shuttle now, or at ``at`` [s] up to one control period ahead of :attr:`time`
        (free flight from the last tick, contacts not looked at: for a camera's
        mid-exposure instant between ticks)."""
        flight = self._flight
        if flight is None:
            raise RigStateError("no serve yet: call Rig.reset first")
        state, now = flight.state, self.time
        if at is not None:
            ahead = at - now
            if not 0.0 <= ahead <= self._period + 1e-12:
                raise ValueError(f"`at` must be in [{now}, {now + self._period}] s, got {at}")
            if flight.active and ahead > 0.0:
                state = flight_step(state, ahead, self.config.gravity, flight.inv_length)
            now = at
        return ShuttleState(now, np.array(state[:3]), np.array(state[3:]))

    def bed_centre(self) -> np.ndarray:
        """The string bed's centre now [m] (3,) (positions only: cheaper than
        :meth:`racket_state`)."""
        self.scene.refresh_positions()
        return self.scene.data.site_xpos[self.scene.bed_site].copy()

    def racket_state(self) -> RacketState:
        """The string bed's pose and velocity now."""
        self.scene.refresh()
        return self.scene.racket_state()

    def occluders(self) -> list[Capsule]:
        """World capsules of base, arm links, racket handle and head, for the cameras."""
        self.scene.refresh_positions()
        return self.scene.occluders()
