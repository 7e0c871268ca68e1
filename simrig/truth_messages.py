"""Ground truth of the rig as bus messages (``birdie/simrig/truth/...``).

Builders from the in-process rig's types (:class:`~birdie.simrig.rig.Truth`,
:class:`~birdie.simrig.rig.ServeResult`, :class:`~birdie.simrig.string_bed.HitEvent`) to the
protobuf messages of ``bus/schemas/birdie.proto``. Stamps are nanoseconds on the node's
clock: ``epoch_ns`` plus the rig's time, so rig time t [s] maps to ``epoch_ns + round(t·1e9)``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from birdie.bus.schemas.birdie_pb2 import (
    HitEvent as HitEventMsg,
)
from birdie.bus.schemas.birdie_pb2 import (
    Outcome as OutcomeMsg,
)
from birdie.bus.schemas.birdie_pb2 import (
    RacketTruth,
    ServeOutcome,
    ServeStart,
    ShuttleTruth,
    Vec3,
)
from birdie.simrig.rig import ServeResult, Truth
from birdie.simrig.shuttle import Outcome
from birdie.simrig.string_bed import HitEvent

#: The rig's outcomes as the wire's enum.
OUTCOMES = {
    Outcome.IN_FLIGHT: OutcomeMsg.OUTCOME_UNKNOWN,
    Outcome.MISSED: OutcomeMsg.OUTCOME_MISSED,
    Outcome.HIT_NOT_RETURNED: OutcomeMsg.OUTCOME_HIT_NOT_RETURNED,
    Outcome.RETURNED: OutcomeMsg.OUTCOME_RETURNED,
    Outcome.TARGET: OutcomeMsg.OUTCOME_IN_TARGET,
}


def stamp(epoch_ns: int, time_s: float) -> int:
    """Node-clock stamp [ns] of rig time ``time_s`` [s]."""
    return epoch_ns + round(time_s * 1e9)


def vec3(values: Sequence[float] | np.ndarray) -> Vec3:
    """A Vec3 of three numbers [m] or [m/s]."""
    x, y, z = (float(v) for v in values)
    return Vec3(x=x, y=y, z=z)


def shuttle_truth(truth: Truth, serve_id: int, in_flight: bool, epoch_ns: int) -> ShuttleTruth:
    """The shuttle's position and velocity now, of serve ``serve_id``."""
    return ShuttleTruth(
        stamp_ns=stamp(epoch_ns, truth.time),
        serve_id=serve_id,
        position=vec3(truth.shuttle_position),
        velocity=vec3(truth.shuttle_velocity),
        in_flight=in_flight,
    )


def racket_truth(truth: Truth, epoch_ns: int) -> RacketTruth:
    """The string bed's centre, world-from-bed rotation (row-major 3×3) and centre velocity."""
    racket = truth.racket
    return RacketTruth(
        stamp_ns=stamp(epoch_ns, truth.time),
        position=vec3(racket.position),
        rotation=np.asarray(racket.rotation, dtype=float).ravel().tolist(),
        velocity=vec3(racket.linear_velocity),
    )


def hit_event(hit: HitEvent, serve_id: int, epoch_ns: int) -> HitEventMsg:
    """One string-bed contact, stamped at the contact instant inside its tick."""
    return HitEventMsg(
        stamp_ns=stamp(epoch_ns, hit.time),
        serve_id=serve_id,
        position=vec3(hit.position),
        velocity_in=vec3(hit.velocity_in),
        velocity_out=vec3(hit.velocity_out),
        racket_velocity=vec3(hit.racket_velocity),
    )


def serve_start(result: ServeResult, serve_id: int, epoch_ns: int) -> ServeStart:
    """A launch: where and how fast the shuttle left the machine."""
    return ServeStart(
        stamp_ns=stamp(epoch_ns, result.launch_time),
        serve_id=serve_id,
        position=vec3(result.serve.position),
        velocity=vec3(result.serve.velocity),
    )


def serve_outcome(result: ServeResult, serve_id: int, epoch_ns: int) -> ServeOutcome:
    """A landed serve's outcome, stamped at the landing.

    min_distance_m is NaN when the shuttle never came near the racket; plane_crossing is
    absent (and its stamp 0) when it never crossed the hitting plane towards the robot;
    racket_speed_at_hit is the bed speed at the first contact (0 without one).
    """
    landing = result.landing
    message = ServeOutcome(
        stamp_ns=stamp(epoch_ns, landing.time if landing is not None else result.launch_time),
        serve_id=serve_id,
        outcome=OUTCOMES[result.outcome],
        min_distance_m=result.closest.distance if result.closest is not None else math.nan,
        racket_speed_at_hit=(
            float(np.linalg.norm(result.hits[0].racket_velocity)) if result.hits else 0.0
        ),
    )
    if landing is not None:
        message.landing_point.CopyFrom(vec3(landing.position))
    if result.crossing is not None:
        message.plane_crossing.CopyFrom(vec3(result.crossing.position))
        message.plane_crossing_stamp_ns = stamp(epoch_ns, result.crossing.time)
    return message
