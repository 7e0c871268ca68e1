"""The controller's bus messages: the ``Intercept`` it plans from and the ``Episode`` it reports.

:func:`intercept_view` turns the estimator's ``birdie.Intercept`` into the planner's
:class:`~birdie.control.prediction.InterceptView`; :func:`episode_message` makes one serve's
``birdie.Episode`` from the referee's :class:`~birdie.control.referee.Verdict` and the stroke
the planner committed to for that serve (context s, θ; :func:`serve_record` picks it).
"""

from __future__ import annotations

import numpy as np

from birdie.bus.schemas.birdie_pb2 import Episode, Intercept, Vec3
from birdie.control.prediction import InterceptView
from birdie.control.referee import Verdict
from birdie.control.stroke import StrokeRecord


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


def serve_record(verdict: Verdict, record: StrokeRecord | None) -> StrokeRecord | None:
    """The stroke committed for the verdict's serve: ``record``, unless it was committed
    before ``verdict.serve_start_ns`` (it belongs to an earlier serve), or None."""
    if record is not None and record.committed_ns < verdict.serve_start_ns:
        return None
    return record


def episode_message(
    verdict: Verdict,
    record: StrokeRecord | None,
    *,
    stamp_ns: int,
    episode_id: int,
    policy_version: int,
    evaluation: bool,
    hit_time_s: float,
) -> Episode:
    """One serve's ``birdie.Episode``: the verdict with the stroke committed for that serve.

    record: the planner's stroke record of the serve, or None; a record committed before
    ``verdict.serve_start_ns`` belongs to an earlier serve and is not reported (no context,
    no θ). policy_version: the version the stroke was committed with (the one in use, when
    there is no stroke). stamp_ns: publication time [ns]; hit_time_s: the planned hit's time
    into the stroke [s]. The reward is the referee's, sent as it is (a learner refuses a
    non-finite one), and a missing approach is sent as ``min_distance_m`` = inf.
    """
    record = serve_record(verdict, record)
    approach = verdict.approach
    landing = verdict.landing_point
    episode = Episode(
        stamp_ns=stamp_ns,
        episode_id=episode_id,
        serve_id=verdict.serve_id,
        policy_version=policy_version,
        context=[] if record is None else record.context.tolist(),
        theta=[] if record is None else record.theta.tolist(),
        reward=verdict.reward,
        outcome=verdict.outcome,
        min_distance_m=approach.distance if approach is not None else float("inf"),
        racket_speed_at_hit=verdict.racket_speed_at_hit,
        evaluation=evaluation,
        hit_time_s=hit_time_s,
    )
    if landing is not None:
        episode.landing_point.CopyFrom(Vec3(x=landing[0], y=landing[1], z=landing[2]))
    return episode
