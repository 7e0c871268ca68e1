"""The referee seam: what judges a serve, and the verdict it gives.

A :class:`Referee` yields one :class:`Verdict` per serve — its reward R
(:func:`birdie.control.reward.reward`: −Σ|x_ball − x_racket| at the closest approach plus
the target bonus) and what became of the shuttle; :meth:`Referee.stroke` tells it the
stroke's time window so the closest approach is looked for there. Two sides implement it:

- :class:`~birdie.control.rig_referee.RigReferee` reads ``birdie/simrig/truth/...`` (the
  only production consumer of the rig's ground truth): shuttle and racket truth, the
  serve's start and its outcome.
- :class:`~birdie.control.lab_referee.LabReferee` has no truth: the tracker's observations
  (``birdie/tracker/ball``), the string-bed centre by forward kinematics of the arm's joint
  states, and the landing point extrapolated from the tracked return
  (:class:`~birdie.control.lab_referee.LabJudge` holds that logic).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from birdie.bus.schemas.birdie_pb2 import Outcome, Vec3
from birdie.control.approach import Approach


@dataclass(frozen=True)
class Verdict:
    """A serve judged: its reward and what became of it.

    serve_start_ns: when the serve began [ns]; stamp_ns: when it was decided [ns];
    outcome: ``birdie.Outcome`` value; reward: R; approach: the closest approach (None if
    no sample); landing_point [m] (3,) or None; racket_speed_at_hit [m/s] (0 if no hit).
    """

    serve_id: int
    serve_start_ns: int
    stamp_ns: int
    outcome: int
    reward: float
    approach: Approach | None
    landing_point: np.ndarray | None
    racket_speed_at_hit: float

    @property
    def returned(self) -> bool:
        """Crossed the net and landed in (or beyond) the far half."""
        return self.outcome in (Outcome.OUTCOME_RETURNED, Outcome.OUTCOME_IN_TARGET)


class Referee(ABC):
    """Judges serves; the controller tells it each stroke's window and polls verdicts."""

    @abstractmethod
    def stroke(self, start_ns: int, end_ns: int) -> None:
        """The current serve's stroke runs over [start_ns, end_ns] (the closest-approach window)."""

    @abstractmethod
    def poll(self) -> Verdict | None:
        """The next decided serve's verdict, or None."""

    def observe_arm(self, stamp_ns: int, position: np.ndarray) -> None:  # noqa: B027
        """The arm's measured joint positions [rad] (7,) at ``stamp_ns`` (used in the lab)."""

    @abstractmethod
    def close(self) -> None:
        """Undeclare subscriptions."""


def vec3_array(v: Vec3) -> np.ndarray:
    """A ``birdie.Vec3`` as an array [m] (3,)."""
    return np.array([v.x, v.y, v.z])
