"""The controller node's parameters: one table, validated, split into node and planner fields.

``mode`` (evaluation | learning), ``policy`` (file; "" = the shipped default), ``stroke``
(ProMP .npz; "" = the default policy's stroke), ``seed``, ``referee`` (rig | lab), ``clock``
(sim | wall), ``lockstep``, ``participant``, ``upstream``, ``rate_hz``, ``status_hz``,
``target_bonus``, ``reward`` (the referee's reward kind: paper | tradeoff), the learning settings ``eval_every`` (learning mode: every n-th serve is
played with the mean and reported as an evaluation; 0 = none), ``learn_batch`` (learning
episodes per policy version the learner updates on; 0 = no learner: with one, in lockstep,
the controller waits between serves for the next version after that many) and
``policy_wait_s`` (the longest such wait [s] before it is a fault), and the stroke
planner's fields (:class:`~birdie.control.stroke.StrokeConfig`:
``t_min_s``, ``t_max_s``, ``max_position_std_m``, ``lock_s``, ``duration_s``, ``hit_phase``,
``x_hit``, ...). What the clock and lockstep settings do is described in
:mod:`birdie.control.node`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from birdie.bus import keys
from birdie.bus.params import build_config, flattened
from birdie.control.errors import ControlError
from birdie.control.policy import MODES
from birdie.control.reward import REWARD_KINDS
from birdie.control.stroke import StrokeConfig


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
    reward: str = "paper"
    eval_every: int = 5
    learn_batch: int = 0
    policy_wait_s: float = 120.0
    planner: StrokeConfig = field(default_factory=StrokeConfig)

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ControllerConfigError(f"`mode` must be one of {MODES}, got {self.mode!r}")
        if self.referee not in ("rig", "lab"):
            raise ControllerConfigError(f"`referee` must be 'rig' or 'lab', got {self.referee!r}")
        if self.reward not in REWARD_KINDS:
            raise ControllerConfigError(
                f"`reward` must be one of {REWARD_KINDS}, got {self.reward!r}"
            )
        if self.clock not in ("sim", "wall"):
            raise ControllerConfigError(f"`clock` must be 'sim' or 'wall', got {self.clock!r}")
        if self.lockstep and self.clock != "sim":
            raise ControllerConfigError("`lockstep` needs `clock` = 'sim' (the rig's ticks)")
        for name in ("rate_hz", "status_hz"):
            if not getattr(self, name) > 0:
                raise ControllerConfigError(f"`{name}` must be > 0 Hz, got {getattr(self, name)!r}")
        for name in ("eval_every", "learn_batch"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ControllerConfigError(f"`{name}` must be an integer >= 0, got {value!r}")
        if self.learn_batch and self.mode != "learning":
            raise ControllerConfigError(
                f"`learn_batch` = {self.learn_batch} needs `mode` = 'learning' (evaluation mode "
                "plays no episodes to learn from); use learn_batch = 0 to evaluate"
            )
        wait = self.policy_wait_s
        if isinstance(wait, bool) or not (isinstance(wait, int | float) and 0 < wait < math.inf):
            raise ControllerConfigError(f"`policy_wait_s` must be finite and > 0 [s], got {wait!r}")
        try:
            keys.check_participants(participant=self.participant, upstream=self.upstream)
        except ValueError as exc:
            raise ControllerConfigError(str(exc)) from exc

    @classmethod
    def from_params(cls, params: Mapping[str, Any]) -> ControllerConfig:
        """Node settings and, beside them, the stroke planner's fields from one parameter
        table; unknown names are refused, naming the allowed ones."""
        return build_config(
            cls,
            params,
            error=ControllerConfigError,
            what="controller",
            flat=flattened("planner", StrokeConfig),
            exclude=("planner",),
        )
