"""The reward of a serve and the court geometry it is judged on.

R = −Σ_{x,y,z} |x_ball − x_racket| at the closest approach (Euclidean) of the shuttle to the
string-bed centre during the stroke, plus ``target_bonus`` when the shuttle lands in the
target area (DESIGN.md, "the referee"). Both referees (:mod:`birdie.control.rig_referee`,
:mod:`birdie.control.lab_referee`) compute it with :func:`reward` on the closest approach
found by :class:`~birdie.control.approach.ApproachTracker`, and so does the in-process
rollout.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from birdie.bus import frames
from birdie.control.approach import Approach
from birdie.control.errors import ControlError


class RefereeConfigError(ControlError):
    """The referee was configured with invalid values."""


@dataclass(frozen=True, kw_only=True)
class RefereeConfig:
    """Reward and court geometry.

    target_bonus: b ≥ 0 added to R when the shuttle lands in the target area.
    target_centre, target_size: (x, y) centre and (length, width) of the target [m].
    net_x, net_height: the net's plane and the height of its tape [m] (the lab judge's
        crossing test). court_far_x: far baseline [m].
    silence_s: the lab judge decides a serve this long after its last observation [s].
    """

    target_bonus: float = 1.0
    target_centre: tuple[float, float] = (6.5, 0.0)
    target_size: tuple[float, float] = (2.0, 2.0)
    net_x: float = frames.NET_X
    net_height: float = frames.NET_HEIGHT_POSTS
    court_far_x: float = frames.NET_X + frames.COURT_HALF_LENGTH
    silence_s: float = 0.3

    def __post_init__(self) -> None:
        if not (math.isfinite(self.target_bonus) and self.target_bonus >= 0.0):
            raise RefereeConfigError(
                f"`target_bonus` must be finite and ≥ 0, got {self.target_bonus!r}"
            )
        if any(not (math.isfinite(v) and v > 0.0) for v in self.target_size):
            raise RefereeConfigError(
                f"`target_size` must be two lengths > 0 [m], got {self.target_size!r}"
            )
        if not (math.isfinite(self.silence_s) and self.silence_s > 0.0):
            raise RefereeConfigError(f"`silence_s` must be > 0 [s], got {self.silence_s!r}")

    def in_target(self, x: float, y: float) -> bool:
        """Whether a landing point (x, y) [m] lies in the target rectangle."""
        (cx, cy), (lx, ly) = self.target_centre, self.target_size
        return abs(x - cx) <= lx / 2 and abs(y - cy) <= ly / 2


def reward(approach: Approach | None, in_target: bool, config: RefereeConfig) -> float:
    """R = −Σ|x_ball − x_racket| at the closest approach + b if in the target.

    A serve with no sample near the stroke (approach None) gets −inf: it is never a good one.
    """
    if approach is None:
        return -math.inf
    return -approach.l1 + (config.target_bonus if in_target else 0.0)
