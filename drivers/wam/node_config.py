"""Configuration of the WAM driver node: what ``birdie wam`` reads from its parameters and flags.

:class:`WamNodeConfig` is a frozen dataclass checked at construction (every message names the
field and the allowed range); it builds the safety filter's
:class:`~birdie.drivers.wam.safety.SafetyConfig` and the state machine's
:class:`~birdie.drivers.wam.states.StateMachineConfig`.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from birdie.bus import keys
from birdie.bus.params import build_config, merged_params
from birdie.drivers.wam.errors import WamError
from birdie.drivers.wam.keepout import KeepOutConfig
from birdie.drivers.wam.limits import JointLimits, LimitsError
from birdie.drivers.wam.safety import SafetyConfig
from birdie.drivers.wam.states import DEFAULT_HOME, StateMachineConfig, check_home

BACKENDS = ("rig", "barrett", "kinematic")
CLOCKS = ("auto", "sim", "wall")


class WamConfigError(WamError):
    """The driver node was configured with invalid parameters."""


@dataclass(frozen=True, kw_only=True)
class WamNodeConfig:
    """Settings of the WAM driver node.

    backend: "rig" (the sim rig on the bus), "barrett" (the real WAM through libbarrett) or
        "kinematic" (no arm: each sent setpoint is the next cycle's measured state, at
        ``home_position`` before the first; :mod:`birdie.drivers.wam.kinematic_backend`).
    lockstep: one cycle per rig tick on the rig's clock (rig backend only).
    clock: what commands are judged on in real time (their age, the watchdog): "sim" = the
        arm's own clock, the stamp of the newest reading extrapolated by the wall time since
        it was read (the rig's sim clock, which the controller stamps with by default), "wall" = ``time.time_ns()`` (the lab's
        commanders; required with the other backends), or "auto": "sim" with the rig,
        "wall" with the others. Lockstep always uses the tick.
    participant: lockstep participant name (the rig's ``command_participant``).
    wait_for_command: lockstep: wait each tick for a command stamped for it.
    command_timeout_s: the longest such wait [s], > 0 (then the tick goes on without one).
    rate_hz: control rate [Hz], > 0; in lockstep it must match the rig's tick.
    spin_s: busy-wait margin before each real-time deadline [s], >= 0.
    home_position: home pose [rad], (7,). home_tolerance [rad], homing_timeout_s [s]:
        see :class:`~birdie.drivers.wam.states.StateMachineConfig`.
    limits_scale: scales the WAM's velocity, acceleration and jerk limits, in (0, 1].
    watchdog_timeout_s: no fresh command this long → brake and hold [s], > one period.
    max_command_age_s: commands older than this are rejected as stale [s], > 0.
    tracking_error_bound: [rad], > 0; tracking_error_cycles: >= 1 (FAULT when exceeded).
    start_tolerance: in READY and HOLD, a command further than this from the held arm is
        refused (``start_too_far``) [rad], > 0 (:mod:`birdie.drivers.wam.states`).
    keepout: check the Cartesian keep-out zones; check_brake: also through each brake.
    status_hz: DriverStatus rate [Hz], > 0.
    open_timeout_s: the backend's first reading must come within this [s], > 0.
    state_timeout_s: real time: rig silence that is a backend error [s], > 0.
    lockstep_state_timeout_s: lockstep: the longest wait for a tick's joint state before it
        is a backend error [s], > 0 (the rig waits for the driver in lockstep, so a state
        that reaches a starved driver thread late on a loaded machine is no rig failure).
    realtime_priority: SCHED_FIFO priority of the loop thread, 0 (do not ask) to 99.
    lock_memory: ask for mlockall. gc_collect_period_s: see the module docstring, >= 0
        (0: never collect while running).
    queue_size: command queue length, >= 1 (the oldest is dropped when full, counted).
    stats_window: cycles the status's timing percentiles cover, >= 100 (5000: 10 s).
    barrett_config: libbarrett configuration file ("" = libbarrett's default).
    """

    backend: str = "rig"
    lockstep: bool = False
    clock: str = "auto"
    participant: str = "wam"
    wait_for_command: bool = False
    command_timeout_s: float = 1.0
    rate_hz: float = 500.0
    spin_s: float = 0.0003
    home_position: tuple[float, ...] = DEFAULT_HOME
    home_tolerance: float = 0.02
    homing_timeout_s: float = 30.0
    limits_scale: float = 1.0
    watchdog_timeout_s: float = 0.05
    max_command_age_s: float = 0.05
    tracking_error_bound: float = 0.2
    tracking_error_cycles: int = 25
    start_tolerance: float = 0.1
    keepout: bool = True
    check_brake: bool = False
    status_hz: float = 20.0
    open_timeout_s: float = 30.0
    state_timeout_s: float = 0.25
    lockstep_state_timeout_s: float = 2.0
    realtime_priority: int = 40
    lock_memory: bool = True
    gc_collect_period_s: float = 1.0
    queue_size: int = 16
    stats_window: int = 5000
    barrett_config: str = ""

    def __post_init__(self) -> None:
        if self.backend not in BACKENDS:
            raise WamConfigError(f"`backend` must be one of {BACKENDS}, got {self.backend!r}")
        if self.clock not in CLOCKS:
            raise WamConfigError(f"`clock` must be one of {CLOCKS}, got {self.clock!r}")
        if self.clock == "auto":
            object.__setattr__(self, "clock", "sim" if self.backend == "rig" else "wall")
        if self.clock == "sim" and self.backend != "rig":
            raise WamConfigError("`clock` = 'sim' needs `backend` = 'rig'; use 'wall'")
        if self.lockstep and self.backend != "rig":
            raise WamConfigError("`lockstep` needs `backend` = 'rig' (the rig's clock)")
        try:
            keys.lockstep_ack(self.participant)
        except ValueError as exc:
            raise WamConfigError(f"`participant`: {exc}") from exc
        positive = (
            "command_timeout_s", "rate_hz", "home_tolerance", "homing_timeout_s",
            "max_command_age_s", "tracking_error_bound", "start_tolerance", "status_hz",
            "open_timeout_s", "state_timeout_s", "lockstep_state_timeout_s",
        )  # fmt: skip
        for name in positive:
            _check(name, getattr(self, name), "> 0", lambda v: v > 0)
        for name in ("spin_s", "gc_collect_period_s"):
            _check(name, getattr(self, name), ">= 0", lambda v: v >= 0)
        _check("limits_scale", self.limits_scale, "in (0, 1]", lambda v: 0 < v <= 1)
        period = 1.0 / self.rate_hz
        _check("watchdog_timeout_s", self.watchdog_timeout_s, f"> {period} s", lambda v: v > period)
        integers = (
            ("realtime_priority", 0, 99), ("tracking_error_cycles", 1, None),
            ("queue_size", 1, None), ("stats_window", 100, None),
        )  # fmt: skip
        for name, low, high in integers:
            value = getattr(self, name)
            if (
                isinstance(value, bool)
                or not isinstance(value, int)
                or value < low
                or (high is not None and value > high)
            ):
                raise WamConfigError(
                    f"`{name}` must be an integer in [{low}, {high or '∞'}], got {value!r}"
                )
        object.__setattr__(self, "home_position", tuple(self.home_position))
        check_home(self.machine().home_position, self.safety().limits)

    @classmethod
    def from_params(
        cls, params: Mapping[str, Any], overrides: Mapping[str, Any] | None = None
    ) -> WamNodeConfig:
        """Settings from node parameters, then ``overrides`` (the flags; None = not given).
        Unknown names raise :class:`WamConfigError` listing the known ones."""
        merged = merged_params(params, overrides)
        return build_config(cls, merged, error=WamConfigError, what="wam")

    def safety(self) -> SafetyConfig:
        """The safety filter's configuration."""
        try:
            limits = JointLimits.wam(scale=self.limits_scale)
        except LimitsError as exc:
            raise WamConfigError(f"`limits_scale`: {exc}") from exc
        return SafetyConfig(
            dt=1.0 / self.rate_hz,
            max_age=self.max_command_age_s,
            watchdog_timeout=self.watchdog_timeout_s,
            limits=limits,
            keepout=KeepOutConfig() if self.keepout else None,
            check_brake=self.check_brake,
        )

    def machine(self) -> StateMachineConfig:
        """The state machine's configuration."""
        return StateMachineConfig(
            home_position=self.home_position,
            home_tolerance=self.home_tolerance,
            homing_timeout_s=self.homing_timeout_s,
            tracking_error_bound=self.tracking_error_bound,
            tracking_error_cycles=self.tracking_error_cycles,
            start_tolerance=self.start_tolerance,
        )


def _check(name: str, value: Any, allowed: str, ok: Any) -> None:
    try:
        number = float(value)
    except (TypeError, ValueError):
        number = math.nan
    if isinstance(value, bool) or not (math.isfinite(number) and ok(number)):
        raise WamConfigError(f"`{name}` must be finite and {allowed}, got {value!r}")


def config_from_args(args: argparse.Namespace, params: Mapping[str, Any]) -> WamNodeConfig:
    """The node's settings: ``params`` with the flags of :func:`birdie.drivers.wam.node.add_arguments` over them."""
    home = None
    if args.home is not None:
        try:
            home = tuple(float(v) for v in args.home.split(","))
        except ValueError as exc:
            raise WamConfigError(
                f"`--home` must be 7 comma-separated numbers [rad]: {exc}"
            ) from exc
    overrides = {
        "backend": args.backend,
        "lockstep": args.lockstep,
        "participant": args.participant,
        "rate_hz": args.rate,
        "home_position": home,
        "limits_scale": args.limits_scale,
        "watchdog_timeout_s": args.watchdog_timeout,
        "max_command_age_s": args.max_command_age,
        "tracking_error_bound": args.tracking_error_bound,
        "start_tolerance": args.start_tolerance,
        "clock": args.clock,
    }
    return WamNodeConfig.from_params(params, overrides)
