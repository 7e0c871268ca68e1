"""The reward of a serve and the court geometry it is judged on.

Every serve gets a finite reward R [m-equivalent units; 1 unit = 1 m of closest-approach
distance]:

- ``paper`` (Nass et al. 2019): R = −min(Σ_{x,y,z} |x_ball − x_racket|, ``floor_m``) at the
  closest approach (Euclidean) of the shuttle to the string-bed centre during the stroke,
  plus ``return_bonus`` when the shuttle is returned (over the net, landing on the far side)
  and ``target_bonus`` when it lands in the target area. The paper writes "− r_target" but
  calls it a bonus. A serve with no stroke (no closest approach) scores −``floor_m``.
- ``tradeoff``: the paper's R, with the return bonus replaced by a landing-depth term that
  gives risk a real trade-off: a return landing at depth d = x − net_x beyond the net and
  no further than ``long_line_m`` gets ``return_bonus`` + ``depth_gain`` · d; one landing
  beyond that line is out and gets −``out_loss``; a hit shuttle that is not returned (net,
  short) gets −``net_loss``. It depends only on the landing point and the closest approach,
  never on θ or the racket's speed.

Both referees (:mod:`birdie.control.rig_referee`, :mod:`birdie.control.lab_referee`) and the
in-process episode compute it with :func:`reward`. :func:`reward_hash` fingerprints the
settings and this module's reward code, so a learning run records which reward it used.
"""

from __future__ import annotations

import dataclasses
import hashlib
import inspect
import json
import math
from dataclasses import dataclass

import numpy as np

from birdie.bus import frames
from birdie.bus.schemas.birdie_pb2 import Outcome
from birdie.control.approach import Approach
from birdie.control.errors import ControlError

REWARD_KINDS = ("paper", "tradeoff")
_RETURNED = (Outcome.OUTCOME_RETURNED, Outcome.OUTCOME_IN_TARGET)


class RefereeConfigError(ControlError):
    """The referee was configured with invalid values."""


@dataclass(frozen=True, kw_only=True)
class RefereeConfig:
    """Reward and court geometry.

    kind: "paper" or "tradeoff" (see the module docstring).
    floor_m: the largest closest-approach distance charged, and the charge of a serve with
        no stroke [m], > 0.
    return_bonus: b_r ≥ 0 added when the shuttle is returned.
    target_bonus: b_t ≥ 0 added when the shuttle lands in the target area.
    depth_gain: tradeoff: reward per metre of landing depth beyond the net [1/m], ≥ 0.
    long_line_m: tradeoff: a return landing deeper than this beyond the net is out [m], > 0.
    out_loss, net_loss: tradeoff: charges of a long return and of a hit that is not
        returned, ≥ 0.
    target_centre, target_size: (x, y) centre and (length, width) of the target [m].
    net_x, net_height: the net's plane and the height of its tape [m] (the lab judge's
        crossing test). court_far_x: far baseline [m].
    silence_s: the lab judge decides a serve this long after its last observation [s].
    """

    kind: str = "paper"
    floor_m: float = 3.0
    return_bonus: float = 1.0
    target_bonus: float = 1.0
    depth_gain: float = 1.0
    long_line_m: float = 2.0
    out_loss: float = 1.0
    net_loss: float = 0.5
    target_centre: tuple[float, float] = (6.5, 0.0)
    target_size: tuple[float, float] = (2.0, 2.0)
    net_x: float = frames.NET_X
    net_height: float = frames.NET_HEIGHT_POSTS
    court_far_x: float = frames.NET_X + frames.COURT_HALF_LENGTH
    silence_s: float = 0.3

    def __post_init__(self) -> None:
        if self.kind not in REWARD_KINDS:
            raise RefereeConfigError(f"`kind` must be one of {REWARD_KINDS}, got {self.kind!r}")
        for name in ("return_bonus", "target_bonus", "depth_gain", "out_loss", "net_loss"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise RefereeConfigError(f"`{name}` must be finite and ≥ 0, got {value!r}")
        for name in ("floor_m", "long_line_m", "silence_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise RefereeConfigError(f"`{name}` must be finite and > 0, got {value!r}")
        if any(not (math.isfinite(v) and v > 0.0) for v in self.target_size):
            raise RefereeConfigError(
                f"`target_size` must be two lengths > 0 [m], got {self.target_size!r}"
            )

    def in_target(self, x: float, y: float) -> bool:
        """Whether a landing point (x, y) [m] lies in the target rectangle."""
        (cx, cy), (lx, ly) = self.target_centre, self.target_size
        return abs(x - cx) <= lx / 2 and abs(y - cy) <= ly / 2


def reward(
    approach: Approach | None,
    outcome: int,
    landing_point: np.ndarray | None,
    config: RefereeConfig,
) -> float:
    """R of one serve (see the module docstring); always finite.

    approach: the closest approach during the stroke (None: no stroke, charged ``floor_m``).
    outcome: the ``birdie.Outcome`` value. landing_point: where it landed [m] (3,) or None.
    """
    distance = config.floor_m if approach is None else min(approach.l1, config.floor_m)
    value = -distance
    returned = outcome in _RETURNED
    if outcome == Outcome.OUTCOME_IN_TARGET:
        value += config.target_bonus
    if config.kind == "paper":
        return value + (config.return_bonus if returned else 0.0)
    if returned and landing_point is not None:
        depth = float(landing_point[0]) - config.net_x
        if depth > config.long_line_m:
            return value - config.out_loss
        return value + config.return_bonus + config.depth_gain * max(depth, 0.0)
    if outcome == Outcome.OUTCOME_HIT_NOT_RETURNED:
        return value - config.net_loss
    return value


def reward_hash(config: RefereeConfig) -> str:
    """SHA-256 (hex, 16 digits) of the reward's settings and of :func:`reward`'s source."""
    fields = {f.name: getattr(config, f.name) for f in dataclasses.fields(config)}
    fields.pop("silence_s")
    text = json.dumps(fields, sort_keys=True) + inspect.getsource(reward)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]
